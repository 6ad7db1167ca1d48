//! The one PNG encoder: every PNG soltex writes — a rendered frame or tile, a stitched frame,
//! the contact sheet, and [`encode_png`] for the library's callers — is written here, one row
//! at a time, through the `png` crate's [`png::StreamWriter`]. Knows nothing about files.
//!
//! # Chunks, in file order
//!
//! - `IHDR`: RGB, 8 or 16 bits. Frames are opaque (the background is part of the picture, see
//!   the crate doc), so they carry no alpha channel; only a picture whose alpha is not
//!   constant 255 (none soltex makes today) would be RGBA ([`encode_rgba8_png`]).
//! - Colour space. `--display srgb` (the default): `sRGB` (perceptual intent) with the `gAMA`
//!   (1/2.2, stored 45455) and `cHRM` (BT.709 primaries, D65 white) values PNG asks an sRGB
//!   writer to add for older readers. `--display raw`: `gAMA` 1.0 (stored 100000) and the same
//!   `cHRM`, no `sRGB`: the samples are linear light, and a colour-managed viewer shows them as
//!   such.
//! - `tEXt` with the job's metadata ([`crate::tile::Meta`]) when the caller gives it.
//! - `IDAT` chunks of at most 1 MiB, then `IEND`.
//!
//! # Bytes
//!
//! The file depends only on the rows, the options and the metadata, never on who produced the
//! rows, so a frame stitched from tiles row by row has the bytes of the frame rendered whole.
//! Deflate is the `png` crate's `Fast` (fdeflate) or `High` (zlib level 9) with adaptive
//! filtering per row; both are deterministic.

use crate::tile::Meta;
use crate::transfer::png_row;
use crate::{DisplayMode, ImageError, OutputOptions, PngCompression, validate_frame};
use soltex_raster::Frame;
use std::io::Write;

fn encode_err(message: String) -> ImageError {
    ImageError::Encode {
        format: "PNG",
        message,
    }
}

/// The in-memory output of a [`PngRowWriter`] (the png stream writer owns its sink).
#[derive(Clone, Default)]
struct Shared(std::rc::Rc<std::cell::RefCell<Vec<u8>>>);

