//! The contact sheet of `soltex batch`: a grid of scaled tiles, each with its label drawn
//! underneath in the built-in 5×7 font. Knows nothing about scenes or files.
//!
//! Layout (all sizes in pixels):
//! ```text
//! ┌──────────────────────────────────────┐   GUTTER around and between cells
//! │ ┌──────────┐ ┌──────────┐            │   a tile: tile_width wide, its height keeping
//! │ │  tile    │ │  tile    │            │   the aspect ratio; cells are as tall as the
//! │ └──────────┘ └──────────┘            │   tallest tile, tiles sit at the cell's top
//! │  label        label                  │   LABEL_H band: white text on the dark ground,
//! │ ┌──────────┐                         │   centred, cut with ".." when too long
//! ```
//! The ground is dark grey ([`SHEET_BACKGROUND`]) and the label text white, so labels are
//! legible whatever the renders look like.

use crate::OutputOptions;
use crate::font::{GLYPH_H, GLYPH_W, dot};
use crate::transfer::to_rgba8;
use image::imageops::resize;
use image::{Rgba, RgbaImage};
use soltex_raster::Frame;
use std::borrow::Cow;

/// Space around and between cells.
pub const GUTTER: u32 = 4;
/// Height of the label band under each tile: the glyph plus 2 pixels above and below.
pub const LABEL_H: u32 = GLYPH_H + 4;
/// Horizontal advance of one character (glyph plus 1 pixel of spacing).
pub const ADVANCE: u32 = GLYPH_W + 1;
/// The sheet's ground colour.
pub const SHEET_BACKGROUND: Rgba<u8> = Rgba([24, 24, 24, 255]);
/// The label colour.
pub const LABEL_COLOUR: Rgba<u8> = Rgba([255, 255, 255, 255]);

/// A frame as an 8-bit display-referred image (what [`to_rgba8`] gives), e.g. for a tile.
pub fn to_rgba_image(frame: &Frame, opts: &OutputOptions) -> RgbaImage {
    RgbaImage::from_raw(frame.width, frame.height, to_rgba8(frame, opts))
        .unwrap_or_else(|| RgbaImage::new(frame.width, frame.height))
}

/// A frame as a contact-sheet tile: its 8-bit display-referred image scaled to `width` pixels
/// wide (0 is taken as 1) keeping the aspect ratio, exactly as [`contact_sheet`] scales it, so
/// a batch keeps only small tiles in memory instead of re-reading the files it wrote.
pub fn thumbnail(frame: &Frame, opts: &OutputOptions, width: u32) -> RgbaImage {
    thumbnail_of(&to_rgba_image(frame, opts), width)
}

/// [`thumbnail`] of a frame already converted by [`to_rgba_image`] (e.g. by
/// [`crate::tile::encode_png_meta_rgba8`] while writing it).
pub fn thumbnail_of(picture: &RgbaImage, width: u32) -> RgbaImage {
    scale(picture, width.max(1))
}

/// Lays `tiles` out in a grid of `columns` columns (0 is taken as 1), each scaled to
/// `tile_width` pixels wide (0 is taken as 1) keeping its aspect ratio, with its label under
/// it (see the module doc). An empty list gives a `GUTTER`×`GUTTER` ground-coloured image.
pub fn contact_sheet(tiles: &[(String, RgbaImage)], columns: u32, tile_width: u32) -> RgbaImage {
    let columns = columns.max(1);
    let tile_width = tile_width.max(1);
    // A tile already `tile_width` wide (a batch's thumbnail) is used as it is, not copied.
    let scaled: Vec<Cow<RgbaImage>> = tiles
        .iter()
        .map(|(_, img)| {
            if img.width() == tile_width && img.height() > 0 {
                Cow::Borrowed(img)
            } else {
                Cow::Owned(scale(img, tile_width))
            }
        })
        .collect();
    let tallest = scaled.iter().map(|t| t.height()).max().unwrap_or(0);
    let cell_h = tallest + LABEL_H;
    let used_columns = columns.min(tiles.len() as u32);
    let rows = (tiles.len() as u32).div_ceil(columns);
    let width = GUTTER.saturating_add(used_columns.saturating_mul(tile_width + GUTTER));
    let height = GUTTER.saturating_add(rows.saturating_mul(cell_h + GUTTER));
    let mut sheet = RgbaImage::from_pixel(width, height, SHEET_BACKGROUND);
    for (i, ((label, _), tile)) in tiles.iter().zip(&scaled).enumerate() {
        let (col, row) = (i as u32 % columns, i as u32 / columns);
        let x0 = GUTTER + col * (tile_width + GUTTER);
        let y0 = GUTTER + row * (cell_h + GUTTER);
        paste(&mut sheet, tile, x0, y0);
        draw_label(&mut sheet, label, x0, y0 + tallest + 2, tile_width);
    }
    sheet
}

