//! Exact runs of covered samples (`band`): for each sample row of a piece, the first and last
//! sample column that passes every edge test, found by a short monotone search from the
//! previous row's ends — no division, no rounding of span ends, no outer-sample tests. Knows
//! nothing about depth, owners or grouping.
//!
//! **Why a run is exact.** Along one sample row the computed edge value
//! `(A·sx + B·sy) + C` is a monotone function of `sx` (each rounding is monotone and `B·sy`,
//! `C` are fixed), non-decreasing for a left-bounding edge (A > 0), non-increasing for a
//! right-bounding one (A < 0), constant for A = 0. So the samples a left edge keeps
//! ([`inside`]: `v ≥ 0`, its tie flag is set) are a suffix of the row, those a right edge keeps
//! (`v > 0`) a prefix, and a horizontal edge keeps all or none: the covered samples are one
//! run `[L, R]`, and a search that steps from any guess until the test flips finds `L` and
//! `R` exactly. The guess (the previous row's ends, stepped by their last change) only decides
//! how many tests the search takes.
//!
//! **Why a run is the span path's coverage** (`band::spans`, `depth_span`, `for_samples`):
//! there a sample is drawn iff it is a candidate of its row's span and it lies in the span's
//! interior (`c0 < k < c1`, untested) or passes the edges tested. For the pieces [`Runs::clipped`]
//! accepts the two agree, by a rounding bound: with |x|, |y| ≤ X, Y (≤ 2²⁰), an edge's value
//! and a span end are computed within ε = 17·2⁻⁵³·(|A|·X + |B|·Y + |C|) of the exact ones (in
//! the value's units; ε/|A| in x), and `Runs::clipped` asks for each non-horizontal edge
//! `|A|/n > 2⁻⁴⁶·(|A|·X + |B|·Y + |C|)`, a margin of more than 7ε between a sample a whole
//! step (1/n) inside (or outside) an edge and the edge. So (1) every interior sample passes
//! every edge test, (2) a sample left of `c0 − 1` (right of `c1 + 1`) fails the edge that set
//! the span end, and the column range [`Runs`] searches is the union of all candidate ranges
//! (`⌈xmin·n − ½⌉ − 1 ..= ⌊xmax·n − ½⌋ + 1`, the same arithmetic as a span's with the box
//! for the edges); (3) the span path drops a row whose ends cross (`xl > xr`) — a sample can
//! pass both edges there only if the row's true width is below 2ε/|A|, i.e. the row lies
//! within `2ε/|A|·H²/(2·area)` of the piece's top or bottom vertex, and `Runs::clipped` asks the
//! first and last sample rows to be 64 times as far (a vertex on or next to a sample row
//! takes the span path). A row with a horizontal edge is the same in both: `A·sx` is ±0 so
//! the value is the span path's `B·sy + C` bit for bit. Pieces outside these bounds (huge or
//! non-finite coordinates, near-horizontal edges of tiny |A|, a vertex on a sample row) take
//! the span path. Checked on random pieces by `runs_are_the_span_coverage` (band's tests).

use super::spans::{Ends, SampleRows, ceil_i64, end_columns, floor_i64, span_ends};
use crate::setup::{Piece, inside};
use wide::f64x4;

/// One row's covered samples: sample row `j` of pixel row `py` at height `sy`, columns
/// `k0..=k1` (absolute, in sample units), every one of them inside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Run {
    pub py: u32,
    pub j: u32,
    pub sy: f64,
    pub k0: i64,
    pub k1: i64,
}

