//! PNG encoding of a frame (8- or 16-bit RGBA, display-referred). Knows nothing about files.

use crate::transfer::{to_rgba8, to_rgba16};
use crate::{ImageError, OutputOptions, PngCompression, validate_frame};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ImageBuffer, Rgba};
use soltex_raster::Frame;

/// Encodes `frame` as PNG bytes: RGBA, 8 or 16 bits per channel (`opts.depth`), through the
/// display transform of [`crate::transfer`]; alpha is opaque (see the crate doc).
pub fn encode_png(frame: &Frame, opts: &OutputOptions) -> Result<Vec<u8>, ImageError> {
    if opts.depth != 8 && opts.depth != 16 {
        return Err(ImageError::BadOptions(format!(
            "PNG depth must be 8 or 16, not {}",
            opts.depth
        )));
    }
    validate_frame(frame)?;
    let mut bytes = Vec::new();
    let level = match opts.compression {
        PngCompression::Fast => CompressionType::Fast,
        PngCompression::Best => CompressionType::Best,
    };
    let encoder = PngEncoder::new_with_quality(&mut bytes, level, FilterType::Adaptive);
    let encoded = if opts.depth == 8 {
        let buf: ImageBuffer<Rgba<u8>, _> =
            ImageBuffer::from_raw(frame.width, frame.height, to_rgba8(frame, opts))
                .ok_or_else(|| size_error(frame))?;
        buf.write_with_encoder(encoder)
    } else {
        let buf: ImageBuffer<Rgba<u16>, _> =
            ImageBuffer::from_raw(frame.width, frame.height, to_rgba16(frame, opts))
                .ok_or_else(|| size_error(frame))?;
        buf.write_with_encoder(encoder)
    };
    encoded.map_err(|e| ImageError::Encode {
        format: "PNG",
        message: e.to_string(),
    })?;
    Ok(bytes)
}

/// Encodes an 8-bit RGBA picture (e.g. a [`crate::contact_sheet`]) as PNG bytes, as is.
pub fn encode_rgba8_png(img: &image::RgbaImage) -> Result<Vec<u8>, ImageError> {
    if img.width() == 0 || img.height() == 0 {
        return Err(ImageError::BadFrame(format!(
            "the picture is {}×{}: both sides must be at least 1",
            img.width(),
            img.height()
        )));
    }
    let mut bytes = Vec::new();
    let encoder =
        PngEncoder::new_with_quality(&mut bytes, CompressionType::Default, FilterType::Adaptive);
    img.write_with_encoder(encoder)
        .map_err(|e| ImageError::Encode {
            format: "PNG",
            message: e.to_string(),
        })?;
    Ok(bytes)
}

