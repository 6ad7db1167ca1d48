//! The view: the camera frame (SPEC §6), the window → viewport → raster mapping, and rays
//! through raster points. Knows nothing about triangles or shading.
//!
//! Conventions (all documented here once):
//! - Left-handed world, y up. `forward = normalize(interest − eye)`,
//!   `right = normalize(up × forward)`, `true_up = forward × right`; with
//!   `perscam(<<0,0,-300>>, <<0,0,0>>, <<0,1,0>>, a)` +x is screen right and +y screen up.
//! - Camera space: `(x, y, z) = ((P−eye)·right, (P−eye)·true_up, (P−eye)·forward)`; `z` is the
//!   distance along the line of sight (the depth AOV).
//! - Raster space: pixel (i, j) covers `[i, i+1) × [j, j+1)`, origin at the top-left corner,
//!   pixel centres at half-integers.
//! - `window(lo, hi)` is a rectangle on the plane through the interest point perpendicular to
//!   the line of sight, in world units along `right`/`true_up`, relative to the interest point.
//!   Without it, a `perscam` shows `2·D·tan(fov/2)` vertically (D = |interest − eye|) and a
//!   `parcam` shows what a 28° `perscam` would (its documented default); the width follows the
//!   viewport's aspect ratio.
//! - `viewport(lo, hi)` are fractions of the full image, x from the left, **y up from the
//!   bottom** as in MIRA. The window is mapped onto it preserving its aspect ratio, centred;
//!   pixels outside the viewport show the background.
//! - Both projections clip at a near plane 10⁻³·D in front of the eye: nothing behind the
//!   eye is drawn, even by `parcam`.

use crate::RenderError;
use glam::{DVec2, Vec3};
use soltex_scene::{Camera, Projection};

/// The largest image side accepted (pixel indices within a band stay in `u32`).
pub const MAX_SIDE: u32 = 1 << 20;

/// The vertical field of view a `parcam` without `window` borrows (degrees).
pub const PARCAM_DEFAULT_FOV_DEG: f32 = 28.0;

/// The camera frame and the camera → raster map.
///
/// Perspective: `x_r = (ax·x + bx·z)/z`, `y_r = (−ay·y + by·z)/z`.
/// Parallel: `x_r = ax·x + bx`, `y_r = −ay·y + by`.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub perspective: bool,
    pub ax: f64,
    pub bx: f64,
    pub ay: f64,
    pub by: f64,
    inv_ax: f64,
    inv_ay: f64,
    /// Near clipping distance along the line of sight.
    pub near: f32,
    /// Viewport in whole pixels: columns `x0..x1`, rows `y0..y1` (rows from the top).
    pub vp_x0: u32,
    pub vp_x1: u32,
    pub vp_y0: u32,
    pub vp_y1: u32,
}

fn degenerate(msg: impl Into<String>) -> RenderError {
    RenderError::Degenerate(msg.into())
}

impl View {
    /// Sets the view up for a `width × height` image, or says why the camera is degenerate.
    pub fn new(cam: &Camera, width: u32, height: u32) -> Result<View, RenderError> {
        let finite = |v: Vec3| v.is_finite();
        if !finite(cam.eye) || !finite(cam.interest) || !finite(cam.up) {
            return Err(degenerate(
                "the camera's eye, interest point or up vector is not finite",
            ));
        }
        let sight = cam.interest - cam.eye;
        let dist = sight.length();
        if dist <= 1e-12 * cam.eye.length().max(1.0) || dist == 0.0 {
            return Err(degenerate("the eye and the interest point coincide"));
        }
        let forward = sight / dist;
        let right = cam.up.cross(forward);
        if right.length() <= 1e-6 * cam.up.length() || cam.up.length() == 0.0 {
            return Err(degenerate(
                "the up vector is zero or parallel to the line of sight",
            ));
        }
        let right = right.normalize();
        let up = forward.cross(right);

        if width == 0 || height == 0 {
            return Err(degenerate(format!(
                "the image size {width}×{height} is empty"
            )));
        }
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(RenderError::BadSetting(format!(
                "the image size {width}×{height} exceeds the largest side of {MAX_SIDE} pixels"
            )));
        }
        let (w, h) = (width as f64, height as f64);

