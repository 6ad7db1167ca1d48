//! The sample rows of one piece inside a tile (`band`): for each row, the candidate sample
//! columns and which of them need an edge test. Knows nothing about depth, owners or
//! grouping.

use crate::region::Region;
use crate::setup::Piece;
use crate::view::View;

/// One row of samples of a triangle inside a band: sample row `j` of pixel row `py` at
/// height `sy`, candidate sample columns `k0..=k1` (absolute, in sample units). Columns
/// `k ≤ c0` and `k ≥ c1` (all of them when `on_edge`) must be tested against the edges; the
/// others lie a whole sample step inside the span, where every edge function is positive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Span {
    pub py: u32,
    pub j: u32,
    pub sy: f64,
    pub k0: i64,
    pub k1: i64,
    pub c0: i64,
    pub c1: i64,
    pub on_edge: bool,
}

/// Every sample row of a piece that meets the band's rectangle `rect` and the viewport, as
/// [`Span`]s, top to bottom. The span of a sample row is found from the edge equations at
/// the row's absolute y and then clipped to the rectangle's columns, so which samples are
/// inside never depends on the rectangle. (An iterator, not a callback: a closure would be a
/// function of its own, compiled without the AVX2 of `rasterise_tile_avx2`.) `AVX2`: the
/// span ends are rounded as [`end_columns`] says.
pub(super) struct Spans<'a, const AVX2: bool> {
    st: &'a Piece,
    nf: f64,
    kx0: i64,
    kx1: i64,
    rows: SampleRows,
}

/// The sample rows of pixel rows `rows.0..rows.1` that a piece spans (`ymin ≤ sy ≤ ymax`),
/// top to bottom: the one walk of [`Spans`] and `band::runs`, so both visit the same rows.
pub(super) struct SampleRows {
    n: u32,
    inv_n: f64,
    /// The next sample row: row `j` of pixel row `py`, up to pixel row `ye` (exclusive).
    py: u32,
    j: u32,
    ye: u32,
}

impl SampleRows {
    #[inline(always)]
    pub(super) fn new(n: u32, rows: (u32, u32)) -> Self {
        SampleRows {
            n,
            inv_n: 1.0 / n as f64,
            py: rows.0,
            j: 0,
            ye: rows.1,
        }
    }

    /// The next sample row of `st`: pixel row `py`, its sample row `j`, at height
    /// `sy = py + (j + ½)·(1/n)`.
    #[inline(always)]
    pub(super) fn next(&mut self, st: &Piece) -> Option<(u32, u32, f64)> {
        while self.py < self.ye {
            let (py, j) = (self.py, self.j);
            self.j += 1;
            if self.j == self.n {
                self.j = 0;
                self.py += 1;
            }
            let sy = py as f64 + (j as f64 + 0.5) * self.inv_n;
            if sy < st.ymin {
                continue;
            }
            if sy > st.ymax {
                // `sy` never decreases along the walk (`py + t` rounds monotonically, and
                // `t = (j + ½)·(1/n)` rounds below 1), so no later row passes either: the
                // filter `ymin ≤ sy ≤ ymax` keeps one stretch of rows, and the walk ends
                // at its end instead of visiting the rest of the clip's rows.
                self.py = self.ye;
                return None;
            }
            return Some((py, j, sy));
        }
        None
    }
}

/// A sample row's span from the edge equations: the x range `xl..xr` that the left-bounding
/// edges (A > 0) and the right-bounding ones (A < 0) leave of the box, and for a horizontal
/// edge (A = 0) whether the row lies outside it (`empty`) or on it (`on_edge`).
#[derive(Clone, Copy)]
pub(super) struct Ends {
    pub xl: f64,
    pub xr: f64,
    pub empty: bool,
    pub on_edge: bool,
}

