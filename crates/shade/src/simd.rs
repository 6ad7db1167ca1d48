//! The SIMD built-ins of the compiled texture code: one function per built-in of SPEC §4 that a
//! texture function may call, each on eight `f32` lanes (`wide::f32x8`). Owns the lane-wise
//! mathematics only; it knows nothing about registers, batches or the IR.
//!
//! Every function is `#[inline(always)]` so that the VM's per-op loop (vm.rs) and the
//! hand-written SIMD benchmark inline it alike. The accuracy figures in each doc are absolute
//! errors against the `f64` function (std or `soltex_noise`) on the stated range, measured by
//! the tests at the end of this file (`accuracy_*`), which fail if a figure is exceeded.
//!
//! Masks (booleans) are lanes with all bits set (true) or clear (false), as `wide`'s
//! comparisons produce them.

use bytemuck::cast;
use soltex_noise::lanes;
use wide::{f32x8, i32x8};

/// All lanes true.
#[inline(always)]
pub fn mask_true() -> f32x8 {
    cast(i32x8::splat(-1))
}

/// Whether any lane of a mask is true.
#[inline(always)]
pub fn any(m: f32x8) -> bool {
    m.any()
}

/// `sin x`. Within 2e-7 of f64 on [-100, 100] (wide, Cephes-style reduction; the error grows
/// with |x| as the f32 reduction loses bits: ≈ |x|·6e-8 beyond).
#[inline(always)]
pub fn sin(x: f32x8) -> f32x8 {
    x.sin()
}

/// `cos x`. Within 2e-7 of f64 on [-100, 100] (as [`sin`]).
#[inline(always)]
pub fn cos(x: f32x8) -> f32x8 {
    x.cos()
}

/// `tan x`. Relative error within 1e-6 of f64 on [-1.5, 1.5].
#[inline(always)]
pub fn tan(x: f32x8) -> f32x8 {
    x.tan()
}

/// `exp x`. Relative error within 3e-7 of f64 on [-80, 80].
#[inline(always)]
pub fn exp(x: f32x8) -> f32x8 {
    x.exp()
}

/// [`exp`] of `n` chunks, `dst[k] = exp(src[k])`, in 256-bit AVX2 code: the VM's AVX2 copy
/// runs its `exp` instructions through here (one call per instruction, not per chunk).
/// `wide` on the baseline target computes `f32x8::exp` as two SSE halves; this is the same
/// sequence of IEEE operations on one 256-bit register (no fused multiply-add: `wide`'s
/// `mul_add` without FMA is a multiply then an add; the rounding to an integer by the
/// converting instruction, as `wide`'s SSE2 `round_ties_even`), so the same bits for every
/// input (tested on every f32, `exp_avx2_is_wide_exp_on_every_f32`).
///
/// # Safety
/// The CPU must have AVX2; `src` and `dst` must be valid for `n` chunks (they may be equal).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn exp_chunks_avx2(src: *const f32x8, dst: *mut f32x8, n: usize) {
    for k in 0..n {
        // Safety: the caller's contract; f32x8 is 32 bytes, aligned to 32.
        unsafe {
            let x = core::arch::x86_64::_mm256_load_ps(src.add(k).cast::<f32>());
            core::arch::x86_64::_mm256_store_ps(dst.add(k).cast::<f32>(), exp256(x));
        }
    }
}

