//! Tests of the texture stages (bump, table method, `MODIFCOUL`, transparency compositing,
//! fog) through a mock `TextureFns` written in Rust.

use super::tests::{figure, pixel_camera, scene_with, sphere_scene, square};
use super::*;
use glam::{Affine3A, Vec2, Vec3};
use soltex_mesh::r#gen;
use soltex_scene::{Footprint, ModCoulIo, TexFault, TextureFns, TextureSpace, Transp};
use soltex_syntax::{Diagnostic, Span};
use std::sync::Arc;

/// A scene and the texture functions it is rendered with (the renderer takes them apart).
#[derive(Clone, Default)]
struct Textured {
    scene: Scene,
    textures: Option<Arc<dyn TextureFns>>,
}

impl std::ops::Deref for Textured {
    type Target = Scene;
    fn deref(&self) -> &Scene {
        &self.scene
    }
}

impl std::ops::DerefMut for Textured {
    fn deref_mut(&mut self) -> &mut Scene {
        &mut self.scene
    }
}

impl From<Scene> for Textured {
    fn from(scene: Scene) -> Textured {
        Textured {
            scene,
            textures: None,
        }
    }
}

fn render(t: &Textured, o: &RenderOptions) -> Result<Frame, RenderError> {
    crate::render(&t.scene, t.textures.as_deref(), o)
}

fn fault(message: &str) -> TexFault {
    TexFault::new(Diagnostic::error(message, Span::default()))
}

type BumpFn = dyn Fn(Vec3) -> f32 + Send + Sync;
type ModFn = dyn Fn(&mut ModCoulIo) + Send + Sync;
type FogFn = dyn Fn(Vec3, Vec3, &mut Vec3) + Send + Sync;

#[derive(Default)]
struct Mock {
    bump: Option<Box<BumpFn>>,
    modcoul: Option<Box<ModFn>>,
    fog: Option<Box<FogFn>>,
    fail: bool,
    bump_calls: AtomicUsize,
    bump_points: AtomicUsize,
    fog_eye: Mutex<Option<Vec3>>,
}

impl TextureFns for Mock {
    fn has_bump(&self, _figure: usize) -> bool {
        self.bump.is_some()
    }
    fn has_modcoul(&self) -> bool {
        self.modcoul.is_some()
    }
    fn has_fog(&self) -> bool {
        self.fog.is_some()
    }
    fn bump(&self, _figure: usize, t: &[Vec3], out: &mut [f32]) -> Result<(), TexFault> {
        if self.fail {
            return Err(fault("scene.stx:3:7: error: division by zero"));
        }
        self.bump_calls.fetch_add(1, Ordering::Relaxed);
        self.bump_points.fetch_add(t.len(), Ordering::Relaxed);
        let f = self.bump.as_ref().ok_or_else(|| fault("no bump"))?;
        for (o, p) in out.iter_mut().zip(t) {
            *o = f(*p);
        }
        Ok(())
    }
    fn modifcoul(&self, _figure: usize, io: &mut [ModCoulIo]) -> Result<(), TexFault> {
        let f = self.modcoul.as_ref().ok_or_else(|| fault("no modcoul"))?;
        io.iter_mut().for_each(f);
        Ok(())
    }
    fn fog(&self, eye: Vec3, points: &[Vec3], colors: &mut [Vec3]) -> Result<(), TexFault> {
        if let Ok(mut e) = self.fog_eye.lock() {
            *e = Some(eye);
        }
        let f = self.fog.as_ref().ok_or_else(|| fault("no fog"))?;
        for (p, c) in points.iter().zip(colors.iter_mut()) {
            f(*p, eye, c);
        }
        Ok(())
    }
}

fn space(min: Vec3, extent: Vec3) -> TextureSpace {
    TextureSpace {
        min,
        extent,
        init_from_world: Affine3A::IDENTITY,
        table_size: None,
    }
}

