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
//! default is ZIP with 16-row blocks, which soltex writes itself: OpenEXR's split and
//! predictor ([`zip_words`]), then a zlib stream from [`deflate`], an encoder that looks only
//! for the repeats a render's floats have after the predictor (runs and two-byte patterns)
//! and codes the rest with each block's own Huffman codes. Any inflater reads it (the `exr`
//! crate's, zlib's in OpenEXR); against zlib-rs's level 1, which it replaced, photo 35 with
//! four AOVs encodes in half the instructions, into files 3 % larger (RGBA alone: 1 %
//! smaller). PIZ and RLE are the `exr` crate's encoders. Blocks are gathered in batches,
//! compressed in parallel on rayon's pool (each block's bytes depend on its own pixels only),
//! then written in increasing line order, so the bytes never depend on the thread count.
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

mod deflate;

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
    // Each channel's name and where its samples are, in the file's (sorted) order: the names
    // are those of `exr_channel_names`.
    let rgba = frame.rgba.as_flattened();
    let mut channels: Vec<(String, Plane)> = ["R", "G", "B", "A"]
        .iter()
        .enumerate()
        .map(|(c, n)| {
            let plane = Plane {
                data: rgba,
                stride: 4,
                offset: c,
            };
            (n.to_string(), plane)
        })
        .collect();
    for layer in &frame.layers {
        for (c, ch) in layer.channels.iter().enumerate() {
            let plane = Plane {
                data: &layer.data,
                stride: layer.channels.len(),
                offset: c,
            };
            channels.push((format!("{}.{ch}", layer.name), plane));
        }
    }
    channels.sort_by(|a, b| a.0.cmp(&b.0));
    if let Some(dup) = channels.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(ImageError::BadFrame(format!(
            "channel `{}` appears twice",
            dup[0].0
        )));
    }
    let (names, planes): (Vec<String>, Vec<Plane>) = channels.into_iter().unzip();
    let w = frame.width as usize;
    let line = |y: u32, block: &mut BlockBuf| {
        let y = (y - region.y0) as usize;
        for p in &planes {
            block.channel(
                &p.data[y * w * p.stride..(y + 1) * w * p.stride],
                p.stride,
                p.offset,
            );
        }
    };
    let mut out = std::io::Cursor::new(Vec::new());
    let spec = Spec::new(region, full, meta, &names, opts)?;
    write_blocks(&mut out, &spec, Rows::Parallel(&line))?;
    Ok(out.into_inner())
}

/// One channel of a frame in memory: sample x of (region) row y is
/// `data[(y * width + x) * stride + offset]`.
#[derive(Clone, Copy)]
struct Plane<'a> {
    data: &'a [f32],
    stride: usize,
    offset: usize,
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

/// Writes absolute row y of a frame in memory into a block, channel by channel.
type LineFn<'a> = dyn Fn(u32, &mut BlockBuf) + Sync + 'a;

/// Where a block's rows come from: a caller producing them in order (stitch), or a frame in
/// memory whose rows any thread may read (a render), so blocks are also gathered in parallel,
/// each straight from the frame's buffers into the block's bytes.
enum Rows<'a> {
    Sequential(&'a mut RowFn<'a>),
    Parallel(&'a LineFn<'a>),
}

