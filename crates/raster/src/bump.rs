//! The bump step of the texture pass (report Chapter II, SPEC §7.2), eight fragments at a
//! time in `wide::f32x8` lanes: the tangent frame U, V, the steps ΔU, ΔV, the texture
//! coordinates of the four offset points P ± ΔU·U, P ± ΔV·V, one structure-of-arrays height
//! call (`TextureFns::bump_soa`) per block of [`BLOCK`] fragments of one figure in a band,
//! then the perturbed normals. The lane code is compiled twice, for the baseline target and
//! with `avx2,fma` (picked at run time; measured no faster or slower than an SSE4.1 copy);
//! in the AVX2 copy the offsets and normals stages are bump/avx.rs's, on 256-bit registers
//! (the offsets with gathers).
//!
//! Lanes are independent (no operation mixes them, no fused multiply-add), so a fragment's
//! result does not depend on which lane or chunk it falls in, nor on which copy runs. The
//! formulas are SPEC §7.2's, with one rearrangement: the offset points are mapped to the
//! figure's initial coordinates as `M·P + M·(ΔU·U)` rather than `M·(P + ΔU·U)`, which rounds
//! differently from the scalar formulas by a few ulps (tested against them). The rare
//! degenerate cases — a tangent parallel to the normal, a cross product that cannot be
//! normalised, a perturbed normal that overflows — take a scalar path for the lanes concerned.

use crate::RenderError;
use crate::band::Frag;
use crate::setup::Surfs;
use crate::tables::{Prep, Table};
use crate::texspace::{FACE_TOLERANCE, K_RELIEF, box_side_in_world, check_finite};
use glam::{Affine3A, Vec3};
use soltex_noise::lanes;
use soltex_scene::{Scene, TextureFns, TextureSpace};
use wide::{f32x8, i32x8};

#[cfg(target_arch = "x86_64")]
mod avx;

/// Fragments per chunk (the lane count).
const L: usize = 8;

/// Three coordinates of eight vectors (also the fragment attributes' lanes, `attrs`).
#[derive(Clone, Copy)]
pub(crate) struct V3 {
    pub(crate) x: f32x8,
    pub(crate) y: f32x8,
    pub(crate) z: f32x8,
}

impl V3 {
    /// Per lane: `a` where `m` is set, else `b`.
    #[inline(always)]
    pub(crate) fn select(m: f32x8, a: V3, b: V3) -> V3 {
        V3 {
            x: m.select(a.x, b.x),
            y: m.select(a.y, b.y),
            z: m.select(a.z, b.z),
        }
    }

    #[inline(always)]
    pub(crate) fn splat(v: Vec3) -> V3 {
        V3 {
            x: f32x8::splat(v.x),
            y: f32x8::splat(v.y),
            z: f32x8::splat(v.z),
        }
    }

    /// Gathers `get(frag)` for the chunk's fragments.
    #[inline(always)]
    pub(crate) fn gather(frags: &[Frag], idx: &[usize; L], get: impl Fn(&Frag) -> Vec3) -> V3 {
        let (mut x, mut y, mut z) = ([0.0f32; L], [0.0f32; L], [0.0f32; L]);
        for (l, &i) in idx.iter().enumerate() {
            let v = get(&frags[i]);
            (x[l], y[l], z[l]) = (v.x, v.y, v.z);
        }
        V3 {
            x: f32x8::from(x),
            y: f32x8::from(y),
            z: f32x8::from(z),
        }
    }

    #[inline(always)]
    pub(crate) fn lane(&self, l: usize) -> Vec3 {
        Vec3::new(
            self.x.as_array()[l],
            self.y.as_array()[l],
            self.z.as_array()[l],
        )
    }

    #[inline(always)]
    pub(crate) fn set_lane(&mut self, l: usize, v: Vec3) {
        self.x.as_mut_array()[l] = v.x;
        self.y.as_mut_array()[l] = v.y;
        self.z.as_mut_array()[l] = v.z;
    }

    /// As `Vec3::dot`: (x·x' + y·y') + z·z'.
    #[inline(always)]
    pub(crate) fn dot(self, o: V3) -> f32x8 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// As `Vec3::cross`.
    #[inline(always)]
    pub(crate) fn cross(self, o: V3) -> V3 {
        V3 {
            x: self.y * o.z - o.y * self.z,
            y: self.z * o.x - o.z * self.x,
            z: self.x * o.y - o.x * self.y,
        }
    }

    #[inline(always)]
    pub(crate) fn scale(self, s: f32x8) -> V3 {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }

    /// Component by component (as `Vec3 * Vec3`).
    #[inline(always)]
    pub(crate) fn mul(self, o: V3) -> V3 {
        V3 {
            x: self.x * o.x,
            y: self.y * o.y,
            z: self.z * o.z,
        }
    }

    #[inline(always)]
    pub(crate) fn add(self, o: V3) -> V3 {
        V3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }

    #[inline(always)]
    pub(crate) fn sub(self, o: V3) -> V3 {
        V3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }

    /// As `Vec3::try_normalize`: `v · (1/|v|)`, and the mask of the lanes where that
    /// reciprocal is finite and positive (the others are left to the caller).
    #[inline(always)]
    pub(crate) fn try_normalize(self) -> (V3, f32x8) {
        let rcp = f32x8::ONE / self.dot(self).sqrt();
        let ok = finite(rcp) & rcp.simd_gt(f32x8::ZERO);
        (self.scale(rcp), ok)
    }
}

/// Lanes that are neither infinite nor NaN.
#[inline(always)]
pub(crate) fn finite(v: f32x8) -> f32x8 {
    v.abs().simd_lt(f32x8::splat(f32::INFINITY))
}

/// `texture::wrap` on eight lanes (`ROUND`: compiled with SSE4.1, see `lanes::floor_in`).
#[inline(always)]
fn wrap<const ROUND: bool>(v: f32x8) -> f32x8 {
    let inside =
        v.simd_ge(f32x8::splat(-FACE_TOLERANCE)) & v.simd_le(f32x8::splat(1.0 + FACE_TOLERANCE));
    let kept = || v.max(f32x8::ZERO).min(f32x8::ONE);
    let fin = finite(v);
    // The usual cases take one path for all eight lanes (the same bits as the general one).
    if inside.all() {
        return kept();
    }
    let frac = v - lanes::floor_in::<ROUND>(v);
    if !inside.any() && fin.all() {
        return frac;
    }
    inside.select(kept(), fin.select(frac, f32x8::ZERO))
}

/// `texture::wrap` on eight lanes with `f32::clamp`'s comparisons (−0 stays −0), for
/// [`TexMap::tex_coord`]. A function, not a closure: a closure is compiled on its own, without
/// the AVX2 copy's features.
#[inline(always)]
fn clamp_wrap(v: f32x8) -> f32x8 {
    let kept = v
        .simd_lt(f32x8::ZERO)
        .select(f32x8::ZERO, v.simd_gt(f32x8::ONE).select(f32x8::ONE, v));
    let inside =
        v.simd_ge(f32x8::splat(-FACE_TOLERANCE)) & v.simd_le(f32x8::splat(1.0 + FACE_TOLERANCE));
    if inside.all() {
        return kept;
    }
    let frac = v - lanes::floor_in::<false>(v);
    inside.select(kept, finite(v).select(frac, f32x8::ZERO))
}

/// The texture space's map from world points to texture coordinates, in lanes.
pub(crate) struct TexMap {
    cols: [V3; 3],
    translation: V3,
    min: V3,
    /// 1 / extent, per axis (as `texture::tex_coord_init` multiplies).
    inv_extent: V3,
}

impl TexMap {
    pub(crate) fn new(ts: &TextureSpace) -> TexMap {
        let m: Affine3A = ts.init_from_world;
        TexMap {
            cols: [
                V3::splat(m.matrix3.x_axis.into()),
                V3::splat(m.matrix3.y_axis.into()),
                V3::splat(m.matrix3.z_axis.into()),
            ],
            translation: V3::splat(m.translation.into()),
            min: V3::splat(ts.min),
            inv_extent: V3::splat(ts.extent.recip()),
        }
    }

    /// `texture::tex_coord_init` of eight points in the figure's initial coordinates.
    #[inline(always)]
    fn coord<const ROUND: bool>(&self, q: V3) -> V3 {
        V3 {
            x: wrap::<ROUND>((q.x.abs() - self.min.x) * self.inv_extent.x),
            y: wrap::<ROUND>((q.y.abs() - self.min.y) * self.inv_extent.y),
            z: wrap::<ROUND>((q.z.abs() - self.min.z) * self.inv_extent.z),
        }
    }

    /// `texture::tex_coord` of eight world points, the same bits (signed zeros included):
    /// glam's affine map `((a·x + b·y) + c·z) + t`, then `wrap` with `f32::clamp`'s
    /// comparisons (the bump step's [`wrap`] may turn −0 into +0, which its heights ignore).
    /// The material pass's AVX2 copy has its own on 256-bit registers (passes/avx.rs's
    /// `TexMap`), tested against this one.
    #[inline(always)]
    pub(crate) fn tex_coord(&self, p: V3) -> V3 {
        let q = self.point(p);
        V3 {
            x: clamp_wrap((q.x.abs() - self.min.x) * self.inv_extent.x),
            y: clamp_wrap((q.y.abs() - self.min.y) * self.inv_extent.y),
            z: clamp_wrap((q.z.abs() - self.min.z) * self.inv_extent.z),
        }
    }

    /// The linear part of the map (for displacements).
    #[inline(always)]
    fn vector(&self, v: V3) -> V3 {
        let [a, b, c] = self.cols;
        a.scale(v.x).add(b.scale(v.y)).add(c.scale(v.z))
    }

