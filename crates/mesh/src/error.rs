//! [`MeshError`]: what can go wrong building, loading or checking a figure. Messages are
//! user-facing (they end up in a diagnostic beside the scene line); load errors name the file.

use std::fmt;
use std::path::PathBuf;

/// An error from a generator, a loader or [`crate::Mesh::validate`].
#[derive(Clone, Debug, PartialEq)]
pub enum MeshError {
    /// A generator argument is NaN, infinite, zero, negative or otherwise unusable.
    BadParameter {
        generator: &'static str,
        message: String,
    },
    /// A generator or file would produce more than [`crate::MAX_TRIANGLES`] triangles.
    TooLarge { what: String, triangles: u64 },
    /// The file could not be opened or read.
    Io { path: PathBuf, message: String },
    /// The sandbox refused the model file or a file it references (a scene error). `file`
    /// says what the model was reading (`its buffer 0 '../secret.bin'`); `None` is the model
    /// file itself.
    Refused {
        model: PathBuf,
        file: Option<String>,
        why: soltex_sandbox::Refusal,
    },
    /// The file name's extension is not one of `.obj`, `.gltf`, `.glb`.
    UnknownFormat { path: PathBuf },
    /// The file was read but is not a valid model of its format.
    Parse { path: PathBuf, message: String },
    /// The file is valid but uses something this crate does not draw (e.g. glTF lines).
    Unsupported { path: PathBuf, message: String },
    /// The geometry itself is broken: non-finite values, indices out of range, nothing to draw.
    /// `path` is the model file when the mesh came from one.
    Invalid {
        path: Option<PathBuf>,
        message: String,
    },
}

impl MeshError {
    pub(crate) fn bad(generator: &'static str, message: impl Into<String>) -> Self {
        MeshError::BadParameter {
            generator,
            message: message.into(),
        }
    }

    /// Attach a file path to an [`MeshError::Invalid`] that has none (used by the loaders).
    pub(crate) fn with_path(self, p: &std::path::Path) -> Self {
        match self {
            MeshError::Invalid {
                path: None,
                message,
            } => MeshError::Invalid {
                path: Some(p.to_path_buf()),
                message,
            },
            other => other,
        }
    }
}

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshError::BadParameter { generator, message } => write!(f, "{generator}: {message}"),
            MeshError::TooLarge { what, triangles } => write!(
                f,
                "{what} would have {triangles} triangles, more than the limit of {}",
                crate::MAX_TRIANGLES
            ),
            MeshError::Io { path, message } => {
                write!(f, "cannot read model '{}': {message}", path.display())
            }
            MeshError::Refused {
                model,
                file: None,
                why,
            } => write!(f, "cannot read model '{}': {why}", model.display()),
            MeshError::Refused {
                model,
                file: Some(file),
                why,
            } => write!(f, "model '{}': {file} is refused: {why}", model.display()),
            MeshError::UnknownFormat { path } => write!(
                f,
                "cannot load '{}': unknown model format (expected .obj, .gltf or .glb)",
                path.display()
            ),
            MeshError::Parse { path, message } => {
                write!(f, "model '{}' is malformed: {message}", path.display())
            }
            MeshError::Unsupported { path, message } => {
                write!(f, "model '{}' is not supported: {message}", path.display())
            }
            MeshError::Invalid {
                path: Some(path),
                message,
            } => write!(f, "model '{}' is invalid: {message}", path.display()),
            MeshError::Invalid {
                path: None,
                message,
            } => write!(f, "invalid figure: {message}"),
        }
    }
}

impl std::error::Error for MeshError {}
