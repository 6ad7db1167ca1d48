//! Polygon figures: the [`Mesh`] type, the figure generators of SPEC §4 ([`r#gen`]: `gen` is
//! a reserved word in edition 2024), OBJ and glTF loading ([`load`]), and in-place transforms.
//!
//! A [`Mesh`] is an indexed triangle list with per-vertex normals. Each triangle remembers the
//! 1-based *face* (polygon) it came from, so that `setrefl(F, face, …)` and `nbpolygones(F)`
//! speak of the polygons the user built (a quad of a `cube` is one face made of two triangles).
//!
//! **Winding convention.** Every triangle this crate produces (generators, loaders after
//! normal computation, transforms) is ordered so that the right-handed cross product
//! `(b − a) × (c − a)` points to the same side as the vertex normals, i.e. outward:
//! counter-clockwise seen from outside in a right-handed frame. The rasteriser is two-sided,
//! so nothing depends on it, but it is kept consistent (a mirroring transform swaps two
//! indices of every triangle to preserve it). Loaded files keep the winding they have.
//!
//! This crate knows nothing about colours, cameras or texture spaces. Only [`load`] touches
//! the file system (reading the one model file it is given, plus the buffers a `.gltf` names),
//! and only through the caller's `soltex_sandbox::Sandbox`.

mod error;
pub mod r#gen; // `gen` is reserved in edition 2024: callers write `soltex_mesh::r#gen::sphere`.
pub mod load;

pub use error::MeshError;
use glam::{Affine3A, Mat3, Vec3};

/// The most triangles one generator call or one loaded file may produce (2^22 ≈ 4.2 M, about
/// 200 MB of mesh data): beyond it a typo such as `sphere(1, 100000, 100000)` gets an error
/// instead of exhausting memory.
pub const MAX_TRIANGLES: u64 = 1 << 22;

/// One triangle: three vertex indices (counter-clockwise seen from outside, see the crate
/// docs; the rasteriser does not depend on it) and the 1-based polygon it belongs to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tri {
    pub v: [u32; 3],
    pub face: u32,
}

/// An indexed triangle mesh with per-vertex normals (unit length, pointing outward).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub tris: Vec<Tri>,
    /// Number of polygons; faces are numbered `1..=face_count`.
    pub face_count: u32,
}

impl Mesh {
    /// Move the mesh by `world_from_old`: positions by the affine map, normals by the inverse
    /// transpose of its linear part, renormalised.
    ///
    /// A singular map (a scale of 0 on some axis) is handled through the cofactor matrix,
    /// which is the inverse transpose up to the determinant's factor, so flattened figures
    /// keep usable normals; a normal that still vanishes keeps its old direction. A map that
    /// mirrors (negative determinant) also swaps two indices of each triangle so the winding
    /// convention of the crate docs survives.
    pub fn transform(&mut self, world_from_old: &Affine3A) {
        let m = Mat3::from(world_from_old.matrix3);
        let (c0, c1, c2) = (m.x_axis, m.y_axis, m.z_axis);
        // cof(M) = det(M)·M^{-T}: its columns are the cross products of M's columns.
        let cof = Mat3::from_cols(c1.cross(c2), c2.cross(c0), c0.cross(c1));
        let det = m.determinant();
        let sign = if det < 0.0 { -1.0 } else { 1.0 };
        for p in &mut self.positions {
            *p = world_from_old.transform_point3(*p);
        }
        for n in &mut self.normals {
            let t = (cof * *n) * sign;
            let t = t.normalize_or_zero();
            if t != Vec3::ZERO && t.is_finite() {
                *n = t;
            }
        }
        if det < 0.0 {
            for t in &mut self.tris {
                t.v.swap(1, 2);
            }
        }
    }

    /// Concatenate meshes; the faces of each part are renumbered after those of the parts
    /// before it, so the result's faces are `1..=Σ face_count`.
    pub fn merge(parts: &[&Mesh]) -> Mesh {
        let mut out = Mesh::default();
        for part in parts {
            let base = out.positions.len() as u32;
            let face_base = out.face_count;
            out.positions.extend_from_slice(&part.positions);
            out.normals.extend_from_slice(&part.normals);
            out.tris.extend(part.tris.iter().map(|t| Tri {
                v: [t.v[0] + base, t.v[1] + base, t.v[2] + base],
                face: t.face + face_base,
            }));
            out.face_count += part.face_count;
        }
        out
    }

