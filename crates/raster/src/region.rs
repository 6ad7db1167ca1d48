//! Pixel regions of a frame: the [`Region`] type (a half-open rectangle of the full frame),
//! its validation and the tile arithmetic of issue #13's work units. Knows nothing about
//! rendering; `render` only clips its raster loop to a region (see the crate doc).
//!
//! A pixel is a pure function of (scene, absolute x, y, settings): rendering a region gives,
//! bit for bit, the pixels that the whole frame has there. So a frame can be cut into any
//! regions, rendered in any order by any process, and assembled with [`crate::Frame::paste`].

use std::fmt;

/// A half-open rectangle of pixels `[x0, x1) × [y0, y1)` of the full frame, in raster
/// coordinates (x to the right from the left column, y down from the top row).
///
/// Written `X0,Y0,X1,Y1` (see the [`FromStr`](std::str::FromStr) impl and
/// [`Display`](fmt::Display)). A region given to [`crate::render`] must be non-empty and lie
/// inside the frame ([`Region::check`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Region {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

/// Why a region or a tile cannot be made.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RegionError {
    /// `x1 ≤ x0` or `y1 ≤ y0`.
    Empty(Region),
    /// The region reaches past the frame's right or bottom edge.
    Outside {
        region: Region,
        width: u32,
        height: u32,
    },
    /// A tile grid with no column or row, or more columns than the frame has pixel columns
    /// (or more rows than rows), which would make empty tiles.
    Grid {
        cols: u32,
        rows: u32,
        width: u32,
        height: u32,
    },
    /// A tile number outside `1..=cols·rows`.
    TileNumber { k: u32, count: u64 },
    /// Text that is not `X0,Y0,X1,Y1` with four unsigned integers.
    Syntax(String),
}

impl fmt::Display for RegionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RegionError::Empty(r) => {
                write!(f, "the region {r} is empty (it needs X0 < X1 and Y0 < Y1)")
            }
            RegionError::Outside {
                region,
                width,
                height,
            } => write!(
                f,
                "the region {region} is outside the {width}×{height} image (it needs X1 ≤ {width} and Y1 ≤ {height})"
            ),
            RegionError::Grid {
                cols,
                rows,
                width,
                height,
            } => write!(
                f,
                "a {cols}×{rows} tile grid does not fit the {width}×{height} image (it needs 1 ≤ columns ≤ {width} and 1 ≤ rows ≤ {height})"
            ),
            RegionError::TileNumber { k, count } => {
                write!(
                    f,
                    "tile {k} does not exist: tiles are numbered 1 to {count}"
                )
            }
            RegionError::Syntax(s) => write!(
                f,
                "'{s}' is not a region: expected X0,Y0,X1,Y1 (four unsigned integers)"
            ),
        }
    }
}

impl std::error::Error for RegionError {}

impl fmt::Display for Region {
    /// `X0,Y0,X1,Y1`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }
}

impl std::str::FromStr for Region {
    type Err = RegionError;

    /// Parses `X0,Y0,X1,Y1` (spaces around the numbers allowed). Does not check that the
    /// region is non-empty or inside a frame: see [`Region::check`].
    fn from_str(s: &str) -> Result<Region, RegionError> {
        let bad = || RegionError::Syntax(s.to_string());
        let mut v = [0u32; 4];
        let mut parts = s.split(',');
        for slot in &mut v {
            *slot = parts
                .next()
                .and_then(|p| p.trim().parse().ok())
                .ok_or_else(bad)?;
        }
        if parts.next().is_some() {
            return Err(bad());
        }
        Ok(Region {
            x0: v[0],
            y0: v[1],
            x1: v[2],
            y1: v[3],
        })
    }
}

/// `⌊k·n/d⌋` without overflow (k ≤ d, so the result is at most n).
fn split(n: u32, k: u32, d: u32) -> u32 {
    (u64::from(k) * u64::from(n) / u64::from(d)) as u32
}

impl Region {
    /// The region `[x0, x1) × [y0, y1)`, unchecked.
    pub const fn new(x0: u32, y0: u32, x1: u32, y1: u32) -> Region {
        Region { x0, y0, x1, y1 }
    }

    /// The whole `width × height` frame.
    pub const fn full(width: u32, height: u32) -> Region {
        Region {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// Columns (0 when empty).
    pub const fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Rows (0 when empty).
    pub const fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Pixels (0 when empty).
    pub const fn pixels(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }

    /// Whether the region has no pixel.
    pub const fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }

    /// Whether pixel (x, y) of the full frame is in the region.
    pub const fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }

    /// The region itself when it is non-empty and inside a `width × height` frame.
    pub fn check(self, width: u32, height: u32) -> Result<Region, RegionError> {
        if self.is_empty() {
            return Err(RegionError::Empty(self));
        }
        if self.x1 > width || self.y1 > height {
            return Err(RegionError::Outside {
                region: self,
                width,
                height,
            });
        }
        Ok(self)
    }