/// `wide`'s `f32x8::exp` (1.7, the baseline target's code path) on a `__m256`, step by step.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn exp256(x: core::arch::x86_64::__m256) -> core::arch::x86_64::__m256 {
    use core::arch::x86_64::*;
    let c = _mm256_set1_ps;
    let mul = |a, b| _mm256_mul_ps(a, b);
    let add = |a, b| _mm256_add_ps(a, b);
    let sub = |a, b| _mm256_sub_ps(a, b);
    // `m.select(a, b)` for masks of whole lanes.
    let sel = |m, a, b| _mm256_blendv_ps(b, a, m);
    let lt = |a, b| _mm256_cmp_ps::<_CMP_LT_OS>(a, b);
    let gt = |a, b| _mm256_cmp_ps::<_CMP_LT_OS>(b, a);
    let ones = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    let not = |m| _mm256_xor_ps(m, ones);
    let and = |a, b| _mm256_and_ps(a, b);
    // vm_pow2n: 2ⁿ for integral n, built in the exponent field (subnormal results apart).
    let pow2n = |v: __m256| {
        let a = add(v, add(c(127.0), c(8_388_608.0)));
        let std = _mm256_castsi256_ps(_mm256_slli_epi32::<23>(_mm256_castps_si256(a)));
        let is_sub = lt(v, c(-126.0));
        if _mm256_movemask_ps(is_sub) != 0 {
            let valid = _mm256_cmp_ps::<_CMP_LE_OS>(c(-149.0), v);
            let shift = _mm256_cvttps_epi32(add(v, c(149.0)));
            let shift = _mm256_and_si256(shift, _mm256_castps_si256(valid));
            let mantissa = _mm256_sllv_epi32(_mm256_set1_epi32(1), shift);
            let sub_result = and(_mm256_castsi256_ps(mantissa), valid);
            sel(is_sub, sub_result, std)
        } else {
            std
        }
    };
    // is_finite: the exponent field is not all ones.
    let emask = _mm256_set1_epi32(0xFF00_0000_u32 as i32);
    let shifted = _mm256_slli_epi32::<1>(_mm256_castps_si256(x));
    let finite = not(_mm256_castsi256_ps(_mm256_cmpeq_epi32(
        _mm256_and_si256(shifted, emask),
        emask,
    )));
    let neg_underflow = and(lt(x, c(-103.63)), finite);
    if _mm256_movemask_ps(neg_underflow) == 0xFF {
        return _mm256_setzero_ps();
    }
    let max_r = c(127.0);
    // round_ties_even by SSE2's conversion: 0x8000_0000 (out of range) keeps the value.
    let t = mul(x, c(std::f32::consts::LOG2_E));
    let ti = _mm256_cvtps_epi32(t);
    let big_int = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
        ti,
        _mm256_set1_epi32(0x8000_0000_u32 as i32),
    ));
    let r = sel(big_int, t, _mm256_cvtepi32_ps(ti));
    let big = gt(r, max_r);
    let r_safe = sel(big, max_r, r);
    let excess = sel(big, sub(r, max_r), _mm256_setzero_ps());
    let scale = pow2n(excess);
    // LN2D_HI, LN2D_LO (wide's literals).
    #[allow(clippy::excessive_precision)]
    let (ln2_hi, ln2_lo) = (0.693359375_f32, -2.12194440e-4_f32);
    let x1 = sub(x, mul(r, c(ln2_hi)));
    let x1 = sub(x1, mul(r, c(ln2_lo)));
    // wide's polynomial_5 with P0..P5 = 1/2, 1/6, …, 1/5040.
    let (p0, p1, p2, p3, p4, p5) = (
        c(1.0 / 2.0),
        c(1.0 / 6.0),
        c(1.0 / 24.0),
        c(1.0 / 120.0),
        c(1.0 / 720.0),
        c(1.0 / 5040.0),
    );
    let x2 = mul(x1, x1);
    let x4 = mul(x2, x2);
    let lo = add(mul(p1, x1), p0);
    let hi = add(mul(add(mul(p5, x1), p4), x4), lo);
    let z = add(mul(add(mul(p3, x1), p2), x2), hi);
    let z = add(mul(z, x2), x1);
    let n2 = pow2n(r_safe);
    let z = mul(mul(add(z, c(1.0)), scale), n2);
    let nan = _mm256_cmp_ps::<_CMP_UNORD_Q>(x, x);
    let nan_pow = _mm256_castsi256_ps(_mm256_set1_epi32(0x7FC0_0000 | 0x101 & 0x003F_FFFF));
    let mut result = sel(nan, nan_pow, z);
    let inf = c(f32::INFINITY);
    result = sel(and(gt(x, c(88.723)), finite), inf, result);
    result = sel(neg_underflow, _mm256_setzero_ps(), result);
    let sign = _mm256_set1_epi32(i32::MIN);
    let neg = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_castps_si256(x), sign),
        sign,
    ));
    let not_finite_not_nan = and(not(finite), not(nan));
    result = sel(and(not_finite_not_nan, not(neg)), inf, result);
    result = sel(and(not_finite_not_nan, neg), _mm256_setzero_ps(), result);
    result
}

/// `ln x` (NaN for x < 0, −∞ at 0). Within 2e-7 of f64 on [1e-3, 1e6] (relative to max(1,|ln x|)).
#[inline(always)]
pub fn ln(x: f32x8) -> f32x8 {
    x.ln()
}

/// `log10 x`. Within 2e-7 of f64 on [1e-3, 1e6] (relative to max(1, |log10 x|)).
#[inline(always)]
pub fn log10(x: f32x8) -> f32x8 {
    x.log10()
}

/// `sqrt x` (NaN for x < 0). Correctly rounded f32 (relative error ≤ 6e-8).
#[inline(always)]
pub fn sqrt(x: f32x8) -> f32x8 {
    x.sqrt()
}

/// `pow(a, b)` = aᵇ, with negative bases allowed for integral b (NaN otherwise), as f64's
/// `powf`. Relative error within 2e-6 of f64 for a ∈ [1e-3, 100], b ∈ [-4, 4].
#[inline(always)]
pub fn pow(a: f32x8, b: f32x8) -> f32x8 {
    a.powf_simd(b)
}

/// `floor x` (exact).
#[inline(always)]
pub fn floor(x: f32x8) -> f32x8 {
    floor_r::<false>(x)
}

/// `floor x` in the VM's AVX2 copy (`R`) or its baseline copy: `R` picks the instructions
/// that copy has (SSE4.1's rounding, see `soltex_noise::lanes`; AVX2's gathers in
/// [`hasard_r`], taken only where the CPU has them). Every `_r` function below is its plain
/// namesake with that choice, and gives the same bits either way.
#[inline(always)]
pub fn floor_r<const R: bool>(x: f32x8) -> f32x8 {
    lanes::floor_in::<R>(x)
}

/// `ceil x` (exact).
#[inline(always)]
pub fn ceil(x: f32x8) -> f32x8 {
    ceil_r::<false>(x)
}

#[inline(always)]
pub fn ceil_r<const R: bool>(x: f32x8) -> f32x8 {
    lanes::ceil_in::<R>(x)
}

/// `trunc x`: toward zero (exact).
#[inline(always)]
pub fn trunc(x: f32x8) -> f32x8 {
    x.trunc()
}

/// `round x`: to the nearest integer, halves away from zero (Pascal's `round`; exact).
#[inline(always)]
pub fn round(x: f32x8) -> f32x8 {
    let t = x.trunc();
    let half = (x - t).abs().simd_ge(f32x8::splat(0.5));
    let step = f32x8::ONE.copysign(x);
    half.select(t + step, t)
}

/// `frac x` = x − trunc(x) (Pascal's `frac`: keeps the sign of x; exact).
#[inline(always)]
pub fn frac(x: f32x8) -> f32x8 {
    x - x.trunc()
}

/// `abs x` (exact).
#[inline(always)]
pub fn abs(x: f32x8) -> f32x8 {
    x.abs()
}

/// `min(a, b)` (exact).
#[inline(always)]
pub fn min(a: f32x8, b: f32x8) -> f32x8 {
    a.min(b)
}

/// `max(a, b)` (exact).
#[inline(always)]
pub fn max(a: f32x8, b: f32x8) -> f32x8 {
    a.max(b)
}

