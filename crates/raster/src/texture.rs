//! The texture pass over a band's fragments: normalised texture coordinates (SPEC §7.1), the
//! normal perturbation of Chapter II (SPEC §7.2) and `MODIFCOUL` (SPEC §7.4). Calls the
//! scene's texture functions only through `TextureFns`, in batches. Knows nothing about
//! rasterisation, lighting or compositing.

use crate::RenderError;
use crate::band::Frag;
use crate::bump;
use crate::setup::Surf;
use crate::view::View;
use glam::{Affine3A, Vec3};
use soltex_scene::{Footprint, ModCoulIo, Scene, TextureFns, TextureSpace};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Relief constant of the bump step: `k = K_RELIEF · max(E)`, E the texture box's extent
/// (in world units: times the figure's scaling since `init_text`).
///
/// `N' = normalize(N − k·(Fu·U + Fv·V))` tilts the normal as if the surface were displaced by
/// `k·F` world units: a `BUMP` in [-1, 1] moves the surface by at most 2 % of the texture
/// box's largest side. Scaling k with the box, not with the world, makes the relief look the
/// same whatever the figure's size, and makes the report's repetition factor change only the
/// width of the relief and `Fact` only its height (report §V-1). 0.02 was chosen by rendering
/// the report's Chapter V functions: `sin(2π(x + 2(1 + cos 2πy)))` (photo 3, A = 1, B = 20,
/// Fact = 1) reaches 58° of tilt on its steepest flanks (t-slope 8π² ≈ 79) and 7° along x
/// (2π): renders of photos 3–6 (Fact 0.5–1.5, repetition 1–5) show clear ridges and the
/// mirror symmetry without black areas. Steeper reliefs darken, as the report warns (§II-3).
pub const K_RELIEF: f32 = 0.02;

/// The texture box's largest side in world units: `max(E)` times the figure's scaling since
/// `init_text` (the cube root of the volume change of `init_from_world`'s inverse), so a
/// figure scaled after `init_text` keeps the same relief relative to its size.
pub(crate) fn box_side_in_world(ts: &TextureSpace) -> f32 {
    let det = ts.init_from_world.matrix3.determinant().abs();
    let grow = if det.is_finite() && det > 0.0 {
        det.powf(-1.0 / 3.0)
    } else {
        1.0
    };
    let side = ts.extent.max_element() * grow;
    if side.is_finite() && side > 0.0 {
        side
    } else {
        1.0
    }
}

/// Default `init_text2` table size when none is given.
pub const DEFAULT_TABLE: u32 = 64;
/// The largest table accepted (512³ floats = 512 MiB).
pub const MAX_TABLE: u32 = 512;

/// Per-figure data prepared once per frame: bump tables (`init_text2`, report §) and the
/// report's per-figure pixel footprint (`bumpfootprint('figure')`, §II-1.3).
#[derive(Default)]
pub struct Prep {
    tables: Vec<Option<Table>>,
    /// (DX, DY): world displacement per pixel step in x and in y, per figure.
    footprint: Vec<Option<(Vec3, Vec3)>>,
}

impl Prep {
    /// The per-figure footprint (DX, DY), when `bumpfootprint('figure')` computed one.
    pub fn footprint_of(&self, fig: usize) -> Option<(Vec3, Vec3)> {
        self.footprint.get(fig).copied().flatten()
    }

    /// The figure's `init_text2` table, if it has one.
    pub fn table_of(&self, fig: usize) -> Option<&Table> {
        self.tables.get(fig).and_then(|t| t.as_ref())
    }
}

/// F sampled at `i/(n−1)` on each axis over [0, 1]³, x fastest.
pub struct Table {
    pub(crate) n: usize,
    pub(crate) v: Vec<f32>,
}

impl Table {
    /// Trilinear interpolation at t ∈ [0, 1]³ (the scalar reference of the bump step's
    /// eight-lane lookup, `bump::table_heights`).
    #[cfg(test)]
    pub fn eval(&self, t: Vec3) -> f32 {
        let n = self.n;
        let s = (t.clamp(Vec3::ZERO, Vec3::ONE)) * (n - 1) as f32;
        let i = s.floor().min(Vec3::splat((n - 2) as f32));
        let f = s - i;
        let (x, y, z) = (i.x as usize, i.y as usize, i.z as usize);
        let at = |a: usize, b: usize, c: usize| self.v[(c * n + b) * n + a];
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let c00 = lerp(at(x, y, z), at(x + 1, y, z), f.x);
        let c10 = lerp(at(x, y + 1, z), at(x + 1, y + 1, z), f.x);
        let c01 = lerp(at(x, y, z + 1), at(x + 1, y, z + 1), f.x);
        let c11 = lerp(at(x, y + 1, z + 1), at(x + 1, y + 1, z + 1), f.x);
        lerp(lerp(c00, c10, f.y), lerp(c01, c11, f.y), f.z)
    }
}