fn size_error(frame: &Frame) -> ImageError {
    ImageError::BadFrame(format!(
        "{}×{} is too large for one buffer",
        frame.width, frame.height
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DisplayMode;
    use crate::transfer::srgb_oetf;

    fn gradient() -> Frame {
        let (w, h) = (16u32, 4u32);
        let mut f = Frame::filled(w, h, glam::Vec3::ZERO);
        for y in 0..h {
            for x in 0..w {
                let v = x as f32 / (w - 1) as f32;
                f.rgba[(y * w + x) as usize] = [v, 1.0 - v, v * 0.5 + y as f32 * 0.1, 0.5];
            }
        }
        f
    }

    #[test]
    fn png8_round_trip() {
        let f = gradient();
        let opts = OutputOptions::default();
        let bytes = encode_png(&f, &opts).unwrap();
        let img = image::load_from_memory(&bytes).unwrap();
        assert_eq!(img.color(), image::ColorType::Rgba8);
        let img = img.to_rgba8();
        assert_eq!(img.dimensions(), (16, 4));
        assert_eq!(img.as_raw(), &to_rgba8(&f, &opts));
        // Check one pixel against the formula, and that alpha is opaque.
        let p = img.get_pixel(5, 2);
        let want = (srgb_oetf(5.0 / 15.0) * 255.0).round() as u8;
        assert_eq!(p[0], want);
        assert_eq!(p[3], 255);
        // Deterministic bytes.
        assert_eq!(bytes, encode_png(&f, &opts).unwrap());
    }

    #[test]
    fn png16_round_trip() {
        let f = gradient();
        let opts = OutputOptions {
            depth: 16,
            ..OutputOptions::default()
        };
        let bytes = encode_png(&f, &opts).unwrap();
        let img = image::load_from_memory(&bytes).unwrap();
        assert_eq!(img.color(), image::ColorType::Rgba16);
        let img = img.to_rgba16();
        assert_eq!(img.as_raw(), &to_rgba16(&f, &opts));
        let p = img.get_pixel(5, 2);
        assert_eq!(p[0], (srgb_oetf(5.0 / 15.0) * 65535.0).round() as u16);
        assert_eq!(p[3], 65535);
    }

    #[test]
    fn compression_levels_keep_the_pixels() {
        let f = gradient();
        let fast = encode_png(&f, &OutputOptions::default()).unwrap();
        let best = encode_png(
            &f,
            &OutputOptions {
                compression: PngCompression::Best,
                ..OutputOptions::default()
            },
        )
        .unwrap();
        let px = |b: &[u8]| image::load_from_memory(b).unwrap().to_rgba8().into_raw();
        assert_eq!(px(&fast), px(&best));
        assert!(best.len() <= fast.len(), "{} > {}", best.len(), fast.len());
    }

    #[test]
    fn raw_mode_writes_linear_values() {
        let f = gradient();
        let opts = OutputOptions {
            display: DisplayMode::Raw,
            ..OutputOptions::default()
        };
        let img = image::load_from_memory(&encode_png(&f, &opts).unwrap())
            .unwrap()
            .to_rgba8();
        let p = img.get_pixel(3, 0);
        assert_eq!(p[0], (3.0f64 / 15.0 * 255.0).round() as u8);
        assert_eq!(p[1], ((1.0 - 3.0f64 / 15.0) * 255.0).round() as u8);
    }

    #[test]
    fn dithered_png_has_only_d_levels() {
        let f = gradient();
        let opts = OutputOptions {
            dither: 4,
            ..OutputOptions::default()
        };
        let bytes = encode_png(&f, &opts).unwrap();
        let img = image::load_from_memory(&bytes).unwrap().to_rgba8();
        for p in img.pixels() {
            for c in &p.0[..3] {
                assert!([0, 85, 170, 255].contains(c), "{c}");
            }
        }
        assert_eq!(bytes, encode_png(&f, &opts).unwrap());
        // 16-bit dithered output uses the same 4 levels, scaled.
        let opts16 = OutputOptions { depth: 16, ..opts };
        let img = image::load_from_memory(&encode_png(&f, &opts16).unwrap())
            .unwrap()
            .to_rgba16();
        for p in img.pixels() {
            for c in &p.0[..3] {
                assert!([0, 21845, 43690, 65535].contains(c), "{c}");
            }
        }
    }

    /// A 37×23 frame of smooth ramps: every pixel between two dither levels.
    fn ramps() -> Frame {
        let (w, h) = (37u32, 23u32);
        let mut f = Frame::filled(w, h, glam::Vec3::ZERO);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
                f.rgba[(y * w + x) as usize] = [u, v, 0.3 + 0.4 * u * v, 1.0];
            }
        }
        f
    }

    fn decode(bytes: &[u8]) -> image::DynamicImage {
        image::load_from_memory(bytes).unwrap()
    }

    /// The PNG of a region (its origin not a multiple of the 8×8 dither matrix) has, pixel
    /// for pixel, the values of the same pixels of the whole frame's PNG: the dither matrix
    /// is indexed by absolute coordinates.
    #[test]
    fn a_region_written_alone_has_the_pixels_of_the_whole_frame() {
        use soltex_raster::Region;
        let whole = ramps();
        for (dither, depth) in [(4, 8), (2, 8), (7, 16), (0, 8), (0, 16)] {
            let opts = OutputOptions {
                dither,
                depth,
                ..OutputOptions::default()
            };
            let full = decode(&encode_png(&whole, &opts).unwrap());
            let mut regions = Region::tiles(37, 23, 3, 2).unwrap();
            regions.extend(Region::tiles(37, 23, 5, 7).unwrap());
            regions.push(Region::new(3, 5, 4, 6));
            regions.push(Region::new(9, 1, 30, 22));
            for r in regions {
                let part = whole.crop(r).unwrap();
                let img = decode(&encode_png(&part, &opts).unwrap());
                let want = full.crop_imm(r.x0, r.y0, r.width(), r.height());
                if depth == 8 {
                    assert_eq!(img.to_rgba8(), want.to_rgba8(), "{r} dither {dither}");
                } else {
                    assert_eq!(img.to_rgba16(), want.to_rgba16(), "{r} dither {dither}");
                }
            }
        }
        // The origin matters: the same pixels with origin (0, 0) dither differently.
        let r = Region::new(9, 1, 30, 22);
        let mut moved = whole.crop(r).unwrap();
        let opts = OutputOptions {
            dither: 4,
            ..OutputOptions::default()
        };
        let at_origin = encode_png(&moved, &opts).unwrap();
        moved.origin = (0, 0);
        assert_ne!(
            decode(&at_origin),
            decode(&encode_png(&moved, &opts).unwrap())
        );
    }

    #[test]
    fn a_nan_in_a_region_is_named_by_its_absolute_pixel() {
        let mut part = ramps()
            .crop(soltex_raster::Region::new(9, 1, 30, 22))
            .unwrap();
        part.rgba[part.width as usize + 2][1] = f32::NAN;
        assert!(matches!(
            encode_png(&part, &OutputOptions::default()),
            Err(ImageError::NanPixel { x: 11, y: 2 })
        ));
    }

    #[test]
    fn bad_depth_and_nan_are_errors() {
        let f = gradient();
        let opts = OutputOptions {
            depth: 12,
            ..OutputOptions::default()
        };
        assert!(matches!(
            encode_png(&f, &opts),
            Err(ImageError::BadOptions(_))
        ));
        let mut f = f;
        f.rgba[0][2] = f32::NAN;
        assert!(matches!(
            encode_png(&f, &OutputOptions::default()),
            Err(ImageError::NanPixel { x: 0, y: 0 })
        ));
    }
}