/// The runs of a piece in a tile, top to bottom (the sample rows of [`super::spans::Spans`]).
/// `AVX2`: the edge tests in one AVX2 register (the copy of `rasterise_tile` for machines
/// with it), elsewhere in `wide`'s f64×4 (two SSE2 registers on the x86-64 baseline): the
/// same operations lane by lane, so the same runs.
pub(super) struct Runs<'a, const AVX2: bool> {
    st: &'a Piece,
    nf: f64,
    inv_n: f64,
    /// The left-bounding edges (A > 0) as lanes `[A₀, A₀, A₁, A₁]` (and B, C), tested at two
    /// columns `[k − 1, k, k − 1, k]` at once; the right-bounding ones (A < 0) likewise at
    /// `[k, k + 1, k, k + 1]`. A side with one edge repeats the pass-everything edge
    /// `(0, 0, 1)` (its value is 1 at every sample).
    left: [[f64; 4]; 3],
    right: [[f64; 4]; 3],
    /// The horizontal edge (A = ±0), if any: at most one, as the area is not zero.
    flat: Option<[f64; 3]>,
    /// The columns searched (see the module's (2)), clipped to the tile.
    ka: i64,
    kb: i64,
    rows: SampleRows,
    /// The last row's run and its change from the row before (`None` after an empty row).
    last: Option<(i64, i64)>,
    step: (i64, i64),
}

/// 2⁻⁴⁶: the margin factor of [`Runs::clipped`] (see the module).
const TOL: f64 = 1.0 / 70_368_744_177_664.0;
/// The sample rows a piece spans at least to take the runs (callgrind, see benches/llvmpipe.md
/// "Session 9, rasteriser").
const MIN_ROWS: f64 = 4.0;
/// The coordinates the bound holds for.
const LIMIT: f64 = 1_048_576.0;

impl<'a, const AVX2: bool> Runs<'a, AVX2> {
    /// The runs of `st` within the pixel columns `cols.0..cols.1` and rows `rows.0..rows.1`
    /// (see [`super::spans::clip`]), or `None` when the piece is outside the bounds under
    /// which they are the span path's coverage (see the module).
    #[inline(always)]
    pub(super) fn clipped(
        st: &'a Piece,
        n: u32,
        cols: (u32, u32),
        rows: (u32, u32),
    ) -> Option<Self> {
        let (nf, inv_n) = (n as f64, 1.0 / n as f64);
        // A piece of few sample rows is cheaper by spans (these checks and a first guess cost
        // about two spans): the 1M-triangle sphere's smallest pieces, not the orange's.
        if !((st.ymax - st.ymin) * nf >= MIN_ROWS) {
            return None;
        }
        // Bounds of |sx|, |sy| over the samples searched (a column range a sample and a half
        // beyond the box; the rows within it).
        let x = st.xmin.abs().max(st.xmax.abs()) + 2.0;
        let y = st.ymin.abs().max(st.ymax.abs()) + 2.0;
        if !(x <= LIMIT && y <= LIMIT) {
            return None;
        }
        const PASS: [f64; 3] = [0.0, 0.0, 1.0];
        let (mut left, mut right) = ([PASS; 2], [PASS; 2]);
        let (mut nl, mut nr) = (0, 0);
        let mut flat = None;
        // The largest x-error bound of a span end over the edges, in units of TOL.
        let mut spread = 0.0f64;
        for e in &st.edges {
            if !e.iter().all(|c| c.is_finite()) {
                return None;
            }
            if e[0] > 0.0 && nl < 2 {
                left[nl] = *e;
                nl += 1;
            } else if e[0] < 0.0 && nr < 2 {
                right[nr] = *e;
                nr += 1;
            } else if e[0] == 0.0 && flat.is_none() {
                flat = Some(*e);
                continue;
            } else {
                return None;
            }
            let a = e[0].abs();
            let s = a * x + e[1].abs() * y + e[2].abs();
            if !(a * inv_n > TOL * s) {
                return None;
            }
            spread = spread.max(s / a);
        }
        // (3): the first and last sample rows keep away from the top and bottom vertices.
        let (e0, e1) = (&st.edges[0], &st.edges[1]);
        let area2 = (e0[0] * e1[1] - e1[0] * e0[1]).abs();
        let h = st.ymax - st.ymin;
        let top = (ceil_i64(st.ymin * nf - 0.5) as f64 + 0.5) * inv_n - st.ymin;
        let bottom = st.ymax - (floor_i64(st.ymax * nf - 0.5) as f64 + 0.5) * inv_n;
        if !(top.min(bottom) * area2 > 64.0 * TOL * spread * h * h) {
            return None;
        }
        let kx0 = cols.0 as i64 * n as i64;
        let kx1 = cols.1 as i64 * n as i64;
        let ka = ceil_i64(st.xmin * nf - 0.5).saturating_sub(1).max(kx0);
        let kb = floor_i64(st.xmax * nf - 0.5).saturating_add(1).min(kx1 - 1);
        // No column in the tile: no row (the spans have none either).
        let ye = if ka <= kb { rows.1 } else { rows.0 };
        let lanes = |e: &[[f64; 3]; 2]| -> [[f64; 4]; 3] {
            std::array::from_fn(|c| [e[0][c], e[0][c], e[1][c], e[1][c]])
        };
        Some(Runs {
            st,
            nf,
            inv_n,
            left: lanes(&left),
            right: lanes(&right),
            flat,
            ka,
            kb,
            rows: SampleRows::new(n, (rows.0, ye)),
            last: None,
            step: (0, 0),
        })
    }

