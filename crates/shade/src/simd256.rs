//! `sin`, `cos` and Hasard on 256-bit AVX registers, for the VM's AVX2 copy (vm256.rs), one
//! call per instruction over a batch's chunks, as `simd::exp_chunks_avx2` does for `exp`.
//! Owns only these lane functions; the plain (`wide`) versions, which they equal bit for bit,
//! are simd.rs's.
//!
//! `wide::f32x8` on the baseline target is two SSE halves: its `sin_cos` is about 190
//! instructions a call (callgrind, photo 20's bump: 56 M of a 106 M VM), and the VM's `sin`
//! and `cos` each compute both. Here is the same sequence of IEEE operations (`wide` 1.7's
//! SSE2 code path, step by step: the rounding to an integer by the converting instruction,
//! multiplies then adds — no fused multiply-add — and its bit blends, all on whole-lane masks
//! so `blendv` picks the same lanes) on one 256-bit register, and only the half asked for.
//! Hasard is `simd::hasard_with` with its gathers, on one register instead of two halves
//! (SSE4.1's `floor` is `roundps`, which `f32::floor` compiles to in AVX2 code).
//! Tested against `wide` / simd.rs on sweeps, large arguments, specials and random bit
//! patterns, and (ignored test) on every f32.

#![cfg(target_arch = "x86_64")]

use core::arch::x86_64::*;
use wide::f32x8;

/// `dst[k] = sin(src[k])` (`COS`: cos) for `n` chunks: `wide`'s `f32x8::sin` / `cos`, the
/// same bits.
///
/// # Safety
/// The CPU must have AVX2; `src` and `dst` must be valid for `n` chunks (they may be equal).
#[target_feature(enable = "avx2")]
pub unsafe fn sin_cos_chunks_avx2<const COS: bool>(src: *const f32x8, dst: *mut f32x8, n: usize) {
    for k in 0..n {
        // Safety: the caller's contract; f32x8 is 32 bytes, aligned to 32.
        unsafe {
            let x = _mm256_load_ps(src.add(k).cast::<f32>());
            _mm256_store_ps(dst.add(k).cast::<f32>(), sin_cos256::<COS>(x));
        }
    }
}

/// `wide`'s `f32x8::sin_cos` (1.7, Agner Fog's `vectormath_trig.h`, the SSE2 code path),
/// returning the sine, or the cosine when `COS`.
///
/// A chunk whose eight |v| are all below 2²⁴ (finite, not NaN: the usual case) takes a
/// shorter path with the same bits: there the quadrant t = |v|·2/π < 2²⁴ converts exactly,
/// so the out-of-range blends (`big`, NaN, ≥ 2³¹, more than 2²⁵ quadrants, v not finite)
/// all keep their first operand and are left out.
#[target_feature(enable = "avx2")]
#[inline]
fn sin_cos256<const COS: bool>(v: __m256) -> __m256 {
    let c = _mm256_set1_ps;
    let ci = _mm256_set1_epi32;
    let mul = |a, b| _mm256_mul_ps(a, b);
    let f = _mm256_castsi256_ps;
    let i = _mm256_castps_si256;
    // `m.select(a, b)` for masks of whole lanes.
    let sel = |m, a, b| _mm256_blendv_ps(b, a, m);
    let two_over_pi = 2.0 / core::f32::consts::PI;
    let xa = _mm256_and_ps(v, f(ci(i32::MAX)));
    // Ordered: false for NaN.
    let small = _mm256_cmp_ps::<_CMP_LT_OQ>(xa, c(16_777_216.0));
    if _mm256_movemask_ps(small) == 0xFF {
        // |t| < 2²⁴: the conversion rounds t to the nearest integer exactly as below, and
        // converting it back is exact, so y and q are the general path's.
        let ti = _mm256_cvtps_epi32(mul(xa, c(two_over_pi)));
        let (s, co) = sin_cos_poly(xa, _mm256_cvtepi32_ps(ti));
        return sin_cos_pick::<COS>(s, co, ti, v);
    }
    // is_finite: the exponent field is not all ones.
    let emask = ci(0xFF00_0000_u32 as i32);
    let finite = |x: __m256| {
        let e = _mm256_and_si256(_mm256_slli_epi32::<1>(i(x)), emask);
        _mm256_xor_si256(_mm256_cmpeq_epi32(e, emask), ci(-1))
    };
    // Quadrant: round_ties_even by SSE2's conversion (0x8000_0000, out of range, keeps the
    // value), then round_int (NaN lanes zeroed, ≥ 2³¹ flipped to i32::MAX).
    let t = mul(xa, c(two_over_pi));
    let ti = _mm256_cvtps_epi32(t);
    let big = f(_mm256_cmpeq_epi32(ti, ci(0x8000_0000_u32 as i32)));
    let y = sel(big, t, _mm256_cvtepi32_ps(ti));
    let non_nan = _mm256_and_ps(y, _mm256_cmp_ps::<_CMP_EQ_OQ>(y, y));
    let flip = i(_mm256_cmp_ps::<_CMP_GE_OS>(y, c(2_147_483_648.0)));
    let q = _mm256_xor_si256(flip, _mm256_cvtps_epi32(non_nan));
    let (s, co) = sin_cos_poly(xa, y);
    let overflow = f(_mm256_and_si256(
        _mm256_cmpgt_epi32(q, ci(0x200_0000)),
        finite(xa),
    ));
    let s = sel(overflow, _mm256_setzero_ps(), s);
    let co = sel(overflow, c(1.0), co);
    let r = sin_cos_pick::<COS>(s, co, q, v);
    // sin/cos(±∞) = sin/cos(NaN) = NaN.
    sel(f(finite(v)), r, c(f32::NAN))
}

