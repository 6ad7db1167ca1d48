//! Eight f32 lanes on one 256-bit AVX register (`F8`, and `W3` for three coordinates), for
//! the AVX2 copies of the fragments' attributes (`attrs`) and the lighting pass (`passes`).
//! Owns only these lane types; the baseline copies, on `wide::f32x8`, stay the reference.
//!
//! `wide::f32x8` in a baseline x86-64 build is two SSE halves even inside a
//! `#[target_feature(enable = "avx2")]` function (`wide` picks its code path when it is
//! compiled), so every lane operation there is two instructions and the halves' register
//! moves. Each method here is the one AVX instruction that does what `wide`'s SSE2 sequence
//! does, the same IEEE operation (no fused multiply-add is ever written):
//! - `+ − × ÷ √` are `addps`… `sqrtps`, correctly rounded in both;
//! - comparisons are `wide`'s predicates (`<`, `>`, `≤`, `≥` ordered; `≠` unordered, true
//!   on NaN), whole-lane masks;
//! - `select` is `blendv`, which picks by each lane's sign bit: the same lanes as `wide`'s
//!   bit blend for whole-lane masks (every mask here is one);
//! - `max` is `maxps`, which is `wide`'s `max` only when the right operand is not NaN (its
//!   NaN test then never fires), the one way it is called;
//! - `abs`, `-` and `!` are the same bit operations (clear / flip the sign, flip all bits);
//! - `floor` is `roundps`, exact (as `f32::floor` and `soltex_noise::lanes::floor` are).
//!
//! An `F8` exists only on a CPU with AVX2: its values are made through an [`Avx2`] token,
//! which only the unsafe [`Avx2::assume`] creates (called at the top of a
//! `#[target_feature(enable = "avx2")]` function), so the safe methods may use the
//! instructions. They are `#[inline(always)]` and compile to the single instruction inside
//! such a function.

#![cfg(target_arch = "x86_64")]

use core::arch::x86_64::*;
use glam::Vec3;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// Lanes.
pub(crate) const L: usize = 8;

/// Proof that this CPU has AVX2 (the only way to make an [`F8`]).
#[derive(Clone, Copy)]
pub(crate) struct Avx2(());

/// Eight f32 lanes on one `__m256`; a mask is a value whose lanes are all ones or all zeros.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct F8(__m256);

/// Element offsets for [`Avx2::gather`], on one register.
#[derive(Clone, Copy)]
pub(crate) struct Offsets(__m256i);

// Safety (every `unsafe` block below that uses an intrinsic): an `F8`, `Offsets` or `Avx2`
// value exists only on a CPU with AVX2 (see `Avx2::assume`), and every intrinsic here needs
// at most AVX2.

impl Avx2 {
    /// # Safety
    /// The CPU must have AVX2.
    #[inline(always)]
    pub(crate) unsafe fn assume() -> Avx2 {
        Avx2(())
    }

    #[inline(always)]
    pub(crate) fn splat(self, v: f32) -> F8 {
        F8(unsafe { _mm256_set1_ps(v) })
    }

    #[inline(always)]
    pub(crate) fn zero(self) -> F8 {
        F8(unsafe { _mm256_setzero_ps() })
    }

    #[inline(always)]
    pub(crate) fn load(self, a: &[f32; L]) -> F8 {
        // Safety: eight f32 are read from an array of eight.
        F8(unsafe { _mm256_loadu_ps(a.as_ptr()) })
    }

    #[inline(always)]
    pub(crate) fn offsets(self, a: &[i32; L]) -> Offsets {
        // Safety: eight i32 are read from an array of eight.
        Offsets(unsafe { _mm256_loadu_si256(a.as_ptr().cast()) })
    }

    #[inline(always)]
    pub(crate) fn w3(self, v: Vec3) -> W3 {
        W3 {
            x: self.splat(v.x),
            y: self.splat(v.y),
            z: self.splat(v.z),
        }
    }

    /// Lane `l` is `*base.add(offs[l])` (one gather; it moves bits and computes nothing).
    ///
    /// # Safety
    /// Every `base.add(offs[l])` must be a readable f32.
    #[inline(always)]
    pub(crate) unsafe fn gather(self, base: *const f32, offs: Offsets) -> F8 {
        // Safety: the caller's, and this CPU has AVX2 (`self`).
        F8(unsafe { _mm256_i32gather_ps::<4>(base, offs.0) })
    }

    /// The three floats at `base + offs[l]`, `+ 1`, `+ 2` of every lane (a `Vec3` field).
    ///
    /// # Safety
    /// As [`Avx2::gather`], for the three floats of every lane.
    #[inline(always)]
    pub(crate) unsafe fn gather3(self, base: *const f32, offs: Offsets) -> W3 {
        // Safety: the caller's.
        unsafe {
            W3 {
                x: self.gather(base, offs),
                y: self.gather(base.add(1), offs),
                z: self.gather(base.add(2), offs),
            }
        }
    }
}

