//! A figure's texture space as the texture pass reads it: texture coordinates `t` of a world
//! point (SPEC §7.1, `wrap`), the relief scale of the bump step, and the check that heights
//! are finite. Shared by the texture pass (`texture`), the bump step (`bump`) and the tables
//! (`tables`); uses none of them.

use crate::RenderError;
use glam::Vec3;
use soltex_scene::{Scene, TextureSpace};

/// Relief constant of the bump step: `k = K_RELIEF · max(E)`, E the texture box's extent
/// (in world units: times the figure's scaling since `init_text`).
///
/// `N' = normalize(N − k·(Fu·U + Fv·V))` tilts the normal as if the surface were displaced by
/// `k·F` world units: a `BUMP` in [-1, 1] moves the surface by at most 2 % of the texture
/// box's largest side. Scaling k with the box, not with the world, makes the relief look the
/// same whatever the figure's size, and makes the report's repetition factor change only the
/// width of the relief and `Fact` only its height (report §V-1). 0.02 was chosen by rendering
/// the report's Chapter V functions: `sin(2π(x + 2(1 + cos 2πy)))` (photo 3, A = 1, B = 20,
/// Fact = 1) reaches 58° of tilt on its steepest flanks (t-slope 8π² ≈ 79) and 7° along x
/// (2π): renders of photos 3–6 (Fact 0.5–1.5, repetition 1–5) show clear ridges and the
/// mirror symmetry without black areas. Steeper reliefs darken, as the report warns (§II-3).
pub const K_RELIEF: f32 = 0.02;

/// The texture box's largest side in world units: `max(E)` times the figure's scaling since
/// `init_text` (the cube root of the volume change of `init_from_world`'s inverse), so a
/// figure scaled after `init_text` keeps the same relief relative to its size.
pub(crate) fn box_side_in_world(ts: &TextureSpace) -> f32 {
    let det = ts.init_from_world.matrix3.determinant().abs();
    let grow = if det.is_finite() && det > 0.0 {
        det.powf(-1.0 / 3.0)
    } else {
        1.0
    };
    let side = ts.extent.max_element() * grow;
    if side.is_finite() && side > 0.0 {
        side
    } else {
        1.0
    }
}

pub(crate) fn fig_name(scene: &Scene, fig: usize) -> String {
    match scene.figures.get(fig) {
        Some(f) if !f.name.is_empty() => format!("figure '{}'", f.name),
        _ => format!("figure #{}", fig + 1),
    }
}

/// A `RenderError::NaN` for the first height that is not finite, with its point
/// `(x[i], y[i], z[i])`.
pub(crate) fn check_finite(
    scene: &Scene,
    fig: usize,
    x: &[f32],
    y: &[f32],
    z: &[f32],
    v: &[f32],
) -> Result<(), RenderError> {
    // A branch-free pass first (vectorised), the search only when something is wrong.
    if v.iter().fold(true, |ok, h| ok & h.is_finite()) {
        return Ok(());
    }
    match v.iter().position(|h| !h.is_finite()) {
        None => Ok(()),
        Some(i) => Err(RenderError::NaN(format!(
            "the bump function of {} returned {} at t = ({}, {}, {})",
            fig_name(scene, fig),
            v[i],
            x[i],
            y[i],
            z[i]
        ))),
    }
}

/// Tolerance within which a coordinate just outside [0, 1] counts as the box's face.
pub const FACE_TOLERANCE: f32 = 1e-4;

/// `wrap` of SPEC §7.1: values in [0, 1] (within the tolerance) are kept, others take their
/// fractional part.
#[inline]
pub fn wrap(v: f32) -> f32 {
    if (-FACE_TOLERANCE..=1.0 + FACE_TOLERANCE).contains(&v) {
        v.clamp(0.0, 1.0)
    } else if v.is_finite() {
        v - v.floor()
    } else {
        0.0
    }
}

/// A point's position in the figure's initial coordinates (where `init_text` was called).
#[inline]
pub fn init_point(ts: &TextureSpace, world: Vec3) -> Vec3 {
    ts.init_from_world.transform_point3(world)
}

/// `t = wrap((|p| − min) / E)` per axis, p in the figure's initial coordinates.
#[inline]
pub fn tex_coord_init(ts: &TextureSpace, p: Vec3) -> Vec3 {
    // Times the reciprocal, not divided, as the bump step's lanes do (a division per axis and
    // offset point cost them 1 ms a frame), so both map a point the same way.
    let q = (p.abs() - ts.min) * ts.extent.recip();
    Vec3::new(wrap(q.x), wrap(q.y), wrap(q.z))
}

/// t of a world point.
#[inline]
pub fn tex_coord(ts: &TextureSpace, world: Vec3) -> Vec3 {
    tex_coord_init(ts, init_point(ts, world))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_faces_and_repeats() {
        assert_eq!(wrap(0.0), 0.0);
        assert_eq!(wrap(1.0), 1.0);
        assert_eq!(wrap(1.00005), 1.0);
        assert_eq!(wrap(-0.00005), 0.0);
        assert!((wrap(1.25) - 0.25).abs() < 1e-6);
        assert!((wrap(-0.25) - 0.75).abs() < 1e-6);
        assert_eq!(wrap(f32::NAN), 0.0);
    }
}
