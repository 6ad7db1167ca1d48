//! Texture-function benchmarks (issue 6): nanoseconds per evaluation of the orange bump and of
//! the photo-35 table wood (DEBUT_TEX's MODIFCOUL) by (a) plain scalar Rust, (b) hand-written
//! `wide::f32x8` Rust, (c) soltex-shade's compiled batched VM (baseline and AVX2 copies of the
//! batch loop), and (d) the script's reference interpreter. All four take the same input a
//! renderer hands over (a span of `Vec3` texture points, or of `ModCoulIo`) through the same
//! kind of call. Results are written by hand into `benches/README.md`.

use criterion::{Criterion, Throughput, criterion_group};
use glam::Vec3;
use soltex_scene::{ModCoulIo, TextureFns};
use soltex_shade::{CompiledTextures, IrFigure, IrProgram, Options, vm::Isa};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;
use texshade::PHOTO35;

/// The hand-written reference textures: test and benchmark support, not part of soltex-shade's
/// library (a `#[cfg(test)]` module there), included here beside the `ir` and `simd` modules
/// it is written against.
#[allow(dead_code)]
#[path = "../crates/shade/src/texshade.rs"]
mod texshade;
use soltex_shade::{ir, simd};

/// Points per call: one renderer span (the bump's five offsets of ~100 fragments).
const SPAN: usize = 512;

fn orange_points() -> Vec<Vec3> {
    let mut g = 0x2545F4914F6CDD1Du64;
    (0..SPAN)
        .map(|_| {
            let mut r = || {
                g ^= g << 13;
                g ^= g >> 7;
                g ^= g << 17;
                (g >> 40) as f32 / (1u64 << 24) as f32
            };
            Vec3::new(r(), r(), r())
        })
        .collect()
}

fn compiled(isa: Isa) -> (CompiledTextures, CompiledTextures) {
    let opts = Options {
        isa,
        ..Options::default()
    };
    let orange = IrProgram {
        figures: vec![IrFigure {
            name: "ORANGE".into(),
            bump: Some(0),
        }],
        bumps: vec![texshade::orange_ir()],
        modifcoul: None,
        fog: None,
    };
    let wood = IrProgram {
        figures: vec![IrFigure {
            name: "TABLE".into(),
            bump: None,
        }],
        bumps: vec![],
        modifcoul: Some(vec![texshade::wood_ir(&PHOTO35)]),
        fog: None,
    };
    let o = CompiledTextures::from_program(&orange, &opts).expect("orange compiles");
    let w = CompiledTextures::from_program(&wood, &opts).expect("wood compiles");
    (o, w)
}

