//! Frames and tiles that know where they belong (issue #13): the metadata every `soltex
//! render` output carries (full size, pixel region, frame number, job fingerprint), the
//! encoders that write it, and the readers `stitch` and `--skip-existing` use. Knows nothing
//! about scenes or the command line; files are written by the caller through [`crate::atomic`].
//!
//! # Metadata
//!
//! - **PNG**: `tEXt` chunks before the image data, `soltex:full` = `WxH`,
//!   `soltex:region` = `X0,Y0,X1,Y1` (half-open, in full-frame pixels), `soltex:frame` = the
//!   frame number, `soltex:fingerprint` = the job fingerprint (hex).
//! - **EXR**: `dataWindow` is the region and `displayWindow` the full frame (as OpenEXR
//!   defines them), and one text attribute `soltex` holding
//!   `full=WxH;region=X0,Y0,X1,Y1;frame=N;fingerprint=HEX` (one attribute, because the `exr`
//!   crate keeps custom attributes in a hash map whose order is not stable, and output bytes
//!   must be).
//!
//! # Bytes
//!
//! [`encode_png_meta`] writes rows one at a time through `png`'s [`png::StreamWriter`] and
//! [`PngRowWriter`] is that same writer for callers that produce rows one at a time (stitch),
//! so a frame assembled from tiles has exactly the bytes of the frame rendered whole. PNG
//! dithering is keyed by absolute pixel position (`region.x0 + x`, `region.y0 + y`), so a
//! tile's pixels are the whole frame's pixels.

use crate::transfer::{display_value, quantise, to_rgba8, to_rgba16};
use crate::{ImageError, OutputOptions, PngCompression, validate_frame};
use soltex_raster::Frame;
use std::io::{BufRead, Seek, Write};
use std::path::Path;

/// A half-open pixel rectangle of a full frame: columns `x0..x1`, rows `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Rect {
    /// The whole of a `width`×`height` frame.
    pub fn full(width: u32, height: u32) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }
}

impl std::fmt::Display for Rect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }
}

/// What a soltex output file says about itself.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Meta {
    /// Size of the full frame.
    pub full: (u32, u32),
    /// The pixels this file holds.
    pub region: Rect,
    /// Frame number (1-based).
    pub frame: u32,
    /// The job fingerprint (hex).
    pub fingerprint: String,
}

impl Meta {
    fn fields(&self) -> [(&'static str, String); 4] {
        [
            ("soltex:full", format!("{}x{}", self.full.0, self.full.1)),
            ("soltex:region", self.region.to_string()),
            ("soltex:frame", self.frame.to_string()),
            ("soltex:fingerprint", self.fingerprint.clone()),
        ]
    }

    /// Reads the fields back (`None` when one is missing or malformed).
    fn from_fields<'a>(fields: impl Iterator<Item = (&'a str, &'a str)>) -> Option<Meta> {
        let (mut full, mut region, mut frame, mut fp) = (None, None, None, None);
        for (k, v) in fields {
            match k {
                "soltex:full" | "full" => {
                    let (w, h) = v.split_once('x')?;
                    full = Some((w.parse().ok()?, h.parse().ok()?));
                }
                "soltex:region" | "region" => {
                    let n: Vec<u32> = v
                        .split(',')
                        .map(|t| t.parse().ok())
                        .collect::<Option<_>>()?;
                    if n.len() != 4 {
                        return None;
                    }
                    region = Some(Rect {
                        x0: n[0],
                        y0: n[1],
                        x1: n[2],
                        y1: n[3],
                    });
                }
                "soltex:frame" | "frame" => frame = Some(v.parse().ok()?),
                "soltex:fingerprint" | "fingerprint" => fp = Some(v.to_string()),
                _ => {}
            }
        }
        Some(Meta {
            full: full?,
            region: region?,
            frame: frame?,
            fingerprint: fp?,
        })
    }

    fn exr_text(&self) -> String {
        self.fields()
            .iter()
            .map(|(k, v)| format!("{}={v}", k.trim_start_matches("soltex:")))
            .collect::<Vec<_>>()
            .join(";")
    }
}

fn encode_err(format: &'static str) -> impl Fn(String) -> ImageError {
    move |message| ImageError::Encode { format, message }
}

