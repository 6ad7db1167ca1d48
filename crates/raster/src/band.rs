//! One band of rows: visibility sampling of the band's triangles into per-pixel fragment
//! lists, then per-fragment attribute setup (world point, normal, screen-space derivatives).
//! Knows nothing about lighting, texture functions or compositing (see `passes`).
//!
//! Sampling: `n × n` samples per pixel on a regular grid at `((i + ½)/n, (j + ½)/n)`; sample
//! `j·n + i` is bit `j·n + i` of a fragment's 64-bit coverage mask (n ≤ 8).
//!
//! Surfaces come in two classes. *Opaque* surfaces go through a per-sample depth buffer and
//! only the nearest owns a sample, ties broken by (depth, figure, triangle) — the surface
//! index. *Layer* surfaces (those that may be transparent: a `settransp` figure while
//! transparency is on, or every figure when `MODIFCOUL` may switch transparency per fragment)
//! keep every sample they cover in front of the nearest opaque one. The composite re-sorts
//! them per sample by the exact depth at the sample, so the result never depends on the order
//! in which triangles were drawn.
//!
//! Attributes are evaluated once per fragment at the centroid of its covered samples (inside
//! the triangle because triangles are convex; a full pixel's centroid is its centre), by
//! intersecting the ray through that raster point with the triangle's plane — exact
//! perspective-correct interpolation — and interpolating the vertex normals barycentrically.
//! dP/dx and dP/dy are the analytic derivatives of that ray–plane intersection. They are
//! computed eight fragments at a time by `attrs`, whose lanes give the bits of the scalar
//! [`fragment`] (its reference, and its path for the rare fragments).
//!
//! **A pixel is a function of its absolute coordinates only.** A band is a rectangle of the
//! full frame (rows of the rendered region, its columns only); every sample position, span
//! end, ownership decision and attribute is computed from absolute raster coordinates and
//! the triangle's own equations — nothing is stepped from the band's, the region's or a
//! span's start, and no state survives from one band to the next — so the fragments of a
//! pixel do not depend on the band height, the region or which worker ran the band.
//!
//! Memory: a band's lists grow with the scene's depth complexity (transparent layers keep
//! every surface in front of the opaque one), which no estimate bounds. Their growth beyond
//! the worker's share of the render's estimate is charged to the run's budget ([`Growth`]) as
//! they grow — after each layer triangle, and before the fragments are made — so a scene too
//! deep for `--max-memory` fails instead of allocating.

use crate::region::Region;
use crate::setup::{Piece, ScreenTri, Setup, Surf, inside};
use crate::view::View;
use glam::Vec3;
use soltex_scene::{Charge, OverBudget};

mod group;
mod interior;
mod runs;
mod spans;
use group::Grid;
pub(crate) use group::full_mask;
use interior::Interior;
use runs::Runs;
use spans::{Span, Spans};

/// Bytes per fragment, with what the later passes keep per fragment beside it.
pub const FRAG_BYTES: u64 = std::mem::size_of::<Frag>() as u64 + 32;

/// Fragments per pixel the estimate reserves, in quarters (1.25: a pixel on a silhouette or
/// a shared edge has two).
pub const FRAGS_PER_PIXEL: u64 = 5;

/// A worker's charge for its band buffers beyond `allowance` (its share of the estimate).
pub struct Growth<'b> {
    pub charge: Option<Charge<'b>>,
    pub allowance: u64,
}

impl Growth<'_> {
    /// No budget: the lists grow freely (tests).
    #[cfg(test)]
    pub fn unbounded() -> Growth<'static> {
        Growth {
            charge: None,
            allowance: 0,
        }
    }

    fn ensure(&mut self, bytes: u64) -> Result<(), OverBudget> {
        match &mut self.charge {
            Some(c) => c.grow_to(bytes.saturating_sub(self.allowance)),
            None => Ok(()),
        }
    }
}

