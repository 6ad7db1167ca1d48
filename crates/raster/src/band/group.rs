//! The opaque fragments of one tile (`band`): each pixel's `n × n` sample owners grouped into
//! (pixel, owner, mask) entries — by a baseline copy (`wide::u32x4` compares) and an AVX2
//! copy (256-bit compares: two sample rows a compare at n = 4, one at n = 8) that gives its
//! entries. Knows nothing about depth, pieces or attributes.

use wide::u32x4;

/// The mask of all n×n samples.
#[inline]
pub(crate) fn full_mask(n: u32) -> u64 {
    let nn = n * n;
    if nn >= 64 { u64::MAX } else { (1u64 << nn) - 1 }
}

/// A tile's opaque owners (`zs`, laid out as `band::Scratch` says: `wn` samples a row) over
/// `width × height` pixels.
pub(super) struct Grid<'a> {
    pub zs: &'a [u32],
    pub width: usize,
    pub height: usize,
    pub wn: usize,
}

impl Grid<'_> {
    /// [`Grid::group`] for `n` samples a side; `AVX2`: the copy for machines with AVX2
    /// (`band::rasterise_tile_avx2`, and the tests, run it only there).
    pub(super) fn group_n<const AVX2: bool>(&self, n: u32, pix: &mut Vec<(u32, u32, u64)>) {
        match n {
            1 => self.group_copy::<1, AVX2>(pix),
            2 => self.group_copy::<2, AVX2>(pix),
            3 => self.group_copy::<3, AVX2>(pix),
            4 => self.group_copy::<4, AVX2>(pix),
            5 => self.group_copy::<5, AVX2>(pix),
            6 => self.group_copy::<6, AVX2>(pix),
            7 => self.group_copy::<7, AVX2>(pix),
            8 => self.group_copy::<8, AVX2>(pix),
            _ => unreachable!("render checks the antialiasing 1..=8"),
        }
    }

    /// [`Grid::group`] for `N` in the copy `AVX2` asks for.
    #[inline(always)]
    fn group_copy<const N: usize, const AVX2: bool>(&self, pix: &mut Vec<(u32, u32, u64)>) {
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            debug_assert!(soltex_noise::lanes::Isa::avx2());
            // Safety: `AVX2` is set only where the CPU has AVX2 (see `group_n`).
            return unsafe { self.group_avx2::<N>(pix) };
        }
        self.group_base::<N>(pix)
    }

    /// [`Grid::group`] in the baseline copy.
    #[inline(never)]
    fn group_base<const N: usize>(&self, pix: &mut Vec<(u32, u32, u64)>) {
        self.group::<N, false>(pix)
    }

    /// [`Grid::group`] compiled with AVX2 (its masks by [`eq_bits_avx2`] at n = 4 and 8, two
    /// whole pixels a step by [`uniform_pair_avx2`] at n = 4).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    unsafe fn group_avx2<const N: usize>(&self, pix: &mut Vec<(u32, u32, u64)>) {
        self.group::<N, true>(pix)
    }

    /// Appends each pixel's (pixel, owner, mask) entries, pixels in order, owners in the
    /// order of their first sample; `N` samples a side (`N` is the frame's n, ≤ 8). An
    /// owner's mask in a pixel is one pass of compares over its `N × N` owners
    /// ([`eq_bits`]: four owners a compare at n = 2, 4, 8 in the baseline copy, eight at
    /// n = 4, 8 in the AVX2 one). Where a pass compares several owners at once, the mask of
    /// the first sample's owner tells a pixel with one owner (or none) for every sample; at
    /// the other n a branch-free pass of xors does (which the constant `N` lets the compiler
    /// unroll; cheaper there than the compares one owner at a time). A pixel with several
    /// owners takes one pass of compares per distinct owner, at most `N²` passes (a bound:
    /// a wrong mask gives wrong entries, never an endless loop). The AVX2 copy at n = 4 first
    /// tests two pixels at once and steps over both if each has one owner (or none).
    #[inline(always)]
    fn group<const N: usize, const AVX2: bool>(&self, pix: &mut Vec<(u32, u32, u64)>) {
        let (zs, wn, width) = (self.zs, self.wn, self.width);
        assert_eq!(wn, width * N, "a sample row of the grid is its pixel row's");
        for ly in 0..self.height {
            // The pixel row's N sample rows: sample (i, j) of pixel `lx` is
            // `block[j·wn + lx·N + i]`.
            let block = &zs[ly * N * wn..(ly + 1) * N * wn];
            pix.reserve(width);
            let p0 = (ly * width) as u32;
            let mut lx = 0;
            while lx < width {
                // Two pixels a step in the AVX2 copy at n = 4 while both have one owner (or
                // none) for all 16 samples (one test tells); a pixel at a time otherwise.
                #[cfg(target_arch = "x86_64")]
                if AVX2 && N == 4 && lx + 2 <= width {
                    // Safety: `AVX2` is set only in `Grid::group_avx2` (the CPU has AVX2);
                    // `(lx + 2)·4 ≤ width·4 = wn` and `block` holds 4 sample rows of `wn`.
                    if unsafe { uniform_pair_avx2(block, wn, lx * 4) } {
                        let (s0, s1) = (block[lx * 4], block[lx * 4 + 4]);
                        let (p, full) = (p0 + lx as u32, full_mask(4));
                        if s0 != u32::MAX {
                            pix.push((p, s0, full));
                        }
                        if s1 != u32::MAX {
                            pix.push((p + 1, s1, full));
                        }
                        lx += 2;
                        continue;
                    }
                }
                // Safety: `lx < width`, `wn = width·N` (asserted), `block` is `N` rows of `wn`.
                unsafe { self.pixel::<N, AVX2>(block, p0, lx, pix) };
                lx += 1;
            }
        }
    }

    /// Appends pixel `lx`'s entries (see [`Grid::group`]): `block` is its pixel row's `N`
    /// sample rows, `p0` the row's first pixel.
    ///
    /// # Safety
    /// `lx < width`, `wn = width·N` and `block.len() = N·wn`.
    #[inline(always)]
    unsafe fn pixel<const N: usize, const AVX2: bool>(
        &self,
        block: &[u32],
        p0: u32,
        lx: usize,
        pix: &mut Vec<(u32, u32, u64)>,
    ) {
        let wn = self.wn;
        debug_assert!(lx < self.width && wn == self.width * N && block.len() == N * wn);
        let full = full_mask(N as u32);
        // Whether `eq_bits` compares several owners at a time.
        let lanes = N <= 2 || N.is_multiple_of(4);
        let p = p0 + lx as u32;
        let at = lx * N;
        // Safety: for `j < N` the N owners from `j·wn + at` end at
        // `j·wn + (lx + 1)·N ≤ (N − 1)·wn + wn = block.len()` (the caller's promise);
        // no bounds check per pixel.
        let rows: [&[u32; N]; N] = std::array::from_fn(|j| unsafe {
            &*block.as_ptr().add(j * wn + at).cast::<[u32; N]>()
        });
        // The samples owned by `s`, as mask bits `j·N + i`.
        let mask_of = |s: u32| eq_bits::<N, AVX2>(&rows, s);
        let s0 = rows[0][0];
        // Without the lanes, the pass of xors tells a pixel of one owner before any mask.
        let uniform = !lanes
            && rows
                .iter()
                .flat_map(|r| r.iter())
                .fold(0, |acc, &o| acc | (o ^ s0))
                == 0;
        let m0 = if uniform { full } else { mask_of(s0) };
        if m0 == full {
            if s0 != u32::MAX {
                pix.push((p, s0, full));
            }
            return;
        }
        // Owners in the order of their first sample, each with all its samples.
        let (mut s, mut m, mut left) = (s0, m0, full);
        for _ in 0..N * N {
            if s != u32::MAX {
                pix.push((p, s, m));
            }
            left &= !m;
            if left == 0 {
                break;
            }
            // Sample `b`'s owner, read from `block` (not `rows`: a constant index into
            // `rows` lets it live in registers).
            let b = left.trailing_zeros() as usize;
            s = block[b / N * wn + at + b % N];
            m = mask_of(s);
        }
    }
}

