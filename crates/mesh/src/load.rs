//! Model files: [`load_model`] reads a `.obj` (through `tobj`) or a `.gltf`/`.glb` (through
//! `gltf`) into a [`Mesh`], every byte through the scene's [`Sandbox`]. Owns format dispatch,
//! the resolution of what a model references (glTF buffer URIs), the conversion to the crate's
//! conventions (faces, normals, node transforms) and the checks that turn broken files into
//! errors naming the path. Knows nothing about scenes or search paths: the caller resolves the
//! path and decides the sandbox's roots.
//!
//! - OBJ: the file's bytes are parsed in memory (`tobj::load_obj_buf`) with a material loader
//!   that opens nothing: materials are ignored, so an `mtllib` line never opens a file (not
//!   even one that is a FIFO). Every polygon is one face, fanned into triangles from its first
//!   vertex; all objects and groups of the file are merged; vertex normals given by the file
//!   are normalised, and missing ones computed smooth (area-weighted average of the incident
//!   triangles).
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

use crate::{MAX_TRIANGLES, Mesh, MeshError, Tri};
use glam::{Affine3A, Mat4, Vec3};
pub use soltex_sandbox::MAX_MODEL_BYTES;
use soltex_sandbox::{ReadError, Refusal, Sandbox};
use std::path::{Path, PathBuf};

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
    let given = given.filter(|g| g.len() == mesh.positions.len());
    let needs_computed = given.as_ref().is_none_or(|g| {
        g.iter()
            .any(|n| n.normalize_or_zero() == Vec3::ZERO || !n.is_finite())
    });
    if needs_computed {
        mesh.compute_smooth_normals();
    } else {
        mesh.normals = vec![Vec3::ZERO; mesh.positions.len()];
    }
    if let Some(g) = given {
        for (n, f) in mesh.normals.iter_mut().zip(g) {
            let f = f.normalize_or_zero();
            if f != Vec3::ZERO && f.is_finite() {
                *n = f;
            }
        }
    }
}

fn vec3s(flat: &[f32]) -> Vec<Vec3> {
    flat.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

fn load_obj(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    // No triangulation by tobj: we fan each polygon ourselves so that it stays one face.
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are ignored: the loader opens nothing and says so (tobj keeps the error in
    // the materials result, which is dropped).
    let no_materials = |_: &Path| -> tobj::MTLLoadResult { Err(tobj::LoadError::OpenFileFailed) };
    let mut reader = std::io::Cursor::new(bytes);
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &opts, no_materials).map_err(|e| match e {
            // The bytes are in memory: a read error is a line that is not UTF-8.
            tobj::LoadError::ReadError => parse_error(path, "it is not UTF-8 text"),
            _ => parse_error(path, e.to_string()),
        })?;
    let mut parts = Vec::with_capacity(models.len());
    let mut total: u64 = 0;
    for model in &models {
        let m = &model.mesh;
        let positions = vec3s(&m.positions);
        let arities: Vec<u32> = if m.face_arities.is_empty() {
            vec![3; m.indices.len() / 3]
        } else {
            m.face_arities.clone()
        };
        total += arities
            .iter()
            .map(|&a| u64::from(a.saturating_sub(2)))
            .sum::<u64>();
        if total > MAX_TRIANGLES {
            return Err(too_large(path, total));
        }
        let mut tris = Vec::new();
        let mut face_count = 0;
        let mut at = 0usize;
        for &arity in &arities {
            let arity = arity as usize;
            let Some(poly) = m.indices.get(at..at + arity) else {
                return Err(parse_error(
                    path,
                    format!(
                        "object '{}': face list is shorter than its arities",
                        model.name
                    ),
                ));
            };
            at += arity;
            if arity < 3 {
                continue;
            }
            face_count += 1;
            for k in 1..arity - 1 {
                tris.push(Tri {
                    v: [poly[0], poly[k], poly[k + 1]],
                    face: face_count,
                });
            }
        }
        check_indices(
            path,
            &tris,
            positions.len(),
            &format!("object '{}'", model.name),
        )?;
        let given = (!m.normals.is_empty()).then(|| vec3s(&m.normals));
        let mut mesh = Mesh {
            positions,
            normals: Vec::new(),
            tris,
            face_count,
        };
        fill_normals(&mut mesh, given);
        parts.push(mesh);
    }
    let refs: Vec<&Mesh> = parts.iter().collect();
    Ok(Mesh::merge(&refs))
}

/// Deepest node hierarchy followed.
pub const MAX_NODE_DEPTH: usize = 256;
/// Most nodes visited in one file's scene.
pub const MAX_NODE_VISITS: usize = 1 << 16;

fn load_gltf(
    path: &Path,
    bytes: &[u8],
    sandbox: &Sandbox,
    budget: u64,
    read: &mut dyn FnMut(&[u8]),
) -> Result<Mesh, MeshError> {
    // Last line of defence: the `gltf` crates index their own arrays while validating and
    // reading; a panic there must not take the program down (SPEC §8).
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        load_gltf_inner(path, bytes, sandbox, budget, read)
    }))
    .unwrap_or_else(|_| Err(parse_error(path, "the glTF reader failed on this file")))
}