    /// Axis-aligned bounds `(min, max)` of all vertices, or `None` for a mesh with none.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }

    /// The vertices achieving x min, x max, y min, y max, z min, z max (MIRA's `extrema`), the
    /// first such vertex on ties; all zero for an empty mesh.
    pub fn extrema(&self) -> [Vec3; 6] {
        let Some(&first) = self.positions.first() else {
            return [Vec3::ZERO; 6];
        };
        let mut e = [first; 6];
        for &p in &self.positions[1..] {
            for axis in 0..3 {
                if p[axis] < e[2 * axis][axis] {
                    e[2 * axis] = p;
                }
                if p[axis] > e[2 * axis + 1][axis] {
                    e[2 * axis + 1] = p;
                }
            }
        }
        e
    }

    /// Check that the mesh is drawable: as many normals as positions, every value finite,
    /// every index in range, every face id in `1..=face_count`.
    pub fn validate(&self) -> Result<(), MeshError> {
        let invalid = |message: String| MeshError::Invalid {
            path: None,
            message,
        };
        if self.normals.len() != self.positions.len() {
            return Err(invalid(format!(
                "{} normals for {} vertices",
                self.normals.len(),
                self.positions.len()
            )));
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(invalid(format!(
                "vertex {} has a non-finite coordinate {:?}",
                i + 1,
                self.positions[i]
            )));
        }
        if let Some(i) = self.normals.iter().position(|n| !n.is_finite()) {
            return Err(invalid(format!(
                "normal {} has a non-finite component {:?}",
                i + 1,
                self.normals[i]
            )));
        }
        let n = self.positions.len() as u64;
        for (k, t) in self.tris.iter().enumerate() {
            if let Some(&bad) = t.v.iter().find(|&&i| u64::from(i) >= n) {
                return Err(invalid(format!(
                    "triangle {} uses vertex index {bad} but there are only {n} vertices",
                    k + 1
                )));
            }
            if t.face == 0 || t.face > self.face_count {
                return Err(invalid(format!(
                    "triangle {} belongs to face {} outside 1..={}",
                    k + 1,
                    t.face,
                    self.face_count
                )));
            }
        }
        Ok(())
    }

    /// Replace every normal by the area-weighted average of the normals of the triangles
    /// around its vertex (used for files without normals). A vertex no triangle uses, or
    /// whose triangles cancel out, gets +y.
    pub fn compute_smooth_normals(&mut self) {
        let mut acc = vec![Vec3::ZERO; self.positions.len()];
        for t in &self.tris {
            let [a, b, c] = t.v.map(|i| self.positions[i as usize]);
            // The cross product's length is twice the area: area weighting for free.
            let n = (b - a).cross(c - a);
            for &i in &t.v {
                acc[i as usize] += n;
            }
        }
        self.normals = acc.into_iter().map(|n| n.normalize_or(Vec3::Y)).collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    fn tri_mesh() -> Mesh {
        Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            tris: vec![Tri {
                v: [0, 1, 2],
                face: 1,
            }],
            face_count: 1,
        }
    }

