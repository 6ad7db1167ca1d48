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
//! [`encode_png_meta`] writes rows one at a time through [`PngRowWriter`] (the one PNG encoder,
//! `crate::png_out`), which callers that produce rows one at a time (stitch) use directly,
//! so a frame assembled from tiles has exactly the bytes of the frame rendered whole. PNG
//! dithering is keyed by absolute pixel position (`region.x0 + x`, `region.y0 + y`), so a
//! tile's pixels are the whole frame's pixels. Both row writers can stream:
//! [`PngRowWriter::drain_into`] hands over what is encoded so far, and
//! [`encode_exr_rows_to`] writes into any `Write + Seek` (`exr` seeks back to fill in the
//! offset table), so a stitched frame never needs its whole file in memory.

use crate::ImageError;
pub use crate::exr_out::{
    encode_exr_meta, encode_exr_rows, encode_exr_rows_to, exr_channel_half, exr_channel_names,
};
pub use crate::png_out::{PngRowWriter, encode_png_meta, encode_png_meta_rgba8};
use soltex_raster::Frame;
use std::io::{BufRead, Seek};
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
    pub(crate) fn fields(&self) -> [(&'static str, String); 4] {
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

    pub(crate) fn exr_text(&self) -> String {
        self.fields()
            .iter()
            .map(|(k, v)| format!("{}={v}", k.trim_start_matches("soltex:")))
            .collect::<Vec<_>>()
            .join(";")
    }
}

pub(crate) fn check_meta(frame: &Frame, meta: &Meta) -> Result<(), ImageError> {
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

/// A PNG written by soltex, read one row at a time.
pub struct PngRowReader<R: BufRead + Seek> {
    reader: png::Reader<R>,
    pub meta: Option<Meta>,
    pub width: u32,
    pub height: u32,
    /// Bits per sample (8 or 16).
    pub depth: u8,
    /// Bytes per pixel of a row: 3 or 6 for RGB (what soltex writes), 4 or 8 for RGBA.
    pub pixel_bytes: usize,
}

impl<R: BufRead + Seek> PngRowReader<R> {
    /// Reads the header and metadata. A PNG that is not 8- or 16-bit RGB or RGBA is an error.
    pub fn new(input: R, name: &Path) -> Result<PngRowReader<R>, ImageError> {
        let bad = |m: String| ImageError::BadFrame(format!("{}: {m}", name.display()));
        let mut dec = png::Decoder::new_with_limits(input, png::Limits { bytes: 1 << 30 });
        dec.set_transformations(png::Transformations::IDENTITY);
        let reader = dec.read_info().map_err(|e| bad(e.to_string()))?;
        let info = reader.info();
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            _ => 0,
        };
        if channels == 0 || info.interlaced {
            return Err(bad(
                "not a non-interlaced RGB or RGBA PNG written by soltex".into(),
            ));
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
            pixel_bytes: channels * usize::from(depth / 8),
        })
    }

    /// The next row's bytes (as stored: RGB or RGBA, 16-bit big-endian), `None` after the last.
    pub fn next_row(&mut self) -> Result<Option<&[u8]>, ImageError> {
        match self.reader.next_row() {
            Ok(Some(row)) => Ok(Some(row.data())),
            Ok(None) => Ok(None),
            Err(e) => Err(ImageError::BadFrame(e.to_string())),
        }
    }
}

/// Opens a tile or frame file soltex wrote, for reading: only a regular file (a FIFO, device or
/// directory planted at its name in a shared folder is refused, never read or waited on), and
/// opened non-blocking so one swapped in after the check cannot block either.
pub fn open_regular(path: &Path) -> std::io::Result<std::fs::File> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::other("it is not a regular file"));
    }
    let mut opts = std::fs::OpenOptions::new();
    opts.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.custom_flags(rustix::fs::OFlags::NONBLOCK.bits() as i32);
    }
    let file = opts.open(path)?;
    if !file.metadata()?.is_file() {
        return Err(std::io::Error::other("it is not a regular file"));
    }
    Ok(file)
}

