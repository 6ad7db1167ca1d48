//! The bump step's offsets and normals stages (`bump::offsets`, `bump::normals`) on 256-bit
//! AVX registers, for the AVX2 copy: the tangent frames, steps and the four offset points'
//! texture coordinates of eight fragments a chunk, with the fragments' P, N, dP/dx, dP/dy
//! read by AVX2 gathers; then the perturbed normals from the heights. Owns nothing else; the
//! baseline copy, the heights and the scalar paths of rare lanes stay in bump.rs.
//!
//! `wide::f32x8` in a baseline build is two SSE halves even inside a `#[target_feature]`
//! function, so bump.rs's lane code runs every operation twice (callgrind, photo 20 at aa 4:
//! the offsets stage 55.6 M instructions, 1 515 a chunk). Here each is one instruction on one
//! register and is the same IEEE operation in the same order as bump.rs's (`wide`'s
//! `max`/`min` with a non-NaN right operand are `maxps`/`minps`, its selects are bit blends
//! of whole-lane masks, `f32::floor` is `roundps`; no fused multiply-add), so the same bits
//! (bump.rs's tests `avx2_copy_gives_the_same_bits_as_the_baseline` and
//! `normals_copies_agree_on_extreme_heights` compare the two copies).
//! The rare lanes that take a scalar path there take the same scalar code here.

use super::{Chunk, L, Run, Scratch, V3};
use crate::band::Frag;
use crate::texspace::FACE_TOLERANCE;
use core::arch::x86_64::*;
use glam::Vec3;
use wide::f32x8;

type F = __m256;

/// Three coordinates of eight vectors, on 256-bit registers (bump.rs's `V3`).
#[derive(Clone, Copy)]
struct W3 {
    x: F,
    y: F,
    z: F,
}

// Safety (every intrinsic below): these functions are inlined only into `offsets` and
// `normals`, whose contract is that they run inside bump.rs's `stage_avx2`
// (`#[target_feature(enable = "avx2,fma")]`, called when the CPU has both); no fused
// multiply-add is written.
#[inline(always)]
fn splat(v: f32) -> F {
    unsafe { _mm256_set1_ps(v) }
}
#[inline(always)]
fn add(a: F, b: F) -> F {
    unsafe { _mm256_add_ps(a, b) }
}
#[inline(always)]
fn sub(a: F, b: F) -> F {
    unsafe { _mm256_sub_ps(a, b) }
}
#[inline(always)]
fn mul(a: F, b: F) -> F {
    unsafe { _mm256_mul_ps(a, b) }
}
#[inline(always)]
fn and(a: F, b: F) -> F {
    unsafe { _mm256_and_ps(a, b) }
}
#[inline(always)]
fn or(a: F, b: F) -> F {
    unsafe { _mm256_or_ps(a, b) }
}
/// `wide`'s `a.max(b)` for a `b` that is not NaN.
#[inline(always)]
fn max(a: F, b: F) -> F {
    unsafe { _mm256_max_ps(a, b) }
}
/// `wide`'s `a.min(b)` for a `b` that is not NaN.
#[inline(always)]
fn min(a: F, b: F) -> F {
    unsafe { _mm256_min_ps(a, b) }
}
#[inline(always)]
fn le(a: F, b: F) -> F {
    unsafe { _mm256_cmp_ps::<_CMP_LE_OS>(a, b) }
}
#[inline(always)]
fn lt(a: F, b: F) -> F {
    unsafe { _mm256_cmp_ps::<_CMP_LT_OS>(a, b) }
}
#[inline(always)]
fn eq(a: F, b: F) -> F {
    unsafe { _mm256_cmp_ps::<_CMP_EQ_OQ>(a, b) }
}
/// `m.select(a, b)` for a mask of whole lanes.
#[inline(always)]
fn sel(m: F, a: F, b: F) -> F {
    unsafe { _mm256_blendv_ps(b, a, m) }
}
#[inline(always)]
fn bits(m: F) -> i32 {
    unsafe { _mm256_movemask_ps(m) }
}
#[inline(always)]
fn abs(v: F) -> F {
    unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), v) }
}
/// bump.rs's `finite`: |v| < ∞.
#[inline(always)]
fn finite(v: F) -> F {
    lt(abs(v), splat(f32::INFINITY))
}
#[inline(always)]
fn to_wide(v: F) -> f32x8 {
    let mut a = [0.0f32; L];
    // Safety: eight f32 are stored into an array of eight.
    unsafe { _mm256_storeu_ps(a.as_mut_ptr(), v) };
    f32x8::from(a)
}
#[inline(always)]
fn from_wide(v: f32x8) -> F {
    // Safety: eight f32 are loaded from an array of eight.
    unsafe { _mm256_loadu_ps(v.as_array().as_ptr()) }
}

