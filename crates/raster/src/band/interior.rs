//! The interior samples of one span row of the opaque depth pass (`band`): samples a whole
//! step inside every edge, depth-tested without edge tests — by a scalar reference loop and
//! in SSE2 (four) and AVX2 (eight) lanes that give its bits. Knows nothing about edges,
//! spans or grouping.

/// The interior samples of one span row (no edge test): the first at `kh·inv_n` with
/// `kh = k + ½`, depth value `pa·sx + by + pc`, drawn for surface `surf`.
#[derive(Clone, Copy)]
pub(super) struct Interior {
    pub kh: f64,
    pub inv_n: f64,
    pub pa: f64,
    pub by: f64,
    pub pc: f64,
    pub persp: bool,
    pub surf: u32,
}

impl Interior {
    /// Depth-tests the samples against `zd`/`zs` (equal lengths, the row's slots): on x86-64
    /// eight at a time in AVX2 lanes when `AVX2` (the copy of `rasterise_tile` for machines
    /// with it; nothing is left for the others), otherwise four at a time in SSE2
    /// lanes (part of the x86-64 baseline), the tail by [`Interior::scalar`]; elsewhere by the
    /// scalar loop.
    #[inline(always)]
    pub(super) fn depth<const AVX2: bool>(self, zd: &mut [f32], zs: &mut [u32]) {
        #[cfg(target_arch = "x86_64")]
        {
            let mut done = 0;
            if AVX2 {
                debug_assert!(soltex_noise::lanes::Isa::avx2());
                // Safety: `AVX2` is set only by `rasterise_tile_avx2` (and the tests), which
                // run only where the CPU has AVX2.
                done = unsafe { self.avx2(zd, zs) };
            }
            let rest = self.from(done);
            done += rest.sse2(&mut zd[done..], &mut zs[done..]);
            self.from(done).scalar(&mut zd[done..], &mut zs[done..]);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.scalar(zd, zs);
    }

    /// The row from its `done`-th sample on (`kh + done` is exact: see [`Interior::scalar`]).
    #[inline(always)]
    fn from(self, done: usize) -> Interior {
        Interior {
            kh: self.kh + done as f64,
            ..self
        }
    }

    /// The reference: sample by sample, `kh` stepped by 1 (exact: `k + ½` with |k| < 2⁵¹).
    #[inline(always)]
    fn scalar(self, zd: &mut [f32], zs: &mut [u32]) {
        let Interior {
            mut kh,
            inv_n,
            pa,
            by,
            pc,
            persp,
            surf,
        } = self;
        for (d_slot, s_slot) in zd.iter_mut().zip(zs) {
            let sx = kh * inv_n;
            kh += 1.0;
            let v = pa * sx + by + pc;
            if !(v > 0.0) {
                continue;
            }
            let d = if persp { -v as f32 } else { v as f32 };
            if d < *d_slot || (d == *d_slot && surf < *s_slot) {
                *d_slot = d;
                *s_slot = surf;
            }
        }
    }

    /// [`Interior::scalar`] over the first `4·⌊len/4⌋` samples, four per step, and that
    /// count. The same bits: each lane rounds `kh·inv_n`, then `pa·sx`, `+ by`, `+ pc` in f64
    /// as the scalar code does (no fused multiply-add), `cvtpd2ps` rounds to nearest as
    /// `as f32` does, and negating after rounding equals rounding the negation (rounding to
    /// nearest is symmetric); `v > 0` is the ordered compare (false for NaN); the owner test
    /// is the scalar one with IEEE `<`/`==` on f32 and an unsigned `<` on the surfaces (both
    /// sides biased by 2³¹ for the signed compare). Slots are independent, so the lanes
    /// need no order.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn sse2(self, zd: &mut [f32], zs: &mut [u32]) -> usize {
        use std::arch::x86_64::*;
        let len = zd.len().min(zs.len()) / 4 * 4;
        // Safety: SSE2 is part of the x86-64 baseline; every load and store is of four
        // slots at `c < len ≤ zd.len(), zs.len()`, `c + 4 ≤ len`, unaligned.
        unsafe {
            let inv = _mm_set1_pd(self.inv_n);
            let (pa, by, pc) = (
                _mm_set1_pd(self.pa),
                _mm_set1_pd(self.by),
                _mm_set1_pd(self.pc),
            );
            let four = _mm_set1_pd(4.0);
            let mut k01 = _mm_set_pd(self.kh + 1.0, self.kh);
            let mut k23 = _mm_set_pd(self.kh + 3.0, self.kh + 2.0);
            let zero = _mm_setzero_pd();
            let neg = _mm_set1_ps(if self.persp { -0.0 } else { 0.0 });
            let bias = _mm_set1_epi32(i32::MIN);
            let surf = _mm_set1_epi32(self.surf as i32);
            let surf_b = _mm_xor_si128(surf, bias);
            let (pd, ps) = (zd.as_mut_ptr(), zs.as_mut_ptr() as *mut __m128i);
            let mut c = 0;
            while c < len {
                let v01 = _mm_add_pd(_mm_add_pd(_mm_mul_pd(pa, _mm_mul_pd(k01, inv)), by), pc);
                let v23 = _mm_add_pd(_mm_add_pd(_mm_mul_pd(pa, _mm_mul_pd(k23, inv)), by), pc);
                k01 = _mm_add_pd(k01, four);
                k23 = _mm_add_pd(k23, four);
                // The low 32 bits of each 64-bit compare mask, lanes 0..4.
                let front = _mm_shuffle_ps::<0x88>(
                    _mm_castpd_ps(_mm_cmpgt_pd(v01, zero)),
                    _mm_castpd_ps(_mm_cmpgt_pd(v23, zero)),
                );
                let d = _mm_xor_ps(_mm_movelh_ps(_mm_cvtpd_ps(v01), _mm_cvtpd_ps(v23)), neg);
                let od = _mm_loadu_ps(pd.add(c));
                let os = _mm_loadu_si128(ps.add(c / 4));
                let below = _mm_castsi128_ps(_mm_cmplt_epi32(surf_b, _mm_xor_si128(os, bias)));
                let win = _mm_and_ps(
                    front,
                    _mm_or_ps(_mm_cmplt_ps(d, od), _mm_and_ps(_mm_cmpeq_ps(d, od), below)),
                );
                if _mm_movemask_ps(win) != 0 {
                    let nd = _mm_or_ps(_mm_and_ps(win, d), _mm_andnot_ps(win, od));
                    let wi = _mm_castps_si128(win);
                    let ns = _mm_or_si128(_mm_and_si128(wi, surf), _mm_andnot_si128(wi, os));
                    _mm_storeu_ps(pd.add(c), nd);
                    _mm_storeu_si128(ps.add(c / 4), ns);
                }
                c += 4;
            }
            len
        }
    }