/// [`sin_cos256`]'s reduction of |v| by the quadrant y and its two polynomials: (sin, cos)
/// of the reduced argument.
#[target_feature(enable = "avx2")]
#[inline]
fn sin_cos_poly(xa: __m256, y: __m256) -> (__m256, __m256) {
    let c = _mm256_set1_ps;
    let mul = |a, b| _mm256_mul_ps(a, b);
    let add = |a, b| _mm256_add_ps(a, b);
    let sub = |a, b| _mm256_sub_ps(a, b);
    // wide's literals, as its constants write them (f32 arithmetic).
    let dp1 = 0.78515625_f32 * 2.0;
    #[allow(clippy::excessive_precision)]
    let dp2 = 2.4187564849853515625E-4_f32 * 2.0;
    #[allow(clippy::excessive_precision)]
    let dp3 = 3.77489497744594108E-8_f32 * 2.0;
    #[allow(clippy::excessive_precision)]
    let (p0s, p1s, p2s) = (
        -1.6666654611E-1_f32,
        8.3321608736E-3_f32,
        -1.9515295891E-4_f32,
    );
    #[allow(clippy::excessive_precision)]
    let (p0c, p1c, p2c) = (
        4.166664568298827E-2_f32,
        -1.388731625493765E-3_f32,
        2.443315711809948E-5_f32,
    );
    // x = ((xa − y·DP1) − y·DP2) − y·DP3.
    let x = sub(xa, mul(y, c(dp1)));
    let x = sub(x, mul(y, c(dp2)));
    let x = sub(x, mul(y, c(dp3)));
    let x2 = mul(x, x);
    let x4 = mul(x2, x2);
    // polynomial_2!(x2, …) = x4·P2 + (x2·P1 + P0).
    let s = add(
        mul(
            add(mul(x4, c(p2s)), add(mul(x2, c(p1s)), c(p0s))),
            mul(x, x2),
        ),
        x,
    );
    let co = add(
        mul(add(mul(x4, c(p2c)), add(mul(x2, c(p1c)), c(p0c))), x4),
        sub(c(1.0), mul(c(0.5), x2)),
    );
    (s, co)
}

/// [`sin_cos256`]'s choice by the quadrant q between the polynomials, and the sign.
#[target_feature(enable = "avx2")]
#[inline]
fn sin_cos_pick<const COS: bool>(s: __m256, co: __m256, q: __m256i, v: __m256) -> __m256 {
    let ci = _mm256_set1_epi32;
    let f = _mm256_castsi256_ps;
    let i = _mm256_castps_si256;
    let sel = |m, a, b| _mm256_blendv_ps(b, a, m);
    let one = ci(1);
    let swap = f(_mm256_xor_si256(
        _mm256_cmpeq_epi32(_mm256_and_si256(q, one), _mm256_setzero_si256()),
        ci(-1),
    ));
    if COS {
        // cos: swap ? s : c, sign ((q + 1) & 2) << 30.
        let r = sel(swap, s, co);
        let sign = _mm256_slli_epi32::<30>(_mm256_and_si256(_mm256_add_epi32(q, one), ci(2)));
        _mm256_xor_ps(r, f(sign))
    } else {
        // sin: swap ? c : s, sign flipped by ((q << 30) ^ v)'s sign bit.
        let r = sel(swap, co, s);
        let sign = _mm256_xor_si256(_mm256_slli_epi32::<30>(q), i(v));
        _mm256_xor_ps(r, _mm256_and_ps(f(sign), _mm256_set1_ps(-0.0)))
    }
}

