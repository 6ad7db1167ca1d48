//! The contact sheet's tile scaling: `image::imageops::resize` with `FilterType::Triangle` on
//! 8-bit RGBA, the same floating-point operations in the same order (so the same bytes, tested
//! against the crate at many sizes), on flat buffers instead of per-pixel `get_pixel` and
//! `put_pixel` through generic pixel traits: on a 767×575 frame scaled to 256 wide, the crate's
//! resize was 44 M instructions, this is a few. Knows nothing about frames or the sheet.
//!
//! The crate's algorithm (image 0.25, `imageops/sample.rs`): a vertical pass into an f32 image
//! as wide as the source, then a horizontal pass into the output. In each pass output sample
//! `o` of a line of `src` samples takes the input samples `left..right` around its centre
//! `(o + 0.5)·ratio`, weighted by the triangle kernel `max(0, 1 − |x|)` at
//! `(i − centre + 0.5) / max(ratio, 1)`, the weights divided by their sum; the weighted sum is
//! accumulated from 0 in order of `i` (a multiply, then an add: no fused multiply-add), and the
//! horizontal pass clamps to [0, 255] and rounds half away from zero.

use image::RgbaImage;

/// One output sample's input window: the first input index and the normalised weights.
struct Taps {
    left: usize,
    weights: Vec<f32>,
}

/// The crate's triangle kernel.
fn triangle(x: f32) -> f32 {
    if x.abs() < 1.0 { 1.0 - x.abs() } else { 0.0 }
}

/// The windows of the `dst` output samples of a line of `src` input samples, computed as the
/// crate computes them (`Filter { support: 1.0 }`; `support · sratio` is `sratio` exactly).
fn taps(src: u32, dst: u32) -> Vec<Taps> {
    let ratio = src as f32 / dst as f32;
    let sratio = if ratio < 1.0 { 1.0 } else { ratio };
    let src_support = 1.0 * sratio;
    (0..dst)
        .map(|o| {
            let centre = (o as f32 + 0.5) * ratio;
            let left = ((centre - src_support).floor() as i64).clamp(0, i64::from(src) - 1);
            let right = ((centre + src_support).ceil() as i64).clamp(left + 1, i64::from(src));
            let centre = centre - 0.5;
            let mut sum = 0.0;
            let mut weights: Vec<f32> = (left..right)
                .map(|i| {
                    let w = triangle((i as f32 - centre) / sratio);
                    sum += w;
                    w
                })
                .collect();
            for w in &mut weights {
                *w /= sum;
            }
            Taps {
                left: left as usize,
                weights,
            }
        })
        .collect()
}

/// The crate's `FloatNearest(clamp(t, 0, 255))` as `u8`.
#[inline]
fn to_u8(t: f32) -> u8 {
    // `clamp` as the crate's `utils::clamp`: below 0 → 0, above 255 → 255, else (NaN too) t.
    t.clamp(0.0, 255.0).round() as u8
}

/// `img` scaled to `width`×`height` with the triangle filter: the bytes of
/// `image::imageops::resize(img, width, height, FilterType::Triangle)`. An empty source or
/// target gives a transparent black `width`×`height` image, as the crate does; the same size
/// gives a copy.
pub fn triangle_resize(img: &RgbaImage, width: u32, height: u32) -> RgbaImage {
    let (sw, sh) = img.dimensions();
    if sw == 0 || sh == 0 || width == 0 || height == 0 {
        return RgbaImage::new(width, height);
    }
    if (sw, sh) == (width, height) {
        return img.clone();
    }
    let src = img.as_raw();
    let line = sw as usize * 4;
    // Vertical pass: `height` rows of `sw` f32 pixels.
    let mut mid = vec![0f32; height as usize * line];
    for (row, t) in mid.chunks_exact_mut(line).zip(taps(sh, height)) {
        for (k, &w) in t.weights.iter().enumerate() {
            let s = &src[(t.left + k) * line..][..line];
            for (acc, &v) in row.iter_mut().zip(s) {
                *acc += f32::from(v) * w;
            }
        }
    }
    // Horizontal pass, per output column's window, every row.
    let mut out = vec![0u8; width as usize * height as usize * 4];
    let columns = taps(sw, width);
    let out_line = width as usize * 4;
    for (orow, mrow) in out.chunks_exact_mut(out_line).zip(mid.chunks_exact(line)) {
        for (o, t) in orow.chunks_exact_mut(4).zip(&columns) {
            let mut acc = [0f32; 4];
            let px = &mrow[t.left * 4..];
            for (p, &w) in px.chunks_exact(4).zip(&t.weights) {
                for c in 0..4 {
                    acc[c] += p[c] * w;
                }
            }
            for c in 0..4 {
                o[c] = to_u8(acc[c]);
            }
        }
    }
    RgbaImage::from_raw(width, height, out).unwrap_or_else(|| RgbaImage::new(width, height))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::imageops::{FilterType, resize};

    fn noise(w: u32, h: u32, seed: u32) -> RgbaImage {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        RgbaImage::from_fn(w, h, |x, y| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let b = s.to_le_bytes();
            // Smooth areas and edges as well as noise: a ramp on some rows.
            if y % 7 < 3 {
                image::Rgba([(x * 3) as u8, (y * 5) as u8, b[3], 255])
            } else {
                image::Rgba([b[0], b[1], b[2], if y % 5 == 0 { b[3] } else { 255 }])
            }
        })
    }

    /// Every byte equals the crate's at the sheet's sizes (a 767×575 photo to 256 wide), odd
    /// ratios down and up, one-pixel sides and the same size.
    #[test]
    fn same_bytes_as_the_image_crate() {
        let cases = [
            (767, 575, 256, 192),
            (1280, 1024, 256, 205),
            (320, 240, 256, 192),
            (100, 37, 256, 95),
            (33, 1, 7, 1),
            (1, 40, 1, 13),
            (5, 5, 64, 64),
            (256, 192, 256, 192),
            (300, 200, 1, 1),
            (17, 29, 256, 437),
        ];
        for (i, &(sw, sh, w, h)) in cases.iter().enumerate() {
            let img = noise(sw, sh, i as u32);
            let want = resize(&img, w, h, FilterType::Triangle);
            let got = triangle_resize(&img, w, h);
            assert_eq!(got.dimensions(), want.dimensions(), "{sw}×{sh} → {w}×{h}");
            assert!(got.as_raw() == want.as_raw(), "{sw}×{sh} → {w}×{h}");
        }
    }

    #[test]
    fn empty_sides_give_an_empty_picture() {
        let img = noise(4, 4, 1);
        assert_eq!(triangle_resize(&img, 0, 3).dimensions(), (0, 3));
        assert_eq!(
            triangle_resize(&RgbaImage::new(0, 0), 3, 2),
            RgbaImage::new(3, 2)
        );
    }
}