/// Bytes the band buffers hold, with room for `frags` fragments.
fn held(scratch: &Scratch, out: &BandFrags, frags: usize) -> u64 {
    let b = |cap: usize, size: usize| (cap * size) as u64;
    b(scratch.zd.capacity(), 4)
        + b(scratch.zs.capacity(), 4)
        + b(scratch.bin.capacity(), 4)
        + b(scratch.pieces.capacity(), std::mem::size_of::<ScreenTri>())
        + b(scratch.acc.capacity(), 8)
        + b(scratch.touched.capacity(), 4)
        + b(scratch.layer.capacity(), 16)
        + b(scratch.pix.capacity(), 16)
        + b(out.start.capacity(), 4)
        + frags.max(out.frags.capacity()) as u64 * FRAG_BYTES
}

/// One visible surface in one pixel.
#[derive(Clone, Copy, Debug, Default)]
pub struct Frag {
    pub surf: u32,
    pub fig: u32,
    pub face: u32,
    pub mask: u64,
    /// Covered samples / n².
    pub coverage: f32,
    /// Depth along the line of sight at the attribute point.
    pub depth: f32,
    /// World point.
    pub p: Vec3,
    /// Interpolated normal, unit, turned to face the eye (two-sided); the unperturbed normal.
    pub n: Vec3,
    /// Shading normal (after the bump step).
    pub ns: Vec3,
    /// World-space derivatives of P per raster pixel.
    pub dpdx: Vec3,
    pub dpdy: Vec3,
    /// Normalised texture coordinate t (SPEC §7.1), or object coordinates without a texture
    /// space.
    pub t: Vec3,
    pub color: Vec3,
    pub w: f32,
    pub nexp: f32,
    pub tmin: f32,
    pub tmax: f32,
    pub m: f32,
    pub trans: bool,
    /// Colour after lighting (and fog).
    pub lit: Vec3,
}

#[derive(Default)]
/// A band's fragments: pixel `k` (row-major within the band's rectangle) owns
/// `frags[start[k] .. start[k + 1]]`, sorted by (depth, surface).
pub struct BandFrags {
    /// The band's pixels, absolute in the full frame.
    pub rect: Region,
    pub start: Vec<u32>,
    pub frags: Vec<Frag>,
}

/// Per-thread scratch buffers, reused from band to band.
#[derive(Default)]
pub struct Scratch {
    /// The band's opaque depth keys and owners, one per sample, laid out as the band's
    /// sample grid: row `(py − y0)·n + j`, column `(px − x0)·n + i` (a sample row of a span
    /// is contiguous).
    zd: Vec<f32>,
    zs: Vec<u32>,
    /// The projected pieces of band `pieces_of` (setup id, band): projected once per band,
    /// for all its tiles.
    pieces: Vec<ScreenTri>,
    pieces_of: Option<(u64, usize)>,
    /// The band's pieces that reach the current tile (indices into `pieces`).
    bin: Vec<u32>,
    acc: Vec<u64>,
    touched: Vec<u32>,
    layer: Vec<(u32, u32, u64)>,
    pix: Vec<(u32, u32, u64)>,
    /// The attributes' cache of recently derived surfaces (kept across tiles and bands).
    surfaces: crate::attrs::Surfaces,
}

/// Calls `f(grid, pixel_in_band, sample, sx, sy)` for every sample of `tri` inside the band's
/// rectangle `rect` and the viewport; `grid` is the sample's index in the band's sample grid
/// (see [`Scratch`]).
#[inline(always)]
fn for_samples<const AVX2: bool>(
    st: &Piece,
    view: &View,
    rect: Region,
    n: u32,
    f: impl FnMut(usize, u32, u32, f64, f64),
) {
    for_samples_in::<AVX2>(st, rect, n, spans::clip(st, view, rect), true, f)
}