impl W3 {
    #[inline(always)]
    fn splat(v: Vec3) -> W3 {
        W3 {
            x: splat(v.x),
            y: splat(v.y),
            z: splat(v.z),
        }
    }
    #[inline(always)]
    fn from_v3(v: V3) -> W3 {
        W3 {
            x: from_wide(v.x),
            y: from_wide(v.y),
            z: from_wide(v.z),
        }
    }
    #[inline(always)]
    fn to_v3(self) -> V3 {
        V3 {
            x: to_wide(self.x),
            y: to_wide(self.y),
            z: to_wide(self.z),
        }
    }
    /// As `V3::dot`: (x·x' + y·y') + z·z'.
    #[inline(always)]
    fn dot(self, o: W3) -> F {
        add(add(mul(self.x, o.x), mul(self.y, o.y)), mul(self.z, o.z))
    }
    /// As `V3::cross`.
    #[inline(always)]
    fn cross(self, o: W3) -> W3 {
        W3 {
            x: sub(mul(self.y, o.z), mul(o.y, self.z)),
            y: sub(mul(self.z, o.x), mul(o.z, self.x)),
            z: sub(mul(self.x, o.y), mul(o.x, self.y)),
        }
    }
    #[inline(always)]
    fn scale(self, s: F) -> W3 {
        W3 {
            x: mul(self.x, s),
            y: mul(self.y, s),
            z: mul(self.z, s),
        }
    }
    #[inline(always)]
    fn add(self, o: W3) -> W3 {
        W3 {
            x: add(self.x, o.x),
            y: add(self.y, o.y),
            z: add(self.z, o.z),
        }
    }
    #[inline(always)]
    fn sub(self, o: W3) -> W3 {
        W3 {
            x: sub(self.x, o.x),
            y: sub(self.y, o.y),
            z: sub(self.z, o.z),
        }
    }
    /// As `V3::try_normalize`.
    #[inline(always)]
    fn try_normalize(self) -> (W3, F) {
        // Safety: as above.
        let rcp = unsafe { _mm256_div_ps(splat(1.0), _mm256_sqrt_ps(self.dot(self))) };
        let ok = and(finite(rcp), lt(splat(0.0), rcp));
        (self.scale(rcp), ok)
    }
}

/// f32s per fragment record.
const STRIDE: usize = size_of::<Frag>() / 4;

/// Chunk `c`'s fragments: `run[c·8 + l]`, a short last chunk repeating its last fragment.
#[inline(always)]
fn lanes_of(run: &[u32], c: usize) -> [u32; L] {
    std::array::from_fn(|l| run[(c * L + l).min(run.len() - 1)])
}

/// The element offsets `i·STRIDE` (in f32s from `frags`' start) of chunk `c`'s fragments
/// for the AVX2 gathers, when every index is in `frags` and the offsets fit an i32; else
/// `None` (bump.rs's checked loads, which fail as they do there on a bad index). A full
/// chunk's eight indices are loaded, checked and scaled on one register.
#[inline(always)]
fn elements(frags: &[Frag], run: &[u32], c: usize) -> Option<__m256i> {
    if frags.is_empty() || frags.len() >= (i32::MAX as usize - 16) / STRIDE {
        return None;
    }
    // Safety (the intrinsics): as above; the loads read eight u32.
    unsafe {
        let v = match run.get(c * L..c * L + L) {
            Some(full) => _mm256_loadu_si256(full.as_ptr().cast()),
            None => _mm256_loadu_si256(lanes_of(run, c).as_ptr().cast()),
        };
        // Every index ≤ len − 1, unsigned (len − 1 < 2³¹ here).
        let last = _mm256_set1_epi32((frags.len() - 1) as i32);
        let inside = _mm256_cmpeq_epi32(_mm256_max_epu32(v, last), last);
        if _mm256_movemask_epi8(inside) != -1 {
            return None;
        }
        // i < len < (2³¹ − 17) / STRIDE: i·STRIDE + 3 + the field offset fits an i32.
        Some(_mm256_mullo_epi32(v, _mm256_set1_epi32(STRIDE as i32)))
    }
}

