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
//! tile's pixels are the whole frame's pixels. Both row writers can stream:
//! [`PngRowWriter::drain_into`] hands over what is encoded so far, and
//! [`encode_exr_rows_to`] writes into any `Write + Seek` (`exr` seeks back to fill in the
//! offset table), so a stitched frame never needs its whole file in memory.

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

/// The EXR channel names of `frame`, in the file's (sorted) order: `R`, `G`, `B`, `A` and
/// `layer.channel` for each layer.
pub fn exr_channel_names(frame: &Frame) -> Vec<String> {
    let mut names: Vec<String> = ["R", "G", "B", "A"].iter().map(|s| s.to_string()).collect();
    for layer in &frame.layers {
        for ch in layer.channels {
            names.push(format!("{}.{ch}", layer.name));
        }
    }
    names.sort();
    names
}

/// Encodes `frame` (region `meta.region` of the full frame) as OpenEXR — 32-bit float
/// channels as [`exr_channel_names`] names them, ZIP16 scanline blocks in increasing line
/// order — with `dataWindow` = region, `displayWindow` = full frame and the `soltex`
/// attribute. Built on [`encode_exr_rows`], so a frame stitched row by row has these bytes.
pub fn encode_exr_meta(frame: &Frame, meta: &Meta) -> Result<Vec<u8>, ImageError> {
    validate_frame(frame)?;
    check_meta(frame, meta)?;
    let names = exr_channel_names(frame);
    let mut seen = std::collections::HashSet::new();
    if let Some(dup) = names.iter().find(|n| !seen.insert(n.as_str())) {
        return Err(ImageError::BadFrame(format!(
            "channel `{dup}` appears twice"
        )));
    }
    // Where each channel's samples live: (source, stride, offset); source None = rgba.
    let sources: Vec<(Option<usize>, usize, usize)> = names
        .iter()
        .map(|n| {
            if let Some(c) = ["R", "G", "B", "A"].iter().position(|x| x == n) {
                return (None, 4, c);
            }
            let (layer, ch) = n.split_once('.').unwrap_or((n, ""));
            let li = frame
                .layers
                .iter()
                .position(|l| l.name == layer)
                .unwrap_or(0);
            let l = &frame.layers[li];
            let ci = l.channels.iter().position(|c| *c == ch).unwrap_or(0);
            (Some(li), l.channels.len(), ci)
        })
        .collect();
    let w = frame.width as usize;
    encode_exr_rows(meta, &names, |y, rows| {
        let y = (y - meta.region.y0) as usize;
        for (row, &(src, stride, off)) in rows.iter_mut().zip(&sources) {
            match src {
                None => {
                    for (v, p) in row.iter_mut().zip(&frame.rgba[y * w..(y + 1) * w]) {
                        *v = p[off];
                    }
                }
                Some(li) => {
                    let data = &frame.layers[li].data[y * w * stride..(y + 1) * w * stride];
                    for (v, px) in row.iter_mut().zip(data.chunks(stride)) {
                        *v = px[off];
                    }
                }
            }
        }
        Ok(())
    })
}

/// Blocks (of 16 rows) compressed at once by [`encode_exr_rows`].
const EXR_BATCH_BLOCKS: usize = 32;

/// Writes an OpenEXR of region `meta.region` of a `meta.full` frame block by block: `row(y,
/// rows)` fills `rows[c]` (one `f32` per column of the region) with channel `names[c]` of
/// absolute row y, for y increasing. `names` must be sorted and unique. At most
/// [`EXR_BATCH_BLOCKS`] blocks of 16 rows are held at a time, compressed in parallel.
pub fn encode_exr_rows(
    meta: &Meta,
    names: &[String],
    row: impl FnMut(u32, &mut [Vec<f32>]) -> Result<(), ImageError>,
) -> Result<Vec<u8>, ImageError> {
    let mut out = std::io::Cursor::new(Vec::new());
    encode_exr_rows_to(&mut out, meta, names, row)?;
    Ok(out.into_inner())
}

