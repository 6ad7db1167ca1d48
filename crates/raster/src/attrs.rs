//! Fragment attributes eight at a time: the ray–plane point, dP/dx, dP/dy, the barycentric
//! normal and the depth of a tile's fragments, in `wide::f32x8` lanes (the baseline copy,
//! [`lanes`]) or, in the AVX2 copy, the same operations on 256-bit registers (`avx::lanes`,
//! on lanes256.rs's `F8`: `wide` is two SSE halves there, about a quarter of its
//! instructions register moves; tested against the baseline lanes on random and extreme
//! inputs). Knows nothing about sampling (the entries come grouped from `band`) nor about
//! shading.
//!
//! **Same bits as the scalar [`band::fragment`](crate::band::fragment).** Every lane runs the
//! scalar code's IEEE operations in its order (glam's `Vec3` is scalar: `dot` is
//! `(x·x' + y·y') + z·z'`, `a + b·t` rounds the product then the sum; no fused multiply-add,
//! nothing reassociated), and divisions and square roots are correctly rounded in both. The
//! f64 part (the centroid of the samples and `View::ray`'s camera-plane point) stays scalar
//! per lane; the ray's f32 part is in lanes. A surface's data comes from a per-thread cache of
//! derived surfaces (`Surfaces`), by AVX2 gathers in the AVX2 copy. Branches the
//! scalar code takes for every ordinary fragment — the facing side, the normal's fallback, the
//! flip of a normal pointing away from the face — are lane selects with the scalar
//! comparisons. A lane that would take any rare branch (no finite intersection, a point
//! outside the triangle that needs the clamped barycentrics, a non-finite point, derivatives
//! to bound) is recomputed by the scalar function, so a fragment's attributes do not depend on
//! the lanes beside it (tested: `lanes_are_the_scalar_fragment`).
//!
//! dP/dx and dP/dy are read only by the texture pass (the bump step): a frame without it
//! turns them off (`Raster::derivatives`), and the lanes then neither compute nor
//! bound them (a lane's other attributes do not depend on them; its `dpdx`/`dpdy` are zero,
//! or the scalar function's where a rare branch sends the lane there).

use crate::band::{Frag, Raster, fragment, full_mask};
use crate::bump::{V3, finite};
#[cfg(target_arch = "x86_64")]
use crate::lanes256;
use crate::setup::{Setup, Surf};
use crate::view::View;
use glam::Vec3;
use wide::f32x8;

/// Lanes per batch.
const L: usize = 8;

/// Appends to `frags` the fragments of `entries` (pixel in the tile `(x0, y0, width)`,
/// surface, mask), in that order; `cache` is the worker's (see [`Surfaces`]).
pub fn fragments(
    cx: &Raster<'_>,
    tile: (u32, u32, u32),
    entries: &[(u32, u32, u64)],
    frags: &mut Vec<Frag>,
    cache: &mut Surfaces,
) {
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() && std::arch::is_x86_feature_detected!("popcnt") {
        // Safety: the CPU supports avx2, fma and popcnt (checked just above).
        return unsafe { fragments_avx2(cx, tile, entries, frags, cache) };
    }
    fragments_in::<false>(cx, tile, entries, frags, cache)
}

/// [`fragments`] compiled with AVX2 and POPCNT (the same operations, each rounding as in the baseline
/// copy: Rust never fuses a multiply and an add by itself; the surfaces' columns are read
/// with AVX2 gathers, which move bits and compute nothing).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,popcnt")]
unsafe fn fragments_avx2(
    cx: &Raster<'_>,
    tile: (u32, u32, u32),
    entries: &[(u32, u32, u64)],
    frags: &mut Vec<Frag>,
    cache: &mut Surfaces,
) {
    fragments_in::<true>(cx, tile, entries, frags, cache)
}

/// Floats of a [`Slot`]: `ng`, `p0`, `e1`, `e2`, the three vertex normals (x, y, z each),
/// `plane_d`, the barycentric terms `d00, d01, d11, 1/den` ([`crate::setup::Surf::bary_terms`]).
const COLS: usize = 26;
/// Column of `plane_d` and of the first barycentric term in a [`Slot`].
const PLANE_D: usize = 21;
const TERMS: usize = 22;

/// One surface as the lanes read it: [`COLS`] floats, then its figure and face (112 bytes).
#[derive(Clone, Copy, Default)]
#[repr(C)]
struct Slot {
    f: [f32; COLS],
    fig: u32,
    face: u32,
}

impl Slot {
    /// The surface and its barycentric terms, as [`Surfaces::fill`] stored them (the same
    /// bits: the floats are copied, never recomputed). What the scalar path of a rare lane
    /// reads.
    fn surf(&self) -> (Surf, [f32; 4]) {
        let f = &self.f;
        let v = |c: usize| Vec3::new(f[3 * c], f[3 * c + 1], f[3 * c + 2]);
        let surf = Surf {
            fig: self.fig,
            face: self.face,
            ng: v(0),
            p0: v(1),
            e1: v(2),
            e2: v(3),
            normals: [v(4), v(5), v(6)],
            plane_d: f[PLANE_D],
        };
        (surf, std::array::from_fn(|k| f[TERMS + k]))
    }
}