impl F8 {
    #[inline(always)]
    pub(crate) fn sqrt(self) -> F8 {
        F8(unsafe { _mm256_sqrt_ps(self.0) })
    }

    /// ⌊v⌋, exact (`roundps` toward −∞: the bits of `f32::floor`, and so of
    /// `soltex_noise::lanes::floor`, for every finite lane).
    #[inline(always)]
    pub(crate) fn floor(self) -> F8 {
        F8(unsafe { _mm256_round_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(self.0) })
    }

    /// `wide`'s `abs`: the sign bit cleared.
    #[inline(always)]
    pub(crate) fn abs(self) -> F8 {
        F8(unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0) })
    }

    /// `wide`'s `self.max(rhs)` for an `rhs` that is not NaN in any lane (`maxps`: `rhs`
    /// where `self` is NaN or the two are equal, as `wide`'s then).
    #[inline(always)]
    pub(crate) fn max_not_nan(self, rhs: F8) -> F8 {
        F8(unsafe { _mm256_max_ps(self.0, rhs.0) })
    }

    #[inline(always)]
    pub(crate) fn simd_lt(self, o: F8) -> F8 {
        F8(unsafe { _mm256_cmp_ps::<_CMP_LT_OS>(self.0, o.0) })
    }

    #[inline(always)]
    pub(crate) fn simd_gt(self, o: F8) -> F8 {
        F8(unsafe { _mm256_cmp_ps::<_CMP_GT_OS>(self.0, o.0) })
    }

    #[inline(always)]
    pub(crate) fn simd_le(self, o: F8) -> F8 {
        F8(unsafe { _mm256_cmp_ps::<_CMP_LE_OS>(self.0, o.0) })
    }

    #[inline(always)]
    pub(crate) fn simd_ge(self, o: F8) -> F8 {
        F8(unsafe { _mm256_cmp_ps::<_CMP_GE_OS>(self.0, o.0) })
    }

    /// `≠`, true where either lane is NaN (`cmpneqps`, as `wide`'s).
    #[inline(always)]
    pub(crate) fn simd_ne(self, o: F8) -> F8 {
        F8(unsafe { _mm256_cmp_ps::<_CMP_NEQ_UQ>(self.0, o.0) })
    }

    /// Per lane of the mask `self`: `a` where set, else `b`.
    #[inline(always)]
    pub(crate) fn select(self, a: F8, b: F8) -> F8 {
        F8(unsafe { _mm256_blendv_ps(b.0, a.0, self.0) })
    }

    /// Bit `l` is lane `l`'s sign bit (a mask's lane is set).
    #[inline(always)]
    pub(crate) fn bitmask(self) -> u32 {
        (unsafe { _mm256_movemask_ps(self.0) }) as u32
    }

    #[inline(always)]
    pub(crate) fn any(self) -> bool {
        self.bitmask() != 0
    }

    #[inline(always)]
    pub(crate) fn to_array(self) -> [f32; L] {
        let mut a = [0.0f32; L];
        // Safety: eight f32 are written into an array of eight.
        unsafe { _mm256_storeu_ps(a.as_mut_ptr(), self.0) };
        a
    }
}

/// `bump::finite`: the lanes with |v| < ∞ (neither infinite nor NaN).
#[inline(always)]
pub(crate) fn finite(v: F8) -> F8 {
    v.abs()
        .simd_lt(F8(unsafe { _mm256_set1_ps(f32::INFINITY) }))
}

macro_rules! binary {
    ($tr:ident, $f:ident, $op:ident) => {
        impl $tr for F8 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: F8) -> F8 {
                F8(unsafe { $op(self.0, o.0) })
            }
        }
    };
}
binary!(Add, add, _mm256_add_ps);
binary!(Sub, sub, _mm256_sub_ps);
binary!(Mul, mul, _mm256_mul_ps);
binary!(Div, div, _mm256_div_ps);
binary!(BitAnd, bitand, _mm256_and_ps);
binary!(BitOr, bitor, _mm256_or_ps);

impl Neg for F8 {
    type Output = F8;
    /// `wide`'s: the sign bit flipped.
    #[inline(always)]
    fn neg(self) -> F8 {
        F8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
    }
}

impl Not for F8 {
    type Output = F8;
    /// Every bit flipped (`wide`'s `!`).
    #[inline(always)]
    fn not(self) -> F8 {
        F8(unsafe { _mm256_xor_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(-1))) })
    }
}

