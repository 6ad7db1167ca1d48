//! OBJ files: [`super::obj_fast`] reads the bytes in memory straight into the mesh or, for the
//! files it leaves to it, `tobj` parses them (materials never opened) and [`meshes_of`] builds
//! the mesh: each polygon fanned into one face, objects and groups merged, normals normalised
//! or computed. The fast reader's meshes are exactly `meshes_of`'s (its tests compare them).

use super::*;

pub(super) fn load_obj(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    // The fast reader gives the mesh `meshes_of` builds from tobj's models for the files it
    // takes; tobj reads the others (and reports every error), so both paths give the same
    // meshes and messages.
    match super::obj_fast::parse(bytes) {
        Some(mesh) => Ok(mesh),
        None => meshes_of(path, &tobj_models(path, bytes)?),
    }
}

/// The file's models as `tobj::load_obj_buf` reads them, with the loader's options.
pub(super) fn tobj_models(path: &Path, bytes: &[u8]) -> Result<Vec<tobj::Model>, MeshError> {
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
    Ok(models)
}

/// Each polygon fanned into one face, objects and groups merged, normals filled.
pub(super) fn meshes_of(path: &Path, models: &[tobj::Model]) -> Result<Mesh, MeshError> {
    let mut parts = Vec::with_capacity(models.len());
    let mut total: u64 = 0;
    for model in models {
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
    // One object (the usual file) is the mesh itself: merging it would copy every buffer to
    // give the same values.
    if parts.len() == 1 {
        return Ok(parts.pop().unwrap_or_default());
    }
    let refs: Vec<&Mesh> = parts.iter().collect();
    Ok(Mesh::merge(&refs))
}
