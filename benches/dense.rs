//! Criterion benchmarks of dense meshes (issue 15's "1M triangles at 1280×1024 aa 4 ≤ 0.6 s"):
//! a sphere of radius 40 seen from 200 units (the bytes-per-triangle scene of
//! `benches/llvmpipe.md`, built directly as a `Scene`) with 1M triangles (1024 × 512 quads)
//! and 4M (2048 × 1024), at 1280×1024, antialiasing 4, 1 and 2 threads. Most of such a
//! frame's triangles are smaller than a pixel: it measures the per-triangle work of the
//! setup, the binning and the rasteriser rather than the per-sample work. Results:
//! `benches/llvmpipe.md` ("session 6, memory").

use criterion::{Criterion, criterion_group};
use glam::{Vec2, Vec3};
use soltex_mesh::r#gen;
use soltex_raster::{RenderOptions, render};
use soltex_scene::{Camera, Figure, Light, Projection, Refl, Scene, Settings};
use std::hint::black_box;
use std::time::Duration;

/// The sphere of `nu × nv` quads (2·nu·nv triangles) at `width × height`, antialiasing `aa`.
fn dense(nu: u32, nv: u32, width: u32, height: u32, aa: u32) -> Scene {
    let mesh = r#gen::sphere(40.0, nu, nv).unwrap();
    let faces = mesh.face_count as usize;
    Scene {
        figures: vec![Figure {
            name: String::new(),
            mesh,
            color: Vec3::new(1.0, 0.55, 0.1),
            refl: vec![Refl { w: 0.35, n: 15.0 }; faces],
            transp: None,
            texture: None,
        }],
        lights: vec![Light {
            number: 1,
            color: Vec3::splat(0.6),
            direction: Vec3::new(160.0, -320.0, 90.0),
        }],
        camera: Camera {
            eye: Vec3::new(0.0, 0.0, -200.0),
            interest: Vec3::ZERO,
            up: Vec3::Y,
            projection: Projection::Perspective { fov_y_deg: 28.0 },
            window: Some((Vec2::splat(-45.0), Vec2::splat(45.0))),
            viewport: None,
        },
        ambient: Vec3::splat(0.3),
        background: Vec3::new(0.5, 0.5, 1.0),
        settings: Settings {
            width,
            height,
            antialias: aa,
            ..Settings::default()
        },
        ..Scene::default()
    }
}

fn benches(c: &mut Criterion) {
    for (name, nu, nv) in [("sphere1M", 1024, 512), ("sphere4M", 2048, 1024)] {
        let scene = dense(nu, nv, 1280, 1024, 4);
        for t in [1, 2] {
            let opts = RenderOptions {
                threads: t,
                ..RenderOptions::default()
            };
            c.bench_function(&format!("{name}/1280x1024/aa4/t{t}"), |b| {
                b.iter(|| black_box(render(&scene, None, &opts).unwrap()))
            });
        }
    }
}

criterion_group! {
    name = group;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    targets = benches
}

fn main() {
    group();
    Criterion::default().configure_from_args().final_summary();
}
