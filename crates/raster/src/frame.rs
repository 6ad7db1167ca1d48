//! The rendered picture: linear RGBA plus the optional per-pixel layers (AOVs), for the whole
//! frame or for one [`Region`] of it. This is the raster stage's output and the image stage's
//! only input. Knows nothing about file formats.

use crate::region::Region;
use glam::Vec3;

/// One extra per-pixel layer (an AOV): `depth` (1 channel: distance along the line of sight),
/// `normal` (3: the shading normal, world space), `position` (3: world point), `texcoord`
/// (3: normalised texture coordinate t, 0 where a figure has no texture space).
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// Layer name as written to EXR (`depth`, `normal`, `position`, `texcoord`).
    pub name: &'static str,
    /// Channel names, e.g. `["Z"]` or `["X", "Y", "Z"]`.
    pub channels: &'static [&'static str],
    /// Interleaved, row-major from the top row: `channels.len()` values per pixel.
    pub data: Vec<f32>,
}

/// A finished frame, or a region of one. `rgba` is linear (SPEC §6), row-major from the
/// top-left pixel *of the region*; alpha is the coverage of figures (0 on the background).
///
/// `width × height` is the size of what the buffers hold (the region's size), so writers
/// that know nothing about regions write it as a picture of its own. `origin` is where its
/// top-left pixel lies in the full `full.0 × full.1` frame: pixel (i, j) of this frame is
/// pixel (origin.0 + i, origin.1 + j) of the full one. A whole frame has origin (0, 0) and
/// `full == (width, height)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    pub layers: Vec<Layer>,
    /// The absolute coordinates of the top-left pixel in the full frame.
    pub origin: (u32, u32),
    /// The size of the full frame.
    pub full: (u32, u32),
}

impl Frame {
    /// A whole frame filled with one colour (alpha 0), no layers.
    pub fn filled(width: u32, height: u32, background: Vec3) -> Frame {
        let px = [background.x, background.y, background.z, 0.0];
        Frame {
            width,
            height,
            rgba: vec![px; width as usize * height as usize],
            layers: Vec::new(),
            origin: (0, 0),
            full: (width, height),
        }
    }

    /// The region of the full frame this frame holds.
    pub fn region(&self) -> Region {
        let (x0, y0) = self.origin;
        Region::new(
            x0,
            y0,
            x0.saturating_add(self.width),
            y0.saturating_add(self.height),
        )
    }

    /// The part of this frame inside `r` (absolute coordinates of the full frame), with every
    /// layer; `None` unless `r` is non-empty and inside [`Frame::region`]. A region rendered
    /// on its own equals, bit for bit, the same region cropped from the whole frame.
    pub fn crop(&self, r: Region) -> Option<Frame> {
        let me = self.region();
        if r.is_empty() || r.x0 < me.x0 || r.y0 < me.y0 || r.x1 > me.x1 || r.y1 > me.y1 {
            return None;
        }
        let (w, ox, oy) = (
            self.width as usize,
            (r.x0 - me.x0) as usize,
            (r.y0 - me.y0) as usize,
        );
        let (rw, rh) = (r.width() as usize, r.height() as usize);
        let rows = |data: &[f32], c: usize| -> Vec<f32> {
            (oy..oy + rh)
                .flat_map(|y| &data[(y * w + ox) * c..(y * w + ox + rw) * c])
                .copied()
                .collect()
        };
        Some(Frame {
            width: r.width(),
            height: r.height(),
            rgba: (oy..oy + rh)
                .flat_map(|y| &self.rgba[y * w + ox..y * w + ox + rw])
                .copied()
                .collect(),
            layers: self
                .layers
                .iter()
                .map(|l| Layer {
                    data: rows(&l.data, l.channels.len()),
                    ..l.clone()
                })
                .collect(),
            origin: (r.x0, r.y0),
            full: self.full,
        })
    }