/// `dst[k] = hasard(x[k], y[k], z[k], rep[k])` for `n` chunks: simd.rs's `hasard` (the
/// report's Hasard, §I-2), the same bits. `rep_const`: `rep` holds the same vector in every
/// chunk (a constant register), whose scale is then computed once.
///
/// # Safety
/// The CPU must have AVX2; every pointer must be valid for `n` chunks (`dst` may equal any
/// input).
#[target_feature(enable = "avx2")]
pub unsafe fn hasard_chunks_avx2(
    x: *const f32x8,
    y: *const f32x8,
    z: *const f32x8,
    rep: *const f32x8,
    rep_const: bool,
    dst: *mut f32x8,
    n: usize,
) {
    let ld = |p: *const f32x8, k: usize| {
        // Safety: the caller's contract; f32x8 is 32 bytes, aligned to 32.
        unsafe { _mm256_load_ps(p.add(k).cast::<f32>()) }
    };
    if rep_const && n > 0 {
        let s = hasard_scale(ld(rep, 0));
        for k in 0..n {
            let h = hasard256(ld(x, k), ld(y, k), ld(z, k), s);
            // Safety: as `ld`.
            unsafe { _mm256_store_ps(dst.add(k).cast::<f32>(), h) };
        }
        return;
    }
    for k in 0..n {
        let h = hasard256(ld(x, k), ld(y, k), ld(z, k), hasard_scale(ld(rep, k)));
        // Safety: as `ld`.
        unsafe { _mm256_store_ps(dst.add(k).cast::<f32>(), h) };
    }
}

/// Hasard's scale of the coordinates: 32 · rep, rep 0 read as 1.
#[target_feature(enable = "avx2")]
#[inline]
fn hasard_scale(rep: __m256) -> __m256 {
    let c = _mm256_set1_ps;
    let rep = _mm256_blendv_ps(
        rep,
        c(1.0),
        _mm256_cmp_ps::<_CMP_EQ_OQ>(rep, _mm256_setzero_ps()),
    );
    _mm256_mul_ps(c(32.0), rep)
}

/// simd.rs's Hasard tables (X, Y, Z) with entry 0 repeated at 32: the entry after cell k is
/// entry k + 1 for every k in 0..32.
static HAS_T33: [[f32; 33]; 3] = {
    let t = crate::simd::has_tables();
    let mut p = [[0.0f32; 33]; 3];
    let mut k = 0;
    while k < 33 {
        p[0][k] = t.x[k % 32];
        p[1][k] = t.y[k % 32];
        p[2][k] = t.z[k % 32];
        k += 1;
    }
    p
};