    /// [`Interior::sse2`] eight samples per step in AVX2 registers (four f64 a register),
    /// all of them ([`Lanes8::step`]: the last `len mod 8` by a plain step over the last
    /// eight slots, or for a row of fewer than eight by one masked step); returns their
    /// number. The same operations lane by lane (the products and sums in f64 in the scalar
    /// order — this copy enables no FMA —, `vcvtpd2ps` rounding to nearest, the ordered `>` /
    /// `<` / `==` compares, the biased signed compare of the surfaces), so the same bits.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn avx2(self, zd: &mut [f32], zs: &mut [u32]) -> usize {
        use std::arch::x86_64::*;
        let total = zd.len().min(zs.len());
        let len = total / 8 * 8;
        let kh = self.kh;
        let surf = _mm256_set1_epi32(self.surf as i32);
        let bias = _mm256_set1_epi32(i32::MIN);
        let lanes = Lanes8 {
            inv: _mm256_set1_pd(self.inv_n),
            pa: _mm256_set1_pd(self.pa),
            by: _mm256_set1_pd(self.by),
            pc: _mm256_set1_pd(self.pc),
            neg: _mm256_set1_ps(if self.persp { -0.0 } else { 0.0 }),
            bias,
            surf,
            surf_b: _mm256_xor_si256(surf, bias),
            surf_s: self.surf as i32,
        };
        let eight = _mm256_set1_pd(8.0);
        let mut k03 = _mm256_set_pd(kh + 3.0, kh + 2.0, kh + 1.0, kh);
        let mut k47 = _mm256_set_pd(kh + 7.0, kh + 6.0, kh + 5.0, kh + 4.0);
        let (pd, ps) = (zd.as_mut_ptr(), zs.as_mut_ptr() as *mut i32);
        let all = _mm256_set1_epi32(-1);
        let mut c = 0;
        while c < len {
            // Safety: eight slots at `c + 8 ≤ len ≤ zd.len(), zs.len()`.
            unsafe { lanes.step::<false>(k03, k47, pd.add(c), ps.add(c), all) };
            k03 = _mm256_add_pd(k03, eight);
            k47 = _mm256_add_pd(k47, eight);
            c += 8;
        }
        let rest = total - len;
        if rest > 0 && total >= 8 {
            // The last `rest < 8` samples: one more plain step over the last eight slots,
            // which re-tests `8 − rest` slots of the step before. Re-testing is a no-op: a
            // slot this row won holds `(d, surf)`, which neither `d < d` nor `surf < surf`
            // beats, and one it lost holds the same winner as before. (No masked store: on
            // this AMD CPU `vmaskmovps` to memory costs ~20 plain stores, benches/llvmpipe.md
            // "Session 10, runs".)
            let c = total - 8;
            let kc = kh + c as f64;
            let k03 = _mm256_set_pd(kc + 3.0, kc + 2.0, kc + 1.0, kc);
            let k47 = _mm256_set_pd(kc + 7.0, kc + 6.0, kc + 5.0, kc + 4.0);
            // Safety: eight slots at `c + 8 = total ≤ zd.len(), zs.len()`.
            unsafe { lanes.step::<false>(k03, k47, pd.add(c), ps.add(c), all) };
        } else if rest > 0 {
            // A row of fewer than eight samples: one step masked to them (a masked-out lane
            // is neither read nor written).
            let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
            let keep = _mm256_cmpgt_epi32(_mm256_set1_epi32(rest as i32), lane);
            // Safety: the lanes of `keep` are the slots `0..total`, within both slices.
            unsafe { lanes.step::<true>(k03, k47, pd, ps, keep) };
        }
        total
    }
}