fn opts(threads: usize, aovs: Vec<Aov>) -> RenderOptions<'static> {
    RenderOptions {
        threads,
        aovs,
        progress: None,
        stage_times: None,
        ..RenderOptions::default()
    }
}

fn normal_at(f: &Frame, x: u32, y: u32) -> Vec3 {
    let l = f.layers.iter().find(|l| l.name == "normal").unwrap();
    let k = 3 * (y * f.width + x) as usize;
    Vec3::from_slice(&l.data[k..k + 3])
}

fn rgb(f: &Frame, x: u32, y: u32) -> Vec3 {
    let p = f.rgba[(y * f.width + x) as usize];
    Vec3::new(p[0], p[1], p[2])
}

/// A flat 80×80 grid at z = 0 over x, y ∈ [10, 90], seen by a one-unit-per-pixel parallel
/// camera centred on it; texture box min 0, extent (100, 100, 1).
fn flat_bump_scene(mock: Mock, table: Option<u32>) -> Textured {
    let mut fig = figure(square(Vec2::splat(10.0), Vec2::splat(90.0), 0.0), Vec3::ONE);
    let mut ts = space(Vec3::ZERO, Vec3::new(100.0, 100.0, 1.0));
    ts.table_size = table;
    fig.texture = Some(ts);
    let mut s: Textured = scene_with(vec![fig], 40, 40, 2).into();
    s.camera = pixel_camera(40, 40);
    s.camera.eye = Vec3::new(50.0, 50.0, -100.0);
    s.camera.interest = Vec3::new(50.0, 50.0, 0.0);
    s.flags.texture = true;
    s.textures = Some(Arc::new(mock));
    s
}

#[test]
fn linear_bump_tilts_the_normal_exactly() {
    for table in [None, Some(8)] {
        for footprint in [Footprint::Pixel, Footprint::Figure] {
            let a = 10.0;
            let mock = Mock {
                bump: Some(Box::new(move |t: Vec3| a * t.x)),
                ..Mock::default()
            };
            let mut s = flat_bump_scene(mock, table);
            s.settings.footprint = footprint;
            let f = render(&s, &opts(2, vec![Aov::Normal])).unwrap();
            // F(world) = a·x/100, so ∇F = (a/100, 0, 0); k = K_RELIEF·100.
            let k = texspace::K_RELIEF * 100.0;
            let want = (Vec3::new(0.0, 0.0, -1.0) - k * Vec3::new(a / 100.0, 0.0, 0.0)).normalize();
            for (x, y) in [(20, 20), (5, 30), (33, 8)] {
                let n = normal_at(&f, x, y);
                assert!(
                    (n - want).length() < 1e-4,
                    "{table:?} {footprint:?} ({x},{y}) {n} vs {want}"
                );
            }
            let angle = normal_at(&f, 20, 20).angle_between(-Vec3::Z);
            assert!((angle - (k * a / 100.0).atan()).abs() < 1e-4);
        }
    }
}

#[test]
fn relief_follows_a_figure_scaled_after_init_text() {
    // The grid as if it had been half as big at init_text and scaled ×2 since: initial
    // coordinates = world / 2, box extent 50. t and the world gradient are those of the
    // unscaled test, and so must be the tilt.
    let a = 10.0;
    let mock = Mock {
        bump: Some(Box::new(move |t: Vec3| a * t.x)),
        ..Mock::default()
    };
    let mut s = flat_bump_scene(mock, None);
    let ts = s.figures[0].texture.as_mut().unwrap();
    ts.init_from_world = Affine3A::from_scale(Vec3::splat(0.5));
    ts.extent = Vec3::new(50.0, 50.0, 0.5);
    let f = render(&s, &opts(1, vec![Aov::Normal])).unwrap();
    let k = texspace::K_RELIEF * 100.0;
    let want = (Vec3::new(0.0, 0.0, -1.0) - k * Vec3::new(a / 100.0, 0.0, 0.0)).normalize();
    assert!(
        (normal_at(&f, 20, 20) - want).length() < 1e-4,
        "{}",
        normal_at(&f, 20, 20)
    );
}