/// Slots of a [`Surfaces`] cache (a power of two): more than the surfaces of a tile of the
/// orange at 767×575 (a direct-mapped table by index; neighbouring triangles of a mesh have
/// neighbouring indices, so a tile's surfaces rarely share a slot). Unit tests use 16, so
/// that lanes of one batch often want the same slot.
const SLOTS_BITS: u32 = if cfg!(test) { 4 } else { 10 };
const SLOTS: usize = 1 << SLOTS_BITS;

/// The slot of surface `i`: a Fibonacci hash (the top bits of `i · ⌊2³²/φ⌋`), which spreads
/// the indices of a mesh's rows of triangles; a generated sphere's rows are a power of two
/// apart, and took the same slots by `i % SLOTS` where a row of pixels crosses two rows.
#[inline(always)]
fn slot_of(i: u32) -> usize {
    (i.wrapping_mul(0x9e37_79b9) >> (32 - SLOTS_BITS)) as usize
}

/// A worker's recent surfaces, kept from tile to tile while the setup stays the same
/// (`setup.id`): each is derived from the mesh ([`Setup::surf`], the same function every
/// time, so a cached surface has the bits of a new one) about once per band, not once per
/// run of pixels. The one cache of derived surfaces: a lane that takes the scalar path reads
/// its surface from its slot too ([`Slot::surf`]). Held in the worker's `band::Scratch`; it
/// holds no result, only the surfaces' derived data, so which worker drew what never shows.
pub struct Surfaces {
    setup: u64,
    ids: Vec<u32>,
    slots: Vec<Slot>,
}

impl Surfaces {
    /// The slot of surface `i` for lane `l` of a batch whose earlier lanes hold the slots
    /// `taken`: its cached slot, or derived there, or — when an earlier lane of the batch
    /// reads that slot — derived into lane `l`'s own spare slot past the table.
    #[inline(always)]
    fn slot(&mut self, setup: &Setup<'_>, i: u32, l: usize, taken: &[usize]) -> usize {
        let k = slot_of(i);
        if self.ids[k] == i {
            return k;
        }
        let k = if taken.contains(&k) { SLOTS + l } else { k };
        self.fill(setup, i, k);
        k
    }

    #[inline(never)]
    fn fill(&mut self, setup: &Setup<'_>, i: u32, k: usize) {
        let s = setup.surf(i);
        let [d00, d01, d11, inv_den] = s.bary_terms();
        let [n0, n1, n2] = s.normals;
        // The columns in `COLS` order, written in place (no slice copies).
        let f = [
            s.ng.x, s.ng.y, s.ng.z, s.p0.x, s.p0.y, s.p0.z, s.e1.x, s.e1.y, s.e1.z, s.e2.x, s.e2.y,
            s.e2.z, n0.x, n0.y, n0.z, n1.x, n1.y, n1.z, n2.x, n2.y, n2.z, s.plane_d, d00, d01, d11,
            inv_den,
        ];
        const { assert!(PLANE_D == 21 && TERMS == 22 && COLS == 26) };
        self.slots[k] = Slot {
            f,
            fig: s.fig,
            face: s.face,
        };
        if let Some(id) = self.ids.get_mut(k) {
            *id = i;
        }
    }
}

impl Default for Surfaces {
    fn default() -> Self {
        Surfaces {
            setup: u64::MAX,
            ids: vec![u32::MAX; SLOTS],
            slots: vec![Slot::default(); SLOTS + L],
        }
    }
}

#[inline(always)]
fn fragments_in<const AVX2: bool>(
    cx: &Raster<'_>,
    tile: (u32, u32, u32),
    entries: &[(u32, u32, u64)],
    frags: &mut Vec<Frag>,
    cache: &mut Surfaces,
) {
    let diffs = cx.view.ray_differentials();
    let mut rows = Rows::default();
    let lines = Lines::new(cx.n);
    frags.reserve(entries.len());
    if cache.setup != cx.setup.id {
        cache.ids.fill(u32::MAX);
        cache.setup = cx.setup.id;
    }
    if cx.derivatives {
        for chunk in entries.chunks(L) {
            batch::<AVX2, true>(cx, diffs, tile, chunk, frags, cache, (&mut rows, &lines));
        }
    } else {
        for chunk in entries.chunks(L) {
            batch::<AVX2, false>(cx, diffs, tile, chunk, frags, cache, (&mut rows, &lines));
        }
    }
}

/// Bit planes of the samples' columns and rows in a pixel: bit `b` of a mask is column
/// `b % n`, row `b / n`, and `cols[j]` holds the samples whose column has bit `j` set (so
/// Σ column = Σ_j 2^j · |mask ∩ cols[j]|; n ≤ 8, three planes), for [`Lines::centroid`].
struct Lines {
    n: u32,
    full: u64,
    cols: [u64; 3],
    rows: [u64; 3],
}