    /// The affine map (as glam applies it).
    #[inline(always)]
    fn point(&self, p: V3) -> V3 {
        self.vector(p).add(self.translation)
    }
}

/// What a chunk keeps between the height call and the normals.
struct Chunk {
    n: V3,
    u: V3,
    v: V3,
    du: f32x8,
    dv: f32x8,
}

/// Per-worker scratch of the bump step.
#[derive(Default)]
pub struct Scratch {
    /// The offset points' texture coordinates, chunk by chunk: chunk c's four offsets
    /// (+U, −U, +V, −V) are at `32c + 8k + lane`.
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    heights: Vec<f32>,
    chunks: Vec<Chunk>,
    /// Whether the last normals stage found every height finite.
    finite: bool,
}

/// What every chunk of one run shares.
#[derive(Clone, Copy)]
struct Run<'a> {
    surfs: &'a Surfs<'a>,
    run: &'a [u32],
    /// The per-figure footprint (DX, DY), else the fragments' own derivatives.
    footprint: Option<(Vec3, Vec3)>,
    map: &'a TexMap,
    /// Step bounds, in world units.
    dmin: f32x8,
    dmax: f32x8,
    /// The relief constant k (world units).
    k: f32x8,
}

/// What bumping one figure's fragments reads: the frame's tables, the figure and its height
/// function.
#[derive(Clone, Copy)]
pub struct Ctx<'a> {
    pub scene: &'a Scene,
    pub surfs: &'a Surfs<'a>,
    pub prep: &'a Prep,
    pub fig: usize,
    pub ts: &'a TextureSpace,
    pub tex: &'a dyn TextureFns,
}

/// Normal perturbation of the figure's fragments `run` (indices into `frags`).
pub fn bump_run(
    cx: &Ctx,
    run: &[u32],
    frags: &mut [Frag],
    sc: &mut Scratch,
) -> Result<(), RenderError> {
    let Ctx {
        scene,
        surfs,
        prep,
        fig,
        ts,
        tex,
    } = *cx;
    if run.is_empty() {
        return Ok(());
    }
    let scale = box_side_in_world(ts);
    let map = TexMap::new(ts);
    let r = Run {
        surfs,
        run,
        footprint: prep.footprint_of(fig),
        map: &map,
        // Steps are kept within [1e-6, 1]·(largest box side): never zero, never across the
        // box.
        dmin: f32x8::splat(1e-6 * scale),
        dmax: f32x8::splat(scale),
        k: f32x8::splat(K_RELIEF * scale),
    };
    // Blocks of BLOCK fragments: the points, heights and frames of a block stay in the
    // first-level cache between the three steps.
    for block in run.chunks(BLOCK) {
        let r = Run { run: block, ..r };
        dispatch(&r, frags, sc, Stage::Offsets);
        match prep.table_of(fig) {
            Some(table) => {
                dispatch(&r, frags, sc, Stage::Table(table));
                dispatch(&r, frags, sc, Stage::Normals);
            }
            None => {
                tex.bump_soa(fig, &sc.x, &sc.y, &sc.z, &mut sc.heights)
                    .map_err(RenderError::Texture)?;
                // The normals stage notes whether every height was finite; the first that is
                // not is then reported (the render stops: the normals written are dropped).
                dispatch(&r, frags, sc, Stage::Normals);
                if !sc.finite {
                    check_finite(scene, fig, &sc.x, &sc.y, &sc.z, &sc.heights)?;
                }
            }
        }
    }
    Ok(())
}

/// Fragments per height call: 128 fragments = 512 points (eight of the compiled code's
/// batches), 8 KiB of heights and 24 KiB of coordinates.
pub(crate) const BLOCK: usize = 128;

#[derive(Clone, Copy)]
enum Stage<'t> {
    Offsets,
    /// The heights from an `init_text2` table.
    Table(&'t Table),
    Normals,
}

