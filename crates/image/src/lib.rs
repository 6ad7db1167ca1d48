//! Output of finished frames: PNG (8- or 16-bit, sRGB or raw, optionally dithered) and OpenEXR
//! (32- or 16-bit float linear RGBA plus AOV layers, losslessly compressed), written atomically, and the
//! labelled contact sheet of `soltex batch`. This crate owns every byte soltex writes for a
//! picture; it knows nothing about scenes, scripts or rasterisation.
//!
//! # Design
//!
//! The only input is [`soltex_raster::Frame`]: linear RGBA `f32` (alpha = coverage) plus
//! optional [`soltex_raster::Layer`]s. Output goes through three steps, each a module:
//!
//! 1. [`transfer`] — the display transform: clamp to [0, 1], the exact piecewise sRGB OETF
//!    (unless [`DisplayMode::Raw`], which writes the linear values as the report's display
//!    did), then quantisation to 8 or 16 bits by rounding to nearest, or ordered (Bayer 8×8)
//!    dithering to `d` levels per channel when `afftype(d)` asked for it.
//! 2. An encoder — the one PNG encoder (`png_out`: [`encode_png`], [`tile::PngRowWriter`])
//!    or the one EXR encoder (`exr_out`: [`encode_exr`], [`tile::encode_exr_rows`]), both
//!    into memory or a stream, so a failure while encoding never touches the file system.
//!    Render and stitch outputs add the job's metadata ([`tile`]); the plain entry points
//!    ([`write_frame`], [`encode_png`], [`encode_exr`]) are the same encoders without it.
//! 3. [`atomic`] — the one writer of every output file: the bytes go to an anonymous
//!    (`O_TMPFILE`) or exclusively created, randomly named temporary in the target's
//!    directory, are synced, and become the target by `linkat` or `rename`; on any error or
//!    signal nothing partial remains. A target that exists and is not a regular file (a
//!    directory, FIFO, device, socket or symbolic link) is refused ([`check_output`], which the
//!    CLI calls before rendering). A failed render leaves no partial file (SPEC §8).
//!
//! **PNG colour.** PNGs are RGB, 8 or 16 bits, without alpha: the background colour
//! (`bckcolor`) is part of the picture, as on the report's AED767 display, so every frame is
//! opaque and a PNG never shows a checkerboard where no figure is. The coverage alpha is kept
//! in EXR only. Their colour chunks say how to show them: `sRGB` (with its `gAMA`/`cHRM`
//! fallbacks) by default, `gAMA` 1.0 with `cHRM` for `--display raw`'s linear values.
//!
//! **Errors.** Every [`ImageError`] belongs to the command line's exit-code class *Io*
//! (exit status 1): files that cannot be written, a missing directory, an extension that is
//! neither `.png` nor `.exr`, options or frames the writer cannot represent. Errors that
//! concern a file name it.
//!
//! **Determinism.** The bytes depend only on the frame and the options: dithering uses the
//! pixel's absolute position in the full frame (`Frame::origin` plus its place in the
//! frame), so a region of a frame written alone has the same pixels as that region of the
//! whole frame written; PNG and EXR compression are deterministic (EXR blocks are written in
//! increasing line order even when compressed in parallel).

pub mod atomic;
mod error;
mod exr_out;
mod font;
mod png_out;
mod sheet;
pub mod tile;
pub mod transfer;

pub use error::ImageError;
pub use exr_out::encode_exr;
pub use png_out::{encode_png, encode_rgba8_png};
pub use sheet::{contact_sheet, thumbnail, thumbnail_of, to_rgba_image};
pub use transfer::{srgb_oetf, to_rgba8, to_rgba16};

use soltex_raster::Frame;
use std::path::{Path, PathBuf};

/// How linear values become display values in PNG output (`--display`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DisplayMode {
    /// Apply the sRGB transfer function (the default): the PNG looks right on today's screens.
    #[default]
    Srgb,
    /// Write the clamped linear values directly, as the report's display did (`--display raw`).
    Raw,
}