/// `image::imageops::replace(sheet, tile, x0, y0)` for a corner at or right of and below the
/// sheet's origin, a row at a time: the tile's pixels inside the sheet replace the sheet's.
fn paste(sheet: &mut RgbaImage, tile: &RgbaImage, x0: u32, y0: u32) {
    let (sw, sh) = sheet.dimensions();
    if x0 >= sw || y0 >= sh {
        return;
    }
    let w = tile.width().min(sw - x0) as usize * 4;
    let rows = tile.height().min(sh - y0) as usize;
    let (tline, sline) = (tile.width() as usize * 4, sw as usize * 4);
    let (src, dst) = (tile.as_raw(), &mut **sheet);
    for r in 0..rows {
        let at = (y0 as usize + r) * sline + x0 as usize * 4;
        dst[at..at + w].copy_from_slice(&src[r * tline..r * tline + w]);
    }
}

/// `img` resized to `width` wide, its height keeping the aspect ratio (at least 1 pixel).
fn scale(img: &RgbaImage, width: u32) -> RgbaImage {
    if img.width() == 0 || img.height() == 0 {
        return RgbaImage::from_pixel(width, 1, SHEET_BACKGROUND);
    }
    if img.width() == width {
        return img.clone();
    }
    let h = (u64::from(img.height()) * u64::from(width) + u64::from(img.width()) / 2)
        / u64::from(img.width());
    let h = h.clamp(1, u64::from(u32::MAX)) as u32;
    // Neither fails for an RGBA buffer of its own size; `image`'s resize if one ever did.
    resize_u8x4(img, width, h, None)
        .unwrap_or_else(|| resize(img, width, h, image::imageops::FilterType::Triangle))
}

/// `img` resized to `width`×`height` by the triangle (bilinear) filter, its support scaled by
/// the ratio as `image`'s Triangle resize has it, in `fast_image_resize`'s fixed-point SIMD
/// convolution (on `cpu`, for the tests, else the best this machine has; the bytes are the
/// same on each, tested). Within one code of `image`'s Triangle resize (tested), about a ninth
/// of its instructions (benches/llvmpipe.md, "Session 10, batch"). Alpha is not premultiplied:
/// a frame's picture is opaque.
fn resize_u8x4(
    img: &RgbaImage,
    width: u32,
    height: u32,
    cpu: Option<fast_image_resize::CpuExtensions>,
) -> Option<RgbaImage> {
    use fast_image_resize::{FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer, images};
    let src = images::ImageRef::new(img.width(), img.height(), img.as_raw(), PixelType::U8x4);
    let mut dst = images::Image::new(width, height, PixelType::U8x4);
    let opts = ResizeOptions::new()
        .resize_alg(ResizeAlg::Convolution(FilterType::Bilinear))
        .use_alpha(false);
    let mut resizer = Resizer::new();
    if let Some(cpu) = cpu {
        if !cpu.is_supported() {
            return None;
        }
        // Safety: this machine has `cpu` (checked just above).
        unsafe { resizer.set_cpu_extensions(cpu) };
    }
    resizer.resize(&src.ok()?, &mut dst, &opts).ok()?;
    RgbaImage::from_raw(width, height, dst.into_vec())
}

/// The characters of `label` that fit in `width` pixels; a label cut short ends in "..".
fn fit_label(label: &str, width: u32) -> Vec<char> {
    let max = ((width + 1) / ADVANCE) as usize;
    let chars: Vec<char> = label.chars().collect();
    if chars.len() <= max {
        return chars;
    }
    let mut cut: Vec<char> = chars.into_iter().take(max.saturating_sub(2)).collect();
    cut.extend(std::iter::repeat_n('.', max.min(2)));
    cut
}