/// [`for_samples`] over the pixel columns and rows `clip` (see [`spans::clip`]); by exact
/// runs if `runs` and the piece allows, by spans otherwise (the reference of the tests).
#[inline(always)]
fn for_samples_in<const AVX2: bool>(
    st: &Piece,
    rect: Region,
    n: u32,
    (cols, rows): ((u32, u32), (u32, u32)),
    runs: bool,
    mut f: impl FnMut(usize, u32, u32, f64, f64),
) {
    let inv_n = 1.0 / n as f64;
    let width = rect.width();
    let wn = width as usize * n as usize;
    let kx = rect.x0 as i64 * n as i64;
    // The same samples in the same order by exact runs, where they are the spans' coverage.
    if let Some(runs) = runs
        .then(|| Runs::<AVX2>::clipped(st, n, cols, rows))
        .flatten()
    {
        for r in runs {
            let row = (r.py - rect.y0) * width;
            let grid_row = ((r.py - rect.y0) * n + r.j) as usize * wn;
            let (mut pix, mut i) = (row + (r.k0 as u32 / n - rect.x0), r.k0 as u32 % n);
            for k in r.k0..=r.k1 {
                let sx = (k as f64 + 0.5) * inv_n;
                f(grid_row + (k - kx) as usize, pix, r.j * n + i, sx, r.sy);
                i += 1;
                if i == n {
                    i = 0;
                    pix += 1;
                }
            }
        }
        return;
    }
    for sp in Spans::<AVX2>::clipped(st, n, cols, rows) {
        let (k0, k1, c0, c1, sy, j) = (sp.k0, sp.k1, sp.c0, sp.c1, sp.sy, sp.j);
        let row = (sp.py - rect.y0) * width;
        let grid_row = ((sp.py - rect.y0) * n + j) as usize * wn;
        // Pixel (in the band) and sub-column of sample column k, stepped without
        // divisions (integers: exact; sx below is computed from k, never stepped).
        let (mut pix, mut i) = (row + (k0 as u32 / n - rect.x0), k0 as u32 % n);
        for k in k0..=k1 {
            let sx = (k as f64 + 0.5) * inv_n;
            let exact = sp.on_edge || k <= c0 || k >= c1;
            if !exact || st.edges.iter().all(|e| inside(e, sx, sy)) {
                f(grid_row + (k - kx) as usize, pix, j * n + i, sx, sy);
            }
            i += 1;
            if i == n {
                i = 0;
                pix += 1;
            }
        }
    }
}

/// One opaque piece being drawn into a tile's depth grid: the piece, whether the projection
/// is perspective, its surface's depth plane, 1/n, and the grid's first sample column `kx`.
#[derive(Clone, Copy)]
struct DepthTri<'a> {
    st: &'a Piece,
    persp: bool,
    plane: &'a [f64; 3],
    inv_n: f64,
    kx: i64,
    /// The edges bounding the piece on the left (A > 0) and on the right (A < 0), as bits.
    left: u8,
    right: u8,
    /// Whether every edge coefficient is finite.
    finite: bool,
}

impl<'a> DepthTri<'a> {
    /// Which edges an outer sample of a span is tested against: a sample left of the
    /// interior (`k ≤ c0`) lies a whole sample step inside every right-bounding edge (A < 0)
    /// unless it is also `≥ c1`, just as the interior samples do, and an edge with A = 0
    /// passes every sample of a row [`Spans`] gave (it dropped the row, or marked it
    /// `on_edge`, otherwise); so only the left-bounding edges (A > 0) can reject it, and
    /// mirrored on the right. The edges skipped are ones `inside` would pass: the same
    /// samples are kept. Non-finite equations (huge raster coordinates) test every edge.
    fn new(st: &'a Piece, persp: bool, plane: &'a [f64; 3], inv_n: f64, kx: i64) -> Self {
        let (mut left, mut right) = (0u8, 0u8);
        for (i, e) in st.edges.iter().enumerate() {
            if e[0] > 0.0 {
                left |= 1 << i;
            } else if e[0] < 0.0 {
                right |= 1 << i;
            }
        }
        DepthTri {
            st,
            persp,
            plane,
            inv_n,
            kx,
            left,
            right,
            finite: st.edges.iter().flatten().all(|c| c.is_finite()),
        }
    }
}

