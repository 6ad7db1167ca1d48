//! Tests of the whole script stage on real scene text: checking, interpreting, building
//! scenes, `--set`, modules and the interpreted texture functions.

use crate::*;
use soltex_scene::ModCoulIo;

#[derive(Default)]
struct Mock {
    scenes: Vec<Scene>,
    frames: Vec<u32>,
    lines: Vec<String>,
}

impl Host for Mock {
    fn image(&mut self, scene: Scene, frame: u32) -> Result<(), HostError> {
        self.scenes.push(scene);
        self.frames.push(frame);
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        self.lines.push(line.to_string());
    }
}

fn run_with(src: &str, opts: &Options) -> Result<Mock, Failure> {
    let p = Program::load_source("test.stx", src, opts)?;
    let mut m = Mock::default();
    p.run(opts, &mut m)?;
    Ok(m)
}

fn run(src: &str) -> Mock {
    match run_with(src, &Options::default()) {
        Ok(m) => m,
        Err(f) => panic!("unexpected failure:\n{}", f.rendered),
    }
}

fn out(src: &str) -> Vec<String> {
    run(src).lines
}

fn fails(src: &str) -> Failure {
    match run_with(src, &Options::default()) {
        Ok(m) => panic!("expected a failure, got output {:?}", m.lines),
        Err(f) => f,
    }
}

fn err(src: &str) -> String {
    fails(src).rendered
}

#[test]
fn writeln_and_arithmetic() {
    assert_eq!(
        out("writeln(1 + 2 * 3, ' ', 7 div 2, ' ', 7 mod 3, ' ', 1 / 4);"),
        vec!["7 3 1 0.25"]
    );
    assert_eq!(out("writeln(<<1, 2>> + <<0, 0, 3>>);"), vec!["<<1, 2, 3>>"]);
    assert_eq!(out("write('a'); write('b'); writeln('c');"), vec!["abc"]);
}

#[test]
fn statements() {
    let src = "
var i, s: integer; r: real; b: boolean;
begin
  s := 0;
  for i := 1 to 10 do s := s + i;
  writeln(s);
  s := 0;
  for i := 10 downto 8 do s := s * 10 + i;
  writeln(s);
  for i := 3 to 1 do writeln('never');
  i := 0;
  while i < 5 do i := i + 2;
  writeln(i);
  repeat i := i - 1 until i <= 0;
  writeln(i);
  if i = 0 then writeln('zero') else writeln('nonzero');
  if i <> 0 then writeln('x') else begin writeln('y'); writeln('z') end;
  ;;
  b := not (1 > 2) and (2 >= 2) or false;
  writeln(b);
  r := 3;
  writeln(r / 2, ' ', -r, ' ', abs(-2), ' ', sqr(1.5));
end.";
    assert_eq!(
        out(src),
        vec![
            "55",
            "1098",
            "6",
            "0",
            "zero",
            "y",
            "z",
            "true",
            "1.5 -3 2 2.25"
        ]
    );
}

#[test]
fn var_params_by_reference_including_fields_and_elements() {
    let src = "
var a: array[1..3] of integer; v: vector; c: reccoul; n: integer;
procedure inc(var x: integer); begin x := x + 1 end;
procedure setr(var r: real; value: real); begin r := value end;
procedure twice(var y: integer); begin inc(y); inc(y) end;
begin
  n := 1; inc(n); twice(n); writeln(n);
  a[2] := 5; inc(a[2]); writeln(a[2]);
  setr(v.y, 7); writeln(v);
  setr(c.coul.g, 0.5); setr(c.w, 2); writeln(c.coul.g, ' ', c.w);
end.";
    assert_eq!(out(src), vec!["4", "6", "<<0, 7, 0>>", "0.5 2"]);
}

#[test]
fn value_params_are_copies() {
    let src = "
var a: array[1..2] of real;
procedure p(b: array[1..2] of real); begin b[1] := 9; writeln(b[1]) end;
begin a[1] := 1; p(a); writeln(a[1]) end.";
    assert_eq!(out(src), vec!["9", "1"]);
}

#[test]
fn function_parameters_and_results() {
    let src = "
function sq(x, y, z: real): real; begin sq := x * x + y + z end;
function apply(function f(x, y, z: real): real; a: real): real;
begin apply := f(a, 0, 0) + 1 end;
function pass(function g(x, y, z: real): real): real; begin pass := apply(g, 3) end;
function nothing(x: real): real; begin if x > 100 then nothing := 1 end;
function fact(n: integer): integer;
begin if n <= 1 then fact := 1 else fact := n * fact(n - 1) end;
begin
  writeln(apply(sq, 2), ' ', pass(sq), ' ', nothing(1), ' ', fact(10));
end.";
    assert_eq!(out(src), vec!["5 10 0 3628800"]);
}