/// Runs a stage in the AVX2 copy when the CPU has it (the same results: no fused
/// multiply-add is introduced, every operation rounds as in the baseline copy).
fn dispatch(r: &Run, frags: &mut [Frag], sc: &mut Scratch, stage: Stage) {
    #[cfg(target_arch = "x86_64")]
    if lanes::Isa::avx2() {
        // Safety: the CPU supports avx2 and fma (checked just above).
        return unsafe { stage_avx2(r, frags, sc, stage) };
    }
    stage_body::<false>(r, frags, sc, stage)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn stage_avx2(r: &Run, frags: &mut [Frag], sc: &mut Scratch, stage: Stage) {
    stage_body::<true>(r, frags, sc, stage)
}

#[inline(always)]
fn stage_body<const ROUND: bool>(r: &Run, frags: &mut [Frag], sc: &mut Scratch, stage: Stage) {
    match stage {
        // The AVX2 copy's offsets on 256-bit registers (bump/avx.rs, the same bits).
        #[cfg(target_arch = "x86_64")]
        // Safety: the `ROUND` copy runs only inside `stage_avx2`, on a CPU with AVX2.
        Stage::Offsets if ROUND => unsafe { avx::offsets(r, frags, sc) },
        Stage::Offsets => offsets::<ROUND>(r, frags, sc),
        Stage::Table(t) => table_heights::<ROUND>(t, sc),
        // The AVX2 copy's normals on 256-bit registers (bump/avx.rs, the same bits).
        #[cfg(target_arch = "x86_64")]
        // Safety: as the offsets.
        Stage::Normals if ROUND => sc.finite = unsafe { avx::normals(r, frags, sc) },
        Stage::Normals => sc.finite = normals(r, frags, sc),
    }
}

/// `Table::eval` of every offset point, eight at a time: the cell and weights in lanes (the
/// scalar code's operations in its order, so the same bits), the eight corners read per lane.
#[inline(always)]
fn table_heights<const ROUND: bool>(t: &Table, sc: &mut Scratch) {
    let n = t.n;
    let last = f32x8::splat((n - 1) as f32);
    let top = f32x8::splat((n - 2) as f32);
    let cell = |c: &[f32]| {
        let s = f32x8::from(c).max(f32x8::ZERO).min(f32x8::ONE) * last;
        let i = lanes::floor_in::<ROUND>(s).min(top);
        (i, s - i)
    };
    let lerp = |a: f32x8, b: f32x8, w: f32x8| a + (b - a) * w;
    for k in (0..sc.heights.len()).step_by(L) {
        let (ix, fx) = cell(&sc.x[k..k + L]);
        let (iy, fy) = cell(&sc.y[k..k + L]);
        let (iz, fz) = cell(&sc.z[k..k + L]);
        // The cell's first corner, in i32 lanes (n ≤ MAX_TABLE, so n³ < 2³¹; the cells are
        // whole numbers in 0..=n−2, exact in f32).
        let ni = i32x8::splat(n as i32);
        let base = ((iz.trunc_int() * ni + iy.trunc_int()) * ni + ix.trunc_int()).to_array();
        let base: [usize; L] = base.map(|b| b.max(0) as usize);
        // Cells are in 0..=n−2 on each axis (clamped above), so every corner is in the table
        // and `inside` holds; the checked path keeps a broken invariant a zero, not a panic.
        // Each corner's eight lanes are built from loaded scalars directly.
        let (row, slice) = (n, n * n);
        let far = slice + row + 1;
        let inside = base.iter().all(|&b| b + far < t.v.len());
        let corner = |o: usize| {
            f32x8::new(std::array::from_fn(|l| {
                if inside {
                    // Safety: base[l] + o ≤ base[l] + far < len, checked for the chunk above.
                    unsafe { *t.v.get_unchecked(base[l] + o) }
                } else {
                    t.v.get(base[l] + o).copied().unwrap_or(0.0)
                }
            }))
        };
        let c = [
            corner(0),
            corner(1),
            corner(row),
            corner(row + 1),
            corner(slice),
            corner(slice + 1),
            corner(slice + row),
            corner(slice + row + 1),
        ];
        let c00 = lerp(c[0], c[1], fx);
        let c10 = lerp(c[2], c[3], fx);
        let c01 = lerp(c[4], c[5], fx);
        let c11 = lerp(c[6], c[7], fx);
        let h = lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz);
        sc.heights[k..k + L].copy_from_slice(h.as_array());
    }
}