/// The chunk's `Vec3` field at byte offset `off`: AVX2 gathers at the element offsets `at`
/// ([`elements`]), else bump.rs's checked loads of the fragments `lanes_of(run, c)`.
#[inline(always)]
fn gather(
    frags: &[Frag],
    at: Option<__m256i>,
    run: &[u32],
    c: usize,
    off: usize,
    get: impl Fn(&Frag) -> Vec3,
) -> W3 {
    let Some(at) = at else {
        let idx = lanes_of(run, c).map(|i| i as usize);
        return W3::from_v3(V3::gather(frags, &idx, get));
    };
    let base = frags.as_ptr().cast::<f32>();
    // Safety: Frag's size and the field offset are multiples of 4 (f32 fields; checked
    // below at compile time), every index is below frags.len() (`elements`), so each lane
    // reads the f32 at `base + 4·(i·STRIDE + off/4 + c)`, c < 3, inside fragment i's Vec3.
    unsafe {
        let v = _mm256_add_epi32(at, _mm256_set1_epi32((off / 4) as i32));
        let one = _mm256_set1_epi32(1);
        let vy = _mm256_add_epi32(v, one);
        let vz = _mm256_add_epi32(vy, one);
        W3 {
            x: _mm256_i32gather_ps::<4>(base, v),
            y: _mm256_i32gather_ps::<4>(base, vy),
            z: _mm256_i32gather_ps::<4>(base, vz),
        }
    }
}

const _: () = assert!(size_of::<Frag>().is_multiple_of(4));
const P_AT: usize = core::mem::offset_of!(Frag, p);
const N_AT: usize = core::mem::offset_of!(Frag, n);
const DPDX_AT: usize = core::mem::offset_of!(Frag, dpdx);
const DPDY_AT: usize = core::mem::offset_of!(Frag, dpdy);
const _: () = assert!(
    P_AT.is_multiple_of(4)
        && N_AT.is_multiple_of(4)
        && DPDX_AT.is_multiple_of(4)
        && DPDY_AT.is_multiple_of(4)
);

/// bump.rs's `wrap::<true>` (`texture::wrap` on eight lanes).
#[inline(always)]
fn wrap(v: F) -> F {
    let inside = and(
        le(splat(-FACE_TOLERANCE), v),
        le(v, splat(1.0 + FACE_TOLERANCE)),
    );
    let fin = finite(v);
    let m = bits(inside);
    if m == 0xFF {
        return kept(v);
    }
    // Safety: as above.
    let fl = unsafe { _mm256_round_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(v) };
    let frac = sub(v, fl);
    if m == 0 && bits(fin) == 0xFF {
        return frac;
    }
    sel(inside, kept(v), sel(fin, frac, splat(0.0)))
}

/// Closures are functions of their own, compiled without AVX2 (their intrinsics then
/// become calls): what `offsets` computes more than once is these `#[inline(always)]`
/// functions instead.
#[inline(always)]
fn kept(v: F) -> F {
    min(max(v, splat(0.0)), splat(1.0))
}

/// The linear part of the texture map (bump.rs's `TexMap::vector`).
#[inline(always)]
fn vector(cols: &[W3; 3], v: W3) -> W3 {
    cols[0]
        .scale(v.x)
        .add(cols[1].scale(v.y))
        .add(cols[2].scale(v.z))
}