/// The span of `st`'s sample row at `sy` (see [`Ends`]): [`Spans`]'s and the first guess of
/// `band::runs`, the same arithmetic.
#[inline(always)]
pub(super) fn span_ends(st: &Piece, sy: f64) -> Ends {
    let mut ends = Ends {
        xl: st.xmin,
        xr: st.xmax,
        empty: false,
        on_edge: false,
    };
    for e in &st.edges {
        let r = e[1] * sy + e[2];
        if e[0] > 0.0 {
            ends.xl = ends.xl.max(-r / e[0]);
        } else if e[0] < 0.0 {
            ends.xr = ends.xr.min(-r / e[0]);
        } else if r < 0.0 {
            ends.empty = true;
        } else if r == 0.0 {
            ends.on_edge = true; // The row runs along a horizontal edge: test every sample.
        }
    }
    ends
}

/// The sample columns `(⌈xl·n − ½⌉, ⌊xr·n − ½⌋)` of a span's ends: the first and last whose
/// centre lies in `xl..=xr` (`nf` = n). `AVX2`: by `f64::ceil`/`floor` (`roundsd`, SSE4.1,
/// which the AVX2 copy has), elsewhere by [`ceil_i64`]/[`floor_i64`]: the same integers.
#[inline(always)]
pub(super) fn end_columns<const AVX2: bool>(xl: f64, xr: f64, nf: f64) -> (i64, i64) {
    if AVX2 {
        (
            (xl * nf - 0.5).ceil() as i64,
            (xr * nf - 0.5).floor() as i64,
        )
    } else {
        (ceil_i64(xl * nf - 0.5), floor_i64(xr * nf - 0.5))
    }
}

impl<'a, const AVX2: bool> Spans<'a, AVX2> {
    /// The spans of pixel rows `rows.0..rows.1` within the pixel columns `cols.0..cols.1`.
    #[inline(always)]
    pub(super) fn clipped(st: &'a Piece, n: u32, cols: (u32, u32), rows: (u32, u32)) -> Self {
        Spans {
            st,
            nf: n as f64,
            kx0: cols.0 as i64 * n as i64,
            kx1: cols.1 as i64 * n as i64,
            rows: SampleRows::new(n, rows),
        }
    }
}

/// The pixel columns `cols.0..cols.1` and rows `rows.0..rows.1` of the tile `rect` (and the
/// viewport) whose samples a piece may cover: its rows from ⌊ymin⌋ to ⌈ymax⌉, all the tile's
/// columns. Shared by [`Spans`] and `band::runs`, so both visit the same sample rows.
#[inline(always)]
pub(super) fn clip(st: &Piece, view: &View, rect: Region) -> ((u32, u32), (u32, u32)) {
    let vp = Region::new(view.vp_x0, view.vp_y0, view.vp_x1, view.vp_y1);
    clip_in(st, vp, rect)
}

/// [`clip`] with the viewport `vp`.
#[inline(always)]
pub(super) fn clip_in(st: &Piece, vp: Region, rect: Region) -> ((u32, u32), (u32, u32)) {
    let ys = (st.ymin.floor().max(0.0) as u32).max(rect.y0).max(vp.y0);
    let ye = ((st.ymax.ceil().max(0.0) as u32).saturating_add(1))
        .min(rect.y1)
        .min(vp.y1);
    let cols = (vp.x0.max(rect.x0), vp.x1.min(rect.x1));
    (cols, (ys, ye))
}

impl<const AVX2: bool> Iterator for Spans<'_, AVX2> {
    type Item = Span;

    #[inline(always)]
    fn next(&mut self) -> Option<Span> {
        let st = self.st;
        while let Some((py, j, sy)) = self.rows.next(st) {
            let Ends {
                xl,
                xr,
                empty,
                on_edge,
            } = span_ends(st, sy);
            if empty || !(xl <= xr) {
                continue;
            }
            // Candidate sample columns, widened by one on each side. Only the two outermost
            // on each side are tested exactly.
            let (c0, c1) = end_columns::<AVX2>(xl, xr, self.nf);
            let k0 = c0.saturating_sub(1).max(self.kx0);
            let k1 = c1.saturating_add(1).min(self.kx1 - 1);
            if k0 > k1 {
                continue;
            }
            return Some(Span {
                py,
                j,
                sy,
                k0,
                k1,
                c0,
                c1,
                on_edge,
            });
        }
        None
    }
}

