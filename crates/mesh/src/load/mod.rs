//! Model files: [`load_model`] reads a `.obj` (through `tobj`) or a `.gltf`/`.glb` (through
//! `gltf`) into a [`Mesh`], every byte through the scene's [`Sandbox`]. Owns format dispatch,
//! the resolution of what a model references (glTF buffer URIs), the conversion to the crate's
//! conventions (faces, normals, node transforms) and the checks that turn broken files into
//! errors naming the path. Knows nothing about scenes or search paths: the caller resolves the
//! path and decides the sandbox's roots.
//!
//! - OBJ: the file's bytes are parsed in memory (by `obj_fast`, straight into the mesh the
//!   `tobj` path would give, bit for bit, for the files it takes; else by
//!   `tobj::load_obj_buf`, with a material loader that opens nothing): materials are
//!   ignored, so an `mtllib` line never opens a file (not even one that is a FIFO). Every
//!   polygon is one face, fanned into triangles from its first vertex; all objects and
//!   groups of the file are merged; vertex normals given by the file are normalised, and
//!   missing ones computed smooth (area-weighted average of the incident triangles).
//! - glTF 2.0: every triangle primitive of every mesh reachable from the default scene (or the
//!   first scene; or, if the file has no scene, every mesh untransformed) with the node
//!   transforms applied, normals by the inverse transpose. Every triangle is one face.
//!   Primitives of another mode (points, lines, strips, fans) are an error, as are
//!   `extensionsRequired` the `gltf` crate does not know. Images are never read.
//! - glTF buffers are resolved here, not by the `gltf` crate: a relative URI is
//!   percent-decoded and taken relative to the model's folder, a `file:` URI (`file:///abs`,
//!   `file://localhost/abs`, `file:rel`; no other host) names a path, and both are read
//!   through the sandbox; a `data:` URI is decoded (base64 or percent-encoded) within the size
//!   limit; any other scheme is unsupported. The model file and all its buffers together may
//!   be at most [`MAX_MODEL_BYTES`] bytes.
//! - The node graph is walked once with a visited set: a node reached twice (a child of two
//!   parents, a cycle, a root listed twice) is an error — glTF requires the hierarchy to be a
//!   forest, and a DAG of shared children would otherwise multiply the work exponentially.
//!   At most [`MAX_NODE_VISITS`] nodes and [`MAX_NODE_DEPTH`] levels are followed.
//!
//! This file holds dispatch, the shared checks and errors; the formats are in [`from_obj`] and
//! [`from_gltf`].

use crate::{MAX_TRIANGLES, Mesh, MeshError, Tri};
use glam::{Affine3A, Mat4, Vec3};
pub use soltex_sandbox::MAX_MODEL_BYTES;
use soltex_sandbox::{ReadError, Refusal, Sandbox};
use std::path::{Path, PathBuf};

mod from_gltf;
mod from_obj;
mod obj_fast;

use from_gltf::load_gltf;
pub use from_gltf::{MAX_NODE_DEPTH, MAX_NODE_VISITS};
use from_obj::load_obj;

/// The formats [`load_model`] reads, by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Obj,
    Gltf,
}

