//! Differential tests (texshade): every texture function of the project's scenes
//! (`scenes/**/*.stx`, which bring in `shaders-cpu/`) runs in the script's reference
//! interpreter and in the compiled batched code over grids of points, without the rasteriser;
//! they must agree within [`EPS`]. Also the lowering's own unit checks. Owns no production
//! code.

use crate::texshade::grid;
use crate::*;
use glam::Vec3;
use soltex_scene::{ModCoulIo, TextureFns};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Agreement required between interpreter (f64) and compiled code (f32), on
/// |a − b| / max(1, |b|). The texture functions of the report take sines of arguments up to a
/// few hundred radians, where f32 rounding of the argument alone reaches ~1e-5.
const EPS: f64 = 2e-4;
/// Fraction of grid points allowed to differ by more than EPS: Hasard jumps across its cell
/// faces, and f32 rounding of a coordinate can put a point just across one (simd::hasard).
const OUTLIERS: f64 = 0.01;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn script_opts() -> soltex_script::Options {
    soltex_script::Options {
        shaders_dir: Some(root().join("shaders-cpu")),
        ..Default::default()
    }
}

fn run_source(src: &str) -> Vec<(Arc<dyn TextureFns>, Vec<String>)> {
    let opts = script_opts();
    let p = soltex_script::Program::load_source("test.stx", src, &opts)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut g = soltex_script::Collect::new(usize::MAX);
    p.run(&opts, &mut g).unwrap_or_else(|e| panic!("{e}"));
    textures_of(g.scenes)
}

/// The texture functions of the scenes that have any, with their figures' names.
fn textures_of(scenes: Vec<soltex_scene::Scene>) -> Vec<(Arc<dyn TextureFns>, Vec<String>)> {
    scenes
        .into_iter()
        .filter_map(|s| {
            let names = s.figures.iter().map(|f| f.name.clone()).collect();
            s.textures.map(|t| (t, names))
        })
        .collect()
}

/// Compares one comparison list; returns (worst error, outlier fraction).
fn stats(pairs: &[(f64, f64)]) -> (f64, f64) {
    let mut worst: f64 = 0.0;
    let mut bad = 0usize;
    for &(a, b) in pairs {
        let e = (a - b).abs() / b.abs().max(1.0);
        let e = if e.is_nan() { f64::INFINITY } else { e };
        if e > EPS {
            bad += 1;
        } else {
            worst = worst.max(e);
        }
    }
    (worst, bad as f64 / pairs.len().max(1) as f64)
}

/// Adds `label`'s worst error and outlier share to `report`; `Err` when more than
/// `OUTLIERS` of the (compiled, interpreted) pairs differ by more than `EPS`.
fn judge(report: &mut String, label: &str, pairs: &[(f64, f64)]) -> Result<(), String> {
    let (w, o) = stats(pairs);
    *report += &format!("{label}: worst {w:.1e}, outliers {:.2}%\n", o * 100.0);
    if o > OUTLIERS {
        return Err(format!(
            "{label}: {:.2}% of values differ by more than {EPS:e}",
            o * 100.0
        ));
    }
    Ok(())
}