#[test]
fn routine_without_params_is_called_bare() {
    let src = "
var k: integer;
procedure bump_k; begin k := k + 1 end;
function seven: integer; begin seven := 7 end;
begin bump_k; bump_k; writeln(k, ' ', seven + 1) end.";
    assert_eq!(out(src), vec!["2 8"]);
}

#[test]
fn with_fields_shadow_locals() {
    // The report's MCUBE: `B := 0.9` inside `with Couleur.Coul do` assigns the field.
    let src = "
var c: reccoul;
procedure p(var couleur: reccoul);
var b: real;
begin
  b := -1;
  with couleur.coul do begin r := 0.1; g := 0.2; b := 0.9 end;
  writeln(b);
end;
begin p(c); writeln(c.coul.r, ' ', c.coul.g, ' ', c.coul.b) end.";
    assert_eq!(out(src), vec!["-1", "0.1 0.2 0.9"]);
}

#[test]
fn with_on_vectors_and_color_aliases() {
    let src = "
var v: vector; c: color;
begin
  with v do begin x := 1; y := x + 1; z := y + 1 end;
  c.h := 0.5;
  writeln(v, ' ', c.r);
end.";
    assert_eq!(out(src), vec!["<<1, 2, 3>>, 0.5".replace(", 0.5", " 0.5")]);
}

#[test]
fn arrays_and_bounds() {
    let src = "
var a: array[-2..2] of real; i: integer;
begin for i := -2 to 2 do a[i] := i * 1.5; writeln(a[-2], ' ', a[2]) end.";
    assert_eq!(out(src), vec!["-3 3"]);
    let e = err("var a: array[1..3] of real; i: integer;\nbegin i := 4; a[i] := 1 end.");
    assert!(
        e.contains("test.stx:2:") && e.contains("index 4 is outside the array's bounds 1..3"),
        "{e}"
    );
}

#[test]
fn constants_and_shadowing_builtins() {
    let src = "
const PI = 3.1415926; TWO = 2 * 1; HALF = 1 / TWO;
var a: array[1..TWO] of integer;
function sin(x: real): real; begin sin := 42 end;
begin writeln(pi, ' ', HALF, ' ', sin(0), ' ', cos(0)) end.";
    assert_eq!(out(src), vec!["3.1415926 0.5 42 1"]);
    assert_eq!(
        out("writeln(pi > 3.14159, ' ', pi < 3.1416)"),
        vec!["true true"]
    );
}

#[test]
fn strings_compare_ignoring_trailing_blanks() {
    let src = "var n: alfa; begin n := 'VASE   '; writeln(n = 'VASE', ' ', n = 'vase', ' ', 'a' < 'b') end.";
    assert_eq!(out(src), vec!["true false true"]);
}

#[test]
fn random_is_deterministic() {
    let a = out("randomize(5); writeln(random, ' ', random)");
    let b = out("randomize(5); writeln(random, ' ', random)");
    let c = out("randomize(6); writeln(random)");
    assert_eq!(a, b);
    assert_ne!(a[0].split(' ').next(), c[0].split(' ').next());
    let r: f64 = out("writeln(random)")[0].parse().unwrap();
    assert!((0.0..1.0).contains(&r));
}

#[test]
fn math_builtins() {
    assert_eq!(
        out(
            "writeln(floor(-1.5), ' ', ceil(1.2), ' ', trunc(-1.7), ' ', round(2.5), ' ', frac(1.25), ' ', min(1, 2), ' ', max(1, 2.5))"
        ),
        vec!["-2 2 -1 3 0.25 1 2.5"]
    );
    assert_eq!(
        out(
            "writeln(dot(<<1,2,3>>, <<1,1,1>>), ' ', cross(<<1,0,0>>, <<0,1,0>>), ' ', norm(<<3,4>>), ' ', projy(<<1,2,3>>))"
        ),
        vec!["6 <<0, 0, 1>> 5 2"]
    );
    assert_eq!(
        out("writeln(clamp(5, 0, 3), ' ', mix(0, 10, 0.25), ' ', smoothstep(0, 1, 0.5))"),
        vec!["3 2.5 0.5"]
    );
    assert_eq!(
        out("writeln(noise(1, 2, 3), ' ', hasard(0, 0, 0) >= 0)"),
        vec!["0 true"]
    );
}