/// The tangent frames, steps and the four offset points' texture coordinates of every chunk.
#[inline(always)]
fn offsets<const ROUND: bool>(r: &Run, frags: &[Frag], sc: &mut Scratch) {
    let run = r.run;
    let nchunks = run.len().div_ceil(L);
    let npts = nchunks * 4 * L;
    for col in [&mut sc.x, &mut sc.y, &mut sc.z, &mut sc.heights] {
        // Every element is written before it is read: only the length matters.
        col.resize(npts, 0.0);
    }
    sc.chunks.clear();
    for c in 0..nchunks {
        // The chunk's fragments; a short last chunk repeats its last fragment.
        let idx: [usize; L] = std::array::from_fn(|l| run[(c * L + l).min(run.len() - 1)] as usize);
        let p = V3::gather(frags, &idx, |f| f.p);
        let n = V3::gather(frags, &idx, |f| f.n);
        let dpdx = V3::gather(frags, &idx, |f| f.dpdx);
        let (dx, dy) = match r.footprint {
            Some((a, b)) => (V3::splat(a), V3::splat(b)),
            None => (dpdx, V3::gather(frags, &idx, |f| f.dpdy)),
        };
        // The tangent Dp: dP/dx when usable, else a triangle edge.
        let mut dp = dpdx;
        let mut cr = dp.cross(n);
        let d2 = dp.dot(dp);
        let unusable = cr
            .dot(cr)
            .simd_le(f32x8::splat(1e-12) * d2.max(f32x8::splat(f32::MIN_POSITIVE)))
            | (dp.x.simd_eq(f32x8::ZERO) & dp.y.simd_eq(f32x8::ZERO) & dp.z.simd_eq(f32x8::ZERO));
        if unusable.any() {
            let m = unusable.to_array();
            for l in (0..L).filter(|&l| m[l] != 0.0) {
                let e1 = r
                    .surfs
                    .get(frags[idx[l]].surf as usize)
                    .map_or(Vec3::ZERO, |s| s.e1);
                dp.set_lane(l, e1);
            }
            cr = dp.cross(n);
        }
        // Report §II-1.1: U = normalize(Dp × N), V = N × U; any perpendicular when Dp × N
        // cannot be normalised.
        let (mut u, ok) = cr.try_normalize();
        if !ok.all() {
            let m = ok.to_array();
            for l in (0..L).filter(|&l| m[l] == 0.0) {
                u.set_lane(l, n.lane(l).any_orthonormal_vector());
            }
        }
        let v = n.cross(u);
        // Steps: twice the distance between two pixels, measured on the surface along U and
        // V (report §II-1.3), from the per-pixel derivatives or the per-figure estimate.
        let step = |a: V3| {
            let (ex, ey) = (dx.dot(a), dy.dot(a));
            let d = f32x8::splat(2.0) * (ex * ex + ey * ey).sqrt();
            finite(d).select(d.max(r.dmin).min(r.dmax), r.dmax)
        };
        let (du, dv) = (step(u), step(v));
        // P ± ΔU·U, P ± ΔV·V in the figure's initial coordinates: P mapped once, the
        // displacements through the linear part.
        let q = r.map.point(p);
        let (qu, qv) = (r.map.vector(u.scale(du)), r.map.vector(v.scale(dv)));
        for (k, q) in [q.add(qu), q.sub(qu), q.add(qv), q.sub(qv)]
            .into_iter()
            .enumerate()
        {
            let t = r.map.coord::<ROUND>(q);
            let at = (4 * c + k) * L;
            sc.x[at..at + L].copy_from_slice(t.x.as_array());
            sc.y[at..at + L].copy_from_slice(t.y.as_array());
            sc.z[at..at + L].copy_from_slice(t.z.as_array());
        }
        sc.chunks.push(Chunk { n, u, v, du, dv });
    }
}

/// The perturbed normals from the heights (report §II-1.2); whether every height is finite.
#[inline(always)]
fn normals(r: &Run, frags: &mut [Frag], sc: &Scratch) -> bool {
    let run = r.run;
    let two = f32x8::splat(2.0);
    for (c, ch) in sc.chunks.iter().enumerate() {
        let h = |j: usize| {
            let at = (4 * c + j) * L;
            f32x8::from(&sc.heights[at..at + L])
        };
        // Central differences along U and V.
        let fu = (h(0) - h(1)) / (two * ch.du);
        let fv = (h(2) - h(3)) / (two * ch.dv);
        let g = ch.u.scale(fu).add(ch.v.scale(fv));
        let d = ch.n.sub(g.scale(r.k));
        let (ns, ok) = d.try_normalize();
        let m = ok.to_array();
        for l in 0..L.min(run.len() - c * L) {
            let f = &mut frags[run[c * L + l] as usize];
            f.ns = if m[l] != 0.0 {
                ns.lane(l)
            } else {
                steep(g.lane(l), d.lane(l), f.n)
            };
        }
    }
    sc.heights.iter().fold(true, |ok, h| ok & h.is_finite())
}