/// Runs every texture function of `tex` both ways over grids; `Err` describes a disagreement.
fn differential(
    what: &str,
    interp: &dyn TextureFns,
    comp: &dyn TextureFns,
    nfig: usize,
) -> Result<String, String> {
    let mut report = String::new();
    let pts = grid(12, Vec3::ZERO, Vec3::ONE);
    for f in 0..nfig {
        if interp.has_bump(f) != comp.has_bump(f) {
            return Err(format!("{what}: figure {f}: has_bump differs"));
        }
        if interp.has_bump(f) {
            let mut a = vec![0.0; pts.len()];
            let mut b = vec![0.0; pts.len()];
            let ra = interp.bump(f, &pts, &mut a);
            let rb = comp.bump(f, &pts, &mut b);
            match (ra, rb) {
                (Ok(()), Ok(())) => {}
                (Err(_), Err(_)) => {
                    report += &format!("{what}: fig {f} bump: both fault\n");
                    continue;
                }
                (x, y) => {
                    return Err(format!(
                        "{what}: fig {f} bump: interpreter {x:?}, compiled {y:?}"
                    ));
                }
            }
            let pairs: Vec<(f64, f64)> = b
                .iter()
                .zip(&a)
                .map(|(x, y)| (f64::from(*x), f64::from(*y)))
                .collect();
            judge(&mut report, &format!("{what}: fig {f} bump"), &pairs)?;
        }
        if interp.has_modcoul() {
            let io: Vec<ModCoulIo> = pts
                .iter()
                .enumerate()
                .map(|(i, t)| ModCoulIo {
                    old_coord: *t,
                    coord: (*t - Vec3::splat(0.5)) * 80.0,
                    normal: Vec3::new(0.3, 0.8, -0.5),
                    color: Vec3::new(0.7, 0.4, 0.2),
                    w: 0.5,
                    n: 20.0,
                    tmin: 0.1,
                    tmax: 0.9,
                    m: 1.0,
                    trans: i % 3 == 0,
                })
                .collect();
            let mut a = io.clone();
            let mut b = io.clone();
            match (interp.modifcoul(f, &mut a), comp.modifcoul(f, &mut b)) {
                (Ok(()), Ok(())) => {}
                (Err(_), Err(_)) => continue,
                (x, y) => {
                    return Err(format!(
                        "{what}: fig {f} modifcoul: interpreter {x:?}, compiled {y:?}"
                    ));
                }
            }
            let mut pairs = Vec::new();
            for (x, y) in b.iter().zip(&a) {
                for k in 0..3 {
                    pairs.push((f64::from(x.color[k]), f64::from(y.color[k])));
                }
                for (p, q) in [
                    (x.w, y.w),
                    (x.n, y.n),
                    (x.tmin, y.tmin),
                    (x.tmax, y.tmax),
                    (x.m, y.m),
                ] {
                    pairs.push((f64::from(p), f64::from(q)));
                }
                if x.trans != y.trans {
                    pairs.push((1.0, 0.0));
                }
            }
            judge(&mut report, &format!("{what}: fig {f} modifcoul"), &pairs)?;
        }
    }
    if interp.has_fog() {
        let world: Vec<Vec3> = pts
            .iter()
            .map(|t| (*t - Vec3::new(0.5, 0.0, 0.5)) * 60.0)
            .collect();
        let eye = Vec3::new(0.0, 120.0, -250.0);
        let c0: Vec<Vec3> = (0..world.len())
            .map(|i| Vec3::new(0.2, 0.5, (i % 7) as f32 / 7.0))
            .collect();
        let (mut a, mut b) = (c0.clone(), c0.clone());
        match (
            interp.fog(eye, &world, &mut a),
            comp.fog(eye, &world, &mut b),
        ) {
            (Ok(()), Ok(())) => {
                let pairs: Vec<(f64, f64)> = b
                    .iter()
                    .zip(&a)
                    .flat_map(|(x, y)| (0..3).map(move |k| (f64::from(x[k]), f64::from(y[k]))))
                    .collect();
                judge(&mut report, &format!("{what}: fog"), &pairs)?;
            }
            (Err(_), Err(_)) => {}
            (x, y) => return Err(format!("{what}: fog: interpreter {x:?}, compiled {y:?}")),
        }
    }
    Ok(report)
}

fn scene_files() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for d in ["scenes/report", "scenes/photos", "scenes"] {
        if let Ok(rd) = std::fs::read_dir(root().join(d)) {
            for e in rd.flatten() {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "stx") {
                    v.push(p);
                }
            }
        }
    }
    v.sort();
    v
}