/// The script's interpreter over a small scene with the same functions (benchmark (d)).
fn interpreted() -> Option<(Arc<dyn TextureFns>, Arc<dyn TextureFns>)> {
    let run = |src: &str| -> Option<Arc<dyn TextureFns>> {
        let opts = soltex_script::Options::default();
        let p = match soltex_script::Program::load_source("bench.stx", src, &opts) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("texfn bench: interpreter scene failed: {e}");
                return None;
            }
        };
        let mut host = soltex_script::Collect::new(1);
        if let Err(e) = p.run(&opts, &mut host) {
            eprintln!("texfn bench: interpreter scene failed: {e}");
            return None;
        }
        Some(Arc::new(host.interpreted(0, &opts.budget)?))
    };
    let orange = run("const PI = 3.1415926;
         function bump(x, y, z: real): real;
         begin bump := 0.8*sin(2*pi*(2*x + 4*(0.6*hasard(x,y,z,0) + 1 + cos(2*pi*y)))) end;
         var f: fig;
         begin f := sphere(1, 8, 4); init_text(f, -1, 1, -1, 1, -1, 1); settexture(true);
           draw f; image end.")?;
    let p = PHOTO35;
    let wood = run(&format!(
        "const PI = 3.1415926; N = {}; Omega = {}; PX = {}; PY = {}; FactT = {};
         procedure modifcoul(oldcoord, coord, normale: vector; function hauteur(x, y, z: real): real;
                             var nom: alfa; var couleur: reccoul; var tmin, tmax, m: real;
                             var trans: boolean);
         var i: integer; c, w, temp, tempy, tt, x, y, z: real;
         begin
           if nom = 'TABLE' then begin
             x := projx(oldcoord); y := projy(oldcoord); z := projz(oldcoord);
             if y > 0.99 then begin
               c := 1; temp := 0; tempy := 0; w := 2*pi*omega;
               for i := 1 to n do begin
                 temp := c*(sin(w*x + px*sin(2*pi*z)) + 1) + temp;
                 tempy := c*(sin(w*z + py*sin(2*pi*x)) + 1) + tempy;
                 w := 2*w; c := 0.707*c
               end;
               tt := 0.5 + factt*(temp*tempy);
               if tt > 1 then tt := 1;
               with couleur.coul do begin r := tt*r; g := tt*g; b := tt*b end
             end
           end
         end;
         var f: fig;
         begin f := cube(1); putnamefig(f, 'TABLE'); init_text(f, -1, 1, -1, 1, -1, 1);
           setmodcoul(true); draw f; image end.",
        p.n, p.omega, p.px, p.py, p.fact_t
    ))?;
    Some((orange, wood))
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

fn orange(c: &mut Criterion) {
    let pts = orange_points();
    let mut out = vec![0f32; SPAN];
    let mut g = c.benchmark_group("orange_bump");
    g.throughput(Throughput::Elements(SPAN as u64));
    g.bench_function("a_scalar_rust", |b| {
        b.iter(|| texshade::orange_scalar(black_box(&pts), &mut out))
    });
    g.bench_function("b_wide_rust", |b| {
        b.iter(|| texshade::orange_wide(black_box(&pts), &mut out))
    });
    g.bench_function("b_wide_rust_avx2", |b| {
        b.iter(|| texshade::orange_wide_avx2(black_box(&pts), &mut out))
    });
    for (name, isa) in [
        ("c_compiled_baseline", Isa::Baseline),
        ("c_compiled_avx2", Isa::Avx2),
    ] {
        let (tex, _) = compiled(isa);
        g.bench_function(name, |b| {
            b.iter(|| tex.bump(0, black_box(&pts), &mut out).expect("no fault"))
        });
    }
    if let Some((tex, _)) = interpreted() {
        g.bench_function("d_interpreter", |b| {
            b.iter(|| tex.bump(0, black_box(&pts), &mut out).expect("no fault"))
        });
    }
    g.finish();
}

fn wood(c: &mut Criterion) {
    let io: Vec<ModCoulIo> = texshade::table_top(23).into_iter().take(SPAN).collect();
    let mut work = io.clone();
    let mut g = c.benchmark_group("table_wood");
    g.throughput(Throughput::Elements(io.len() as u64));
    g.bench_function("a_scalar_rust", |b| {
        b.iter(|| {
            work.copy_from_slice(&io);
            texshade::wood_scalar(black_box(&mut work), &PHOTO35)
        })
    });
    g.bench_function("b_wide_rust", |b| {
        b.iter(|| {
            work.copy_from_slice(&io);
            texshade::wood_wide(black_box(&mut work), &PHOTO35)
        })
    });
    g.bench_function("b_wide_rust_avx2", |b| {
        b.iter(|| {
            work.copy_from_slice(&io);
            texshade::wood_wide_avx2(black_box(&mut work), &PHOTO35)
        })
    });
    for (name, isa) in [
        ("c_compiled_baseline", Isa::Baseline),
        ("c_compiled_avx2", Isa::Avx2),
    ] {
        let (_, tex) = compiled(isa);
        g.bench_function(name, |b| {
            b.iter(|| {
                work.copy_from_slice(&io);
                tex.modifcoul(0, black_box(&mut work)).expect("no fault")
            })
        });
    }
    if let Some((_, tex)) = interpreted() {
        g.bench_function("d_interpreter", |b| {
            b.iter(|| {
                work.copy_from_slice(&io);
                tex.modifcoul(0, black_box(&mut work)).expect("no fault")
            })
        });
    }
    g.finish();
}

/// Interleaved min-of-N timings of (b) and (c), printed before the criterion runs: on a shared
/// machine the minimum of many short runs is far steadier than a mean.
fn ratios() {
    let pts = orange_points();
    let mut out = vec![0f32; SPAN];
    let io: Vec<ModCoulIo> = texshade::table_top(23).into_iter().take(SPAN).collect();
    let mut work = io.clone();
    let time = |f: &mut dyn FnMut()| {
        let t = std::time::Instant::now();
        f();
        t.elapsed().as_nanos() as f64 / SPAN as f64
    };
    for isa in [Isa::Baseline, Isa::Avx2] {
        let (o, w) = compiled(isa);
        let mut best = [f64::MAX; 4];
        for _ in 0..400 {
            best[0] = best[0].min(time(&mut || match isa {
                Isa::Baseline => texshade::orange_wide(black_box(&pts), &mut out),
                Isa::Avx2 => texshade::orange_wide_avx2(black_box(&pts), &mut out),
            }));
            best[1] = best[1].min(time(&mut || {
                o.bump(0, black_box(&pts), &mut out).expect("no fault")
            }));
            work.copy_from_slice(&io);
            best[2] = best[2].min(time(&mut || match isa {
                Isa::Baseline => texshade::wood_wide(black_box(&mut work), &PHOTO35),
                Isa::Avx2 => texshade::wood_wide_avx2(black_box(&mut work), &PHOTO35),
            }));
            work.copy_from_slice(&io);
            best[3] = best[3].min(time(&mut || {
                w.modifcoul(0, black_box(&mut work)).expect("no fault")
            }));
        }
        // The call's own cost: the same span below the table top (the body is skipped).
        let below: Vec<ModCoulIo> = io
            .iter()
            .map(|f| ModCoulIo {
                old_coord: Vec3::new(f.old_coord.x, 0.5, f.old_coord.z),
                ..*f
            })
            .collect();
        let mut wb = below.clone();
        let mut overhead = f64::MAX;
        for _ in 0..400 {
            wb.copy_from_slice(&below);
            overhead = overhead.min(time(&mut || {
                w.modifcoul(0, black_box(&mut wb)).expect("no fault")
            }));
        }
        println!(
            "min-of-400 {isa:?}: wood c with the body skipped (call overhead) {overhead:.1} ns"
        );
        println!(
            "min-of-400 {isa:?}: orange b {:.1} ns, c {:.1} ns (c/b {:.2}); wood b {:.1} ns, c {:.1} ns (c/b {:.2})",
            best[0],
            best[1],
            best[1] / best[0],
            best[2],
            best[3],
            best[3] / best[2]
        );
    }
}

criterion_group! { name = benches; config = config(); targets = orange, wood }

fn main() {
    ratios();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