/// Three coordinates of eight vectors (bump.rs's `V3`, on 256-bit registers), with its
/// methods' operations in its order.
#[derive(Clone, Copy)]
pub(crate) struct W3 {
    pub(crate) x: F8,
    pub(crate) y: F8,
    pub(crate) z: F8,
}

impl W3 {
    /// Per lane: `a` where `m` is set, else `b`.
    #[inline(always)]
    pub(crate) fn select(m: F8, a: W3, b: W3) -> W3 {
        W3 {
            x: m.select(a.x, b.x),
            y: m.select(a.y, b.y),
            z: m.select(a.z, b.z),
        }
    }

    /// As `Vec3::dot`: (x·x' + y·y') + z·z'.
    #[inline(always)]
    pub(crate) fn dot(self, o: W3) -> F8 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    #[inline(always)]
    pub(crate) fn scale(self, s: F8) -> W3 {
        W3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }

    /// Component by component (as `Vec3 * Vec3`).
    #[inline(always)]
    pub(crate) fn mul(self, o: W3) -> W3 {
        W3 {
            x: self.x * o.x,
            y: self.y * o.y,
            z: self.z * o.z,
        }
    }

    #[inline(always)]
    pub(crate) fn add(self, o: W3) -> W3 {
        W3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }

    #[inline(always)]
    pub(crate) fn sub(self, o: W3) -> W3 {
        W3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }

    /// As `V3::try_normalize`: `v · (1/|v|)`, and the mask of the lanes where that
    /// reciprocal is finite and positive.
    #[inline(always)]
    pub(crate) fn try_normalize(self, k: Avx2) -> (W3, F8) {
        let rcp = k.splat(1.0) / self.dot(self).sqrt();
        let ok = finite(rcp) & rcp.simd_gt(k.zero());
        (self.scale(rcp), ok)
    }

    /// The lanes as arrays `[x, y, z]`.
    #[inline(always)]
    pub(crate) fn to_arrays(self) -> [[f32; L]; 3] {
        [self.x.to_array(), self.y.to_array(), self.z.to_array()]
    }
}

/// Inputs for the tests of the AVX2 copies against the baseline ones.
#[cfg(test)]
pub(crate) mod testing {
    /// A float from `r`: with probability about `wild` one of the awkward values (NaN of
    /// either sign, ±∞, ±0, a subnormal, a huge value near `f32::MAX`, random bits), else an
    /// ordinary one in ±`scale`.
    pub(crate) fn value(r: &mut impl FnMut() -> u64, wild: f64, scale: f32) -> f32 {
        let b = r();
        if ((b >> 40) as f64 / (1u64 << 24) as f64) < wild {
            let sign = ((b >> 3) as u32 & 1) << 31;
            return match b % 9 {
                0 => f32::from_bits(0x7fc0_0000 | sign | (b >> 20) as u32 & 0x3f_ffff),
                1 => f32::from_bits(0x7f80_0000 | sign),
                2 => f32::from_bits(sign),
                3 => f32::from_bits(sign | (b >> 16) as u32 & 0x7f_ffff), // subnormal
                4 => f32::from_bits(sign | 0x7f00_0000 | (b >> 16) as u32 & 0x7f_ffff), // huge
                5 => f32::MIN_POSITIVE,
                6 => 1.0e-30,
                _ => f32::from_bits((b >> 16) as u32),
            };
        }
        ((b >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) as f32 * scale
    }

    /// A vector of three [`value`]s.
    pub(crate) fn wild3(r: &mut impl FnMut() -> u64, wild: f64, scale: f32) -> glam::Vec3 {
        glam::Vec3::new(
            value(r, wild, scale),
            value(r, wild, scale),
            value(r, wild, scale),
        )
    }

    /// The bits of `v`, every NaN as one: which NaN an operation on a NaN returns is not
    /// the IEEE operation's result but the instruction's choice (x86 passes on its first
    /// operand's), and LLVM may swap the operands of `+` and `×` in either copy, so neither
    /// copy's NaN signs and payloads are fixed. No NaN reaches an image: a lane with a NaN
    /// attribute is recomputed by the scalar path, a NaN colour is a render error.
    pub(crate) fn nan_bits(v: f32) -> u32 {
        if v.is_nan() {
            f32::NAN.to_bits()
        } else {
            v.to_bits()
        }
    }

    /// Whether this machine runs the AVX2 copies (else the tests of them say so and pass:
    /// the baseline copy is what runs here).
    pub(crate) fn has_avx2() -> bool {
        let ok = soltex_noise::lanes::Isa::avx2() && std::arch::is_x86_feature_detected!("popcnt");
        if !ok {
            eprintln!("no AVX2 on this machine: the AVX2 copies are not run");
        }
        ok
    }
}