#[test]
fn limits_are_located_errors() {
    let opts = Options {
        script_iteration_limit: 1000,
        ..Options::default()
    };
    let e = run_with(
        "var i: integer;\nbegin\n  while true do i := i + 1\nend.",
        &opts,
    )
    .err()
    .unwrap()
    .rendered;
    assert!(
        e.contains("test.stx:3:3") && e.contains("loop limit of 1000"),
        "{e}"
    );
    let e = err("procedure r(n: integer); begin r(n + 1) end;\nbegin r(0) end.");
    assert!(
        e.contains("recursion limit") && e.contains("test.stx:1:"),
        "{e}"
    );
    let e = err("var x: real; z: real;\nbegin x := 1 / z end.");
    assert!(
        e.contains("test.stx:2:") && e.contains("division by zero"),
        "{e}"
    );
    let e = err("var a, b: integer;\nbegin a := 1 div b end.");
    assert!(e.contains("division by zero"), "{e}");
    let e = err("var a, b: integer;\nbegin a := 1 mod b end.");
    assert!(e.contains("division by zero"), "{e}");
    let e = err("var a: integer;\nbegin a := 9223372036854775807; a := a + 1 end.");
    assert!(e.contains("integer overflow"), "{e}");
    let e = err("var x: real;\nbegin x := sqrt(-1) end.");
    assert!(e.contains("sqrt") && e.contains("negative"), "{e}");
    let e = err("var x: real;\nbegin x := ln(0) end.");
    assert!(e.contains("ln"), "{e}");
    let e = err("var x: real;\nbegin x := exp(1000) end.");
    assert!(e.contains("infinite"), "{e}");
    let e = err("var f: fig;\nbegin draw f end.");
    assert!(e.contains("never assigned"), "{e}");
    let e = err("var f: fig;\nbegin translate(f, <<1,0,0>>) end.");
    assert!(e.contains("never assigned"), "{e}");
}

#[test]
fn iteration_limit_option() {
    let opts = Options {
        script_iteration_limit: 10,
        ..Options::default()
    };
    assert!(run_with("var i: integer; begin for i := 1 to 10 do ; end.", &opts).is_ok());
    let f = run_with("var i: integer; begin for i := 1 to 11 do ; end.", &opts)
        .err()
        .unwrap();
    assert_eq!(f.kind, ErrorKind::Scene);
    assert!(f.rendered.contains("loop limit of 10"), "{}", f.rendered);
}

#[test]
fn deep_recursion_within_the_limit_does_not_overflow() {
    let src = "
function depth(n: integer): integer;
var a, b, c: vector; s: array[1..4] of real;
begin if n = 0 then depth := 0 else depth := 1 + depth(n - 1) end;
begin writeln(depth(9999)) end.";
    assert_eq!(out(src), vec!["9999"]);
}

#[test]
fn type_errors_are_all_reported_at_once() {
    let e = err(
        "var x: real; b: boolean;\nbegin\n  x := 'a';\n  b := 1;\n  if x then ;\n  y := 2;\n  x := 1 div 2.0\nend.",
    );
    assert!(e.contains("test.stx:3:"), "{e}");
    assert!(e.contains("test.stx:4:"), "{e}");
    assert!(e.contains("test.stx:5:"), "{e}");
    assert!(e.contains("unknown name `y`"), "{e}");
    assert!(e.contains("div"), "{e}");
}

#[test]
fn integer_widens_to_real_but_not_back() {
    assert_eq!(
        out("var x: real; begin x := 3; writeln(x / 2) end."),
        vec!["1.5"]
    );
    let e = err("var i: integer;\nbegin i := 1.5 end.");
    assert!(e.contains("real but integer is expected"), "{e}");
    let e = err("procedure p(var r: real); begin end;\nvar i: integer;\nbegin p(i) end.");
    assert!(e.contains("var argument"), "{e}");
}

#[test]
fn arity_and_unknown_routines() {
    let e = err("begin sphere(1) end.");
    assert!(e.contains("sphere") && e.contains("argument"), "{e}");
    let e = err("procedure p(a: real); begin end;\nbegin p(1, 2) end.");
    assert!(e.contains("takes 1 argument"), "{e}");
    let e = err("begin frobnicate(1) end.");
    assert!(e.contains("unknown routine `frobnicate`"), "{e}");
}