/// bump.rs's step along `a`: twice the pixel footprint, within [dmin, dmax].
#[inline(always)]
fn step(dx: W3, dy: W3, a: W3, dmin: F, dmax: F) -> F {
    let (ex, ey) = (dx.dot(a), dy.dot(a));
    // Safety: as above.
    let d = mul(splat(2.0), unsafe {
        _mm256_sqrt_ps(add(mul(ex, ex), mul(ey, ey)))
    });
    sel(finite(d), min(max(d, dmin), dmax), dmax)
}

/// `texture::tex_coord_init` along one axis.
#[inline(always)]
fn coord(q: F, mn: F, inv: F) -> F {
    wrap(mul(sub(abs(q), mn), inv))
}

/// bump.rs's `offsets`, the same results bit for bit (see the module doc).
///
/// # Safety
/// The CPU must have AVX2 and the caller must be compiled with it (bump.rs's `stage_avx2`).
#[inline(always)]
pub(super) unsafe fn offsets(r: &Run, frags: &[Frag], sc: &mut Scratch) {
    let run = r.run;
    let nchunks = run.len().div_ceil(L);
    let npts = nchunks * 4 * L;
    for col in [&mut sc.x, &mut sc.y, &mut sc.z, &mut sc.heights] {
        // Every element is written before it is read: only the length matters.
        col.resize(npts, 0.0);
    }
    sc.chunks.clear();
    let m = r.map;
    let cols = [
        W3::from_v3(m.cols[0]),
        W3::from_v3(m.cols[1]),
        W3::from_v3(m.cols[2]),
    ];
    let tr = W3::from_v3(m.translation);
    let (mn, inv) = (W3::from_v3(m.min), W3::from_v3(m.inv_extent));
    let (dmin, dmax) = (from_wide(r.dmin), from_wide(r.dmax));
    // Not `Option::map`: a closure would be compiled without AVX2 (see `kept`).
    #[allow(clippy::manual_map)]
    let foot = match r.footprint {
        Some((a, b)) => Some((W3::splat(a), W3::splat(b))),
        None => None,
    };
    let cols_ok = [&sc.x, &sc.y, &sc.z].iter().all(|col| col.len() >= npts);
    assert!(cols_ok, "the columns were just resized to {npts}");
    let dst = [sc.x.as_mut_ptr(), sc.y.as_mut_ptr(), sc.z.as_mut_ptr()];
    for c in 0..nchunks {
        // The chunk's fragments; a short last chunk repeats its last fragment.
        let at = elements(frags, run, c);
        let p = gather(frags, at, run, c, P_AT, |f| f.p);
        let n = gather(frags, at, run, c, N_AT, |f| f.n);
        let dpdx = gather(frags, at, run, c, DPDX_AT, |f| f.dpdx);
        let (dx, dy) = match foot {
            Some(ab) => ab,
            None => (dpdx, gather(frags, at, run, c, DPDY_AT, |f| f.dpdy)),
        };
        // The tangent Dp: dP/dx when usable, else a triangle edge.
        let mut dp = dpdx;
        let mut cr = dp.cross(n);
        let d2 = dp.dot(dp);
        let zero = splat(0.0);
        let unusable = or(
            le(
                cr.dot(cr),
                mul(splat(1e-12), max(d2, splat(f32::MIN_POSITIVE))),
            ),
            and(and(eq(dp.x, zero), eq(dp.y, zero)), eq(dp.z, zero)),
        );
        let um = bits(unusable);
        if um != 0 {
            let (mut w, idx) = (dp.to_v3(), lanes_of(run, c));
            for l in (0..L).filter(|&l| um & (1 << l) != 0) {
                let e1 = r
                    .surfs
                    .get(frags[idx[l] as usize].surf as usize)
                    .map_or(Vec3::ZERO, |s| s.e1);
                w.set_lane(l, e1);
            }
            dp = W3::from_v3(w);
            cr = dp.cross(n);
        }
        // Report §II-1.1: U = normalize(Dp × N), V = N × U; any perpendicular when Dp × N
        // cannot be normalised.
        let (mut u, ok) = cr.try_normalize();
        let okm = bits(ok);
        if okm != 0xFF {
            let (mut w, nn) = (u.to_v3(), n.to_v3());
            for l in (0..L).filter(|&l| okm & (1 << l) == 0) {
                w.set_lane(l, nn.lane(l).any_orthonormal_vector());
            }
            u = W3::from_v3(w);
        }
        let v = n.cross(u);
        // Steps: twice the distance between two pixels, measured on the surface along U and
        // V (report §II-1.3), from the per-pixel derivatives or the per-figure estimate.
        let (du, dv) = (step(dx, dy, u, dmin, dmax), step(dx, dy, v, dmin, dmax));
        // P ± ΔU·U, P ± ΔV·V in the figure's initial coordinates: P mapped once, the
        // displacements through the linear part.
        let q = vector(&cols, p).add(tr);
        let (qu, qv) = (vector(&cols, u.scale(du)), vector(&cols, v.scale(dv)));
        // The four points' coordinates straight into the columns (no bounds check per
        // store: the columns hold `npts` = 32 · nchunks f32, checked once above).
        let at = 4 * c * L;
        // Safety: at + 4·L ≤ npts ≤ each column's length (`cols_ok`).
        unsafe {
            store_point(&dst, at, q.add(qu), &mn, &inv);
            store_point(&dst, at + L, q.sub(qu), &mn, &inv);
            store_point(&dst, at + 2 * L, q.add(qv), &mn, &inv);
            store_point(&dst, at + 3 * L, q.sub(qv), &mn, &inv);
        }
        sc.chunks.push(Chunk {
            n: n.to_v3(),
            u: u.to_v3(),
            v: v.to_v3(),
            du: to_wide(du),
            dv: to_wide(dv),
        });
    }
}