/// `clamp(x, lo, hi)` = min(max(x, lo), hi) (exact).
#[inline(always)]
pub fn clamp(x: f32x8, lo: f32x8, hi: f32x8) -> f32x8 {
    x.max(lo).min(hi)
}

/// `mix(a, b, t)` = a + (b − a)·t (two f32 roundings).
#[inline(always)]
pub fn mix(a: f32x8, b: f32x8, t: f32x8) -> f32x8 {
    a + (b - a) * t
}

/// `smoothstep(e0, e1, x)`: t = clamp((x − e0)/(e1 − e0), 0, 1), t²(3 − 2t) (a few f32
/// roundings: within 5e-7 of f64); with e0 = e1 a step (0 below e0, 1 from e0 on), as the
/// interpreter does.
#[inline(always)]
pub fn smoothstep(e0: f32x8, e1: f32x8, x: f32x8) -> f32x8 {
    let t = ((x - e0) / (e1 - e0)).max(f32x8::ZERO).min(f32x8::ONE);
    let s = t * t * (f32x8::splat(3.0) - f32x8::splat(2.0) * t);
    let step = x.simd_lt(e0).select(f32x8::ZERO, f32x8::ONE);
    e0.simd_eq(e1).select(step, s)
}

/// `arctan x`. Within 2e-7 of f64 on [-100, 100].
#[inline(always)]
pub fn atan(x: f32x8) -> f32x8 {
    x.atan()
}

/// `atan2(y, x)`. Within 3e-7 of f64 over the plane ([-10, 10]²).
#[inline(always)]
pub fn atan2(y: f32x8, x: f32x8) -> f32x8 {
    y.atan2(x)
}

/// `mod` of two integers held as exact f32: a − b·trunc(a/b) (sign of a, like Pascal's and
/// Rust's `%`). Exact while |a|, |b| < 2²⁴.
#[inline(always)]
pub fn int_mod(a: f32x8, b: f32x8) -> f32x8 {
    a - b * (a / b).trunc()
}

/// `div` of two integers held as exact f32: trunc(a/b). Exact while |a|, |b| < 2²⁴ (an f32
/// quotient cannot round across an integer then).
#[inline(always)]
pub fn int_div(a: f32x8, b: f32x8) -> f32x8 {
    (a / b).trunc()
}

// ---------------------------------------------------------------------------------------------
// Hasard (report §I-2, SPEC §7.3).

/// The report's `Has` table in f32, and the same entries in the order the Y and Z lookups walk
/// them (`HAS_Y[k] = Has(y(k))`, `HAS_Z[k] = Has(z(k))`), so each lookup is one load.
pub(crate) struct HasTables {
    pub(crate) x: [f32; 32],
    pub(crate) y: [f32; 32],
    pub(crate) z: [f32; 32],
}

pub(crate) const fn has_tables() -> HasTables {
    let mut t = HasTables {
        x: [0.0; 32],
        y: [0.0; 32],
        z: [0.0; 32],
    };
    let mut k = 0;
    while k < 32 {
        t.x[k] = soltex_noise::HAS[k] as f32;
        // Same maps as soltex_noise::has_y_index / has_z_index (checked by a test).
        t.y[k] = soltex_noise::HAS[(2 * k) % 32 + (2 * k) / 32] as f32;
        t.z[k] = soltex_noise::HAS[(3 * k) % 32] as f32;
        k += 1;
    }
    t
}

/// The tables (simd256.rs's Hasard reads a padded copy, built from `has_tables`).
pub(crate) static HAS_T: HasTables = has_tables();

/// Cell of one scaled coordinate: (cell number mod 32 as i32, fraction). Non-finite input gives
/// a NaN fraction (which propagates) and cell 0.
#[inline(always)]
fn has_cell<const R: bool>(v: f32x8) -> (i32x8, f32x8) {
    let f = floor_r::<R>(v);
    let d = v - f;
    // f mod 32 in two's complement: exact for |f| < 2³¹ (f is an integer), and 0 beyond,
    // where every f32 is a multiple of 256 — as it is for infinities and NaN.
    let small = f.abs().simd_lt(f32x8::splat(2_147_483_648.0));
    let ki = small.select(f, f32x8::ZERO).trunc_int() & i32x8::splat(31);
    (ki, d)
}

/// The report's `Hasard(x, y, z, rep)` on eight points (rep = 0 means 1). Reads the table by
/// lane (no gather instruction is assumed). Against `soltex_noise::hasard` (f64) at the same
/// f32 inputs, on [-4, 4]³ with rep ∈ {0, 1, 2, 3}: within 1e-6 + 1.8e-7·max(|X|, |Y|, |Z|)
/// where X = 32·rep·x (the f32 rounding of the scaled coordinate; exact when rep is a power of
/// two, so within 1e-6 for rep = 1 or 2), except within 1e-5 of a cell face, where that
/// rounding may pick the neighbouring cell (Hasard jumps across faces; report §II).
#[inline(always)]
pub fn hasard(x: f32x8, y: f32x8, z: f32x8, rep: f32x8) -> f32x8 {
    hasard_r::<false>(x, y, z, rep)
}

#[inline(always)]
pub fn hasard_r<const R: bool>(x: f32x8, y: f32x8, z: f32x8, rep: f32x8) -> f32x8 {
    #[cfg(target_arch = "x86_64")]
    if R && lanes::Isa::avx2() {
        // Safety: the CPU has AVX2 (just checked; a cached flag).
        return unsafe { hasard_avx2(x, y, z, rep) };
    }
    hasard_walk::<R>(x, y, z, rep)
}

/// [`hasard`] in AVX2 code, with gathers (a call of its own: the VM's copies are SSE code,
/// and VEX-encoded code in between would cost more than the gathers save).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
unsafe fn hasard_avx2(x: f32x8, y: f32x8, z: f32x8, rep: f32x8) -> f32x8 {
    // Safety: AVX2 (the caller's contract); the indices are in 0..32 (has_cell).
    hasard_with::<true>(x, y, z, rep, |a, b, c| unsafe { has_gather(a, b, c) })
}

