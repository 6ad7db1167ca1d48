//! The 8-bit sRGB code of a linear value without dithering (the default PNG's samples) by
//! table, a row at a time: scalar, and on AVX2 machines eight channels at once with gathers.
//! Every path gives `quantise(display_value(c, Srgb), _, _, 0, 255)` for every f32 (tested).
//! Knows nothing about frames or files.
//!
//! Schematically, for one channel value c:
//! ```text
//! x = clamp(c, 0, 1)                 // NaN → 0, −0 → +0: the exact function's clamp
//! k = bucket[bits(x) >> 16]          // the code at the start of x's bucket
//! k += (x >= start[k + 1])           // the bucket holds at most one step
//! ```

use crate::DisplayMode;
use crate::transfer::{display_value, quantise};

/// The table: `start[k]` is the least f32 whose code is k (found once by bisection over the
/// ordered bit patterns of positive floats, using the exact function); `bucket[b]` is the code
/// at the start of the bits-range `b << 16`, so a lookup is a table read and one comparison
/// with the next `start` value.
pub(super) struct Srgb8 {
    /// `start[k]`, k = 1…255: the least f32 whose code is k; `start[256]` = +∞ (no code 256).
    pub(super) start: [f32; 257],
    /// Indexed by the top 16 bits of a clamped value (at most `ONE_BITS >> 16`, the bucket of
    /// 1.0 alone); the entries above are never read. 2¹⁶ entries, so that a `u32 >> 16` index
    /// needs no bounds check and a 4-byte gather at any used index stays inside.
    bucket: Box<[u8; 1 << 16]>,
}

/// Bits of 1.0: every c ≥ 1.0 is code 255, every c ≤ 0 (and NaN) code 0.
pub(super) const ONE_BITS: u32 = 0x3f80_0000;
pub(super) const BUCKET_SHIFT: u32 = 16;
/// Buckets of the bit patterns of [+0, 1) (1.0's own bucket is the next one).
pub(super) const BUCKETS: usize = (ONE_BITS >> BUCKET_SHIFT) as usize;

/// `clamp(c, 0, 1)` with NaN → +0 and −0 → +0, as `maxps(c, 0)` then `minps(_, 1)` give it.
#[inline(always)]
fn clamp01(c: f32) -> f32 {
    let x = if c > 0.0 { c } else { 0.0 };
    if x < 1.0 { x } else { 1.0 }
}

impl Srgb8 {
    /// The exact function the table stands for.
    pub(super) fn exact(c: f32) -> u8 {
        quantise(display_value(c, DisplayMode::Srgb), 0, 0, 0, 255) as u8
    }

    pub(super) fn new() -> Srgb8 {
        let mut start = [f32::INFINITY; 257];
        start[0] = 0.0;
        for (k, s) in start.iter_mut().enumerate().take(256).skip(1) {
            // The least positive bit pattern whose code reaches k.
            let (mut lo, mut hi) = (0u32, ONE_BITS);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if u32::from(Self::exact(f32::from_bits(mid))) >= k as u32 {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            *s = f32::from_bits(lo);
        }
        let mut bucket = Box::new([0u8; 1 << 16]);
        for (b, k) in bucket.iter_mut().enumerate().take(BUCKETS + 1) {
            *k = Self::exact(f32::from_bits((b as u32) << BUCKET_SHIFT));
        }
        Srgb8 { start, bucket }
    }

    /// A bucket spans 2^16 bit patterns, less than 0.9 of a code anywhere in [0, 1) (its width
    /// is 2⁻⁷ of its value, and v·d(code)/dv ≤ 255·1.055/2.4 < 113), so it holds at most one
    /// step: one comparison finds the code (tested for every bucket). 1.0's bucket holds 1.0
    /// alone after the clamp (code 255, and `start[256]` = +∞ is never reached).
    #[inline(always)]
    pub(super) fn code(&self, c: f32) -> u8 {
        let x = clamp01(c);
        let k = self.bucket[(x.to_bits() >> BUCKET_SHIFT) as usize];
        k + u8::from(x >= self.start[usize::from(k) + 1])
    }

    /// The codes of a row of pixels into `out`, `N` bytes a pixel (3: RGB; 4: RGBA with alpha
    /// 255), as many pixels as both hold.
    pub(super) fn row<const N: usize>(&self, src: &[[f32; 4]], out: &mut [u8]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // Safety: AVX2 is present (checked just above).
            unsafe { self.row_avx2::<N>(src, out) };
            return;
        }
        self.row_scalar::<N>(src, out);
    }

    pub(super) fn row_scalar<const N: usize>(&self, src: &[[f32; 4]], out: &mut [u8]) {
        for (o, p) in out.chunks_exact_mut(N).zip(src) {
            o[0] = self.code(p[0]);
            o[1] = self.code(p[1]);
            o[2] = self.code(p[2]);
            if N == 4 {
                o[3] = 255;
            }
        }
    }