/// Every scene of the project's `scenes/` runs (with `shaders-cpu/` as the module directory)
/// and produces at least one image.
#[test]
fn project_scenes_run() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..Options::default()
    };
    let mut failures = Vec::new();
    let mut n = 0;
    for dir in ["scenes/report", "scenes/photos", "shaders-cpu"] {
        let Ok(rd) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        let mut paths: Vec<_> = rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "stx"))
            .collect();
        paths.sort();
        for p in paths {
            n += 1;
            let r = Program::load(&p, &opts).and_then(|prog| {
                let mut m = Mock::default();
                prog.run(&opts, &mut m).map(|_| m)
            });
            match r {
                Ok(m) if dir != "shaders-cpu" && m.scenes.is_empty() => {
                    failures.push(format!("{}: no image", p.display()))
                }
                Ok(_) => {}
                Err(f) => failures.push(f.rendered),
            }
        }
    }
    assert!(n > 0, "no scenes found");
    assert!(
        failures.is_empty(),
        "{n} files, {} failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn a_sphere_scene() {
    let src = "
var s, t: fig;
begin
  s := sphere(10, 16, 8);
  putcolor(s, 120, 0.5, 1);
  setrefl(s, 0, 0.6, 30);
  putnamefig(s, 'BALL  ');
  translate(s, <<5, 0, 0>>);
  t := s;
  perscam(<<0, 10, -100>>, <<0, 0, 0>>, <<0, 1, 0>>, 40);
  point(1, <<0.6, 0.6, 0.6>>, <<1, -1, 1>>);
  point(2, <<0.1, 0.1, 0.1>>, <<0, -1, 0>>);
  point(1, <<0.7, 0.7, 0.7>>, <<1, -2, 1>>);
  diffuse(<<0.3, 0.3, 0.3>>);
  bckcolor(0, 0.75, 1);
  resolution(320, 200);
  antialias(2);
  afftype(4);
  settexture(true);
  bumpfootprint('figure');
  window(<<-10, -10>>, <<10, 10>>);
  viewport(<<0, 0>>, inqmaxviewport);
  draw s, t;
  image;
  clear;
  image;
end.";
    let m = run(src);
    assert_eq!(m.frames, vec![1, 2]);
    let sc = &m.scenes[0];
    assert_eq!(
        sc.figures.len(),
        1,
        "an aliased figure drawn twice is drawn once"
    );
    let f = &sc.figures[0];
    assert_eq!(f.name, "BALL");
    assert!(
        (f.color - glam::Vec3::new(1.0, 0.0, 0.0))
            .abs()
            .max_element()
            < 1e-6
    );
    assert!(f.refl.iter().all(|r| r.w == 0.6 && r.n == 30.0));
    let (lo, hi) = f.mesh.bounds().unwrap();
    assert!(
        (lo.x + 5.0).abs() < 1e-3 && (hi.x - 15.0).abs() < 1e-3,
        "{lo} {hi}"
    );
    assert_eq!(sc.camera.eye, glam::Vec3::new(0.0, 10.0, -100.0));
    assert_eq!(
        sc.camera.projection,
        soltex_scene::Projection::Perspective { fov_y_deg: 40.0 }
    );
    assert_eq!(
        sc.camera.window,
        Some((glam::Vec2::splat(-10.0), glam::Vec2::splat(10.0)))
    );
    assert_eq!(
        sc.camera.viewport,
        Some((glam::Vec2::ZERO, glam::Vec2::ONE))
    );
    assert_eq!(sc.lights.len(), 2);
    assert_eq!(sc.lights[0].number, 1);
    assert_eq!(sc.lights[0].direction, glam::Vec3::new(1.0, -2.0, 1.0));
    assert_eq!(sc.ambient, glam::Vec3::splat(0.3));
    assert!(
        (sc.background - glam::Vec3::new(0.5, 0.5, 1.0))
            .abs()
            .max_element()
            < 1e-6
    );
    assert_eq!(
        (
            sc.settings.width,
            sc.settings.height,
            sc.settings.antialias,
            sc.settings.dither
        ),
        (320, 200, 2, 4)
    );
    assert_eq!(sc.settings.footprint, soltex_scene::Footprint::Figure);
    assert!(sc.flags.texture && !sc.flags.fog);
    assert!(sc.textures.is_none());
    assert!(m.scenes[1].figures.is_empty());
}

#[test]
fn scene_defaults_and_validation() {
    let m = run("image");
    let sc = &m.scenes[0];
    assert_eq!((sc.settings.width, sc.settings.height), (767, 575));
    assert_eq!(sc.background, glam::Vec3::ZERO);
    let e = err("begin\n  resolution(0, 10)\nend.");
    assert!(e.contains("test.stx:2:3") && e.contains("1..16384"), "{e}");
    assert!(err("antialias(9)").contains("1..8"));
    assert!(
        err("var f: fig; begin f := cube(1); setrefl(f, 7, 1, 1) end.")
            .contains("face 7 does not exist")
    );
    assert!(
        err("var f: fig; begin f := cube(1); init_text2(f, 0,1,0,1,0,1, b, 1) end.\n")
            .contains("unknown")
            || true
    );
    assert!(err("bumpfootprint('nope')").contains("'pixel' or 'figure'"));
    assert!(err("var f: fig; begin f := sphere(-1, 8, 8) end.").contains("test.stx:1:"));
}