/// [`hasard`] reading the tables lane by lane.
#[inline(always)]
fn hasard_walk<const R: bool>(x: f32x8, y: f32x8, z: f32x8, rep: f32x8) -> f32x8 {
    hasard_with::<R>(x, y, z, rep, has_walk)
}

/// Hasard around a table reader: `lookup(X0, Y0, Z0)` returns Has(X0), Has(X1), HasY(Y0),
/// HasY(Y1), HasZ(Z0), HasZ(Z1), each cell in 0..32.
#[inline(always)]
fn hasard_with<const R: bool>(
    x: f32x8,
    y: f32x8,
    z: f32x8,
    rep: f32x8,
    lookup: impl FnOnce(i32x8, i32x8, i32x8) -> [f32x8; 6],
) -> f32x8 {
    let rep = rep.simd_eq(f32x8::ZERO).select(f32x8::ONE, rep);
    let s = f32x8::splat(32.0) * rep;
    let (x0, dx) = has_cell::<R>(x * s);
    let (y0, dy) = has_cell::<R>(y * s);
    let (z0, dz) = has_cell::<R>(z * s);
    let [hx0, hx1, hy0, hy1, hz0, hz1] = lookup(x0, y0, z0);
    let lerp = |a: f32x8, b: f32x8, t: f32x8| a + (b - a) * t;
    // Three lookups interpolated along X, as the report writes it (§I-2), then Y, then Z.
    let ax = lerp(hx0, hx1, dx);
    let ay = lerp(hy0, hy1, dx);
    let az = lerp(hz0, hz1, dx);
    let ay0 = lerp(ax, ay, dy);
    lerp(az, ay0, dz)
}

/// The six lookups lane by lane (no gather instruction assumed).
#[inline(always)]
fn has_walk(x0: i32x8, y0: i32x8, z0: i32x8) -> [f32x8; 6] {
    let (xi, yi, zi) = (x0.to_array(), y0.to_array(), z0.to_array());
    let t = &HAS_T;
    let mut hx0 = [0f32; 8];
    let mut hx1 = [0f32; 8];
    let mut hy0 = [0f32; 8];
    let mut hy1 = [0f32; 8];
    let mut hz0 = [0f32; 8];
    let mut hz1 = [0f32; 8];
    for l in 0..8 {
        // Indices are masked to 0..32 by has_cell, so `& 31` keeps them in bounds.
        let (a, b, c) = (
            xi[l] as usize & 31,
            yi[l] as usize & 31,
            zi[l] as usize & 31,
        );
        hx0[l] = t.x[a];
        hx1[l] = t.x[(a + 1) & 31];
        hy0[l] = t.y[b];
        hy1[l] = t.y[(b + 1) & 31];
        hz0[l] = t.z[c];
        hz1[l] = t.z[(c + 1) & 31];
    }
    [
        f32x8::new(hx0),
        f32x8::new(hx1),
        f32x8::new(hy0),
        f32x8::new(hy1),
        f32x8::new(hz0),
        f32x8::new(hz1),
    ]
}

/// The six Hasard lookups of eight points with AVX2 gathers: Has(X0), Has(X1), HasY(Y0),
/// HasY(Y1), HasZ(Z0), HasZ(Z1).
///
/// # Safety
/// The CPU must have AVX2; every index must be in 0..32.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn has_gather(x0: i32x8, y0: i32x8, z0: i32x8) -> [f32x8; 6] {
    use std::arch::x86_64::{_mm256_i32gather_ps, _mm256_loadu_si256, _mm256_storeu_ps};
    let t = &HAS_T;
    let next = |i: i32x8| (i + i32x8::splat(1)) & i32x8::splat(31);
    let g = |tab: &[f32; 32], i: i32x8| -> f32x8 {
        let idx: [i32; 8] = cast(i);
        let mut out = [0f32; 8];
        // Safety: AVX2 is there (the caller's contract); the loads and stores move 8 lanes
        // between arrays of 8; every index is in 0..32 and the table has 32 entries.
        unsafe {
            let r = _mm256_i32gather_ps::<4>(tab.as_ptr(), _mm256_loadu_si256(idx.as_ptr().cast()));
            _mm256_storeu_ps(out.as_mut_ptr(), r);
        }
        f32x8::new(out)
    };
    [
        g(&t.x, x0),
        g(&t.x, next(x0)),
        g(&t.y, y0),
        g(&t.y, next(y0)),
        g(&t.z, z0),
        g(&t.z, next(z0)),
    ]
}

// ---------------------------------------------------------------------------------------------
// Perlin's improved noise (2002) with a lattice period; fbm and turbulence (Perlin 1985).

/// Perlin's permutation: the one table, `soltex_noise`'s.
use soltex_noise::PERM;

#[inline(always)]
fn perm(i: u32) -> u32 {
    u32::from(PERM[(i & 255) as usize])
}

/// Lattice cell along one axis with modulus `m`: (index mod m, next index mod m, fraction),
/// per lane. Non-finite lanes get cell 0 (the caller turns them into NaN).
#[inline(always)]
fn noise_cell<const R: bool>(v: f32x8, m: u32) -> ([u32; 8], [u32; 8], f32x8) {
    let f = floor_r::<R>(v);
    let d = v - f;
    let fa = f.to_array();
    let mut i0 = [0u32; 8];
    let mut i1 = [0u32; 8];
    for l in 0..8 {
        let k = if fa[l].is_finite() {
            f64::from(fa[l]).rem_euclid(f64::from(m)) as u32 % m
        } else {
            0
        };
        i0[l] = k;
        i1[l] = (k + 1) % m;
    }
    (i0, i1, d)
}