/// Stores the texture coordinates of the eight points `q` (figure's initial coordinates) at
/// `dst[axis][at..at + 8]`.
///
/// # Safety
/// Each of the three columns must hold at least `at + 8` f32.
#[inline(always)]
unsafe fn store_point(dst: &[*mut f32; 3], at: usize, q: W3, mn: &W3, inv: &W3) {
    // Safety: the caller's contract (AVX2: as above).
    unsafe {
        _mm256_storeu_ps(dst[0].add(at), coord(q.x, mn.x, inv.x));
        _mm256_storeu_ps(dst[1].add(at), coord(q.y, mn.y, inv.y));
        _mm256_storeu_ps(dst[2].add(at), coord(q.z, mn.z, inv.z));
    }
}

/// `frags[idx[l]].ns = (ns.x[l], ns.y[l], ns.z[l])` for the eight lanes: x and y interleaved
/// in pairs and stored eight bytes at a time, z one lane at a time (16 stores, no round trip
/// through memory).
///
/// # Safety
/// AVX2 (as above); `idx` holds eight indices, each below the length of the fragments at
/// `frags`.
#[inline(always)]
unsafe fn store_normals(frags: *mut Frag, idx: &[u32], ns: W3) {
    // Safety: the caller's contract; `ns` is three f32 in a row (glam's `Vec3` is
    // `repr(C)`), written with unaligned stores.
    unsafe {
        let halves = [
            (
                _mm256_castps256_ps128(ns.x),
                _mm256_castps256_ps128(ns.y),
                _mm256_castps256_ps128(ns.z),
            ),
            (
                _mm256_extractf128_ps::<1>(ns.x),
                _mm256_extractf128_ps::<1>(ns.y),
                _mm256_extractf128_ps::<1>(ns.z),
            ),
        ];
        for (h, (x, y, z)) in halves.into_iter().enumerate() {
            let at = |l: usize| (&raw mut (*frags.add(idx[4 * h + l] as usize)).ns).cast::<f32>();
            let (lo, hi) = (
                _mm_castps_pd(_mm_unpacklo_ps(x, y)),
                _mm_castps_pd(_mm_unpackhi_ps(x, y)),
            );
            let (p0, p1, p2, p3) = (at(0), at(1), at(2), at(3));
            _mm_store_sd(p0.cast::<f64>(), lo);
            _mm_storeh_pd(p1.cast::<f64>(), lo);
            _mm_store_sd(p2.cast::<f64>(), hi);
            _mm_storeh_pd(p3.cast::<f64>(), hi);
            p0.add(2)
                .cast::<i32>()
                .write_unaligned(_mm_extract_ps::<0>(z));
            p1.add(2)
                .cast::<i32>()
                .write_unaligned(_mm_extract_ps::<1>(z));
            p2.add(2)
                .cast::<i32>()
                .write_unaligned(_mm_extract_ps::<2>(z));
            p3.add(2)
                .cast::<i32>()
                .write_unaligned(_mm_extract_ps::<3>(z));
        }
    }
}