/// One file's header and how its blocks are laid out.
struct Spec {
    header: exr::meta::header::Header,
    region: Rect,
    /// Per channel (file order): stored as 16-bit float.
    half: Vec<bool>,
    /// Bytes of one line of a block: every channel's samples.
    line_bytes: usize,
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
        let line_bytes = half.iter().map(|&h| if h { 2 } else { 4 } * w).sum();
        Ok(Spec {
            header,
            region,
            half,
            line_bytes,
        })
    }

    /// Whether blocks are ZIP's, which soltex compresses itself ([`zip_words`]).
    fn zip(&self) -> bool {
        self.header.compression == Compression::ZIP16
    }

    /// Fills `block` with the uncompressed block of `height` rows at region row `by`, each row
    /// written by `line` (its channels in order) through a [`BlockBuf`]: the lines in order,
    /// each line its channels in order, each sample in order — as 16-bit words for ZIP
    /// ([`zip_words`]), as native-endian bytes otherwise (what `UncompressedBlock` holds).
    fn fill_block(
        &self,
        by: usize,
        height: usize,
        block: &mut BlockData,
        mut line: impl FnMut(u32, &mut BlockBuf) -> Result<(), ImageError>,
    ) -> Result<(), ImageError> {
        // Every word or byte is written below: a reused buffer's old contents do not survive.
        let len = height * self.line_bytes;
        let target = if self.zip() {
            block.words.resize(len / 2, 0);
            Target::Words(&mut block.words)
        } else {
            block.bytes.resize(len, 0);
            Target::Bytes(&mut block.bytes)
        };
        let mut buf = BlockBuf {
            target,
            half: &self.half,
            at: 0,
            channel: 0,
        };
        for dy in 0..height {
            line(self.region.y0 + (by + dy) as u32, &mut buf)?;
        }
        debug_assert_eq!(buf.at, len, "every channel of every line");
        Ok(())
    }

    /// Compresses one block (`block` from [`Spec::fill_block`]) into the chunk the file holds.
    fn chunk(
        &self,
        headers: &[exr::meta::header::Header],
        index: exr::block::BlockIndex,
        block: &mut BlockData,
        scratch: &mut ZipScratch,
    ) -> exr::error::Result<exr::block::chunk::Chunk> {
        use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
        if self.zip() {
            let y = index.pixel_position.y() as i32 + self.region.y0 as i32;
            return Ok(Chunk {
                layer_index: 0,
                compressed_block: CompressedBlock::ScanLine(CompressedScanLineBlock {
                    y_coordinate: y,
                    compressed_pixels_le: zip_words(&block.words, scratch),
                }),
            });
        }
        let data = std::mem::take(&mut block.bytes);
        exr::block::UncompressedBlock { index, data }.compress_to_chunk(headers)
    }
}

/// A block's uncompressed samples: `words` for ZIP, `bytes` otherwise ([`Spec::fill_block`]).
#[derive(Default)]
struct BlockData {
    words: Vec<u16>,
    bytes: Vec<u8>,
}

/// Where [`BlockBuf`] writes.
enum Target<'b> {
    /// Each sample as little-endian 16-bit words (a 32-bit float: its low half, then its high
    /// half), so that word i holds the block's little-endian bytes 2i and 2i + 1.
    Words(&'b mut [u16]),
    /// Each sample's native-endian bytes.
    Bytes(&'b mut [u8]),
}

/// One block's uncompressed samples, written line by line and channel by channel.
struct BlockBuf<'b> {
    target: Target<'b>,
    /// Per channel (file order): stored as 16-bit float.
    half: &'b [bool],
    /// Byte offset of the next channel row, and that channel's index.
    at: usize,
    channel: usize,
}

impl BlockBuf<'_> {
    /// Appends the next channel's row: sample x is `px[x * stride + offset]`, for every x
    /// below `px.len() / stride`.
    fn channel(&mut self, px: &[f32], stride: usize, offset: usize) {
        let half = self.half[self.channel];
        self.channel = (self.channel + 1) % self.half.len();
        let len = px.len() / stride * if half { 2 } else { 4 };
        let at = self.at;
        self.at += len;
        match &mut self.target {
            Target::Words(w) => {
                // Every sample is 2 or 4 bytes: a row starts at a whole word.
                let out = &mut w[at / 2..(at + len) / 2];
                if half {
                    let samples = px.iter().skip(offset).step_by(stride);
                    for (v, o) in samples.zip(out.iter_mut()) {
                        *o = f16::from_f32(*v).to_bits();
                    }
                    return;
                }
                // A loop per stride, so that each reads its samples at a constant step.
                match stride {
                    1 => words_f32::<1>(px, offset, out),
                    2 => words_f32::<2>(px, offset, out),
                    3 => words_f32::<3>(px, offset, out),
                    4 => words_f32::<4>(px, offset, out),
                    _ => {
                        let samples = px.iter().skip(offset).step_by(stride);
                        for (v, o) in samples.zip(out.chunks_exact_mut(2)) {
                            let b = v.to_bits();
                            o.copy_from_slice(&[b as u16, (b >> 16) as u16]);
                        }
                    }
                }
            }
            Target::Bytes(bytes) => {
                let out = &mut bytes[at..at + len];
                let samples = px.iter().skip(offset).step_by(stride);
                if half {
                    for (v, o) in samples.zip(out.chunks_exact_mut(2)) {
                        o.copy_from_slice(&f16::from_f32(*v).to_ne_bytes());
                    }
                } else {
                    for (v, o) in samples.zip(out.chunks_exact_mut(4)) {
                        o.copy_from_slice(&v.to_ne_bytes());
                    }
                }
            }
        }
    }
}