impl Lines {
    fn new(n: u32) -> Lines {
        let nn = n * n;
        let full = full_mask(n);
        let (mut cols, mut rows) = ([0u64; 3], [0u64; 3]);
        for b in 0..nn.min(64) {
            for j in 0..3 {
                if (b % n) >> j & 1 == 1 {
                    cols[j] |= 1 << b;
                }
                if (b / n) >> j & 1 == 1 {
                    rows[j] |= 1 << b;
                }
            }
        }
        Lines {
            n,
            full,
            cols,
            rows,
        }
    }

    /// [`band::centroid`](crate::band::centroid) of `mask` in pixel (px, py), the same
    /// bits without a loop over the samples (nor its divisions by n): the sums
    /// Σ (b % n + 0.5) and Σ (b / n + 0.5) there are halves of small integers, which its f64
    /// additions hold exactly in any order, so they are counted here by bit planes.
    #[inline(always)]
    fn centroid(&self, px: u32, py: u32, mask: u64) -> (f64, f64) {
        if mask == self.full {
            return (px as f64 + 0.5, py as f64 + 0.5);
        }
        let count = mask.count_ones();
        let sum = |w: &[u64; 3]| {
            (mask & w[0]).count_ones()
                + 2 * (mask & w[1]).count_ones()
                + 4 * (mask & w[2]).count_ones()
        };
        let (cx, cy) = (
            f64::from(2 * sum(&self.cols) + count) * 0.5,
            f64::from(2 * sum(&self.rows) + count) * 0.5,
        );
        let d = count as f64 * self.n as f64;
        (px as f64 + cx / d, py as f64 + cy / d)
    }
}

/// The row of the last pixel seen (entries come in pixel order: a division per row, not per
/// fragment).
#[derive(Default)]
struct Rows {
    start: u32,
    end: u32,
    y: u32,
}

impl Rows {
    /// (column, row) within the tile of pixel `pix` of a tile `width` wide.
    #[inline(always)]
    fn at(&mut self, pix: u32, width: u32) -> (u32, u32) {
        if !(self.start..self.end).contains(&pix) {
            self.y = pix / width;
            self.start = self.y * width;
            self.end = self.start + width;
        }
        (pix - self.start, self.y)
    }
}

/// Column `c` of the slots `idx` (`slots`' floats, [`COLS`] a slot), for the baseline copy.
#[inline(always)]
fn column(slots: &[Slot], idx: &[usize; L], c: usize) -> f32x8 {
    f32x8::from(std::array::from_fn::<f32, L, _>(|l| slots[idx[l]].f[c]))
}

/// What the lanes of one batch give: per lane whether it took no rare branch (bit `l` of
/// `common`), the depth, P and N (`cols`: depth, p.x, p.y, p.z, n.x, n.y, n.z) and, with
/// derivatives, dP/dx and dP/dy (`dcols`, else zero).
struct Lanes {
    common: u32,
    cols: [[f32; L]; 7],
    dcols: [[f32; L]; 6],
}

/// A batch's per-lane inputs: the surfaces' slots and the camera-plane point of each lane's
/// centroid (`View::ray`'s `cx`, `cy`).
struct Inputs {
    idx: [usize; L],
    rx: [f32; L],
    ry: [f32; L],
}