/// The chunk's four heights (+U, −U, +V, −V) at `heights[32c + 8k + lane]`.
#[inline(always)]
fn heights(h: &[f32], c: usize, k: usize) -> F {
    let at = (4 * c + k) * L;
    let src = &h[at..at + L];
    // Safety: `src` holds eight f32.
    unsafe { _mm256_loadu_ps(src.as_ptr()) }
}

/// bump.rs's `normals`, the same results bit for bit: the central differences, the tilted
/// normal and its normalisation on 256-bit registers (the same IEEE operations in the same
/// order), the rare lanes that overflow through the same scalar code. Returns whether every
/// height of the block is finite (bump.rs reports the first one that is not).
///
/// # Safety
/// As [`offsets`].
#[inline(always)]
pub(super) unsafe fn normals(r: &Run, frags: &mut [Frag], sc: &Scratch) -> bool {
    let run = r.run;
    let (two, k, inf) = (splat(2.0), from_wide(r.k), splat(f32::INFINITY));
    // Any lane of any height that is NaN or infinite: |h| < ∞ fails (unordered counts).
    let mut bad = splat(0.0);
    for (c, ch) in sc.chunks.iter().enumerate() {
        // Not `array::map`: a closure would be compiled without AVX2 (see `kept`).
        let (h0, h1) = (heights(&sc.heights, c, 0), heights(&sc.heights, c, 1));
        let (h2, h3) = (heights(&sc.heights, c, 2), heights(&sc.heights, c, 3));
        for h in [h0, h1, h2, h3] {
            // Safety: as above.
            bad = or(bad, unsafe { _mm256_cmp_ps::<_CMP_NLT_UQ>(abs(h), inf) });
        }
        let (u, v, n) = (W3::from_v3(ch.u), W3::from_v3(ch.v), W3::from_v3(ch.n));
        // Central differences along U and V (report §II-1.2).
        // Safety: as above.
        let fu = unsafe { _mm256_div_ps(sub(h0, h1), mul(two, from_wide(ch.du))) };
        let fv = unsafe { _mm256_div_ps(sub(h2, h3), mul(two, from_wide(ch.dv))) };
        let g = u.scale(fu).add(v.scale(fv));
        let d = n.sub(g.scale(k));
        let (ns, ok) = d.try_normalize();
        let okm = bits(ok);
        let lanes = L.min(run.len() - c * L);
        if okm == 0xFF && lanes == L && elements(frags, run, c).is_some() {
            // Safety: the chunk is full and every index of it is below frags.len()
            // (`elements`).
            unsafe { store_normals(frags.as_mut_ptr(), &run[c * L..c * L + L], ns) };
            continue;
        }
        let mut out = [[0.0f32; L]; 3];
        for (o, v) in out.iter_mut().zip([ns.x, ns.y, ns.z]) {
            // Safety: eight f32 are stored into an array of eight.
            unsafe { _mm256_storeu_ps(o.as_mut_ptr(), v) };
        }
        if okm == 0xFF {
            for (l, &i) in run[c * L..c * L + lanes].iter().enumerate() {
                frags[i as usize].ns = Vec3::new(out[0][l], out[1][l], out[2][l]);
            }
            continue;
        }
        let (g, d) = (g.to_v3(), d.to_v3());
        for l in 0..lanes {
            let f = &mut frags[run[c * L + l] as usize];
            f.ns = if okm & (1 << l) != 0 {
                Vec3::new(out[0][l], out[1][l], out[2][l])
            } else {
                super::steep(g.lane(l), d.lane(l), f.n)
            };
        }
    }
    bits(bad) == 0
}