fn check_meta(frame: &Frame, meta: &Meta) -> Result<(), ImageError> {
    let r = meta.region;
    if r.x1 <= r.x0
        || r.y1 <= r.y0
        || r.x1 > meta.full.0
        || r.y1 > meta.full.1
        || r.width() != frame.width
        || r.height() != frame.height
    {
        return Err(ImageError::BadFrame(format!(
            "a {}×{} picture cannot be region {r} of a {}×{} frame",
            frame.width, frame.height, meta.full.0, meta.full.1
        )));
    }
    Ok(())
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

/// A PNG written one row at a time into memory, with the metadata chunks first. The bytes
/// depend only on the rows, the options and the metadata, not on who produced the rows.
pub struct PngRowWriter {
    out: Shared,
    stream: png::StreamWriter<'static, Shared>,
    depth: u8,
    row_bytes: usize,
    buf: Vec<u8>,
}

impl PngRowWriter {
    /// Starts a `width`×`height` RGBA PNG of `depth` 8 or 16 bits.
    pub fn new(
        width: u32,
        height: u32,
        depth: u8,
        compression: PngCompression,
        meta: &Meta,
    ) -> Result<PngRowWriter, ImageError> {
        let e = encode_err("PNG");
        let out = Shared::default();
        let mut enc = png::Encoder::new(out.clone(), width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(match depth {
            8 => png::BitDepth::Eight,
            16 => png::BitDepth::Sixteen,
            d => {
                return Err(ImageError::BadOptions(format!(
                    "PNG depth must be 8 or 16, not {d}"
                )));
            }
        });
        enc.set_compression(match compression {
            PngCompression::Fast => png::Compression::Fast,
            PngCompression::Best => png::Compression::High,
        });
        enc.set_filter(png::Filter::Adaptive);
        for (k, v) in meta.fields() {
            enc.add_text_chunk(k.to_string(), v)
                .map_err(|x| e(x.to_string()))?;
        }
        let writer = enc.write_header().map_err(|x| e(x.to_string()))?;
        let stream = writer
            .into_stream_writer_with_size(1 << 20)
            .map_err(|x| e(x.to_string()))?;
        Ok(PngRowWriter {
            out,
            stream,
            depth,
            row_bytes: width as usize * 4 * usize::from(depth / 8),
            buf: Vec::new(),
        })
    }

    /// Writes one row of RGBA samples already in PNG byte order (16-bit: big-endian).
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
            .map_err(|x| encode_err("PNG")(x.to_string()))
    }

    /// Writes one row of 16-bit samples.
    pub fn write_row16(&mut self, row: &[u16]) -> Result<(), ImageError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        buf.extend(row.iter().flat_map(|v| v.to_be_bytes()));
        let r = self.write_row_bytes(&buf);
        self.buf = buf;
        r
    }

    pub fn depth(&self) -> u8 {
        self.depth
    }

    /// Ends the image (IEND) and returns the file's bytes.
    pub fn finish(self) -> Result<Vec<u8>, ImageError> {
        self.stream
            .finish()
            .map_err(|x| encode_err("PNG")(x.to_string()))?;
        Ok(std::mem::take(&mut *self.out.0.borrow_mut()))
    }
}

/// The display samples of one row of `frame` (which is `meta.region` of the full frame):
/// dithering, if any, keyed by absolute pixel position.
fn quantised_rows(frame: &Frame, opts: &OutputOptions, origin: (u32, u32), max: u32) -> Vec<u32> {
    if opts.dither == 0 {
        // Position-independent: the crate's (table-driven) conversion.
        return if max == 255 {
            to_rgba8(frame, opts).into_iter().map(u32::from).collect()
        } else {
            to_rgba16(frame, opts).into_iter().map(u32::from).collect()
        };
    }
    let w = frame.width as usize;
    let mut out = Vec::with_capacity(frame.rgba.len() * 4);
    for (i, p) in frame.rgba.iter().enumerate() {
        let (x, y) = (origin.0 + (i % w) as u32, origin.1 + (i / w) as u32);
        for &c in &p[..3] {
            out.push(quantise(
                display_value(c, opts.display),
                x,
                y,
                opts.dither,
                max,
            ));
        }
        out.push(max);
    }
    out
}