/// One batch of at most [`L`] entries (a short batch repeats its last entry in the spare
/// lanes, which are not written); `DERIVS`: with dP/dx and dP/dy (else zero in the lanes).
#[inline(always)]
fn batch<const AVX2: bool, const DERIVS: bool>(
    cx: &Raster<'_>,
    diffs: (Vec3, Vec3, Vec3, Vec3),
    (x0, y0, width): (u32, u32, u32),
    chunk: &[(u32, u32, u64)],
    frags: &mut Vec<Frag>,
    cache: &mut Surfaces,
    (rows, lines): (&mut Rows, &Lines),
) {
    let (view, n) = (cx.view, cx.n);
    let at = |l: usize| chunk[l.min(chunk.len() - 1)];
    // Per lane: the surface's slot and the raster point of the centroid (f64, scalar), and
    // `View::ray`'s camera-plane coordinates of it (the same f64 operations, then f32).
    let (inv_ax, inv_ay) = (1.0 / view.ax, 1.0 / view.ay);
    let mut inp = Inputs {
        idx: [0usize; L],
        rx: [0.0f32; L],
        ry: [0.0f32; L],
    };
    for l in 0..L {
        let (pix, surf, mask) = at(l);
        inp.idx[l] = cache.slot(cx.setup, surf, l, &inp.idx[..l]);
        let (lx, ly) = rows.at(pix, width);
        let (sx, sy) = lines.centroid(x0 + lx, y0 + ly, mask);
        inp.rx[l] = ((sx - view.bx) * inv_ax) as f32;
        inp.ry[l] = ((view.by - sy) * inv_ay) as f32;
    }
    let slots = &cache.slots[..];
    #[cfg(target_arch = "x86_64")]
    let out = if AVX2 {
        // Safety: `AVX2` is true only in `fragments_avx2` (the CPU has avx2); every index is
        // a slot of `slots` (`Surfaces::slot`).
        unsafe { avx::lanes::<DERIVS>(lanes256::Avx2::assume(), view, diffs, slots, &inp) }
    } else {
        lanes::<DERIVS>(view, diffs, slots, &inp)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let out = lanes::<DERIVS>(view, diffs, slots, &inp);
    let Lanes {
        common,
        cols,
        dcols,
    } = out;
    let idx = &inp.idx;
    let v = |l: usize, c: usize| Vec3::new(cols[c][l], cols[c + 1][l], cols[c + 2][l]);
    let dv = |l: usize, c: usize| {
        if DERIVS {
            Vec3::new(dcols[c][l], dcols[c + 1][l], dcols[c + 2][l])
        } else {
            Vec3::ZERO
        }
    };
    let nn = (n * n) as f32;
    for (l, &(pix, surf, mask)) in chunk.iter().enumerate() {
        if common >> l & 1 == 0 {
            let (px, py) = (x0 + pix % width, y0 + pix / width);
            // The lane's slot holds its surface until the batch is done.
            frags.push(fragment(
                cx,
                diffs,
                px,
                py,
                surf,
                mask,
                &slots[idx[l]].surf(),
            ));
            continue;
        }
        let nrm = v(l, 4);
        let s = &slots[idx[l]];
        frags.push(Frag {
            surf,
            fig: s.fig,
            face: s.face,
            mask,
            coverage: mask.count_ones() as f32 / nn,
            depth: cols[0][l],
            p: v(l, 1),
            n: nrm,
            ns: nrm,
            dpdx: dv(l, 0),
            dpdy: dv(l, 3),
            t: Vec3::ZERO,
            color: Vec3::ZERO,
            w: 0.0,
            nexp: 0.0,
            tmin: 0.0,
            tmax: 0.0,
            m: 0.0,
            trans: false,
            lit: Vec3::ZERO,
        });
    }
}

/// The lanes of one batch in `wide::f32x8` (the baseline copy, and the reference of
/// `avx::lanes`): `band::fragment`'s operations in its order.
#[inline(always)]
fn lanes<const DERIVS: bool>(
    view: &View,
    diffs: (Vec3, Vec3, Vec3, Vec3),
    slots: &[Slot],
    inp: &Inputs,
) -> Lanes {
    let idx = &inp.idx;
    let v3 = |k: usize| V3 {
        x: column(slots, idx, 3 * k),
        y: column(slots, idx, 3 * k + 1),
        z: column(slots, idx, 3 * k + 2),
    };
    let (ng, p0, e1, e2) = (v3(0), v3(1), v3(2), v3(3));
    let (n0, n1, n2) = (v3(4), v3(5), v3(6));
    let plane_d = column(slots, idx, PLANE_D);
    let [d00, d01, d11, inv_den] = std::array::from_fn(|k| column(slots, idx, TERMS + k));
    // `View::ray`: `forward + right·cx + up·cy` (perspective, from the eye) or the eye moved
    // by `right·cx + up·cy` (parallel, along `forward`).
    let (rx, ry) = (f32x8::from(inp.rx), f32x8::from(inp.ry));
    let (fwd, right, up) = (
        V3::splat(view.forward),
        V3::splat(view.right),
        V3::splat(view.up),
    );
    let (o, dir) = if view.perspective {
        (
            V3::splat(view.eye),
            fwd.add(right.scale(rx)).add(up.scale(ry)),
        )
    } else {
        (
            V3::splat(view.eye).add(right.scale(rx)).add(up.scale(ry)),
            fwd,
        )
    };
    let zero = f32x8::ZERO;

    // Ray–plane intersection, as `band::fragment`.
    let ndir = ng.dot(dir);
    let t = (plane_d - ng.dot(o)) / ndir;
    let mut common = finite(t) & ndir.abs().simd_gt(f32x8::splat(1e-12));
    let p = o.add(dir.scale(t));

    // Barycentrics (`Surf::bary_terms`, cached, then `bary_clamped_with`'s unclamped case).
    let q = p.sub(p0);
    let (d20, d21) = (q.dot(e1), q.dot(e2));
    let b1 = (d11 * d20 - d01 * d21) * inv_den;
    let b2 = (d00 * d21 - d01 * d20) * inv_den;
    let b0 = f32x8::ONE - b1 - b2;
    common = common
        & finite(b0)
        & finite(b1)
        & finite(b2)
        & b0.simd_ge(zero)
        & b1.simd_ge(zero)
        & b2.simd_ge(zero)
        & finite(p.x)
        & finite(p.y)
        & finite(p.z);

    let eye = V3::splat(view.eye);
    let to_eye = eye.sub(p);
    // The derivatives (as `band::fragment`); within the bound they need no clamp.
    let (dpdx, dpdy) = if DERIVS {
        let (dox, ddx, doy, ddy) = diffs;
        let (dox, ddx, doy, ddy) = (
            V3::splat(dox),
            V3::splat(ddx),
            V3::splat(doy),
            V3::splat(ddy),
        );
        let dtdx = -(ng.dot(dox) + t * ng.dot(ddx)) / ndir;
        let dtdy = -(ng.dot(doy) + t * ng.dot(ddy)) / ndir;
        let dpdx = dox.add(ddx.scale(t)).add(dir.scale(dtdx));
        let dpdy = doy.add(ddy.scale(t)).add(dir.scale(dtdy));
        let limit2 = f32x8::splat(1e12) * to_eye.dot(to_eye).max(f32x8::ONE);
        for d in [dpdx, dpdy] {
            common = common & finite(d.x) & finite(d.y) & finite(d.z) & d.dot(d).simd_le(limit2);
        }
        (dpdx, dpdy)
    } else {
        (V3::splat(Vec3::ZERO), V3::splat(Vec3::ZERO))
    };

    let ni = n0.scale(b0).add(n1.scale(b1)).add(n2.scale(b2));
    // Two-sided: `View::to_eye`, then the side of every normal.
    let te = if view.perspective {
        let rcp = f32x8::ONE / to_eye.dot(to_eye).sqrt();
        let ok = finite(rcp) & rcp.simd_gt(zero);
        V3::select(ok, to_eye.scale(rcp), V3::splat(-view.forward))
    } else {
        V3::splat(-view.forward)
    };
    let side = ng
        .dot(te)
        .simd_lt(zero)
        .select(f32x8::splat(-1.0), f32x8::ONE);
    let ng_f = ng.scale(side);
    let nis = ni.scale(side);
    let rcp = f32x8::ONE / nis.dot(nis).sqrt();
    let ok = finite(rcp) & rcp.simd_gt(zero);
    let nrm = V3::select(ok, nis.scale(rcp), ng_f);
    let nrm = V3::select(nrm.dot(ng_f).simd_lt(f32x8::splat(-0.999)), ng_f, nrm);
    let depth = p.sub(eye).dot(V3::splat(view.forward));

    Lanes {
        common: common.to_bitmask(),
        // The lanes' results as columns (one store each), read back fragment by fragment.
        cols: [depth, p.x, p.y, p.z, nrm.x, nrm.y, nrm.z].map(f32x8::to_array),
        // Without derivatives these are never read: the zero columns are not stored.
        dcols: if DERIVS {
            [dpdx.x, dpdx.y, dpdx.z, dpdy.x, dpdy.y, dpdy.z].map(f32x8::to_array)
        } else {
            [[0.0; L]; 6]
        },
    }
}

/// [`lanes`] on 256-bit registers, for the AVX2 copy.
#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{COLS, Inputs, L, Lanes, PLANE_D, Slot, TERMS};
    use crate::lanes256::{Avx2, W3, finite};
    use crate::view::View;
    use glam::Vec3;

    /// [`super::lanes`], each `f32x8` operation the one AVX instruction that is its IEEE
    /// operation (see lanes256.rs), in the same order; the surfaces' columns by gathers.
    ///
    /// # Safety
    /// Every index of `inp.idx` is a slot of `slots`.
    #[inline(always)]
    pub(super) unsafe fn lanes<const DERIVS: bool>(
        k: Avx2,
        view: &View,
        diffs: (Vec3, Vec3, Vec3, Vec3),
        slots: &[Slot],
        inp: &Inputs,
    ) -> Lanes {
        const STRIDE: usize = size_of::<Slot>() / 4;
        const { assert!(STRIDE * (super::SLOTS + L) < i32::MAX as usize && COLS < STRIDE) };
        debug_assert!(inp.idx.iter().all(|&i| i < slots.len()));
        let offs = k.offsets(&std::array::from_fn(|l| (inp.idx[l] * STRIDE) as i32));
        let base = slots.as_ptr().cast::<f32>();
        // Safety: the caller's (every offset is a slot of `slots`, `c` a float of it).
        let column = |c: usize| unsafe { k.gather(base.add(c), offs) };
        let v3 = |c: usize| W3 {
            x: column(3 * c),
            y: column(3 * c + 1),
            z: column(3 * c + 2),
        };
        let (ng, p0, e1, e2) = (v3(0), v3(1), v3(2), v3(3));
        let (n0, n1, n2) = (v3(4), v3(5), v3(6));
        let plane_d = column(PLANE_D);
        let [d00, d01, d11, inv_den] = std::array::from_fn(|c| column(TERMS + c));
        let (rx, ry) = (k.load(&inp.rx), k.load(&inp.ry));
        let (fwd, right, up) = (k.w3(view.forward), k.w3(view.right), k.w3(view.up));
        let (o, dir) = if view.perspective {
            (k.w3(view.eye), fwd.add(right.scale(rx)).add(up.scale(ry)))
        } else {
            (k.w3(view.eye).add(right.scale(rx)).add(up.scale(ry)), fwd)
        };
        let (zero, one) = (k.zero(), k.splat(1.0));

        let ndir = ng.dot(dir);
        let t = (plane_d - ng.dot(o)) / ndir;
        let mut common = finite(t) & ndir.abs().simd_gt(k.splat(1e-12));
        let p = o.add(dir.scale(t));

        let q = p.sub(p0);
        let (d20, d21) = (q.dot(e1), q.dot(e2));
        let b1 = (d11 * d20 - d01 * d21) * inv_den;
        let b2 = (d00 * d21 - d01 * d20) * inv_den;
        let b0 = one - b1 - b2;
        common = common
            & finite(b0)
            & finite(b1)
            & finite(b2)
            & b0.simd_ge(zero)
            & b1.simd_ge(zero)
            & b2.simd_ge(zero)
            & finite(p.x)
            & finite(p.y)
            & finite(p.z);

        let eye = k.w3(view.eye);
        let to_eye = eye.sub(p);
        let mut dcols = [[0.0; L]; 6];
        if DERIVS {
            let (dox, ddx, doy, ddy) = diffs;
            let (dox, ddx, doy, ddy) = (k.w3(dox), k.w3(ddx), k.w3(doy), k.w3(ddy));
            let dtdx = -(ng.dot(dox) + t * ng.dot(ddx)) / ndir;
            let dtdy = -(ng.dot(doy) + t * ng.dot(ddy)) / ndir;
            let dpdx = dox.add(ddx.scale(t)).add(dir.scale(dtdx));
            let dpdy = doy.add(ddy.scale(t)).add(dir.scale(dtdy));
            // `wide`'s `max` with a right operand that is not NaN.
            let limit2 = k.splat(1e12) * to_eye.dot(to_eye).max_not_nan(one);
            for d in [dpdx, dpdy] {
                common =
                    common & finite(d.x) & finite(d.y) & finite(d.z) & d.dot(d).simd_le(limit2);
            }
            let [[a, b, c], [d, e, f]] = [dpdx.to_arrays(), dpdy.to_arrays()];
            dcols = [a, b, c, d, e, f];
        }

        let ni = n0.scale(b0).add(n1.scale(b1)).add(n2.scale(b2));
        let back = k.w3(-view.forward);
        let te = if view.perspective {
            let rcp = one / to_eye.dot(to_eye).sqrt();
            let ok = finite(rcp) & rcp.simd_gt(zero);
            W3::select(ok, to_eye.scale(rcp), back)
        } else {
            back
        };
        let side = ng.dot(te).simd_lt(zero).select(k.splat(-1.0), one);
        let ng_f = ng.scale(side);
        let nis = ni.scale(side);
        let rcp = one / nis.dot(nis).sqrt();
        let ok = finite(rcp) & rcp.simd_gt(zero);
        let nrm = W3::select(ok, nis.scale(rcp), ng_f);
        let nrm = W3::select(nrm.dot(ng_f).simd_lt(k.splat(-0.999)), ng_f, nrm);
        let depth = p.sub(eye).dot(k.w3(view.forward));

        let ([px, py, pz], [nx, ny, nz]) = (p.to_arrays(), nrm.to_arrays());
        Lanes {
            common: common.bitmask(),
            cols: [depth.to_array(), px, py, pz, nx, ny, nz],
            dcols,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::region::Region;
    use crate::setup;
    use crate::tests::{pixel_camera, sphere_scene};
    use crate::view::View;
    use soltex_scene::Scene;

    /// Every surface in pixels near its projected centroid (the lanes' path) and in pixels
    /// scattered over the image (mostly outside it: the clamped barycentrics, the scalar
    /// path), with full, single-sample and mixed masks; lanes against the scalar function,
    /// bit for bit.
    fn lanes_match(scene: &Scene, n: u32) -> usize {
        let (w, h) = (scene.settings.width, scene.settings.height);
        let view = View::new(&scene.camera, w, h).unwrap();
        let setup = setup::build(scene, &view, Region::full(w, h), setup::BAND_ROWS, 1);
        let layer = vec![false; scene.figures.len()];
        let cx = Raster {
            setup: &setup,
            view: &view,
            layer_fig: &layer,
            n,
            derivatives: true,
        };
        let full = if n * n >= 64 {
            u64::MAX
        } else {
            (1 << (n * n)) - 1
        };
        let masks = [
            full,
            1,
            1 << (n * n - 1),
            full & 0x5a5a_5a5a_5a5a_5a5a,
            full >> 1,
        ];
        let mut entries = Vec::new();
        let mut seed = 0x2545_f491u32;
        for (si, s) in setup.surfs.iter() {
            let c = view.raster_from_camera(view.camera_from_world(s.centroid()));
            let near = (
                c.x.clamp(0.0, (w - 1) as f64) as u32,
                c.y.clamp(0.0, (h - 1) as f64) as u32,
            );
            for (k, &mask) in masks.iter().enumerate() {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let far = ((seed >> 8) % w, (seed >> 20) % h);
                for (x, y) in [near, far] {
                    if mask != 0 && (k == 0 || (x, y) == far || si % 3 == 0) {
                        entries.push((y * w + x, si as u32, mask));
                    }
                }
            }
        }
        // In pixel order, and with surfaces of one cache slot side by side (lanes of a batch
        // that want the same slot; the fragments do not depend on the order).
        let mut clash = entries.clone();
        clash.sort_by_key(|e| (slot_of(e.1), e.1, e.0));
        let n = entries.len();
        for entries in [entries, clash] {
            check_lanes(&cx, &entries, w);
        }
        n
    }

    /// [`fragments`] (the copy the CPU picks) and the baseline copy of `entries` against the
    /// scalar `fragment`, bit for bit.
    fn check_lanes(cx: &Raster<'_>, entries: &[(u32, u32, u64)], w: u32) {
        let view = cx.view;
        let (mut got, mut base) = (Vec::new(), Vec::new());
        // One cache for both, as a worker's is kept from tile to tile.
        let mut cache = Surfaces::default();
        fragments(cx, (0, 0, w), entries, &mut got, &mut cache);
        fragments_in::<false>(cx, (0, 0, w), entries, &mut base, &mut cache);
        assert_eq!(got.len(), entries.len());
        assert_eq!(base.len(), entries.len());
        let diffs = view.ray_differentials();
        let bits = |f: &Frag| {
            let v = [f.p, f.n, f.ns, f.dpdx, f.dpdy].map(|v| v.to_array().map(f32::to_bits));
            (
                f.surf,
                f.fig,
                f.face,
                f.mask,
                f.coverage.to_bits(),
                f.depth.to_bits(),
                v,
            )
        };
        // Without derivatives: both copies again, on the same cache.
        let (mut got_nd, mut base_nd) = (Vec::new(), Vec::new());
        let nd = Raster {
            derivatives: false,
            ..*cx
        };
        fragments(&nd, (0, 0, w), entries, &mut got_nd, &mut cache);
        fragments_in::<false>(&nd, (0, 0, w), entries, &mut base_nd, &mut cache);
        assert_eq!(got_nd.len(), entries.len());
        assert_eq!(base_nd.len(), entries.len());
        let (mut zero, mut scalar) = (0, 0);
        for (k, e) in entries.iter().enumerate() {
            // The reference derives its surface afresh, without the cache.
            let s = cx.setup.surf(e.1);
            let want = fragment(cx, diffs, e.0 % w, e.0 / w, e.1, e.2, &(s, s.bary_terms()));
            assert_eq!(bits(&got[k]), bits(&want), "entry {e:?}");
            assert_eq!(bits(&base[k]), bits(&want), "entry {e:?}, baseline copy");
            // Every other attribute the same bits; the derivatives zero in the lanes, the
            // scalar function's on its path.
            let no_d = |f: &Frag| {
                let mut f = *f;
                (f.dpdx, f.dpdy) = (Vec3::ZERO, Vec3::ZERO);
                bits(&f)
            };
            for f in [&got_nd[k], &base_nd[k]] {
                assert_eq!(no_d(f), no_d(&want), "entry {e:?}, no derivatives");
                let d = [f.dpdx, f.dpdy].map(|v| v.to_array().map(f32::to_bits));
                if d == [Vec3::ZERO, Vec3::ZERO].map(|v| v.to_array().map(f32::to_bits)) {
                    zero += 1;
                } else {
                    let wd = [want.dpdx, want.dpdy].map(|v| v.to_array().map(f32::to_bits));
                    assert_eq!(d, wd, "entry {e:?}, no derivatives");
                    scalar += 1;
                }
            }
        }
        // Both paths taken: lanes (without derivatives) and the scalar function.
        assert!(zero > 0 && scalar > 0, "{zero} lanes, {scalar} scalar");
    }

    /// The AVX2 copy's lanes against the baseline copy's, bit for bit (every NaN as one: see
    /// `lanes256::testing::nan_bits`), every output of every lane (also of the lanes that the
    /// scalar path recomputes, and the mask saying which):
    /// real surfaces and rays through their centroids, then with a share of their floats,
    /// the rays, the view and its differentials replaced by NaN, ±∞, ±0, subnormals, huge
    /// values and random bits; perspective and parallel views, with and without derivatives.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lanes_are_the_baseline_lanes() {
        use crate::lanes256::testing::{has_avx2, nan_bits, value, wild3};
        if !has_avx2() {
            return;
        }
        type Diffs = (Vec3, Vec3, Vec3, Vec3);
        #[target_feature(enable = "avx2,fma,popcnt")]
        unsafe fn avx2<const D: bool>(v: &View, d: Diffs, s: &[Slot], inp: &Inputs) -> Lanes {
            // Safety: the test runs only on a CPU with AVX2; every index is a slot of `s`.
            unsafe { avx::lanes::<D>(lanes256::Avx2::assume(), v, d, s, inp) }
        }
        let (w, h) = (64, 48);
        let scene = sphere_scene(w, h, 1);
        let views = [
            View::new(&scene.camera, w, h).unwrap(),
            View::new(&pixel_camera(w, h), w, h).unwrap(),
        ];
        let setups =
            views.map(|v| setup::build(&scene, &v, Region::full(w, h), setup::BAND_ROWS, 1));
        let nsurf = setups[0].surfs.len() as u64;
        let mut r = crate::tests::xorshift(0x1234_5678_9abc_def1);
        let mut cache = Surfaces::default();
        let (mut common, mut rare) = (0u32, 0u32);
        for case in 0..20_000 {
            let wild = [0.0, 0.0, 0.01, 0.3][case % 4];
            let (mut view, setup) = (views[case / 4 % 2], &setups[case / 4 % 2]);
            for k in 0..cache.slots.len() {
                cache.fill(setup, (r() % nsurf) as u32, k);
                for f in cache.slots[k].f.iter_mut() {
                    if wild > 0.0 && r().is_multiple_of(8) {
                        *f = value(&mut r, 1.0, 100.0);
                    }
                }
            }
            let idx: [usize; L] =
                std::array::from_fn(|_| (r() % cache.slots.len() as u64) as usize);
            // Each lane's ray through its surface's centroid, moved by up to a few pixels.
            let (mut rx, mut ry) = ([0.0f32; L], [0.0f32; L]);
            for l in 0..L {
                let (s, _) = cache.slots[idx[l]].surf();
                let c = view.raster_from_camera(view.camera_from_world(s.centroid()));
                let (sx, sy) = (c.x + value(&mut r, 0.0, 3.0) as f64, c.y);
                rx[l] = ((sx - view.bx) * (1.0 / view.ax)) as f32;
                ry[l] = ((view.by - sy) * (1.0 / view.ay)) as f32;
                if wild > 0.0 && r().is_multiple_of(4) {
                    (rx[l], ry[l]) = (value(&mut r, wild, 2.0), value(&mut r, wild, 2.0));
                }
            }
            let mut diffs = view.ray_differentials();
            if wild > 0.0 && r().is_multiple_of(4) {
                view.eye = wild3(&mut r, wild, 200.0);
                view.forward = wild3(&mut r, wild, 1.0);
                diffs.1 = wild3(&mut r, wild, 0.1);
                diffs.2 = wild3(&mut r, wild, 0.1);
            }
            let inp = Inputs { idx, rx, ry };
            let bits = |o: &Lanes| {
                let f =
                    |c: &[[f32; L]]| c.iter().flatten().map(|&v| nan_bits(v)).collect::<Vec<_>>();
                (o.common, f(&o.cols), f(&o.dcols))
            };
            let slots = &cache.slots[..];
            let (want, want_nd) = (
                lanes::<true>(&view, diffs, slots, &inp),
                lanes::<false>(&view, diffs, slots, &inp),
            );
            // Safety: every index is a slot.
            let (got, got_nd) = unsafe {
                (
                    avx2::<true>(&view, diffs, slots, &inp),
                    avx2::<false>(&view, diffs, slots, &inp),
                )
            };
            assert_eq!(bits(&got), bits(&want), "case {case}");
            assert_eq!(bits(&got_nd), bits(&want_nd), "case {case}, no derivatives");
            common += want.common.count_ones();
            rare += L as u32 - want.common.count_ones();
        }
        // Both kinds of lanes, many of each.
        assert!(
            common > 20_000 && rare > 20_000,
            "{common} common, {rare} rare"
        );
    }

    /// The centroid by counts is `band::centroid`, bit for bit: every mask for n ≤ 4,
    /// scattered ones up to 8 (the full and the empty mask among them).
    #[test]
    fn centroid_by_counts_is_the_centroid() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        for n in 1..=8u32 {
            let lines = Lines::new(n);
            let nn = n * n;
            let full = full_mask(n);
            let mut masks: Vec<u64> = if nn <= 16 {
                (0..=full).collect()
            } else {
                (0..20_000)
                    .map(|_| {
                        seed ^= seed << 13;
                        seed ^= seed >> 7;
                        seed ^= seed << 17;
                        seed & full & (seed >> 3 | seed << 5)
                    })
                    .collect()
            };
            masks.extend([0, full, 1, full >> 1, full & !1]);
            for mask in masks {
                for (px, py) in [(0u32, 0u32), (7, 3), (1279, 1023), (u32::MAX, 40_000)] {
                    let bits = |(x, y): (f64, f64)| (x.to_bits(), y.to_bits());
                    assert_eq!(
                        bits(lines.centroid(px, py, mask)),
                        bits(crate::band::centroid(px, py, mask, n)),
                        "n {n} mask {mask:#x} pixel ({px}, {py})"
                    );
                }
            }
        }
    }

    #[test]
    fn lanes_are_the_scalar_fragment() {
        let scene = sphere_scene(97, 61, 2);
        assert!(lanes_match(&scene, 2) > 1000);
        let mut scene = sphere_scene(80, 60, 3);
        scene.camera = pixel_camera(80, 60);
        scene.camera.eye = glam::Vec3::new(30.0, 80.0, -100.0);
        assert!(lanes_match(&scene, 3) > 1000);
        assert!(lanes_match(&sphere_scene(50, 40, 8), 8) > 1000);
    }
}