#[test]
fn every_project_scene_compiles_and_agrees_with_the_interpreter() {
    let opts = script_opts();
    let mut report = String::new();
    let mut failures = Vec::new();
    let mut not_compiled = Vec::new();
    let mut checked = 0;
    for path in scene_files() {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let p = match soltex_script::Program::load(&path, &opts) {
            Ok(p) => p,
            Err(e) => {
                report += &format!("{name}: does not load: {e}\n");
                continue;
            }
        };
        let mut g = soltex_script::Collect::new(usize::MAX);
        if let Err(e) = p.run(&opts, &mut g) {
            report += &format!("{name}: does not run: {e}\n");
            continue;
        }
        for (k, (tex, figs)) in textures_of(g.scenes).iter().enumerate() {
            if !(0..figs.len()).any(|f| tex.has_bump(f)) && !tex.has_modcoul() && !tex.has_fog() {
                continue;
            }
            match compile(&**tex) {
                Err(e) => not_compiled.push(format!("{name} image {}: {e}", k + 1)),
                Ok(c) => {
                    checked += 1;
                    match differential(&format!("{name}#{}", k + 1), &**tex, &c, figs.len()) {
                        Ok(r) => report += &r,
                        Err(e) => failures.push(e),
                    }
                }
            }
        }
    }
    eprintln!("{report}");
    eprintln!("not compiled: {not_compiled:#?}");
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(not_compiled.is_empty(), "{not_compiled:#?}");
    assert!(checked > 0, "no texture functions found under scenes/");
}

const ORANGE: &str = "const PI = 3.1415926;
    function bump(x, y, z: real): real;
    begin bump := 0.8*sin(2*pi*(2*x + 4*(0.6*hasard(x,y,z,0) + 1 + cos(2*pi*y)))) end;
    var f: fig;
    begin f := sphere(1, 8, 4); init_text(f, -1, 1, -1, 1, -1, 1); settexture(true);
      draw f; image end.";

#[test]
fn orange_and_table_wood_agree_with_the_interpreter() {
    let t = run_source(ORANGE);
    let (tex, figs) = &t[0];
    let c = compile(&**tex).unwrap();
    let r = differential("orange", &**tex, &c, figs.len()).unwrap();
    assert!(r.contains("outliers 0.00%"), "{r}");
    // Against the f64 Rust reference as well (the interpreter is f64 too).
    let pts = grid(16, Vec3::ZERO, Vec3::ONE);
    let mut out = vec![0.0; pts.len()];
    c.bump(0, &pts, &mut out).unwrap();
    for (p, o) in pts.iter().zip(&out) {
        let want = texshade::orange_f64(p.x.into(), p.y.into(), p.z.into());
        assert!((f64::from(*o) - want).abs() < 2e-5);
    }
    // DEBUT_TEX itself, with a TABLE, a VASE and MURS.
    let src = "uses 'debut_tex.stx';
      var t, v, m: fig;
      begin Debut_PIE;
        t := cube(1); putnamefig(t, 'TABLE'); init_text(t, -1, 1, -1, 1, -1, 1);
        v := sphere(1, 8, 4); putnamefig(v, 'VASE'); init_text(v, -1, 1, -1, 1, -1, 1);
        m := cube(2); putnamefig(m, 'MURS'); init_text(m, -1, 1, -1, 1, -1, 1);
        settexture(true); setmodcoul(true); setfog(true);
        draw t, v, m; image end.";
    let t = run_source(src);
    let (tex, figs) = &t[0];
    let c = compile(&**tex).unwrap();
    let r = differential("debut_tex", &**tex, &c, figs.len()).unwrap();
    eprintln!("{r}");
    // The table's MODIFCOUL: one straight function with 8 sines; the vase's: nothing.
    let table = figs.iter().position(|n| n.trim() == "TABLE").unwrap();
    let vase = figs.iter().position(|n| n.trim() == "VASE").unwrap();
    let sines = |k: &Kernel| {
        k.code()
            .insts
            .iter()
            .filter(|i| {
                matches!(
                    i,
                    vm::Inst::Un {
                        op: ir::UnOp::Sin,
                        ..
                    }
                )
            })
            .count()
    };
    let tk = c.modifcoul_kernel(table).unwrap();
    assert_eq!(sines(tk), 8, "{:#?}", tk.code().insts);
    let vk = c.modifcoul_kernel(vase).unwrap();
    assert_eq!(sines(vk), 0);
    assert!(
        !vk.code()
            .insts
            .iter()
            .any(|i| matches!(i, vm::Inst::SkipIfNone { .. }))
    );
    // The vase's BUMP is straight code: no branch survives the name dispatch.
    let vb = c.bump_kernel(vase).unwrap();
    assert!(
        !vb.code()
            .insts
            .iter()
            .any(|i| matches!(i, vm::Inst::SkipIfNone { .. }))
    );
    assert_eq!(sines(vb), 1);
}