impl Write for Shared {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The size of each `IDAT` chunk (the png stream writer's buffer).
const IDAT_BYTES: usize = 1 << 20;

/// A PNG written one row at a time into memory, with its colour and metadata chunks first
/// (see the module doc). The bytes depend only on the rows, the options and the metadata.
pub struct PngRowWriter {
    out: Shared,
    stream: png::StreamWriter<'static, Shared>,
    depth: u8,
    pixel_bytes: usize,
    row_bytes: usize,
}

impl PngRowWriter {
    /// Starts a `width`×`height` RGB PNG of `opts.depth` (8 or 16) bits, tagged for
    /// `opts.display`, deflated as `opts.compression` says, with `meta`'s chunks if given.
    pub fn new(
        width: u32,
        height: u32,
        opts: &OutputOptions,
        meta: Option<&Meta>,
    ) -> Result<PngRowWriter, ImageError> {
        PngRowWriter::with_alpha(width, height, opts, meta, false)
    }

    /// [`PngRowWriter::new`], RGBA when `alpha`.
    pub(crate) fn with_alpha(
        width: u32,
        height: u32,
        opts: &OutputOptions,
        meta: Option<&Meta>,
        alpha: bool,
    ) -> Result<PngRowWriter, ImageError> {
        let out = Shared::default();
        let mut enc = png::Encoder::new(out.clone(), width, height);
        enc.set_color(if alpha {
            png::ColorType::Rgba
        } else {
            png::ColorType::Rgb
        });
        enc.set_depth(match opts.depth {
            8 => png::BitDepth::Eight,
            16 => png::BitDepth::Sixteen,
            d => {
                return Err(ImageError::BadOptions(format!(
                    "PNG depth must be 8 or 16, not {d}"
                )));
            }
        });
        enc.set_compression(match opts.compression {
            PngCompression::Fast => png::Compression::Fast,
            PngCompression::Best => png::Compression::High,
        });
        enc.set_filter(png::Filter::Adaptive);
        let bt709 = png::SourceChromaticities {
            white: (scaled(31270), scaled(32900)),
            red: (scaled(64000), scaled(33000)),
            green: (scaled(30000), scaled(60000)),
            blue: (scaled(15000), scaled(6000)),
        };
        enc.set_source_chromaticities(bt709);
        match opts.display {
            DisplayMode::Srgb => {
                enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
                enc.set_source_gamma(scaled(45455));
            }
            DisplayMode::Raw => enc.set_source_gamma(scaled(100_000)),
        }
        if let Some(meta) = meta {
            for (k, v) in meta.fields() {
                enc.add_text_chunk(k.to_string(), v)
                    .map_err(|x| encode_err(x.to_string()))?;
            }
        }
        let writer = enc.write_header().map_err(|x| encode_err(x.to_string()))?;
        let stream = writer
            .into_stream_writer_with_size(IDAT_BYTES)
            .map_err(|x| encode_err(x.to_string()))?;
        let pixel_bytes = (if alpha { 4 } else { 3 }) * usize::from(opts.depth / 8);
        Ok(PngRowWriter {
            out,
            stream,
            depth: opts.depth,
            pixel_bytes,
            row_bytes: width as usize * pixel_bytes,
        })
    }

    /// Writes one row of samples already in PNG byte order (16-bit: big-endian).
    pub fn write_row_bytes(&mut self, row: &[u8]) -> Result<(), ImageError> {
        if row.len() != self.row_bytes {
            return Err(ImageError::BadFrame(format!(
                "a PNG row of {} bytes where {} are due",
                row.len(),
                self.row_bytes
            )));
        }
        self.stream
            .write_all(row)
            .map_err(|x| encode_err(x.to_string()))
    }

    /// Bits per sample (8 or 16).
    pub fn depth(&self) -> u8 {
        self.depth
    }

    /// Bytes per pixel of a row: 3 or 6 (RGB), 4 or 8 (RGBA).
    pub fn pixel_bytes(&self) -> usize {
        self.pixel_bytes
    }

    /// Moves the bytes encoded so far (and not yet taken) into `out`: a caller draining after
    /// each row streams the file while holding only the encoder's buffers (about 1 MiB).
    pub fn drain_into(&mut self, out: &mut dyn Write) -> std::io::Result<()> {
        let mut bytes = self.out.0.borrow_mut();
        out.write_all(&bytes)?;
        bytes.clear();
        Ok(())
    }

    /// Ends the image (IEND) and returns the file's bytes (those not taken by
    /// [`PngRowWriter::drain_into`]).
    pub fn finish(self) -> Result<Vec<u8>, ImageError> {
        self.stream
            .finish()
            .map_err(|x| encode_err(x.to_string()))?;
        Ok(std::mem::take(&mut *self.out.0.borrow_mut()))
    }
}

fn scaled(v: u32) -> png::ScaledFloat {
    png::ScaledFloat::from_scaled(v)
}

/// Encodes `frame` — whose pixel (0, 0) is pixel `origin` of the full frame, for dithering —
/// through one [`PngRowWriter`], converting one row at a time.
fn encode(
    frame: &Frame,
    opts: &OutputOptions,
    origin: (u32, u32),
    meta: Option<&Meta>,
) -> Result<Vec<u8>, ImageError> {
    if opts.depth != 8 && opts.depth != 16 {
        return Err(ImageError::BadOptions(format!(
            "PNG depth must be 8 or 16, not {}",
            opts.depth
        )));
    }
    validate_frame(frame)?;
    let mut w = PngRowWriter::new(frame.width, frame.height, opts, meta)?;
    let mut row = vec![0u8; w.row_bytes];
    for y in 0..frame.height {
        png_row(frame, y, origin, opts, false, &mut row);
        w.write_row_bytes(&row)?;
    }
    w.finish()
}

/// Encodes `frame` as PNG bytes: RGB, 8 or 16 bits per channel (`opts.depth`), through the
/// display transform of [`crate::transfer`], with the colour chunks of the module doc and no
/// metadata. Dithering is keyed by `frame.origin`.
pub fn encode_png(frame: &Frame, opts: &OutputOptions) -> Result<Vec<u8>, ImageError> {
    encode(frame, opts, frame.origin, None)
}

/// Encodes `frame` — the pixels `meta.region` of a `meta.full` frame — as PNG bytes with the
/// metadata chunks (see [`crate::tile`]); dithering is keyed by the region's position.
pub fn encode_png_meta(
    frame: &Frame,
    opts: &OutputOptions,
    meta: &Meta,
) -> Result<Vec<u8>, ImageError> {
    crate::tile::check_meta(frame, meta)?;
    encode(frame, opts, (meta.region.x0, meta.region.y0), Some(meta))
}

/// [`encode_png_meta`] for an 8-bit PNG, also giving the frame's 8-bit RGBA picture (alpha
/// 255, as [`crate::to_rgba_image`] gives it for a frame at `frame.origin`): each row is
/// converted once, for both (the contact sheet's tile of a batched scene is scaled from it).
/// The PNG's bytes are [`encode_png_meta`]'s: the RGB codes of a row with alpha are those
/// without ([`png_row`]); dithering is keyed by the region's position, as there. `None` for
/// the picture where a 16-bit PNG is asked for (then only the PNG is encoded).
pub fn encode_png_meta_rgba8(
    frame: &Frame,
    opts: &OutputOptions,
    meta: &Meta,
) -> Result<(Vec<u8>, Option<image::RgbaImage>), ImageError> {
    if opts.depth != 8 {
        return encode_png_meta(frame, opts, meta).map(|png| (png, None));
    }
    crate::tile::check_meta(frame, meta)?;
    validate_frame(frame)?;
    let origin = (meta.region.x0, meta.region.y0);
    let mut w = PngRowWriter::new(frame.width, frame.height, opts, Some(meta))?;
    let mut rgba = vec![0u8; frame.width as usize * frame.height as usize * 4];
    let mut row = vec![0u8; w.row_bytes];
    for (y, line) in rgba.chunks_exact_mut(frame.width as usize * 4).enumerate() {
        png_row(frame, y as u32, origin, opts, true, line);
        for (o, p) in row.chunks_exact_mut(3).zip(line.chunks_exact(4)) {
            o.copy_from_slice(&p[..3]);
        }
        w.write_row_bytes(&row)?;
    }
    let png = w.finish()?;
    let picture = image::RgbaImage::from_raw(frame.width, frame.height, rgba)
        .unwrap_or_else(|| image::RgbaImage::new(frame.width, frame.height));
    Ok((png, Some(picture)))
}

/// Encodes an 8-bit sRGB picture (e.g. a [`crate::contact_sheet`]) as PNG bytes, `Fast`
/// deflate as frames: RGB when every alpha is 255 (a sheet always is), RGBA otherwise.
pub fn encode_rgba8_png(img: &image::RgbaImage) -> Result<Vec<u8>, ImageError> {
    if img.width() == 0 || img.height() == 0 {
        return Err(ImageError::BadFrame(format!(
            "the picture is {}×{}: both sides must be at least 1",
            img.width(),
            img.height()
        )));
    }
    let raw = img.as_raw();
    let alpha = raw.chunks_exact(4).any(|p| p[3] != 255);
    let opts = OutputOptions::default();
    let mut w = PngRowWriter::with_alpha(img.width(), img.height(), &opts, None, alpha)?;
    let mut row = vec![0u8; w.row_bytes];
    for line in raw.chunks(img.width() as usize * 4) {
        if alpha {
            w.write_row_bytes(line)?;
            continue;
        }
        for (o, p) in row.chunks_exact_mut(3).zip(line.chunks_exact(4)) {
            o.copy_from_slice(&p[..3]);
        }
        w.write_row_bytes(&row)?;
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DisplayMode;
    use crate::transfer::{srgb_oetf, to_rgba8, to_rgba16};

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
        assert_eq!(img.color(), image::ColorType::Rgb8, "opaque frames are RGB");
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

    /// The chunks of a file, as (type, data), read with a plain walk of the PNG structure
    /// (length, type, data, CRC), independently of the `png` crate that wrote them.
    fn chunks(bytes: &[u8]) -> Vec<(String, Vec<u8>)> {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let mut out = Vec::new();
        let mut at = 8;
        while at < bytes.len() {
            let len = u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
            let kind = String::from_utf8(bytes[at + 4..at + 8].to_vec()).unwrap();
            out.push((kind, bytes[at + 8..at + 8 + len].to_vec()));
            at += 12 + len;
        }
        assert_eq!(at, bytes.len());
        out
    }

    fn be(data: &[u8]) -> Vec<u32> {
        data.chunks(4)
            .map(|c| u32::from_be_bytes(c.try_into().unwrap()))
            .collect()
    }

    const BT709: [u32; 8] = [31270, 32900, 64000, 33000, 30000, 60000, 15000, 6000];

    #[test]
    fn colour_chunks_say_srgb_or_linear() {
        let f = gradient();
        for depth in [8u8, 16] {
            let opts = OutputOptions {
                depth,
                ..OutputOptions::default()
            };
            let c = chunks(&encode_png(&f, &opts).unwrap());
            let kinds: Vec<&str> = c.iter().map(|(k, _)| k.as_str()).collect();
            assert_eq!(kinds.first(), Some(&"IHDR"));
            assert_eq!(kinds.last(), Some(&"IEND"));
            let idat = kinds.iter().position(|k| *k == "IDAT").unwrap();
            for k in ["sRGB", "gAMA", "cHRM"] {
                let at = kinds
                    .iter()
                    .position(|x| *x == k)
                    .unwrap_or_else(|| panic!("{k}"));
                assert!(at < idat, "{k} after IDAT: {kinds:?}");
            }
            let get = |k: &str| &c.iter().find(|(x, _)| x == k).unwrap().1;
            // IHDR: colour type 2 (RGB), the depth.
            assert_eq!((get("IHDR")[8], get("IHDR")[9]), (depth, 2));
            assert_eq!(get("sRGB"), &vec![0], "perceptual intent");
            assert_eq!(be(get("gAMA")), [45455]);
            assert_eq!(be(get("cHRM")), BT709);
            assert!(!kinds.contains(&"tEXt"), "no metadata without a job");
        }
        let raw = OutputOptions {
            display: DisplayMode::Raw,
            ..OutputOptions::default()
        };
        let c = chunks(&encode_png(&f, &raw).unwrap());
        let get = |k: &str| c.iter().find(|(x, _)| x == k).map(|(_, d)| d.clone());
        assert_eq!(get("sRGB"), None, "linear data is not sRGB");
        assert_eq!(be(&get("gAMA").unwrap()), [100_000], "gamma 1.0");
        assert_eq!(be(&get("cHRM").unwrap()), BT709);
        // The png crate's own reader agrees.
        let dec = png::Decoder::new(std::io::Cursor::new(encode_png(&f, &raw).unwrap()));
        let reader = dec.read_info().unwrap();
        let info = reader.info();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.srgb, None);
        assert_eq!(info.gama_chunk.map(|g| g.into_scaled()), Some(100_000));
    }

    #[test]
    fn a_picture_with_alpha_stays_rgba_and_an_opaque_one_is_rgb() {
        let mut img = image::RgbaImage::from_pixel(3, 2, image::Rgba([10, 20, 30, 255]));
        let c = chunks(&encode_rgba8_png(&img).unwrap());
        assert_eq!(c[0].1[9], 2, "RGB");
        img.put_pixel(1, 1, image::Rgba([1, 2, 3, 4]));
        let bytes = encode_rgba8_png(&img).unwrap();
        assert_eq!(chunks(&bytes)[0].1[9], 6, "RGBA");
        assert_eq!(image::load_from_memory(&bytes).unwrap().to_rgba8(), img);
    }

    /// The PNG and picture given together are [`encode_png_meta`]'s bytes and
    /// [`crate::to_rgba_image`]'s picture, with and without dithering, whole and as a region
    /// (the picture then dithered by the region's position, as the frame's origin says).
    #[test]
    fn png_and_picture_at_once_are_each_alone() {
        use crate::tile::{Meta, Rect};
        let whole = ramps();
        for dither in [0, 4] {
            let opts = OutputOptions {
                dither,
                ..OutputOptions::default()
            };
            let r = Rect {
                x0: 3,
                y0: 2,
                x1: whole.width - 1,
                y1: whole.height,
            };
            let part = whole
                .crop(soltex_raster::Region::new(r.x0, r.y0, r.x1, r.y1))
                .unwrap();
            for (frame, region) in [(&whole, Rect::full(whole.width, whole.height)), (&part, r)] {
                let meta = Meta {
                    full: (whole.width, whole.height),
                    region,
                    frame: 1,
                    fingerprint: "f".into(),
                };
                let (png, picture) = encode_png_meta_rgba8(frame, &opts, &meta).unwrap();
                assert!(png == encode_png_meta(frame, &opts, &meta).unwrap());
                assert!(picture.unwrap() == crate::to_rgba_image(frame, &opts));
            }
            let deep = OutputOptions { depth: 16, ..opts };
            let meta = Meta {
                full: (whole.width, whole.height),
                region: Rect::full(whole.width, whole.height),
                frame: 1,
                fingerprint: "f".into(),
            };
            let (png, picture) = encode_png_meta_rgba8(&whole, &deep, &meta).unwrap();
            assert!(png == encode_png_meta(&whole, &deep, &meta).unwrap() && picture.is_none());
        }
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
        assert_eq!(img.color(), image::ColorType::Rgb16);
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