/// Whether both pixels of n = 4 whose samples start at column `at` of the 4 sample rows
/// `block` (`wn` samples a row) have one owner each in all their 16 samples: each sample row
/// of both pixels in one 256-bit register (the first pixel in the low 128 bits), compared
/// (`vpcmpeqd`) with each half's first owner (`vpshufd` of row 0), the four rows' results
/// and-ed, and all eight columns equal (`vmovmskps`).
///
/// # Safety
/// The CPU must support AVX2; `at + 8 ≤ wn` and `block.len() ≥ 4·wn`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn uniform_pair_avx2(block: &[u32], wn: usize, at: usize) -> bool {
    use std::arch::x86_64::*;
    debug_assert!(at + 8 <= wn && block.len() >= 4 * wn);
    // Safety: rows `j < 4` are read at `j·wn + at .. j·wn + at + 8 ≤ 4·wn ≤ block.len()`.
    let row =
        |j: usize| unsafe { _mm256_loadu_si256(block.as_ptr().add(j * wn + at) as *const __m256i) };
    let r0 = row(0);
    let first = _mm256_shuffle_epi32::<0>(r0);
    let eq = |r: __m256i| _mm256_cmpeq_epi32(r, first);
    let all = _mm256_and_si256(
        _mm256_and_si256(eq(r0), eq(row(1))),
        _mm256_and_si256(eq(row(2)), eq(row(3))),
    );
    _mm256_movemask_ps(_mm256_castsi256_ps(all)) == 0xff
}

