//! Output of finished frames: PNG (8- or 16-bit, sRGB or raw, optionally dithered) and OpenEXR
//! (32-bit float linear RGBA plus AOV layers, ZIP-compressed), written atomically, and the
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
//! 2. An encoder — [`encode_png`] or the EXR encoder ([`encode_exr`]), both into memory, so a
//!    failure while encoding never touches the file system.
//! 3. [`atomic`] — the bytes go to a temporary file in the target's directory, which is then
//!    renamed over the target; on any error the temporary file is removed. A failed render
//!    leaves no partial file (SPEC §8).
//!
//! **PNG alpha.** PNGs are RGBA with alpha = 255 (16-bit: 65535) everywhere: the background
//! colour (`bckcolor`) is part of the picture, as on the report's AED767 display, so a PNG
//! never shows a checkerboard where no figure is. The coverage alpha is kept in EXR only.
//!
//! **Errors.** Every [`ImageError`] belongs to the command line's exit-code class *Io*
//! (exit status 1): files that cannot be written, a missing directory, an extension that is
//! neither `.png` nor `.exr`, options or frames the writer cannot represent. Errors that
//! concern a file name it.
//!
//! **Determinism.** The bytes depend only on the frame and the options: dithering uses the
//! pixel position, PNG and EXR compression are deterministic (EXR blocks are written in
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
pub use sheet::{contact_sheet, to_rgba_image};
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

/// Options of one output file. EXR ignores `display`, `depth` and `dither`: it stores the
/// linear values as they are.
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
    /// sRGB, 8-bit, no dithering, fast deflate.
    fn default() -> Self {
        OutputOptions {
            display: DisplayMode::Srgb,
            depth: 8,
            dither: 0,
            compression: PngCompression::Fast,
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

/// Writes `frame` to `path` in the format of its extension (`.png` or `.exr`,
/// case-insensitive), atomically: either the complete file appears at `path` or nothing
/// changes there. An unknown extension or a missing directory is reported before any
/// encoding work.
pub fn write_frame(path: &Path, frame: &Frame, opts: &OutputOptions) -> Result<(), ImageError> {
    let format = Format::from_path(path)?;
    atomic::check_directory(path)?;
    let bytes = match format {
        Format::Png => encode_png(frame, opts)?,
        Format::Exr => encode_exr(frame)?,
    };
    atomic::write_atomic(path, &bytes)
}

/// Writes an 8-bit RGBA picture (a contact sheet) to a `.png` path, atomically like
/// [`write_frame`]. Any other extension is an error.
pub fn write_png_image(path: &Path, img: &image::RgbaImage) -> Result<(), ImageError> {
    if Format::from_path(path)? != Format::Png {
        return Err(ImageError::UnsupportedExtension {
            path: path.to_path_buf(),
        });
    }
    atomic::check_directory(path)?;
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
    if let Some(i) = frame.rgba.iter().position(|p| p.iter().any(|c| c.is_nan())) {
        let w = frame.width as usize;
        return Err(ImageError::NanPixel {
            x: (i % w) as u32,
            y: (i / w) as u32,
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
}
