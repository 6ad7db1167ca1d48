//! Frame-level criterion benchmarks of the scanline core (soltex-raster): a 128×64 sphere and
//! a room-like scene (walls, a table, a lathe vase), at the report's 767×575 and at
//! 1280×1024, antialiasing 1 and 4, 1 and 2 threads; and the orange with and without its
//! bump texture (a Rust `TextureFns` standing in for the compiled shader); the llvmpipe
//! anchor's orange, plain and textured, at antialiasing 1/2/4 and both sizes; a 4M-triangle
//! sphere at 1280×1024. Scenes are built directly as `Scene` values or through the script.
//! Results: `benches/README.md`, `benches/llvmpipe.md`.

use criterion::{Criterion, criterion_group};
use glam::{Vec2, Vec3};
use soltex_mesh::{Mesh, r#gen};
use soltex_raster::{RenderOptions, render};
use soltex_scene::{
    Figure, Light, ModCoulIo, Refl, Scene, Settings, TexFault, TextureFns, TextureSpace,
};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

fn figure(mesh: Mesh, color: Vec3, w: f32, n: f32) -> Figure {
    let faces = mesh.face_count as usize;
    Figure {
        name: String::new(),
        mesh,
        color,
        refl: vec![Refl { w, n }; faces],
        transp: None,
        texture: None,
    }
}

fn base(figures: Vec<Figure>, width: u32, height: u32, aa: u32) -> Scene {
    Scene {
        figures,
        lights: vec![Light {
            number: 1,
            color: Vec3::splat(0.7),
            direction: Vec3::new(160.0, -320.0, 90.0),
        }],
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

fn sphere(width: u32, height: u32, aa: u32) -> Scene {
    let s = figure(
        r#gen::sphere(60.0, 128, 64).unwrap(),
        Vec3::new(1.0, 0.55, 0.1),
        0.5,
        20.0,
    );
    base(vec![s], width, height, aa)
}

fn room(width: u32, height: u32, aa: u32) -> Scene {
    let b = |lo: [f32; 3], hi: [f32; 3], c: [f32; 3]| {
        figure(
            r#gen::cuboid(Vec3::from(lo), Vec3::from(hi)).unwrap(),
            Vec3::from(c),
            0.1,
            10.0,
        )
    };
    let mut figs = vec![
        b(
            [-200.0, -10.0, -200.0],
            [200.0, 0.0, 200.0],
            [0.6, 0.5, 0.4],
        ), // floor
        b([-200.0, 0.0, 200.0], [200.0, 250.0, 210.0], [0.8, 0.8, 0.7]), // back wall
        b(
            [-210.0, 0.0, -200.0],
            [-200.0, 250.0, 200.0],
            [0.7, 0.8, 0.8],
        ), // left wall
        b([-80.0, 60.0, 0.0], [80.0, 66.0, 100.0], [0.5, 0.3, 0.1]),     // table top
    ];
    for (x, z) in [(-75.0, 5.0), (70.0, 5.0), (-75.0, 90.0), (70.0, 90.0)] {
        figs.push(b([x, 0.0, z], [x + 5.0, 60.0, z + 5.0], [0.4, 0.25, 0.1]));
    }
    let profile = [
        (0.0, 0.0),
        (15.0, 0.0),
        (25.0, 20.0),
        (20.0, 50.0),
        (12.0, 70.0),
        (16.0, 90.0),
    ]
    .map(|(r, y)| Vec2::new(r, y));
    let mut vase = r#gen::lathe(&profile, 64).unwrap();
    vase.transform(&glam::Affine3A::from_translation(Vec3::new(
        0.0, 66.0, 50.0,
    )));
    figs.push(figure(vase, Vec3::new(0.2, 0.4, 0.9), 0.6, 30.0));
    let mut s = base(figs, width, height, aa);
    s.camera.eye = Vec3::new(60.0, 160.0, -250.0);
    s.camera.interest = Vec3::new(0.0, 80.0, 50.0);
    s.camera.projection = soltex_scene::Projection::Perspective { fov_y_deg: 50.0 };
    s
}

/// The report's orange bump (§V-1, photo 20), written in Rust.
struct OrangeBump;

fn orange_height(p: Vec3) -> f32 {
    let tau = std::f32::consts::TAU;
    let h = (p.x * 37.0 + p.y * 17.0 + p.z * 11.0).sin() * 0.5 + 0.5;
    (tau * (3.0 * p.x + 2.0 * (0.8 * h + 1.0 + (tau * 4.0 * p.y).cos()))).sin()
}

impl TextureFns for OrangeBump {
    fn has_bump(&self, _figure: usize) -> bool {
        true
    }
    fn has_modcoul(&self) -> bool {
        false
    }
    fn has_fog(&self) -> bool {
        false
    }
    fn bump(&self, _figure: usize, t: &[Vec3], out: &mut [f32]) -> Result<(), TexFault> {
        for (p, o) in t.iter().zip(out.iter_mut()) {
            *o = orange_height(*p);
        }
        Ok(())
    }
    fn bump_soa(
        &self,
        _figure: usize,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        out: &mut [f32],
    ) -> Result<(), TexFault> {
        for (i, o) in out.iter_mut().enumerate() {
            *o = orange_height(Vec3::new(x[i], y[i], z[i]));
        }
        Ok(())
    }
    fn modifcoul(&self, _figure: usize, _io: &mut [ModCoulIo]) -> Result<(), TexFault> {
        Ok(())
    }
    fn fog(&self, _eye: Vec3, _p: &[Vec3], _c: &mut [Vec3]) -> Result<(), TexFault> {
        Ok(())
    }
}

/// A scene and the evaluator of its texture functions, as a renderer is handed them.
type Staged = (Scene, Option<Arc<dyn TextureFns>>);

fn orange(textured: bool) -> Staged {
    let mut s = sphere(767, 575, 4);
    let r = 60.0 / 2.0;
    s.figures[0].texture = Some(TextureSpace {
        min: Vec3::ZERO,
        extent: Vec3::splat(r),
        init_from_world: glam::Affine3A::IDENTITY,
        table_size: None,
    });
    s.flags.texture = textured;
    (s, Some(Arc::new(OrangeBump)))
}

/// A scene as the CLI builds it: the script run, its texture functions compiled by shade.
fn scripted(name: &str, text: &str, width: u32, height: u32, aa: u32) -> Staged {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let opts = soltex_script::Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..soltex_script::Options::default()
    };
    let program =
        soltex_script::Program::load_source(name, text, &opts).expect("bench scene loads");
    let mut host = soltex_script::Collect::new(1);
    program.run(&opts, &mut host).expect("bench scene runs");
    let textures = host.programs[0].as_ref().map(|p| -> Arc<dyn TextureFns> {
        Arc::new(soltex_shade::compile(p).expect("textures compile"))
    });
    let mut scene = host.scenes.pop().expect("bench scene calls image");
    scene.settings.width = width;
    scene.settings.height = height;
    scene.settings.antialias = aa;
    (scene, textures)
}

/// The report's orange (photo 20's function and parameters) evaluated directly per fragment
/// (`init_text`, not the table of `init_text2`), through the compiled back end.
const ORANGE_DIRECT: &str = "
uses 'chapter5.stx';
function bump(x, y, z: real): real;
begin
  bump := stripes(x, y, z, 2, 40, 0.6, 1, 0.8);
end;
var f: fig; xmin, xmax, ymin, ymax, zmin, zmax: vector;
begin
  f := sphere(40, 64, 48);
  putcolor(f, 160, 0.5, 1);
  extrema(f, xmin, xmax, ymin, ymax, zmin, zmax);
  init_text(f, projx(xmin)/4, projx(xmax)/4, projy(ymin)/4, projy(ymax)/4, projz(zmin)/4, projz(zmax)/4);
  settexture(true);
  bckcolor(0, 0.75, 1);
  window(<<-45, -45>>, <<45, 45>>);
  viewport(<<0, 0>>, inqmaxviewport);
  perscam(<<0, 180, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.6, 0.6, 0.6>>, <<160, -320, 90>>);
  diffuse(<<0.5, 0.6, 0.6>>);
  draw f;
  image;
end.
";

fn frame(c: &mut Criterion) {
    let mut run = |name: String, (scene, textures): Staged, threads: usize| {
        let opts = RenderOptions {
            threads,
            ..RenderOptions::default()
        };
        c.bench_function(&name, |b| {
            b.iter(|| black_box(render(&scene, textures.as_deref(), &opts).unwrap()))
        });
    };
    for aa in [1, 4] {
        for t in [1, 2] {
            run(
                format!("sphere128x64/767x575/aa{aa}/t{t}"),
                (sphere(767, 575, aa), None),
                t,
            );
        }
    }
    for (w, h) in [(767, 575), (1280, 1024)] {
        for aa in [1, 4] {
            for t in [1, 2] {
                run(
                    format!("room/{w}x{h}/aa{aa}/t{t}"),
                    (room(w, h, aa), None),
                    t,
                );
            }
        }
    }
    for t in [1, 2] {
        run(format!("orange/767x575/aa4/plain/t{t}"), orange(false), t);
        run(format!("orange/767x575/aa4/bump/t{t}"), orange(true), t);
    }
    // Through the script and the compiled texture functions, as `soltex render` does.
    let textured = scripted("orange.stx", ORANGE_DIRECT, 767, 575, 4);
    let mut plain = textured.clone();
    plain.0.flags.texture = false;
    for t in [1, 2] {
        run(
            format!("orange-script/767x575/aa4/plain/t{t}"),
            plain.clone(),
            t,
        );
        run(
            format!("orange-script/767x575/aa4/compiled-bump/t{t}"),
            textured.clone(),
            t,
        );
    }
    // The llvmpipe anchor's frames (benches/llvmpipe.md): plain and textured (direct) orange
    // at antialiasing 1, 2 and 4 (1, 4, 16 samples), both sizes, 2 threads.
    for (w, h) in [(767, 575), (1280, 1024)] {
        for aa in [1, 2, 4] {
            let textured = scripted("orange.stx", ORANGE_DIRECT, w, h, aa);
            let mut plain = textured.clone();
            plain.0.flags.texture = false;
            run(format!("anchor-orange/{w}x{h}/aa{aa}/plain/t2"), plain, 2);
            run(
                format!("anchor-orange/{w}x{h}/aa{aa}/direct/t2"),
                textured,
                2,
            );
        }
    }
    // The 4M-triangle frame: a sphere of 2048 × 1024 quads at 1280×1024.
    let mut big = sphere(1280, 1024, 4);
    big.figures[0].mesh = r#gen::sphere(60.0, 2048, 1024).unwrap();
    big.figures[0].refl = vec![Refl { w: 0.5, n: 20.0 }; big.figures[0].mesh.face_count as usize];
    run("sphere4M/1280x1024/aa4/t2".to_string(), (big, None), 2);
    // The report's ORANGE program itself (photo 20): its BUMP tabulated by INIT_TEXT2 (64³,
    // built by the compiled code in every frame) and read by trilinear interpolation.
    let orange20 = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/photos/photo20.stx"
    ))
    .unwrap();
    let textured = scripted("photo20.stx", &orange20, 767, 575, 4);
    let mut plain = textured.clone();
    plain.0.flags.texture = false;
    for t in [1, 2] {
        run(
            format!("report-orange/767x575/aa4/plain/t{t}"),
            plain.clone(),
            t,
        );
        run(
            format!("report-orange/767x575/aa4/table-bump/t{t}"),
            textured.clone(),
            t,
        );
    }
    let room = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/photos/photo35.stx"
    ))
    .unwrap();
    for (w, h) in [(767, 575), (1280, 1024)] {
        for aa in [1, 4] {
            run(
                format!("report-room/{w}x{h}/aa{aa}/t2"),
                scripted("photo35.stx", &room, w, h, aa),
                2,
            );
        }
    }
}