    #[test]
    fn transform_normals_under_non_uniform_scale() {
        // A plane x + y = 1 has normal (1,1,0)/√2; scaling x by 2 turns it into x/2 + y = 1,
        // whose normal is (1/2, 1, 0) normalised.
        let mut m = Mesh {
            positions: vec![Vec3::X, Vec3::Y, Vec3::new(1.0, 0.0, 1.0)],
            normals: vec![Vec3::new(1.0, 1.0, 0.0).normalize(); 3],
            tris: vec![Tri {
                v: [0, 1, 2],
                face: 1,
            }],
            face_count: 1,
        };
        m.transform(&Affine3A::from_scale(Vec3::new(2.0, 1.0, 1.0)));
        let want = Vec3::new(0.5, 1.0, 0.0).normalize();
        for n in &m.normals {
            assert!((*n - want).length() < 1e-6, "{n}");
        }
        assert_eq!(m.positions[0], Vec3::new(2.0, 0.0, 0.0));
        // Rotation + translation: normals rotate, do not translate.
        let mut m = tri_mesh();
        let r = Affine3A::from_rotation_translation(
            Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
            Vec3::new(5.0, 0.0, 0.0),
        );
        m.transform(&r);
        assert!((m.normals[0] - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-6);
        assert!((m.positions[2] - Vec3::new(5.0, 0.0, 1.0)).length() < 1e-6);
    }

    #[test]
    fn transform_mirror_and_flatten() {
        let mut m = tri_mesh();
        m.transform(&Affine3A::from_scale(Vec3::new(1.0, 1.0, -1.0)));
        assert!((m.normals[0] - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        assert_eq!(
            m.tris[0].v,
            [0, 2, 1],
            "mirroring keeps the winding outward"
        );
        let [a, b, c] = m.tris[0].v.map(|i| m.positions[i as usize]);
        assert!((b - a).cross(c - a).dot(m.normals[0]) > 0.0);
        // Flattening z to 0 keeps the z normal (cofactor handles the singular map).
        let mut m = tri_mesh();
        m.transform(&Affine3A::from_scale(Vec3::new(1.0, 1.0, 0.0)));
        assert!((m.normals[0] - Vec3::Z).length() < 1e-6);
        let mut m = tri_mesh();
        m.transform(&Affine3A::from_scale(Vec3::new(0.0, 1.0, 1.0)));
        assert!(
            m.normals
                .iter()
                .all(|n| n.is_finite() && (n.length() - 1.0).abs() < 1e-6)
        );
    }

    #[test]
    fn merge_renumbers_faces() {
        let a = tri_mesh();
        let mut b = tri_mesh();
        b.tris.push(Tri {
            v: [2, 1, 0],
            face: 2,
        });
        b.face_count = 2;
        let m = Mesh::merge(&[&a, &b, &a]);
        assert_eq!(m.face_count, 4);
        assert_eq!(m.positions.len(), 9);
        let faces: Vec<u32> = m.tris.iter().map(|t| t.face).collect();
        assert_eq!(faces, vec![1, 2, 3, 4]);
        assert_eq!(m.tris[1].v, [3, 4, 5]);
        assert_eq!(m.tris[3].v, [6, 7, 8]);
        assert!(m.validate().is_ok());
        assert_eq!(Mesh::merge(&[]), Mesh::default());
    }

    #[test]
    fn bounds_and_extrema() {
        assert_eq!(Mesh::default().bounds(), None);
        assert_eq!(Mesh::default().extrema(), [Vec3::ZERO; 6]);
        let m = Mesh {
            positions: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(-1.0, 2.0, 0.0),
                Vec3::new(-1.0, 5.0, 3.0),
                Vec3::new(4.0, -2.0, -3.0),
            ],
            normals: vec![Vec3::Y; 4],
            tris: vec![],
            face_count: 0,
        };
        assert_eq!(
            m.bounds(),
            Some((Vec3::new(-1.0, -2.0, -3.0), Vec3::new(4.0, 5.0, 3.0)))
        );
        let e = m.extrema();
        assert_eq!(e[0], m.positions[1], "first on ties");
        assert_eq!(e[1], m.positions[3]);
        assert_eq!(e[2], m.positions[3]);
        assert_eq!(e[3], m.positions[2]);
        assert_eq!(e[4], m.positions[3]);
        assert_eq!(e[5], m.positions[2]);
    }

    #[test]
    fn validate_catches_broken_meshes() {
        assert!(tri_mesh().validate().is_ok());
        let mut m = tri_mesh();
        m.positions[1].y = f32::NAN;
        let e = m.validate().unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
        let mut m = tri_mesh();
        m.tris[0].v[2] = 3;
        assert!(m.validate().unwrap_err().to_string().contains("index 3"));
        let mut m = tri_mesh();
        m.tris[0].face = 2;
        assert!(m.validate().is_err());
        let mut m = tri_mesh();
        m.normals.pop();
        assert!(m.validate().is_err());
        let mut m = tri_mesh();
        m.normals[0] = Vec3::INFINITY;
        assert!(m.validate().is_err());
    }

    #[test]
    fn smooth_normals_are_area_weighted() {
        let mut m = tri_mesh();
        m.normals.clear();
        m.compute_smooth_normals();
        assert_eq!(m.normals, vec![Vec3::Z; 3]);
    }
}