/// Encodes `frame` — the pixels `meta.region` of a `meta.full` frame — as PNG bytes with the
/// metadata chunks (see the module doc).
pub fn encode_png_meta(
    frame: &Frame,
    opts: &OutputOptions,
    meta: &Meta,
) -> Result<Vec<u8>, ImageError> {
    validate_frame(frame)?;
    check_meta(frame, meta)?;
    let origin = (meta.region.x0, meta.region.y0);
    let mut w = PngRowWriter::new(
        frame.width,
        frame.height,
        opts.depth,
        opts.compression,
        meta,
    )?;
    let row = frame.width as usize * 4;
    if opts.depth == 8 {
        let px: Vec<u8> = quantised_rows(frame, opts, origin, 255)
            .into_iter()
            .map(|v| v as u8)
            .collect();
        for r in px.chunks(row) {
            w.write_row_bytes(r)?;
        }
    } else {
        let px: Vec<u16> = quantised_rows(frame, opts, origin, 65535)
            .into_iter()
            .map(|v| v as u16)
            .collect();
        for r in px.chunks(row) {
            w.write_row16(r)?;
        }
    }
    w.finish()
}

/// A PNG written by soltex, read one row at a time.
pub struct PngRowReader<R: BufRead + Seek> {
    reader: png::Reader<R>,
    pub meta: Option<Meta>,
    pub width: u32,
    pub height: u32,
    /// Bits per sample (8 or 16); rows are RGBA.
    pub depth: u8,
}

impl<R: BufRead + Seek> PngRowReader<R> {
    /// Reads the header and metadata. A PNG that is not 8- or 16-bit RGBA is an error.
    pub fn new(input: R, name: &Path) -> Result<PngRowReader<R>, ImageError> {
        let bad = |m: String| ImageError::BadFrame(format!("{}: {m}", name.display()));
        let mut dec = png::Decoder::new_with_limits(input, png::Limits { bytes: 1 << 30 });
        dec.set_transformations(png::Transformations::IDENTITY);
        let reader = dec.read_info().map_err(|e| bad(e.to_string()))?;
        let info = reader.info();
        if info.color_type != png::ColorType::Rgba || info.interlaced {
            return Err(bad("not a non-interlaced RGBA PNG written by soltex".into()));
        }
        let depth = match info.bit_depth {
            png::BitDepth::Eight => 8,
            png::BitDepth::Sixteen => 16,
            _ => return Err(bad("neither 8- nor 16-bit".into())),
        };
        let meta = Meta::from_fields(
            info.uncompressed_latin1_text
                .iter()
                .map(|t| (t.keyword.as_str(), t.text.as_str())),
        );
        let (width, height) = (info.width, info.height);
        Ok(PngRowReader {
            reader,
            meta,
            width,
            height,
            depth,
        })
    }

    /// The next row's bytes (RGBA, 16-bit big-endian), `None` after the last.
    pub fn next_row(&mut self) -> Result<Option<&[u8]>, ImageError> {
        match self.reader.next_row() {
            Ok(Some(row)) => Ok(Some(row.data())),
            Ok(None) => Ok(None),
            Err(e) => Err(ImageError::BadFrame(e.to_string())),
        }
    }
}

/// The soltex metadata of a PNG or EXR file, without decoding its pixels; `None` when the
/// file cannot be read or carries none.
pub fn read_meta(path: &Path) -> Option<Meta> {
    match crate::Format::from_path(path).ok()? {
        crate::Format::Png => {
            let file = std::fs::File::open(path).ok()?;
            PngRowReader::new(std::io::BufReader::new(file), path)
                .ok()?
                .meta
        }
        crate::Format::Exr => {
            let meta = exr::meta::MetaData::read_from_file(path, false).ok()?;
            exr_meta(meta.headers.first()?)
        }
    }
}

fn exr_meta(h: &exr::meta::header::Header) -> Option<Meta> {
    let key = exr::prelude::Text::new_or_none("soltex")?;
    let value = match h.own_attributes.other.get(&key)? {
        exr::meta::attribute::AttributeValue::Text(t) => t.to_string(),
        _ => return None,
    };
    Meta::from_fields(value.split(';').filter_map(|kv| kv.split_once('=')))
}

