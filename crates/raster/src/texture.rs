//! The texture pass over a band's fragments: normalised texture coordinates (SPEC §7.1), the
//! normal perturbation of Chapter II (SPEC §7.2) and `MODIFCOUL` (SPEC §7.4). Calls the
//! scene's texture functions only through `TextureFns`, in batches. Knows nothing about
//! rasterisation, lighting or compositing.

use crate::RenderError;
use crate::band::Frag;
use crate::view::View;
use glam::Vec3;
use soltex_scene::{Scene, TextureSpace};

/// Bump tables (`init_text2`), per figure.
#[derive(Default)]
pub struct Tables {
    pub per_fig: Vec<Option<Vec<f32>>>,
}

/// Per-worker scratch of the texture pass.
#[derive(Default)]
pub struct Scratch {
    pub pts: Vec<Vec3>,
    pub vals: Vec<f32>,
}

/// Builds the bump tables (phase 2; none yet).
pub fn build_tables(_scene: &Scene, _threads: usize) -> Result<Tables, RenderError> {
    Ok(Tables::default())
}

/// The texture pass (inert until the bump and `MODIFCOUL` stages land).
pub fn texture_pass(
    _scene: &Scene,
    _view: &View,
    _tables: &Tables,
    _frags: &mut [Frag],
    _scratch: &mut Scratch,
) -> Result<(), RenderError> {
    Ok(())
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
    let e = ts.extent;
    let q = (p.abs() - ts.min) / e;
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
