//! Differential tests (texshade): every texture function of the project's scenes
//! (`scenes/**/*.stx`, which bring in `shaders-cpu/`) runs in the script's reference
//! interpreter and in the compiled batched code over grids of points, without the rasteriser;
//! they must agree within [`EPS`]. Also the lowering's own unit checks. Owns no production
//! code.

use crate::texshade::grid;
use crate::*;
use glam::Vec3;
use soltex_scene::Budget;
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

fn run_source(src: &str) -> Vec<(InterpretedTextures, Vec<String>)> {
    let opts = script_opts();
    let p = soltex_script::Program::load_source("test.stx", src, &opts)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut g = soltex_script::Collect::new(usize::MAX);
    p.run(&opts, &mut g).unwrap_or_else(|e| panic!("{e}"));
    textures_of(g)
}

/// The texture functions (interpreted) of the images that have any, with their figures' names.
fn textures_of(g: soltex_script::Collect) -> Vec<(InterpretedTextures, Vec<String>)> {
    g.scenes
        .into_iter()
        .zip(g.programs)
        .filter_map(|(s, p)| {
            let names = s.figures.iter().map(|f| f.name.clone()).collect();
            p.map(|p| {
                (
                    InterpretedTextures::new(p, Arc::new(Budget::unlimited())),
                    names,
                )
            })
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
        for (k, (tex, figs)) in textures_of(g).iter().enumerate() {
            if !(0..figs.len()).any(|f| tex.has_bump(f)) && !tex.has_modcoul() && !tex.has_fog() {
                continue;
            }
            match compile(tex.program()) {
                Err(e) => not_compiled.push(format!("{name} image {}: {e}", k + 1)),
                Ok(c) => {
                    checked += 1;
                    match differential(&format!("{name}#{}", k + 1), tex, &c, figs.len()) {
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
    let c = compile(tex.program()).unwrap();
    let r = differential("orange", tex, &c, figs.len()).unwrap();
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
    let c = compile(tex.program()).unwrap();
    let r = differential("debut_tex", tex, &c, figs.len()).unwrap();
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
    let c = compile(tex.program()).unwrap();
    let pts = [Vec3::new(0.2, 0.1, 0.0), Vec3::new(0.5, 0.1, 0.0)];
    let mut a = [0.0; 2];
    let ei = tex.bump(0, &pts, &mut a).unwrap_err();
    let ec = c.bump(0, &pts, &mut a).unwrap_err();
    assert!(ec.message().contains("division by zero"), "{}", ec);
    // Same file, line and column (hence the same source line shown).
    assert_eq!(
        head(&ei),
        head(&ec),
        "interpreter:\n{}\ncompiled:\n{}",
        ei,
        ec
    );
    let pts = [Vec3::new(0.2, 0.95, 0.0)];
    let ei = tex.bump(0, &pts, &mut a[..1]).unwrap_err();
    let ec = c.bump(0, &pts, &mut a[..1]).unwrap_err();
    assert!(ec.message().contains("loop limit"), "{}", ec);
    assert_eq!(
        head(&ei),
        head(&ec),
        "interpreter:\n{}\ncompiled:\n{}",
        ei,
        ec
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
    let e = compile(t[0].0.program()).unwrap_err();
    assert!(e.0.contains("recursive"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Faults: every kind the interpreter raises inside a texture function, both ways.

/// A scene with one figure whose BUMP is `bump`, after `decls`.
fn bump_scene(decls: &str, bump: &str) -> String {
    format!(
        "{decls}
function bump(x, y, z: real): real;
var i, j: integer; t: real;
begin
  {bump}
end;
var f: fig;
begin f := sphere(1, 8, 4); init_text(f, -1, 1, -1, 1, -1, 1); settexture(true);
  draw f; image end."
    )
}

/// Where a fault is located: its file and first byte (what `file:line:col` shows).
fn head(f: &soltex_scene::TexFault) -> Option<(soltex_syntax::FileId, u32)> {
    f.diagnostic().primary_span().map(|s| (s.file, s.start))
}

/// For each point: the interpreter and the compiled code (with the interpreter as its
/// reference, as the renderer runs it) give the same result or the same rendered fault; the
/// compiled code alone (no reference) faults exactly where the interpreter does, at the same
/// `file:line:col` when `same_loc`. Returns how many points faulted.
fn fault_parity(label: &str, src: &str, points: &[Vec3], same_loc: bool) -> usize {
    let t = run_source(src);
    let tex = t[0].0.clone();
    let alone = compile(tex.program()).unwrap_or_else(|e| panic!("{label}: {e}"));
    let shared = compile_with_reference(&tex).unwrap();
    let mut faults = 0;
    for p in points {
        let (mut a, mut b, mut c) = ([0.0f32], [0.0f32], [0.0f32]);
        let ri = tex.bump(0, &[*p], &mut a);
        let rs = shared.bump(0, &[*p], &mut b);
        let rc = alone.bump(0, &[*p], &mut c);
        match (&ri, &rs) {
            (Ok(()), Ok(())) => {
                let e = (f64::from(a[0]) - f64::from(b[0])).abs() / f64::from(a[0]).abs().max(1.0);
                assert!(e < 1e-4, "{label} at {p}: {} vs {}", a[0], b[0]);
            }
            (Err(x), Err(y)) => assert_eq!(x, y, "{label} at {p}"),
            _ => panic!("{label} at {p}: interpreter {ri:?}, compiled {rs:?}"),
        }
        if let Err(ei) = &ri {
            faults += 1;
            let ec = rc.as_ref().expect_err(&format!(
                "{label} at {p}: the compiled code alone missed\n{}",
                ei
            ));
            if same_loc {
                assert_eq!(head(ei), head(ec), "{label} at {p}:\n{}\n{}", ei, ec);
            }
        }
        // One span of every point: the first fault, as the interpreter reports it.
        let (mut a, mut b) = (vec![0.0; points.len()], vec![0.0; points.len()]);
        let (ri, rs) = (tex.bump(0, points, &mut a), shared.bump(0, points, &mut b));
        assert_eq!(ri, rs.map(|_| ()), "{label}: the whole span");
    }
    faults
}

fn pt(x: f32) -> Vec3 {
    Vec3::new(x, 0.3, 0.7)
}

#[test]
fn every_fault_kind_is_raised_alike() {
    let ok_and_bad = |xs: &[f32]| xs.iter().map(|x| pt(*x)).collect::<Vec<_>>();
    // (label, declarations, body, points, expected faults, same location alone)
    type Case<'a> = (&'a str, &'a str, &'a str, &'a [f32], usize, bool);
    let cases: &[Case] = &[
        // 50⁷ fits an i64 (the compiled lanes do not hold it: the interpreter answers);
        // 900⁷ does not.
        (
            "integer overflow",
            "",
            "i := trunc(x * 1000); j := i * i * i * i * i * i * i; bump := j / 1e30",
            &[0.001, 0.05, 0.9],
            1,
            false,
        ),
        (
            "trunc out of range",
            "",
            "i := trunc(exp(x * 50)); bump := i / 1e20",
            &[0.1, 0.5, 0.9],
            1,
            false,
        ),
        (
            "round out of range",
            "",
            "bump := round(x * 1e19) / 1e19",
            &[0.2, 0.95],
            1,
            false,
        ),
        (
            "clamp lo > hi",
            "",
            "bump := clamp(y, x, 0.5)",
            &[0.2, 0.7],
            1,
            true,
        ),
        (
            "integer clamp lo > hi",
            "",
            "i := clamp(3, trunc(x * 10), 5); bump := i",
            &[0.2, 0.7],
            1,
            true,
        ),
        (
            "real division by zero",
            "",
            "bump := 1 / (x - 0.5)",
            &[0.2, 0.5],
            1,
            true,
        ),
        (
            "mod by zero",
            "",
            "i := 7 mod trunc(x * 4); bump := i",
            &[0.6, 0.1],
            1,
            true,
        ),
        (
            "div by zero",
            "",
            "i := 7 div trunc(x * 4); bump := i",
            &[0.6, 0.1],
            1,
            true,
        ),
        (
            "sqrt of a negative number",
            "",
            "bump := sqrt(x - 0.5) * 2",
            &[0.7, 0.2],
            1,
            false,
        ),
        (
            "ln of zero",
            "",
            "if x > 0.3 then bump := ln(x - 0.5) else bump := 1",
            &[0.2, 0.7, 0.5],
            1,
            false,
        ),
        (
            "pow of a negative base",
            "",
            "bump := pow(x - 0.5, 0.5)",
            &[0.7, 0.2],
            1,
            false,
        ),
        (
            "infinite result",
            "",
            "bump := exp(x * 1000)",
            &[0.01, 0.9],
            1,
            false,
        ),
        (
            "infinity in a value never used",
            "",
            "t := exp(x * 1000); bump := 1",
            &[0.01, 0.9],
            1,
            false,
        ),
        (
            "infinity hidden by a comparison",
            "",
            "if exp(x * 1000) > 2 then bump := 1 else bump := 0",
            &[0.0001, 0.01, 0.9],
            1,
            false,
        ),
        (
            "normalize of a zero vector",
            "",
            "bump := projx(normalize(vec(x - 0.5, 0, 0)))",
            &[0.7, 0.5],
            1,
            false,
        ),
        (
            "array index out of range",
            "var a: array[1..4] of real;",
            "bump := a[trunc(x * 10)]",
            &[0.15, 0.35, 0.9],
            1,
            true,
        ),
        (
            "loop limit",
            "",
            "while y > 0.2 do i := i + 1; bump := i",
            &[0.1],
            0,
            false,
        ),
        (
            "fault inside a called function",
            "function inv(a: real): real; begin inv := 1 / a end;",
            "bump := inv(x - 0.5)",
            &[0.2, 0.5],
            1,
            false,
        ),
    ];
    let mut report = String::new();
    for (label, decls, body, xs, want, same_loc) in cases {
        let n = fault_parity(label, &bump_scene(decls, body), &ok_and_bad(xs), *same_loc);
        report += &format!("{label}: {n} of {} points fault\n", xs.len());
        if *label != "loop limit" {
            assert_eq!(n, *want, "{label}");
        }
    }
    // The loop: every point with y > 0.2 loops for ever.
    let n = fault_parity(
        "loop limit",
        &bump_scene("", "while y > 0.2 do i := i + 1; bump := i"),
        &[Vec3::new(0.5, 0.1, 0.0), Vec3::new(0.5, 0.9, 0.0)],
        true,
    );
    assert_eq!(n, 1);
    eprintln!("{report}");
}

#[test]
fn calls_count_in_the_budget_like_the_interpreter() {
    // 6 000 iterations and as many calls: within the loop budget alone, past it once calls
    // count. Whatever the interpreter decides, the compiled code (with its reference) agrees,
    // and the compiled code alone counts the calls (it faults).
    let src = bump_scene(
        "function one(a: real): real; begin one := a end;",
        "t := 0; for i := 1 to trunc(6000 + x) do t := t + one(x); bump := t / 6000",
    );
    let t = run_source(&src);
    let tex = t[0].0.clone();
    let shared = compile_with_reference(&tex).unwrap();
    let alone = compile(tex.program()).unwrap();
    let p = [pt(0.5)];
    let (mut a, mut b, mut c) = ([0.0f32], [0.0f32], [0.0f32]);
    let ri = tex.bump(0, &p, &mut a);
    let rs = shared.bump(0, &p, &mut b);
    assert_eq!(ri.is_err(), rs.is_err(), "{ri:?} {rs:?}");
    if let (Err(x), Err(y)) = (&ri, &rs) {
        assert_eq!(x, y);
    }
    let ec = alone.bump(0, &p, &mut c).unwrap_err();
    assert!(ec.message().contains("loop limit"), "{}", ec);
}

#[test]
fn recursive_bump_stays_interpreted() {
    let src = "function bump(x, y, z: real): real;
      begin if x > 0.1 then bump := bump(x / 2, y, z) + 1 else bump := x end;
      var f: fig;
      begin f := sphere(1, 8, 4); init_text(f, -1, 1, -1, 1, -1, 1); settexture(true);
        draw f; image end.";
    let t = run_source(src);
    let e = compile_with_reference(&t[0].0).unwrap_err();
    assert!(e.0.contains("recursive"), "{e}");
}

#[test]
fn faults_in_modifcoul_and_fog_are_raised_alike() {
    let src = "procedure modifcoul(oldcoord, coord, normale: vector; function hauteur(x, y, z: real): real;
        nom: string; var coul: reccoul; var tmin, tmax, m: real; var trans: boolean);
      begin coul.w := clamp(coul.w, projx(oldcoord), 0.6) end;
      procedure fog(point, oeil: vector; var cc: color);
      begin cc.r := sqrt(projx(point) - 0.4) end;
      var f: fig;
      begin f := sphere(1, 8, 4); init_text(f, -1, 1, -1, 1, -1, 1); setmodcoul(true); setfog(true);
        draw f; image end.";
    let t = run_source(src);
    let tex = t[0].0.clone();
    let shared = compile_with_reference(&tex).unwrap();
    let alone = compile(tex.program()).unwrap();
    for x in [0.5f32, 0.7, 0.3] {
        let io = ModCoulIo {
            old_coord: Vec3::new(x, 0.0, 0.0),
            w: 0.5,
            ..Default::default()
        };
        let (mut a, mut b, mut c) = ([io], [io], [io]);
        let ri = tex.modifcoul(0, &mut a);
        assert_eq!(ri, shared.modifcoul(0, &mut b), "modifcoul at {x}");
        assert_eq!(
            ri.is_err(),
            alone.modifcoul(0, &mut c).is_err(),
            "modifcoul at {x}"
        );
        assert_eq!(ri.is_err(), x > 0.6);
        let pts = [Vec3::new(x, 0.0, 0.0)];
        let (mut a, mut b, mut c) = ([Vec3::ONE], [Vec3::ONE], [Vec3::ONE]);
        let ri = tex.fog(Vec3::ZERO, &pts, &mut a);
        assert_eq!(ri, shared.fog(Vec3::ZERO, &pts, &mut b), "fog at {x}");
        assert_eq!(
            ri.is_err(),
            alone.fog(Vec3::ZERO, &pts, &mut c).is_err(),
            "fog at {x}"
        );
        assert_eq!(ri.is_err(), x < 0.4);
    }
}

#[test]
fn working_set_counts_register_files_per_thread() {
    let t = run_source(ORANGE);
    let c = compile(t[0].0.program()).unwrap();
    let k = c.bump_kernel(0).unwrap();
    let file = k.code().file_len() as u64 * 32;
    let one = c.working_set_bytes(1);
    let four = c.working_set_bytes(4);
    assert!(one > file, "{one} {file}");
    assert_eq!(four - one, 3 * file);
    // A frozen global array read at a run-time index is a table, shared.
    let src = bump_scene(
        "var a: array[1..1000] of real;",
        "bump := a[trunc(x * 999) + 1]",
    );
    let t = run_source(&src);
    let c = compile(t[0].0.program()).unwrap();
    assert!(c.working_set_bytes(1) > 4000);
}

/// Prints, per project scene, how many instructions of each compiled kernel are fault checks
/// (the hot-path cost of raising the interpreter's faults): `cargo test -p soltex-shade
/// check_counts -- --ignored --nocapture`.
#[test]
#[ignore]
fn check_counts() {
    let opts = script_opts();
    let (mut all, mut checks) = (0usize, 0usize);
    for path in scene_files() {
        let Ok(p) = soltex_script::Program::load(&path, &opts) else {
            continue;
        };
        let mut g = soltex_script::Collect::new(usize::MAX);
        if p.run(&opts, &mut g).is_err() {
            continue;
        }
        for (tex, _) in textures_of(g) {
            let Ok(c) = compile(tex.program()) else {
                continue;
            };
            for k in c.kernels() {
                let ins = &k.code().insts;
                let n = |p: &dyn Fn(&vm::Inst) -> bool| ins.iter().filter(|i| p(i)).count();
                let fin = n(&|i| matches!(i, vm::Inst::CheckFinite { .. }));
                let int = n(&|i| matches!(i, vm::Inst::CheckIntRange { .. }));
                let le = n(&|i| matches!(i, vm::Inst::CheckLe { .. }));
                let tick = n(&|i| matches!(i, vm::Inst::Tick { .. }));
                let outs = k.code().outputs_written.iter().filter(|w| **w).count();
                eprintln!(
                    "{} {}: {} insts, finite {fin} (outputs {outs}), int {int}, clamp {le}, tick {tick}",
                    path.file_name().unwrap_or_default().to_string_lossy(),
                    k.code().name,
                    ins.len()
                );
                all += ins.len();
                checks += fin + int + le + tick;
                if ins.len() > 600 {
                    // What the checks follow, for the big kernels.
                    let mut h: std::collections::BTreeMap<String, usize> = Default::default();
                    for w in ins.windows(2) {
                        if let vm::Inst::CheckFinite { .. } = w[1] {
                            let op = format!("{:?}", w[0]);
                            let op = op.split([',', '{']).take(2).collect::<String>();
                            *h.entry(op).or_default() += 1;
                        }
                    }
                    eprintln!("  checks after: {h:?}");
                }
            }
        }
    }
    eprintln!("all kernels: {all} instructions, {checks} checks");
}

#[test]
fn loop_budget_edges_are_never_missed() {
    // Around the limit, for each kind of loop: where the interpreter passes the budget the
    // compiled code alone does too (it may count a little more, never less), and with its
    // reference it gives the interpreter's answer.
    for n in [9_998, 9_999, 10_000, 10_001] {
        for (kind, body) in [
            (
                "while",
                format!("i := 0; while i < trunc({n} + x) do i := i + 1; bump := i"),
            ),
            (
                "repeat",
                format!("i := 0; repeat i := i + 1 until i >= trunc({n} + x); bump := i"),
            ),
            (
                "for",
                format!("t := 0; for i := 1 to trunc({n} + x) do t := t + 1; bump := t"),
            ),
        ] {
            let src = bump_scene("", &body);
            let t = run_source(&src);
            let tex = t[0].0.clone();
            let shared = compile_with_reference(&tex).unwrap();
            let alone = compile(tex.program()).unwrap();
            let p = [pt(0.5)];
            let (mut a, mut b, mut c) = ([0.0f32], [0.0f32], [0.0f32]);
            let ri = tex.bump(0, &p, &mut a);
            assert_eq!(ri, shared.bump(0, &p, &mut b), "{kind} {n}");
            if ri.is_err() {
                assert!(alone.bump(0, &p, &mut c).is_err(), "{kind} {n}: missed");
            } else {
                assert_eq!(a, b, "{kind} {n}");
            }
        }
    }
}
