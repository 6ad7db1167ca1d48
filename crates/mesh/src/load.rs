//! Model files: [`load_model`] reads a `.obj` (through `tobj`) or a `.gltf`/`.glb` (through
//! `gltf`) into a [`Mesh`]. Owns format dispatch, the conversion to the crate's conventions
//! (faces, normals, node transforms) and the checks that turn broken files into errors naming
//! the path. Knows nothing about scenes or search paths: the caller resolves the path.
//!
//! - OBJ: every polygon is one face, fanned into triangles from its first vertex; all objects
//!   and groups of the file are merged; vertex normals given by the file are normalised, and
//!   missing ones computed smooth (area-weighted average of the incident triangles). Materials
//!   are ignored (a missing `.mtl` is not an error).
//! - glTF 2.0: every triangle primitive of every mesh reachable from the default scene (or the
//!   first scene; or, if the file has no scene, every mesh untransformed) with the node
//!   transforms applied, normals by the inverse transpose. Every triangle is one face.
//!   Primitives of another mode (points, lines, strips, fans) are an error, as are
//!   `extensionsRequired` the `gltf` crate does not know. Images are never read.

use crate::{MAX_TRIANGLES, Mesh, MeshError, Tri};
use glam::{Affine3A, Mat4, Vec3};
use std::path::Path;

/// Load a model by its extension (case-insensitive): `.obj`, `.gltf` or `.glb`.
///
/// The result is validated: finite coordinates, indices in range, at least one triangle.
pub fn load_model(path: &Path) -> Result<Mesh, MeshError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let load = match ext.as_deref() {
        Some("obj") => load_obj,
        Some("gltf") | Some("glb") => load_gltf,
        _ => {
            return Err(MeshError::UnknownFormat {
                path: path.to_path_buf(),
            });
        }
    };
    // Open errors get the operating system's words, which neither parser keeps.
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => {}
        Ok(_) => return Err(io_error(path, "it is not a regular file")),
        Err(e) => return Err(io_error(path, e.to_string())),
    }
    let mesh = load(path)?;
    if mesh.tris.is_empty() {
        return Err(invalid(path, "it contains no triangles"));
    }
    mesh.validate().map_err(|e| e.with_path(path))?;
    Ok(mesh)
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

fn load_obj(path: &Path) -> Result<Mesh, MeshError> {
    // No triangulation by tobj: we fan each polygon ourselves so that it stays one face.
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _materials) = tobj::load_obj(path, &opts).map_err(|e| match e {
        tobj::LoadError::OpenFileFailed | tobj::LoadError::ReadError => {
            io_error(path, e.to_string())
        }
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

/// Deepest node hierarchy followed; deeper means a cycle or an absurd file.
const MAX_NODE_DEPTH: usize = 256;

fn load_gltf(path: &Path) -> Result<Mesh, MeshError> {
    // Last line of defence: the `gltf` crates index their own arrays while validating and
    // reading; a panic there must not take the program down (SPEC §8).
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| load_gltf_inner(path)))
        .unwrap_or_else(|_| Err(parse_error(path, "the glTF reader failed on this file")))
}

