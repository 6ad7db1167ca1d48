//! The one OpenEXR encoder: every EXR soltex writes — a rendered frame or tile, a stitched
//! frame, and [`encode_exr`] for the library's callers — is written here, block by block.
//! Knows nothing about files or the display transform.
//!
//! # Layout
//!
//! One single-part scanline image. Channels in the file's (sorted) order: `R`, `G`, `B`, `A`
//! and each AOV layer under the conventional dotted names (`depth.Z`, `normal.X`, …,
//! `position.X`, …) that Nuke, Blender and OpenEXR's own tools group into layers. Colour stays
//! linear and alpha is the coverage (0 on the background), as the frame holds them. Colour and
//! alpha are 32-bit float, or 16-bit float with `--half` ([`OutputOptions::half`]: the nearest
//! half, rounding to even; values above 65504 become infinity); the AOV layers are always
//! 32-bit float (depth and position need the range, and stay exact).
//!
//! Compression ([`ExrCompression`], `--exr-compression`): lossless in every choice. The
//! default is ZIP with 16-row blocks. Blocks are gathered in batches, compressed in parallel
//! on rayon's pool (each block's bytes depend on its own pixels only), then written in
//! increasing line order, so the bytes never depend on the thread count.
//!
//! # Windows and metadata
//!
//! `dataWindow` is the region the file holds and `displayWindow` the full frame (as OpenEXR
//! defines them); a render's file also carries one text attribute `soltex` holding
//! `full=WxH;region=X0,Y0,X1,Y1;frame=N;fingerprint=HEX` (one attribute, because the `exr`
//! crate keeps custom attributes in a hash map whose order is not stable, and output bytes
//! must be). [`encode_exr`] (no metadata) writes a whole picture: both windows are its size.

use crate::tile::{Meta, Rect};
use crate::{ExrCompression, ImageError, OutputOptions, validate_frame};
use exr::prelude::{Compression, IntegerBounds, LineOrder, SampleType, SmallVec, Text, Vec2, f16};
use soltex_raster::Frame;
use std::io::{Seek, Write};

fn encode_err(message: String) -> ImageError {
    ImageError::Encode {
        format: "EXR",
        message,
    }
}