/// The samples of a pixel's `N × N` owners `rows` that `s` owns, as mask bits `j·N + i`:
/// in the AVX2 copy at `N` = 4 and 8 by [`eq_bits_avx2`]; otherwise four owners a compare in
/// `wide::u32x4` lanes at `N` = 2 (two rows a compare) and at `N` a multiple of 4, one at a
/// time at the other `N` (the reference of the lanes).
#[inline(always)]
fn eq_bits<const N: usize, const AVX2: bool>(rows: &[&[u32; N]; N], s: u32) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if AVX2 && (N == 4 || N == 8) {
        // Safety: `AVX2` is set only in `Grid::group_avx2`, which runs only where the CPU
        // has AVX2.
        return unsafe { eq_bits_avx2::<N>(rows, s) };
    }
    let sv = u32x4::splat(s);
    let eq4 = |o: [u32; 4]| u64::from(u32x4::new(o).simd_eq(sv).to_bitmask());
    if N == 2 {
        return eq4([rows[0][0], rows[0][1], rows[1][0], rows[1][1]]);
    }
    rows.iter().enumerate().fold(0u64, |m, (j, row)| {
        let r = if N.is_multiple_of(4) {
            (0..N / 4).fold(0u64, |r, c| {
                let o = std::array::from_fn(|i| row[4 * c + i]);
                r | eq4(o) << (4 * c)
            })
        } else {
            row.iter()
                .enumerate()
                .fold(0u64, |r, (i, &o)| r | (u64::from(o == s) << i))
        };
        m | r << (j * N)
    })
}