fn load_gltf_inner(
    path: &Path,
    bytes: &[u8],
    sandbox: &Sandbox,
    budget: u64,
    read: &mut dyn FnMut(&[u8]),
) -> Result<Mesh, MeshError> {
    // gltf 1.4 subtracts the header's size from the GLB's declared length unchecked (an
    // overflow panic in a debug build; found by the model_loaders fuzz target).
    if bytes.starts_with(b"glTF")
        && let Some(len) = bytes.get(8..12)
    {
        let declared = u32::from_le_bytes([len[0], len[1], len[2], len[3]]);
        if declared < 12 {
            return Err(parse_error(
                path,
                format!(
                    "its GLB header declares a length of {declared} bytes, less than the header"
                ),
            ));
        }
    }
    let gltf = gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| gltf_error(path, e))?;
    // gltf-json 1.4's validation indexes `accessors` by a primitive's POSITION before checking
    // it (a panic on a bad index): check attribute indices first, then validate.
    let root = gltf.document.into_json();
    for (mi, mesh) in root.meshes.iter().enumerate() {
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            if let Some(bad) = prim
                .attributes
                .values()
                .find(|a| a.value() >= root.accessors.len())
            {
                return Err(parse_error(
                    path,
                    format!(
                        "mesh {mi} primitive {pi} names accessor {} but there are only {}",
                        bad.value(),
                        root.accessors.len()
                    ),
                ));
            }
        }
    }
    let doc = gltf::Document::from_json(root).map_err(|e| gltf_error(path, e))?;
    let buffers = gltf_buffers(path, &doc, gltf.blob, sandbox, budget, read)?;
    let mut parts = Vec::new();
    let mut total: u64 = 0;
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    match scene {
        Some(scene) => {
            let mut visited = vec![false; doc.nodes().len()];
            let mut visits = 0usize;
            let mut stack: Vec<(gltf::Node, Mat4, usize)> =
                scene.nodes().map(|n| (n, Mat4::IDENTITY, 0)).collect();
            while let Some((node, parent, depth)) = stack.pop() {
                let seen = visited.get_mut(node.index()).ok_or_else(|| {
                    parse_error(path, format!("node {} does not exist", node.index()))
                })?;
                if std::mem::replace(seen, true) {
                    return Err(parse_error(
                        path,
                        format!(
                            "node {} is reached more than once (a child of two nodes, its own \
                             descendant, or a root listed twice): a glTF node hierarchy must \
                             be a tree",
                            node.index()
                        ),
                    ));
                }
                visits += 1;
                if visits > MAX_NODE_VISITS {
                    return Err(parse_error(
                        path,
                        format!("its scene has more than {MAX_NODE_VISITS} nodes"),
                    ));
                }
                if depth > MAX_NODE_DEPTH {
                    return Err(parse_error(
                        path,
                        format!("the node hierarchy is deeper than {MAX_NODE_DEPTH}"),
                    ));
                }
                let world_from_node = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
                if let Some(mesh) = node.mesh() {
                    gltf_mesh(
                        path,
                        &mesh,
                        &buffers,
                        world_from_node,
                        &mut parts,
                        &mut total,
                    )?;
                }
                for child in node.children() {
                    stack.push((child, world_from_node, depth + 1));
                }
            }
        }
        None => {
            for mesh in doc.meshes() {
                gltf_mesh(
                    path,
                    &mesh,
                    &buffers,
                    Mat4::IDENTITY,
                    &mut parts,
                    &mut total,
                )?;
            }
        }
    }
    let refs: Vec<&Mesh> = parts.iter().collect();
    Ok(Mesh::merge(&refs))
}

/// The document's buffers, each named in messages (`its buffer 1 'parts.bin'`), together at
/// most `budget` bytes.
fn gltf_buffers(
    path: &Path,
    doc: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    sandbox: &Sandbox,
    mut budget: u64,
    read: &mut dyn FnMut(&[u8]),
) -> Result<Vec<Vec<u8>>, MeshError> {
    let mut buffers = Vec::new();
    for buffer in doc.buffers() {
        let mut data = match buffer.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                parse_error(
                    path,
                    format!(
                        "its buffer {} is the binary chunk, but there is none (left)",
                        buffer.index()
                    ),
                )
            })?,
            gltf::buffer::Source::Uri(uri) => {
                let what = format!("its buffer {} {}", buffer.index(), show_uri(uri));
                let data = read_uri(path, &what, uri, sandbox, budget)?;
                if !has_scheme(uri, "data") {
                    read(&data);
                }
                data
            }
        };
        budget = budget.saturating_sub(data.len() as u64);
        if data.len() < buffer.length() {
            return Err(parse_error(
                path,
                format!(
                    "its buffer {} declares {} bytes but has only {}",
                    buffer.index(),
                    buffer.length(),
                    data.len()
                ),
            ));
        }
        while !data.len().is_multiple_of(4) {
            data.push(0);
        }
        buffers.push(data);
    }
    Ok(buffers)
}

/// A URI for a message: quoted, a long one cut; a `data:` URI not shown.
fn show_uri(uri: &str) -> String {
    if has_scheme(uri, "data") {
        return "(a data: URI)".to_string();
    }
    let mut end = uri.len().min(200);
    while !uri.is_char_boundary(end) {
        end -= 1;
    }
    if end < uri.len() {
        format!("'{}…'", &uri[..end])
    } else {
        format!("'{uri}'")
    }
}

