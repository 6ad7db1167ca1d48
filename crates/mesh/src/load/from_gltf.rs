//! glTF 2.0 files: buffers resolved through the sandbox (relative, `file:` and `data:` URIs),
//! the node forest walked once within its limits, triangle primitives converted with their
//! node transforms.

use super::*;

/// Deepest node hierarchy followed.
pub const MAX_NODE_DEPTH: usize = 256;
/// Most nodes visited in one file's scene.
pub const MAX_NODE_VISITS: usize = 1 << 16;

pub(super) fn load_gltf(
    path: &Path,
    bytes: &[u8],
    sandbox: &Sandbox,
    budget: u64,
    read: &mut dyn FnMut(&[u8]),
) -> Result<Mesh, MeshError> {
    // Last line of defence: the `gltf` crates index their own arrays while validating and
    // reading; a panic there must not take the program down.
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
