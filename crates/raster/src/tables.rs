//! What the texture pass prepares once per frame, before the bands: the `init_text2` bump
//! tables (report § ), filled in parallel z-slices by the pool, and the report's
//! per-figure pixel footprint (`bumpfootprint('figure')`, §II-1.3). Knows nothing about
//! fragments.

use crate::RenderError;
use crate::texspace::{check_finite, fig_name};
use crate::view::View;
use glam::{Affine3A, Vec3};
use soltex_scene::{Footprint, Scene, TextureFns, TextureSpace, pool};
use std::sync::Mutex;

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

/// Whether the bump step runs for figure `fig`.
pub(crate) fn bumps<'a>(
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
    let step = 1.0 / (n - 1) as f32;
    // Per worker: one slice's points as columns (x fastest), filled once: only z changes
    // per slice.
    let columns = || {
        let (mut xs, mut ys) = (Vec::with_capacity(n * n), Vec::with_capacity(n * n));
        for y in 0..n {
            for x in 0..n {
                xs.push(x as f32 * step);
                ys.push(y as f32 * step);
            }
        }
        (xs, ys, vec![0.0f32; n * n])
    };
    // The lowest failing slice's error is reported, whatever the thread count.
    pool::try_for_each(n, threads, columns, |(xs, ys, zs), z| {
        zs.fill(z as f32 * step);
        let mut out = slices[z].lock().unwrap_or_else(|p| p.into_inner());
        tex.bump_soa(fig, xs, ys, zs, &mut out)
            .map_err(RenderError::Texture)
            .and_then(|()| check_finite(scene, fig, xs, ys, zs, &out))
    })?;
    drop(slices);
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