/// The soltex metadata of a PNG or EXR file, without decoding its pixels; `None` when the
/// file cannot be read or carries none.
pub fn read_meta(path: &Path) -> Option<Meta> {
    match crate::Format::from_path(path).ok()? {
        crate::Format::Png => {
            let file = open_regular(path).ok()?;
            PngRowReader::new(std::io::BufReader::new(file), path)
                .ok()?
                .meta
        }
        crate::Format::Exr => {
            let file = open_regular(path).ok()?;
            let meta = exr::meta::MetaData::read_from_unbuffered(file, false).ok()?;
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

/// A soltex EXR read one row at a time (bounded memory: one decompressed block).
pub struct ExrRowReader {
    blocks: exr::block::reader::SequentialBlockDecompressor<
        exr::block::reader::AllChunksReader<std::io::BufReader<std::fs::File>>,
    >,
    block: Option<exr::block::UncompressedBlock>,
    channels: exr::meta::attribute::ChannelList,
    pub meta: Option<Meta>,
    /// Channel names in file order.
    pub names: Vec<String>,
    /// Whether each channel (file order) is 16-bit float (`--half`); the others are 32-bit.
    pub half: Vec<bool>,
    pub width: u32,
    pub height: u32,
    next: usize,
    half_row: Vec<exr::prelude::f16>,
}

impl ExrRowReader {
    pub fn open(path: &Path) -> Result<ExrRowReader, ImageError> {
        use exr::block::reader::ChunksReader;
        let bad = |m: String| ImageError::BadFrame(format!("{}: {m}", path.display()));
        let file = open_regular(path).map_err(|source| ImageError::Io {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
        let reader = exr::block::read(std::io::BufReader::new(file), false)
            .map_err(|x| bad(x.to_string()))?;
        let header = reader
            .headers()
            .first()
            .ok_or_else(|| bad("no image in the file".into()))?
            .clone();
        if reader.headers().len() != 1
            || header.deep
            || !matches!(header.blocks, exr::meta::BlockDescription::ScanLines)
            || header.channels.list.iter().any(|c| {
                c.sample_type == exr::meta::attribute::SampleType::U32
                    || c.sampling != exr::math::Vec2(1, 1)
            })
        {
            return Err(bad(
                "not a single-part float scanline EXR written by soltex".into(),
            ));
        }
        let blocks = reader
            .all_chunks(false)
            .map_err(|x| bad(x.to_string()))?
            .sequential_decompressor(false);
        Ok(ExrRowReader {
            blocks,
            block: None,
            meta: exr_meta(&header),
            names: header
                .channels
                .list
                .iter()
                .map(|c| c.name.to_string())
                .collect(),
            half: header
                .channels
                .list
                .iter()
                .map(|c| c.sample_type == exr::meta::attribute::SampleType::F16)
                .collect(),
            width: header.layer_size.0 as u32,
            height: header.layer_size.1 as u32,
            channels: header.channels.clone(),
            next: 0,
            half_row: Vec::new(),
        })
    }

    /// Fills `rows[c]` (`width` samples each, channels in [`ExrRowReader::names`] order) with
    /// the next row of the file; 16-bit channels are widened to `f32` (exactly).
    pub fn next_row(&mut self, rows: &mut [Vec<f32>]) -> Result<(), ImageError> {
        let y = self.next;
        let bad = |m: String| ImageError::BadFrame(m);
        let inside = |b: &exr::block::UncompressedBlock| {
            let by = b.index.pixel_position.y();
            y >= by && y < by + b.index.pixel_size.height()
        };
        while !self.block.as_ref().is_some_and(inside) {
            match self.blocks.next() {
                Some(Ok(b)) => self.block = Some(b),
                Some(Err(x)) => return Err(bad(x.to_string())),
                None => return Err(bad(format!("the EXR ends before row {y}"))),
            }
        }
        let block = self.block.as_ref().expect("checked above");
        for line in block.lines(&self.channels) {
            if line.location.position.y() == y {
                let c = line.location.channel;
                let slot = rows
                    .get_mut(c)
                    .ok_or_else(|| bad("more channels than expected".into()))?;
                slot.resize(line.location.sample_count, 0.0);
                if self.half[c] {
                    self.half_row
                        .resize(line.location.sample_count, exr::prelude::f16::ZERO);
                    line.read_samples_into_slice(&mut self.half_row)
                        .map_err(|x| bad(x.to_string()))?;
                    for (v, h) in slot.iter_mut().zip(&self.half_row) {
                        *v = h.to_f32();
                    }
                } else {
                    line.read_samples_into_slice(slot)
                        .map_err(|x| bad(x.to_string()))?;
                }
            }
        }
        self.next += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::OutputOptions;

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
            let bpp = 3 * usize::from(depth / 8);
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
            let mut w = PngRowWriter::new(37, 23, &opts, Some(&meta((37, 23), full))).unwrap();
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
        let bytes = encode_exr_meta(&f, &OutputOptions::default(), &m).unwrap();
        assert_eq!(
            bytes,
            encode_exr_meta(&f, &OutputOptions::default(), &m).unwrap(),
            "deterministic"
        );
        let dir = std::env::temp_dir().join(format!("soltex-tile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.exr");
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(read_meta(&path), Some(m.clone()));
        let mut t = ExrRowReader::open(&path).unwrap();
        assert_eq!((t.width, t.height), (6, 4));
        assert_eq!(t.meta, Some(m));
        assert_eq!(t.names, ["A", "B", "G", "R"]);
        let mut rows = vec![Vec::new(); 4];
        for y in 0..4 {
            t.next_row(&mut rows).unwrap();
            let want: Vec<f32> = f.rgba[y * 6..(y + 1) * 6].iter().map(|p| p[0]).collect();
            assert_eq!(rows[3], want, "row {y}");
        }
        assert!(t.next_row(&mut rows).is_err());
        // exr's own reader agrees on windows and samples.
        use exr::prelude::*;
        let img = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_file(&path)
            .unwrap();
        assert_eq!(img.layer_data.attributes.layer_position, Vec2(2, 3));
        let g = img
            .layer_data
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == "G")
            .unwrap();
        match &g.sample_data {
            FlatSamples::F32(v) => assert_eq!(v, &f.rgba.iter().map(|p| p[1]).collect::<Vec<_>>()),
            other => panic!("{other:?}"),
        }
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
