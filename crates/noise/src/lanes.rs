//! Rounding of `f32x8` lanes that stays vectorised on the baseline x86-64 target.
//!
//! `wide` picks its implementation when *it* is compiled: without SSE4.1 (the default
//! x86-64 target) `f32x8::floor` and `ceil` fall back to one library call per lane. These
//! use SSE2's truncating conversion instead (through `f32x8::trunc`) and are exact for every
//! input: the same bits as `f32::floor` / `f32::ceil`, signed zeros, infinities and NaN
//! included (tested against them).

use wide::f32x8;

/// ⌊v⌋ per lane, exact.
#[inline(always)]
pub fn floor(v: f32x8) -> f32x8 {
    // trunc keeps values of magnitude 2²³ and more (already integers), ±inf and NaN; the
    // copysign restores −0 for v in (−1, −0].
    let t = v.trunc().copysign(v);
    t.simd_gt(v).select(t - f32x8::ONE, t)
}

/// ⌈v⌉ per lane, exact.
#[inline(always)]
pub fn ceil(v: f32x8) -> f32x8 {
    let t = v.trunc().copysign(v);
    t.simd_lt(v).select(t + f32x8::ONE, t)
}

/// ⌊v⌋ per lane through `f32::floor`: one `roundps` in code compiled with SSE4.1 (inlined
/// into a `#[target_feature(enable = "avx2")]` function, or built for such a target), but a
/// library call per lane on the baseline x86-64 target.
#[inline(always)]
pub fn floor_by_lane(v: f32x8) -> f32x8 {
    f32x8::new(v.to_array().map(f32::floor))
}

/// ⌈v⌉ per lane through `f32::ceil` (see [`floor_by_lane`]).
#[inline(always)]
pub fn ceil_by_lane(v: f32x8) -> f32x8 {
    f32x8::new(v.to_array().map(f32::ceil))
}

/// ⌊v⌋ the fastest way for the code it is inlined into: `ROUND` says that code has SSE4.1's
/// rounding instruction (a `target_feature` copy), else [`floor`] unless the whole build has
/// it. Same bits either way.
#[inline(always)]
pub fn floor_in<const ROUND: bool>(v: f32x8) -> f32x8 {
    if ROUND || cfg!(target_feature = "sse4.1") {
        floor_by_lane(v)
    } else {
        floor(v)
    }
}

/// ⌈v⌉ as [`floor_in`].
#[inline(always)]
pub fn ceil_in<const ROUND: bool>(v: f32x8) -> f32x8 {
    if ROUND || cfg!(target_feature = "sse4.1") {
        ceil_by_lane(v)
    } else {
        ceil(v)
    }
}

/// Which compiled copy of a lane loop runs: the one AVX2 policy of soltex, asked by the
/// compiled texture code (`soltex_shade::vm`, its `simd` gathers) and by the renderer's bump
/// step (`soltex_raster`'s bump.rs) alike.
///
/// Hot loops are compiled twice: for the build's target, and inside a `#[target_feature]`
/// function for machines with AVX2 and FMA. [`Isa::detect`] says which one this machine
/// runs (checked once, cached); nothing else decides. Each copy enables the features its own
/// measurements favour (vm.rs: `avx2`, its common instructions on 256-bit registers; bump.rs:
/// `avx2,fma`), and neither fuses a multiply and an add, so both copies give the same bits
/// (tested).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// Whatever the build's target allows (SSE2 on a default x86-64 build).
    Baseline,
    /// The copy for machines with AVX2 and FMA (x86-64 only).
    Avx2,
}

impl Isa {
    /// The best copy this machine can run: [`Isa::Avx2`] when the CPU has AVX2 and FMA.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            use std::sync::OnceLock;
            static HAS: OnceLock<bool> = OnceLock::new();
            let has = *HAS.get_or_init(|| {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            });
            if has {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// Whether this machine may call the AVX2 copies (`#[target_feature(enable = "avx2,fma")]`
    /// or weaker): `detect() == Avx2`.
    pub fn avx2() -> bool {
        Isa::detect() == Isa::Avx2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_and_ceil_are_the_scalar_ones_bit_for_bit() {
        let mut vals = vec![
            -3.5f32,
            -1.0,
            -0.99999994,
            -0.5,
            -1e-30,
            -0.0,
            0.0,
            1e-30,
            0.25,
            0.99999994,
            1.0,
            2.75,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            16_777_215.0,
            -8_388_609.0,
            1e30,
            -1e30,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        // And a sweep of fractions around integers.
        for i in -40..40 {
            let b = i as f32 * 0.37;
            vals.extend([b, b.next_up(), b.next_down(), b.round()]);
        }
        for w in vals.chunks(8) {
            let mut a = [0.0f32; 8];
            a[..w.len()].copy_from_slice(w);
            let v = f32x8::new(a);
            for (fl, ce) in [
                (floor(v), ceil(v)),
                (floor_in::<true>(v), ceil_in::<true>(v)),
                (floor_in::<false>(v), ceil_in::<false>(v)),
            ] {
                let (fl, ce) = (fl.to_array(), ce.to_array());
                for (l, &s) in w.iter().enumerate() {
                    if s.is_nan() {
                        assert!(fl[l].is_nan() && ce[l].is_nan());
                    } else {
                        assert_eq!(fl[l].to_bits(), s.floor().to_bits(), "floor({s:e})");
                        assert_eq!(ce[l].to_bits(), s.ceil().to_bits(), "ceil({s:e})");
                    }
                }
            }
        }
    }
}