/// Draws the opaque piece `st` into the tile's depth grid (`zd`/`zs`, laid out as
/// [`Scratch`] says: `wn` samples a row, column 0 is sample column `kx`) over the pixel
/// columns and rows of [`spans::clip`]: by exact runs of covered samples, all depth-tested
/// in lanes, if `runs` and they are the spans' coverage (see `band::runs`), by spans
/// otherwise (the reference of the tests). Both draw the same samples with the same keys.
#[inline(always)]
fn depth_piece<const AVX2: bool>(
    st: &Piece,
    persp: bool,
    (rect, n, kx, wn): (Region, u32, i64, usize),
    (cols, rows): ((u32, u32), (u32, u32)),
    runs: bool,
    zd: &mut [f32],
    zs: &mut [u32],
) {
    let plane = &st.plane;
    let inv_n = 1.0 / n as f64;
    if let Some(runs) = runs
        .then(|| Runs::<AVX2>::clipped(st, n, cols, rows))
        .flatten()
    {
        for r in runs {
            let row = ((r.py - rect.y0) * n + r.j) as usize * wn;
            let (ga, gb) = (row + (r.k0 - kx) as usize, row + (r.k1 - kx) as usize);
            // `depth_span`'s interior and outer samples' arithmetic: `(k + ½)·(1/n)`, then
            // `plane[0]·sx + plane[1]·sy + plane[2]`, `plane[1]·sy` hoisted (the same product).
            let run = Interior {
                kh: r.k0 as f64 + 0.5,
                inv_n,
                pa: plane[0],
                by: plane[1] * r.sy,
                pc: plane[2],
                persp,
                surf: st.surf,
            };
            run.depth::<AVX2>(&mut zd[ga..=gb], &mut zs[ga..=gb]);
        }
        return;
    }
    let dt = DepthTri::new(st, persp, plane, inv_n, kx);
    for sp in Spans::<AVX2>::clipped(st, n, cols, rows) {
        let row = ((sp.py - rect.y0) * n + sp.j) as usize * wn;
        let (zd, zs) = (&mut zd[row..row + wn], &mut zs[row..row + wn]);
        depth_span::<AVX2>(&dt, &sp, zd, zs);
    }
}

/// Depth-tests the samples `k0..=k1` of one span against the opaque depth grid row
/// (`zd`/`zs`, whose column 0 is sample column `kx`): the samples in `c0 < k < c1` without
/// edge tests (unless `on_edge`), the outer ones exactly. Same arithmetic, sample for sample,
/// as [`depth_key`] at `((k + ½)/n, sy)`: the product `plane[1]·sy` is the same whether or
/// not it is hoisted, and `k + ½` is exact in f64.
#[inline(always)]
fn depth_span<const AVX2: bool>(dt: &DepthTri<'_>, sp: &Span, zd: &mut [f32], zs: &mut [u32]) {
    let DepthTri {
        st,
        persp,
        plane,
        inv_n,
        kx,
        ..
    } = *dt;
    let surf = st.surf;
    let sy = sp.sy;
    let by = plane[1] * sy;
    let (pa, pc) = (plane[0], plane[2]);
    if sp.on_edge {
        let mut k = sp.k0;
        while k <= sp.k1 {
            outer_sample(dt, sp, k, 0b111, zd, zs);
            k += 1;
        }
        return;
    }
    let (left, right) = if dt.finite {
        (dt.left, dt.right)
    } else {
        (0b111, 0b111)
    };
    // The left samples `k ≤ lo ≤ c0` need the right edges too only if one is `≥ c1`; the
    // right ones are all `> c0` (testing more edges than needed keeps the same samples).
    let lo = sp.c0.min(sp.k1);
    let m = if lo >= sp.c1 { left | right } else { left };
    // Plain loops, not `RangeInclusive` (its end flag; `k ≤ k1 < kx1` cannot overflow).
    let mut k = sp.k0;
    while k <= lo {
        outer_sample(dt, sp, k, m, zd, zs);
        k += 1;
    }
    let (a, b) = ((sp.c0 + 1).max(sp.k0), (sp.c1 - 1).min(sp.k1));
    if a <= b {
        let (ga, gb) = ((a - kx) as usize, (b - kx) as usize);
        let row = Interior {
            kh: a as f64 + 0.5,
            inv_n,
            pa,
            by,
            pc,
            persp,
            surf,
        };
        row.depth::<AVX2>(&mut zd[ga..=gb], &mut zs[ga..=gb]);
    }
    let mut k = sp.c1.max(lo + 1).max(sp.k0);
    while k <= sp.k1 {
        outer_sample(dt, sp, k, right, zd, zs);
        k += 1;
    }
}