fn text(s: &str) -> Result<Text, ImageError> {
    Text::new_or_none(s).ok_or_else(|| ImageError::BadFrame(format!("`{s}` is not valid EXR text")))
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

/// Whether channel `name` is stored as a 16-bit float under `opts` (colour and alpha with
/// `--half`); every other channel is a 32-bit float.
pub fn exr_channel_half(name: &str, opts: &OutputOptions) -> bool {
    opts.half && matches!(name, "R" | "G" | "B" | "A")
}

impl ExrCompression {
    fn exr(self) -> Compression {
        match self {
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Piz => Compression::PIZ,
            ExrCompression::Rle => Compression::RLE,
            ExrCompression::None => Compression::Uncompressed,
        }
    }
}

/// Encodes `frame` as a whole OpenEXR picture (no soltex metadata; see the module doc), with
/// `opts.half` and `opts.exr_compression`.
pub fn encode_exr(frame: &Frame, opts: &OutputOptions) -> Result<Vec<u8>, ImageError> {
    let region = Rect::full(frame.width, frame.height);
    encode_frame(frame, opts, region, (frame.width, frame.height), None)
}

/// Encodes `frame` (region `meta.region` of the full frame) as OpenEXR, with `dataWindow` =
/// region, `displayWindow` = full frame and the `soltex` attribute. Built on
/// [`encode_exr_rows`], so a frame stitched row by row has these bytes.
pub fn encode_exr_meta(
    frame: &Frame,
    opts: &OutputOptions,
    meta: &Meta,
) -> Result<Vec<u8>, ImageError> {
    crate::tile::check_meta(frame, meta)?;
    encode_frame(frame, opts, meta.region, meta.full, Some(meta))
}

fn encode_frame(
    frame: &Frame,
    opts: &OutputOptions,
    region: Rect,
    full: (u32, u32),
    meta: Option<&Meta>,
) -> Result<Vec<u8>, ImageError> {
    validate_frame(frame)?;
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
    let fill = |y: u32, rows: &mut [Vec<f32>]| {
        let y = (y - region.y0) as usize;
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
    };
    let mut out = std::io::Cursor::new(Vec::new());
    let spec = Spec::new(region, full, meta, &names, opts)?;
    write_blocks(&mut out, &spec, Rows::Parallel(&fill))?;
    Ok(out.into_inner())
}

/// Blocks (of 16 rows) compressed at once by [`encode_exr_rows`].
const EXR_BATCH_BLOCKS: usize = 32;

/// Writes an OpenEXR of region `meta.region` of a `meta.full` frame block by block: `row(y,
/// rows)` fills `rows[c]` (one `f32` per column of the region) with channel `names[c]` of
/// absolute row y, for y increasing. `names` must be sorted and unique; each channel is
/// stored as [`exr_channel_half`] says. At most [`EXR_BATCH_BLOCKS`] blocks are held at a time,
/// compressed in parallel.
pub fn encode_exr_rows(
    meta: &Meta,
    names: &[String],
    opts: &OutputOptions,
    row: impl FnMut(u32, &mut [Vec<f32>]) -> Result<(), ImageError>,
) -> Result<Vec<u8>, ImageError> {
    let mut out = std::io::Cursor::new(Vec::new());
    encode_exr_rows_to(&mut out, meta, names, opts, row)?;
    Ok(out.into_inner())
}

/// [`encode_exr_rows`] into `out` (a file being written: the EXR's offset table is written
/// last, after a seek back to its start), holding only the current batch of blocks.
pub fn encode_exr_rows_to<W: Write + Seek>(
    out: W,
    meta: &Meta,
    names: &[String],
    opts: &OutputOptions,
    mut row: impl FnMut(u32, &mut [Vec<f32>]) -> Result<(), ImageError>,
) -> Result<(), ImageError> {
    let spec = Spec::new(meta.region, meta.full, Some(meta), names, opts)?;
    write_blocks(out, &spec, Rows::Sequential(&mut row))
}

/// Fills the rows of one absolute row y, channel by channel (stitch reads them from tiles).
type RowFn<'a> = dyn FnMut(u32, &mut [Vec<f32>]) -> Result<(), ImageError> + 'a;

/// Where a block's rows come from: a caller producing them in order (stitch), or a frame in
/// memory whose rows any thread may read (a render), so blocks are also gathered in parallel.
enum Rows<'a> {
    Sequential(&'a mut RowFn<'a>),
    Parallel(&'a (dyn Fn(u32, &mut [Vec<f32>]) + Sync)),
}

/// One file's header and how its blocks are laid out.
struct Spec {
    header: exr::meta::header::Header,
    region: Rect,
    /// Per channel (file order): stored as 16-bit float.
    half: Vec<bool>,
}

impl Spec {
    fn new(
        region: Rect,
        full: (u32, u32),
        meta: Option<&Meta>,
        names: &[String],
        opts: &OutputOptions,
    ) -> Result<Spec, ImageError> {
        use exr::meta::attribute::ChannelDescription;
        let (w, h) = (region.width() as usize, region.height() as usize);
        let mut channels: SmallVec<[ChannelDescription; 5]> = SmallVec::new();
        let mut half = Vec::with_capacity(names.len());
        for n in names {
            let hf = exr_channel_half(n, opts);
            half.push(hf);
            let ty = if hf { SampleType::F16 } else { SampleType::F32 };
            channels.push(ChannelDescription::named(text(n)?, ty));
        }
        let mut attributes = exr::meta::header::LayerAttributes {
            software_name: Text::new_or_none("soltex"),
            layer_position: Vec2(region.x0 as i32, region.y0 as i32),
            ..Default::default()
        };
        if let Some(meta) = meta {
            attributes.other.insert(
                text("soltex")?,
                exr::meta::attribute::AttributeValue::Text(text(&meta.exr_text())?),
            );
        }
        let header = exr::meta::header::Header::new(text("soltex")?, (w, h), channels)
            .with_encoding(
                opts.exr_compression.exr(),
                exr::meta::BlockDescription::ScanLines,
                LineOrder::Increasing,
            )
            .with_attributes(attributes)
            .with_display_window(IntegerBounds::new(
                (0, 0),
                (full.0 as usize, full.1 as usize),
            ));
        Ok(Spec {
            header,
            region,
            half,
        })
    }

    /// The uncompressed bytes of the block of `height` rows at region row `by`: its lines in
    /// order, each line its channels in order, each channel's samples native-endian (what
    /// `UncompressedBlock` holds), the rows read into `rows`.
    fn block_bytes(
        &self,
        by: usize,
        height: usize,
        rows: &mut [Vec<f32>],
        mut fill: impl FnMut(u32, &mut [Vec<f32>]) -> Result<(), ImageError>,
    ) -> Result<Vec<u8>, ImageError> {
        let mut data = Vec::with_capacity(height * rows.len() * self.region.width() as usize * 4);
        for dy in 0..height {
            fill(self.region.y0 + (by + dy) as u32, rows)?;
            for (samples, &half) in rows.iter().zip(&self.half) {
                if half {
                    for &v in samples {
                        data.extend_from_slice(&f16::from_f32(v).to_ne_bytes());
                    }
                } else {
                    for &v in samples {
                        data.extend_from_slice(&v.to_ne_bytes());
                    }
                }
            }
        }
        Ok(data)
    }

    /// Compresses one block into the chunk the file holds.
    fn chunk(
        &self,
        headers: &[exr::meta::header::Header],
        index: exr::block::BlockIndex,
        data: Vec<u8>,
    ) -> exr::error::Result<exr::block::chunk::Chunk> {
        use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
        if cfg!(target_endian = "little") && self.header.compression == Compression::ZIP16 {
            let y = index.pixel_position.y() as i32 + self.region.y0 as i32;
            return Ok(Chunk {
                layer_index: 0,
                compressed_block: CompressedBlock::ScanLine(CompressedScanLineBlock {
                    y_coordinate: y,
                    compressed_pixels_le: zip_le(data),
                }),
            });
        }
        exr::block::UncompressedBlock { index, data }.compress_to_chunk(headers)
    }
}

/// Deflate effort of ZIP blocks: zlib-rs's level 1 (zlib-ng's "quick" strategy: one hash
/// probe, static Huffman codes) costs 0.64× the instructions of miniz's level 1, which is itself
/// 3.4× as fast as the level 4 the `exr` crate uses; files about 8 % larger than level 4's
/// (photo 35 with four AOVs, benches/README.md). Its output depends on the bytes only: the CPU
/// features zlib-rs dispatches on change how it compares and slides, not what it finds.
const ZIP_LEVEL: i32 = 1;

/// OpenEXR's ZIP compression of one block's little-endian bytes (as the `exr` crate and
/// OpenEXR do it, at [`ZIP_LEVEL`]): the bytes split into even and odd halves, each byte
/// replaced by its difference to the previous one plus 128, then zlib. A block that would not
/// shrink is stored as it is, as the format says.
fn zip_le(raw: Vec<u8>) -> Vec<u8> {
    let n = raw.len();
    if n == 0 {
        return raw;
    }
    let mut packed = vec![0u8; n];
    let (even, odd) = packed.split_at_mut(n.div_ceil(2));
    for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(raw.chunks_exact(2)) {
        *e = pair[0];
        *o = pair[1];
    }
    if n % 2 == 1 {
        even[even.len() - 1] = raw[n - 1];
    }
    // The predictor from a second buffer (one pass the compiler vectorises, no carried value).
    let mut predicted = vec![0u8; n];
    predicted[0] = packed[0];
    for (d, w) in predicted[1..].iter_mut().zip(packed.windows(2)) {
        *d = w[1].wrapping_sub(w[0]).wrapping_add(128);
    }
    let mut z = vec![0u8; zlib_rs::compress_bound(n)];
    let config = zlib_rs::DeflateConfig {
        level: ZIP_LEVEL,
        ..zlib_rs::DeflateConfig::default()
    };
    let (compressed, code) = zlib_rs::compress_slice(&mut z, &predicted, config);
    let len = compressed.len();
    // compress_bound leaves room for any input, so deflate cannot run short; were it to fail,
    // the block is stored uncompressed, which is as valid.
    debug_assert_eq!(code, zlib_rs::ReturnCode::Ok);
    if code == zlib_rs::ReturnCode::Ok && len < n {
        z.truncate(len);
        z
    } else {
        raw
    }
}

/// Blocks (of 16 rows) held at once: gathered (in parallel from a frame), compressed in
/// parallel, then written in order.
fn write_blocks<W: Write + Seek>(out: W, spec: &Spec, mut rows: Rows) -> Result<(), ImageError> {
    use exr::block::writer::ChunksWriter;
    use rayon::prelude::*;
    let channels = spec.half.len();
    let width = spec.region.width() as usize;
    let mut failure: Option<ImageError> = None;
    let mut headers: exr::meta::Headers = SmallVec::new();
    headers.push(spec.header.clone());
    let written = exr::block::write(out, headers, true, |meta_data, writer| {
        let headers = &meta_data.headers;
        let blocks: Vec<(usize, exr::block::BlockIndex)> =
            exr::block::enumerate_ordered_header_block_indices(headers).collect();
        let mut scratch = vec![vec![0.0f32; width]; channels];
        for batch in blocks.chunks(EXR_BATCH_BLOCKS) {
            let chunks: Vec<Result<exr::block::chunk::Chunk, ImageError>> = match &mut rows {
                Rows::Sequential(row) => {
                    let mut data = Vec::with_capacity(batch.len());
                    for (_, b) in batch {
                        let (by, bh) = (b.pixel_position.y(), b.pixel_size.height());
                        match spec.block_bytes(by, bh, &mut scratch, &mut **row) {
                            Ok(d) => data.push(d),
                            Err(e) => {
                                failure = Some(e);
                                return Err(exr::error::Error::Aborted);
                            }
                        }
                    }
                    batch
                        .par_iter()
                        .zip(data)
                        .map(|((_, b), d)| spec.chunk(headers, *b, d).map_err(exr_err))
                        .collect()
                }
                Rows::Parallel(fill) => batch
                    .par_iter()
                    .map_init(
                        || vec![vec![0.0f32; width]; channels],
                        |rows, (_, b)| {
                            let (by, bh) = (b.pixel_position.y(), b.pixel_size.height());
                            let d = spec.block_bytes(by, bh, rows, |y, r| {
                                fill(y, r);
                                Ok(())
                            })?;
                            spec.chunk(headers, *b, d).map_err(exr_err)
                        },
                    )
                    .collect(),
            };
            for ((index, _), chunk) in batch.iter().zip(chunks) {
                match chunk {
                    Ok(c) => writer.write_chunk(*index, c)?,
                    Err(e) => {
                        failure = Some(e);
                        return Err(exr::error::Error::Aborted);
                    }
                }
            }
        }
        Ok(())
    });
    if let Some(f) = failure {
        return Err(f);
    }
    written.map_err(|x| encode_err(x.to_string()))
}

fn exr_err(e: exr::error::Error) -> ImageError {
    encode_err(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use exr::prelude::*;
    use soltex_raster::Layer as FrameLayer;
    use std::io::Cursor;

    fn frame_with_layers() -> Frame {
        let (w, h) = (7u32, 5u32);
        let n = (w * h) as usize;
        let mut f = Frame::filled(w, h, glam::Vec3::new(0.5, 0.5, 1.0));
        for (i, p) in f.rgba.iter_mut().enumerate().skip(3).step_by(4) {
            *p = [i as f32 * 0.1, 2.5, -0.25, 1.0];
        }
        f.layers.push(FrameLayer {
            name: "depth",
            channels: &["Z"],
            data: (0..n).map(|i| 100.0 + i as f32).collect(),
        });
        f.layers.push(FrameLayer {
            name: "normal",
            channels: &["X", "Y", "Z"],
            data: (0..n * 3).map(|i| i as f32 * -0.5).collect(),
        });
        f
    }

    fn read_back(bytes: &[u8]) -> exr::image::FlatImage {
        read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .all_layers()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .unwrap()
    }

    fn channel(img: &exr::image::FlatImage, name: &str) -> Vec<f32> {
        let ch = img.layer_data[0]
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap_or_else(|| panic!("no channel {name}"));
        match &ch.sample_data {
            FlatSamples::F32(v) => v.clone(),
            other => panic!("{name} is not f32: {other:?}"),
        }
    }

    #[test]
    fn exr_round_trip_with_layers_and_zip() {
        let f = frame_with_layers();
        let bytes = encode_exr(&f, &OutputOptions::default()).unwrap();
        let img = read_back(&bytes);
        assert_eq!(img.layer_data.len(), 1);
        let layer = &img.layer_data[0];
        assert_eq!(layer.size, Vec2(7, 5));
        assert_eq!(layer.encoding.compression, Compression::ZIP16);
        let names: Vec<String> = layer
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        for want in [
            "R", "G", "B", "A", "depth.Z", "normal.X", "normal.Y", "normal.Z",
        ] {
            assert!(
                names.iter().any(|n| n == want),
                "{want} missing from {names:?}"
            );
        }
        for (c, name) in ["R", "G", "B", "A"].into_iter().enumerate() {
            let got = channel(&img, name);
            let want: Vec<f32> = f.rgba.iter().map(|p| p[c]).collect();
            assert_eq!(got, want, "{name}");
        }
        assert_eq!(channel(&img, "depth.Z"), f.layers[0].data);
        let nz: Vec<f32> = f.layers[1]
            .data
            .iter()
            .skip(2)
            .step_by(3)
            .copied()
            .collect();
        assert_eq!(channel(&img, "normal.Z"), nz);
        // Background pixel stays the linear colour with coverage 0.
        assert_eq!(channel(&img, "B")[0], 1.0);
        assert_eq!(channel(&img, "A")[0], 0.0);
        assert_eq!(
            bytes,
            encode_exr(&f, &OutputOptions::default()).unwrap(),
            "deterministic bytes"
        );
    }

    fn sample_type(img: &exr::image::FlatImage, name: &str) -> SampleType {
        let ch = img.layer_data[0]
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap();
        match &ch.sample_data {
            FlatSamples::F16(_) => SampleType::F16,
            FlatSamples::F32(_) => SampleType::F32,
            FlatSamples::U32(_) => SampleType::U32,
        }
    }

    fn values(img: &exr::image::FlatImage, name: &str) -> Vec<f32> {
        let ch = img.layer_data[0]
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap();
        (0..ch.sample_data.len())
            .map(|i| ch.sample_data.value_by_flat_index(i).to_f32())
            .collect()
    }

    /// A frame big enough for several 16-row blocks, with smooth and noisy channels.
    fn big_frame() -> Frame {
        let (w, h) = (53u32, 70u32);
        let n = (w * h) as usize;
        let mut f = Frame::filled(w, h, glam::Vec3::new(0.2, 0.3, 0.4));
        for (i, p) in f.rgba.iter_mut().enumerate() {
            let (x, y) = ((i % w as usize) as f32, (i / w as usize) as f32);
            *p = [
                x / 53.0,
                (x * y).sin() * 3.0,
                1e-3 * y,
                (i % 3) as f32 * 0.5,
            ];
        }
        f.layers.push(FrameLayer {
            name: "depth",
            channels: &["Z"],
            data: (0..n).map(|i| 100.0 + (i as f32).sqrt()).collect(),
        });
        f
    }

    #[test]
    fn every_compression_is_lossless_and_zip_is_readable() {
        let f = big_frame();
        let want = read_back(&encode_exr(&f, &OutputOptions::default()).unwrap());
        for (c, name) in [
            (ExrCompression::Zip, Compression::ZIP16),
            (ExrCompression::Piz, Compression::PIZ),
            (ExrCompression::Rle, Compression::RLE),
            (ExrCompression::None, Compression::Uncompressed),
        ] {
            let opts = OutputOptions {
                exr_compression: c,
                ..OutputOptions::default()
            };
            let bytes = encode_exr(&f, &opts).unwrap();
            let img = read_back(&bytes);
            assert_eq!(img.layer_data[0].encoding.compression, name);
            for ch in ["R", "G", "B", "A", "depth.Z"] {
                assert_eq!(values(&img, ch), values(&want, ch), "{c:?} {ch}");
                let bits: Vec<u32> = values(&img, ch).iter().map(|v| v.to_bits()).collect();
                let orig: Vec<u32> = match ch {
                    "depth.Z" => f.layers[0].data.iter().map(|v| v.to_bits()).collect(),
                    _ => {
                        let k = ["R", "G", "B", "A"].iter().position(|x| *x == ch).unwrap();
                        f.rgba.iter().map(|p| p[k].to_bits()).collect()
                    }
                };
                assert_eq!(bits, orig, "{c:?} {ch}: bit for bit");
            }
            assert_eq!(bytes, encode_exr(&f, &opts).unwrap(), "deterministic");
        }
    }

    #[test]
    fn half_stores_colour_in_16_bits_and_layers_in_32() {
        let f = big_frame();
        let opts = OutputOptions {
            half: true,
            ..OutputOptions::default()
        };
        let img = read_back(&encode_exr(&f, &opts).unwrap());
        for (k, ch) in ["R", "G", "B", "A"].into_iter().enumerate() {
            assert_eq!(sample_type(&img, ch), SampleType::F16, "{ch}");
            let want: Vec<f32> = f
                .rgba
                .iter()
                .map(|p| f16::from_f32(p[k]).to_f32())
                .collect();
            assert_eq!(values(&img, ch), want, "{ch}: the nearest half");
        }
        assert_eq!(sample_type(&img, "depth.Z"), SampleType::F32);
        assert_eq!(values(&img, "depth.Z"), f.layers[0].data);
        let full = encode_exr(&f, &OutputOptions::default()).unwrap();
        assert!(encode_exr(&f, &opts).unwrap().len() < full.len());
    }

    #[test]
    fn exr_rejects_bad_layers() {
        let mut f = frame_with_layers();
        f.layers[1].data.pop();
        assert!(matches!(
            encode_exr(&f, &OutputOptions::default()),
            Err(ImageError::BadFrame(_))
        ));
        let mut f = frame_with_layers();
        let dup = f.layers[0].clone();
        f.layers.push(dup);
        assert!(matches!(
            encode_exr(&f, &OutputOptions::default()),
            Err(ImageError::BadFrame(_))
        ));
    }
}