    /// Copies `part` (a region of the same full frame, with the same layers) into this frame
    /// at its origin. Returns false, and changes nothing, when `part` does not fit: another
    /// full size, a region not inside this frame's, other layers, or buffers shorter than
    /// their sizes say.
    pub fn paste(&mut self, part: &Frame) -> bool {
        let (me, r) = (self.region(), part.region());
        let fits = part.full == self.full
            && r.x0 >= me.x0
            && r.y0 >= me.y0
            && r.x1 <= me.x1
            && r.y1 <= me.y1
            && part.rgba.len() == r.pixels() as usize
            && self.rgba.len() == me.pixels() as usize
            && part.layers.len() == self.layers.len()
            && part.layers.iter().zip(&self.layers).all(|(a, b)| {
                a.name == b.name
                    && a.channels == b.channels
                    && a.data.len() == r.pixels() as usize * a.channels.len()
                    && b.data.len() == me.pixels() as usize * b.channels.len()
            });
        if !fits {
            return false;
        }
        let (w, ox, oy) = (
            self.width as usize,
            (r.x0 - me.x0) as usize,
            (r.y0 - me.y0) as usize,
        );
        let rw = r.width() as usize;
        for (j, row) in part.rgba.chunks_exact(rw.max(1)).enumerate() {
            let at = (oy + j) * w + ox;
            self.rgba[at..at + rw].copy_from_slice(row);
        }
        for (dst, src) in self.layers.iter_mut().zip(&part.layers) {
            let c = src.channels.len();
            for (j, row) in src.data.chunks_exact((rw * c).max(1)).enumerate() {
                let at = ((oy + j) * w + ox) * c;
                dst.data[at..at + rw * c].copy_from_slice(row);
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numbered(w: u32, h: u32) -> Frame {
        let mut f = Frame::filled(w, h, Vec3::ZERO);
        for (i, p) in f.rgba.iter_mut().enumerate() {
            *p = [i as f32, 0.5, 0.25, 1.0];
        }
        f.layers.push(Layer {
            name: "normal",
            channels: &["X", "Y", "Z"],
            data: (0..w * h * 3).map(|v| v as f32).collect(),
        });
        f
    }

    #[test]
    fn crop_then_paste_rebuilds_the_frame() {
        let whole = numbered(9, 7);
        let mut rebuilt = Frame {
            rgba: vec![[0.0; 4]; 63],
            layers: vec![Layer {
                data: vec![0.0; 63 * 3],
                ..whole.layers[0].clone()
            }],
            ..whole.clone()
        };
        for k in 1..=6 {
            let r = Region::tile(9, 7, 3, 2, k).unwrap();
            let part = whole.crop(r).unwrap();
            assert_eq!(part.region(), r);
            assert_eq!(part.full, (9, 7));
            // Pixel (i, j) of the part is pixel origin + (i, j) of the whole.
            assert_eq!(part.rgba[0][0], (r.y0 * 9 + r.x0) as f32);
            assert!(rebuilt.paste(&part));
        }
        assert_eq!(rebuilt, whole);
        // A crop of a crop keeps absolute coordinates.
        let a = whole.crop(Region::new(2, 1, 8, 6)).unwrap();
        let b = a.crop(Region::new(3, 2, 5, 4)).unwrap();
        assert_eq!(b, whole.crop(Region::new(3, 2, 5, 4)).unwrap());
    }

    #[test]
    fn crop_and_paste_refuse_what_does_not_fit() {
        let whole = numbered(9, 7);
        assert!(whole.crop(Region::new(0, 0, 10, 7)).is_none());
        assert!(whole.crop(Region::new(3, 3, 3, 4)).is_none());
        let part = whole.crop(Region::new(1, 1, 4, 4)).unwrap();
        assert!(part.crop(Region::new(0, 1, 2, 2)).is_none());
        let mut small = part.clone();
        assert!(!small.paste(&whole));
        let mut other = numbered(9, 8);
        let before = other.clone();
        assert!(!other.paste(&part));
        assert_eq!(other, before);
        let mut no_layers = Frame::filled(9, 7, Vec3::ZERO);
        assert!(!no_layers.paste(&part));
    }
}