        // Viewport in raster pixels (y up from the bottom in the scene, rows from the top here).
        let (vlo, vhi) = match cam.viewport {
            Some((lo, hi)) => {
                let lo = lo.as_dvec2().clamp(DVec2::ZERO, DVec2::ONE);
                let hi = hi.as_dvec2().clamp(DVec2::ZERO, DVec2::ONE);
                if !(hi.x > lo.x && hi.y > lo.y) {
                    return Err(degenerate(format!(
                        "the viewport ({}, {}) – ({}, {}) is empty",
                        lo.x, lo.y, hi.x, hi.y
                    )));
                }
                (lo, hi)
            }
            None => (DVec2::ZERO, DVec2::ONE),
        };
        let vx0 = (vlo.x * w).round().clamp(0.0, w);
        let vx1 = (vhi.x * w).round().clamp(0.0, w);
        let vy0 = ((1.0 - vhi.y) * h).round().clamp(0.0, h);
        let vy1 = ((1.0 - vlo.y) * h).round().clamp(0.0, h);
        // The continuous viewport rectangle the window maps onto.
        let (rx0, rx1) = (vlo.x * w, vhi.x * w);
        let (ry0, ry1) = ((1.0 - vhi.y) * h, (1.0 - vlo.y) * h);
        let (vw, vh) = (rx1 - rx0, ry1 - ry0);
        let (vcx, vcy) = ((rx0 + rx1) / 2.0, (ry0 + ry1) / 2.0);