/// ⌈x⌉ and ⌊x⌋ as saturating integers, inline (the baseline x86-64 target has no rounding
/// instruction, so `f64::ceil` is a library call in the hot loop).
#[inline(always)]
pub(super) fn ceil_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) < x {
        i.saturating_add(1)
    } else {
        i
    }
}

#[inline(always)]
pub(super) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x {
        i.saturating_sub(1)
    } else {
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `SampleRows` ends its walk at the first row below the piece, yet gives exactly the
    /// rows of the clip that the filter `!(sy < ymin) && !(sy > ymax)` keeps, in order: on
    /// boxes whose top and bottom lie on, next to and between sample rows, NaN ends, n = 1..8.
    #[test]
    fn sample_rows_are_the_filtered_rows() {
        let mut next = crate::tests::xorshift(0x2545_f491_4f6c_dd1du64);
        let mut kept = 0;
        for case in 0..20_000u64 {
            let n = 1 + (case % 8) as u32;
            let mut y = || {
                let k = (next() % 200) as f64 / 8.0 - 3.0;
                match next() % 6 {
                    0 => k,
                    1 => (k * n as f64 + 0.5).floor() / n as f64 + 0.5 / n as f64,
                    2 => k + 1e-12,
                    3 => k - 1e-15,
                    4 if case % 97 == 0 => f64::NAN,
                    _ => k + (next() % 1000) as f64 / 1000.0,
                }
            };
            let (a, b) = (y(), y());
            let st = Piece {
                surf: 0,
                edges: [[0.0; 3]; 3],
                xmin: 0.0,
                xmax: 1.0,
                ymin: a.min(b),
                ymax: if a.is_nan() || b.is_nan() {
                    b
                } else {
                    a.max(b)
                },
                plane: [0.0; 3],
            };
            let rows = ((next() % 4) as u32, 4 + (next() % 20) as u32);
            let inv_n = 1.0 / n as f64;
            let want: Vec<(u32, u32, u64)> = (rows.0..rows.1)
                .flat_map(|py| (0..n).map(move |j| (py, j)))
                .filter_map(|(py, j)| {
                    let sy = py as f64 + (j as f64 + 0.5) * inv_n;
                    (!(sy < st.ymin) && !(sy > st.ymax)).then_some((py, j, sy.to_bits()))
                })
                .collect();
            let mut walk = SampleRows::new(n, rows);
            let got: Vec<(u32, u32, u64)> = std::iter::from_fn(|| walk.next(&st))
                .map(|(py, j, sy)| (py, j, sy.to_bits()))
                .collect();
            assert_eq!(got, want, "case {case}: {st:?}, n = {n}, {rows:?}");
            kept += want.len();
        }
        assert!(kept > 100_000, "{kept}");
    }

    /// `ceil_i64`/`floor_i64` are the rounding and saturating conversion of the AVX2 copy's
    /// `ceil()`/`floor() as i64`, at ties, signed zeros, the ends of i64 and of f64's
    /// integers, infinities and NaN.
    #[test]
    fn integer_rounding() {
        let big = [
            4503599627370495.5,
            4503599627370496.0,
            9223372036854775807.0,
            -9223372036854775808.0,
            1.8446744073709552e19,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            0.5,
            -0.5,
            -0.49999999999999994,
        ];
        for x in big.into_iter().chain([
            -2.5,
            -2.0,
            -1.2,
            -0.0,
            0.0,
            0.3,
            1.0,
            1.7,
            1e30,
            -1e30,
            f64::NAN,
        ]) {
            assert_eq!(ceil_i64(x), x.ceil() as i64, "{x}");
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }
}