fn fig_name(scene: &Scene, fig: usize) -> String {
    match scene.figures.get(fig) {
        Some(f) if !f.name.is_empty() => format!("figure '{}'", f.name),
        _ => format!("figure #{}", fig + 1),
    }
}

/// A `RenderError::NaN` for the first height that is not finite, with its point
/// `(x[i], y[i], z[i])`.
pub(crate) fn check_finite(
    scene: &Scene,
    fig: usize,
    x: &[f32],
    y: &[f32],
    z: &[f32],
    v: &[f32],
) -> Result<(), RenderError> {
    // A branch-free pass first (vectorised), the search only when something is wrong.
    if v.iter().fold(true, |ok, h| ok & h.is_finite()) {
        return Ok(());
    }
    match v.iter().position(|h| !h.is_finite()) {
        None => Ok(()),
        Some(i) => Err(RenderError::NaN(format!(
            "the bump function of {} returned {} at t = ({}, {}, {})",
            fig_name(scene, fig),
            v[i],
            x[i],
            y[i],
            z[i]
        ))),
    }
}

/// Whether the bump step runs for figure `fig`.
fn bumps<'a>(
    scene: &'a Scene,
    textures: Option<&'a dyn TextureFns>,
    fig: usize,
) -> Option<(&'a TextureSpace, &'a dyn TextureFns)> {
    let tex = textures?;
    let ts = scene.figures.get(fig)?.texture.as_ref()?;
    (scene.flags.texture && tex.has_bump(fig)).then_some((ts, tex))
}

/// Builds the bump tables (in parallel, bands of z-slices claimed from a counter, one
/// `bump` batch per slice) and the per-figure footprints.
pub fn prepare(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    view: &View,
    threads: usize,
) -> Result<Prep, RenderError> {
    let mut prep = Prep::default();
    for fig in 0..scene.figures.len() {
        let table = match bumps(scene, textures, fig) {
            Some((ts, tex)) if ts.table_size.is_some() => {
                let n = ts.table_size.unwrap_or(DEFAULT_TABLE);
                if !(2..=MAX_TABLE).contains(&n) {
                    return Err(RenderError::BadSetting(format!(
                        "the bump table size {n} of {} is outside 2..{MAX_TABLE}",
                        fig_name(scene, fig)
                    )));
                }
                Some(build_table(scene, tex, fig, n as usize, threads)?)
            }
            _ => None,
        };
        prep.tables.push(table);
        let fp = match (scene.settings.footprint, bumps(scene, textures, fig)) {
            (Footprint::Figure, Some((ts, _))) => figure_footprint(scene, view, fig, ts),
            _ => None,
        };
        prep.footprint.push(fp);
    }
    Ok(prep)
}

fn build_table(
    scene: &Scene,
    tex: &dyn TextureFns,
    fig: usize,
    n: usize,
    threads: usize,
) -> Result<Table, RenderError> {
    let mut v = vec![0.0f32; n * n * n];
    let slices: Vec<Mutex<&mut [f32]>> = v.chunks_mut(n * n).map(Mutex::new).collect();
    let next = AtomicUsize::new(0);
    let errors: Mutex<Vec<(usize, RenderError)>> = Mutex::new(Vec::new());
    let step = 1.0 / (n - 1) as f32;
    let work = || {
        // One slice's points as columns (x fastest), filled once: only z changes per slice.
        let (mut xs, mut ys) = (Vec::with_capacity(n * n), Vec::with_capacity(n * n));
        for y in 0..n {
            for x in 0..n {
                xs.push(x as f32 * step);
                ys.push(y as f32 * step);
            }
        }
        let mut zs = vec![0.0f32; n * n];
        loop {
            let z = next.fetch_add(1, Ordering::Relaxed);
            if z >= n {
                break;
            }
            zs.fill(z as f32 * step);
            let Ok(mut out) = slices[z].lock() else { break };
            let r = tex
                .bump_soa(fig, &xs, &ys, &zs, &mut out)
                .map_err(RenderError::Texture)
                .and_then(|()| check_finite(scene, fig, &xs, &ys, &zs, &out));
            if let Err(e) = r {
                if let Ok(mut es) = errors.lock() {
                    es.push((z, e));
                }
                break;
            }
        }
    };
    let threads = if threads == 0 {
        crate::cores()
    } else {
        threads
    }
    .clamp(1, n);
    if threads == 1 {
        work();
    } else {
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(work);
            }
        });
    }
    drop(slices);
    let mut errors = errors.into_inner().unwrap_or_default();
    errors.sort_by_key(|e| e.0);
    if let Some((_, e)) = errors.into_iter().next() {
        return Err(e);
    }
    Ok(Table { n, v })
}