/// A lane whose tilted normal `d = n − k·g` cannot be normalised (it overflowed): the limit
/// of an infinitely steep relief is the tangent −g (n itself when there is no tilt).
#[inline(never)]
fn steep(g: Vec3, d: Vec3, n: Vec3) -> Vec3 {
    (-g).try_normalize()
        .filter(|_| d != Vec3::ZERO)
        .unwrap_or(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texspace::{tex_coord, wrap as wrap1};
    use glam::Quat;

    /// Fragments with varied frames, among them the degenerate ones the scalar paths serve:
    /// dP/dx zero, dP/dx along the normal, a normal with no usable tangent.
    fn fragments(n: usize) -> Vec<Frag> {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        (0..n)
            .map(|i| {
                let p = Vec3::new(next(), next(), next()) * 50.0;
                let nrm = Vec3::new(next(), next(), next() + 0.1).normalize();
                let mut dpdx = Vec3::new(next(), next(), next()) * 0.3;
                let dpdy = Vec3::new(next(), next(), next()) * 0.3;
                match i % 11 {
                    3 => dpdx = Vec3::ZERO,
                    7 => dpdx = nrm * 0.2,
                    _ => {}
                }
                Frag {
                    p,
                    n: nrm,
                    dpdx,
                    dpdy,
                    surf: u32::MAX,
                    ..Frag::default()
                }
            })
            .collect()
    }

    fn space() -> TextureSpace {
        TextureSpace {
            min: Vec3::new(-10.0, -20.0, 0.0),
            extent: Vec3::new(30.0, 25.0, 40.0),
            init_from_world: Affine3A::from_scale_rotation_translation(
                Vec3::new(1.5, 0.8, 1.1),
                Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1),
                Vec3::new(3.0, -4.0, 7.0),
            ),
            table_size: None,
        }
    }

    fn height(t: Vec3) -> f32 {
        (9.0 * t.x).sin() + t.y * t.z
    }

    /// Runs the offsets and normals of one block in the copy `avx2` (baseline when false).
    fn run_copy(frags: &mut [Frag], run: &[u32], ts: &TextureSpace, avx2: bool) -> Scratch {
        run_copy_with(frags, run, ts, avx2, None)
    }

    fn run_copy_with(
        frags: &mut [Frag],
        run: &[u32],
        ts: &TextureSpace,
        avx2: bool,
        footprint: Option<(Vec3, Vec3)>,
    ) -> Scratch {
        let map = TexMap::new(ts);
        let scale = box_side_in_world(ts);
        let r = Run {
            surfs: &Surfs::default(),
            run,
            footprint,
            map: &map,
            dmin: f32x8::splat(1e-6 * scale),
            dmax: f32x8::splat(scale),
            k: f32x8::splat(K_RELIEF * scale),
        };
        let mut sc = Scratch::default();
        let stage = |frags: &mut [Frag], sc: &mut Scratch, st: Stage| {
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                // Safety: the caller checked lanes::Isa::avx2().
                return unsafe { stage_avx2(&r, frags, sc, st) };
            }
            stage_body::<false>(&r, frags, sc, st)
        };
        stage(frags, &mut sc, Stage::Offsets);
        for i in 0..sc.heights.len() {
            sc.heights[i] = height(Vec3::new(sc.x[i], sc.y[i], sc.z[i]));
        }
        stage(frags, &mut sc, Stage::Normals);
        sc
    }

    #[test]
    fn table_lanes_are_the_scalar_trilinear_lookup() {
        let n = 5;
        let v: Vec<f32> = (0..n * n * n)
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect();
        let t = Table { n, v };
        let mut sc = Scratch::default();
        let mut pts = vec![
            Vec3::ZERO,
            Vec3::ONE,
            Vec3::new(1.0, 0.0, 0.5),
            Vec3::new(0.25, 0.75, 0.999_999),
            Vec3::new(-0.5, 1.5, 0.5), // clamped
        ];
        let mut seed = 7u32;
        for _ in 0..203 {
            let mut r = || {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (seed >> 8) as f32 / (1u32 << 24) as f32
            };
            pts.push(Vec3::new(r(), r(), r()));
        }
        pts.truncate(pts.len() / L * L);
        sc.x = pts.iter().map(|p| p.x).collect();
        sc.y = pts.iter().map(|p| p.y).collect();
        sc.z = pts.iter().map(|p| p.z).collect();
        sc.heights = vec![0.0; pts.len()];
        for round in [false, true] {
            if round {
                if !lanes::Isa::avx2() {
                    continue;
                }
                #[cfg(target_arch = "x86_64")]
                {
                    #[target_feature(enable = "avx2,fma")]
                    unsafe fn go(t: &Table, sc: &mut Scratch) {
                        table_heights::<true>(t, sc)
                    }
                    // Safety: the CPU has avx2 and fma (just checked).
                    unsafe { go(&t, &mut sc) };
                }
            } else {
                table_heights::<false>(&t, &mut sc);
            }
            for (p, h) in pts.iter().zip(&sc.heights) {
                assert_eq!(h.to_bits(), t.eval(*p).to_bits(), "at {p:?}");
            }
        }
    }

    #[test]
    fn avx2_copy_gives_the_same_bits_as_the_baseline() {
        if !lanes::Isa::avx2() {
            return; // Nothing to compare on this CPU.
        }
        let ts = space();
        // Points spread in and far out of the box (chunks of mixed wraps), points near its
        // centre (chunks wholly inside), a short last chunk; each with the fragments' own
        // derivatives and with a per-figure footprint.
        let mut sets = vec![fragments(101), fragments(1003)];
        let mut near = fragments(517);
        let centre = ts
            .init_from_world
            .inverse()
            .transform_point3(ts.min + ts.extent * 0.5);
        for f in &mut near {
            f.p = centre + f.p * 0.05;
        }
        sets.push(near);
        let mut huge = fragments(64);
        for (i, f) in huge.iter_mut().enumerate() {
            f.p *= [1e6, 1e30, f32::INFINITY, 1.0][i % 4];
        }
        sets.push(huge);
        let foot = Some((Vec3::new(0.3, -0.1, 0.2), Vec3::new(-0.05, 0.25, 0.1)));
        for base in sets {
            for footprint in [None, foot] {
                let run: Vec<u32> = (0..base.len() as u32).rev().collect();
                let (mut a, mut b) = (base.clone(), base.clone());
                let (sa, sb) = (
                    run_copy_with(&mut a, &run, &ts, false, footprint),
                    run_copy_with(&mut b, &run, &ts, true, footprint),
                );
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&sa.x), bits(&sb.x));
                assert_eq!(bits(&sa.y), bits(&sb.y));
                assert_eq!(bits(&sa.z), bits(&sb.z));
                for (fa, fb) in a.iter().zip(&b) {
                    assert_eq!(
                        fa.ns.to_array().map(f32::to_bits),
                        fb.ns.to_array().map(f32::to_bits)
                    );
                }
            }
        }
    }

    /// The normals stage of the two copies on heights that make the tilted normal overflow
    /// (the scalar path of the steep lanes), that are NaN or infinite (the `finite` flag), or
    /// ordinary, chunk by chunk mixed: the same normals bit for bit, the same flag.
    #[test]
    fn normals_copies_agree_on_extreme_heights() {
        if !lanes::Isa::avx2() {
            return; // Nothing to compare on this CPU.
        }
        let ts = space();
        let map = TexMap::new(&ts);
        let scale = box_side_in_world(&ts);
        let base = fragments(203);
        let run: Vec<u32> = (0..base.len() as u32).collect();
        let r = Run {
            surfs: &Surfs::default(),
            run: &run,
            footprint: None,
            map: &map,
            dmin: f32x8::splat(1e-6 * scale),
            dmax: f32x8::splat(scale),
            k: f32x8::splat(K_RELIEF * scale),
        };
        let extreme = [
            3.0e38f32,
            -3.0e38,
            f32::MAX,
            f32::MIN,
            1e30,
            0.0,
            -0.0,
            0.25,
        ];
        for pattern in 0..4 {
            let (mut a, mut b) = (base.clone(), base.clone());
            let mut sa = Scratch::default();
            stage_body::<false>(&r, &mut a, &mut sa, Stage::Offsets);
            for (i, h) in sa.heights.iter_mut().enumerate() {
                *h = match pattern {
                    0 => extreme[(i * 7 + i / 5) % extreme.len()],
                    1 => (i as f32 * 0.37).sin(),
                    2 if i == 150 => f32::NAN,
                    3 if i == 611 => f32::NEG_INFINITY,
                    _ => extreme[i % 3],
                };
            }
            let mut sb = Scratch {
                x: sa.x.clone(),
                y: sa.y.clone(),
                z: sa.z.clone(),
                heights: sa.heights.clone(),
                chunks: Vec::new(),
                finite: false,
            };
            sb.chunks = sa
                .chunks
                .iter()
                .map(|c| Chunk {
                    n: c.n,
                    u: c.u,
                    v: c.v,
                    du: c.du,
                    dv: c.dv,
                })
                .collect();
            stage_body::<false>(&r, &mut a, &mut sa, Stage::Normals);
            // Safety: the CPU has AVX2 (checked above).
            unsafe { stage_avx2(&r, &mut b, &mut sb, Stage::Normals) };
            assert_eq!(sa.finite, pattern < 2, "pattern {pattern}");
            assert_eq!(sb.finite, sa.finite, "pattern {pattern}");
            let mut steep = 0;
            for (fa, fb) in a.iter().zip(&b) {
                assert_eq!(
                    fa.ns.to_array().map(f32::to_bits),
                    fb.ns.to_array().map(f32::to_bits),
                    "pattern {pattern}"
                );
                // An overflowing lane keeps its normal (`steep`): nothing else gives n exactly.
                steep += usize::from(fa.ns == fa.n);
            }
            // The overflowing pattern sends lanes through the scalar path, the others not.
            assert_eq!(
                steep > 0,
                pattern != 1,
                "pattern {pattern}: {steep} steep lanes"
            );
        }
    }

    /// Against SPEC §7.2 written out per fragment with glam (the scalar formulas).
    #[test]
    fn lanes_agree_with_the_scalar_formulas() {
        let ts = space();
        let mut frags = fragments(77);
        let run: Vec<u32> = (0..frags.len() as u32).collect();
        let before = frags.clone();
        run_copy(&mut frags, &run, &ts, false);
        let scale = box_side_in_world(&ts);
        let k = K_RELIEF * scale;
        for (f, g) in before.iter().zip(&frags) {
            let n = f.n;
            let mut dp = f.dpdx;
            if dp.cross(n).length_squared() <= 1e-12 * dp.length_squared().max(f32::MIN_POSITIVE)
                || dp == Vec3::ZERO
            {
                dp = Vec3::ZERO; // No surface table here: the edge fallback is zero too.
            }
            let u = dp
                .cross(n)
                .try_normalize()
                .unwrap_or_else(|| n.any_orthonormal_vector());
            let v = n.cross(u);
            let foot = |a: Vec3| {
                let d = 2.0 * (f.dpdx.dot(a).powi(2) + f.dpdy.dot(a).powi(2)).sqrt();
                d.clamp(1e-6 * scale, scale)
            };
            let (du, dv) = (foot(u), foot(v));
            let h = |q: Vec3| height(tex_coord(&ts, q));
            let fu = (h(f.p + u * du) - h(f.p - u * du)) / (2.0 * du);
            let fv = (h(f.p + v * dv) - h(f.p - v * dv)) / (2.0 * dv);
            let want = (n - k * (u * fu + v * fv)).normalize();
            assert!(
                (g.ns - want).length() < 2e-4,
                "{:?} vs {want:?} at {:?}",
                g.ns,
                f.p
            );
        }
    }

    /// The material pass's t in lanes is `tex_coord`, bit for bit: ordinary points, points on and just outside the box's faces, far
    /// outside it, non-finite ones, coordinates that underflow to −0 (a huge extent), and a
    /// chunk wholly inside the box.
    #[test]
    fn lane_tex_coord_is_the_scalar_one() {
        let mut spaces = vec![space()];
        spaces.push(TextureSpace {
            min: Vec3::new(1.0, 0.0, -3.0),
            extent: Vec3::new(1e38, 1.0, 2.0),
            init_from_world: Affine3A::IDENTITY,
            table_size: None,
        });
        let mut pts: Vec<Vec3> = fragments(96).iter().map(|f| f.p).collect();
        let below = 1.0f32 - f32::EPSILON / 2.0;
        pts.extend([
            Vec3::new(1.0, 0.0, 3.0),
            Vec3::new(below, -0.0, -3.0),
            Vec3::new(-below, 1.0, 5.0),
            Vec3::new(1.0, 1.0001, 1.0002),
            Vec3::new(f32::NAN, f32::INFINITY, -1e30),
            Vec3::new(-10.0, -20.0, 40.0),
            Vec3::new(20.0, 5.0, 40.0002),
            Vec3::new(1e-30, -0.99999, 3.0001),
        ]);
        // A chunk wholly inside the first box (the wraps' fast path).
        let ts0 = space();
        let centre = ts0
            .init_from_world
            .inverse()
            .transform_point3(ts0.min + ts0.extent * 0.5);
        pts.extend((0..L).map(|l| centre + Vec3::new(l as f32, -(l as f32), 0.5 * l as f32)));
        for ts in &spaces {
            let map = TexMap::new(ts);
            for c in pts.chunks(L) {
                let idx: [usize; L] = std::array::from_fn(|l| l.min(c.len() - 1));
                let lanes = V3::gather(
                    &c.iter()
                        .map(|&p| Frag {
                            p,
                            ..Frag::default()
                        })
                        .collect::<Vec<_>>(),
                    &idx,
                    |f| f.p,
                );
                let t = map.tex_coord(lanes);
                for (l, &p) in c.iter().enumerate() {
                    let (a, b) = (t.lane(l).to_array(), tex_coord(ts, p).to_array());
                    assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "at {p:?}");
                }
            }
        }
    }

    #[test]
    fn lanes_floor_and_wrap_match_scalar() {
        let vals = [
            -3.5f32,
            -1.0,
            -0.99999994,
            -1e-4,
            -1.5e-4,
            -0.0,
            0.0,
            0.25,
            0.9999,
            1.0,
            1.00005,
            1.0002,
            2.75,
            8_388_607.5,
            16_777_216.0,
            -8_388_609.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e30,
            -1e30,
            7.0,
            -7.0,
            3.0e-8,
        ];
        // Mixed chunks, and chunks wholly inside [0, 1] or wholly outside (the fast paths).
        let inside = [0.0f32, 0.1, 0.5, 1.0, 1.00005, -0.00005, 0.75, 0.999];
        let outside = [1.5f32, -0.5, 3.25, -7.75, 2.0, 1.0002, 100.5, -0.0002];
        for w in vals.chunks(L).chain([&inside[..], &outside[..]]) {
            let mut a = [0.0f32; L];
            a[..w.len()].copy_from_slice(w);
            let v = f32x8::from(a);
            let (fl, wr) = (lanes::floor(v).to_array(), wrap::<false>(v).to_array());
            for l in 0..w.len() {
                let s = a[l];
                if s.is_finite() {
                    assert_eq!(fl[l], s.floor(), "floor({s})");
                }
                // Equal values (the lanes may turn −0 into +0).
                assert_eq!(wr[l], wrap1(s), "wrap({s})");
            }
        }
    }
}