/// Depth-tests sample column `k` of the span `sp`, an outer one, against the edges whose
/// bits are set in `edges` (see [`DepthTri::new`]).
#[inline(always)]
fn outer_sample(dt: &DepthTri<'_>, sp: &Span, k: i64, edges: u8, zd: &mut [f32], zs: &mut [u32]) {
    let (e, plane, sy) = (&dt.st.edges, dt.plane, sp.sy);
    let sx = (k as f64 + 0.5) * dt.inv_n;
    if !((edges & 1 == 0 || inside(&e[0], sx, sy))
        && (edges & 2 == 0 || inside(&e[1], sx, sy))
        && (edges & 4 == 0 || inside(&e[2], sx, sy)))
    {
        return;
    }
    let v = plane[0] * sx + plane[1] * sy + plane[2];
    if !(v > 0.0) {
        return;
    }
    let d = if dt.persp { -v as f32 } else { v as f32 };
    let g = (k - dt.kx) as usize;
    let surf = dt.st.surf;
    if d < zd[g] || (d == zd[g] && surf < zs[g]) {
        zd[g] = d;
        zs[g] = surf;
    }
}

/// A key that orders samples by depth, smaller = nearer, without a division: `−1/depth`
/// in perspective (the plane gives 1/depth), the depth itself in parallel projection.
/// `None` at or behind the eye.
#[inline(always)]
fn depth_key(persp: bool, plane: &[f64; 3], x: f64, y: f64) -> Option<f32> {
    let v = plane[0] * x + plane[1] * y + plane[2];
    if !(v > 0.0) {
        return None;
    }
    Some(if persp { -v as f32 } else { v as f32 })
}

/// What every tile of a frame is rasterised against.
pub struct Raster<'a> {
    pub setup: &'a Setup<'a>,
    pub view: &'a View,
    /// Per figure: whether its surfaces are layer surfaces (may be transparent).
    pub layer_fig: &'a [bool],
    /// Samples per pixel side.
    pub n: u32,
    /// Whether the fragments get dP/dx and dP/dy: only the texture pass reads them, so a
    /// frame without it leaves them out of `attrs`' lanes (zero there; see `attrs`).
    pub derivatives: bool,
}