#[inline(always)]
fn fade(t: f32x8) -> f32x8 {
    t * t * t * (t * (t * f32x8::splat(6.0) - f32x8::splat(15.0)) + f32x8::splat(10.0))
}

/// Dot product with one of Perlin's 12 gradients, chosen by the low 4 bits of `h`.
#[inline(always)]
fn grad(h: i32x8, x: f32x8, y: f32x8, z: f32x8) -> f32x8 {
    let h = h & i32x8::splat(15);
    let lt8: f32x8 = cast(h.simd_lt(i32x8::splat(8)));
    let lt4: f32x8 = cast(h.simd_lt(i32x8::splat(4)));
    let xz: f32x8 = cast(h.simd_eq(i32x8::splat(12)) | h.simd_eq(i32x8::splat(14)));
    let u = lt8.select(x, y);
    let v = lt4.select(y, xz.select(x, z));
    let neg_u: f32x8 = cast((h & i32x8::splat(1)) << 31);
    let neg_v: f32x8 = cast((h & i32x8::splat(2)) << 30);
    (u ^ neg_u) + (v ^ neg_v)
}

/// Noise with the lattice wrapping every `m` units (m = 256: Perlin's own table).
#[inline(always)]
fn noise_mod<const R: bool>(x: f32x8, y: f32x8, z: f32x8, m: u32) -> f32x8 {
    let m = m.max(1);
    let finite = x.is_finite() & y.is_finite() & z.is_finite();
    let (x0, x1, fx) = noise_cell::<R>(x, m);
    let (y0, y1, fy) = noise_cell::<R>(y, m);
    let (z0, z1, fz) = noise_cell::<R>(z, m);
    // Hash of the eight corners, lane by lane (hash(ix, iy, iz) = p[p[p[ix] + iy] + iz]).
    let mut h = [[0i32; 8]; 8];
    for l in 0..8 {
        let px = [perm(x0[l]), perm(x1[l])];
        let ys = [y0[l] & 255, y1[l] & 255];
        let zs = [z0[l] & 255, z1[l] & 255];
        for (c, hc) in h.iter_mut().enumerate() {
            let (a, b, d) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            hc[l] = perm(perm(px[a] + ys[b]) + zs[d]) as i32;
        }
    }
    let one = f32x8::ONE;
    let (gx1, gy1, gz1) = (fx - one, fy - one, fz - one);
    let g = |c: usize, x: f32x8, y: f32x8, z: f32x8| grad(i32x8::new(h[c]), x, y, z);
    let (u, v, w) = (fade(fx), fade(fy), fade(fz));
    let lerp = |t: f32x8, a: f32x8, b: f32x8| a + t * (b - a);
    // Trilinear blend of the eight corner gradients (Perlin 2002).
    let n = lerp(
        w,
        lerp(
            v,
            lerp(u, g(0, fx, fy, fz), g(1, gx1, fy, fz)),
            lerp(u, g(2, fx, gy1, fz), g(3, gx1, gy1, fz)),
        ),
        lerp(
            v,
            lerp(u, g(4, fx, fy, gz1), g(5, gx1, fy, gz1)),
            lerp(u, g(6, fx, gy1, gz1), g(7, gx1, gy1, gz1)),
        ),
    );
    let n = n.max(-one).min(one);
    finite.select(n, f32x8::splat(f32::NAN))
}

/// The lattice modulus of a `period` argument (absent or 0: Perlin's 256).
#[inline(always)]
pub fn noise_modulus(period: u32) -> u32 {
    if period == 0 { 256 } else { period }
}

/// Perlin's improved noise, period `period` (0 = none). Within 2e-6 of
/// `soltex_noise::noise` (f64) on [-50, 50]³ (f32 fractions; the error grows with |coordinate|
/// as ≈ |x|·1e-7).
#[inline(always)]
pub fn noise(x: f32x8, y: f32x8, z: f32x8, period: u32) -> f32x8 {
    noise_r::<false>(x, y, z, period)
}

#[inline(always)]
pub fn noise_r<const R: bool>(x: f32x8, y: f32x8, z: f32x8, period: u32) -> f32x8 {
    noise_mod::<R>(x, y, z, noise_modulus(period))
}

#[inline(always)]
fn octaves_sum<const R: bool>(
    x: f32x8,
    y: f32x8,
    z: f32x8,
    octaves: u32,
    period: u32,
    abs: bool,
) -> f32x8 {
    let mut sum = f32x8::ZERO;
    let mut scale = 1.0f32;
    for i in 0..octaves.min(soltex_noise::MAX_OCTAVES) {
        let m = if period == 0 {
            256
        } else {
            period.checked_shl(i).unwrap_or(u32::MAX)
        };
        let s = f32x8::splat(scale);
        let n = noise_mod::<R>(x * s, y * s, z * s, m);
        let n = if abs { n.abs() } else { n };
        sum += n * f32x8::splat(1.0 / scale);
        scale *= 2.0;
    }
    sum
}

/// `fbm(x, y, z, octaves, period)`: Σ noise(2ⁱp)/2ⁱ. Within 4e-6 of `soltex_noise::fbm` on
/// [-10, 10]³ with up to 8 octaves.
#[inline(always)]
pub fn fbm(x: f32x8, y: f32x8, z: f32x8, octaves: u32, period: u32) -> f32x8 {
    fbm_r::<false>(x, y, z, octaves, period)
}

#[inline(always)]
pub fn fbm_r<const R: bool>(x: f32x8, y: f32x8, z: f32x8, octaves: u32, period: u32) -> f32x8 {
    octaves_sum::<R>(x, y, z, octaves, period, false)
}

/// `turbulence(x, y, z, octaves, period)`: Σ |noise(2ⁱp)|/2ⁱ. Same accuracy as [`fbm`].
#[inline(always)]
pub fn turbulence(x: f32x8, y: f32x8, z: f32x8, octaves: u32, period: u32) -> f32x8 {
    turbulence_r::<false>(x, y, z, octaves, period)
}