    /// The run of the row at `sy`: `(L, R)`, empty when `L > R`.
    #[inline(always)]
    fn run(&self, sy: f64) -> (i64, i64) {
        if let Some(e) = &self.flat {
            // A = ±0: the value is B·sy + C at every sample (see the module).
            if !inside(e, (self.ka as f64 + 0.5) * self.inv_n, sy) {
                return (1, 0);
            }
        }
        let guess = match self.last {
            Some((l, r)) => (l + self.step.0, r + self.step.1),
            None => self.guess(sy),
        };
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            debug_assert!(soltex_noise::lanes::Isa::avx2());
            // Safety: `AVX2` is set only by `rasterise_tile_avx2` (and the tests), which run
            // only where the CPU has AVX2.
            return unsafe { self.search_avx2(sy, guess) };
        }
        self.search_wide(sy, guess)
    }

    /// [`search`] with the edge tests in `wide`'s f64×4. Each lane is `inside`'s sum
    /// `(A·sx + B·sy) + C` at `sx = (k + ½)·(1/n)`, bit for bit (`k + ½ ± 1` is exact); left
    /// edges keep `v ≥ 0` (their tie flag is set: A > 0), right ones `v > 0`.
    #[inline(always)]
    fn search_wide(&self, sy: f64, guess: (i64, i64)) -> (i64, i64) {
        let (inv, syv) = (f64x4::splat(self.inv_n), f64x4::splat(sy));
        let [la, lb, lc] = self.left.map(f64x4::new);
        let [ra, rb, rc] = self.right.map(f64x4::new);
        let (lt, rt) = (lb * syv, rb * syv);
        let left_at = |l: i64| {
            let kh = f64x4::splat(l as f64 + 0.5) + f64x4::new(LEFT_COLS);
            (la * (kh * inv) + lt + lc)
                .simd_ge(f64x4::ZERO)
                .to_bitmask()
        };
        let right_at = |r: i64| {
            let kh = f64x4::splat(r as f64 + 0.5) + f64x4::new(RIGHT_COLS);
            (ra * (kh * inv) + rt + rc)
                .simd_gt(f64x4::ZERO)
                .to_bitmask()
        };
        search((self.ka, self.kb), guess, left_at, right_at)
    }

    /// [`Runs::search_wide`] in one AVX2 register a test: the same products and sums in the
    /// same order (this copy enables no FMA), the ordered `≥` / `>` compares (no lane is NaN:
    /// the edges are finite), `vmovmskpd` giving lane i as bit i as `to_bitmask` does.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn search_avx2(&self, sy: f64, guess: (i64, i64)) -> (i64, i64) {
        use std::arch::x86_64::*;
        // Safety: each load reads the four f64 of one array of `self`, unaligned.
        let load = |v: &[f64; 4]| unsafe { _mm256_loadu_pd(v.as_ptr()) };
        let (inv, syv) = (_mm256_set1_pd(self.inv_n), _mm256_set1_pd(sy));
        let [la, lb, lc] = [0, 1, 2].map(|c| load(&self.left[c]));
        let [ra, rb, rc] = [0, 1, 2].map(|c| load(&self.right[c]));
        let (lt, rt) = (_mm256_mul_pd(lb, syv), _mm256_mul_pd(rb, syv));
        let (lcols, rcols) = (load(&LEFT_COLS), load(&RIGHT_COLS));
        let value = |a, t, c, k: i64, cols| {
            let kh = _mm256_add_pd(_mm256_set1_pd(k as f64 + 0.5), cols);
            _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(a, _mm256_mul_pd(kh, inv)), t),
                c,
            )
        };
        let zero = _mm256_setzero_pd();
        let left_at = |l: i64| {
            let v = value(la, lt, lc, l, lcols);
            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(v, zero)) as u32
        };
        let right_at = |r: i64| {
            let v = value(ra, rt, rc, r, rcols);
            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(v, zero)) as u32
        };
        search((self.ka, self.kb), guess, left_at, right_at)
    }

    /// A first guess of a row's run (its cost only): the span's end columns. Inline (not a
    /// cold call: the call's spills cost a third of it on the 1M-triangle sphere, whose
    /// pieces have few rows) and in this copy's rounding.
    #[inline(always)]
    fn guess(&self, sy: f64) -> (i64, i64) {
        let Ends { xl, xr, .. } = span_ends(self.st, sy);
        end_columns::<AVX2>(xl, xr, self.nf)
    }
}

