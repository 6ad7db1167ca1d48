//! The image stage's error type. Every variant belongs to the CLI's exit-code class *Io*.

use std::fmt;
use std::path::PathBuf;

/// Why a picture could not be written. All of these map to exit status 1 (Io).
#[derive(Debug)]
pub enum ImageError {
    /// The output path's extension is neither `.png` nor `.exr`.
    UnsupportedExtension { path: PathBuf },
    /// The directory the output should go to does not exist.
    MissingDirectory { dir: PathBuf },
    /// What should be the output's directory exists and is not one (a file, a device).
    NotADirectory { dir: PathBuf },
    /// Something other than a regular file exists at the output path (a directory, a FIFO, a
    /// device, a socket, a symbolic link to anything): soltex neither writes into it nor
    /// replaces it. `what` describes it ("a named pipe (FIFO)", "a symbolic link to `x`").
    NotRegular { path: PathBuf, what: String },
    /// `error` concerns the name of a later frame of the render whose first frame is `base`,
    /// found before rendering.
    LaterFrame {
        frame: u32,
        base: PathBuf,
        error: Box<ImageError>,
    },
    /// The write was abandoned because the process is stopping on a signal.
    Interrupted { path: PathBuf },
    /// A file-system operation failed; `action` says which (`create`, `write`, `rename`, …).
    Io {
        action: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// The options cannot be honoured (e.g. `--depth 12`).
    BadOptions(String),
    /// The frame is inconsistent (sizes disagree, empty picture).
    BadFrame(String),
    /// A colour value is NaN (SPEC §5: an error, not a black pixel).
    NanPixel { x: u32, y: u32 },
    /// The encoder failed (`format` is `PNG` or `EXR`).
    Encode {
        format: &'static str,
        message: String,
    },
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ImageError::UnsupportedExtension { path } => write!(
                f,
                "cannot write `{}`: the output must end in .png or .exr",
                path.display()
            ),
            ImageError::MissingDirectory { dir } => {
                write!(
                    f,
                    "cannot write into `{}`: no such directory",
                    dir.display()
                )
            }
            ImageError::NotADirectory { dir } => {
                write!(f, "cannot write into `{}`: not a directory", dir.display())
            }
            ImageError::NotRegular { path, what } => {
                let rule = if what.starts_with("a symbolic link") {
                    "soltex never writes through a link nor replaces one"
                } else {
                    "soltex writes a new file or replaces a regular one, nothing else"
                };
                write!(
                    f,
                    "cannot write `{}`: it is {what}, not a regular file ({rule})",
                    path.display()
                )
            }
            ImageError::LaterFrame { frame, base, error } => write!(
                f,
                "{error}\n  = note: that is the name frame {frame} of `{}` would be written to, \
                 so it is refused before anything renders",
                base.display()
            ),
            ImageError::Interrupted { path } => write!(
                f,
                "the write of `{}` was abandoned: soltex is stopping on a signal",
                path.display()
            ),
            ImageError::Io {
                action,
                path,
                source,
            } => {
                write!(f, "cannot {action} `{}`: {source}", path.display())
            }
            ImageError::BadOptions(msg) => write!(f, "bad output options: {msg}"),
            ImageError::BadFrame(msg) => write!(f, "cannot write the picture: {msg}"),
            ImageError::NanPixel { x, y } => {
                write!(f, "pixel ({x}, {y}) has a NaN colour (not a number)")
            }
            ImageError::Encode { format, message } => {
                write!(f, "{format} encoding failed: {message}")
            }
        }
    }
}

impl std::error::Error for ImageError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ImageError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