/// The constants of [`Interior::avx2`]'s lanes: `1/n`, the plane, the sign of the keys, the
/// surface and its biased copy (see [`Interior::sse2`]).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Lanes8 {
    inv: std::arch::x86_64::__m256d,
    pa: std::arch::x86_64::__m256d,
    by: std::arch::x86_64::__m256d,
    pc: std::arch::x86_64::__m256d,
    neg: std::arch::x86_64::__m256,
    bias: std::arch::x86_64::__m256i,
    surf: std::arch::x86_64::__m256i,
    surf_b: std::arch::x86_64::__m256i,
    /// The surface as one lane.
    surf_s: i32,
}

#[cfg(target_arch = "x86_64")]
impl Lanes8 {
    /// One step of [`Interior::avx2`]: the eight samples at `kh` = `k03`, `k47` against the
    /// slots at `pd`/`ps`. `MASKED`: only the lanes set in `keep` are loaded, drawn and
    /// stored (the row's tail); otherwise all eight, `keep` unused. Inlined into
    /// [`Interior::avx2`], so compiled with its AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2; `pd`, `ps` must be valid for reads and writes of the eight
    /// slots (of the lanes of `keep` if `MASKED`), unaligned.
    #[inline(always)]
    unsafe fn step<const MASKED: bool>(
        &self,
        k03: std::arch::x86_64::__m256d,
        k47: std::arch::x86_64::__m256d,
        pd: *mut f32,
        ps: *mut i32,
        keep: std::arch::x86_64::__m256i,
    ) {
        use std::arch::x86_64::*;
        let Lanes8 {
            inv,
            pa,
            by,
            pc,
            neg,
            bias,
            surf,
            surf_b,
            ..
        } = *self;
        // Safety (of every intrinsic below): the CPU supports AVX2 (the caller's contract);
        // the loads and stores are of the slots it names.
        unsafe {
            let zero = _mm256_setzero_pd();
            let v03 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(pa, _mm256_mul_pd(k03, inv)), by),
                pc,
            );
            let v47 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(pa, _mm256_mul_pd(k47, inv)), by),
                pc,
            );
            // The low 32 bits of each 64-bit compare mask: the shuffle takes them per 128-bit
            // half (samples 0 1 4 5 | 2 3 6 7), the permute puts them in order 0..8.
            let mut front = _mm256_castpd_ps(_mm256_permute4x64_pd::<0xD8>(_mm256_castps_pd(
                _mm256_shuffle_ps::<0x88>(
                    _mm256_castpd_ps(_mm256_cmp_pd::<_CMP_GT_OQ>(v03, zero)),
                    _mm256_castpd_ps(_mm256_cmp_pd::<_CMP_GT_OQ>(v47, zero)),
                ),
            )));
            let d = _mm256_xor_ps(
                _mm256_set_m128(_mm256_cvtpd_ps(v47), _mm256_cvtpd_ps(v03)),
                neg,
            );
            let (od, os) = if MASKED {
                front = _mm256_and_ps(front, _mm256_castsi256_ps(keep));
                (
                    _mm256_maskload_ps(pd, keep),
                    _mm256_maskload_epi32(ps, keep),
                )
            } else {
                (
                    _mm256_loadu_ps(pd),
                    _mm256_loadu_si256(ps as *const __m256i),
                )
            };
            let below = _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_xor_si256(os, bias), surf_b));
            let win = _mm256_and_ps(
                front,
                _mm256_or_ps(
                    _mm256_cmp_ps::<_CMP_LT_OQ>(d, od),
                    _mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(d, od), below),
                ),
            );
            let mut w = _mm256_movemask_ps(win) as u32;
            if w == 0 {
                return;
            }
            if MASKED {
                // The winning lanes one by one (`win` is within `keep`): on this CPU cheaper
                // than `vmaskmovps` / `vpmaskmovd` stores.
                let mut keys = [0f32; 8];
                _mm256_storeu_ps(keys.as_mut_ptr(), d);
                while w != 0 {
                    let i = w.trailing_zeros() as usize;
                    *pd.add(i) = keys[i];
                    *ps.add(i) = self.surf_s;
                    w &= w - 1;
                }
            } else {
                let nd = _mm256_blendv_ps(od, d, win);
                let ns = _mm256_castps_si256(_mm256_blendv_ps(
                    _mm256_castsi256_ps(os),
                    _mm256_castsi256_ps(surf),
                    win,
                ));
                _mm256_storeu_ps(pd, nd);
                _mm256_storeu_si256(ps as *mut __m256i, ns);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Interior::depth` as the AVX2 copy of `rasterise_tile` compiles it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn interior_avx2(row: Interior, zd: &mut [f32], zs: &mut [u32]) {
        row.depth::<true>(zd, zs)
    }

    /// The lanes of `Interior::depth` (both copies) keep exactly the owners and keys of the scalar loop:
    /// ties broken by surface (unsigned, across 2³¹), samples at or behind the eye, NaN
    /// planes, both projections, every tail length.
    #[test]
    fn interior_lanes_are_the_scalar_loop() {
        let mut next = crate::tests::xorshift(0x9e37_79b9_7f4a_7c15u64);
        let keys = [-0.5f32, -0.25, -0.0, 0.0, 0.25, 0.5, 2.0, f32::INFINITY];
        let surfs = [0u32, 1, 7, 0x7fff_ffff, 0x8000_0000, 0x8000_0001, u32::MAX];
        let mut differ = 0;
        for case in 0..4000 {
            let len = (next() % 37) as usize;
            let persp = case % 2 == 0;
            // Planes whose values cross zero inside the row, cross the stored keys, or are NaN.
            let pa = match next() % 4 {
                0 => 0.0,
                1 => 0.25,
                2 => -0.125,
                _ => (next() % 1000) as f64 / 997.0 - 0.5,
            };
            let pc = if next().is_multiple_of(50) {
                f64::NAN
            } else {
                (next() % 9) as f64 / 8.0 - 0.5
            };
            let row = Interior {
                kh: (next() % 64) as f64 - 32.5,
                inv_n: [1.0, 0.5, 0.25, 0.125][(next() % 4) as usize],
                pa,
                by: [0.0, 0.125, -0.25][(next() % 3) as usize],
                pc,
                persp,
                surf: surfs[(next() % surfs.len() as u64) as usize],
            };
            let zd: Vec<f32> = (0..len).map(|_| keys[(next() % 8) as usize]).collect();
            let zs: Vec<u32> = (0..len)
                .map(|_| surfs[(next() % surfs.len() as u64) as usize])
                .collect();
            let (mut d1, mut s1) = (zd.clone(), zs.clone());
            let (mut d2, mut s2) = (zd.clone(), zs.clone());
            row.scalar(&mut d1, &mut s1);
            row.depth::<false>(&mut d2, &mut s2);
            let bits = |d: &[f32]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&d1), &s1), (bits(&d2), &s2), "case {case}");
            #[cfg(target_arch = "x86_64")]
            if soltex_noise::lanes::Isa::avx2() {
                let (mut d3, mut s3) = (zd.clone(), zs.clone());
                // Safety: the CPU supports avx2 (checked just above).
                unsafe { interior_avx2(row, &mut d3, &mut s3) };
                assert_eq!((bits(&d1), &s1), (bits(&d3), &s3), "case {case}, avx2");
            }
            differ += usize::from(bits(&d1) != bits(&zd) || s1 != zs);
        }
        // The cases draw something (the test would pass on a loop that never writes).
        assert!(differ > 1000, "{differ}");
    }
}