/// Rasterises the tile `rect` of band `band` (all or part of `setup.band_rect(band)`) into
/// `out`'s fragments (attributes filled, colours not yet).
pub fn rasterise(
    cx: &Raster<'_>,
    band: usize,
    rect: Region,
    scratch: &mut Scratch,
    out: &mut BandFrags,
    growth: &mut Growth<'_>,
) -> Result<(), OverBudget> {
    // The band's pieces that may reach the tile. A piece whose x-range ends a pixel or more
    // before the tile's first column (or starts a pixel or more after its last) has no
    // candidate sample in it (`Spans` widens a span by one sample only), so skipping it
    // changes nothing.
    let setup = cx.setup;
    let mut pieces = std::mem::take(&mut scratch.pieces);
    if scratch.pieces_of != Some((setup.id, band)) {
        setup.band_pieces(cx.view, band, &mut pieces);
        scratch.pieces_of = Some((setup.id, band));
    }
    let (tx0, tx1) = (rect.x0 as f64 - 1.0, rect.x1 as f64 + 1.0);
    let whole = rect.x0 == setup.region.x0 && rect.x1 == setup.region.x1;
    let mut tile_bin = std::mem::take(&mut scratch.bin);
    tile_bin.clear();
    tile_bin.extend((0..pieces.len() as u32).filter(|&ti| {
        let (xmin, xmax) = pieces[ti as usize].x_range();
        whole || !(xmax < tx0 || xmin > tx1)
    }));
    let r = rasterise_tile(cx, &pieces, &tile_bin, rect, scratch, out, growth);
    scratch.bin = tile_bin;
    scratch.pieces = pieces;
    r
}

/// [`rasterise`] over the pieces `bin` of the tile `rect`: the copy compiled with AVX2 on
/// machines that have it (`soltex_noise::lanes::Isa`, as `attrs` picks its copy), the
/// baseline one elsewhere. Both run the same IEEE operations (no FMA in either), so they give
/// the same bits (tested: `interior_lanes_are_the_scalar_loop`).
fn rasterise_tile(
    cx: &Raster<'_>,
    pieces: &[ScreenTri],
    bin: &[u32],
    rect: Region,
    scratch: &mut Scratch,
    out: &mut BandFrags,
    growth: &mut Growth<'_>,
) -> Result<(), OverBudget> {
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() {
        // Safety: the CPU supports avx2 (checked just above).
        return unsafe { rasterise_tile_avx2(cx, pieces, bin, rect, scratch, out, growth) };
    }
    rasterise_tile_in::<false>(cx, pieces, bin, rect, scratch, out, growth)
}

/// [`rasterise_tile_in`] compiled with AVX2 (not FMA: every product and sum rounds as in the
/// baseline copy).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn rasterise_tile_avx2(
    cx: &Raster<'_>,
    pieces: &[ScreenTri],
    bin: &[u32],
    rect: Region,
    scratch: &mut Scratch,
    out: &mut BandFrags,
    growth: &mut Growth<'_>,
) -> Result<(), OverBudget> {
    rasterise_tile_in::<true>(cx, pieces, bin, rect, scratch, out, growth)
}