/// Options of one output file. PNG ignores `half` and `exr_compression`; EXR ignores
/// `display`, `depth`, `dither` and `compression`: it stores the linear values as they are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutputOptions {
    /// Display transform for PNG.
    pub display: DisplayMode,
    /// Bits per channel of PNG output: 8 or 16 (`--depth`). Anything else is an error.
    pub depth: u8,
    /// `afftype(d)`: 0 = no dithering; d ≥ 1 = ordered dithering to d levels per channel
    /// (values k/(d−1), k = 0…d−1; d = 1 is treated as 2 levels, a dithered black/white
    /// threshold per channel). Applied after the display transform, to 8- and 16-bit PNG alike.
    pub dither: u32,
    /// How hard PNG output is deflated (`--png-compression`).
    pub compression: PngCompression,
    /// EXR colour and alpha as 16-bit floats instead of 32-bit (`--half`).
    pub half: bool,
    /// How EXR blocks are compressed (`--exr-compression`); every choice is lossless.
    pub exr_compression: ExrCompression,
}

/// EXR block compression, all lossless. Measured on photo 35 at 1280×1024 (benches/README.md):
/// `Zip` (the default, ZIP in 16-row blocks) gives the smallest files of the fast choices.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ExrCompression {
    #[default]
    Zip,
    Piz,
    Rle,
    None,
}

/// PNG deflate effort. `Fast` (the default) writes a 767×575 textured frame in about 10 ms
/// with files about 30 % larger than zlib's default level, which takes about 75 ms (measured
/// on the orange, photo 20); `Best` spends more time for the smallest files. The pixels are
/// the same either way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PngCompression {
    #[default]
    Fast,
    Best,
}

impl Default for OutputOptions {
    /// sRGB, 8-bit, no dithering, fast deflate; EXR 32-bit float, ZIP.
    fn default() -> Self {
        OutputOptions {
            display: DisplayMode::Srgb,
            depth: 8,
            dither: 0,
            compression: PngCompression::Fast,
            half: false,
            exr_compression: ExrCompression::Zip,
        }
    }
}

/// The file formats soltex writes, chosen by the output path's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Exr,
}

impl Format {
    /// The format for `path`'s extension (`.png` / `.exr`, case-insensitive).
    pub fn from_path(path: &Path) -> Result<Format, ImageError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("exr") => Ok(Format::Exr),
            _ => Err(ImageError::UnsupportedExtension {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// The path of frame number `frame` (1-based) of a render whose `-o` is `base`: frame 1 (and 0)
/// is `base` itself; frame n ≥ 2 is `<stem>-NNNN.<ext>` beside it (`out.png` → `out-0002.png`;
/// more digits past 9999; no extension stays without one).
pub fn frame_path(base: &Path, frame: u32) -> PathBuf {
    if frame <= 1 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match base.extension() {
        Some(ext) => format!("{stem}-{frame:04}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{frame:04}"),
    };
    base.with_file_name(name)
}

/// Checks, before any work, that a picture can be written at `path`: its extension is `.png`
/// or `.exr`, its directory exists, and nothing but a regular file is there (a directory,
/// FIFO, device, socket or symbolic link is refused: [`ImageError::NotRegular`]). Returns the
/// format. The writer checks again when it writes.
pub fn check_output(path: &Path) -> Result<Format, ImageError> {
    let format = Format::from_path(path)?;
    atomic::check_directory(path)?;
    atomic::check_target(path)?;
    Ok(format)
}

/// [`check_output`] for every frame name of a render whose `-o` is `base` that can be known
/// before it runs: `base` itself, and every entry of its folder named like one of its later
/// frames (`out-0002.png`, …), so that an output that would be refused is refused before
/// anything renders, not after the frames before it were written.
pub fn check_frame_outputs(base: &Path) -> Result<Format, ImageError> {
    let format = check_output(base)?;
    let dir = atomic::parent_dir(base);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(format);
    };
    let mut later: Vec<(u32, PathBuf)> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name();
            let n = frame_number(base, name.to_str()?)?;
            Some((n, frame_path(base, n)))
        })
        .collect();
    later.sort();
    for (frame, path) in later {
        atomic::check_target(&path).map_err(|e| ImageError::LaterFrame {
            frame,
            base: base.to_path_buf(),
            error: Box::new(e),
        })?;
    }
    Ok(format)
}

/// `Some(n)` when `name` is the file name [`frame_path`] gives frame n ≥ 2 of `base`.
fn frame_number(base: &Path, name: &str) -> Option<u32> {
    let stem = base.file_stem()?.to_str()?;
    let rest = name.strip_prefix(stem)?.strip_prefix('-')?;
    let digits = rest.split('.').next()?;
    let n: u32 = digits.parse().ok()?;
    let same = frame_path(base, n).file_name()? == name;
    (n >= 2 && same).then_some(n)
}

