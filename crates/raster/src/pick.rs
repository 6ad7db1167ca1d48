//! `pick`: which figure, face and world point lie under a pixel, by casting the pixel-centre
//! ray through a BVH (obvhs CWBVH, `very_fast_build`) over every triangle in world space.
//! Independent of the scanline core, so each checks the other. Knows nothing about shading.

use crate::RenderError;
use crate::setup::{Surf, Surfs};
use crate::view::View;
use glam::{Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use soltex_scene::Scene;
use std::time::Duration;

/// What lies under a pixel: the figure (index into `Scene::figures`), its 1-based face and the
/// world point hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pick {
    pub figure: usize,
    pub face: u32,
    pub point: Vec3,
}

/// A BVH over the scene's surfaces.
pub(crate) struct SceneBvh<'a> {
    surfs: Surfs<'a>,
    /// Per BVH triangle, its surface's index in `surfs`.
    ids: Vec<u32>,
    tris: Vec<Triangle>,
    bvh: Option<obvhs::cwbvh::CwBvh>,
}

impl<'a> SceneBvh<'a> {
    pub(crate) fn new(scene: &'a Scene) -> SceneBvh<'a> {
        let surfs = Surfs::new(scene);
        let (mut ids, mut tris) = (Vec::new(), Vec::new());
        for (i, s) in surfs.iter() {
            ids.push(i as u32);
            tris.push(Triangle {
                v0: Vec3A::from(s.p0),
                v1: Vec3A::from(s.p0 + s.e1),
                v2: Vec3A::from(s.p0 + s.e2),
            });
        }
        let bvh = (!tris.is_empty()).then(|| {
            build_cwbvh_from_tris(
                &tris,
                BvhBuildParams::very_fast_build(),
                &mut Duration::default(),
            )
        });
        SceneBvh {
            surfs,
            ids,
            tris,
            bvh,
        }
    }

    /// Nearest hit of the ray through raster point (x, y) beyond the near plane:
    /// (surface index, depth).
    pub(crate) fn cast(&self, view: &View, x: f64, y: f64) -> Option<(usize, f32)> {
        let bvh = self.bvh.as_ref()?;
        let (o, d) = view.ray(x, y);
        if !(o.is_finite() && d.is_finite()) {
            return None;
        }
        let ray = Ray::new(Vec3A::from(o), Vec3A::from(d), view.near, f32::INFINITY);
        let mut hit = RayHit::none();
        let tris = &self.tris;
        let idx = &bvh.primitive_indices;
        if bvh.ray_traverse(ray, &mut hit, |r, id| {
            idx.get(id)
                .and_then(|&i| tris.get(i as usize))
                .map_or(f32::INFINITY, |t| t.intersect(r))
        }) {
            let k = *idx.get(hit.primitive_id as usize)? as usize;
            Some((*self.ids.get(k)? as usize, hit.t))
        } else {
            None
        }
    }

    pub(crate) fn surf(&self, i: usize) -> Surf {
        self.surfs.get(i).unwrap_or_default()
    }
}

/// The figure, face and world point under pixel (x, y) (its centre), or `None` on the
/// background or outside the viewport.
pub fn pick(scene: &Scene, x: u32, y: u32) -> Result<Option<Pick>, RenderError> {
    let (width, height) = (scene.settings.width, scene.settings.height);
    if x >= width || y >= height {
        return Err(RenderError::PixelOutside {
            x,
            y,
            width,
            height,
        });
    }
    let view = View::new(&scene.camera, width, height)?;
    if !view.in_viewport(x, y) {
        return Ok(None);
    }
    let bvh = SceneBvh::new(scene);
    let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
    Ok(bvh.cast(&view, cx, cy).map(|(s, t)| {
        let (o, d) = view.ray(cx, cy);
        let surf = bvh.surf(s);
        Pick {
            figure: surf.fig as usize,
            face: surf.face,
            point: o + d * t,
        }
    }))
}