fn load_gltf_inner(path: &Path) -> Result<Mesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e.to_string()))?;
    let gltf =
        gltf::Gltf::from_slice_without_validation(&bytes).map_err(|e| gltf_error(path, e))?;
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
    let buffers = gltf_buffers(path, &doc, gltf.blob)?;
    let mut parts = Vec::new();
    let mut total: u64 = 0;
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    match scene {
        Some(scene) => {
            let mut stack: Vec<(gltf::Node, Mat4, usize)> =
                scene.nodes().map(|n| (n, Mat4::IDENTITY, 0)).collect();
            while let Some((node, parent, depth)) = stack.pop() {
                if depth > MAX_NODE_DEPTH {
                    return Err(parse_error(
                        path,
                        format!("the node hierarchy is deeper than {MAX_NODE_DEPTH} (a cycle?)"),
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

/// The document's buffers (`gltf::import_buffers`, one by one so that an unreadable external
/// buffer is named in the message instead of being reported as the .gltf file itself).
fn gltf_buffers(
    path: &Path,
    doc: &gltf::Document,
    mut blob: Option<Vec<u8>>,
) -> Result<Vec<gltf::buffer::Data>, MeshError> {
    let mut buffers = Vec::new();
    for buffer in doc.buffers() {
        let data =
            gltf::buffer::Data::from_source_and_blob(buffer.source(), path.parent(), &mut blob)
                .map_err(|e| match (e, buffer.source()) {
                    (gltf::Error::Io(e), gltf::buffer::Source::Uri(uri)) => io_error(
                        path,
                        format!("its buffer {} '{uri}' cannot be read: {e}", buffer.index()),
                    ),
                    (e, _) => gltf_error(path, e),
                })?;
        if data.len() < buffer.length() {
            return Err(gltf_error(
                path,
                gltf::Error::BufferLength {
                    buffer: buffer.index(),
                    expected: buffer.length(),
                    actual: data.len(),
                },
            ));
        }
        buffers.push(data);
    }
    Ok(buffers)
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
    buffers: &[gltf::buffer::Data],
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
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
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
        let m = load_model(&data("tetra.obj")).expect("loads");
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
        let m = load_model(&data("quad_normals.obj")).expect("loads");
        assert_eq!(m.tris.len(), 2);
        assert_eq!(m.face_count, 1);
        assert!(m.tris.iter().all(|t| t.face == 1));
        assert!(m.normals.iter().all(|&n| n == Vec3::Z));
    }

    #[test]
    fn obj_objects_merge_and_polygons_fan() {
        let m = load_model(&data("mixed.obj")).expect("loads");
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
        assert_eq!(load_model(&p).expect("loads").tris.len(), 4);
    }

    #[test]
    fn gltf_node_transforms_apply() {
        let m = load_model(&data("quad.gltf")).expect("loads");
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
        let m = load_model(&data("tetra.glb")).expect("loads");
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
        let e = load_model(&missing).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
        assert!(e.to_string().contains("nope.obj"), "{e}");
        // Unknown extension.
        let e = load_model(&write(&dir, "model.stl", b"solid")).unwrap_err();
        assert!(matches!(e, MeshError::UnknownFormat { .. }));
        assert!(e.to_string().contains("model.stl"));
        let e = load_model(&dir.join("noext")).unwrap_err();
        assert!(matches!(e, MeshError::UnknownFormat { .. }));
        // NaN coordinate.
        let p = write(&dir, "nan.obj", b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
        let e = load_model(&p).unwrap_err();
        assert!(e.to_string().contains("nan.obj"), "{e}");
        let p = write(&dir, "inf.obj", b"v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n");
        assert!(load_model(&p).is_err());
        // Bad index.
        let p = write(
            &dir,
            "badindex.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
        );
        let e = load_model(&p).unwrap_err();
        assert!(e.to_string().contains("badindex.obj"), "{e}");
        // Empty.
        let p = write(&dir, "empty.obj", b"# nothing\nv 0 0 0\n");
        let e = load_model(&p).unwrap_err();
        assert!(e.to_string().contains("no triangles"), "{e}");
        // Garbage.
        let p = write(&dir, "garbage.obj", b"v 0 zero 0\nf 1 2 3\n");
        assert!(load_model(&p).is_err());
        // Truncated GLB.
        let glb = std::fs::read(data("tetra.glb")).unwrap();
        for cut in [0, 5, 12, 30, glb.len() / 2, glb.len() - 4] {
            let p = write(&dir, "cut.glb", &glb[..cut]);
            let e = load_model(&p).unwrap_err();
            assert!(e.to_string().contains("cut.glb"), "{cut}: {e}");
        }
        // Not JSON at all.
        let p = write(&dir, "junk.gltf", b"{ not json");
        assert!(matches!(
            load_model(&p).unwrap_err(),
            MeshError::Parse { .. }
        ));
        // A directory with a model's name.
        std::fs::create_dir_all(dir.join("dir.obj")).unwrap();
        assert!(matches!(
            load_model(&dir.join("dir.obj")).unwrap_err(),
            MeshError::Io { .. }
        ));
    }

    #[test]
    fn gltf_semantic_errors() {
        let dir = scratch("gltf");
        let src = std::fs::read_to_string(data("quad.gltf")).unwrap();
        // Lines are not drawn.
        let lines = src.replace("\"mode\": 4", "\"mode\": 1");
        assert_ne!(lines, src);
        let e = load_model(&write(&dir, "lines.gltf", lines.as_bytes())).unwrap_err();
        assert!(matches!(e, MeshError::Unsupported { .. }), "{e:?}");
        assert!(
            e.to_string().contains("lines.gltf") && e.to_string().contains("Lines"),
            "{e}"
        );
        // Indices beyond the 4 vertices: read the index accessor from the normal bytes
        // (1.0f32 = 0x3F80_0000 gives the u16 index 16256).
        let bad = src.replace("\"bufferView\": 2,", "\"bufferView\": 1,");
        assert_ne!(bad, src);
        let e = load_model(&write(&dir, "badindex.gltf", bad.as_bytes())).unwrap_err();
        assert!(matches!(e, MeshError::Invalid { .. }), "{e:?}");
        assert!(e.to_string().contains("badindex.gltf"), "{e}");
        // Missing external buffer.
        let ext = src.replacen("\"uri\": \"data:", "\"uri\": \"missing.bin\", \"x\": \"", 1);
        let e = load_model(&write(&dir, "ext.gltf", ext.as_bytes())).unwrap_err();
        assert!(e.to_string().contains("ext.gltf"), "{e}");
        // NaN node transform.
        let nan = src.replace(
            "\"translation\": [\n    10,",
            "\"translation\": [\n    1e39,",
        );
        assert_ne!(nan, src);
        let e = load_model(&write(&dir, "nan.gltf", nan.as_bytes()));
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
                let r = std::panic::catch_unwind(|| load_model(&path));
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
                let r = std::panic::catch_unwind(|| load_model(&path));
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
            let r = std::panic::catch_unwind(|| load_model(&path));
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
        let e = load_model(&p).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.contains("nobuf.gltf") && msg.contains("'no-such-buffer.bin'"),
            "{msg}"
        );
    }
}