/// [`encode_exr_rows`] into `out` (a file being written: the EXR's offset table is written
/// last, after a seek back to its start), holding only the current batch of blocks.
pub fn encode_exr_rows_to<W: Write + Seek>(
    out: W,
    meta: &Meta,
    names: &[String],
    mut row: impl FnMut(u32, &mut [Vec<f32>]) -> Result<(), ImageError>,
) -> Result<(), ImageError> {
    use exr::block::UncompressedBlock;
    use exr::block::writer::ChunksWriter;
    use exr::prelude::*;
    let e = encode_err("EXR");
    let text = |s: &str| {
        Text::new_or_none(s)
            .ok_or_else(|| ImageError::BadFrame(format!("`{s}` is not valid EXR text")))
    };
    let r = meta.region;
    let (w, h) = (r.width() as usize, r.height() as usize);
    let mut channels: SmallVec<[ChannelDescription; 5]> = SmallVec::new();
    for n in names {
        channels.push(ChannelDescription::named(text(n)?, SampleType::F32));
    }
    let mut attributes = LayerAttributes {
        software_name: Text::new_or_none("soltex"),
        layer_position: Vec2(r.x0 as i32, r.y0 as i32),
        ..LayerAttributes::default()
    };
    attributes.other.insert(
        text("soltex")?,
        exr::meta::attribute::AttributeValue::Text(text(&meta.exr_text())?),
    );
    let header = exr::meta::header::Header::new(text("soltex")?, (w, h), channels)
        .with_encoding(
            Compression::ZIP16,
            exr::meta::BlockDescription::ScanLines,
            LineOrder::Increasing,
        )
        .with_attributes(attributes)
        .with_display_window(IntegerBounds::new(
            (0, 0),
            (meta.full.0 as usize, meta.full.1 as usize),
        ));
    let mut failure: Option<ImageError> = None;
    let mut headers: exr::meta::Headers = SmallVec::new();
    headers.push(header);
    let written = exr::block::write(out, headers, true, |meta_data, writer| {
        let headers = &meta_data.headers;
        let mut rows = vec![vec![0.0f32; w]; names.len()];
        let mut block_rows: Vec<Vec<Vec<f32>>> = Vec::new();
        // Blocks are gathered in batches and compressed in parallel (deterministic: each
        // block's compression depends on its own bytes only), then written in order.
        let mut batch: Vec<(usize, UncompressedBlock)> = Vec::new();
        let flush = |batch: &mut Vec<(usize, UncompressedBlock)>,
                     writer: &mut exr::block::writer::ChunkWriter<_>|
         -> exr::error::UnitResult {
            use rayon::prelude::*;
            let chunks: Vec<_> = std::mem::take(batch)
                .into_par_iter()
                .map(|(index, block)| block.compress_to_chunk(headers).map(|c| (index, c)))
                .collect();
            for chunk in chunks {
                let (index, chunk) = chunk?;
                writer.write_chunk(index, chunk)?;
            }
            Ok(())
        };
        for (index, block) in exr::block::enumerate_ordered_header_block_indices(headers) {
            let by = block.pixel_position.y();
            block_rows.clear();
            for dy in 0..block.pixel_size.height() {
                if let Err(err) = row(r.y0 + (by + dy) as u32, &mut rows) {
                    failure = Some(err);
                    return Err(exr::error::Error::Aborted);
                }
                block_rows.push(rows.clone());
            }
            let data = UncompressedBlock::collect_block_data_from_lines(
                &headers[0].channels,
                block,
                |line| {
                    let dy = line.location.position.y() - by;
                    let c = line.location.channel;
                    let _ = line.write_samples_from_slice(&block_rows[dy][c]);
                },
            );
            batch.push((index, UncompressedBlock { index: block, data }));
            if batch.len() >= EXR_BATCH_BLOCKS {
                flush(&mut batch, writer)?;
            }
        }
        flush(&mut batch, writer)?;
        Ok(())
    });
    if let Some(f) = failure {
        return Err(f);
    }
    written.map_err(|x| e(x.to_string()))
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
    pub width: u32,
    pub height: u32,
    next: usize,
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
                c.sample_type != exr::meta::attribute::SampleType::F32
                    || c.sampling != exr::math::Vec2(1, 1)
            })
        {
            return Err(bad(
                "not a single-part f32 scanline EXR written by soltex".into()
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
            width: header.layer_size.0 as u32,
            height: header.layer_size.1 as u32,
            channels: header.channels.clone(),
            next: 0,
        })
    }

    /// Fills `rows[c]` (`width` samples each, channels in [`ExrRowReader::names`] order) with
    /// the next row of the file.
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
                line.read_samples_into_slice(slot)
                    .map_err(|x| bad(x.to_string()))?;
            }
        }
        self.next += 1;
        Ok(())
    }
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