/// The report's per-figure estimate (§II-1.3): for each axis of the figure's initial frame,
/// the segment through the figure's centre across its extent is projected; if it spans A
/// pixels in x and B in y for a length dx, one pixel in x moves `dx·A/(A² + B²)` along that
/// axis and one pixel in y `dx·B/(A² + B²)`. The three components make DX and DY (initial
/// coordinates), returned mapped to world space. `None` (per-pixel footprint used instead)
/// when the figure is behind the eye or projects to nothing.
fn figure_footprint(
    scene: &Scene,
    view: &View,
    fig: usize,
    ts: &TextureSpace,
) -> Option<(Vec3, Vec3)> {
    let f = scene.figures.get(fig)?;
    let world_from_init: Affine3A = ts.init_from_world.inverse();
    if !world_from_init.is_finite() {
        return None;
    }
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for p in &f.mesh.positions {
        let q = ts.init_from_world.transform_point3(*p);
        if q.is_finite() {
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let c = (lo + hi) / 2.0;
    let (mut dx, mut dy) = (Vec3::ZERO, Vec3::ZERO);
    for axis in 0..3 {
        let len = hi[axis] - lo[axis];
        if len <= 0.0 {
            continue;
        }
        let (mut a, mut b) = (c, c);
        a[axis] = lo[axis];
        b[axis] = hi[axis];
        let (ca, cb) = (
            view.camera_from_world(world_from_init.transform_point3(a)),
            view.camera_from_world(world_from_init.transform_point3(b)),
        );
        if ca.z < view.near || cb.z < view.near {
            return None;
        }
        let d = view.raster_from_camera(cb) - view.raster_from_camera(ca);
        let (pa, pb) = (d.x.abs() as f32, d.y.abs() as f32);
        let den = pa * pa + pb * pb;
        if den > 0.0 {
            dx[axis] = len * pa / den;
            dy[axis] = len * pb / den;
        }
    }
    let (wx, wy) = (
        world_from_init.transform_vector3(dx),
        world_from_init.transform_vector3(dy),
    );
    (wx.is_finite() && wy.is_finite() && (wx != Vec3::ZERO || wy != Vec3::ZERO)).then_some((wx, wy))
}

/// Per-worker scratch of the texture pass.
#[derive(Default)]
pub struct Scratch {
    order: Vec<u32>,
    /// Per figure: where its fragments start in `order` (and the fill cursor).
    start: Vec<u32>,
    next: Vec<u32>,
    bump: bump::Scratch,
    io: Vec<ModCoulIo>,
}

/// The texture pass: bump (when `settexture` is on and the figure has a texture space and a
/// height function), then `MODIFCOUL` (when `setmodcoul` is on and the scene defines one).
/// Fragments are grouped by figure and each texture function is called once per figure per
/// band, with every fragment of that figure in the band.
pub fn texture_pass(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    surfs: &[Surf],
    prep: &Prep,
    frags: &mut [Frag],
    sc: &mut Scratch,
) -> Result<(), RenderError> {
    let Some(tex) = textures else {
        return Ok(());
    };
    let modcoul = scene.flags.modcoul && tex.has_modcoul();
    if !(scene.flags.texture || modcoul) || frags.is_empty() {
        return Ok(());
    }
    // The fragments grouped by figure, in band order within a figure: a counting sort
    // (figures are few; a comparison sort reading `fig` through the index cost 4 % of a
    // frame with several figures).
    let nfig = frags.iter().map(|f| f.fig as usize + 1).max().unwrap_or(0);
    sc.start.clear();
    sc.start.resize(nfig + 1, 0);
    for f in frags.iter() {
        sc.start[f.fig as usize + 1] += 1;
    }
    for k in 1..=nfig {
        sc.start[k] += sc.start[k - 1];
    }
    sc.order.clear();
    sc.order.resize(frags.len(), 0);
    sc.next.clear();
    sc.next.extend_from_slice(&sc.start[..nfig]);
    for (i, f) in frags.iter().enumerate() {
        let slot = &mut sc.next[f.fig as usize];
        sc.order[*slot as usize] = i as u32;
        *slot += 1;
    }
    for fig in 0..nfig {
        let run = &sc.order[sc.start[fig] as usize..sc.start[fig + 1] as usize];
        if run.is_empty() {
            continue;
        }
        if let Some((ts, tex)) = bumps(scene, textures, fig) {
            bump::bump_run(scene, surfs, prep, fig, ts, tex, run, frags, &mut sc.bump)?;
        }
        if modcoul && tex.modcoul_acts_on(fig) {
            modcoul_run(scene, tex, fig, run, frags, &mut sc.io)?;
        }
    }
    Ok(())
}

/// `MODIFCOUL` on one figure's fragments (SPEC §7.4): it may change colour, W, n and the
/// transparency parameters of each fragment. Inputs: `old_coord` = t (object coordinates —
/// the figure's world coordinates as drawn — when it has no texture space), `coord` = the
/// world point, `normal` = the unperturbed normal (facing the eye), the figure's colour, the
/// face's W and n, the figure's `settransp` values (0, 0, 0 when it has none: a fragment
/// that MODIFCOUL makes transparent without setting them is opaque, T = 0) and
/// `trans = figure has settransp`. The returned `trans` only counts while
/// `settransparency(true)`.
fn modcoul_run(
    scene: &Scene,
    tex: &dyn TextureFns,
    fig: usize,
    run: &[u32],
    frags: &mut [Frag],
    io: &mut Vec<ModCoulIo>,
) -> Result<(), RenderError> {
    io.clear();
    let has_transp = scene.figures.get(fig).is_some_and(|f| f.transp.is_some());
    io.extend(run.iter().map(|&i| {
        let f = &frags[i as usize];
        ModCoulIo {
            old_coord: f.t,
            coord: f.p,
            normal: f.n,
            color: f.color,
            w: f.w,
            n: f.nexp,
            tmin: f.tmin,
            tmax: f.tmax,
            m: f.m,
            trans: has_transp,
        }
    }));
    tex.modifcoul(fig, io).map_err(RenderError::Texture)?;
    let on = scene.flags.transparency;
    for (r, &i) in io.iter().zip(run) {
        let f = &mut frags[i as usize];
        f.color = r.color;
        f.w = r.w;
        f.nexp = r.n;
        f.tmin = r.tmin;
        f.tmax = r.tmax;
        f.m = r.m;
        f.trans = on && r.trans;
    }
    Ok(())
}

/// Tolerance within which a coordinate just outside [0, 1] counts as the box's face.
pub const FACE_TOLERANCE: f32 = 1e-4;

/// `wrap` of SPEC §7.1: values in [0, 1] (within the tolerance) are kept, others take their
/// fractional part.
#[inline]
pub fn wrap(v: f32) -> f32 {
    if (-FACE_TOLERANCE..=1.0 + FACE_TOLERANCE).contains(&v) {
        v.clamp(0.0, 1.0)
    } else if v.is_finite() {
        v - v.floor()
    } else {
        0.0
    }
}

/// A point's position in the figure's initial coordinates (where `init_text` was called).
#[inline]
pub fn init_point(ts: &TextureSpace, world: Vec3) -> Vec3 {
    ts.init_from_world.transform_point3(world)
}

/// `t = wrap((|p| − min) / E)` per axis, p in the figure's initial coordinates.
#[inline]
pub fn tex_coord_init(ts: &TextureSpace, p: Vec3) -> Vec3 {
    // Times the reciprocal, not divided, as the bump step's lanes do (a division per axis and
    // offset point cost them 1 ms a frame), so both map a point the same way.
    let q = (p.abs() - ts.min) * ts.extent.recip();
    Vec3::new(wrap(q.x), wrap(q.y), wrap(q.z))
}

/// t of a world point.
#[inline]
pub fn tex_coord(ts: &TextureSpace, world: Vec3) -> Vec3 {
    tex_coord_init(ts, init_point(ts, world))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_faces_and_repeats() {
        assert_eq!(wrap(0.0), 0.0);
        assert_eq!(wrap(1.0), 1.0);
        assert_eq!(wrap(1.00005), 1.0);
        assert_eq!(wrap(-0.00005), 0.0);
        assert!((wrap(1.25) - 0.25).abs() < 1e-6);
        assert!((wrap(-0.25) - 0.75).abs() < 1e-6);
        assert_eq!(wrap(f32::NAN), 0.0);
    }
}