/// Encodes `frame` (region `meta.region` of the full frame) as OpenEXR like
/// [`crate::encode_exr`], with `dataWindow` = region, `displayWindow` = full frame and the
/// `soltex` attribute.
pub fn encode_exr_meta(frame: &Frame, meta: &Meta) -> Result<Vec<u8>, ImageError> {
    use exr::prelude::*;
    validate_frame(frame)?;
    check_meta(frame, meta)?;
    let size = (frame.width as usize, frame.height as usize);
    let mut channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for (c, name) in ["R", "G", "B", "A"].into_iter().enumerate() {
        let samples = frame.rgba.iter().map(|p| p[c]).collect();
        channels.push(AnyChannel::new(name, FlatSamples::F32(samples)));
    }
    for layer in &frame.layers {
        let stride = layer.channels.len();
        for (c, channel) in layer.channels.iter().enumerate() {
            let name = format!("{}.{}", layer.name, channel);
            let text = Text::new_or_none(name.as_str()).ok_or_else(|| {
                ImageError::BadFrame(format!("`{name}` is not a valid EXR channel name"))
            })?;
            let samples = layer.data.iter().skip(c).step_by(stride).copied().collect();
            channels.push(AnyChannel::new(text, FlatSamples::F32(samples)));
        }
    }
    let mut attributes = LayerAttributes {
        software_name: Text::new_or_none("soltex"),
        layer_position: Vec2(meta.region.x0 as i32, meta.region.y0 as i32),
        ..LayerAttributes::default()
    };
    let text = Text::new_or_none(meta.exr_text().as_str())
        .ok_or_else(|| ImageError::BadFrame("metadata is not EXR text".into()))?;
    attributes.other.insert(
        Text::new_or_none("soltex").expect("ASCII"),
        exr::meta::attribute::AttributeValue::Text(text),
    );
    let layer = Layer::new(
        size,
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels),
    );
    let image = Image {
        attributes: ImageAttributes::new(IntegerBounds::new(
            (0, 0),
            (meta.full.0 as usize, meta.full.1 as usize),
        )),
        layer_data: layer,
    };
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| encode_err("EXR")(e.to_string()))?;
    Ok(bytes.into_inner())
}

/// An EXR tile read whole: its metadata and its channels by name (f32 samples, row-major
/// over the region).
pub struct ExrTile {
    pub meta: Option<Meta>,
    pub width: u32,
    pub height: u32,
    /// `(name, samples)`, in the file's (sorted) channel order.
    pub channels: Vec<(String, Vec<f32>)>,
}