/// Interleaved minimum-of-N frame times of the textured and plain oranges, printed before the
/// criterion runs: on a shared 2-vCPU machine the two-thread medians of separate criterion
/// groups can move 20 % between runs; alternating the two frames and keeping each one's best
/// time compares them under the same conditions.
fn ratios() {
    let orange20 = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/photos/photo20.stx"
    ))
    .unwrap();
    let pairs = [
        (
            "orange-script",
            scripted("orange.stx", ORANGE_DIRECT, 767, 575, 4),
        ),
        (
            "report-orange",
            scripted("photo20.stx", &orange20, 767, 575, 4),
        ),
    ];
    for (name, textured) in pairs {
        let mut plain = textured.clone();
        plain.0.flags.texture = false;
        for threads in [1, 2] {
            let opts = RenderOptions {
                threads,
                ..RenderOptions::default()
            };
            let time = |(s, tex): &Staged| {
                let t = std::time::Instant::now();
                black_box(render(s, tex.as_deref(), &opts).unwrap());
                t.elapsed().as_secs_f64() * 1e3
            };
            let (mut p, mut x) = (f64::MAX, f64::MAX);
            for _ in 0..25 {
                p = p.min(time(&plain));
                x = x.min(time(&textured));
            }
            println!(
                "min-of-25 {name}/767x575/aa4/t{threads}: plain {p:.1} ms, textured {x:.1} ms, textured/plain {:.3}",
                x / p
            );
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    targets = frame
}

fn main() {
    ratios();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