#[test]
fn compiled_faults_are_located_like_the_interpreter() {
    let src = "function bump(x, y, z: real): real;
      var i: integer;
      begin
        bump := 1 / (x - 0.5);
        while y > 0.9 do i := i + 1
      end;
      var f: fig;
      begin f := sphere(1, 8, 4); init_text(f, -1, 1, -1, 1, -1, 1); settexture(true);
        draw f; image end.";
    let t = run_source(src);
    let (tex, _) = &t[0];
    let c = compile(&**tex).unwrap();
    let pts = [Vec3::new(0.2, 0.1, 0.0), Vec3::new(0.5, 0.1, 0.0)];
    let mut a = [0.0; 2];
    let ei = tex.bump(0, &pts, &mut a).unwrap_err();
    let ec = c.bump(0, &pts, &mut a).unwrap_err();
    assert!(ec.0.contains("division by zero"), "{}", ec.0);
    // Same file, line and column, and the same source line shown.
    let head = |s: &str| {
        s.lines()
            .find(|l| l.contains("test.stx:"))
            .map(str::trim)
            .map(String::from)
    };
    assert_eq!(
        head(&ei.0),
        head(&ec.0),
        "interpreter:\n{}\ncompiled:\n{}",
        ei.0,
        ec.0
    );
    let pts = [Vec3::new(0.2, 0.95, 0.0)];
    let ei = tex.bump(0, &pts, &mut a[..1]).unwrap_err();
    let ec = c.bump(0, &pts, &mut a[..1]).unwrap_err();
    assert!(ec.0.contains("loop limit"), "{}", ec.0);
    assert_eq!(
        head(&ei.0),
        head(&ec.0),
        "interpreter:\n{}\ncompiled:\n{}",
        ei.0,
        ec.0
    );
}

#[test]
fn unsupported_constructs_are_compile_errors() {
    let src = "function f(x: real): real; begin if x > 0.5 then f := f(x / 2) else f := x end;
      function bump(x, y, z: real): real; begin bump := f(x) end;
      var g: fig;
      begin g := sphere(1, 8, 4); init_text(g, -1, 1, -1, 1, -1, 1); settexture(true);
        draw g; image end.";
    let t = run_source(src);
    let e = compile(&*t[0].0).unwrap_err();
    assert!(e.0.contains("recursive"), "{e}");
    struct NotScript;
    impl TextureFns for NotScript {
        fn has_bump(&self, _: usize) -> bool {
            false
        }
        fn has_modcoul(&self) -> bool {
            false
        }
        fn has_fog(&self) -> bool {
            false
        }
        fn bump(&self, _: usize, _: &[Vec3], _: &mut [f32]) -> Result<(), soltex_scene::TexFault> {
            Ok(())
        }
        fn modifcoul(&self, _: usize, _: &mut [ModCoulIo]) -> Result<(), soltex_scene::TexFault> {
            Ok(())
        }
        fn fog(&self, _: Vec3, _: &[Vec3], _: &mut [Vec3]) -> Result<(), soltex_scene::TexFault> {
            Ok(())
        }
        fn as_any(&self) -> &dyn std::any::Any {
            self
        }
    }
    assert!(compile(&NotScript).is_err());
}