        let d = dist as f64;
        let fov_window = |fov_deg: f64| -> Result<(DVec2, DVec2), RenderError> {
            if !(fov_deg > 0.0 && fov_deg < 180.0) {
                return Err(degenerate(format!(
                    "the field of view {fov_deg}° is outside (0°, 180°)"
                )));
            }
            let half_h = d * (fov_deg.to_radians() / 2.0).tan();
            let half_w = half_h * vw / vh;
            Ok((DVec2::new(-half_w, -half_h), DVec2::new(half_w, half_h)))
        };
        let (perspective, (wlo, whi)) = match (cam.projection, cam.window) {
            (Projection::Perspective { .. }, Some(win)) | (Projection::Parallel, Some(win)) => (
                matches!(cam.projection, Projection::Perspective { .. }),
                (
                    win.0.as_dvec2().min(win.1.as_dvec2()),
                    win.0.as_dvec2().max(win.1.as_dvec2()),
                ),
            ),
            (Projection::Perspective { fov_y_deg }, None) => (true, fov_window(fov_y_deg as f64)?),
            (Projection::Parallel, None) => (false, fov_window(PARCAM_DEFAULT_FOV_DEG as f64)?),
        };
        let (ww, wh) = (whi.x - wlo.x, whi.y - wlo.y);
        if !(ww > 0.0 && wh > 0.0 && ww.is_finite() && wh.is_finite()) {
            return Err(degenerate(format!(
                "the window ({}, {}) – ({}, {}) is empty",
                wlo.x, wlo.y, whi.x, whi.y
            )));
        }
        // Pixels per world unit on the interest plane, preserving the window's aspect ratio.
        let s = (vw / ww).min(vh / wh);
        let (wcx, wcy) = ((wlo.x + whi.x) / 2.0, (wlo.y + whi.y) / 2.0);
        let (ax, ay) = if perspective { (s * d, s * d) } else { (s, s) };
        let bx = vcx - s * wcx;
        let by = vcy + s * wcy;
        Ok(View {
            eye: cam.eye,
            forward,
            right,
            up,
            perspective,
            ax,
            bx,
            ay,
            by,
            inv_ax: 1.0 / ax,
            inv_ay: 1.0 / ay,
            near: (1e-3 * dist).max(1e-6),
            vp_x0: vx0 as u32,
            vp_x1: vx1 as u32,
            vp_y0: vy0 as u32,
            vp_y1: vy1 as u32,
        })
    }

    /// World → camera coordinates.
    #[inline]
    pub fn camera_from_world(&self, p: Vec3) -> Vec3 {
        let d = p - self.eye;
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// Camera → raster (x, y); for perspective `c.z` must be positive.
    #[inline]
    pub fn raster_from_camera(&self, c: Vec3) -> DVec2 {
        let (x, y, z) = (c.x as f64, c.y as f64, c.z as f64);
        if self.perspective {
            DVec2::new(
                (self.ax * x + self.bx * z) / z,
                (-self.ay * y + self.by * z) / z,
            )
        } else {
            DVec2::new(self.ax * x + self.bx, -self.ay * y + self.by)
        }
    }

    /// The ray through raster point `(x, y)`: origin and a direction whose component along
    /// `forward` is 1 (so the ray parameter is the depth), in world space.
    #[inline]
    pub fn ray(&self, x: f64, y: f64) -> (Vec3, Vec3) {
        let cx = ((x - self.bx) * self.inv_ax) as f32;
        let cy = ((self.by - y) * self.inv_ay) as f32;
        if self.perspective {
            (self.eye, self.forward + self.right * cx + self.up * cy)
        } else {
            (self.eye + self.right * cx + self.up * cy, self.forward)
        }
    }

    /// How the ray origin and direction change per raster unit in x and in y:
    /// `(d_origin/dx, d_dir/dx, d_origin/dy, d_dir/dy)`.
    #[inline]
    pub fn ray_differentials(&self) -> (Vec3, Vec3, Vec3, Vec3) {
        let rx = self.right * self.inv_ax as f32;
        let uy = -self.up * self.inv_ay as f32;
        if self.perspective {
            (Vec3::ZERO, rx, Vec3::ZERO, uy)
        } else {
            (rx, Vec3::ZERO, uy, Vec3::ZERO)
        }
    }

    /// The unit vector from P toward the eye.
    #[inline]
    pub fn to_eye(&self, p: Vec3) -> Vec3 {
        if self.perspective {
            (self.eye - p).normalize_or(-self.forward)
        } else {
            -self.forward
        }
    }

    /// Whether raster pixel (x, y) lies inside the viewport.
    pub fn in_viewport(&self, x: u32, y: u32) -> bool {
        x >= self.vp_x0 && x < self.vp_x1 && y >= self.vp_y0 && y < self.vp_y1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    #[test]
    fn default_camera_axes() {
        let v = View::new(&Camera::default(), 100, 80).unwrap();
        assert!((v.right - Vec3::X).length() < 1e-6);
        assert!((v.up - Vec3::Y).length() < 1e-6);
        // A point to the right and above the interest lands right of and above the centre.
        let r = v.raster_from_camera(v.camera_from_world(Vec3::new(10.0, 10.0, 0.0)));
        assert!(r.x > 50.0 && r.y < 40.0);
        // The vertical fov covers the image height.
        let half = 300.0 * (14f32.to_radians()).tan();
        let top = v.raster_from_camera(v.camera_from_world(Vec3::new(0.0, half, 0.0)));
        assert!(top.y.abs() < 1e-3, "{top:?}");
    }

    #[test]
    fn degenerate_cameras() {
        let c = Camera {
            interest: Camera::default().eye,
            ..Camera::default()
        };
        assert!(matches!(
            View::new(&c, 10, 10),
            Err(RenderError::Degenerate(_))
        ));
        let c = Camera {
            up: Vec3::Z,
            ..Camera::default()
        };
        assert!(matches!(
            View::new(&c, 10, 10),
            Err(RenderError::Degenerate(_))
        ));
        let c = Camera {
            window: Some((Vec2::ZERO, Vec2::new(0.0, 1.0))),
            ..Camera::default()
        };
        assert!(matches!(
            View::new(&c, 10, 10),
            Err(RenderError::Degenerate(_))
        ));
    }

    #[test]
    fn window_and_viewport() {
        // A 20×10 window onto the left half of a 200×100 image: 100×100 px viewport, the
        // window fills its width (5 px per unit), centred vertically.
        let c = Camera {
            window: Some((Vec2::new(-10.0, -5.0), Vec2::new(10.0, 5.0))),
            viewport: Some((Vec2::new(0.0, 0.0), Vec2::new(0.5, 1.0))),
            ..Camera::default()
        };
        let v = View::new(&c, 200, 100).unwrap();
        let tl = v.raster_from_camera(v.camera_from_world(Vec3::new(-10.0, 5.0, 0.0)));
        let br = v.raster_from_camera(v.camera_from_world(Vec3::new(10.0, -5.0, 0.0)));
        assert!((tl - DVec2::new(0.0, 25.0)).length() < 1e-3, "{tl:?}");
        assert!((br - DVec2::new(100.0, 75.0)).length() < 1e-3, "{br:?}");
        assert!(v.in_viewport(99, 0) && !v.in_viewport(100, 0));
        // The ray through a raster point hits the interest plane where it was projected from.
        let (o, d) = v.ray(tl.x, tl.y);
        let p = o + d * 300.0;
        assert!((p - Vec3::new(-10.0, 5.0, 0.0)).length() < 1e-3, "{p:?}");
    }
}