/// Sample `offset` of each group of `S` floats of `px` as two words, low half first.
fn words_f32<const S: usize>(px: &[f32], offset: usize, out: &mut [u16]) {
    assert!(offset < S);
    for (p, o) in px.chunks_exact(S).zip(out.chunks_exact_mut(2)) {
        let b = p[offset].to_bits();
        o.copy_from_slice(&[b as u16, (b >> 16) as u16]);
    }
}

/// What a thread reuses from block to block: the predicted bytes, the deflated ones and the
/// encoder's tokens.
#[derive(Default)]
struct ZipScratch {
    predicted: Vec<u8>,
    z: Vec<u8>,
    deflate: deflate::Deflater,
}

/// OpenEXR's ZIP compression of one block from its little-endian bytes, given as words
/// ([`Target::Words`]): the bytes split into the even-offset half then the odd one, each byte
/// replaced by its difference to the previous one plus 128, then zlib ([`deflate`]). A block
/// that would not shrink is stored as it is, as the format says.
fn zip_words(words: &[u16], scratch: &mut ZipScratch) -> Vec<u8> {
    let h = words.len();
    if h == 0 {
        return Vec::new();
    }
    let n = 2 * h;
    // Split and predictor in one pass over the words: the even half is the words' low bytes,
    // the odd half their high bytes, so byte i of either half follows the same byte of word
    // i - 1 (no carried value: the compiler vectorises it). The even half's first byte is
    // kept as it is; the odd half's follows the even half's last.
    scratch.predicted.resize(n, 0);
    let (even, odd) = scratch.predicted[..n].split_at_mut(h);
    let (lo, hi) = (|w: u16| w as u8, |w: u16| (w >> 8) as u8);
    let pairs = words[1..].iter().zip(words);
    for ((e, o), (&w, &prev)) in even[1..].iter_mut().zip(odd[1..].iter_mut()).zip(pairs) {
        *e = lo(w).wrapping_sub(lo(prev)).wrapping_add(128);
        *o = hi(w).wrapping_sub(hi(prev)).wrapping_add(128);
    }
    even[0] = lo(words[0]);
    odd[0] = hi(words[0])
        .wrapping_sub(lo(words[h - 1]))
        .wrapping_add(128);
    let len = scratch
        .deflate
        .zlib(&scratch.predicted[..n], &mut scratch.z);
    if len < n {
        scratch.z[..len].to_vec()
    } else {
        words.iter().flat_map(|w| w.to_le_bytes()).collect()
    }
}

/// What a thread keeps between blocks: a block's samples and [`ZipScratch`].
struct Scratch {
    block: BlockData,
    zip: ZipScratch,
}

/// Buffers above this size are not kept after a block (a very wide frame's), so that a
/// thread holds at most a few of them between files.
const KEEP_SCRATCH_BYTES: usize = 4 << 20;

thread_local! {
    /// Each rayon worker's [`Scratch`], reused from block to block and from file to file, so
    /// that its buffers are allocated and cleared once, not once a block.
    static SCRATCH: std::cell::RefCell<Option<Scratch>> = const { std::cell::RefCell::new(None) };
}