/// Writes `frame` to `path` in the format of its extension (`.png` or `.exr`,
/// case-insensitive), atomically: either the complete file appears at `path` or nothing
/// changes there. An unknown extension, a missing directory or a target that is not a regular
/// file is reported before any encoding work.
pub fn write_frame(path: &Path, frame: &Frame, opts: &OutputOptions) -> Result<(), ImageError> {
    let format = check_output(path)?;
    let bytes = match format {
        Format::Png => encode_png(frame, opts)?,
        Format::Exr => encode_exr(frame, opts)?,
    };
    atomic::write_atomic(path, &bytes)
}

/// Writes an 8-bit sRGB picture (a contact sheet) to a `.png` path, atomically like
/// [`write_frame`]. Any other extension is an error.
pub fn write_png_image(path: &Path, img: &image::RgbaImage) -> Result<(), ImageError> {
    if check_output(path)? != Format::Png {
        return Err(ImageError::UnsupportedExtension {
            path: path.to_path_buf(),
        });
    }
    let bytes = encode_rgba8_png(img)?;
    atomic::write_atomic(path, &bytes)
}

/// Checks that a frame is internally consistent and has no NaN colour (SPEC §5: a NaN that
/// reaches a pixel is an error). Layers may hold NaN (EXR stores it as is).
pub(crate) fn validate_frame(frame: &Frame) -> Result<(), ImageError> {
    if frame.width == 0 || frame.height == 0 {
        return Err(ImageError::BadFrame(format!(
            "the picture is {}×{}: both sides must be at least 1",
            frame.width, frame.height
        )));
    }
    let n = frame.width as usize * frame.height as usize;
    if frame.rgba.len() != n {
        return Err(ImageError::BadFrame(format!(
            "{}×{} frame holds {} pixels instead of {n}",
            frame.width,
            frame.height,
            frame.rgba.len()
        )));
    }
    for layer in &frame.layers {
        let want = n * layer.channels.len();
        if layer.channels.is_empty() || layer.data.len() != want {
            return Err(ImageError::BadFrame(format!(
                "layer `{}` holds {} values instead of {want}",
                layer.name,
                layer.data.len()
            )));
        }
    }
    let nan = |p: &[f32; 4]| p.iter().any(|c| c.is_nan());
    // Blocks of pixels tested 16 values at a time without a branch (the compiler's vector
    // compares: 3.7 → 1.1 M instructions for 767×575), the first NaN's position looked for
    // only in a block that has one.
    let any_nan = |b: &[[f32; 4]]| {
        let values = b.as_flattened();
        let mut lanes = [false; 16];
        for c in values.chunks_exact(16) {
            for (l, v) in lanes.iter_mut().zip(c) {
                *l |= v.is_nan();
            }
        }
        let rest = values.chunks_exact(16).remainder();
        rest.iter().any(|v| v.is_nan()) | lanes.iter().any(|&l| l)
    };
    let block = frame.rgba.chunks(1024).position(any_nan);
    if let Some(i) = block.and_then(|b| {
        let at = b * 1024;
        frame.rgba[at..].iter().position(nan).map(|i| at + i)
    }) {
        // Absolute coordinates in the full frame (a region's origin added).
        let w = frame.width as usize;
        return Err(ImageError::NanPixel {
            x: frame.origin.0.saturating_add((i % w) as u32),
            y: frame.origin.1.saturating_add((i / w) as u32),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_path_numbering() {
        let base = Path::new("renders/out.png");
        assert_eq!(frame_path(base, 0), PathBuf::from("renders/out.png"));
        assert_eq!(frame_path(base, 1), PathBuf::from("renders/out.png"));
        assert_eq!(frame_path(base, 2), PathBuf::from("renders/out-0002.png"));
        assert_eq!(frame_path(base, 3), PathBuf::from("renders/out-0003.png"));
        assert_eq!(
            frame_path(base, 12345),
            PathBuf::from("renders/out-12345.png")
        );
        assert_eq!(
            frame_path(Path::new("a.b.EXR"), 2),
            PathBuf::from("a.b-0002.EXR")
        );
        assert_eq!(
            frame_path(Path::new("noext"), 2),
            PathBuf::from("noext-0002")
        );
    }

    #[test]
    fn frame_names_are_recognised() {
        let base = Path::new("d/out.png");
        assert_eq!(frame_number(base, "out-0002.png"), Some(2));
        assert_eq!(frame_number(base, "out-12345.png"), Some(12345));
        for not in [
            "out.png",
            "out-0001.png",
            "out-0002.PNG",
            "out-002.png",
            "out-+002.png",
            "out-0002.png.tmp",
            "outx-0002.png",
        ] {
            assert_eq!(frame_number(base, not), None, "{not}");
        }
    }

    #[cfg(unix)]
    #[test]
    fn later_frames_that_exist_are_checked_before_rendering() {
        let dir = std::env::temp_dir().join(format!("soltex-frames-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let base = dir.join("out.png");
        std::fs::write(dir.join("out-0002.png"), b"old frame").unwrap();
        assert!(check_frame_outputs(&base).is_ok());
        std::fs::create_dir(dir.join("out-0003.png")).unwrap();
        std::os::unix::fs::symlink("/etc/passwd", dir.join("out-0004.png")).unwrap();
        let err = check_frame_outputs(&base).unwrap_err().to_string();
        assert!(
            err.contains("out-0003.png") && err.contains("a directory"),
            "{err}"
        );
        assert!(err.contains("frame 3 of `"), "{err}");
        std::fs::remove_dir(dir.join("out-0003.png")).unwrap();
        let err = check_frame_outputs(&base).unwrap_err().to_string();
        assert!(
            err.contains("out-0004.png") && err.contains("/etc/passwd"),
            "{err}"
        );
        // Other names are none of its business.
        std::fs::remove_file(dir.join("out-0004.png")).unwrap();
        std::fs::create_dir(dir.join("other-0002.png")).unwrap();
        assert!(check_frame_outputs(&base).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn format_by_extension() {
        assert_eq!(
            Format::from_path(Path::new("x.PNG")).ok(),
            Some(Format::Png)
        );
        assert_eq!(
            Format::from_path(Path::new("x.Exr")).ok(),
            Some(Format::Exr)
        );
        assert!(matches!(
            Format::from_path(Path::new("x.jpg")),
            Err(ImageError::UnsupportedExtension { .. })
        ));
        assert!(Format::from_path(Path::new("png")).is_err());
    }

    #[test]
    fn validation_catches_bad_frames() {
        let mut f = Frame::filled(2, 2, glam::Vec3::ZERO);
        assert!(validate_frame(&f).is_ok());
        f.rgba[3][1] = f32::NAN;
        match validate_frame(&f) {
            Err(ImageError::NanPixel { x: 1, y: 1 }) => {}
            other => panic!("{other:?}"),
        }
        f.rgba.pop();
        assert!(matches!(validate_frame(&f), Err(ImageError::BadFrame(_))));
        let f = Frame::filled(0, 3, glam::Vec3::ZERO);
        assert!(matches!(validate_frame(&f), Err(ImageError::BadFrame(_))));
    }

    /// The first NaN in pixel order is named, whichever block of pixels and channel it is in
    /// and whatever NaNs follow it; a NaN of any payload or sign counts.
    #[test]
    fn the_first_nan_is_named_in_any_block_and_channel() {
        let mut f = Frame::filled(100, 50, glam::Vec3::ONE);
        assert!(validate_frame(&f).is_ok());
        for (at, c) in [
            (4999, 3),
            (3072, 0),
            (2047, 2),
            (1024, 1),
            (1023, 3),
            (7, 0),
        ] {
            f.rgba[at][c] = if c % 2 == 0 {
                f32::NAN
            } else {
                -f32::from_bits(0x7f80_0001)
            };
            let (x, y) = ((at % 100) as u32, (at / 100) as u32);
            match validate_frame(&f) {
                Err(ImageError::NanPixel { x: a, y: b }) if (a, b) == (x, y) => {}
                other => panic!("NaN at {at}: {other:?}"),
            }
        }
        f.rgba[7][0] = f32::INFINITY;
        assert!(matches!(
            validate_frame(&f),
            Err(ImageError::NanPixel { x: 23, y: 10 })
        ));
    }
}