    /// Tile `k` (1-based, row-major: `k = r·cols + c + 1` for column c and row r, both from
    /// 0) of a `cols × rows` grid over a `width × height` frame. Tile (c, r) covers columns
    /// `[⌊c·W/cols⌋, ⌊(c+1)·W/cols⌋)` and rows `[⌊r·H/rows⌋, ⌊(r+1)·H/rows⌋)`; so
    /// `Region::tile(w, h, 1, n, k)` is the k-th of n horizontal bands, tiles are never
    /// empty (columns ≤ W, rows ≤ H is required), do not overlap, and cover the frame.
    pub fn tile(
        width: u32,
        height: u32,
        cols: u32,
        rows: u32,
        k: u32,
    ) -> Result<Region, RegionError> {
        if cols == 0 || rows == 0 || cols > width || rows > height {
            return Err(RegionError::Grid {
                cols,
                rows,
                width,
                height,
            });
        }
        let count = u64::from(cols) * u64::from(rows);
        if k == 0 || u64::from(k) > count {
            return Err(RegionError::TileNumber { k, count });
        }
        let (c, r) = ((k - 1) % cols, (k - 1) / cols);
        Ok(Region {
            x0: split(width, c, cols),
            y0: split(height, r, rows),
            x1: split(width, c + 1, cols),
            y1: split(height, r + 1, rows),
        })
    }

    /// Every tile of a `cols × rows` grid, in order (tile 1 first); a grid of more than
    /// `u32::MAX` tiles is a [`RegionError::Grid`].
    pub fn tiles(
        width: u32,
        height: u32,
        cols: u32,
        rows: u32,
    ) -> Result<Vec<Region>, RegionError> {
        // Validates the grid once (tile 1 always exists for a valid grid).
        Region::tile(width, height, cols, rows, 1)?;
        let count = cols.checked_mul(rows).ok_or(RegionError::Grid {
            cols,
            rows,
            width,
            height,
        })?;
        (1..=count)
            .map(|k| Region::tile(width, height, cols, rows, k))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_partition_the_frame() {
        for (w, h) in [(97u32, 61u32), (1, 1), (16, 3), (1000, 7)] {
            for (cols, rows) in [(1, 1), (3, 2), (5, 7), (1, 16), (16, 1), (w, h)] {
                if cols > w || rows > h {
                    continue;
                }
                let tiles = Region::tiles(w, h, cols, rows).unwrap();
                assert_eq!(tiles.len() as u32, cols * rows);
                let mut seen = vec![0u8; (w * h) as usize];
                for t in &tiles {
                    assert_eq!(t.check(w, h), Ok(*t), "{t}");
                    for y in t.y0..t.y1 {
                        for x in t.x0..t.x1 {
                            seen[(y * w + x) as usize] += 1;
                        }
                    }
                }
                assert!(seen.iter().all(|&s| s == 1), "{w}×{h} in {cols}×{rows}");
            }
        }
    }

    #[test]
    fn tile_formula_and_order() {
        // 97 columns in 3: [0, 32), [32, 64), [64, 97); 61 rows in 2: [0, 30), [30, 61).
        assert_eq!(Region::tile(97, 61, 3, 2, 1), Ok(Region::new(0, 0, 32, 30)));
        assert_eq!(
            Region::tile(97, 61, 3, 2, 2),
            Ok(Region::new(32, 0, 64, 30))
        );
        assert_eq!(
            Region::tile(97, 61, 3, 2, 4),
            Ok(Region::new(0, 30, 32, 61))
        );
        assert_eq!(
            Region::tile(97, 61, 3, 2, 6),
            Ok(Region::new(64, 30, 97, 61))
        );
        // Band k of n: rows [⌊(k−1)H/n⌋, ⌊kH/n⌋).
        assert_eq!(
            Region::tile(97, 61, 1, 7, 3),
            Ok(Region::new(0, 17, 97, 26))
        );
        // No overflow at the largest sizes.
        let t = Region::tile(u32::MAX, u32::MAX, 3, 3, 9).unwrap();
        assert_eq!((t.x1, t.y1), (u32::MAX, u32::MAX));
    }

    #[test]
    fn bad_grids_regions_and_text_are_errors() {
        assert!(matches!(
            Region::tile(10, 10, 0, 1, 1),
            Err(RegionError::Grid { .. })
        ));
        assert!(matches!(
            Region::tile(10, 10, 11, 1, 1),
            Err(RegionError::Grid { .. })
        ));
        assert_eq!(
            Region::tile(10, 10, 2, 2, 5),
            Err(RegionError::TileNumber { k: 5, count: 4 })
        );
        assert!(matches!(
            Region::tile(10, 10, 2, 2, 0),
            Err(RegionError::TileNumber { .. })
        ));
        let e = Region::new(3, 0, 3, 5).check(10, 10).unwrap_err();
        assert_eq!(
            e.to_string(),
            "the region 3,0,3,5 is empty (it needs X0 < X1 and Y0 < Y1)"
        );
        let e = Region::new(0, 0, 11, 5).check(10, 10).unwrap_err();
        assert_eq!(
            e.to_string(),
            "the region 0,0,11,5 is outside the 10×10 image (it needs X1 ≤ 10 and Y1 ≤ 10)"
        );
        assert_eq!("1, 2,3,4".parse(), Ok(Region::new(1, 2, 3, 4)));
        for bad in ["", "1,2,3", "1,2,3,4,5", "1,2,3,-4", "a,b,c,d", "1,2,3,4,"] {
            assert_eq!(
                bad.parse::<Region>(),
                Err(RegionError::Syntax(bad.to_string())),
                "{bad}"
            );
        }
        assert_eq!(Region::new(1, 2, 3, 4).to_string(), "1,2,3,4");
    }
}