#[test]
fn bump_is_off_without_settexture() {
    let mock = Mock {
        bump: Some(Box::new(|t: Vec3| 10.0 * t.x)),
        ..Mock::default()
    };
    let mut s = flat_bump_scene(mock, None);
    s.flags.texture = false;
    let f = render(&s, &opts(1, vec![Aov::Normal])).unwrap();
    assert!((normal_at(&f, 20, 20) + Vec3::Z).length() < 1e-6);
}

#[test]
fn bump_is_batched_per_figure_per_band_in_blocks() {
    let mock = Arc::new(Mock {
        bump: Some(Box::new(|t: Vec3| (9.0 * t.x).sin())),
        ..Mock::default()
    });
    let mut s = flat_bump_scene(Mock::default(), None);
    s.textures = Some(mock.clone());
    render(&s, &opts(1, vec![])).unwrap();
    let calls = mock.bump_calls.load(Ordering::Relaxed);
    let points = mock.bump_points.load(Ordering::Relaxed);
    // 40 rows = 3 bands of at most 16 × 40 fragments, one figure: at most
    // ⌈640 / BLOCK⌉ calls per band, 4 points per covered pixel in chunks of 8 fragments.
    let per_band = (16 * 40usize).div_ceil(crate::bump::BLOCK);
    assert!(calls <= 3 * per_band && calls > 0, "{calls} calls");
    assert_eq!(points % 32, 0);
    assert!(points >= 4 * 40 * 40, "{points}");
}