/// [`eq_bits`] at `N` = 4 (sample rows `2h` and `2h + 1` in one 256-bit compare, mask bits
/// `8h..8h + 8`) and `N` = 8 (row `j` in one compare, bits `8j..8j + 8`): `vpcmpeqd` against
/// `s` broadcast, `vmovmskps` takes lane `i`'s bit to bit `i` — the bit order of the scalar
/// `j·N + i`. Other `N` fall back to the baseline compares.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn eq_bits_avx2<const N: usize>(rows: &[&[u32; N]; N], s: u32) -> u64 {
    use std::arch::x86_64::*;
    let sv = _mm256_set1_epi32(s as i32);
    let bits = |v: __m256i| {
        u64::from(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(v, sv))) as u8)
    };
    if N == 4 {
        let mut m = 0;
        for h in 0..2 {
            // Safety: each row is a `[u32; 4]`, 16 readable bytes (unaligned loads).
            let (lo, hi) = unsafe {
                (
                    _mm_loadu_si128(rows[2 * h].as_ptr() as *const __m128i),
                    _mm_loadu_si128(rows[2 * h + 1].as_ptr() as *const __m128i),
                )
            };
            m |= bits(_mm256_set_m128i(hi, lo)) << (8 * h);
        }
        return m;
    }
    if N == 8 {
        return rows.iter().enumerate().fold(0u64, |m, (j, row)| {
            // Safety: each row is a `[u32; 8]`, 32 readable bytes (an unaligned load).
            let v = unsafe { _mm256_loadu_si256(row.as_ptr() as *const __m256i) };
            m | bits(v) << (8 * j)
        });
    }
    eq_bits::<N, false>(rows, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Grid::group` (both copies) gives the entries of the sample-by-sample grouping
    /// (owners in the order of their first sample, no entry for unowned samples) for every
    /// n, on grids of few owners, so that uniform (owned and unowned) and mixed pixels all
    /// occur.
    #[test]
    fn grouping_is_the_sample_by_sample_one() {
        let mut next = crate::tests::xorshift(0x2545_f491_4f6c_dd1du64);
        for n in 1..=8usize {
            let (width, height) = (5, 3);
            let wn = width * n;
            let (mut mixed, mut uniform, mut empty) = (0, 0, 0);
            for case in 0..60 {
                let owners = [u32::MAX, 0, 3, 0x8000_0000, 9];
                let zs: Vec<u32> = (0..wn * height * n)
                    .map(|g| {
                        // A few stray owners (rarer where whole pixels repeat one, so that
                        // uniform pixels of 64 samples occur).
                        let rare = if case % 2 == 0 { 8 } else { 64 };
                        let pick = if next().is_multiple_of(rare) {
                            next()
                        } else if case % 2 == 0 {
                            // Runs of one owner along sample rows.
                            (g / 7) as u64
                        } else {
                            // One owner a pixel (whole pixels repeat it).
                            ((g % wn) / n + (g / wn / n) * 3) as u64
                        };
                        owners[(pick % owners.len() as u64) as usize]
                    })
                    .collect();
                let mut want = Vec::new();
                for ly in 0..height {
                    for lx in 0..width {
                        let first = want.len();
                        let mut owned = 0;
                        for j in 0..n {
                            for i in 0..n {
                                let o = zs[(ly * n + j) * wn + lx * n + i];
                                if o == u32::MAX {
                                    continue;
                                }
                                owned += 1;
                                let bit = 1u64 << (j * n + i);
                                match want[first..]
                                    .iter_mut()
                                    .find(|e: &&mut (u32, u32, u64)| e.1 == o)
                                {
                                    Some(e) => e.2 |= bit,
                                    None => want.push(((ly * width + lx) as u32, o, bit)),
                                }
                            }
                        }
                        let entries = want.len() - first;
                        mixed += usize::from(entries > 1);
                        uniform += usize::from(entries == 1 && owned == n * n);
                        empty += usize::from(owned == 0);
                    }
                }
                let grid = Grid {
                    zs: &zs,
                    width,
                    height,
                    wn,
                };
                let mut got = Vec::new();
                grid.group_n::<false>(n as u32, &mut got);
                assert_eq!(got, want, "n = {n}");
                #[cfg(target_arch = "x86_64")]
                if soltex_noise::lanes::Isa::avx2() {
                    got.clear();
                    grid.group_n::<true>(n as u32, &mut got);
                    assert_eq!(got, want, "n = {n}, avx2");
                }
            }
            assert!(n == 1 || mixed > 0, "n = {n}: no pixel with two owners");
            assert!(
                uniform > 0 && empty > 0,
                "n = {n}: {uniform} uniform, {empty} empty"
            );
        }
    }
}