/// Whether `uri` starts with the scheme `scheme:` (case-insensitive).
fn has_scheme(uri: &str, scheme: &str) -> bool {
    uri.len() > scheme.len()
        && uri.as_bytes()[scheme.len()] == b':'
        && uri[..scheme.len()].eq_ignore_ascii_case(scheme)
}

/// The URI's scheme, if it has one (RFC 3986: a letter, then letters, digits, `+-.`, then `:`,
/// before any `/`, `?` or `#`).
fn scheme_of(uri: &str) -> Option<&str> {
    let colon = uri.find(':')?;
    let s = &uri[..colon];
    let mut chars = s.chars();
    let first = chars.next()?;
    (first.is_ascii_alphabetic()
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.')))
    .then_some(s)
}

/// Percent-decodes a URI path into a file path (any bytes but NUL).
fn uri_path(path: &Path, what: &str, encoded: &str) -> Result<PathBuf, MeshError> {
    use std::os::unix::ffi::OsStrExt;
    let bytes = urlencoding::decode_binary(encoded.as_bytes());
    if bytes.is_empty() || bytes.contains(&0) {
        return Err(parse_error(
            path,
            format!("{what} is not a usable path (it is empty or contains a NUL byte)"),
        ));
    }
    Ok(PathBuf::from(std::ffi::OsStr::from_bytes(&bytes)))
}

/// A buffer's bytes from its URI, at most `budget` of them.
fn read_uri(
    path: &Path,
    what: &str,
    uri: &str,
    sandbox: &Sandbox,
    budget: u64,
) -> Result<Vec<u8>, MeshError> {
    let too_large = |size: u64| MeshError::Refused {
        model: path.to_path_buf(),
        file: Some(what.to_string()),
        why: Refusal::TooLarge {
            size: size.saturating_add(MAX_MODEL_BYTES - budget),
            limit: MAX_MODEL_BYTES,
        },
    };
    let file = match scheme_of(uri) {
        Some(s) if s.eq_ignore_ascii_case("data") => {
            let rest = &uri[5..];
            let Some((header, payload)) = rest.split_once(',') else {
                return Err(parse_error(
                    path,
                    format!("{what} has no ',' before the data"),
                ));
            };
            let is_base64 = header.len() >= 7
                && header.is_char_boundary(header.len() - 7)
                && header[header.len() - 7..].eq_ignore_ascii_case(";base64");
            let decoded_bound = if is_base64 {
                payload.len() as u64 / 4 * 3 + 3
            } else {
                payload.len() as u64
            };
            if decoded_bound > budget.saturating_add(3) {
                return Err(too_large(decoded_bound));
            }
            return if is_base64 {
                base64::decode(payload.trim_end())
                    .map_err(|e| parse_error(path, format!("{what} has invalid base64 ({e})")))
            } else {
                Ok(urlencoding::decode_binary(payload.as_bytes()).into_owned())
            };
        }
        Some(s) if s.eq_ignore_ascii_case("file") => {
            let rest = &uri[5..];
            let local = match rest.strip_prefix("//") {
                None => rest,
                Some(after) => {
                    let slash = after.find('/').unwrap_or(after.len());
                    let host = &after[..slash];
                    if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
                        return Err(unsupported(
                            path,
                            format!(
                                "{what} names the host '{host}'; a file: URI may name only \
                                 this machine (file:///path)"
                            ),
                        ));
                    }
                    &after[slash..]
                }
            };
            uri_path(path, what, local)?
        }
        Some(s) => {
            return Err(unsupported(
                path,
                format!(
                    "{what} uses the URI scheme '{s}:'; only relative paths, file: and data: \
                     URIs are read"
                ),
            ));
        }
        None => uri_path(path, what, uri)?,
    };
    let full = if file.is_absolute() {
        file
    } else {
        path.parent().unwrap_or(Path::new(".")).join(file)
    };
    let checked = sandbox
        .check(&full)
        .map_err(|e| read_error(path, Some(what), e))?;
    if checked.len() > budget {
        return Err(too_large(checked.len()));
    }
    match soltex_sandbox::read_checked(&checked, budget) {
        Err(ReadError::Refused {
            why: Refusal::TooLarge { size, .. },
            ..
        }) => Err(too_large(size)),
        r => r.map_err(|e| read_error(path, Some(what), e)),
    }
}

fn gltf_error(path: &Path, e: gltf::Error) -> MeshError {
    match e {
        gltf::Error::Io(e) => io_error(path, e.to_string()),
        other => parse_error(path, other.to_string()),
    }
}