/// Draws `label` centred in a `width`-wide band whose glyph tops are at row `y`.
fn draw_label(sheet: &mut RgbaImage, label: &str, x: u32, y: u32, width: u32) {
    let chars = fit_label(label, width);
    let text_w = (chars.len() as u32 * ADVANCE).saturating_sub(1);
    let x0 = x + width.saturating_sub(text_w) / 2;
    for (i, &ch) in chars.iter().enumerate() {
        let gx = x0 + i as u32 * ADVANCE;
        for col in 0..GLYPH_W {
            for row in 0..GLYPH_H {
                let (px, py) = (gx + col, y + row);
                if dot(ch, col, row) && px < sheet.width() && py < sheet.height() {
                    sheet.put_pixel(px, py, LABEL_COLOUR);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: u32, h: u32, v: u8) -> RgbaImage {
        RgbaImage::from_pixel(w, h, Rgba([v, v / 2, 0, 255]))
    }

    #[test]
    fn dimensions_follow_the_layout() {
        let tiles: Vec<(String, RgbaImage)> = (0..5)
            .map(|i| (format!("t{i}"), solid(64, 32, 200)))
            .collect();
        let sheet = contact_sheet(&tiles, 2, 32);
        // Tiles scale to 32×16; 2 columns, 3 rows.
        assert_eq!(sheet.width(), GUTTER + 2 * (32 + GUTTER));
        assert_eq!(sheet.height(), GUTTER + 3 * (16 + LABEL_H + GUTTER));
        // Fewer tiles than columns: the sheet is only as wide as it needs.
        let sheet = contact_sheet(&tiles[..1], 4, 32);
        assert_eq!(
            sheet.dimensions(),
            (GUTTER + 32 + GUTTER, GUTTER + 16 + LABEL_H + GUTTER)
        );
        assert_eq!(contact_sheet(&[], 3, 100).dimensions(), (GUTTER, GUTTER));
        // Degenerate arguments do not panic.
        let odd = vec![("e".to_string(), RgbaImage::new(0, 0))];
        let _ = contact_sheet(&odd, 0, 0);
    }

    #[test]
    fn tiles_and_labels_land_where_expected() {
        let tiles = vec![
            ("T".to_string(), solid(40, 20, 200)),
            ("L".to_string(), solid(40, 40, 100)),
        ];
        let sheet = contact_sheet(&tiles, 2, 40);
        let tallest = 40;
        // Tile pixels: inside each tile's rectangle the tile's colour.
        assert_eq!(
            sheet.get_pixel(GUTTER + 5, GUTTER + 5).0,
            [200, 100, 0, 255]
        );
        assert_eq!(
            sheet.get_pixel(GUTTER + 40 + GUTTER + 5, GUTTER + 35).0,
            [100, 50, 0, 255]
        );
        // Below the shorter first tile, the ground shows.
        assert_eq!(*sheet.get_pixel(GUTTER + 5, GUTTER + 30), SHEET_BACKGROUND);
        // Label "T": one glyph centred in the 40-wide band: x0 = 4 + (40 − 5)/2 = 21.
        let (lx, ly) = (GUTTER + (40 - GLYPH_W) / 2, GUTTER + tallest + 2);
        for col in 0..GLYPH_W {
            assert_eq!(
                *sheet.get_pixel(lx + col, ly),
                LABEL_COLOUR,
                "T's bar, col {col}"
            );
        }
        for row in 1..GLYPH_H {
            assert_eq!(*sheet.get_pixel(lx + 2, ly + row), LABEL_COLOUR, "T's stem");
            assert_eq!(
                *sheet.get_pixel(lx, ly + row),
                SHEET_BACKGROUND,
                "beside the stem"
            );
        }
        assert_eq!(*sheet.get_pixel(lx - 1, ly), SHEET_BACKGROUND);
        // Label "L" of the second tile: the left column and the bottom row.
        let lx2 = lx + 40 + GUTTER;
        for row in 0..GLYPH_H {
            assert_eq!(*sheet.get_pixel(lx2, ly + row), LABEL_COLOUR);
        }
        assert_eq!(*sheet.get_pixel(lx2 + 4, ly + GLYPH_H - 1), LABEL_COLOUR);
        assert_eq!(*sheet.get_pixel(lx2 + 4, ly), SHEET_BACKGROUND);
        // Nothing bright in the gutters.
        for y in 0..sheet.height() {
            assert_eq!(*sheet.get_pixel(1, y), SHEET_BACKGROUND);
        }
    }

    /// `paste` is `image`'s `replace` inside, at the edges and past them.
    #[test]
    fn paste_is_replace() {
        let tile = RgbaImage::from_fn(7, 5, |x, y| Rgba([x as u8 * 30, y as u8 * 40, 9, 255]));
        for (x0, y0) in [(0, 0), (3, 2), (8, 6), (9, 1), (2, 7), (10, 8), (40, 0)] {
            let mut want = RgbaImage::from_pixel(10, 8, SHEET_BACKGROUND);
            image::imageops::replace(&mut want, &tile, i64::from(x0), i64::from(y0));
            let mut got = RgbaImage::from_pixel(10, 8, SHEET_BACKGROUND);
            paste(&mut got, &tile, x0, y0);
            assert_eq!(got, want, "at ({x0}, {y0})");
        }
    }

    #[test]
    fn long_labels_are_cut() {
        assert_eq!(fit_label("abc", 40).len(), 3);
        let cut: String = fit_label("a-very-long-scene-name", 40)
            .into_iter()
            .collect();
        // 40 px hold (40 + 1) / 6 = 6 characters.
        assert_eq!(cut, "a-ve..");
        assert_eq!(fit_label("abc", 5).len(), 1);
        assert!(fit_label("abc", 1).len() <= 1);
    }

    #[test]
    fn thumbnails_are_what_the_sheet_would_scale() {
        let f = Frame::filled(64, 32, glam::Vec3::new(0.0, 1.0, 0.0));
        let opts = OutputOptions::default();
        let t = thumbnail(&f, &opts, 16);
        assert_eq!(t.dimensions(), (16, 8));
        assert_eq!(t, scale(&to_rgba_image(&f, &opts), 16));
        // A tile already at the sheet's width is used as it is.
        let sheet = contact_sheet(&[("g".to_string(), t.clone())], 1, 16);
        assert_eq!(*sheet.get_pixel(GUTTER, GUTTER), *t.get_pixel(0, 0));
    }

    /// The tiles' resize is `image`'s Triangle resize to within one code per channel, on
    /// pictures of edges, gradients and noise, down by the batch's ratio and by odd ones (the
    /// sheet changed by at most one code in session 10), and gives the same bytes on every CPU
    /// path `fast_image_resize` has here, so the sheet does not depend on the machine.
    #[test]
    fn the_resize_is_the_triangle_filter_to_one_code_on_every_cpu_path() {
        use fast_image_resize::CpuExtensions;
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let noise = RgbaImage::from_fn(97, 61, |_, _| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let b = seed.to_le_bytes();
            Rgba([b[0], b[1], b[2], 255])
        });
        let pattern = RgbaImage::from_fn(767, 575, |x, y| {
            let edge = if (x / 40 + y / 30) % 2 == 0 { 250 } else { 5 };
            Rgba([edge, (x * 255 / 766) as u8, ((x * y) % 251) as u8, 255])
        });
        for (img, width) in [(&pattern, 256), (&pattern, 100), (&noise, 40), (&noise, 13)] {
            let got = scale(img, width);
            let want = resize(
                img,
                width,
                got.height(),
                image::imageops::FilterType::Triangle,
            );
            let worst = got
                .as_raw()
                .iter()
                .zip(want.as_raw())
                .map(|(a, b)| a.abs_diff(*b))
                .max();
            assert!(worst <= Some(1), "{width}: off by {worst:?}");
            #[cfg(target_arch = "x86_64")]
            let paths = [
                CpuExtensions::None,
                CpuExtensions::Sse4_1,
                CpuExtensions::Avx2,
            ];
            #[cfg(not(target_arch = "x86_64"))]
            let paths = [CpuExtensions::None];
            for cpu in paths {
                if let Some(other) = resize_u8x4(img, width, got.height(), Some(cpu)) {
                    assert!(other == got, "{cpu:?} at width {width}");
                }
            }
        }
        assert_eq!(scale(&pattern, 256).dimensions(), (256, 192));
    }

    #[test]
    fn frame_tiles() {
        let f = Frame::filled(3, 2, glam::Vec3::new(1.0, 0.0, 0.0));
        let img = to_rgba_image(&f, &OutputOptions::default());
        assert_eq!(img.dimensions(), (3, 2));
        assert_eq!(img.get_pixel(2, 1).0, [255, 0, 0, 255]);
    }
}