/// The body of [`rasterise_tile`]; `AVX2`: whether the interior samples use AVX2 lanes.
#[inline(always)]
fn rasterise_tile_in<const AVX2: bool>(
    cx: &Raster<'_>,
    pieces: &[ScreenTri],
    bin: &[u32],
    rect: Region,
    scratch: &mut Scratch,
    out: &mut BandFrags,
    growth: &mut Growth<'_>,
) -> Result<(), OverBudget> {
    let Raster {
        setup,
        view,
        layer_fig,
        n,
        ..
    } = *cx;
    let (x0, y0, width) = (rect.x0, rect.y0, rect.width());
    let npix = rect.pixels() as usize;
    let nn = (n * n) as usize;

    let persp = view.perspective;
    // Pass 1: the opaque depth buffer (of depth keys), over the band's sample grid.
    let wn = width as usize * n as usize;
    scratch.zd.clear();
    scratch.zd.resize(npix * nn, f32::INFINITY);
    scratch.zs.clear();
    scratch.zs.resize(npix * nn, u32::MAX);
    let kx = x0 as i64 * n as i64;
    let mut any_layer = false;
    for &ti in bin {
        let surf = pieces[ti as usize].surf;
        if layer_fig[setup.fig(surf) as usize] {
            any_layer = true;
            continue;
        }
        let st = &pieces[ti as usize].piece();
        let (zd, zs) = (&mut scratch.zd, &mut scratch.zs);
        let clip = spans::clip(st, view, rect);
        depth_piece::<AVX2>(st, persp, (rect, n, kx, wn), clip, true, zd, zs);
    }

    // Opaque fragments: group each pixel's samples by owner.
    scratch.pix.clear();
    let grid = Grid {
        zs: &scratch.zs,
        width: width as usize,
        height: rect.height() as usize,
        wn,
    };
    grid.group_n::<AVX2>(n, &mut scratch.pix);

    // Pass 2: layer surfaces keep every sample they cover in front of the opaque one.
    scratch.layer.clear();
    if any_layer {
        scratch.acc.clear();
        scratch.acc.resize(npix, 0);
        for &ti in bin {
            let surf = pieces[ti as usize].surf;
            if !layer_fig[setup.fig(surf) as usize] {
                continue;
            }
            let st = &pieces[ti as usize].piece();
            let plane = &st.plane;
            let (zd, zs) = (&scratch.zd, &scratch.zs);
            let (acc, touched) = (&mut scratch.acc, &mut scratch.touched);
            touched.clear();
            for_samples::<AVX2>(st, view, rect, n, |g, pix, smp, sx, sy| {
                let Some(d) = depth_key(persp, plane, sx, sy) else {
                    return;
                };
                if d < zd[g] || (d == zd[g] && st.surf < zs[g]) {
                    let a = &mut acc[pix as usize];
                    if *a == 0 {
                        touched.push(pix);
                    }
                    *a |= 1u64 << smp;
                }
            });
            for &pix in touched.iter() {
                let mask = std::mem::take(&mut acc[pix as usize]);
                // Pieces of one near-clipped triangle come one after another: merge them.
                match scratch.layer.last_mut() {
                    Some(e) if e.0 == pix && e.1 == st.surf => e.2 |= mask,
                    _ => scratch.layer.push((pix, st.surf, mask)),
                }
            }
            // Each layer entry becomes a fragment: charge them as the list grows.
            let entries = scratch.pix.len() + scratch.layer.len();
            growth.ensure(held(scratch, out, entries))?;
        }
        scratch.pix.extend_from_slice(&scratch.layer);
        // Pieces of the same surface may have been split across non-adjacent entries.
        scratch.pix.sort_unstable_by_key(|e| (e.0, e.1));
        scratch.pix.dedup_by(|b, a| {
            if a.0 == b.0 && a.1 == b.1 {
                a.2 |= b.2;
                true
            } else {
                false
            }
        });
    }

    // Attribute setup per fragment.
    // The band's buffers are reused from band to band (no allocation per band).
    growth.ensure(held(scratch, out, scratch.pix.len()))?;
    let BandFrags { start, frags, .. } = out;
    frags.clear();
    frags.reserve_exact(scratch.pix.len());
    start.clear();
    start.resize(npix + 1, 0);
    for &(pix, _, _) in &scratch.pix {
        start[pix as usize + 1] += 1;
    }
    crate::attrs::fragments(
        cx,
        (x0, y0, width),
        &scratch.pix,
        frags,
        &mut scratch.surfaces,
    );
    for k in 0..npix {
        start[k + 1] += start[k];
    }
    // Depth order within each pixel, ties by surface (figure, triangle).
    for k in 0..npix {
        let (a, b) = (start[k] as usize, start[k + 1] as usize);
        if b - a > 1 {
            frags[a..b].sort_by(|x, y| x.depth.total_cmp(&y.depth).then(x.surf.cmp(&y.surf)));
        }
    }
    out.rect = rect;
    Ok(())
}

