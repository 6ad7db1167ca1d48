//! Polygon figures: the [`Mesh`] type, the figure generators of SPEC §4, OBJ and glTF loading,
//! and in-place transforms.
//!
//! A [`Mesh`] is an indexed triangle list with per-vertex normals. Each triangle remembers the
//! 1-based *face* (polygon) it came from, so that `setrefl(F, face, …)` and `nbpolygones(F)`
//! speak of the polygons the user built (a quad of a `cube` is one face made of two triangles).
//! This crate knows nothing about colours, cameras or texture spaces; it reads model bytes it
//! is handed and never touches the file system itself.

use glam::Vec3;

/// One triangle: three vertex indices (counter-clockwise seen from outside is not required:
/// the rasteriser is two-sided) and the 1-based polygon it belongs to.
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