impl Format {
    /// The format of `path` by its extension (case-insensitive): `.obj`, `.gltf` or `.glb`.
    pub fn of(path: &Path) -> Result<Format, MeshError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("obj") => Ok(Format::Obj),
            Some("gltf") | Some("glb") => Ok(Format::Gltf),
            _ => Err(MeshError::UnknownFormat {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// Load a model by its extension (case-insensitive): `.obj`, `.gltf` or `.glb`, reading it and
/// every buffer it names through `sandbox` (whose refusals come back as
/// [`MeshError::Refused`]; an allowed file that cannot be read is [`MeshError::Io`]).
///
/// The result is validated: finite coordinates, indices in range, at least one triangle.
pub fn load_model(path: &Path, sandbox: &Sandbox) -> Result<Mesh, MeshError> {
    load_model_traced(path, sandbox, &mut |_| {})
}

/// [`load_model`], handing `read` the bytes of every file it reads, in order: the model, then
/// each glTF buffer read from a file (`data:` URIs are part of the model's bytes). A render
/// farm's fingerprint hashes them, so an edited model makes its frames stale.
pub fn load_model_traced(
    path: &Path,
    sandbox: &Sandbox,
    read: &mut dyn FnMut(&[u8]),
) -> Result<Mesh, MeshError> {
    // The sandbox's rules first (nothing is opened), so a refused path is reported as such
    // whatever its name.
    let checked = sandbox.check(path).map_err(|e| read_error(path, None, e))?;
    let format = Format::of(path)?;
    let bytes = soltex_sandbox::read_checked(&checked, MAX_MODEL_BYTES)
        .map_err(|e| read_error(path, None, e))?;
    read(&bytes);
    parse_traced(path, format, &bytes, sandbox, read)
}

/// Parse a model already in memory. `path` names it in messages and is the folder its glTF
/// buffers are relative to; they are read through `sandbox` (an empty sandbox refuses them
/// all, as the fuzz harness wants).
pub fn parse_model(
    path: &Path,
    format: Format,
    bytes: &[u8],
    sandbox: &Sandbox,
) -> Result<Mesh, MeshError> {
    parse_traced(path, format, bytes, sandbox, &mut |_| {})
}

fn parse_traced(
    path: &Path,
    format: Format,
    bytes: &[u8],
    sandbox: &Sandbox,
    read: &mut dyn FnMut(&[u8]),
) -> Result<Mesh, MeshError> {
    let mesh = match format {
        Format::Obj => load_obj(path, bytes)?,
        Format::Gltf => {
            let budget = MAX_MODEL_BYTES.saturating_sub(bytes.len() as u64);
            load_gltf(path, bytes, sandbox, budget, read)?
        }
    };
    if mesh.tris.is_empty() {
        return Err(invalid(path, "it contains no triangles"));
    }
    mesh.validate().map_err(|e| e.with_path(path))?;
    Ok(mesh)
}

/// A sandbox failure as a mesh error: `file` says what of the model was being read (`None`:
/// the model file itself).
fn read_error(model: &Path, file: Option<&str>, e: ReadError) -> MeshError {
    match (e, file) {
        (ReadError::Refused { why, .. }, _) => MeshError::Refused {
            model: model.to_path_buf(),
            file: file.map(str::to_string),
            why,
        },
        (ReadError::Io { message, .. }, None) => io_error(model, message),
        (ReadError::Io { message, .. }, Some(f)) => {
            io_error(model, format!("{f} cannot be read: {message}"))
        }
    }
}

fn io_error(path: &Path, message: impl Into<String>) -> MeshError {
    MeshError::Io {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn parse_error(path: &Path, message: impl Into<String>) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn unsupported(path: &Path, message: impl Into<String>) -> MeshError {
    MeshError::Unsupported {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> MeshError {
    MeshError::Invalid {
        path: Some(path.to_path_buf()),
        message: message.into(),
    }
}

fn too_large(path: &Path, triangles: u64) -> MeshError {
    MeshError::TooLarge {
        what: format!("model '{}'", path.display()),
        triangles,
    }
}

/// Check a part's indices before anything indexes with them.
fn check_indices(path: &Path, tris: &[Tri], vertices: usize, part: &str) -> Result<(), MeshError> {
    for (k, t) in tris.iter().enumerate() {
        if let Some(&bad) = t.v.iter().find(|&&i| i as usize >= vertices) {
            return Err(invalid(
                path,
                format!(
                    "{part}: triangle {} uses vertex {bad} but there are only {vertices} vertices",
                    k + 1
                ),
            ));
        }
    }
    Ok(())
}

/// Use the file's normals where they are usable (finite, non-zero: normalised), and computed
/// smooth normals elsewhere or when the file has none.
fn fill_normals(mesh: &mut Mesh, given: Option<Vec<Vec3>>) {
    let given = given
        .filter(|g| g.len() == mesh.positions.len())
        .map(|g| g.into_iter().map(Vec3::normalize_or_zero).collect());
    fill_normalised(mesh, given);
}

/// [`fill_normals`] with the file's normals already through `normalize_or_zero`, one a
/// vertex: a vector that is zero after it was zero, tiny or not finite, and is not used.
fn fill_normalised(mesh: &mut Mesh, given: Option<Vec<Vec3>>) {
    let usable = |n: &Vec3| *n != Vec3::ZERO && n.is_finite();
    match given {
        Some(g) if g.iter().all(usable) => mesh.normals = g,
        given => {
            mesh.compute_smooth_normals();
            for (n, f) in mesh.normals.iter_mut().zip(given.iter().flatten()) {
                if usable(f) {
                    *n = *f;
                }
            }
        }
    }
}

fn vec3s(flat: &[f32]) -> Vec<Vec3> {
    flat.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

#[cfg(test)]
mod tests;
