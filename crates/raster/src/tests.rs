//! Unit tests of the whole core: analytic renders, determinism, clipping, coverage, memory
//! estimate and the scanline-versus-BVH agreement. (Texture-pass tests live in `tex_tests`.)

use super::*;
use glam::{Affine3A, Vec2, Vec3};
use soltex_mesh::Mesh;
use soltex_mesh::r#gen;
use soltex_scene::{Camera, Figure, Light, Projection, Refl, Settings};

/// A xorshift64 stream from `seed` (non-zero): the unit tests' reproducible random numbers.
pub(crate) fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    }
}

pub(crate) fn figure(mesh: Mesh, color: Vec3) -> Figure {
    let faces = mesh.face_count as usize;
    Figure {
        name: String::new(),
        mesh,
        color,
        refl: vec![Refl::default(); faces],
        transp: None,
        texture: None,
    }
}

pub(crate) fn scene_with(figures: Vec<Figure>, w: u32, h: u32, aa: u32) -> Scene {
    Scene {
        figures,
        lights: vec![Light {
            number: 1,
            color: Vec3::splat(0.7),
            direction: Vec3::new(1.0, -1.0, 1.0),
        }],
        ambient: Vec3::splat(0.2),
        background: Vec3::new(0.5, 0.5, 1.0),
        settings: Settings {
            width: w,
            height: h,
            antialias: aa,
            ..Settings::default()
        },
        ..Scene::default()
    }
}

/// A parallel camera looking along +z at the origin with a window of `w × h` world units, so
/// that one world unit is one pixel on a `w × h` image.
pub(crate) fn pixel_camera(w: u32, h: u32) -> Camera {
    Camera {
        eye: Vec3::new(0.0, 0.0, -100.0),
        interest: Vec3::ZERO,
        up: Vec3::Y,
        projection: Projection::Parallel,
        window: Some((
            Vec2::new(-(w as f32) / 2.0, -(h as f32) / 2.0),
            Vec2::new(w as f32 / 2.0, h as f32 / 2.0),
        )),
        viewport: None,
    }
}

/// A 1-face square in the plane z = `z`, normal toward −z (toward the default eye).
pub(crate) fn square(lo: Vec2, hi: Vec2, z: f32) -> Mesh {
    r#gen::grid(
        Vec3::new(lo.x, lo.y, z),
        Vec3::new(0.0, hi.y - lo.y, 0.0),
        Vec3::new(hi.x - lo.x, 0.0, 0.0),
        1,
        1,
    )
    .unwrap()
}

fn px(f: &Frame, x: u32, y: u32) -> [f32; 4] {
    f.rgba[(y * f.width + x) as usize]
}

fn opts(threads: usize) -> RenderOptions<'static> {
    RenderOptions {
        threads,
        ..RenderOptions::default()
    }
}

#[test]
fn square_faces_the_eye() {
    let m = square(Vec2::splat(-1.0), Vec2::splat(1.0), 0.0);
    assert!(m.normals[0].z < -0.99, "{:?}", m.normals[0]);
}

#[test]
fn flat_face_lit_head_on_is_exact_phong() {
    let (w, h) = (40, 30);
    let mut fig = figure(
        square(Vec2::splat(-100.0), Vec2::splat(100.0), 0.0),
        Vec3::new(0.8, 0.4, 0.2),
    );
    fig.refl = vec![Refl { w: 0.5, n: 7.0 }];
    let mut scene = scene_with(vec![fig], w, h, 2);
    scene.camera = pixel_camera(w, h);
    // Light travels along +z, i.e. comes from the eye's side: N·L = 1 and, the view being
    // parallel, M = L so N·M = 1.
    scene.lights = vec![Light {
        number: 1,
        color: Vec3::new(0.6, 0.7, 0.8),
        direction: Vec3::Z,
    }];
    scene.ambient = Vec3::splat(0.25);
    let f = render(&scene, None, &opts(1)).unwrap();
    let c = Vec3::new(0.8, 0.4, 0.2);
    let l = Vec3::new(0.6, 0.7, 0.8);
    let want = 0.25 * c + l * c + 0.5 * l;
    for y in 0..h {
        for x in 0..w {
            let p = px(&f, x, y);
            let got = Vec3::new(p[0], p[1], p[2]);
            assert!(
                (got - want).abs().max_element() < 1e-5,
                "({x},{y}) {got} vs {want}"
            );
            assert_eq!(p[3], 1.0);
        }
    }
}