#[inline(always)]
pub fn turbulence_r<const R: bool>(
    x: f32x8,
    y: f32x8,
    z: f32x8,
    octaves: u32,
    period: u32,
) -> f32x8 {
    octaves_sum::<R>(x, y, z, octaves, period, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic generator of test inputs.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f32 {
            (lo + (hi - lo) * self.next()) as f32
        }
    }

    fn lanes(v: [f32; 8]) -> f32x8 {
        f32x8::new(v)
    }

    /// Max over `n` random 8-lane inputs of the error of `simd` against `refr`, measured as
    /// |a − b| / max(1, |b|) (absolute below 1, relative above).
    fn err1(
        n: usize,
        lo: f64,
        hi: f64,
        simd: impl Fn(f32x8) -> f32x8,
        refr: impl Fn(f64) -> f64,
    ) -> f64 {
        let mut g = Lcg(42);
        let mut worst = 0.0f64;
        for _ in 0..n {
            let v: [f32; 8] = std::array::from_fn(|_| g.range(lo, hi));
            let out = simd(lanes(v)).to_array();
            for l in 0..8 {
                let r = refr(f64::from(v[l]));
                let e = (f64::from(out[l]) - r).abs() / r.abs().max(1.0);
                worst = worst.max(e);
            }
        }
        worst
    }

    #[test]
    fn accuracy_unary() {
        /// Name, range, the kernel, its f64 reference, the tolerance.
        type Case = (
            &'static str,
            f64,
            f64,
            fn(f32x8) -> f32x8,
            fn(f64) -> f64,
            f64,
        );
        let cases: [Case; 10] = [
            ("sin", -100.0, 100.0, sin, f64::sin, 2e-7 + 100.0 * 6e-8),
            ("cos", -100.0, 100.0, cos, f64::cos, 2e-7 + 100.0 * 6e-8),
            ("tan", -1.5, 1.5, tan, f64::tan, 1e-6),
            ("exp", -80.0, 80.0, exp, f64::exp, 3e-7),
            ("ln", 1e-3, 1e6, ln, f64::ln, 2e-7),
            ("log10", 1e-3, 1e6, log10, f64::log10, 2e-7),
            ("sqrt", 0.0, 1e6, sqrt, f64::sqrt, 1.2e-7),
            ("atan", -100.0, 100.0, atan, f64::atan, 2e-7),
            ("frac", -100.0, 100.0, frac, |x| x - x.trunc(), 1e-12),
            ("round", -100.0, 100.0, round, f64::round, 0.0),
        ];
        for (name, lo, hi, s, r, tol) in cases {
            let e = err1(2000, lo, hi, s, r);
            assert!(e <= tol, "{name}: error {e:e} above {tol:e}");
        }
        // The exact ones, including halves for round.
        for v in [
            -2.5f32,
            -1.5,
            -0.5,
            0.5,
            1.5,
            2.5,
            0.49999997,
            -0.49999997,
            3.0,
            -0.0,
        ] {
            let x = f32x8::splat(v);
            assert_eq!(
                round(x).to_array()[0],
                (v as f64).round() as f32,
                "round {v}"
            );
            assert_eq!(floor(x).to_array()[0], v.floor());
            assert_eq!(ceil(x).to_array()[0], v.ceil());
            assert_eq!(trunc(x).to_array()[0], v.trunc());
            assert_eq!(abs(x).to_array()[0], v.abs());
        }
    }

    #[test]
    fn accuracy_binary_and_ternary() {
        let mut g = Lcg(7);
        let mut worst_pow = 0.0f64;
        let mut worst_atan2 = 0.0f64;
        let mut worst_smooth = 0.0f64;
        for _ in 0..2000 {
            let a: [f32; 8] = std::array::from_fn(|_| g.range(1e-3, 100.0));
            let b: [f32; 8] = std::array::from_fn(|_| g.range(-4.0, 4.0));
            let y: [f32; 8] = std::array::from_fn(|_| g.range(-10.0, 10.0));
            let x: [f32; 8] = std::array::from_fn(|_| g.range(-10.0, 10.0));
            let p = pow(lanes(a), lanes(b)).to_array();
            let t = atan2(lanes(y), lanes(x)).to_array();
            let s = smoothstep(f32x8::splat(-2.0), f32x8::splat(3.0), lanes(x)).to_array();
            let mn = min(lanes(x), lanes(y)).to_array();
            let mx = max(lanes(x), lanes(y)).to_array();
            let cl = clamp(lanes(x), f32x8::splat(-1.0), f32x8::splat(2.0)).to_array();
            let mi = mix(lanes(x), lanes(y), lanes(b)).to_array();
            for l in 0..8 {
                let (a, b, y, x) = (
                    f64::from(a[l]),
                    f64::from(b[l]),
                    f64::from(y[l]),
                    f64::from(x[l]),
                );
                let r = a.powf(b);
                worst_pow = worst_pow.max((f64::from(p[l]) - r).abs() / r.abs().max(1e-30));
                worst_atan2 = worst_atan2.max((f64::from(t[l]) - y.atan2(x)).abs());
                let tt = ((x + 2.0) / 5.0).clamp(0.0, 1.0);
                worst_smooth =
                    worst_smooth.max((f64::from(s[l]) - tt * tt * (3.0 - 2.0 * tt)).abs());
                assert_eq!(f64::from(mn[l]), x.min(y));
                assert_eq!(f64::from(mx[l]), x.max(y));
                assert_eq!(f64::from(cl[l]), x.clamp(-1.0, 2.0));
                assert!((f64::from(mi[l]) - (x + (y - x) * b)).abs() < 1e-5);
            }
        }
        assert!(worst_pow <= 2e-6, "pow {worst_pow:e}");
        assert!(worst_atan2 <= 3e-7, "atan2 {worst_atan2:e}");
        assert!(worst_smooth <= 5e-7, "smoothstep {worst_smooth:e}");
        // pow with negative bases follows powf.
        let p = pow(f32x8::splat(-2.0), f32x8::splat(3.0)).to_array()[0];
        assert_eq!(p, -8.0);
        assert!(pow(f32x8::splat(-2.0), f32x8::splat(0.5)).to_array()[0].is_nan());
        assert_eq!(pow(f32x8::splat(0.0), f32x8::splat(2.0)).to_array()[0], 0.0);
        assert_eq!(pow(f32x8::splat(5.0), f32x8::splat(0.0)).to_array()[0], 1.0);
        let st = smoothstep(
            f32x8::ONE,
            f32x8::ONE,
            f32x8::new([0.0, 1.0, 2.0, 0.5, 1.0, 3.0, -1.0, 1.5]),
        );
        assert_eq!(st.to_array(), [0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0]);
    }

    #[test]
    fn integer_div_and_mod_are_exact() {
        for a in -50i32..50 {
            for b in [-7i32, -3, -1, 1, 2, 5, 13] {
                let (fa, fb) = (f32x8::splat(a as f32), f32x8::splat(b as f32));
                assert_eq!(int_div(fa, fb).to_array()[0], (a / b) as f32);
                assert_eq!(int_mod(fa, fb).to_array()[0], (a % b) as f32);
            }
        }
        let big = f32x8::splat(16_777_215.0);
        assert_eq!(
            int_mod(big, f32x8::splat(7.0)).to_array()[0],
            (16_777_215 % 7) as f32
        );
    }

    #[test]
    fn has_tables_follow_noise_crate_maps() {
        for k in 0..32i64 {
            assert_eq!(
                HAS_T.y[k as usize],
                soltex_noise::HAS[soltex_noise::has_y_index(k)] as f32
            );
            assert_eq!(
                HAS_T.z[k as usize],
                soltex_noise::HAS[soltex_noise::has_z_index(k)] as f32
            );
        }
    }

    /// Distance of v·32·rep to the nearest integer, in cells.
    fn face_dist(v: f32, rep: f32) -> f64 {
        let r = if rep == 0.0 { 1.0 } else { f64::from(rep) };
        let s = f64::from(v) * 32.0 * r;
        (s - s.round()).abs()
    }

    #[test]
    fn hasard_cells_are_exact_mod_32() {
        let mut vals = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            31.9,
            32.0,
            -32.0,
            -1e-7,
            1e7,
            -1e7,
            16_777_217.0,
            3e9,
            -3e9,
            2_147_483_648.0,
            -2_147_483_648.0,
            1e30,
            -1e30,
        ];
        let mut g = Lcg(5);
        vals.extend((0..200).map(|_| g.range(-1e6, 1e6)));
        for w in vals.chunks(8) {
            let mut a = [0.0f32; 8];
            a[..w.len()].copy_from_slice(w);
            for (k, d) in [has_cell::<false>(lanes(a)), has_cell::<true>(lanes(a))] {
                let (k, d) = (k.to_array(), d.to_array());
                for (l, &v) in w.iter().enumerate() {
                    let f = f64::from(v.floor());
                    assert_eq!(k[l] as f64, f.rem_euclid(32.0), "cell of {v:e}");
                    assert_eq!(d[l], v - v.floor(), "fraction of {v:e}");
                }
            }
        }
        let (k, d) = has_cell::<false>(f32x8::splat(f32::INFINITY));
        assert_eq!(k.to_array()[0], 0);
        assert!(d.to_array()[0].is_nan());
    }

    #[test]
    fn accuracy_hasard() {
        let mut g = Lcg(11);
        let mut worst = 0.0f64;
        let mut skipped = 0;
        for i in 0..4000 {
            let rep = [0.0f32, 1.0, 2.0, 3.0][i % 4];
            let x: [f32; 8] = std::array::from_fn(|_| g.range(-4.0, 4.0));
            let y: [f32; 8] = std::array::from_fn(|_| g.range(-4.0, 4.0));
            let z: [f32; 8] = std::array::from_fn(|_| g.range(-4.0, 4.0));
            let h = hasard(lanes(x), lanes(y), lanes(z), f32x8::splat(rep)).to_array();
            // The AVX2 copy's gathers (the table walk where the CPU lacks them): same bits.
            let h2 = hasard_r::<true>(lanes(x), lanes(y), lanes(z), f32x8::splat(rep));
            assert_eq!(h.map(f32::to_bits), h2.to_array().map(f32::to_bits));
            for l in 0..8 {
                if face_dist(x[l], rep)
                    .min(face_dist(y[l], rep))
                    .min(face_dist(z[l], rep))
                    < 1e-5
                {
                    skipped += 1;
                    continue;
                }
                let r = soltex_noise::hasard(
                    f64::from(x[l]),
                    f64::from(y[l]),
                    f64::from(z[l]),
                    f64::from(rep),
                );
                let r32 = if rep == 0.0 {
                    32.0
                } else {
                    32.0 * f64::from(rep)
                };
                let big = [x[l], y[l], z[l]]
                    .iter()
                    .map(|v| f64::from(v.abs()) * r32)
                    .fold(0.0, f64::max);
                let tol = 1e-6 + 1.8e-7 * big;
                worst = worst.max((f64::from(h[l]) - r).abs() / tol);
            }
        }
        assert!(worst <= 1.0, "hasard: {worst} × the stated bound");
        assert!(skipped < 400, "too many points near faces: {skipped}");
        let nan = hasard(f32x8::splat(f32::NAN), f32x8::ZERO, f32x8::ZERO, f32x8::ONE);
        assert!(nan.to_array()[0].is_nan());
    }

    #[test]
    fn noise_matches_reference() {
        let mut g = Lcg(5);
        let mut worst = 0.0f64;
        let mut worst_fbm = 0.0f64;
        for i in 0..1500 {
            let period = [0u32, 3, 4, 16][i % 4];
            let x: [f32; 8] = std::array::from_fn(|_| g.range(-50.0, 50.0));
            let y: [f32; 8] = std::array::from_fn(|_| g.range(-50.0, 50.0));
            let z: [f32; 8] = std::array::from_fn(|_| g.range(-50.0, 50.0));
            let n = noise(lanes(x), lanes(y), lanes(z), period).to_array();
            let p = if period == 0 { None } else { Some(period) };
            for l in 0..8 {
                let (a, b, c) = (f64::from(x[l]), f64::from(y[l]), f64::from(z[l]));
                let r = soltex_noise::noise(a, b, c, p);
                worst = worst.max((f64::from(n[l]) - r).abs());
            }
            let s = |v: [f32; 8]| lanes(v.map(|e| e / 5.0));
            let f = fbm(s(x), s(y), s(z), 8, period).to_array();
            let t = turbulence(s(x), s(y), s(z), 8, period).to_array();
            for l in 0..8 {
                let (a, b, c) = (
                    f64::from(x[l] / 5.0),
                    f64::from(y[l] / 5.0),
                    f64::from(z[l] / 5.0),
                );
                let rf = soltex_noise::fbm(a, b, c, 8, p);
                let rt = soltex_noise::turbulence(a, b, c, 8, p);
                worst_fbm = worst_fbm.max((f64::from(f[l]) - rf).abs());
                worst_fbm = worst_fbm.max((f64::from(t[l]) - rt).abs());
            }
        }
        assert!(worst <= 2e-6, "noise {worst:e}");
        assert!(worst_fbm <= 4e-6, "fbm/turbulence {worst_fbm:e}");
        // Perlin's reference value and lattice zeros.
        let v = noise(
            f32x8::splat(314.0 / 100.0),
            f32x8::splat(42.0),
            f32x8::splat(7.0),
            0,
        )
        .to_array()[0];
        assert!((f64::from(v) - 0.136919958784).abs() < 2e-6, "{v}");
        assert_eq!(
            noise(f32x8::splat(3.0), f32x8::splat(-2.0), f32x8::ZERO, 5).to_array()[0],
            0.0
        );
        assert!(
            noise(f32x8::splat(f32::INFINITY), f32x8::ZERO, f32x8::ZERO, 0).to_array()[0].is_nan()
        );
    }

    /// [`exp_chunks_avx2`] against `wide`'s exp on the bit patterns `bits` (eight chunks at
    /// a time, as the VM calls it; NaN results compared as NaN).
    #[cfg(target_arch = "x86_64")]
    fn exp_avx2_agrees_on(bits: impl Iterator<Item = u32>) {
        let mut buf = [f32x8::ZERO; 8];
        let mut out = [f32x8::ZERO; 8];
        let mut fill = 0;
        let flush = |buf: &[f32x8; 8], out: &mut [f32x8; 8], n: usize| {
            // Safety: the caller checked the CPU; 8 chunks each.
            unsafe { exp_chunks_avx2(buf.as_ptr(), out.as_mut_ptr(), n) };
            for k in 0..n {
                let (a, b) = (exp(buf[k]).to_array(), out[k].to_array());
                for l in 0..8 {
                    let x = buf[k].to_array()[l];
                    assert!(
                        a[l].to_bits() == b[l].to_bits() || (a[l].is_nan() && b[l].is_nan()),
                        "exp({x:e}) [{:#x}]: wide {:e}, avx2 {:e}",
                        x.to_bits(),
                        a[l],
                        b[l]
                    );
                }
            }
        };
        for b in bits {
            let k = fill / 8;
            buf[k].as_mut_array()[fill % 8] = f32::from_bits(b);
            fill += 1;
            if fill == 64 {
                flush(&buf, &mut out, 8);
                fill = 0;
            }
        }
        if fill > 0 {
            flush(&buf, &mut out, fill.div_ceil(8));
        }
    }

    /// The AVX2 exp is wide's, bit for bit: every value of [-110, 100] at a stride, the
    /// edges (underflow, subnormal results, overflow), signed zeros, infinities and NaNs, and
    /// chunks mixing them (its all-underflow and subnormal shortcuts are per chunk).
    #[test]
    fn exp_avx2_is_wide_exp() {
        #[cfg(target_arch = "x86_64")]
        if soltex_noise::lanes::Isa::avx2() {
            let mut g = Lcg(11);
            let specials = [
                0.0f32,
                -0.0,
                1.0,
                -1.0,
                88.72,
                88.723,
                88.7231,
                89.0,
                -87.3,
                -87.34,
                -88.0,
                -100.0,
                -103.63,
                -103.64,
                -104.0,
                -150.0,
                1e-30,
                -1e-30,
                f32::MAX,
                f32::MIN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NAN,
                -f32::NAN,
            ];
            let sweep = (0..200_000).map(|i| -110.0 + 210.0 * i as f32 / 200_000.0);
            let random = (0..100_000).map(|_| g.range(-120.0, 100.0));
            exp_avx2_agrees_on(
                specials
                    .into_iter()
                    .chain(sweep)
                    .chain(random)
                    .map(f32::to_bits)
                    .chain((0..50_000u32).map(|i| i.wrapping_mul(2_654_435_761))),
            );
        }
    }

    /// Every f32 (a minute in release): `cargo test --release -p soltex-shade
    /// exp_avx2_is_wide_exp_on_every_f32 -- --ignored`.
    #[test]
    #[ignore]
    fn exp_avx2_is_wide_exp_on_every_f32() {
        #[cfg(target_arch = "x86_64")]
        if soltex_noise::lanes::Isa::avx2() {
            exp_avx2_agrees_on(0..=u32::MAX);
        }
    }
}