    /// [`Srgb8::row_scalar`] eight pixels at a time: each 256-bit register holds two pixels'
    /// channels, clamped by `maxps`/`minps` (the scalar clamp's results, NaN → +0 included),
    /// the bucket and `start` read by gathers, the comparison `vcmpps ≥` (the scalar one). The
    /// codes are packed to bytes, put back in pixel order, and stored as RGBA (alpha set) or
    /// RGB (12 of each 16 bytes kept); the pixels after the last whole block of eight go
    /// through the scalar code.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn row_avx2<const N: usize>(&self, src: &[[f32; 4]], out: &mut [u8]) {
        use std::arch::x86_64::*;
        let n = src.len().min(out.len() / N);
        // An RGB block stores 16 bytes at offset 12 of its 24: it needs 4 more bytes of `out`.
        let slack = if N == 3 { 4 } else { 0 };
        let mut i = 0;
        let zero = _mm256_setzero_ps();
        let one = _mm256_set1_ps(1.0);
        let low_byte = _mm256_set1_epi32(0xff);
        let ones = _mm256_set1_epi32(1);
        let bucket = self.bucket.as_ptr() as *const i32;
        let start = self.start.as_ptr();
        let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
        let alpha = _mm256_set1_epi32(0xff00_0000u32 as i32);
        // Per 128-bit lane: the RGB bytes of its four RGBA pixels first, the rest zero.
        let rgb = _mm256_setr_epi8(
            0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12,
            13, 14, -1, -1, -1, -1,
        );
        let codes = |p: *const f32| {
            // Safety (of the closure's loads and gathers): `p` points at two whole pixels of
            // `src`; every gathered bucket index is at most 0x3f80 (the clamped bits >> 16),
            // whose 4-byte read ends inside the 2¹⁶-byte table, and every `start` index at
            // most 256 (a code + 1).
            unsafe {
                let v = _mm256_loadu_ps(p);
                let x = _mm256_min_ps(_mm256_max_ps(v, zero), one);
                let b = _mm256_srli_epi32::<16>(_mm256_castps_si256(x));
                let k = _mm256_and_si256(_mm256_i32gather_epi32::<1>(bucket, b), low_byte);
                let s = _mm256_i32gather_ps::<4>(start, _mm256_add_epi32(k, ones));
                let ge = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(x, s));
                _mm256_sub_epi32(k, ge)
            }
        };
        while i + 8 <= n && (i + 8) * N + slack <= out.len() {
            // Safety: pixels i..i+8 are in `src`; the stores below stay inside `out` (the
            // loop's condition).
            unsafe {
                let p = src.as_ptr().add(i) as *const f32;
                let (a, b) = (codes(p), codes(p.add(8)));
                let (c, d) = (codes(p.add(16)), codes(p.add(24)));
                // packs within 128-bit lanes: dwords [p0 p2 p4 p6 | p1 p3 p5 p7], then in order.
                let w = _mm256_packus_epi16(_mm256_packus_epi32(a, b), _mm256_packus_epi32(c, d));
                let w = _mm256_permutevar8x32_epi32(w, order);
                let dst = out.as_mut_ptr().add(i * N);
                if N == 4 {
                    _mm256_storeu_si256(dst as *mut __m256i, _mm256_or_si256(w, alpha));
                } else {
                    let w = _mm256_shuffle_epi8(w, rgb);
                    _mm_storeu_si128(dst as *mut __m128i, _mm256_castsi256_si128(w));
                    _mm_storeu_si128(
                        dst.add(12) as *mut __m128i,
                        _mm256_extracti128_si256::<1>(w),
                    );
                }
            }
            i += 8;
        }
        self.row_scalar::<N>(&src[i..n], &mut out[i * N..n * N]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table gives the exact function's code for every f32 tried: both sides of every
    /// step, a sweep of bit patterns over (0, 1], the first and last pattern of every bucket
    /// (so no bucket holds two steps), and the special values.
    #[test]
    fn srgb8_table_is_the_exact_function() {
        let t = Srgb8::new();
        let mut vals = special_values(&t);
        vals.extend((0..ONE_BITS).step_by(4099).map(f32::from_bits));
        for b in 0..BUCKETS as u32 {
            vals.push(f32::from_bits(b << BUCKET_SHIFT));
            vals.push(f32::from_bits(((b + 1) << BUCKET_SHIFT) - 1));
            let (first, last) = (
                Srgb8::exact(f32::from_bits(b << BUCKET_SHIFT)),
                Srgb8::exact(f32::from_bits(((b + 1) << BUCKET_SHIFT) - 1)),
            );
            assert!(last - first <= 1, "bucket {b} holds codes {first}..={last}");
        }
        for c in vals {
            assert_eq!(
                t.code(c),
                Srgb8::exact(c),
                "code of {c:e} ({:#x})",
                c.to_bits()
            );
        }
        // Every code is reached, in order.
        assert!(t.start.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(t.start[256], f32::INFINITY);
    }

    /// Every input class: zeros of both signs, negatives, values above 1 and infinities, NaNs
    /// of both signs with several payloads, denormals (the smallest, the largest, between),
    /// the smallest normal, both sides of every step of the table and of 1.0, and the edges of
    /// every bucket the table has and of the first ones it has not.
    fn special_values(t: &Srgb8) -> Vec<f32> {
        let mut v = vec![
            0.0f32,
            -0.0,
            -1.0,
            -1e-45,
            -f32::MIN_POSITIVE,
            f32::MIN,
            1.0,
            1.0f32.next_down(),
            1.0f32.next_up(),
            2.0,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7f80_0001),
            f32::from_bits(0x7fbf_ffff),
            f32::from_bits(0x7fff_ffff),
            f32::from_bits(0xff80_0001),
            f32::from_bits(0xffff_ffff),
            f32::MIN_POSITIVE,
            f32::MIN_POSITIVE.next_down(),
            1e-45,
            f32::from_bits(0x0000_ffff),
            f32::from_bits(0x0001_0000),
            f32::from_bits(0x0040_0000),
            0.003_130_8,
            0.5,
        ];
        for &s in &t.start[1..256] {
            v.extend([s, s.next_down(), s.next_up(), -s]);
        }
        for b in [
            BUCKETS as u32,
            BUCKETS as u32 + 1,
            0x7f80,
            0x7fff,
            0x8000,
            0xbf80,
        ] {
            v.push(f32::from_bits(b << BUCKET_SHIFT));
            v.push(f32::from_bits((b << BUCKET_SHIFT) | 0xffff));
        }
        v
    }

    /// A deterministic stream of bit patterns (xorshift), all classes of f32 mixed.
    fn random_bits(n: usize, mut s: u64) -> Vec<f32> {
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                // Half of them in [0, 1], where the table works; the rest any pattern.
                let b = (s >> 32) as u32;
                if s & 1 == 0 {
                    f32::from_bits(b % (ONE_BITS + 1))
                } else {
                    f32::from_bits(b)
                }
            })
            .collect()
    }

    /// A row converter under test: pixels in, bytes out.
    type RowFn<'a> = dyn Fn(&[[f32; 4]], &mut [u8]) + 'a;

    /// Rows of `vals` as pixels (the fourth channel a value too, ignored), every width from 1
    /// to 41 and one long row, converted by `row` as RGB and as RGBA: each byte is the exact
    /// function's code of its channel, alpha 255, and nothing past the row is written.
    fn check_rows(vals: &[f32], row3: &RowFn, row4: &RowFn) {
        let pixels: Vec<[f32; 4]> = vals
            .chunks(4)
            .map(|c| [c[0], c[1 % c.len()], c[2 % c.len()], c[3 % c.len()]])
            .collect();
        let widths = (1..=41).chain([pixels.len()]);
        for w in widths {
            for row in pixels.chunks(w) {
                for (n, f) in [(3usize, row3), (4, row4)] {
                    let mut out = vec![0xa5u8; row.len() * n + 7];
                    f(row, &mut out[..row.len() * n]);
                    for (x, p) in row.iter().enumerate() {
                        for c in 0..3 {
                            assert_eq!(
                                out[x * n + c],
                                Srgb8::exact(p[c]),
                                "{n} channels, width {w}, pixel {x}, value {:e} ({:#x})",
                                p[c],
                                p[c].to_bits()
                            );
                        }
                        if n == 4 {
                            assert_eq!(out[x * n + 3], 255);
                        }
                    }
                    assert!(
                        out[row.len() * n..].iter().all(|&b| b == 0xa5),
                        "past the row"
                    );
                }
            }
        }
    }

    #[test]
    fn rows_are_the_exact_function_on_every_input_class() {
        let t = Srgb8::new();
        let mut vals = special_values(&t);
        vals.extend(random_bits(40_000, 0x9e37_79b9_7f4a_7c15));
        check_rows(&vals, &|s, o| t.row::<3>(s, o), &|s, o| t.row::<4>(s, o));
        check_rows(&vals, &|s, o| t.row_scalar::<3>(s, o), &|s, o| {
            t.row_scalar::<4>(s, o)
        });
    }

    /// The AVX2 rows against the scalar code over a sweep of every 997th bit pattern of all
    /// 2³² (NaNs, negatives and all), where the machine has AVX2.
    #[test]
    fn avx2_rows_are_the_scalar_rows_over_a_sweep_of_all_patterns() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            let t = Srgb8::new();
            let vals: Vec<[f32; 4]> = (0..=u32::MAX / 997)
                .map(|i| f32::from_bits(i.wrapping_mul(997)))
                .collect::<Vec<_>>()
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect();
            for n in [3usize, 4] {
                let mut a = vec![0u8; vals.len() * n];
                let mut b = vec![1u8; vals.len() * n];
                for (s, (a, b)) in vals
                    .chunks(1000)
                    .zip(a.chunks_mut(1000 * n).zip(b.chunks_mut(1000 * n)))
                {
                    if n == 3 {
                        // Safety: AVX2 checked above.
                        unsafe { t.row_avx2::<3>(s, a) };
                        t.row_scalar::<3>(s, b);
                    } else {
                        // Safety: AVX2 checked above.
                        unsafe { t.row_avx2::<4>(s, a) };
                        t.row_scalar::<4>(s, b);
                    }
                }
                assert!(a == b, "{n} channels");
            }
        }
    }
}