/// simd.rs's `hasard_with` with its AVX2 gathers, on 256-bit registers (`s`: [`hasard_scale`]).
#[target_feature(enable = "avx2")]
#[inline]
fn hasard256(x: __m256, y: __m256, z: __m256, s: __m256) -> __m256 {
    let c = _mm256_set1_ps;
    let mul = |a, b| _mm256_mul_ps(a, b);
    // has_cell: (⌊v⌋ mod 32, v − ⌊v⌋); cell 0 where |⌊v⌋| ≥ 2³¹ (or NaN).
    let cell = |v: __m256| {
        let fl = _mm256_round_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(v);
        let d = _mm256_sub_ps(v, fl);
        let abs = _mm256_and_ps(fl, _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX)));
        let small = _mm256_cmp_ps::<_CMP_LT_OS>(abs, c(2_147_483_648.0));
        // Kept lanes are integers of magnitude < 2³¹: the truncation is exact (wide's
        // trunc_int adds nothing for them).
        let ki = _mm256_cvttps_epi32(_mm256_and_ps(fl, small));
        (_mm256_and_si256(ki, _mm256_set1_epi32(31)), d)
    };
    let (x0, dx) = cell(mul(x, s));
    let (y0, dy) = cell(mul(y, s));
    let (z0, dz) = cell(mul(z, s));
    let t = &HAS_T33;
    // Entry k and entry (k + 1) mod 32, the latter read one entry further on in the padded
    // table (no wrap to compute).
    // Safety: every index is in 0..32 (masked above) and each table has 33 entries.
    let g = |tab: &[f32; 33], k: __m256i| unsafe {
        (
            _mm256_i32gather_ps::<4>(tab.as_ptr(), k),
            _mm256_i32gather_ps::<4>(tab.as_ptr().add(1), k),
        )
    };
    let (hx0, hx1) = g(&t[0], x0);
    let (hy0, hy1) = g(&t[1], y0);
    let (hz0, hz1) = g(&t[2], z0);
    let lerp = |a, b, w| _mm256_add_ps(a, mul(_mm256_sub_ps(b, a), w));
    // Along X, as the report writes it (§I-2), then Y, then Z.
    let ax = lerp(hx0, hx1, dx);
    let ay = lerp(hy0, hy1, dx);
    let az = lerp(hz0, hz1, dx);
    let ay0 = lerp(ax, ay, dy);
    lerp(az, ay0, dz)
}

#[cfg(test)]
mod tests {
    use super::*;
    use soltex_noise::lanes::Isa;