/// `f` with this thread's [`Scratch`] (a fresh one if it is in use: `f` does not run rayon
/// work, so that does not happen, but nothing here relies on it).
fn with_scratch<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
    let fresh = || Scratch {
        block: BlockData::default(),
        zip: ZipScratch::default(),
    };
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut kept) => {
            let s = kept.get_or_insert_with(fresh);
            let r = f(s);
            if s.block.words.capacity() * 2 > KEEP_SCRATCH_BYTES {
                s.block.words = Vec::new();
            }
            for v in [&mut s.block.bytes, &mut s.zip.predicted, &mut s.zip.z] {
                if v.capacity() > KEEP_SCRATCH_BYTES {
                    *v = Vec::new();
                }
            }
            r
        }
        Err(_) => f(&mut fresh()),
    })
}

/// Blocks (of 16 rows) held at once: gathered (in parallel from a frame), compressed in
/// parallel, then written in order.
fn write_blocks<W: Write + Seek>(out: W, spec: &Spec, mut rows: Rows) -> Result<(), ImageError> {
    use exr::block::chunk::Chunk;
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
            let chunks: Vec<Result<Chunk, ImageError>> = match &mut rows {
                Rows::Sequential(row) => {
                    let mut data = Vec::with_capacity(batch.len());
                    for (_, b) in batch {
                        let (by, bh) = (b.pixel_position.y(), b.pixel_size.height());
                        let mut bytes = BlockData::default();
                        let filled = spec.fill_block(by, bh, &mut bytes, |y, block| {
                            row(y, &mut scratch)?;
                            for r in &scratch {
                                block.channel(r, 1, 0);
                            }
                            Ok(())
                        });
                        match filled {
                            Ok(()) => data.push(bytes),
                            Err(e) => {
                                failure = Some(e);
                                return Err(exr::error::Error::Aborted);
                            }
                        }
                    }
                    batch
                        .par_iter()
                        .zip(data)
                        .map(|((_, b), mut d)| {
                            with_scratch(|s| spec.chunk(headers, *b, &mut d, &mut s.zip))
                                .map_err(exr_err)
                        })
                        .collect()
                }
                Rows::Parallel(line) => batch
                    .par_iter()
                    .map(|(_, b)| {
                        with_scratch(|s| {
                            let (by, bh) = (b.pixel_position.y(), b.pixel_size.height());
                            spec.fill_block(by, bh, &mut s.block, |y, block| {
                                line(y, block);
                                Ok(())
                            })?;
                            spec.chunk(headers, *b, &mut s.block, &mut s.zip)
                                .map_err(exr_err)
                        })
                    })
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

    /// A xorshift generator (Marsaglia's 13/7/17): the tests' noise, here and in
    /// `deflate`'s tests. `seed` must not be 0.
    pub(super) fn xorshift(mut x: u64) -> impl FnMut() -> u64 {
        move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        }
    }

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

    /// OpenEXR's ZIP predictor as the format describes it, from a block's little-endian
    /// bytes: split into halves, then each byte of the split bytes less the previous one, plus
    /// 128 (what [`zip_words`]' single pass over words must equal before deflate).
    fn predicted_reference(raw: &[u8]) -> Vec<u8> {
        let n = raw.len();
        let mut split: Vec<u8> = raw.iter().step_by(2).copied().collect();
        split.extend(raw.iter().skip(1).step_by(2));
        let mut predicted = split.clone();
        for i in 1..n {
            predicted[i] = split[i].wrapping_sub(split[i - 1]).wrapping_add(128);
        }
        predicted
    }

    /// A zlib stream inflated by zlib-rs and by miniz_oxide, which must agree (the `exr`
    /// crate's reader, zune-inflate, reads every file the tests write).
    fn inflate(z: &[u8], n: usize) -> Vec<u8> {
        let mut out = vec![0u8; n + 1];
        let config = zlib_rs::InflateConfig::default();
        let (got, code) = zlib_rs::decompress_slice(&mut out, z, config);
        assert_eq!(code, zlib_rs::ReturnCode::Ok, "zlib-rs inflates it");
        let miniz = miniz_oxide::inflate::decompress_to_vec_zlib(z).expect("miniz inflates it");
        assert_eq!(got, &miniz[..], "zlib-rs and miniz_oxide agree");
        miniz
    }

    fn words_of(raw: &[u8]) -> Vec<u16> {
        raw.chunks_exact(2)
            .map(|p| u16::from_le_bytes([p[0], p[1]]))
            .collect()
    }

    #[test]
    fn zip_words_is_the_format_s_split_predictor_then_zlib() {
        // Smooth (compresses), noisy (stored as it is), tiny, and one scratch reused for all of
        // them in turn, larger blocks after smaller ones and back.
        let mut next = xorshift(0x2545_f491_4f6c_dd1d);
        let mut noise = || next() as u8;
        // A render's rows: stretches of one value (a background) between a smooth curve.
        let smooth: Vec<u8> = (0..40_000u32)
            .map(|i| match (i / 500) % 2 {
                0 => 0.25f32,
                _ => 100.0 + (i as f32 * 0.01).sin(),
            })
            .flat_map(f32::to_le_bytes)
            .collect();
        let noisy: Vec<u8> = (0..10_000).map(|_| noise()).collect();
        let blocks = [
            smooth.clone(),
            noisy,
            vec![7, 200],
            smooth[..4096].to_vec(),
            smooth,
        ];
        let mut scratch = ZipScratch::default();
        for (k, raw) in blocks.iter().enumerate() {
            let z = zip_words(&words_of(raw), &mut scratch);
            if z.len() >= raw.len() {
                assert_eq!(z, *raw, "stored as it is");
                assert!(
                    k == 1 || raw.len() < 16,
                    "only noise or a tiny block is stored"
                );
                continue;
            }
            let want = predicted_reference(raw);
            assert_eq!(inflate(&z, raw.len()), want, "{} bytes", raw.len());
        }
        assert_eq!(
            zip_words(&words_of(&blocks[1]), &mut scratch),
            blocks[1],
            "stored"
        );
        assert!(zip_words(&words_of(&blocks[0]), &mut scratch).len() < blocks[0].len() * 9 / 10);
        assert!(zip_words(&[], &mut scratch).is_empty());
    }

    #[test]
    fn incompressible_and_very_wide_blocks_read_back() {
        // Noise in every channel: ZIP blocks that do not shrink are stored as they are. A frame
        // 70 000 pixels wide: blocks above KEEP_SCRATCH_BYTES, whose buffers are not kept.
        let mut next = xorshift(0x9e37_79b9_7f4a_7c15);
        let mut noise = || f32::from_bits((next() as u32 & 0x807f_ffff) | 0x3f00_0000);
        for (w, h) in [(61u32, 37u32), (70_000, 3)] {
            let n = (w * h) as usize;
            let mut f = Frame::filled(w, h, glam::Vec3::ZERO);
            for p in f.rgba.iter_mut() {
                *p = [noise(), noise(), noise(), noise()];
            }
            f.layers.push(FrameLayer {
                name: "normal",
                channels: &["X", "Y", "Z"],
                data: (0..n * 3).map(|_| noise()).collect(),
            });
            for half in [false, true] {
                let opts = OutputOptions {
                    half,
                    ..OutputOptions::default()
                };
                let bytes = encode_exr(&f, &opts).unwrap();
                let img = read_back(&bytes);
                for (k, ch) in ["R", "G", "B", "A"].into_iter().enumerate() {
                    let want: Vec<f32> = f
                        .rgba
                        .iter()
                        .map(|p| {
                            if half {
                                f16::from_f32(p[k]).to_f32()
                            } else {
                                p[k]
                            }
                        })
                        .collect();
                    assert_eq!(values(&img, ch), want, "{w}x{h} half {half} {ch}");
                }
                let ny: Vec<f32> = f.layers[0]
                    .data
                    .iter()
                    .skip(1)
                    .step_by(3)
                    .copied()
                    .collect();
                assert_eq!(channel(&img, "normal.Y"), ny, "{w}x{h} half {half}");
                assert_eq!(bytes, encode_exr(&f, &opts).unwrap(), "deterministic");
            }
        }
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
