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
/// span ends are rounded by `f64::ceil`/`floor` (`roundsd`, SSE4.1, which the AVX2 copy
/// has), elsewhere by [`ceil_i64`]/[`floor_i64`]: the same integers for every f64.
pub(super) struct Spans<'a, const AVX2: bool> {
    st: &'a Piece,
    n: u32,
    nf: f64,
    inv_n: f64,
    kx0: i64,
    kx1: i64,
    /// The next sample row: row `j` of pixel row `py`, up to pixel row `ye` (exclusive).
    py: u32,
    j: u32,
    ye: u32,
}

impl<'a, const AVX2: bool> Spans<'a, AVX2> {
    /// The spans of pixel rows `rows.0..rows.1` within the pixel columns `cols.0..cols.1`.
    #[inline(always)]
    pub(super) fn clipped(st: &'a Piece, n: u32, cols: (u32, u32), rows: (u32, u32)) -> Self {
        let nf = n as f64;
        Spans {
            st,
            n,
            nf,
            inv_n: 1.0 / nf,
            kx0: cols.0 as i64 * n as i64,
            kx1: cols.1 as i64 * n as i64,
            py: rows.0,
            j: 0,
            ye: rows.1,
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
        let (st, nf) = (self.st, self.nf);
        while self.py < self.ye {
            let (py, j) = (self.py, self.j);
            self.j += 1;
            if self.j == self.n {
                self.j = 0;
                self.py += 1;
            }
            let sy = py as f64 + (j as f64 + 0.5) * self.inv_n;
            if sy < st.ymin || sy > st.ymax {
                continue;
            }
            let (mut xl, mut xr) = (st.xmin, st.xmax);
            let (mut empty, mut on_edge) = (false, false);
            for e in &st.edges {
                let r = e[1] * sy + e[2];
                if e[0] > 0.0 {
                    xl = xl.max(-r / e[0]);
                } else if e[0] < 0.0 {
                    xr = xr.min(-r / e[0]);
                } else if r < 0.0 {
                    empty = true;
                } else if r == 0.0 {
                    on_edge = true; // The row runs along a horizontal edge: test every sample.
                }
            }
            if empty || !(xl <= xr) {
                continue;
            }
            // Candidate sample columns, widened by one on each side. Only the two outermost
            // on each side are tested exactly.
            let (c0, c1) = if AVX2 {
                (
                    (xl * nf - 0.5).ceil() as i64,
                    (xr * nf - 0.5).floor() as i64,
                )
            } else {
                (ceil_i64(xl * nf - 0.5), floor_i64(xr * nf - 0.5))
            };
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