/// The column offsets of the left edges' lanes (see [`Runs`]'s `left`) and the right ones'.
const LEFT_COLS: [f64; 4] = [-1.0, 0.0, -1.0, 0.0];
const RIGHT_COLS: [f64; 4] = [0.0, 1.0, 0.0, 1.0];

/// The run `(L, R)` of a row within the columns `ka..=kb`, searched from `guess`:
/// `left_at(l)` has bits 0, 2 set where the left edges keep column `l − 1` and bits 1, 3
/// where they keep `l` (both edges: `0b0101`, `0b1010`); `right_at(r)` bits 0, 2 for column
/// `r`, bits 1, 3 for `r + 1`. Empty when `L > R`.
#[inline(always)]
fn search(
    (ka, kb): (i64, i64),
    (gl, gr): (i64, i64),
    left_at: impl Fn(i64) -> u32,
    right_at: impl Fn(i64) -> u32,
) -> (i64, i64) {
    // Each search moves one way (the tests are monotone): at most `kb − ka + 1` steps.
    // The moves back are counted, so that a wrong lane gives a wrong run, not an endless
    // loop (forth alone ends at the range's end).
    let steps = kb - ka + 1;
    // L: the first column of [ka, kb] that the left edges keep (kb + 1 if none).
    let (mut l, mut back) = (gl.max(ka).min(kb), steps);
    loop {
        let m = left_at(l);
        if m & 0b1010 != 0b1010 {
            l += 1;
            if l > kb {
                return (l, kb);
            }
        } else if m & 0b0101 == 0b0101 && l > ka && back > 0 {
            l -= 1;
            back -= 1;
        } else {
            break;
        }
    }
    // R: the last column of [l, kb] that the right edges keep (l − 1 if none).
    let (mut r, mut forth) = (gr.max(l).min(kb), steps);
    loop {
        let m = right_at(r);
        if m & 0b0101 != 0b0101 {
            r -= 1;
            if r < l {
                return (l, r);
            }
        } else if m & 0b1010 == 0b1010 && r < kb && forth > 0 {
            r += 1;
            forth -= 1;
        } else {
            break;
        }
    }
    (l, r)
}

impl<const AVX2: bool> Iterator for Runs<'_, AVX2> {
    type Item = Run;

    #[inline(always)]
    fn next(&mut self) -> Option<Run> {
        // The sample rows of `Spans::next` (the same walk and filter).
        while let Some((py, j, sy)) = self.rows.next(self.st) {
            let (k0, k1) = self.run(sy);
            if k0 > k1 {
                self.last = None;
                continue;
            }
            self.step = match self.last {
                Some((l, r)) => (k0 - l, k1 - r),
                None => (0, 0),
            };
            self.last = Some((k0, k1));
            return Some(Run { py, j, sy, k0, k1 });
        }
        None
    }
}