/// The raster point of pixel (px, py) at the centroid of the samples of `mask` (n × n per
/// pixel).
#[inline(always)]
pub(crate) fn centroid(px: u32, py: u32, mask: u64, n: u32) -> (f64, f64) {
    if mask == full_mask(n) {
        return (px as f64 + 0.5, py as f64 + 0.5);
    }
    let count = mask.count_ones();
    let (mut cx, mut cy) = (0.0f64, 0.0f64);
    let mut m = mask;
    while m != 0 {
        let b = m.trailing_zeros();
        m &= m - 1;
        cx += (b % n) as f64 + 0.5;
        cy += (b / n) as f64 + 0.5;
    }
    (
        px as f64 + cx / (count as f64 * n as f64),
        py as f64 + cy / (count as f64 * n as f64),
    )
}

/// Attributes of surface `surf` in pixel (px, py) at the centroid of the samples of `mask`;
/// `cached` is the surface and its barycentric terms (from `attrs::Surfaces`). The reference
/// for the lanes of `attrs`, and their path for the rare fragments (see there).
pub(crate) fn fragment(
    cx: &Raster<'_>,
    diffs: (Vec3, Vec3, Vec3, Vec3),
    px: u32,
    py: u32,
    surf: u32,
    mask: u64,
    cached: &(Surf, [f32; 4]),
) -> Frag {
    let (view, n) = (cx.view, cx.n);
    let &(ref s, terms) = cached;
    let count = mask.count_ones();
    let (sx, sy) = centroid(px, py, mask, n);

    // Ray–plane intersection: P(x, y) = o + t·dir with t = (d − n·o)/(n·dir).
    let (o, dir) = view.ray(sx, sy);
    let (dox, ddx, doy, ddy) = diffs;
    let ng = s.ng;
    let ndir = ng.dot(dir);
    let t = (s.plane_d - ng.dot(o)) / ndir;
    let (mut p, mut dpdx, mut dpdy) = if t.is_finite() && ndir.abs() > 1e-12 {
        let p = o + dir * t;
        // dP/dx = do/dx + t·ddir/dx + dt/dx·dir, dt/dx = −(n·do/dx + t·n·ddir/dx)/(n·dir).
        let dtdx = -(ng.dot(dox) + t * ng.dot(ddx)) / ndir;
        let dtdy = -(ng.dot(doy) + t * ng.dot(ddy)) / ndir;
        (p, dox + ddx * t + dir * dtdx, doy + ddy * t + dir * dtdy)
    } else {
        (s.centroid(), Vec3::ZERO, Vec3::ZERO)
    };
    let b = s.bary_clamped_with(terms, p);
    if !p.is_finite() {
        p = s.point(b);
    }
    // Edge-on surfaces give huge derivatives; bound them to keep later steps finite.
    let limit2 = 1e12 * (view.eye - p).length_squared().max(1.0);
    for d in [&mut dpdx, &mut dpdy] {
        if !d.is_finite() || d.length_squared() > limit2 {
            let limit = limit2.sqrt();
            *d = d.clamp_length_max(limit);
            if !d.is_finite() {
                *d = Vec3::ZERO;
            }
        }
    }
    let ni = s.normals[0] * b.x + s.normals[1] * b.y + s.normals[2] * b.z;
    // Two-sided: the face seen from the eye decides the side of every normal.
    let side = if ng.dot(view.to_eye(p)) < 0.0 {
        -1.0
    } else {
        1.0
    };
    let ng_f = ng * side;
    let mut nrm = (ni * side).normalize_or(ng_f);
    if nrm.dot(ng_f) < -0.999 {
        nrm = ng_f;
    }
    let depth = (p - view.eye).dot(view.forward);
    Frag {
        surf,
        fig: s.fig,
        face: s.face,
        mask,
        coverage: count as f32 / (n * n) as f32,
        depth,
        p,
        n: nrm,
        ns: nrm,
        dpdx,
        dpdy,
        ..Frag::default()
    }
}

#[cfg(test)]
mod runs_tests;