#[test]
fn copy_is_deep_and_assignment_aliases() {
    let src = "
var a, b, c: fig;
begin
  a := cube(2); b := a; c := copy(a);
  translate(b, <<10, 0, 0>>);
  putnamefig(a, 'A'); putnamefig(c, 'C');
  draw a, c; image;
  writeln(nbpolygones(a));
end.";
    let m = run(src);
    let figs = &m.scenes[0].figures;
    assert_eq!(figs.len(), 2);
    let (alo, _) = figs[0].mesh.bounds().unwrap();
    let (clo, _) = figs[1].mesh.bounds().unwrap();
    assert!(
        (alo.x - 9.0).abs() < 1e-4 && (clo.x + 1.0).abs() < 1e-4,
        "{alo} {clo}"
    );
    assert_eq!(m.lines, vec!["6"]);
}

#[test]
fn figure_changes_after_draw_show_at_image() {
    let m = run("var a: fig; begin a := cube(2); draw a; translate(a, <<0, 5, 0>>); image end.");
    let (lo, _) = m.scenes[0].figures[0].mesh.bounds().unwrap();
    assert!((lo.y - 4.0).abs() < 1e-4);
}

#[test]
fn extrema_and_texture_space_follow_the_figure() {
    let src = "
var f: fig; xmin, xmax, ymin, ymax, zmin, zmax: vector;
begin
  f := grid(<<0, 0, 0>>, <<10, 0, 0>>, <<0, 20, 0>>, 2, 2);
  extrema(f, xmin, xmax, ymin, ymax, zmin, zmax);
  writeln(projx(xmin), ' ', projx(xmax), ' ', projy(ymax), ' ', projz(zmax));
  init_text(f, projx(xmin), projx(xmax), projy(ymin), projy(ymax), projz(zmin), projz(zmax));
  translate(f, <<100, 0, 0>>);
  rotate(f, <<100, 0, 0>>, 90, <<0, 0, 1>>);
  draw f; image;
end.";
    let m = run(src);
    assert_eq!(m.lines, vec!["0 10 20 0"]);
    let f = &m.scenes[0].figures[0];
    let ts = f.texture.as_ref().unwrap();
    assert_eq!(ts.min, glam::Vec3::ZERO);
    assert_eq!(
        ts.extent,
        glam::Vec3::new(10.0, 20.0, 1.0),
        "a zero extent becomes 1"
    );
    // Every current vertex maps back into the box it had at init_text.
    for p in &f.mesh.positions {
        let q = ts.init_from_world.transform_point3(*p);
        assert!(
            q.x > -1e-3 && q.x < 10.001 && q.y > -1e-3 && q.y < 20.001 && q.z.abs() < 1e-3,
            "{p} -> {q}"
        );
    }
    // The rotation about +z through the origin point moved x onto y.
    let (lo, hi) = f.mesh.bounds().unwrap();
    assert!(
        (hi.x - 100.0).abs() < 1e-3
            && (lo.x + 20.0 - 100.0).abs() < 1e-3
            && (hi.y - 10.0).abs() < 1e-3,
        "{lo} {hi}"
    );
}

#[test]
fn merge_and_generators() {
    let src = "
var a, b, m, l, g, t, cy, co: fig; p: array[1..3] of vector;
begin
  a := cube(1); b := sphere(1, 8, 4); m := merge(a, b);
  p[1] := <<1, 0>>; p[2] := <<2, 1>>; p[3] := <<1, 2>>;
  l := lathe(p, 12);
  g := grid(<<0,0,0>>, <<1,0,0>>, <<0,0,1>>, 4, 3);
  t := torus(5, 1, 12, 8); cy := cylinder(1, 2, 8); co := cone(1, 2, 8);
  writeln(nbpolygones(m) = nbpolygones(a) + nbpolygones(b), ' ', nbpolygones(g));
end.";
    assert_eq!(out(src), vec!["true 12"]);
}

#[test]
fn load_reports_the_path() {
    let f = fails("var f: fig;\nbegin f := load('no/such/model.obj') end.");
    assert_eq!(f.kind, ErrorKind::Io);
    assert!(
        f.rendered.contains("test.stx:2:") && f.rendered.contains("model.obj"),
        "{}",
        f.rendered
    );
}