#[test]
fn perspective_highlight_matches_formula() {
    // Perspective camera: V varies per pixel; check one pixel against the formula with the
    // point `pick` finds.
    let mut fig = figure(
        square(Vec2::splat(-500.0), Vec2::splat(500.0), 0.0),
        Vec3::ONE,
    );
    fig.refl = vec![Refl { w: 1.0, n: 20.0 }];
    let mut scene = scene_with(vec![fig], 64, 48, 1);
    scene.lights = vec![Light {
        number: 1,
        color: Vec3::ONE,
        direction: Vec3::new(0.3, -0.2, 1.0),
    }];
    scene.ambient = Vec3::ZERO;
    let f = render(&scene, None, &opts(2)).unwrap();
    for (x, y) in [(5, 5), (32, 24), (60, 40)] {
        let hit = pick(&scene, x, y).unwrap().unwrap();
        let n = -Vec3::Z;
        let l = -Vec3::new(0.3, -0.2, 1.0).normalize();
        let v = (scene.camera.eye - hit.point).normalize();
        let m = (l + v).normalize();
        let want = n.dot(l).max(0.0) + n.dot(m).max(0.0).powf(20.0);
        let got = px(&f, x, y)[0];
        assert!((got - want).abs() < 1e-4, "({x},{y}) {got} vs {want}");
    }
}

#[test]
fn background_pixels_are_the_background() {
    let fig = figure(square(Vec2::splat(-5.0), Vec2::splat(5.0), 0.0), Vec3::ONE);
    let scene = scene_with(vec![fig], 50, 40, 3);
    let f = render(&scene, None, &opts(0)).unwrap();
    assert_eq!(px(&f, 0, 0), [0.5, 0.5, 1.0, 0.0]);
    assert_eq!(px(&f, 49, 39), [0.5, 0.5, 1.0, 0.0]);
    assert_eq!(px(&f, 25, 20)[3], 1.0);
    // An empty scene is all background.
    let f = render(&scene_with(vec![], 8, 8, 1), None, &opts(1)).unwrap();
    assert!(f.rgba.iter().all(|p| *p == [0.5, 0.5, 1.0, 0.0]));
}

pub(crate) fn sphere_scene(w: u32, h: u32, aa: u32) -> Scene {
    let mut sphere = figure(
        r#gen::sphere(60.0, 32, 16).unwrap(),
        Vec3::new(1.0, 0.5, 0.1),
    );
    sphere.refl = vec![Refl { w: 0.6, n: 30.0 }; sphere.mesh.face_count as usize];
    let mut floor = figure(
        r#gen::grid(
            Vec3::new(-200.0, -60.0, -200.0),
            Vec3::new(400.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 400.0),
            4,
            4,
        )
        .unwrap(),
        Vec3::splat(0.7),
    );
    floor.name = "FLOOR".into();
    let mut scene = scene_with(vec![sphere, floor], w, h, aa);
    scene.camera.eye = Vec3::new(40.0, 90.0, -300.0);
    scene
}