    /// A deterministic generator of test inputs.
    struct Lcg(u64);
    impl Lcg {
        fn bits(&mut self) -> u32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 32) as u32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * (self.bits() >> 8) as f32 / (1u32 << 24) as f32
        }
    }

    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// sin and cos in 256-bit code against `wide`'s on the bit patterns `bits`, eight
    /// chunks at a time as the VM calls them.
    fn sin_cos_agree_on(bits: impl Iterator<Item = u32>) {
        let mut buf = [f32x8::ZERO; 8];
        let (mut s, mut c) = ([f32x8::ZERO; 8], [f32x8::ZERO; 8]);
        let mut fill = 0;
        let mut flush = |buf: &[f32x8; 8], n: usize| {
            // Safety: the caller checked the CPU; 8 chunks each.
            unsafe {
                sin_cos_chunks_avx2::<false>(buf.as_ptr(), s.as_mut_ptr(), n);
                sin_cos_chunks_avx2::<true>(buf.as_ptr(), c.as_mut_ptr(), n);
            }
            for k in 0..n {
                let (ws, wc) = buf[k].sin_cos();
                for l in 0..8 {
                    let x = buf[k].to_array()[l];
                    let (a, b) = (ws.to_array()[l], s[k].to_array()[l]);
                    assert!(
                        same(a, b),
                        "sin({x:e}) [{:#x}]: wide {a:e}, avx2 {b:e}",
                        x.to_bits()
                    );
                    let (a, b) = (wc.to_array()[l], c[k].to_array()[l]);
                    assert!(
                        same(a, b),
                        "cos({x:e}) [{:#x}]: wide {a:e}, avx2 {b:e}",
                        x.to_bits()
                    );
                }
            }
        };
        for b in bits {
            buf[fill / 8].as_mut_array()[fill % 8] = f32::from_bits(b);
            fill += 1;
            if fill == 64 {
                flush(&buf, 8);
                fill = 0;
            }
        }
        if fill > 0 {
            flush(&buf, fill.div_ceil(8));
        }
    }

    /// The AVX2 sin and cos are wide's, bit for bit: a sweep of [-1000, 1000], large
    /// arguments up to and past the quadrant overflow (2²⁵ quadrants), halves of quadrants,
    /// signed zeros, subnormals, infinities, NaNs, and random bit patterns.
    #[test]
    fn sin_cos_avx2_is_wide_sin_cos() {
        if !Isa::avx2() {
            return;
        }
        let mut g = Lcg(3);
        let q = core::f32::consts::FRAC_PI_2;
        let mut specials = vec![
            0.0f32,
            -0.0,
            1e-45,
            -1e-45,
            1e-38,
            f32::MIN_POSITIVE,
            1.0,
            -1.0,
            q,
            -q,
            2.0 * q,
            3.0 * q,
            4.0 * q,
            0.5 * q,
            1.5 * q,
            -2.5 * q,
            33_554_432.0 * q,
            33_554_433.0 * q,
            67_108_864.0 * q,
            1e8,
            -1e8,
            1e10,
            3.4e9,
            3.3732e9,
            1e30,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for k in 0..200 {
            let v = k as f32 * q;
            specials.extend([
                v,
                -v,
                f32::from_bits(v.to_bits() + 1),
                f32::from_bits(v.to_bits().wrapping_sub(1)),
            ]);
        }
        let sweep = (0..400_000).map(|k| -1000.0 + 2000.0 * k as f32 / 400_000.0);
        let random: Vec<f32> = (0..100_000).map(|_| g.range(-1e6, 1e6)).collect();
        let large: Vec<f32> = (0..50_000)
            .map(|k| g.range(-1.0, 1.0) * 10f32.powi(k % 12))
            .collect();
        let mut h = Lcg(9);
        sin_cos_agree_on(
            specials
                .into_iter()
                .chain(sweep)
                .chain(random)
                .chain(large)
                .map(f32::to_bits)
                .chain((0..100_000).map(|_| h.bits())),
        );
    }

    /// Every f32 (a few minutes in release): `cargo test --release -p soltex-shade
    /// sin_cos_avx2_is_wide_sin_cos_on_every_f32 -- --ignored`.
    #[test]
    #[ignore]
    fn sin_cos_avx2_is_wide_sin_cos_on_every_f32() {
        if Isa::avx2() {
            sin_cos_agree_on(0..=u32::MAX);
        }
    }

    /// The AVX2 Hasard is simd.rs's (the baseline table walk), bit for bit: points in and
    /// far outside the unit box, on cell faces, huge and non-finite coordinates, and reps
    /// 0, 1, 2, 3, fractional, negative, huge and NaN.
    #[test]
    fn hasard_avx2_is_simd_hasard() {
        if !Isa::avx2() {
            return;
        }
        let mut g = Lcg(17);
        let mut vals: Vec<f32> = vec![
            0.0,
            -0.0,
            1.0 / 32.0,
            -1.0 / 32.0,
            0.5,
            1.0,
            -1.0,
            31.0 / 32.0,
            1e7,
            -1e7,
            3e9,
            -3e9,
            67_108_864.0,
            -67_108_864.0,
            1e30,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        vals.extend((0..3000).map(|_| g.range(-4.0, 4.0)));
        vals.extend((0..300).map(|_| g.range(-1e6, 1e6)));
        vals.extend((0..300).map(|_| f32::from_bits(g.bits())));
        let reps = [0.0f32, 1.0, 2.0, 3.0, 0.37, -2.0, 1e30, f32::NAN];
        let pick = |g: &mut Lcg| vals[g.bits() as usize % vals.len()];
        for round in 0..4000 {
            let n = 1 + round % 8;
            let mut cols = [[f32x8::ZERO; 8]; 4];
            for col in &mut cols[..3] {
                for ch in col.iter_mut().take(n) {
                    *ch = f32x8::new(std::array::from_fn(|_| pick(&mut g)));
                }
            }
            for ch in cols[3].iter_mut().take(n) {
                *ch = if round % 3 == 0 {
                    f32x8::new(std::array::from_fn(|_| {
                        reps[g.bits() as usize % reps.len()]
                    }))
                } else {
                    f32x8::splat(reps[round % reps.len()])
                };
            }
            let mut out = [f32x8::ZERO; 8];
            // Safety: AVX2 (checked); n ≤ 8 chunks each.
            unsafe {
                hasard_chunks_avx2(
                    cols[0].as_ptr(),
                    cols[1].as_ptr(),
                    cols[2].as_ptr(),
                    cols[3].as_ptr(),
                    round % 3 != 0,
                    out.as_mut_ptr(),
                    n,
                )
            };
            for k in 0..n {
                let want = crate::simd::hasard(cols[0][k], cols[1][k], cols[2][k], cols[3][k]);
                for l in 0..8 {
                    let (a, b) = (want.to_array()[l], out[k].to_array()[l]);
                    assert!(
                        same(a, b),
                        "hasard({:e}, {:e}, {:e}, {:e}): {a:e} vs {b:e}",
                        cols[0][k].to_array()[l],
                        cols[1][k].to_array()[l],
                        cols[2][k].to_array()[l],
                        cols[3][k].to_array()[l]
                    );
                }
            }
        }
    }
}