/// Reads a soltex EXR (one layer, f32 channels).
pub fn read_exr(path: &Path) -> Result<ExrTile, ImageError> {
    use exr::prelude::*;
    let bad = |m: String| ImageError::BadFrame(format!("{}: {m}", path.display()));
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| bad(e.to_string()))?;
    let layer = &img.layer_data;
    let meta = {
        let key = Text::new_or_none("soltex").expect("ASCII");
        match layer.attributes.other.get(&key) {
            Some(exr::meta::attribute::AttributeValue::Text(t)) => {
                let v = t.to_string();
                Meta::from_fields(v.split(';').filter_map(|kv| kv.split_once('=')))
            }
            _ => None,
        }
    };
    let mut channels = Vec::new();
    for ch in &layer.channel_data.list {
        let data = match &ch.sample_data {
            FlatSamples::F32(v) => v.clone(),
            FlatSamples::F16(v) => v.iter().map(|h| h.to_f32()).collect(),
            FlatSamples::U32(v) => v.iter().map(|&u| u as f32).collect(),
        };
        channels.push((ch.name.to_string(), data));
    }
    Ok(ExrTile {
        meta,
        width: layer.size.0 as u32,
        height: layer.size.1 as u32,
        channels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> Frame {
        let mut f = Frame::filled(w, h, glam::Vec3::ZERO);
        for y in 0..h {
            for x in 0..w {
                let v = x as f32 / w as f32;
                f.rgba[(y * w + x) as usize] = [v, 1.0 - v, (y as f32 * 0.07) % 1.0, 1.0];
            }
        }
        f
    }

    fn crop(f: &Frame, r: Rect) -> Frame {
        let mut out = Frame::filled(r.width(), r.height(), glam::Vec3::ZERO);
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                out.rgba[((y - r.y0) * r.width() + x - r.x0) as usize] =
                    f.rgba[(y * f.width + x) as usize];
            }
        }
        out
    }

    fn meta(full: (u32, u32), region: Rect) -> Meta {
        Meta {
            full,
            region,
            frame: 3,
            fingerprint: "ab12".into(),
        }
    }

    fn decode(bytes: &[u8]) -> (Option<Meta>, Vec<Vec<u8>>) {
        let mut r = PngRowReader::new(std::io::Cursor::new(bytes), Path::new("t.png")).unwrap();
        let mut rows = Vec::new();
        while let Some(row) = r.next_row().unwrap() {
            rows.push(row.to_vec());
        }
        (r.meta.clone(), rows)
    }

    #[test]
    fn png_tiles_reassemble_to_the_whole_frame_bytes() {
        for (depth, dither) in [(8, 0), (16, 0), (8, 4), (16, 3)] {
            let opts = OutputOptions {
                depth,
                dither,
                ..OutputOptions::default()
            };
            let f = gradient(37, 23);
            let full = Rect::full(37, 23);
            let whole = encode_png_meta(&f, &opts, &meta((37, 23), full)).unwrap();
            let (m, whole_rows) = decode(&whole);
            assert_eq!(m, Some(meta((37, 23), full)));
            // Two tiles side by side at an odd column: their rows are the whole's slices.
            let (a, b) = (
                Rect {
                    x0: 0,
                    y0: 5,
                    x1: 13,
                    y1: 17,
                },
                Rect {
                    x0: 13,
                    y0: 5,
                    x1: 37,
                    y1: 17,
                },
            );
            let bpp = 4 * usize::from(depth / 8);
            let (_, ra) =
                decode(&encode_png_meta(&crop(&f, a), &opts, &meta((37, 23), a)).unwrap());
            let (mb, rb) =
                decode(&encode_png_meta(&crop(&f, b), &opts, &meta((37, 23), b)).unwrap());
            assert_eq!(mb.unwrap().region, b);
            for y in 5..17 {
                let mut joined = ra[y - 5].clone();
                joined.extend_from_slice(&rb[y - 5]);
                assert_eq!(
                    joined, whole_rows[y],
                    "depth {depth} dither {dither} row {y}"
                );
                assert_eq!(ra[y - 5].len(), 13 * bpp);
            }
            // Rows fed one by one give the same file.
            let mut w =
                PngRowWriter::new(37, 23, depth, opts.compression, &meta((37, 23), full)).unwrap();
            for r in &whole_rows {
                w.write_row_bytes(r).unwrap();
            }
            assert_eq!(w.finish().unwrap(), whole);
        }
    }

    #[test]
    fn png_pixels_match_the_plain_encoder() {
        let f = gradient(16, 9);
        let opts = OutputOptions::default();
        let ours = encode_png_meta(&f, &opts, &meta((16, 9), Rect::full(16, 9))).unwrap();
        let a = image::load_from_memory(&ours).unwrap().to_rgba8();
        let b = image::load_from_memory(&crate::encode_png(&f, &opts).unwrap())
            .unwrap()
            .to_rgba8();
        assert_eq!(a.as_raw(), b.as_raw());
    }

    #[test]
    fn bad_regions_are_refused() {
        let f = gradient(4, 4);
        let opts = OutputOptions::default();
        for r in [
            Rect {
                x0: 0,
                y0: 0,
                x1: 5,
                y1: 4,
            },
            Rect {
                x0: 2,
                y0: 0,
                x1: 6,
                y1: 4,
            },
            Rect {
                x0: 0,
                y0: 0,
                x1: 4,
                y1: 3,
            },
        ] {
            assert!(encode_png_meta(&f, &opts, &meta((5, 4), r)).is_err(), "{r}");
        }
    }

    #[test]
    fn exr_carries_windows_and_metadata() {
        let f = gradient(6, 4);
        let r = Rect {
            x0: 2,
            y0: 3,
            x1: 8,
            y1: 7,
        };
        let m = meta((10, 9), r);
        let bytes = encode_exr_meta(&f, &m).unwrap();
        assert_eq!(bytes, encode_exr_meta(&f, &m).unwrap(), "deterministic");
        let dir = std::env::temp_dir().join(format!("soltex-tile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.exr");
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(read_meta(&path), Some(m.clone()));
        let t = read_exr(&path).unwrap();
        assert_eq!((t.width, t.height), (6, 4));
        assert_eq!(t.meta, Some(m));
        let red = &t.channels.iter().find(|(n, _)| n == "R").unwrap().1;
        assert_eq!(red, &f.rgba.iter().map(|p| p[0]).collect::<Vec<_>>());
        let header = exr::meta::MetaData::read_from_file(&path, false).unwrap();
        let h = &header.headers[0];
        assert_eq!(
            h.shared_attributes.display_window.size,
            exr::math::Vec2(10, 9)
        );
        assert_eq!(h.own_attributes.layer_position, exr::math::Vec2(2, 3));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