#[test]
fn determinism_across_thread_counts() {
    let mut scene = sphere_scene(97, 61, 3);
    let a = render(
        &scene,
        None,
        &RenderOptions {
            threads: 1,
            aovs: vec![Aov::Depth, Aov::Normal],
            progress: None,
            stage_times: None,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    for t in [2, 3, 0] {
        let b = render(
            &scene,
            None,
            &RenderOptions {
                threads: t,
                aovs: vec![Aov::Depth, Aov::Normal],
                progress: None,
                stage_times: None,
                ..RenderOptions::default()
            },
        )
        .unwrap();
        assert!(a == b, "threads {t} differ");
    }
    // A mesh large enough for the setup to be split across threads.
    let mut big = sphere_scene(64, 48, 2);
    big.figures[0].mesh = r#gen::sphere(60.0, 128, 64).unwrap();
    big.figures[0].refl = vec![Refl { w: 0.5, n: 9.0 }; big.figures[0].mesh.face_count as usize];
    let b1 = render(&big, None, &opts(1)).unwrap();
    assert_eq!(b1, render(&big, None, &opts(2)).unwrap());
    assert_eq!(b1, render(&big, None, &opts(3)).unwrap());
    // Draw order does not matter either.
    let f1 = render(&scene, None, &opts(2)).unwrap();
    scene.figures.reverse();
    let f2 = render(&scene, None, &opts(2)).unwrap();
    assert_eq!(f1.rgba, f2.rgba);
}

#[test]
fn progress_reports_every_band() {
    let scene = sphere_scene(40, 70, 1);
    let count = AtomicUsize::new(0);
    let cb = |_d: usize, total: usize| {
        assert_eq!(total, 5);
        count.fetch_add(1, Ordering::Relaxed);
    };
    render(
        &scene,
        None,
        &RenderOptions {
            threads: 2,
            aovs: vec![],
            progress: Some(&cb),
            stage_times: None,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    assert_eq!(count.load(Ordering::Relaxed), 5);
}

#[test]
fn near_plane_straddling_figure() {
    // A floor from behind the eye to far ahead: the lower half of the image is floor.
    let floor = figure(
        r#gen::grid(
            Vec3::new(-1000.0, -50.0, -2000.0),
            Vec3::new(2000.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 4000.0),
            1,
            1,
        )
        .unwrap(),
        Vec3::ONE,
    );
    let scene = scene_with(vec![floor], 60, 40, 2);
    let f = render(&scene, None, &opts(2)).unwrap();
    let cov: f32 = f.rgba.iter().map(|p| p[3]).sum::<f32>() / (60.0 * 40.0);
    assert!((0.40..0.52).contains(&cov), "coverage {cov}");
    // Bottom row fully covered, top row empty.
    assert!((0..60).all(|x| px(&f, x, 39)[3] == 1.0));
    assert!((0..60).all(|x| px(&f, x, 0)[3] == 0.0));
    assert!(f.rgba.iter().all(|p| p.iter().all(|v| v.is_finite())));
    // A triangle with a vertex exactly at the eye and one behind it.
    let m = Mesh {
        positions: vec![
            Vec3::new(0.0, 0.0, -300.0),
            Vec3::new(10.0, -20.0, -400.0),
            Vec3::new(-10.0, -20.0, 100.0),
        ],
        normals: vec![Vec3::Y; 3],
        tris: vec![soltex_mesh::Tri {
            v: [0, 1, 2],
            face: 1,
        }],
        face_count: 1,
    };
    let scene = scene_with(vec![figure(m, Vec3::ONE)], 30, 20, 2);
    let f = render(&scene, None, &opts(1)).unwrap();
    assert!(f.rgba.iter().all(|p| p.iter().all(|v| v.is_finite())));
}

#[test]
fn off_screen_and_nan_geometry() {
    let far_right = figure(
        square(Vec2::new(1000.0, -5.0), Vec2::new(1010.0, 5.0), 0.0),
        Vec3::ONE,
    );
    let behind = figure(
        square(Vec2::splat(-5.0), Vec2::splat(5.0), -400.0),
        Vec3::ONE,
    );
    let scene = scene_with(vec![far_right, behind], 30, 20, 2);
    let f = render(&scene, None, &opts(1)).unwrap();
    assert!(f.rgba.iter().all(|p| p[3] == 0.0));
    // Partly off screen: a square covering the right half and beyond.
    let half = figure(
        square(Vec2::new(0.0, -500.0), Vec2::new(5000.0, 500.0), 0.0),
        Vec3::ONE,
    );
    let mut scene = scene_with(vec![half], 30, 20, 1);
    scene.camera = pixel_camera(30, 20);
    let f = render(&scene, None, &opts(1)).unwrap();
    assert_eq!(px(&f, 14, 10)[3], 0.0);
    assert_eq!(px(&f, 15, 10)[3], 1.0);
    assert_eq!(px(&f, 29, 0)[3], 1.0);
    // NaN vertices are skipped.
    let mut m = square(Vec2::splat(-5.0), Vec2::splat(5.0), 0.0);
    m.positions[0] = Vec3::NAN;
    let scene = scene_with(vec![figure(m, Vec3::ONE)], 30, 20, 1);
    let f = render(&scene, None, &opts(1)).unwrap();
    assert!(f.rgba.iter().all(|p| p.iter().all(|v| v.is_finite())));
}

#[test]
fn aa_edge_coverage_is_the_covered_fraction() {
    let (w, h) = (20, 10);
    for (edge, n) in [(0.3f32, 8u32), (0.5, 4), (0.75, 4), (0.6, 5)] {
        // Square covering x < edge − 10 (pixel column 0 spans x ∈ [−10, −9]).
        let fig = figure(
            square(
                Vec2::new(-100.0, -100.0),
                Vec2::new(-10.0 + edge, 100.0),
                0.0,
            ),
            Vec3::ONE,
        );
        let mut scene = scene_with(vec![fig], w, h, n);
        scene.camera = pixel_camera(w, h);
        scene.lights.clear();
        scene.ambient = Vec3::ONE;
        scene.background = Vec3::ZERO;
        let f = render(&scene, None, &opts(1)).unwrap();
        let p = px(&f, 0, 5);
        let want = ((edge * n as f32 - 0.5).floor() + 1.0) / n as f32;
        assert!(
            (p[3] - want).abs() < 1e-6,
            "edge {edge} n {n}: {} vs {want}",
            p[3]
        );
        assert!((p[3] - edge).abs() <= 0.5 / n as f32 + 1e-6);
        assert!((p[0] - p[3]).abs() < 1e-6);
        assert_eq!(px(&f, 1, 5)[3], 0.0);
    }
}

#[test]
fn shared_edges_are_neither_doubled_nor_dropped() {
    // A 10×10 grid of quads: every sample inside is owned by exactly one triangle (coverage
    // exactly 1, never more, even with the layer path that would double-count).
    let mut fig = figure(
        r#gen::grid(
            Vec3::new(-7.3, -6.1, 0.0),
            Vec3::new(0.0, 13.7, 0.0),
            Vec3::new(14.9, 0.0, 0.0),
            10,
            10,
        )
        .unwrap(),
        Vec3::ONE,
    );
    fig.transp = Some(soltex_scene::Transp {
        tmin: 0.5,
        tmax: 0.5,
        m: 1.0,
    });
    let mut scene = scene_with(vec![fig], 20, 16, 4);
    scene.camera = pixel_camera(20, 16);
    scene.flags.transparency = true;
    scene.lights.clear();
    scene.ambient = Vec3::ONE;
    scene.background = Vec3::ZERO;
    let f = render(&scene, None, &opts(1)).unwrap();
    // Interior pixels: half transmitted over black: 0.5 exactly.
    for y in 3..12 {
        for x in 4..16 {
            let p = px(&f, x, y);
            assert!((p[0] - 0.5).abs() < 1e-6 && p[3] == 1.0, "({x},{y}) {p:?}");
        }
    }
}

#[test]
fn memory_estimate_grows() {
    let a = estimate_memory(&sphere_scene(100, 100, 1), None, None);
    let b = estimate_memory(&sphere_scene(200, 100, 1), None, None);
    let c = estimate_memory(&sphere_scene(200, 100, 4), None, None);
    assert!(a < b && b < c, "{a} {b} {c}");
    assert!(a > 100 * 100 * 16);
}

#[test]
fn memory_estimate_of_a_region_is_bounded_by_the_region() {
    // A 60000×60000 frame (3.6·10⁹ pixels): its estimate is tens of GiB (16 bytes of RGBA a
    // pixel at least), a 100×50 tile's
    // is the tile's pixels plus the scene's geometry, whatever the full size.
    let big = sphere_scene(60_000, 60_000, 4);
    let small = sphere_scene(200, 100, 4);
    let tile = Region::new(1000, 2000, 1100, 2050);
    let whole = estimate_memory(&big, None, None);
    let part = estimate_memory(&big, None, Some(tile));
    assert!(whole > 3_600_000_000 * 16, "{whole}");
    assert_eq!(
        part,
        estimate_memory(&small, None, Some(Region::new(0, 0, 100, 50)))
    );
    assert!(part < estimate_memory(&small, None, None), "{part}");
    // Twice the tile's area: about twice its pixel-proportional part, never more.
    let part2 = estimate_memory(&big, None, Some(Region::new(1000, 2000, 1100, 2100)));
    assert!(part < part2 && part2 < 2 * part, "{part} {part2}");
    // The part of a region outside the image counts for nothing.
    assert_eq!(
        estimate_memory(&small, None, Some(Region::new(150, 50, 400, 300))),
        estimate_memory(&small, None, Some(Region::new(150, 50, 200, 100)))
    );
}

#[test]
fn bad_settings_are_errors() {
    let mut scene = sphere_scene(10, 10, 9);
    assert!(matches!(
        render(&scene, None, &opts(1)),
        Err(RenderError::BadSetting(_))
    ));
    scene.settings.antialias = 1;
    scene.camera.up = Vec3::new(0.0, 0.0, 5.0);
    scene.camera.eye = Vec3::new(0.0, 0.0, -300.0);
    let e = render(&scene, None, &opts(1)).unwrap_err();
    assert!(matches!(e, RenderError::Degenerate(_)), "{e}");
    scene.settings.width = 0;
    assert!(render(&scene, None, &opts(1)).is_err());
    let mut huge = sphere_scene(u32::MAX, u32::MAX, 8);
    huge.figures[0].texture = Some(soltex_scene::TextureSpace {
        min: Vec3::ZERO,
        extent: Vec3::ONE,
        init_from_world: Affine3A::IDENTITY,
        table_size: Some(u32::MAX),
    });
    assert!(matches!(
        render(&huge, None, &opts(1)),
        Err(RenderError::TooLarge { .. })
    ));
    let wide = sphere_scene(1 << 21, 1, 1);
    assert!(matches!(
        render(&wide, None, &opts(1)),
        Err(RenderError::BadSetting(_))
    ));
    assert!(pick(&wide, 0, 0).is_err());
    assert!(matches!(
        pick(&sphere_scene(10, 10, 1), 10, 0),
        Err(RenderError::PixelOutside { .. })
    ));
}

#[test]
fn viewport_outside_is_background() {
    let fig = figure(
        square(Vec2::splat(-1000.0), Vec2::splat(1000.0), 0.0),
        Vec3::ONE,
    );
    let mut scene = scene_with(vec![fig], 40, 20, 1);
    scene.camera.viewport = Some((Vec2::new(0.5, 0.0), Vec2::new(1.0, 0.5)));
    let f = render(&scene, None, &opts(1)).unwrap();
    // Viewport: columns 20..40, rows 10..20 (y up from the bottom).
    assert_eq!(px(&f, 10, 15)[3], 0.0);
    assert_eq!(px(&f, 30, 5)[3], 0.0);
    assert_eq!(px(&f, 30, 15)[3], 1.0);
}

#[test]
fn scanline_agrees_with_bvh_pick() {
    let mut scene = sphere_scene(120, 90, 1);
    // Move the sphere so figures overlap interestingly and rotate it a bit.
    scene.figures[0]
        .mesh
        .transform(&Affine3A::from_rotation_y(0.3));
    let (w, h) = (scene.settings.width, scene.settings.height);
    let view = view::View::new(&scene.camera, w, h).unwrap();
    let setup = setup::build(&scene, &view, Region::full(w, h), setup::BAND_ROWS, 2);
    let layer = vec![false; scene.figures.len()];
    let bvh = pick::SceneBvh::new(&scene);
    let mut scratch = band::Scratch::default();
    let (mut checked, mut disagree) = (0, 0);
    for b in 0..setup.bins.len() {
        let mut bf = band::BandFrags::default();
        let cx = band::Raster {
            setup: &setup,
            view: &view,
            layer_fig: &layer,
            n: 1,
            derivatives: true,
        };
        band::rasterise(
            &cx,
            b,
            setup.band_rect(b),
            &mut scratch,
            &mut bf,
            &mut band::Growth::unbounded(),
        )
        .unwrap();
        for k in 0..bf.rect.pixels() as usize {
            if k % 7 != 0 {
                continue;
            }
            let (x, y) = (k as u32 % w, bf.rect.y0 + k as u32 / w);
            let scan = bf.frags[bf.start[k] as usize..bf.start[k + 1] as usize]
                .first()
                .map(|f| f.surf as usize);
            let ray = bvh.cast(&view, x as f64 + 0.5, y as f64 + 0.5).map(|h| h.0);
            checked += 1;
            if scan != ray {
                let s = scan.map(|s| (setup.surf(s as u32).fig, setup.surf(s as u32).face));
                let r = ray.map(|s| (setup.surf(s as u32).fig, setup.surf(s as u32).face));
                if s != r {
                    disagree += 1;
                }
            }
        }
    }
    assert!(checked > 1000, "{checked}");
    assert!(
        disagree * 100 <= checked,
        "{disagree} of {checked} pixels disagree"
    );
}

/// Writes a frame as a binary PPM (sRGB-ish gamma 2.2, for eyeballing only).
pub(crate) fn dump_ppm(f: &Frame, path: &str) {
    let mut out = format!("P6 {} {} 255\n", f.width, f.height).into_bytes();
    for p in &f.rgba {
        for c in &p[..3] {
            out.push((c.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8);
        }
    }
    let _ = std::fs::write(path, out);
}

#[test]
#[ignore = "writes /tmp/raster-*.ppm for looking at"]
fn dump_images() {
    let mut s = sphere_scene(320, 240, 4);
    s.camera.projection = Projection::Perspective { fov_y_deg: 40.0 };
    dump_ppm(
        &render(&s, None, &opts(0)).unwrap(),
        "/tmp/raster-sphere.ppm",
    );
}

#[test]
#[ignore = "timing printout; run with --release --nocapture"]
fn time_sphere() {
    let mut s = sphere_scene(767, 575, 4);
    s.figures.truncate(1);
    s.figures[0].mesh = r#gen::sphere(60.0, 128, 64).unwrap();
    s.camera.eye = Vec3::new(0.0, 0.0, -300.0);
    // Interleaved runs, best of 15 each: the least disturbed frame on a shared machine.
    let mut best = [std::time::Duration::MAX; 2];
    for _ in 0..15 {
        for (i, t) in [1, 2].into_iter().enumerate() {
            let t0 = std::time::Instant::now();
            render(&s, None, &opts(t)).unwrap();
            best[i] = best[i].min(t0.elapsed());
        }
    }
    eprintln!(
        "sphere 767x575 aa4 best of 15: t1 {:?}, t2 {:?}, ratio {:.2}",
        best[0],
        best[1],
        best[0].as_secs_f64() / best[1].as_secs_f64()
    );
    let view = view::View::new(&s.camera, 767, 575).unwrap();
    let t0 = std::time::Instant::now();
    let setup = setup::build(&s, &view, Region::full(767, 575), setup::BAND_ROWS, 1);
    eprintln!("setup {:?}", t0.elapsed());
    let mut sc = band::Scratch::default();
    let layer = vec![false];
    let t0 = std::time::Instant::now();
    let mut nf = 0;
    for b in 0..setup.bins.len() {
        let mut bf = band::BandFrags::default();
        let cx = band::Raster {
            setup: &setup,
            view: &view,
            layer_fig: &layer,
            n: 4,
            derivatives: true,
        };
        band::rasterise(
            &cx,
            b,
            setup.band_rect(b),
            &mut sc,
            &mut bf,
            &mut band::Growth::unbounded(),
        )
        .unwrap();
        nf += bf.frags.len();
    }
    eprintln!("rasterise {:?} ({nf} fragments)", t0.elapsed());
}

#[test]
fn every_source_file_opens_with_a_module_doc() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/src");
    let entries = std::fs::read_dir(dir).unwrap();
    for e in entries {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "rs") {
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(
                text.starts_with("//!"),
                "{} lacks a //! module doc",
                path.display()
            );
        }
    }
}

#[test]
fn aov_layers() {
    let mut fig = figure(
        square(Vec2::splat(-50.0), Vec2::splat(50.0), 0.0),
        Vec3::ONE,
    );
    fig.texture = Some(soltex_scene::TextureSpace {
        min: Vec3::ZERO,
        extent: Vec3::new(100.0, 100.0, 1.0),
        init_from_world: Affine3A::IDENTITY,
        table_size: None,
    });
    let scene = scene_with(vec![fig], 32, 24, 2);
    let all = vec![Aov::Depth, Aov::Normal, Aov::Position, Aov::TexCoord];
    let f = render(
        &scene,
        None,
        &RenderOptions {
            threads: 2,
            aovs: all,
            progress: None,
            stage_times: None,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    let names: Vec<_> = f
        .layers
        .iter()
        .map(|l| (l.name, l.channels.len(), l.data.len()))
        .collect();
    assert_eq!(
        names,
        vec![
            ("depth", 1, 32 * 24),
            ("normal", 3, 3 * 32 * 24),
            ("position", 3, 3 * 32 * 24),
            ("texcoord", 3, 3 * 32 * 24)
        ]
    );
    let k = (12 * 32 + 16) as usize;
    // Depth is the distance along the line of sight: the plane z = 0 is 300 away everywhere.
    assert!((f.layers[0].data[k] - 300.0).abs() < 1e-3);
    assert!((Vec3::from_slice(&f.layers[1].data[3 * k..]) + Vec3::Z).length() < 1e-6);
    let p = Vec3::from_slice(&f.layers[2].data[3 * k..]);
    assert!(p.z.abs() < 1e-3);
    let t = Vec3::from_slice(&f.layers[3].data[3 * k..]);
    assert!(
        (t - Vec3::new(p.x.abs() / 100.0, p.y.abs() / 100.0, 0.0)).length() < 1e-5,
        "{t} {p}"
    );
    // Background: infinite depth; a figure without a texture space: texcoord 0.
    let scene = scene_with(
        vec![figure(
            square(Vec2::splat(-5.0), Vec2::splat(5.0), 0.0),
            Vec3::ONE,
        )],
        32,
        24,
        1,
    );
    let f = render(
        &scene,
        None,
        &RenderOptions {
            threads: 1,
            aovs: vec![Aov::Depth, Aov::TexCoord],
            progress: None,
            stage_times: None,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    assert_eq!(f.layers[0].data[0], f32::INFINITY);
    assert!(f.layers[1].data.iter().all(|v| *v == 0.0));
}

#[test]
#[ignore = "timing printout; run with --release --nocapture"]
fn time_room() {
    let b = |lo: [f32; 3], hi: [f32; 3]| {
        figure(
            r#gen::cuboid(Vec3::from(lo), Vec3::from(hi)).unwrap(),
            Vec3::ONE,
        )
    };
    let figs = vec![
        b([-200.0, -10.0, -200.0], [200.0, 0.0, 200.0]),
        b([-200.0, 0.0, 200.0], [200.0, 250.0, 210.0]),
        b([-210.0, 0.0, -200.0], [-200.0, 250.0, 200.0]),
        b([-80.0, 60.0, 0.0], [80.0, 66.0, 100.0]),
    ];
    let mut s = scene_with(figs, 767, 575, 1);
    s.camera.eye = Vec3::new(60.0, 160.0, -250.0);
    s.camera.interest = Vec3::new(0.0, 80.0, 50.0);
    s.camera.projection = Projection::Perspective { fov_y_deg: 50.0 };
    for t in [1, 2] {
        let t0 = std::time::Instant::now();
        for _ in 0..5 {
            render(&s, None, &opts(t)).unwrap();
        }
        eprintln!("room threads {t}: {:?} per frame", t0.elapsed() / 5);
    }
}

#[test]
fn wild_inputs_never_panic() {
    let mut rnd = xorshift(0x9e37_79b9_7f4a_7c15u64);
    let pick_f = |r: u64| -> f32 {
        match r % 12 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => -1e30,
            3 => 1e30,
            4 => 0.0,
            5 => 1e-30,
            6 => -300.0,
            _ => ((r >> 8) % 2000) as f32 / 10.0 - 100.0,
        }
    };
    for case in 0..400 {
        let nv = 3 + (rnd() % 6) as usize;
        let mut m = Mesh::default();
        for _ in 0..nv {
            m.positions
                .push(Vec3::new(pick_f(rnd()), pick_f(rnd()), pick_f(rnd())));
            m.normals
                .push(Vec3::new(pick_f(rnd()), pick_f(rnd()), pick_f(rnd())));
        }
        for _ in 0..nv {
            let v = [
                (rnd() % (nv as u64 + 1)) as u32,
                (rnd() % nv as u64) as u32,
                (rnd() % nv as u64) as u32,
            ];
            m.tris.push(soltex_mesh::Tri {
                v,
                face: (rnd() % 3) as u32,
            });
        }
        m.face_count = 2;
        let mut fig = figure(m, Vec3::new(pick_f(rnd()).abs().min(1.0), 0.5, 0.5));
        if case % 3 == 0 {
            fig.transp = Some(soltex_scene::Transp {
                tmin: pick_f(rnd()),
                tmax: 0.5,
                m: pick_f(rnd()),
            });
        }
        let mut s = scene_with(
            vec![fig],
            1 + (rnd() % 24) as u32,
            1 + (rnd() % 20) as u32,
            1 + (rnd() % 8) as u32,
        );
        s.flags.transparency = case % 2 == 0;
        if case % 4 == 0 {
            s.camera.eye = Vec3::new(pick_f(rnd()), pick_f(rnd()), pick_f(rnd()));
            s.camera.up = Vec3::new(pick_f(rnd()), pick_f(rnd()), pick_f(rnd()));
        }
        if case % 5 == 0 {
            s.camera.projection = Projection::Parallel;
        }
        if case % 7 == 0 {
            s.camera.window = Some((
                Vec2::new(pick_f(rnd()), pick_f(rnd())),
                Vec2::new(pick_f(rnd()), pick_f(rnd())),
            ));
            s.camera.viewport =
                Some((Vec2::new(pick_f(rnd()), 0.0), Vec2::new(1.0, pick_f(rnd()))));
        }
        let _ = render(
            &s,
            None,
            &RenderOptions {
                threads: 1 + case % 3,
                aovs: vec![Aov::Depth, Aov::Normal],
                progress: None,
                stage_times: None,
                ..RenderOptions::default()
            },
        );
        let _ = pick(&s, 0, 0);
    }
}

/// `layers` transparent squares covering the whole picture, one behind the other.
fn layered_scene(w: u32, h: u32, layers: usize) -> Scene {
    let figs = (0..layers)
        .map(|i| {
            let mut f = figure(
                square(Vec2::splat(-200.0), Vec2::splat(200.0), i as f32),
                Vec3::splat(0.5),
            );
            f.transp = Some(soltex_scene::Transp {
                tmin: 0.5,
                tmax: 0.9,
                m: 1.0,
            });
            f
        })
        .collect();
    let mut scene = scene_with(figs, w, h, 1);
    scene.flags.transparency = true;
    scene
}

#[test]
fn fragment_lists_past_the_budget_fail_instead_of_growing() {
    let scene = layered_scene(64, 48, 200);
    let estimate = estimate_memory(&scene, None, None);
    // Enough for the estimate, far from 200 fragments per pixel.
    let tight = soltex_scene::Budget::new(estimate + (256 << 10));
    let e = render(
        &scene,
        None,
        &RenderOptions {
            threads: 2,
            budget: Some(&tight),
            ..RenderOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, RenderError::OutOfMemory(_)), "{e}");
    assert!(e.to_string().contains("fragment lists of rows 0–15"), "{e}");
    assert!(tight.peak() <= tight.limit());
    assert_eq!(tight.used(), 0, "everything is given back");

    // With room, the same scene renders, and its lists were charged beyond the estimate.
    let ample = soltex_scene::Budget::new(1 << 30);
    render(
        &scene,
        None,
        &RenderOptions {
            threads: 2,
            budget: Some(&ample),
            ..RenderOptions::default()
        },
    )
    .unwrap();
    assert!(
        ample.peak() > estimate + (1 << 20),
        "{} vs {estimate}",
        ample.peak()
    );
    assert_eq!(ample.used(), 0);
}

#[test]
fn the_estimate_is_charged_before_anything_is_allocated() {
    let scene = sphere_scene(4096, 4096, 8);
    let b = soltex_scene::Budget::new(64 << 20);
    let e = render(
        &scene,
        None,
        &RenderOptions {
            threads: 1,
            budget: Some(&b),
            ..RenderOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, RenderError::TooLarge { .. }), "{e}");
    assert!(
        e.to_string()
            .starts_with("rendering 4096×4096 at antialias 8 needs"),
        "{e}"
    );
    assert_eq!(b.peak(), 0);
}

#[test]
fn a_passed_deadline_stops_the_render() {
    let scene = sphere_scene(64, 48, 1);
    let b = soltex_scene::Budget::unlimited().with_timeout(Some(std::time::Duration::ZERO));
    let e = render(
        &scene,
        None,
        &RenderOptions {
            threads: 1,
            budget: Some(&b),
            ..RenderOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, RenderError::Timeout(_)), "{e}");
}

/// Renders `regions` one by one and pastes them into a NaN-filled frame.
fn assemble(scene: &Scene, regions: &[Region], aovs: &[Aov], band_rows: Option<u32>) -> Frame {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let mut whole = Frame::filled(w, h, Vec3::splat(f32::NAN));
    whole.layers = aovs.iter().map(|a| a.layer((w * h) as usize)).collect();
    for l in &mut whole.layers {
        l.data.fill(f32::NAN);
    }
    for &r in regions {
        let o = RenderOptions {
            threads: 2,
            aovs: aovs.to_vec(),
            region: Some(r),
            band_rows,
            ..RenderOptions::default()
        };
        let part = render(scene, None, &o).unwrap();
        assert!(whole.paste(&part), "{r}");
    }
    whole
}

fn bits(f: &Frame) -> Vec<u32> {
    let mut v: Vec<u32> = f.rgba.iter().flatten().map(|c| c.to_bits()).collect();
    for l in &f.layers {
        v.extend(l.data.iter().map(|c| c.to_bits()));
    }
    v
}

#[test]
fn regions_of_synthetic_scenes_are_bit_identical() {
    let aovs = [Aov::Depth, Aov::Normal, Aov::Position, Aov::TexCoord];
    let mut scenes = Vec::new();
    // Perspective sphere over a floor, a viewport not on pixel edges, antialias 3.
    let mut s = sphere_scene(61, 47, 3);
    s.camera.projection = Projection::Perspective { fov_y_deg: 40.0 };
    s.camera.viewport = Some((Vec2::new(0.13, 0.07), Vec2::new(0.91, 0.83)));
    scenes.push(s);
    // A floor through the near plane (clipped pieces in every band), antialias 2.
    let floor = figure(
        r#gen::grid(
            Vec3::new(-1000.0, -50.0, -2000.0),
            Vec3::new(2000.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 4000.0),
            3,
            5,
        )
        .unwrap(),
        Vec3::ONE,
    );
    scenes.push(scene_with(vec![floor], 53, 37, 2));
    // Parallel projection with exact shared edges and coplanar transparent squares.
    let (w, h) = (45, 31);
    let mut a = figure(square(Vec2::splat(-10.0), Vec2::splat(10.0), 0.0), Vec3::X);
    a.transp = Some(soltex_scene::Transp {
        tmin: 0.3,
        tmax: 0.8,
        m: 1.0,
    });
    let b = figure(
        square(Vec2::new(-3.0, -12.0), Vec2::new(17.0, 4.0), 0.0),
        Vec3::Y,
    );
    let c = figure(square(Vec2::splat(-30.0), Vec2::splat(30.0), 5.0), Vec3::Z);
    let mut s = scene_with(vec![a, b, c], w, h, 4);
    s.camera = pixel_camera(w, h);
    s.flags.transparency = true;
    scenes.push(s);
    for (i, s) in scenes.iter().enumerate() {
        let (w, h) = (s.settings.width, s.settings.height);
        let whole = render(
            s,
            None,
            &RenderOptions {
                threads: 1,
                aovs: aovs.to_vec(),
                ..RenderOptions::default()
            },
        )
        .unwrap();
        assert!(whole.rgba.iter().any(|p| p[3] > 0.0), "scene {i} is empty");
        for (cols, rows, band_rows) in [
            (3, 2, None),
            (5, 7, Some(1)),
            (1, 7, Some(2)),
            (w, 1, Some(7)),
        ] {
            let tiles = Region::tiles(w, h, cols, rows).unwrap();
            let f = assemble(s, &tiles, &aovs, band_rows);
            assert!(
                bits(&f) == bits(&whole),
                "scene {i}: {cols}×{rows} tiles differ"
            );
        }
    }
}

#[test]
fn a_region_renders_only_its_bands_and_says_so() {
    let scene = sphere_scene(40, 70, 1);
    let count = AtomicUsize::new(0);
    let cb = |_d: usize, total: usize| {
        // Rows 10..45 in bands of 16: 3 bands.
        assert_eq!(total, 3);
        count.fetch_add(1, Ordering::Relaxed);
    };
    let f = render(
        &scene,
        None,
        &RenderOptions {
            threads: 2,
            progress: Some(&cb),
            region: Some(Region::new(5, 10, 25, 45)),
            ..RenderOptions::default()
        },
    )
    .unwrap();
    assert_eq!(count.load(Ordering::Relaxed), 3);
    assert_eq!(
        (f.width, f.height, f.origin, f.full),
        (20, 35, (5, 10), (40, 70))
    );
    assert_eq!(f.rgba.len(), 20 * 35);
    // Band rows of 0 count as 1; a region outside the image is an error naming it.
    let o = RenderOptions {
        band_rows: Some(0),
        region: Some(Region::new(5, 10, 25, 45)),
        ..RenderOptions::default()
    };
    assert_eq!(render(&scene, None, &o).unwrap(), f);
    let o = RenderOptions {
        region: Some(Region::new(30, 60, 41, 70)),
        ..RenderOptions::default()
    };
    let e = render(&scene, None, &o).unwrap_err();
    assert_eq!(
        e.to_string(),
        "the region 30,60,41,70 is outside the 40×70 image (it needs X1 ≤ 40 and Y1 ≤ 70)"
    );
}

#[test]
fn a_small_region_of_a_huge_frame_needs_only_its_own_memory() {
    // 10⁶ × 10⁶ pixels: the whole frame is refused (tens of TiB), a 64×48 tile of it renders,
    // its estimate the same as that of the same tile of a small frame.
    let side = 1_000_000;
    let scene = sphere_scene(side, side, 2);
    assert!(matches!(
        render(&scene, None, &opts(1)),
        Err(RenderError::TooLarge { .. })
    ));
    let r = Region::new(side / 2 - 32, side / 2 - 24, side / 2 + 32, side / 2 + 24);
    assert_eq!(
        estimate_memory(&scene, None, Some(r)),
        estimate_memory(&sphere_scene(64, 48, 2), None, None)
    );
    let f = render(
        &scene,
        None,
        &RenderOptions {
            region: Some(r),
            ..opts(2)
        },
    )
    .unwrap();
    assert_eq!((f.width, f.height, f.origin), (64, 48, (r.x0, r.y0)));
    // The frame's centre is inside the sphere.
    assert!(f.rgba.iter().all(|p| p[3] == 1.0));
}