fn gltf_mesh(
    path: &Path,
    mesh: &gltf::Mesh,
    buffers: &[Vec<u8>],
    world_from_mesh: Mat4,
    parts: &mut Vec<Mesh>,
    total: &mut u64,
) -> Result<(), MeshError> {
    let mesh_name = match mesh.name() {
        Some(n) => format!("mesh '{n}'"),
        None => format!("mesh {}", mesh.index()),
    };
    if !world_from_mesh.is_finite() {
        return Err(invalid(
            path,
            format!("{mesh_name}: its node transform is not finite"),
        ));
    }
    let affine = Affine3A::from_mat4(world_from_mesh);
    for prim in mesh.primitives() {
        let part = format!("{mesh_name} primitive {}", prim.index());
        if prim.mode() != gltf::mesh::Mode::Triangles {
            return Err(MeshError::Unsupported {
                path: path.to_path_buf(),
                message: format!(
                    "{part} is drawn as {:?}; only triangle primitives are supported",
                    prim.mode()
                ),
            });
        }
        // The `gltf` reader asserts (in debug builds) or panics on these instead of failing.
        use gltf::accessor::{DataType, Dimensions};
        use gltf::mesh::Semantic;
        let check = |acc: gltf::Accessor, what: &str, dims: Dimensions, types: &[DataType]| {
            let elem = acc.size();
            let stride_ok = acc
                .view()
                .is_none_or(|v| v.stride().is_none_or(|s| s >= elem));
            if acc.dimensions() != dims || !types.contains(&acc.data_type()) {
                Err(MeshError::Unsupported {
                    path: path.to_path_buf(),
                    message: format!(
                        "{part}: {what} is {:?} of {:?}; expected {dims:?} of {types:?}",
                        acc.dimensions(),
                        acc.data_type()
                    ),
                })
            } else if acc.sparse().is_some() {
                Err(MeshError::Unsupported {
                    path: path.to_path_buf(),
                    message: format!("{part}: {what} is a sparse accessor"),
                })
            } else if acc.count() == 0 || !stride_ok {
                Err(parse_error(
                    path,
                    format!("{part}: {what} is empty or has a bad byte stride"),
                ))
            } else {
                Ok(())
            }
        };
        match prim.get(&Semantic::Positions) {
            Some(acc) => check(acc, "POSITION", Dimensions::Vec3, &[DataType::F32])?,
            None => return Err(parse_error(path, format!("{part} has no POSITION"))),
        }
        if let Some(acc) = prim.get(&Semantic::Normals) {
            check(acc, "NORMAL", Dimensions::Vec3, &[DataType::F32])?;
        }
        if let Some(acc) = prim.indices() {
            let types = [DataType::U8, DataType::U16, DataType::U32];
            check(acc, "the index accessor", Dimensions::Scalar, &types)?;
        }
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
        let positions: Vec<Vec3> = reader
            .read_positions()
            .ok_or_else(|| parse_error(path, format!("{part} has no readable POSITION")))?
            .map(Vec3::from)
            .collect();
        let indices: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..positions.len() as u32).collect(),
        };
        if !indices.len().is_multiple_of(3) {
            return Err(invalid(
                path,
                format!("{part} has {} indices, not a multiple of 3", indices.len()),
            ));
        }
        *total += indices.len() as u64 / 3;
        if *total > MAX_TRIANGLES {
            return Err(too_large(path, *total));
        }
        let tris: Vec<Tri> = indices
            .chunks_exact(3)
            .enumerate()
            .map(|(k, c)| Tri {
                v: [c[0], c[1], c[2]],
                face: k as u32 + 1,
            })
            .collect();
        check_indices(path, &tris, positions.len(), &part)?;
        let given: Option<Vec<Vec3>> = reader.read_normals().map(|n| n.map(Vec3::from).collect());
        if let Some(g) = &given
            && g.len() != positions.len()
        {
            return Err(invalid(
                path,
                format!(
                    "{part} has {} normals for {} vertices",
                    g.len(),
                    positions.len()
                ),
            ));
        }
        let mut m = Mesh {
            positions,
            normals: Vec::new(),
            face_count: tris.len() as u32,
            tris,
        };
        // Normals are filled in the mesh's own frame, then moved with it (inverse transpose).
        fill_normals(&mut m, given);
        m.transform(&affine);
        parts.push(m);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// Loads through a sandbox over the fixtures and the scratch folders.
    fn load(path: &Path) -> Result<Mesh, MeshError> {
        let roots = [
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data"),
            std::env::temp_dir(),
        ];
        load_model(path, &Sandbox::new(roots))
    }

    fn data(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name)
    }

    /// A fresh scratch folder under the target dir for files a test writes.
    fn scratch(test: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("soltex-mesh-{}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, bytes).expect("write fixture");
        p
    }

    fn assert_outward_closed(m: &Mesh, centre: Vec3) {
        for t in &m.tris {
            let [a, b, c] = t.v.map(|i| m.positions[i as usize]);
            let g = (b - a).cross(c - a);
            let mid = (a + b + c) / 3.0;
            assert!(g.dot(mid - centre) > 0.0, "triangle {t:?} winds inward");
        }
        for n in &m.normals {
            assert!((n.length() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn obj_tetrahedron_without_normals() {
        let m = load(&data("tetra.obj")).expect("loads");
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.tris.len(), 4);
        assert_eq!(m.face_count, 4);
        assert_outward_closed(&m, Vec3::splat(0.25));
        // Computed smooth normals point away from the centre.
        for (n, p) in m.normals.iter().zip(&m.positions) {
            assert!(n.dot(*p - Vec3::splat(0.25)) > 0.0, "{n} at {p}");
        }
        // The origin corner's normal is the area-weighted mean of −x, −y, −z faces.
        assert!((m.normals[0] - Vec3::splat(-1.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn obj_quad_with_normals_is_one_face() {
        let m = load(&data("quad_normals.obj")).expect("loads");
        assert_eq!(m.tris.len(), 2);
        assert_eq!(m.face_count, 1);
        assert!(m.tris.iter().all(|t| t.face == 1));
        assert!(m.normals.iter().all(|&n| n == Vec3::Z));
    }

    #[test]
    fn obj_objects_merge_and_polygons_fan() {
        let m = load(&data("mixed.obj")).expect("loads");
        assert_eq!(m.face_count, 2);
        assert_eq!(m.tris.len(), 4);
        let faces: Vec<u32> = m.tris.iter().map(|t| t.face).collect();
        assert_eq!(faces, vec![1, 2, 2, 2]);
        assert_eq!(m.bounds().map(|b| b.1.z), Some(2.0));
        // Upper-case extension works too.
        let dir = scratch("upper");
        let p = write(
            &dir,
            "TETRA.OBJ",
            &std::fs::read(data("tetra.obj")).unwrap(),
        );
        assert_eq!(load(&p).expect("loads").tris.len(), 4);
    }

    #[test]
    fn gltf_node_transforms_apply() {
        let m = load(&data("quad.gltf")).expect("loads");
        // Node 2 is not in the scene: only one quad.
        assert_eq!(m.tris.len(), 2);
        assert_eq!(m.face_count, 2);
        // (1,1,0) → scale (2,3,1) → rotate 90° about y → translate (10,0,0) = (10,3,−2).
        let want = Vec3::new(10.0, 3.0, -2.0);
        assert!(
            m.positions.iter().any(|p| (*p - want).length() < 1e-5),
            "{:?}",
            m.positions
        );
        for n in &m.normals {
            assert!((*n - Vec3::X).length() < 1e-5, "normal {n}");
        }
        let (lo, hi) = m.bounds().unwrap();
        assert!((lo - Vec3::new(10.0, 0.0, -2.0)).length() < 1e-5, "{lo}");
        assert!((hi - Vec3::new(10.0, 3.0, 0.0)).length() < 1e-5, "{hi}");
    }

    #[test]
    fn glb_matrix_and_computed_normals() {
        let m = load(&data("tetra.glb")).expect("loads");
        assert_eq!(m.tris.len(), 4);
        assert_eq!(m.face_count, 4);
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!(lo, Vec3::new(0.0, 5.0, 0.0));
        assert_eq!(hi, Vec3::new(1.0, 6.0, 1.0));
        let centre = Vec3::new(0.25, 5.25, 0.25);
        assert_outward_closed(&m, centre);
        for (n, p) in m.normals.iter().zip(&m.positions) {
            assert!(n.dot(*p - centre) > 0.0);
        }
    }

    #[test]
    fn errors_name_the_path() {
        let dir = scratch("errors");
        // Missing file.
        let missing = dir.join("nope.obj");
        let e = load(&missing).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
        assert!(e.to_string().contains("nope.obj"), "{e}");
        // Unknown extension.
        let e = load(&write(&dir, "model.stl", b"solid")).unwrap_err();
        assert!(matches!(e, MeshError::UnknownFormat { .. }));
        assert!(e.to_string().contains("model.stl"));
        let e = load(&write(&dir, "noext", b"v 0 0 0")).unwrap_err();
        assert!(matches!(e, MeshError::UnknownFormat { .. }));
        // NaN coordinate.
        let p = write(&dir, "nan.obj", b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
        let e = load(&p).unwrap_err();
        assert!(e.to_string().contains("nan.obj"), "{e}");
        let p = write(&dir, "inf.obj", b"v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n");
        assert!(load(&p).is_err());
        // Bad index.
        let p = write(
            &dir,
            "badindex.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
        );
        let e = load(&p).unwrap_err();
        assert!(e.to_string().contains("badindex.obj"), "{e}");
        // Empty.
        let p = write(&dir, "empty.obj", b"# nothing\nv 0 0 0\n");
        let e = load(&p).unwrap_err();
        assert!(e.to_string().contains("no triangles"), "{e}");
        // Garbage.
        let p = write(&dir, "garbage.obj", b"v 0 zero 0\nf 1 2 3\n");
        assert!(load(&p).is_err());
        // Truncated GLB.
        let glb = std::fs::read(data("tetra.glb")).unwrap();
        for cut in [0, 5, 12, 30, glb.len() / 2, glb.len() - 4] {
            let p = write(&dir, "cut.glb", &glb[..cut]);
            let e = load(&p).unwrap_err();
            assert!(e.to_string().contains("cut.glb"), "{cut}: {e}");
        }
        // Not JSON at all.
        let p = write(&dir, "junk.gltf", b"{ not json");
        assert!(matches!(load(&p).unwrap_err(), MeshError::Parse { .. }));
        // A directory with a model's name: refused by the sandbox.
        std::fs::create_dir_all(dir.join("dir.obj")).unwrap();
        assert!(matches!(
            load(&dir.join("dir.obj")).unwrap_err(),
            MeshError::Refused {
                why: Refusal::NotRegular(soltex_sandbox::FileKind::Directory),
                ..
            }
        ));
    }

    #[test]
    fn gltf_semantic_errors() {
        let dir = scratch("gltf");
        let src = std::fs::read_to_string(data("quad.gltf")).unwrap();
        // Lines are not drawn.
        let lines = src.replace("\"mode\": 4", "\"mode\": 1");
        assert_ne!(lines, src);
        let e = load(&write(&dir, "lines.gltf", lines.as_bytes())).unwrap_err();
        assert!(matches!(e, MeshError::Unsupported { .. }), "{e:?}");
        assert!(
            e.to_string().contains("lines.gltf") && e.to_string().contains("Lines"),
            "{e}"
        );
        // Indices beyond the 4 vertices: read the index accessor from the normal bytes
        // (1.0f32 = 0x3F80_0000 gives the u16 index 16256).
        let bad = src.replace("\"bufferView\": 2,", "\"bufferView\": 1,");
        assert_ne!(bad, src);
        let e = load(&write(&dir, "badindex.gltf", bad.as_bytes())).unwrap_err();
        assert!(matches!(e, MeshError::Invalid { .. }), "{e:?}");
        assert!(e.to_string().contains("badindex.gltf"), "{e}");
        // Missing external buffer.
        let ext = src.replacen("\"uri\": \"data:", "\"uri\": \"missing.bin\", \"x\": \"", 1);
        let e = load(&write(&dir, "ext.gltf", ext.as_bytes())).unwrap_err();
        assert!(e.to_string().contains("ext.gltf"), "{e}");
        // NaN node transform.
        let nan = src.replace(
            "\"translation\": [\n    10,",
            "\"translation\": [\n    1e39,",
        );
        assert_ne!(nan, src);
        let e = load(&write(&dir, "nan.gltf", nan.as_bytes()));
        assert!(e.is_err(), "{e:?}");
    }

    /// Every number of the fixtures replaced in turn by hostile values: loading must give
    /// a mesh or an error, never a panic.
    #[test]
    fn mutated_gltf_never_panics() {
        let dir = scratch("mutate");
        let src = std::fs::read_to_string(data("quad.gltf")).unwrap();
        let bytes = src.as_bytes();
        let mut spans = Vec::new();
        let mut i = 0;
        while i < bytes.len() {
            if bytes[i].is_ascii_digit() && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric()) {
                let start = i;
                while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                    i += 1;
                }
                spans.push((start, i));
            } else {
                i += 1;
            }
        }
        assert!(spans.len() > 30, "{}", spans.len());
        let path = dir.join("m.gltf");
        for &(a, b) in &spans {
            for v in [
                "0",
                "1",
                "3",
                "7",
                "13",
                "4294967295",
                "99999999999",
                "1e30",
            ] {
                let mutated = format!("{}{v}{}", &src[..a], &src[b..]);
                std::fs::write(&path, &mutated).unwrap();
                let r = std::panic::catch_unwind(|| load(&path));
                assert!(
                    r.is_ok(),
                    "panic with {v} at {a}: {}",
                    &src[a.saturating_sub(40)..b]
                );
            }
        }
        // OBJ numbers likewise.
        let src = std::fs::read_to_string(data("mixed.obj")).unwrap();
        let path = dir.join("m.obj");
        for (k, ch) in src.char_indices() {
            if !ch.is_ascii_digit() {
                continue;
            }
            for v in ["0", "-9", "99999999999", "nan", "1e39", "x"] {
                let mutated = format!("{}{v}{}", &src[..k], &src[k + 1..]);
                std::fs::write(&path, &mutated).unwrap();
                let r = std::panic::catch_unwind(|| load(&path));
                assert!(r.is_ok(), "OBJ panic with {v} at {k}");
            }
        }
        // And the GLB truncated or corrupted at every byte.
        let glb = std::fs::read(data("tetra.glb")).unwrap();
        let path = dir.join("m.glb");
        for k in 0..glb.len() {
            let mut g = glb.clone();
            g[k] ^= 0xA5;
            std::fs::write(&path, &g).unwrap();
            let r = std::panic::catch_unwind(|| load(&path));
            assert!(r.is_ok(), "panic with byte {k} flipped");
        }
    }

    #[test]
    fn a_missing_gltf_buffer_is_named() {
        let dir = scratch("buffer");
        let text = std::fs::read_to_string(data("quad.gltf")).expect("fixture");
        let start = text.find("data:application").expect("embedded buffer");
        let end = start + text[start..].find('"').expect("end of uri");
        let broken = format!("{}no-such-buffer.bin{}", &text[..start], &text[end..]);
        let p = write(&dir, "nobuf.gltf", broken.as_bytes());
        let e = load(&p).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.contains("nobuf.gltf") && msg.contains("'no-such-buffer.bin'"),
            "{msg}"
        );
    }

    /// The fixture quad's embedded buffer (a base64 `data:` URI, 108 bytes) and its raw bytes.
    fn quad_buffer() -> (String, Vec<u8>) {
        let text = std::fs::read_to_string(data("quad.gltf")).expect("fixture");
        let start = text.find("data:application").expect("embedded buffer");
        let end = start + text[start..].find('"').expect("end of uri");
        let uri = text[start..end].to_string();
        let b64 = &uri[uri.find(',').unwrap() + 1..];
        (uri.clone(), base64::decode(b64).unwrap())
    }

    /// A glTF document drawing the fixture's quad: `nodes` and the scene's root list given, the
    /// one buffer at `uri`.
    fn quad_doc(nodes: &str, roots: &str, uri: &str) -> String {
        format!(
            r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": {roots}}}],
  "nodes": {nodes},
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "NORMAL": 1}}, "indices": 2, "mode": 4}}]}}],
  "buffers": [{{"byteLength": 108, "uri": "{uri}"}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
    {{"buffer": 0, "byteOffset": 48, "byteLength": 48}},
    {{"buffer": 0, "byteOffset": 96, "byteLength": 12}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
    {{"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"}},
    {{"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#
        )
    }

    fn one_quad(uri: &str) -> String {
        quad_doc(r#"[{"mesh": 0}]"#, "[0]", uri)
    }

    fn mkfifo(p: &Path) {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(p.as_os_str().as_bytes()).unwrap();
        let _ = std::fs::remove_file(p);
        // SAFETY: a valid NUL-terminated path; mkfifo only creates the node.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    }

    /// Runs `f` on another thread; fails instead of hanging when it takes more than 10 s.
    fn within_10s<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(f());
        });
        rx.recv_timeout(std::time::Duration::from_secs(10))
            .expect("the load blocked or took more than 10 s")
    }

    fn refusal(e: MeshError) -> Refusal {
        match e {
            MeshError::Refused { why, .. } => why,
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn an_mtllib_is_never_opened() {
        let dir = scratch("mtllib");
        // A FIFO: opening it would block for ever (no writer).
        mkfifo(&dir.join("pipe.mtl"));
        let text =
            b"mtllib pipe.mtl\nmtllib /etc/passwd\nusemtl x\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let p = write(&dir, "mat.obj", text);
        let m = within_10s(move || load(&p)).expect("loads, materials ignored");
        assert_eq!(m.tris.len(), 1);
    }

    #[test]
    fn gltf_buffers_go_through_the_sandbox() {
        let dir = scratch("bufsandbox");
        let root = dir.join("root");
        std::fs::create_dir_all(root.join("sub dir")).unwrap();
        let (data_uri, raw) = quad_buffer();
        std::fs::write(dir.join("secret.bin"), &raw).unwrap();
        std::fs::write(root.join("sub dir/q.bin"), &raw).unwrap();
        mkfifo(&root.join("pipe.bin"));
        let sb = Sandbox::new([&root]);
        let model = |name: &str, uri: &str| {
            let p = root.join(name);
            std::fs::write(&p, one_quad(uri)).unwrap();
            p
        };
        // Allowed: the embedded buffer, a percent-encoded relative path, file: URIs in the root.
        assert!(load_model(&model("a.gltf", &data_uri), &sb).is_ok());
        assert!(load_model(&model("b.gltf", "sub%20dir/q.bin"), &sb).is_ok());
        let abs = root.canonicalize().unwrap().join("sub dir/q.bin");
        let file_uri = format!("file://{}", abs.display()).replace(' ', "%20");
        assert!(
            load_model(&model("c.gltf", &file_uri), &sb).is_ok(),
            "{file_uri}"
        );
        let file_uri = format!("file://localhost{}", abs.display()).replace(' ', "%20");
        assert!(load_model(&model("c2.gltf", &file_uri), &sb).is_ok());
        // `..` out of the root, also percent-encoded.
        for uri in [
            "../secret.bin",
            "%2e%2e/secret.bin",
            "sub%20dir/../../secret.bin",
        ] {
            let e = load_model(&model("d.gltf", uri), &sb).unwrap_err();
            let msg = e.to_string();
            assert!(matches!(refusal(e), Refusal::Outside { .. }), "{uri}");
            assert!(
                msg.contains("d.gltf") && msg.contains(&format!("its buffer 0 '{uri}'")),
                "{msg}"
            );
        }
        // Absolute paths and file:///etc/passwd.
        for uri in ["/etc/passwd", "file:///etc/passwd", "file:/etc/passwd"] {
            let e = load_model(&model("e.gltf", uri), &sb).unwrap_err();
            assert!(matches!(refusal(e), Refusal::Outside { .. }), "{uri}");
        }
        // A FIFO buffer is refused without blocking; /dev/zero and /proc never read.
        let (p, sb2) = (model("f.gltf", "pipe.bin"), sb.clone());
        let e = within_10s(move || load_model(&p, &sb2)).unwrap_err();
        assert_eq!(
            refusal(e),
            Refusal::NotRegular(soltex_sandbox::FileKind::Fifo)
        );
        let e = load_model(&model("g.gltf", "/dev/zero"), &sb).unwrap_err();
        assert_eq!(
            refusal(e),
            Refusal::NotRegular(soltex_sandbox::FileKind::CharDevice)
        );
        let e = load_model(&model("h.gltf", "/proc/self/environ"), &sb).unwrap_err();
        assert!(matches!(refusal(e), Refusal::Pseudo { .. }));
        // A directory.
        let e = load_model(&model("i.gltf", "sub%20dir"), &sb).unwrap_err();
        assert_eq!(
            refusal(e),
            Refusal::NotRegular(soltex_sandbox::FileKind::Directory)
        );
    }

    #[test]
    fn gltf_uris_that_are_malformed_or_unsupported() {
        let dir = scratch("uris");
        let sb = Sandbox::new([&dir]);
        let model = |name: &str, uri: &str| {
            let p = dir.join(name);
            std::fs::write(&p, one_quad(uri)).unwrap();
            load_model(&p, &sb)
        };
        let e = model("a.gltf", "data:application/octet-stream;base64").unwrap_err();
        assert!(matches!(e, MeshError::Parse { .. }), "{e:?}");
        assert!(e.to_string().contains("(a data: URI) has no ','"), "{e}");
        let e = model("b.gltf", "data:application/octet-stream;base64,@@@@").unwrap_err();
        assert!(
            matches!(e, MeshError::Parse { .. }) && e.to_string().contains("invalid base64"),
            "{e}"
        );
        // Not base64: percent-decoded bytes (too short for the buffer here).
        let e = model("c.gltf", "data:,abc").unwrap_err();
        assert!(matches!(e, MeshError::Parse { .. }), "{e:?}");
        let e = model("d.gltf", "file://example.com/etc/passwd").unwrap_err();
        assert!(
            matches!(e, MeshError::Unsupported { .. }) && e.to_string().contains("example.com"),
            "{e}"
        );
        let e = model("e.gltf", "https://example.com/q.bin").unwrap_err();
        assert!(
            matches!(e, MeshError::Unsupported { .. }) && e.to_string().contains("'https:'"),
            "{e}"
        );
        let e = model("f.gltf", "a%00b.bin").unwrap_err();
        assert!(e.to_string().contains("NUL"), "{e}");
        // Percent-decoding to bytes that are not UTF-8 is a path like any other (missing).
        let e = model("g.gltf", "%ff%fe.bin").unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
    }

    #[test]
    fn a_dag_of_shared_nodes_is_refused_quickly() {
        let dir = scratch("dag");
        let (uri, _) = quad_buffer();
        // 30 levels; each node names the next one twice (2^30 paths if walked naively).
        let mut nodes: Vec<String> = (0..30)
            .map(|i| format!(r#"{{"children": [{}, {}]}}"#, i + 1, i + 1))
            .collect();
        nodes.push(r#"{"mesh": 0}"#.to_string());
        let twice = dir.join("twice.gltf");
        std::fs::write(
            &twice,
            quad_doc(&format!("[{}]", nodes.join(",")), "[0]", &uri),
        )
        .unwrap();
        // 30 levels of two nodes, each naming both nodes of the next level.
        let mut nodes: Vec<String> = Vec::new();
        for level in 0..30 {
            let next = 2 * (level + 1);
            for _ in 0..2 {
                nodes.push(format!(r#"{{"children": [{next}, {}]}}"#, next + 1));
            }
        }
        nodes.push(r#"{"mesh": 0}"#.to_string());
        nodes.push(r#"{"mesh": 0}"#.to_string());
        let dag = dir.join("dag.gltf");
        std::fs::write(
            &dag,
            quad_doc(&format!("[{}]", nodes.join(",")), "[0, 1]", &uri),
        )
        .unwrap();
        for p in [twice, dag] {
            let t0 = std::time::Instant::now();
            let q = p.clone();
            let e = within_10s(move || load(&q)).unwrap_err();
            assert!(t0.elapsed().as_secs_f64() < 2.0, "{:?}", t0.elapsed());
            assert!(
                matches!(e, MeshError::Parse { .. })
                    && e.to_string().contains("more than once")
                    && e.to_string().contains(&p.display().to_string()),
                "{e}"
            );
        }
        // A cycle, and a root listed twice, likewise.
        let cycle = dir.join("cycle.gltf");
        let nodes = r#"[{"children": [1]}, {"children": [0], "mesh": 0}]"#;
        std::fs::write(&cycle, quad_doc(nodes, "[0]", &uri)).unwrap();
        assert!(load(&cycle).is_err());
        let roots = dir.join("roots.gltf");
        std::fs::write(&roots, quad_doc(r#"[{"mesh": 0}]"#, "[0, 0]", &uri)).unwrap();
        assert!(load(&roots).is_err());
        // The same tree without sharing loads (one quad per leaf).
        let tree = dir.join("tree.gltf");
        let nodes = r#"[{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0, "translation": [5, 0, 0]}]"#;
        std::fs::write(&tree, quad_doc(nodes, "[0]", &uri)).unwrap();
        assert_eq!(load(&tree).expect("a tree loads").tris.len(), 4);
    }

    /// Found by the fuzz target: a GLB header whose length is less than the header's 12 bytes
    /// made gltf 1.4 subtract with overflow.
    #[test]
    fn a_glb_length_below_its_header_is_an_error() {
        let glb = std::fs::read(data("tetra.glb")).unwrap();
        let sb = Sandbox::new(Vec::<PathBuf>::new());
        for declared in [0u32, 1, 11] {
            let mut g = glb.clone();
            g[8..12].copy_from_slice(&declared.to_le_bytes());
            let e = parse_model(Path::new("h.glb"), Format::Gltf, &g, &sb).unwrap_err();
            assert!(
                matches!(e, MeshError::Parse { .. }) && e.to_string().contains("GLB header"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_model_outside_the_sandbox_is_refused_before_its_format() {
        let dir = scratch("outside");
        let root = dir.join("root");
        std::fs::create_dir_all(&root).unwrap();
        let sb = Sandbox::new([&root]);
        for p in ["/etc/passwd", "/dev/zero", "/proc/self/environ"] {
            let e = load_model(Path::new(p), &sb).unwrap_err();
            assert!(matches!(e, MeshError::Refused { .. }), "{p}: {e:?}");
            assert!(e.to_string().contains(p), "{e}");
        }
        let p = write(&dir, "x.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        std::os::unix::fs::symlink(&p, root.join("link.obj")).unwrap();
        let e = load_model(&root.join("link.obj"), &sb).unwrap_err();
        assert!(e.to_string().contains("leads to"), "{e}");
        // Widened, it loads.
        let wide = Sandbox::new([root.clone(), dir.clone()]);
        assert!(load_model(&root.join("link.obj"), &wide).is_ok());
    }
}