#[test]
fn steep_reliefs_never_nan() {
    let steep: Vec<Box<BumpFn>> = vec![
        Box::new(|t: Vec3| 1e30 * (1000.0 * t.x).sin()),
        Box::new(|t: Vec3| if t.x > 0.5 { 3e38 } else { -3e38 }),
        Box::new(|t: Vec3| 1e6 * (t.x * 40.0).floor()),
    ];
    for b in steep {
        let mut s: Textured = sphere_scene(60, 40, 2).into();
        s.figures[0].texture = Some(space(Vec3::ZERO, Vec3::splat(60.0)));
        s.flags.texture = true;
        s.textures = Some(Arc::new(Mock {
            bump: Some(b),
            ..Mock::default()
        }));
        let f = render(&s, &opts(2, vec![Aov::Normal])).unwrap();
        assert!(f.rgba.iter().all(|p| p.iter().all(|v| v.is_finite())));
        assert!(f.layers[0].data.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn bump_nan_and_faults_are_errors() {
    let mut s = flat_bump_scene(
        Mock {
            bump: Some(Box::new(|_| f32::NAN)),
            ..Mock::default()
        },
        None,
    );
    let e = render(&s, &opts(2, vec![])).unwrap_err();
    assert!(matches!(e, RenderError::NaN(_)), "{e}");
    s.textures = Some(Arc::new(Mock {
        bump: Some(Box::new(|_| 0.0)),
        fail: true,
        ..Mock::default()
    }));
    let e = render(&s, &opts(2, vec![])).unwrap_err();
    assert_eq!(
        e,
        RenderError::Texture(fault("scene.stx:3:7: error: division by zero"))
    );
    // The same fault in the table build.
    s.figures[0].texture.as_mut().unwrap().table_size = Some(16);
    assert!(matches!(
        render(&s, &opts(2, vec![])),
        Err(RenderError::Texture(_))
    ));
    // A NaN colour from MODIFCOUL reaching a pixel.
    let mut s = flat_bump_scene(Mock::default(), None);
    s.flags.modcoul = true;
    s.textures = Some(Arc::new(Mock {
        modcoul: Some(Box::new(|io| io.color = Vec3::NAN)),
        ..Mock::default()
    }));
    assert!(matches!(
        render(&s, &opts(1, vec![])),
        Err(RenderError::NaN(_))
    ));
}

#[test]
fn table_method_is_close_to_direct() {
    let f = |t: Vec3| {
        (std::f32::consts::TAU * (2.0 * t.x + 0.5 * (std::f32::consts::TAU * t.y).cos())).sin()
            * 0.8
            + 0.2 * (5.0 * t.z).cos()
    };
    let run = |table: Option<u32>| {
        let mut s: Textured = sphere_scene(120, 90, 2).into();
        let mut ts = space(Vec3::ZERO, Vec3::splat(60.0));
        ts.table_size = table;
        s.figures[0].texture = Some(ts);
        s.flags.texture = true;
        s.textures = Some(Arc::new(Mock {
            bump: Some(Box::new(f)),
            ..Mock::default()
        }));
        render(&s, &opts(2, vec![])).unwrap()
    };
    let (direct, table) = (run(None), run(Some(64)));
    let plain = {
        let mut s: Textured = sphere_scene(120, 90, 2).into();
        s.flags.texture = false;
        render(&s, &opts(2, vec![])).unwrap()
    };
    let mean = |a: &Frame, b: &Frame| {
        a.rgba
            .iter()
            .zip(&b.rgba)
            .map(|(p, q)| (0..3).map(|i| (p[i] - q[i]).abs()).sum::<f32>())
            .sum::<f32>()
            / (3 * a.rgba.len()) as f32
    };
    let d = mean(&direct, &table);
    let relief = mean(&direct, &plain);
    assert!(
        relief > 0.005,
        "the bump should change the image ({relief})"
    );
    assert!(
        d < 0.1 * relief && d < 0.003,
        "table vs direct mean difference {d} (relief {relief})"
    );
}

#[test]
fn figure_footprint_of_a_flat_grid() {
    let s = flat_bump_scene(
        Mock {
            bump: Some(Box::new(|t: Vec3| t.x)),
            ..Mock::default()
        },
        None,
    );
    let view = view::View::new(&s.camera, 40, 40).unwrap();
    let mut s2 = s.clone();
    s2.settings.footprint = Footprint::Figure;
    let prep = tables::prepare(&s2, s2.textures.as_deref(), &view, 1).unwrap();
    let (dx, dy) = prep.footprint_of(0).unwrap();
    // One world unit per pixel: DX = (1, 0, 0), DY = (0, 1, 0) in magnitude.
    assert!((dx - Vec3::X).length() < 1e-4, "{dx}");
    assert!((dy - Vec3::Y).length() < 1e-4, "{dy}");
}

/// Two full-screen parallel layers at z = 0 (front) and z = 10 facing a parallel eye, unlit
/// (ambient 1): each fragment's colour is its figure colour and |Nz| = 1.
fn layers_scene(front: Transp, back: Transp, aa: u32) -> Textured {
    let mut a = figure(
        square(Vec2::splat(-100.0), Vec2::splat(100.0), 0.0),
        Vec3::new(1.0, 0.0, 0.0),
    );
    a.transp = Some(front);
    a.name = "FRONT".into();
    let mut b = figure(
        square(Vec2::splat(-100.0), Vec2::splat(100.0), 10.0),
        Vec3::new(0.0, 1.0, 0.0),
    );
    b.transp = Some(back);
    let mut s = scene_with(vec![a, b], 16, 16, aa);
    s.camera = pixel_camera(16, 16);
    s.lights.clear();
    s.ambient = Vec3::ONE;
    s.background = Vec3::new(0.0, 0.0, 1.0);
    s.flags.transparency = true;
    s.into()
}

#[test]
fn two_transparent_layers_composite_exactly() {
    // |Nz| = 1 so T = tmin + (tmax − tmin)·(1 − 0^m) = tmax for m > 0, tmin for m = 0.
    let front = Transp {
        tmin: 0.1,
        tmax: 0.6,
        m: 2.0,
    };
    let back = Transp {
        tmin: 0.3,
        tmax: 0.8,
        m: 0.0,
    };
    let s = layers_scene(front, back, 2);
    let f = render(&s, &opts(2, vec![])).unwrap();
    let (ta, tb) = (0.6f32, 0.3f32);
    let (ca, cb, bg) = (Vec3::X, Vec3::Y, Vec3::Z);
    let want = ta * (tb * bg + (1.0 - tb) * cb) + (1.0 - ta) * ca;
    for (x, y) in [(0, 0), (8, 8), (15, 3)] {
        assert!(
            (rgb(&f, x, y) - want).length() < 1e-6,
            "{} vs {want}",
            rgb(&f, x, y)
        );
        assert_eq!(f.rgba[(y * 16 + x) as usize][3], 1.0);
    }
    // Draw order does not matter.
    let mut r = s.clone();
    r.figures.reverse();
    assert_eq!(render(&r, &opts(1, vec![])).unwrap().rgba, f.rgba);
    // Transparency off: the front layer is opaque.
    let mut o = s.clone();
    o.flags.transparency = false;
    assert!((rgb(&render(&o, &opts(1, vec![])).unwrap(), 5, 5) - ca).length() < 1e-6);
}

#[test]
fn kay_greenberg_transmittance_depends_on_the_normal() {
    // A perspective view of a sphere: T = tmin + (tmax − tmin)(1 − (1 − |Nz|)^m) is largest
    // where the surface faces the eye and falls to tmin at the silhouette.
    let frag = |nz: f32| band::Frag {
        p: Vec3::new(0.0, 0.0, 0.0),
        ns: Vec3::new((1.0 - nz * nz).sqrt(), 0.0, -nz),
        tmin: 0.2,
        tmax: 0.9,
        m: 3.0,
        trans: true,
        ..band::Frag::default()
    };
    let view = view::View::new(&soltex_scene::Camera::default(), 10, 10).unwrap();
    for nz in [0.0f32, 0.3, 0.7, 1.0] {
        let want = 0.2 + 0.7 * (1.0 - (1.0 - nz).powf(3.0));
        assert!((passes::transmittance(&frag(nz), &view) - want).abs() < 1e-5);
    }
}

#[test]
fn aa_edge_with_a_transparent_layer() {
    let t = 0.4f32;
    let n = 4u32;
    // Transparent full-screen layer in front of an opaque square whose edge cuts column 0 at
    // 0.5 (2 of 4 sample columns).
    let mut s = layers_scene(
        Transp {
            tmin: t,
            tmax: t,
            m: 1.0,
        },
        Transp {
            tmin: 0.0,
            tmax: 0.0,
            m: 1.0,
        },
        n,
    );
    s.figures[1].transp = None;
    s.figures[1].mesh = square(
        Vec2::new(-100.0, -100.0),
        Vec2::new(-8.0 + 0.5, 100.0),
        10.0,
    );
    let f = render(&s, &opts(2, vec![])).unwrap();
    let (ca, cb, bg) = (Vec3::X, Vec3::Y, Vec3::Z);
    let cov = 0.5;
    let want = t * (cov * cb + (1.0 - cov) * bg) + (1.0 - t) * ca;
    assert!(
        (rgb(&f, 0, 5) - want).length() < 1e-6,
        "{} vs {want}",
        rgb(&f, 0, 5)
    );
    // The other way round: a transparent layer with the edge, over an opaque full screen.
    let mut s = layers_scene(
        Transp {
            tmin: t,
            tmax: t,
            m: 1.0,
        },
        Transp {
            tmin: 0.0,
            tmax: 0.0,
            m: 1.0,
        },
        n,
    );
    s.figures[1].transp = None;
    s.figures[0].mesh = square(Vec2::new(-100.0, -100.0), Vec2::new(-8.0 + 0.5, 100.0), 0.0);
    let f = render(&s, &opts(1, vec![])).unwrap();
    let want = cov * (t * cb + (1.0 - t) * ca) + (1.0 - cov) * cb;
    assert!(
        (rgb(&f, 0, 5) - want).length() < 1e-6,
        "{} vs {want}",
        rgb(&f, 0, 5)
    );
    assert_eq!(f.rgba[5 * 16][3], 1.0);
}

#[test]
fn modifcoul_changes_colour_and_transparency_per_fragment() {
    // A die-like case: MODIFCOUL makes the left half (t.x < 0.5) transparent and green, the
    // right half opaque and keeps its colour. Behind: an opaque blue-ish wall.
    let mut s = layers_scene(
        Transp {
            tmin: 0.5,
            tmax: 0.5,
            m: 1.0,
        },
        Transp {
            tmin: 0.0,
            tmax: 0.0,
            m: 1.0,
        },
        1,
    );
    s.figures[0].transp = None; // transparency comes from MODIFCOUL alone
    // View x ∈ [0, 16]: t.x = x/16, so the left half of the image has t.x < 0.5.
    s.camera.eye = Vec3::new(8.0, 0.0, -100.0);
    s.camera.interest = Vec3::new(8.0, 0.0, 0.0);
    s.figures[0].texture = Some(space(Vec3::ZERO, Vec3::new(16.0, 16.0, 1.0)));
    s.figures[1].transp = None;
    s.figures[1].color = Vec3::new(0.0, 0.0, 0.5);
    s.flags.modcoul = true;
    let seen_normal = Arc::new(Mutex::new(Vec3::ZERO));
    let sn = seen_normal.clone();
    s.textures = Some(Arc::new(Mock {
        modcoul: Some(Box::new(move |io: &mut ModCoulIo| {
            if io.coord.z < 5.0 {
                if let Ok(mut g) = sn.lock() {
                    *g = io.normal;
                }
                // The front figure: old_coord is t in [0, 1]; left half see-through.
                if io.old_coord.x < 0.5 {
                    io.color = Vec3::new(0.0, 1.0, 0.0);
                    io.trans = true;
                    io.tmin = 0.25;
                    io.tmax = 0.25;
                    io.m = 1.0;
                }
            } else {
                // The back figure has no texture space: old_coord = its object coordinates.
                assert!((io.old_coord - io.coord).length() < 1e-4);
            }
        })),
        ..Mock::default()
    }));
    let f = render(&s, &opts(2, vec![])).unwrap();
    let left = rgb(&f, 3, 8);
    let want = 0.25 * Vec3::new(0.0, 0.0, 0.5) + 0.75 * Vec3::Y;
    assert!((left - want).length() < 1e-6, "{left} vs {want}");
    assert!((rgb(&f, 12, 8) - Vec3::X).length() < 1e-6);
    assert!((*seen_normal.lock().unwrap() + Vec3::Z).length() < 1e-6);
}

#[test]
fn fog_applies_to_figures_only() {
    let mut s: Textured = sphere_scene(60, 40, 2).into();
    s.figures.truncate(1);
    s.flags.fog = true;
    s.textures = Some(Arc::new(Mock {
        // The report's ground fog: below y = 0, blend toward white by how far below.
        fog: Some(Box::new(|p: Vec3, _eye: Vec3, c: &mut Vec3| {
            if p.y < 0.0 {
                let k = (-p.y / 60.0).clamp(0.0, 1.0);
                *c = *c * (1.0 - k) + Vec3::ONE * k;
            }
        })),
        ..Mock::default()
    }));
    let fogged = render(&s, &opts(2, vec![Aov::Position])).unwrap();
    let mut clear = s.clone();
    clear.flags.fog = false;
    let plain = render(&clear, &opts(2, vec![])).unwrap();
    let pos = &fogged.layers[0].data;
    let (mut changed, mut bg_same) = (0, true);
    for (i, (p, q)) in fogged.rgba.iter().zip(&plain.rgba).enumerate() {
        if p[3] == 0.0 {
            bg_same &= p == q && p[..3] == [0.5, 0.5, 1.0];
        } else if p[3] == 1.0 && pos[3 * i + 1] < -10.0 {
            changed += (p[0] > q[0] || p[1] > q[1]) as usize;
        } else if p[3] == 1.0 && pos[3 * i + 1] > 10.0 {
            assert_eq!(p, q);
        }
    }
    assert!(bg_same);
    assert!(changed > 20, "{changed}");
    let eye = fogged_eye(&s);
    assert_eq!(eye, Some(s.camera.eye));
}

fn fogged_eye(s: &Textured) -> Option<Vec3> {
    let mock = Arc::new(Mock {
        fog: Some(Box::new(|_, _, _| {})),
        ..Mock::default()
    });
    let mut s = s.clone();
    s.textures = Some(mock.clone());
    render(&s, &opts(1, vec![])).ok()?;
    *mock.fog_eye.lock().ok()?
}

#[test]
fn textured_render_is_deterministic_across_threads() {
    let mut s: Textured = sphere_scene(80, 50, 3).into();
    s.figures[0].texture = Some(space(Vec3::ZERO, Vec3::splat(30.0)));
    s.figures[0].transp = Some(Transp {
        tmin: 0.2,
        tmax: 0.7,
        m: 2.0,
    });
    s.flags = soltex_scene::TextureFlags {
        texture: true,
        modcoul: true,
        transparency: true,
        fog: true,
    };
    s.textures = Some(Arc::new(Mock {
        bump: Some(Box::new(|t: Vec3| (20.0 * t.x).sin() * (13.0 * t.y).cos())),
        modcoul: Some(Box::new(|io: &mut ModCoulIo| {
            io.color *= 0.5 + io.old_coord.y
        })),
        fog: Some(Box::new(|p: Vec3, _e, c: &mut Vec3| {
            *c *= 1.0 - (p.y / 500.0).abs()
        })),
        ..Mock::default()
    }));
    let a = render(&s, &opts(1, vec![Aov::Depth, Aov::TexCoord])).unwrap();
    for t in [2, 3] {
        assert!(
            a == render(&s, &opts(t, vec![Aov::Depth, Aov::TexCoord])).unwrap(),
            "threads {t}"
        );
    }
    let _ = r#gen::cube(1.0);
}

#[test]
#[ignore = "writes /tmp/raster-bump-*.ppm for looking at"]
fn dump_bump_images() {
    use std::f32::consts::TAU;
    let photo = |a: f32, b: f32, d: f32, fact: f32| {
        move |t: Vec3| fact * (TAU * (a * t.x + b / 10.0 * (1.0 + (TAU * d * t.y).cos()))).sin()
    };
    let cases: Vec<(&str, f32, Box<BumpFn>)> = vec![
        ("photo3", 1.0, Box::new(photo(1.0, 20.0, 1.0, 1.0))),
        ("photo4", 5.0, Box::new(photo(1.0, 20.0, 1.0, 1.0))),
        ("photo5", 4.0, Box::new(photo(1.0, 10.0, 2.0, 1.5))),
        ("photo6", 2.0, Box::new(photo(1.0, 50.0, 1.0, 0.5))),
    ];
    for (name, rep, b) in cases {
        let mut s: Textured = sphere_scene(320, 240, 3).into();
        s.figures.truncate(1);
        s.figures[0].mesh = r#gen::sphere(60.0, 64, 32).unwrap();
        s.camera.eye = Vec3::new(0.0, 120.0, -300.0);
        s.camera.projection = soltex_scene::Projection::Perspective { fov_y_deg: 30.0 };
        s.lights[0].direction = Vec3::new(160.0, -320.0, 90.0);
        s.figures[0].texture = Some(space(Vec3::splat(-60.0 / rep), Vec3::splat(120.0 / rep)));
        s.flags.texture = true;
        s.textures = Some(Arc::new(Mock {
            bump: Some(b),
            ..Mock::default()
        }));
        let f = render(&s, &opts(0, vec![])).unwrap();
        super::tests::dump_ppm(&f, &format!("/tmp/raster-bump-{name}.ppm"));
    }
}
