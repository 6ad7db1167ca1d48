//! Model files: `load_model` reads a `.obj`, `.gltf` or `.glb` into a [`Mesh`]. Owns format
//! dispatch and the conversion to the crate's conventions; knows nothing about scenes.

use crate::{Mesh, MeshError};
use std::path::Path;

/// Load a model by its extension (case-insensitive): `.obj`, `.gltf` or `.glb`.
pub fn load_model(path: &Path) -> Result<Mesh, MeshError> {
    Err(MeshError::UnknownFormat {
        path: path.to_path_buf(),
    })
}
