//! Tests of the whole script stage on real scene text: checking, interpreting, building
//! scenes, `--set`, modules and the interpreted texture functions.

use crate::*;
use soltex_scene::{ModCoulIo, TexFault, TextureFns};

#[derive(Default)]
struct Mock {
    scenes: Vec<Scene>,
    programs: Vec<Option<Arc<TextureProgram>>>,
    frames: Vec<u32>,
    lines: Vec<String>,
}

impl Mock {
    /// Image `i`'s texture functions, interpreted.
    fn tex(&self, i: usize) -> Option<InterpretedTextures> {
        let p = self.programs.get(i)?.clone()?;
        Some(InterpretedTextures::new(p, Arc::new(Budget::unlimited())))
    }

    /// The name of the routine bound as figure `fig`'s height function in image `i`.
    fn bump_name(&self, i: usize, fig: usize) -> Option<String> {
        let p = self.programs.get(i)?.as_ref()?;
        let b = p.figures.get(fig)?.bump.as_ref()?;
        Some(p.hir.routines[b.routine as usize].name.clone())
    }

    /// A fault of image 0's texture functions as it is shown.
    fn shown(&self, e: &TexFault) -> String {
        let p = self.programs[0].as_ref().unwrap();
        soltex_syntax::diag::render(&p.sources, e.diagnostic(), false)
    }
}

impl Host for Mock {
    fn image(&mut self, image: Image, frame: u32) -> Result<(), HostError> {
        self.scenes.push(image.scene);
        self.programs.push(image.textures);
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
fn hls_alias_hiding_a_local_is_a_warning() {
    let src = "
var c: color;
procedure p(var k: color);
var s, h: real;
begin
  s := 0.25; h := 1;
  with k do begin s := s * 2; s := s + 0.1; r := h end;
  writeln(s);
end;
begin p(c); writeln(c.b) end.";
    let prog = Program::load_source("test.stx", src, &Options::default()).unwrap();
    let w = prog.warnings();
    // One warning per name and `with` (s twice, h once), located, naming the field.
    assert_eq!(w.len(), 2, "{w:#?}");
    assert!(
        w[0].contains("test.stx:7:19: warning: `s` here is the colour's field b"),
        "{}",
        w[0]
    );
    assert!(
        w[1].contains("`h` here is the colour's field r"),
        "{}",
        w[1]
    );
    // And the meaning is unchanged: the field b is assigned (0·2 + 0.1), the local kept.
    let o = out(src);
    assert_eq!(o[o.len() - 2..], ["0.25", "0.1"]);
    // The report's MCUBE case (a local `b` hidden by the field `b`) is the language's rule and
    // gives no warning; neither does any project scene (project_scenes_run loads them all).
    let mcube = "
var c: color;
procedure p(var k: color);
var b: real;
begin b := -1; with k do b := 0.9 end;
begin p(c) end.";
    let prog = Program::load_source("m.stx", mcube, &Options::default()).unwrap();
    assert!(prog.warnings().is_empty(), "{:#?}", prog.warnings());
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
                if !prog.warnings().is_empty() {
                    failures.push(format!("{}: {}", p.display(), prog.warnings().join("\n")));
                }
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
    assert!(m.programs[0].is_none());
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
    let e = err(
        "function b(x, y, z: real): real; begin end;\nvar f: fig;\nbegin f := cube(1); init_text2(f, 0, 1, 0, 1, 0, 1, b, 1) end.",
    );
    assert!(
        e.contains("test.stx:3:") && e.contains("table size must be 2..256"),
        "{e}"
    );
    let e = err(
        "function b(x, y: real): real; begin end;\nvar f: fig;\nbegin f := cube(1); init_text2(f, 0, 1, 0, 1, 0, 1, b) end.",
    );
    assert!(
        e.contains("test.stx:3:") && e.contains("is expected"),
        "{e}"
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

/// A fresh directory under the target dir for file-based tests.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("soltex-script-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

fn run_file(path: &Path, opts: &Options) -> Result<Mock, Failure> {
    let p = Program::load(path, opts)?;
    let mut m = Mock::default();
    p.run(opts, &mut m)?;
    Ok(m)
}

#[test]
fn uses_search_order() {
    let d = temp_dir("uses");
    write(
        &d,
        "scene/local.stx",
        "module local; function who: alfa; begin who := 'local' end; end.",
    );
    write(
        &d,
        "lib/local.stx",
        "module local; function who: alfa; begin who := 'lib' end; end.",
    );
    write(
        &d,
        "lib/onlylib.stx",
        "module onlylib; function who2: alfa; begin who2 := 'lib' end; end.",
    );
    write(
        &d,
        "shaders/onlylib.stx",
        "module onlylib; function who2: alfa; begin who2 := 'shaders' end; end.",
    );
    write(
        &d,
        "shaders/onlyshaders.stx",
        "module s; function who3: alfa; begin who3 := 'shaders' end; end.",
    );
    let scene = write(
        &d,
        "scene/main.stx",
        "uses 'local.stx', 'onlylib.stx';\nuses 'onlyshaders.stx';\nbegin writeln(who, ' ', who2, ' ', who3) end.",
    );
    let opts = Options {
        lib_dirs: vec![d.join("lib")],
        shaders_dir: Some(d.join("shaders")),
        ..Options::default()
    };
    let m = run_file(&scene, &opts).unwrap_or_else(|f| panic!("{}", f.rendered));
    assert_eq!(m.lines, vec!["local lib shaders"]);
    // Not found: a located error listing where it looked.
    let scene = write(&d, "scene/missing.stx", "uses 'nowhere.stx';\nbegin end.");
    let f = run_file(&scene, &opts).err().unwrap();
    assert_eq!(f.kind, ErrorKind::Scene);
    assert!(
        f.rendered.contains("missing.stx:1:")
            && f.rendered.contains("nowhere.stx")
            && f.rendered.contains("looked in"),
        "{}",
        f.rendered
    );
}

#[test]
fn uses_cycle_is_an_error_naming_the_chain() {
    let d = temp_dir("cycle");
    write(&d, "a.stx", "module a; uses 'b.stx'; end.");
    write(&d, "b.stx", "module b; uses 'a.stx'; end.");
    let scene = write(&d, "main.stx", "uses 'a.stx';\nbegin end.");
    let f = run_file(&scene, &Options::default()).err().unwrap();
    assert!(f.rendered.contains("cycle"), "{}", f.rendered);
    assert!(f.rendered.contains("b.stx:1:"), "{}", f.rendered);
    assert!(
        f.rendered.contains("a.stx → ") && f.rendered.contains("b.stx →"),
        "{}",
        f.rendered
    );
    // A module named twice (a diamond) is loaded once.
    write(&d, "c.stx", "module c; var shared: integer; end.");
    write(&d, "d.stx", "module d; uses 'c.stx'; end.");
    let scene = write(
        &d,
        "diamond.stx",
        "uses 'c.stx', 'd.stx';\nbegin shared := 1; writeln(shared) end.",
    );
    assert_eq!(
        run_file(&scene, &Options::default())
            .unwrap_or_else(|f| panic!("{}", f.rendered))
            .lines,
        vec!["1"]
    );
}

#[test]
fn unreadable_scene_is_an_io_error() {
    let f = Program::load(Path::new("/no/such/scene.stx"), &Options::default())
        .err()
        .unwrap();
    assert_eq!(f.kind, ErrorKind::Io);
    assert!(f.rendered.contains("/no/such/scene.stx"));
}

#[test]
fn params_and_set() {
    let src = "
param fact: real := 1.5 'relief amplitude';
param n: integer := 3 'count';
param on: boolean := false 'switch';
param who: alfa := 'VASE' 'name';
param dir: vector := <<1, 2, 3>> 'direction';
begin writeln(fact, ' ', n, ' ', on, ' ', who, ' ', dir) end.";
    let p = Program::load_source("p.stx", src, &Options::default()).unwrap();
    let params = p.params();
    assert_eq!(params.len(), 5);
    assert_eq!(
        params[0],
        ParamInfo {
            name: "fact".into(),
            ty: "real".into(),
            default: "1.5".into(),
            prompt: "relief amplitude".into()
        }
    );
    assert_eq!(params[3].default, "'VASE'");
    assert_eq!(params[4].default, "<<1, 2, 3>>");
    assert_eq!(out(src), vec!["1.5 3 false VASE <<1, 2, 3>>"]);
    let sets = |v: &[(&str, &str)]| Options {
        sets: v
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
        ..Options::default()
    };
    let m = run_with(
        src,
        &sets(&[
            ("FACT", "2"),
            ("n", "7"),
            ("on", "true"),
            ("who", "TABLE"),
            ("dir", "0,0,1"),
        ]),
    )
    .unwrap();
    assert_eq!(m.lines, vec!["2 7 true TABLE <<0, 0, 1>>"]);
    let f = run_with(src, &sets(&[("nope", "1")])).err().unwrap();
    assert_eq!(f.kind, ErrorKind::Scene);
    assert!(
        f.rendered.contains("no param `nope`")
            && f.rendered.contains("fact (real)")
            && f.rendered.contains("who (alfa)"),
        "{}",
        f.rendered
    );
    let f = run_with(
        src,
        &sets(&[("n", "2.5"), ("fact", "abc"), ("on", "maybe")]),
    )
    .err()
    .unwrap();
    assert!(
        f.rendered.contains("`2.5` is not an integer"),
        "{}",
        f.rendered
    );
    assert!(
        f.rendered.contains("`abc` is not a number"),
        "{}",
        f.rendered
    );
    assert!(f.rendered.contains("not a boolean"), "{}", f.rendered);
}

#[test]
fn extern_lines() {
    // The report's lines for built-ins, including a transform and unused file I/O.
    let ok = "
PROCEDURE AFFType ( Dithering : INTEGER ); EXTERN;
TRANSFORM PutColor ( H, L, S : REAL ); EXTERN;
FUNCTION INQMAXVIEWPORT : VECTOR; EXTERN;
PROCEDURE Extrema( F: FIG; VAR XMIN, XMAX, YMIN, YMAX, ZMIN, ZMAX : VECTOR ); EXTERN;
PROCEDURE CLOSEFILE(VAR FL : FILINTEGER; VAR ERROR : BOOLEAN ); EXTERN;
PROCEDURE READBINFOG(VAR FL : FILINTEGER; VAR FG : FIG); EXTERN;
PROCEDURE OPENFILE( VAR F: FILINTEGER; NAM : IDENTFILE; KIND: INTEGER ; VAR ERROR : BOOLEAN) ; EXTERN;
PROCEDURE ClearMonitor; EXTERN;
PROCEDURE MONITOR( NBLigne : INTEGER ); EXTERN;
Function Hasard( X, Y, Z : REAL; Repetition : INTEGER ):Real; Extern;
PROCEDURE Debut; EXTERN;
procedure debut; begin writeln('debut') end;
begin Monitor(2); ClearMonitor; Debut end.";
    assert_eq!(out(ok), vec!["debut"]);
    let e = err(
        "PROCEDURE PERSCAM( O, I: VECTOR; A : REAL); EXTERN;\nTRANSFORM PutColor ( F: FIG; H, L, S : REAL ); EXTERN;\nprocedure nowhere(x: real); extern;\nprocedure p(a: real); begin end;\nprocedure p2(a, b: real); extern;\nbegin end.",
    );
    assert!(
        e.contains("test.stx:1:") && e.contains("PERSCAM") && e.contains("3 parameter"),
        "{e}"
    );
    assert!(e.contains("test.stx:2:") && e.contains("PutColor"), "{e}");
    assert!(
        e.contains("test.stx:3:") && e.contains("names no built-in"),
        "{e}"
    );
    assert!(e.contains("test.stx:5:") && e.contains("p2"), "{e}");
    let e = err(
        "PROCEDURE OPENFILE(A, B, C, D: integer); EXTERN;\nvar a: integer;\nbegin openfile(a, a, a, a) end.",
    );
    assert!(
        e.contains("test.stx:3:") && e.contains("extern lines only"),
        "{e}"
    );
}

#[test]
fn texture_functions_may_not_assign_globals_or_build_the_scene() {
    let e = err("
var g: real; h: fig;
function helper(x: real): real; begin g := x; helper := x end;
function deeper(x: real): real; begin deeper := helper(x) end;
function bump(x, y, z: real): real; begin bump := deeper(x) end;
procedure fog(point, oeil: vector; var cc: color); begin h := sphere(1, 4, 4) end;
function table(x, y, z: real): real; begin translate(h, <<1,0,0>>); table := 0 end;
procedure setup; begin g := 1 end;
begin setup; h := cube(1); init_text2(h, 0, 1, 0, 1, 0, 1, table); end.");
    assert!(
        e.contains("test.stx:3:") && e.contains("may not assign the global `g`"),
        "{e}"
    );
    assert!(e.contains("BUMP: bump → deeper → helper"), "{e}");
    assert!(e.contains("test.stx:6:") && e.contains("sphere"), "{e}");
    assert!(
        e.contains("test.stx:7:") && e.contains("translate") && e.contains("init_text2"),
        "{e}"
    );
    assert!(
        !e.contains("test.stx:8:"),
        "setup is not reachable from a texture function: {e}"
    );
    // Passing a global as a var argument is an assignment too.
    let e = err(
        "var g: real;\nprocedure set(var r: real); begin r := 1 end;\nfunction bump(x, y, z: real): real; begin set(g); bump := 0 end;\nbegin end.",
    );
    assert!(e.contains("test.stx:3:") && e.contains("`g`"), "{e}");
}

#[test]
fn texture_signatures_are_checked() {
    let e = err(
        "function bump(x, y: real): real; begin end;\nprocedure modifcoul(a: vector); begin end;\nfunction fog(p, o: vector): real; begin end;\nbegin end.",
    );
    assert!(
        e.contains("test.stx:1:") && e.contains("BUMP does not have the signature"),
        "{e}"
    );
    assert!(e.contains("test.stx:2:") && e.contains("MODIFCOUL"), "{e}");
    assert!(e.contains("test.stx:3:") && e.contains("FOG"), "{e}");
    // The report's forms are accepted: BUMP with a (var) name, MODIFCOUL, FOG.
    let ok = "
function Bump(x, y, z: real; var Nom: alfa): real; begin Bump := 0 end;
PROCEDURE ModifCoul( OldCoord, Coord, Normale : VECTOR; FUNCTION Hauteur( X, Y, Z : REAL ):REAL;
  VAR NOM : ALFA; VAR Couleur : RECCOUL ; VAR TMin, Tmax, M : REAL ; VAR Trans : BOOLEAN); begin end;
PROCEDURE FOG( Point, Oeil : VECTOR; VAR CC : COLOR ); begin end;
begin end.";
    run(ok);
}

/// The report's MCUBE (Appendix A-3.2) with the die's figure: below -0.01 white, else red
/// and transparent.
const MCUBE: &str = "
var g: real;
function bump(x, y, z: real): real;
begin if x < 0.5 then bump := -g else bump := g end;
PROCEDURE       ModifCoul( OldCoord, Coord, Normale : VECTOR;
                           FUNCTION Hauteur( X, Y, Z : REAL ):REAL;
                           VAR NOM : ALFA; VAR Couleur : RECCOUL ;
                           VAR TMin, Tmax, M : REAL ; VAR Trans : BOOLEAN);
VAR
  B : REAL;
BEGIN
  B := Hauteur( PROJX( OldCoord ), PROJY( OldCoord ), PROJZ( OldCoord ) );

  if B < -0.01 then With Couleur.Coul DO BEGIN
    G := 0.9;
    R := 0.9;
    B := 0.9;
  END
  ELSE BEGIN
    TMin := 0.3 ;
    Tmax := 0.7 ;
    M := 0.6 ;
    WITH Couleur.Coul DO BEGIN
      R := 1;
      G := 0;
      B := 0;
    END;
    TRANS := TRUE;
  END;
END;
var de: fig;
begin
  g := 0.5;
  de := cube(10); putnamefig(de, 'DE');
  init_text(de, -5, 5, -5, 5, -5, 5);
  draw de; image;
  g := 1;
  image;
end.";

#[test]
fn interpreted_modifcoul_mcube() {
    let m = run(MCUBE);
    let tex = m.tex(0).expect("texture functions");
    assert!(tex.has_modcoul() && tex.has_bump(0) && !tex.has_fog());
    let base = ModCoulIo {
        color: glam::Vec3::splat(0.2),
        w: 0.1,
        n: 5.0,
        tmin: 0.0,
        tmax: 0.0,
        m: 1.0,
        trans: false,
        ..Default::default()
    };
    let mut io = [
        ModCoulIo {
            old_coord: glam::Vec3::new(0.2, 0.5, 0.5),
            ..base
        },
        ModCoulIo {
            old_coord: glam::Vec3::new(0.8, 0.5, 0.5),
            ..base
        },
    ];
    tex.modifcoul(0, &mut io).unwrap();
    assert_eq!(io[0].color, glam::Vec3::splat(0.9));
    assert!(!io[0].trans && io[0].tmin == 0.0);
    assert_eq!(io[1].color, glam::Vec3::new(1.0, 0.0, 0.0));
    assert!(io[1].trans && io[1].tmin == 0.3 && io[1].tmax == 0.7 && io[1].m == 0.6);
    assert_eq!((io[1].w, io[1].n), (0.1, 5.0));
    // Globals are frozen per image: the first image sees g = 0.5, the second g = 1.
    let mut h = [0.0f32; 2];
    tex.bump(
        0,
        &[
            glam::Vec3::new(0.2, 0.0, 0.0),
            glam::Vec3::new(0.9, 0.0, 0.0),
        ],
        &mut h,
    )
    .unwrap();
    assert_eq!(h, [-0.5, 0.5]);
    let tex2 = m.tex(1).unwrap();
    tex2.bump(0, &[glam::Vec3::new(0.9, 0.0, 0.0)], &mut h[..1])
        .unwrap();
    assert_eq!(h[0], 1.0);
}

#[test]
fn interpreted_bump_with_name_and_table_functions() {
    let src = "
function Bump(x, y, z: real; var Nom: alfa): real;
begin
  IF Nom = 'VASE' THEN Bump := x + y + z
  ELSE IF Nom = 'TABLE' THEN;
end;
function orange(x, y, z: real): real; begin orange := 10 * x end;
var a, b, c: fig;
begin
  a := cube(1); putnamefig(a, 'VASE'); b := cube(1); putnamefig(b, 'TABLE');
  c := sphere(1, 8, 4); init_text2(c, 0, 1, 0, 1, 0, 1, orange, 16);
  draw a, b, c; image;
end.";
    let m = run(src);
    let sc = &m.scenes[0];
    let ts = sc.figures[2].texture.as_ref().unwrap();
    assert_eq!(m.bump_name(0, 2).as_deref(), Some("orange"));
    assert_eq!(ts.table_size, Some(16));
    let tex = m.tex(0).unwrap();
    let t = [glam::Vec3::new(0.25, 0.5, 0.125)];
    let mut h = [9.0f32];
    tex.bump(0, &t, &mut h).unwrap();
    assert_eq!(h[0], 0.875);
    tex.bump(1, &t, &mut h).unwrap();
    assert_eq!(h[0], 0.0, "a branch that assigns nothing returns 0");
    tex.bump(2, &t, &mut h).unwrap();
    assert_eq!(h[0], 2.5);
}

#[test]
fn interpreted_fog_and_faults() {
    let src = "
var k: real;
PROCEDURE FOG( Point, Oeil : VECTOR; VAR CC : COLOR );
VAR X, Y, Z, TT : REAL;
BEGIN
  Y := PROJY( Point );
  IF Y < 10.0 THEN BEGIN
    TT := Y / 15.0 + 0.33;
    CC.R := 1-TT + TT * CC.R;
    CC.G := 1-TT + TT * CC.G;
    CC.B := 1-TT + TT * CC.B;
  END;
END;
function bump(x, y, z: real): real;
var i: integer;
begin
  if x > 0.5 then bump := 1 / (x - x)
  else if y > 0.5 then while true do i := i + 1
  else bump := sqrt(y - 1)
end;
var f: fig;
begin f := cube(1); draw f; image end.";
    let m = run(src);
    let tex = m.tex(0).unwrap();
    assert!(tex.has_fog());
    let mut c = [
        glam::Vec3::new(0.0, 0.5, 1.0),
        glam::Vec3::new(0.0, 0.5, 1.0),
    ];
    tex.fog(
        glam::Vec3::ZERO,
        &[
            glam::Vec3::new(0.0, 0.0, 0.0),
            glam::Vec3::new(0.0, 20.0, 0.0),
        ],
        &mut c,
    )
    .unwrap();
    assert!(
        (c[0] - glam::Vec3::new(0.67, 0.835, 1.0))
            .abs()
            .max_element()
            < 1e-5,
        "{}",
        c[0]
    );
    assert_eq!(c[1], glam::Vec3::new(0.0, 0.5, 1.0));
    let mut h = [0.0f32];
    let e = tex
        .bump(0, &[glam::Vec3::new(0.9, 0.0, 0.0)], &mut h)
        .unwrap_err();
    let shown = m.shown(&e);
    assert!(
        shown.contains("test.stx:17:") && shown.contains("division by zero"),
        "{shown}"
    );
    let e = tex
        .bump(0, &[glam::Vec3::new(0.1, 0.9, 0.0)], &mut h)
        .unwrap_err();
    assert!(e.message().contains("loop limit of 10000"), "{e}");
    let e = tex
        .bump(0, &[glam::Vec3::new(0.1, 0.1, 0.0)], &mut h)
        .unwrap_err();
    assert!(e.message().contains("sqrt"), "{e}");
}

#[test]
fn textures_are_send_sync_and_agree_across_threads() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<textures::InterpretedTextures>();
    let m = run(MCUBE);
    let tex = m.tex(0).unwrap();
    let pts: Vec<glam::Vec3> = (0..1000)
        .map(|i| glam::Vec3::new(i as f32 / 1000.0, 0.3, 0.7))
        .collect();
    let mut serial = vec![0.0f32; pts.len()];
    tex.bump(0, &pts, &mut serial).unwrap();
    std::thread::scope(|s| {
        for _ in 0..4 {
            let tex = tex.clone();
            let pts = &pts;
            let serial = &serial;
            s.spawn(move || {
                let mut out = vec![0.0f32; pts.len()];
                tex.bump(0, pts, &mut out).unwrap();
                assert_eq!(&out, serial);
            });
        }
    });
}

#[test]
fn eval_expressions() {
    let o = Options::default();
    assert_eq!(eval_expr("1/2 + 1/8 * 1.5", &o).unwrap(), "0.6875");
    assert_eq!(eval_expr("<<1, 2, 3>>", &o).unwrap(), "<<1, 2, 3>>");
    assert_eq!(eval_expr("7 div 2", &o).unwrap(), "3");
    assert_eq!(eval_expr("sqrt(16) = 4", &o).unwrap(), "true");
    assert_eq!(
        eval_expr("PI", &o).unwrap(),
        format!("{}", std::f64::consts::PI)
    );
    let h: f64 = eval_expr("hasard(0.1, 0.2, 0.3)", &o)
        .unwrap()
        .parse()
        .unwrap();
    assert!((0.0..1.0).contains(&h));
    let f = eval_expr("1 / 0", &o).unwrap_err();
    assert!(
        f.rendered.contains("<expr>:1:5") && f.rendered.contains("division by zero"),
        "{}",
        f.rendered
    );
    assert!(
        eval_expr("sphere(1, 2, 3)", &o)
            .unwrap_err()
            .rendered
            .contains("cannot be used here")
    );
    assert!(
        eval_expr("nosuch(1)", &o)
            .unwrap_err()
            .rendered
            .contains("unknown routine")
    );
    assert!(eval_expr("1 +", &o).is_err());
}

#[test]
#[ignore]
fn show_messages() {
    for src in [
        "var x: real;\nbegin\n  x := 'a' + 1;\n  y := 2\nend.",
        "var g: real;\nfunction bump(x, y, z: real): real;\nbegin g := x; bump := 0 end;\nbegin end.",
        "var i: integer;\nbegin\n  for i := 1 to 3 do i := i div (i - i)\nend.",
        "PROCEDURE PERSCAM( O, I: VECTOR; A : REAL); EXTERN;\nbegin end.",
    ] {
        match run_with(src, &Options::default()) {
            Ok(_) => println!("ok"),
            Err(f) => println!("{}\n-----", f.rendered),
        }
    }
}

#[test]
fn texture_recursion_is_bounded_and_fits_a_small_stack() {
    let src = "
var depth: integer;
function r(n: integer): real;
var a, b: vector; c: reccoul;
begin if n <= 0 then r := 0 else r := 1 + r(n - 1) * 1 end;
function bump(x, y, z: real): real; begin bump := r(depth) end;
var f: fig;
begin f := cube(1); depth := 60; draw f; image; depth := 1000; image end.";
    let m = run(src);
    let ok = m.tex(0).unwrap();
    let deep = m.tex(1).unwrap();
    // 60 nested interpreted calls on a 256 KiB native stack (rayon's threads have 2 MiB).
    let h = std::thread::Builder::new()
        .stack_size(256 * 1024)
        .spawn(move || {
            let mut h = [0.0f32];
            ok.bump(0, &[glam::Vec3::ZERO], &mut h).map(|_| h[0])
        })
        .unwrap()
        .join()
        .unwrap();
    assert_eq!(h, Ok(60.0));
    let mut h = [0.0f32];
    let e = deep.bump(0, &[glam::Vec3::ZERO], &mut h).unwrap_err();
    assert!(e.message().contains("recursion limit of 64"), "{e}");
}

/// The report's program SCENE (Appendix B) ported with only the edits of SPEC §9, driving the
/// project's port of DEBUT_TEX.
const SCENE_PORT: &str = "
PROGRAM      SCENE( INPUT, OUTPUT , fichier);
uses 'debut_tex.stx';

PROCEDURE    AFFType ( Dithering : INTEGER );           EXTERN;
PROCEDURE    ANTIALIAS ( N : INTEGER );                 EXTERN;
PROCEDURE    Debut_PIE;                                EXTERN;
PROCEDURE    INIT_TEXT2(      F : FIG;
                           XMi, XMax, YMi, YMax, ZMi, ZMax : REAL;
                           FUNCTION Bump( X, Y, Z : REAL): REAL ); EXTERN;
PROCEDURE    INIT_TEXT(      F : FIG;
                           XMi, XMax, YMi, YMax, ZMi, ZMax : REAL); EXTERN;
PROCEDURE    ClearMonitor;                            EXTERN;
PROCEDURE    BckColor( H, L, S : REAL);                EXTERN;
PROCEDURE    Diffuse( I:Vector );                     EXTERN;
FUNCTION     INQMAXVIEWPORT : VECTOR;                 EXTERN;
PROCEDURE    MONITOR( NBLigne : INTEGER );             EXTERN;
TRANSFORM    PutColor ( H, L, S : REAL );              EXTERN;
PROCEDURE    PutNameFig( F : FIG; Nom : ALFA );        EXTERN;
PROCEDURE    PERSCAM( O, I, U: VECTOR; A : REAL);      EXTERN;
PROCEDURE    Point( N:Integer; I:Vector; Dir:Vector ); EXTERN;
PROCEDURE    SetRefl( F : FIG; NoFace : INTEGER;
                     WW, NN : REAL);                      EXTERN;
PROCEDURE    Extrema( F: FIG; VAR XMIN, XMAX, YMIN, YMAX, ZMIN, ZMAX :
                     VECTOR ) ;                         EXTERN;
PROCEDURE    CLOSEFILE(VAR FL : FILINTEGER; VAR ERROR : BOOLEAN );
                         EXTERN;
PROCEDURE    READBINFIG(VAR FL : FILINTEGER; VAR FG : FIG); EXTERN;
PROCEDURE    OPENFILE( VAR F: FILINTEGER; NAM : IDENTFILE;
                         KIND: INTEGER ; VAR ERROR : BOOLEAN) ; EXTERN;
PROCEDURE    SetTexture( V : BOOLEAN );                EXTERN;
PROCEDURE    SetTranspa( V : BOOLEAN );                EXTERN;
PROCEDURE    SetModCoul( V : BOOLEAN );                EXTERN;
PROCEDURE    SetFog( V : BOOLEAN );                  EXTERN;

PARAM Diviseur : INTEGER := 0 '+Diviseur (0/(1..32)?)';
PARAM Anti : INTEGER := 1 '+Antialiasing (1..4) ?';
PARAM RepVase : REAL := 2 '+Nombre de répétition (vase)? ';
PARAM w : REAL := 0.5 '+Coefficient de reflexion (vase)(0..1)? ';
PARAM NN : INTEGER := 30 '+Facteur de highlight (vase)(1..200)? ';
PARAM RepTable : REAL := 1 '+Nombre de repetition pour la table? ';
PARAM RepMur : REAL := 1 '+Nombre de repetition pour le mur? ';
VAR
  Oeil          : Vector;
  Repetition   : REAL;
  Erreur        : BOOLEAN;
F1, F2, F3, F4 : Fig;
XMin, Xmax,
YMin, Ymax,
ZMin, Zmax : Vector;
I : INTEGER;

CONST
  Angle = 28.0;

BEGIN
  BCKColor( 0.0, 0.75, 1.0 );
  Surface( TRUE );
  SetTexture( TRUE );
  SetModCoul( TRUE );
  SetFog( TRUE );
  Monitor( 2 );
  CLEARMONITOR;
  Debut_PIE ;
  CLEARMONITOR;
  AffType( Diviseur );
  WRITELN;
  CLEARMONITOR;
  ANTIALIAS( Anti );
  F1 := cylinder(15, 60, 24);
  F2 := box(<<-80, -10, -50>>, <<80, 0, 50>>);
  F3 := grid(<<-150, -10, 100>>, <<300, 0, 0>>, <<0, 200, 0>>, 4, 4);
  F4 := grid(<<-150, -10, -150>>, <<300, 0, 0>>, <<0, 0, 250>>, 4, 4);
  Repetition := RepVase;
  FOR I := 1 TO NbPolygones(F1) DO
    SetRefl( F1, I, W, nn);
  Extrema( F1, Xmin, Xmax, Ymin, Ymax, Zmin, Zmax );
  IF PROJX(XMax) - PROJX(Xmin) = 0 THEN XMax := <<PROJX(XMin) + 1,
                                         PROJX(XMax), ProjX(XMax)>>;
  IF PROJY(YMax) - PROJY(Ymin) = 0 THEN YMax := <<PROJY(YMin),PROJY(YMax)
                                         + 1, ProjY(YMax)>>;
  IF PROJZ(ZMax) - PROJZ(Zmin) = 0 THEN ZMax :=<<PROJZ(ZMin),PROJZ(ZMax),
                                         ProjZ(ZMax)+1>>;
  PutNameFig( F1, 'VASE' );
  INIT_TEXT( F1, PROJX( XMin )/Repetition, PROJX( XMax )/Repetition,
             PROJY( YMin )/Repetition, PROJY( YMax )/Repetition,
             PROJZ( ZMin )/Repetition, PROJZ( ZMax )/Repetition );
  PutNameFig( F2, 'TABLE' );
  Repetition := RepTable;
  Extrema( F2, Xmin, Xmax, Ymin, Ymax, Zmin, Zmax );
  INIT_TEXT( F2, PROJX( XMin )/Repetition, PROJX( XMax )/Repetition,
             PROJY( YMin )/Repetition, PROJY( YMax )/Repetition,
             PROJZ( ZMin )/Repetition, PROJZ( ZMax )/Repetition );
  PutNameFig( F3, 'MURS' );
  Repetition := RepMur;
  Extrema( F3, Xmin, Xmax, Ymin, Ymax, Zmin, Zmax );
  IF PROJZ(ZMax) - PROJZ(Zmin) = 0 THEN ZMax := <<PROJZ(ZMin),
                                         PROJZ(ZMax), ProjZ(ZMax)+1>>;;
  INIT_TEXT( F3, PROJX( XMin )/Repetition, PROJX( XMax )/Repetition,
             PROJY( YMin )/Repetition, PROJY( YMax )/Repetition,
             PROJZ( ZMin )/Repetition, PROJZ( ZMax )/Repetition );
  PutNameFig( F4, 'PLANCHER' );
  Window( << -70, -70>>, << 70, 70>> );
  Viewport( <<0,0>>, INQMAXVIEWPORT );
  Oeil      := << 0, 60,-250>>;
  Perscam( Oeil, << 0, 0, 0>>, <<0,1,0>>, Angle);
  Point( 1, << 0.6, 0.6, 0.6>>, << 160, -280, 90>>);
  Point( 2, << 0.3, 0.3, 0.3>>, << -90, -90, 10>>);
  Diffuse( << 0.3, 0.3, 0.3 >> );
  DRAW F1, F2, F3, F4;
  image;
  ClearMonitor;
  WRITELN( ' Fini' );
end.";

#[test]
fn the_report_scene_runs_with_debut_tex() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..Options::default()
    };
    let p = Program::load_source("scene.stx", SCENE_PORT, &opts)
        .unwrap_or_else(|f| panic!("{}", f.rendered));
    let names: Vec<String> = p.params().iter().map(|p| p.name.to_lowercase()).collect();
    assert!(
        names.contains(&"per_x".to_string()) && names.contains(&"diviseur".to_string()),
        "{names:?}"
    );
    let mut m = Mock::default();
    p.run(&opts, &mut m)
        .unwrap_or_else(|f| panic!("{}", f.rendered));
    assert_eq!(m.lines.last().map(String::as_str), Some(" Fini"));
    let sc = &m.scenes[0];
    assert_eq!(
        sc.figures
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>(),
        ["VASE", "TABLE", "MURS", "PLANCHER"]
    );
    assert!(sc.flags.texture && sc.flags.modcoul && sc.flags.fog);
    assert!(sc.figures[0].refl.iter().all(|r| r.w == 0.5 && r.n == 30.0));
    let tex = m.tex(0).unwrap();
    assert!(tex.has_bump(0) && tex.has_modcoul() && tex.has_fog());
    // The vase's bump is the report's sine grooves: bounded by Fact.
    let pts: Vec<glam::Vec3> = (0..50)
        .map(|i| glam::Vec3::new(i as f32 / 50.0, 0.3, 0.6))
        .collect();
    let mut h = vec![0.0f32; pts.len()];
    tex.bump(0, &pts, &mut h).unwrap();
    assert!(
        h.iter().all(|x| x.abs() <= 0.8 + 1e-5) && h.iter().any(|x| x.abs() > 0.1),
        "{h:?}"
    );
    // The table has no relief; its top (y > 0.99) gets the wood of MODIFCOUL.
    tex.bump(1, &pts, &mut h).unwrap();
    assert!(h.iter().all(|x| *x == 0.0));
    let mut io = [soltex_scene::ModCoulIo {
        old_coord: glam::Vec3::new(0.3, 0.995, 0.4),
        color: glam::Vec3::ONE,
        ..Default::default()
    }];
    tex.modifcoul(1, &mut io).unwrap();
    assert!(io[0].color.x <= 1.0 && io[0].color.x >= 0.0);
    let mut c = [glam::Vec3::ZERO];
    tex.fog(
        glam::Vec3::new(0.0, 60.0, -250.0),
        &[glam::Vec3::new(0.0, 0.0, 0.0)],
        &mut c,
    )
    .unwrap();
    assert!((c[0].x - 0.67).abs() < 1e-5, "{}", c[0]);
}

/// The report's ORANGE (Appendix A-2.3): its extern lines, `INIT_TEXT2` with a local
/// height function, window/viewport and INQMAXVIEWPORT.
const ORANGE_PORT: &str = "
PROGRAM      ORANGE( INPUT, OUTPUT , fichier);
PROCEDURE      AFFType ( Dithering : INTEGER );                      EXTERN;
PROCEDURE      ANTIALIAS ( N : INTEGER );                            EXTERN;
PROCEDURE      INIT_TEXT2(          F : FIG;
                                   XMi, XMax, YMi, YMax, ZMi, ZMax : REAL;
                                   FUNCTION Bump( X, Y, Z : REAL ): REAL ); EXTERN;
PROCEDURE      ClearMonitor;                                         EXTERN;
PROCEDURE      BckColor( H, L, S : REAL);                           EXTERN;
PROCEDURE      Diffuse( I:Vector );                                    EXTERN;
FUNCTION       INQMAXVIEWPORT : VECTOR;                             EXTERN;
PROCEDURE      MONITOR( NBLigne : INTEGER );                         EXTERN;
PROCEDURE      PERSCAM( O, I, U: VECTOR; A : REAL);               EXTERN;
PROCEDURE      Point( N:Integer; I:Vector; Dir:Vector );          EXTERN;
PROCEDURE      Extrema( F: FIG; VAR XMIN, XMAX, YMIN, YMAX,
                        ZMIN, ZMAX : VECTOR ) ;                     EXTERN;
PROCEDURE      CLOSEFILE(VAR FL : FILINTEGER; VAR ERROR : BOOLEAN ); EXTERN;
PROCEDURE      READBINFOG(VAR FL : FILINTEGER; VAR FG : FIG);      EXTERN;
PROCEDURE      OPENFILE( VAR F: FILINTEGER; NAM : IDENTFILE;
                        KIND: INTEGER ; VAR ERROR : BOOLEAN) ; EXTERN;
PROCEDURE      SetTexture( V : BOOLEAN );                           EXTERN;
PROCEDURE      SetModCoul( V : BOOLEAN );                          EXTERN;
PARAM Anti : INTEGER := 2 'antialiasing';
VAR
  Ran           : INTEGER;
  Oeil          : Vector;
  F1            : FIG;
  XMin, Xmax, YMin, Ymax,
  ZMin, Zmax   : Vector;
  Erreur         : BOOLEAN;
CONST
  PI  =  3.1415926;
  PI2 =  6.2831852;
  Angle        =  28.0;
FUNCTION Bump( X, Y, Z : REAL ): REAL;
BEGIN
  Bump := 0.3 * (Hasard(X, Y, Z, 4) - 0.5) + 0.1 * COS(PI2 * 8 * X);
END;
BEGIN
F1 := sphere(40, 48, 24);
PutColor(F1, 150, 0.5, 0.9);
Extrema( F1, XMin, XMax, YMin, YMax, ZMin, ZMax );
ANTIALIAS( Anti );
BCKColor( 0.0, 0.75, 1.0 );
Surface( TRUE );
SetTexture( TRUE );
SetModCoul( FALSE );
INIT_TEXT2( F1, PROJX( XMin )/4, PROJX( XMax )/4,
            PROJY( YMin )/4, PROJY( YMax )/4,
            PROJZ( ZMin )/4, PROJZ( ZMax )/4,
            Bump );
Window( << -45, -45>>, << 45, 45>> );
Viewport( <<0,0>>, INQMAXVIEWPORT );
Oeil      := << 0, 180,-300>>;
Perscam( Oeil, << 0, 0, 0>>, <<0,1,0>>, Angle);
Point( 1, << 0.6, 0.6, 0.6>>, << 160, -320, 90>>);
Diffuse( << 0.5, 0.6, 0.6 >> );
DRAW F1;
image;
ClearMonitor;
WRITELN( ' Fini ' );
end.";

#[test]
fn the_report_orange_runs() {
    let m = run(ORANGE_PORT);
    let sc = &m.scenes[0];
    let f = &sc.figures[0];
    let ts = f.texture.as_ref().unwrap();
    assert_eq!(m.bump_name(0, 0).as_deref(), Some("Bump"));
    assert_eq!(ts.table_size, Some(64));
    assert!((ts.extent.x - 20.0).abs() < 0.1, "{}", ts.extent);
    assert_eq!(sc.settings.antialias, 2);
    assert_eq!(
        sc.camera.viewport,
        Some((glam::Vec2::ZERO, glam::Vec2::ONE))
    );
    assert_eq!(m.lines, vec![" Fini "]);
    let tex = m.tex(0).unwrap();
    let mut h = [0.0f32];
    tex.bump(0, &[glam::Vec3::new(0.0, 0.0, 0.0)], &mut h)
        .unwrap();
    assert!(h[0].abs() <= 0.25, "{}", h[0]);
}

mod no_panic {
    use super::*;
    use proptest::prelude::*;

    const WORDS: &[&str] = &[
        "begin",
        "end",
        "end.",
        ";",
        ":=",
        "var",
        "x",
        "y",
        "f",
        "i",
        ":",
        "real",
        "integer",
        "fig",
        "vector",
        "reccoul",
        "color",
        "alfa",
        "boolean",
        "array[1..3] of real",
        "(",
        ")",
        ",",
        "<<",
        ">>",
        "1",
        "0",
        "2.5",
        "-",
        "+",
        "*",
        "/",
        "div",
        "mod",
        "if",
        "then",
        "else",
        "while",
        "do",
        "for",
        "to",
        "downto",
        "repeat",
        "until",
        "with",
        "function",
        "procedure",
        "extern",
        "transform",
        "const",
        "param",
        "'a'",
        "=",
        "<",
        "[",
        "]",
        ".",
        "x.r",
        "sphere(1, 4, 4)",
        "cube(1)",
        "draw",
        "image",
        "writeln",
        "sqrt",
        "translate",
        "bump",
        "modifcoul",
        "fog",
        "init_text",
        "init_text2",
        "hauteur",
        "true",
        "not",
        "and",
        "uses 'nowhere.stx'",
        "function bump(x, y, z: real): real;",
        "procedure p(var a: real);",
        "p(x)",
        "a[i]",
        "f(f(1))",
    ];

    pub const HEADER: &str = "
var x, y: real; i, k: integer; v: vector; c: reccoul; f, g: fig; a: array[1..3] of real; s: alfa;
function h(p, q, r: real): real; begin if p > 0.5 then h := 1 / (p - 0.75) else h := h(p + 0.3, q, r) end;
function bump(p, q, r: real): real; begin bump := h(p, q, r) * x end;
procedure modifcoul(o, co, n: vector; function hh(p, q, r: real): real; var nom: alfa; var cc: reccoul;
  var t0, t1, m: real; var tr: boolean);
begin with cc.coul do r := hh(projx(o), 0, 0); tr := not tr end;
procedure inc(var z: real); begin z := z + 1 end;";

    const STMTS: &[&str] = &[
        "x := x + 1",
        "x := 1 / x",
        "i := i * 1000000",
        "i := i + 1",
        "k := i div k",
        "k := i mod 3",
        "a[i] := x",
        "x := a[i]",
        "inc(x)",
        "inc(a[2])",
        "inc(c.coul.g)",
        "with c.coul do r := g + 1",
        "with c do w := n",
        "with v do x := y",
        "v := v * x",
        "v := v / x",
        "x := sqrt(x)",
        "x := ln(x)",
        "x := exp(x * 100)",
        "f := sphere(x, 8, 4)",
        "f := cube(x)",
        "g := f",
        "g := copy(f)",
        "draw f",
        "draw f, g",
        "image",
        "clear",
        "translate(f, v)",
        "rotate(f, v, x, <<0, 1, 0>>)",
        "scale(f, x)",
        "scale(f, v)",
        "init_text(f, 0, x, 0, 1, 0, 1)",
        "init_text2(f, 0, 1, 0, 1, 0, 1, h, i)",
        "setrefl(f, i, 1, 1)",
        "putnamefig(f, s)",
        "s := 'VASE'",
        "extrema(f, v, v, v, v, v, v)",
        "i := nbpolygones(f)",
        "f := merge(f, g)",
        "while x < 10 do x := x + 0.5",
        "repeat i := i - 1 until i < 0",
        "for i := 1 to 5 do a[i mod 3 + 1] := i",
        "for k := i downto -2 do x := x - k",
        "if x > 1 then x := 0 else x := 2",
        "writeln(x, v, c.w, s, f)",
        "x := h(x, y, 0)",
        "resolution(i, i)",
        "antialias(i)",
        "perscam(v, <<0,0,0>>, <<0,1,0>>, x)",
        "point(i, v, v)",
        "window(v, <<1, 1>>)",
        "viewport(<<0,0>>, inqmaxviewport)",
        "x := hasard(x, y, x, i)",
        "x := noise(x, y, 0, i)",
        "x := fbm(x, y, 0, i)",
        "randomize(i)",
        "x := random",
        "v := normalize(v)",
        "x := floor(x * 1e30)",
        "i := round(x)",
        "x := pow(x, y)",
        "y := x / 0",
        "i := -i",
    ];

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]
        #[test]
        fn token_soups_never_panic(idx in proptest::collection::vec(0..WORDS.len(), 0..60)) {
            let text: Vec<&str> = idx.iter().map(|&i| WORDS[i]).collect();
            let text = text.join(" ");
            let opts = Options { script_iteration_limit: 1000, ..Options::default() };
            if let Ok(p) = Program::load_source("soup.stx", &text, &opts) {
                let mut m = Mock::default();
                let _ = p.run(&opts, &mut m);
                for i in 0..m.scenes.len() {
                    if let Some(t) = m.tex(i) {
                        let mut h = [0.0f32];
                        let _ = t.bump(0, &[glam::Vec3::splat(0.5)], &mut h);
                        let mut io = [ModCoulIo::default()];
                        let _ = t.modifcoul(0, &mut io);
                        let mut c = [glam::Vec3::ONE];
                        let _ = t.fog(glam::Vec3::ZERO, &[glam::Vec3::ONE], &mut c);
                    }
                }
            }
            let _ = eval_expr(&text, &opts);
        }

        #[test]
        fn statement_soups_never_panic(idx in proptest::collection::vec(0..STMTS.len(), 0..25)) {
            let body: Vec<&str> = idx.iter().map(|&i| STMTS[i]).collect();
            let text = format!("{HEADER}\nbegin\n{}\nend.", body.join(";\n"));
            let opts = Options { script_iteration_limit: 10_000, ..Options::default() };
            let p = Program::load_source("soup.stx", &text, &opts);
            let p = match p { Ok(p) => p, Err(f) => { prop_assert!(!f.rendered.contains("internal error"), "{}", f.rendered); return Ok(()); } };
            let mut m = Mock::default();
            if let Err(f) = p.run(&opts, &mut m) {
                prop_assert!(!f.rendered.contains("internal error"), "{}\n{}", text, f.rendered);
            }
            for (i, sc) in m.scenes.iter().enumerate() {
                if let Some(t) = m.tex(i) {
                    for fi in 0..sc.figures.len().max(1) {
                        let mut h = [0.0f32; 2];
                        let _ = t.bump(fi, &[glam::Vec3::splat(0.5), glam::Vec3::ZERO], &mut h);
                        let mut io = [ModCoulIo::default()];
                        let _ = t.modifcoul(fi, &mut io);
                    }
                }
            }
        }

        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
            let opts = Options { script_iteration_limit: 1000, ..Options::default() };
            if let Ok(p) = Program::load_source("any.stx", &text, &opts) {
                let _ = p.run(&opts, &mut Mock::default());
            }
            let _ = eval_expr(&text, &opts);
        }
    }
}

#[test]
fn soup_header_checks() {
    let text = format!(
        "{}\nbegin x := 0.2; f := cube(1); draw f; image end.",
        no_panic::HEADER
    );
    let m = run(&text);
    let t = m.tex(0).unwrap();
    let mut h = [0.0f32];
    assert!(t.bump(0, &[glam::Vec3::splat(0.5)], &mut h).is_ok());
}

#[test]
fn with_on_a_global_inside_a_texture_function_is_rejected() {
    let e = err(
        "var gc: color;\nprocedure fog(p, o: vector; var cc: color);\nbegin with gc do r := 1 end;\nbegin end.",
    );
    assert!(e.contains("test.stx:3:18") && e.contains("`gc`"), "{e}");
}

#[test]
fn for_loop_variable_changed_in_the_body_still_ends() {
    assert_eq!(
        out(
            "var i, n: integer; begin for i := 1 to 5 do begin i := i + 3; n := n + 1 end; writeln(n) end."
        ),
        vec!["2"]
    );
}

#[test]
#[ignore]
fn bench_interpreted_bump() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..Options::default()
    };
    let p = Program::load_source("scene.stx", SCENE_PORT, &opts).unwrap();
    let mut m = Mock::default();
    p.run(&opts, &mut m).unwrap();
    let tex = m.tex(0).unwrap();
    let pts: Vec<glam::Vec3> = (0..100_000)
        .map(|i| glam::Vec3::new((i % 317) as f32 / 317.0, (i % 101) as f32 / 101.0, 0.3))
        .collect();
    let mut h = vec![0.0f32; pts.len()];
    let t = std::time::Instant::now();
    tex.bump(0, &pts, &mut h).unwrap();
    println!(
        "bump: {:.0} ns/point",
        t.elapsed().as_nanos() as f64 / pts.len() as f64
    );
    let mut io: Vec<ModCoulIo> = pts
        .iter()
        .map(|p| ModCoulIo {
            old_coord: *p + glam::Vec3::Y,
            color: glam::Vec3::ONE,
            ..Default::default()
        })
        .collect();
    let t = std::time::Instant::now();
    tex.modifcoul(1, &mut io).unwrap();
    println!(
        "modifcoul (table wood): {:.0} ns/point",
        t.elapsed().as_nanos() as f64 / pts.len() as f64
    );
}

/// Diagnostics snapshots: a broken scene beside its exact rendered message.
#[test]
fn diagnostic_snapshots() {
    let e = err(
        "var vase: fig;\nbegin\n  vase := sphere(10, 32, 16);\n  putcolor(vase, 'red', 0.5, 1)\nend.",
    );
    assert_eq!(
        e,
        "test.stx:4:3: error: `putcolor` cannot be called with (fig, alfa, real, integer)
  |
4 |   putcolor(vase, 'red', 0.5, 1)
  |   ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
  = note: expected putcolor(fig, real, real, real)
"
    );
    let e = err("var n: integer;\nbegin\n  n := 10 div (n - n)\nend.");
    assert_eq!(
        e,
        "test.stx:3:15: error: division by zero (`div` by 0)
  |
3 |   n := 10 div (n - n)
  |               ^^^^^^^
"
    );
}

#[test]
fn unknown_names_get_a_suggestion() {
    let e = err(
        "var vase: fig;\nbegin vase := sphere(1, 8, 4); putcolr(vase, 0, 0.5, 1); draw vse end.",
    );
    assert!(e.contains("did you mean `putcolor`?"), "{e}");
    assert!(e.contains("did you mean `vase`?"), "{e}");
    assert!(!err("begin zzzzqqq end.").contains("did you mean"));
}

#[test]
fn runtime_errors_show_the_calls_that_led_there() {
    let e = err(
        "function f(x: real): real;\nbegin f := 1 / x end;\nfunction g(x: real): real;\nbegin g := f(x) end;\nbegin writeln(g(0)) end.",
    );
    assert!(e.starts_with("test.stx:2:"), "{e}");
    assert!(
        e.contains("= test.stx:4:") && e.contains("in `f`, called here"),
        "{e}"
    );
    assert!(
        e.contains("= test.stx:5:") && e.contains("in `g`, called here"),
        "{e}"
    );
}

#[test]
fn the_program_lists_what_texture_functions_reach() {
    let src = "
function leaf(x: real): real; begin leaf := x end;
function mid(x: real): real; begin mid := leaf(x) end;
function bump(x, y, z: real): real; begin bump := mid(x) end;
function table(x, y, z: real): real; begin table := 0 end;
procedure unrelated; begin end;
var f: fig;
begin unrelated; f := cube(1); init_text2(f, 0, 1, 0, 1, 0, 1, table) end.";
    let p = Program::load_source("t.stx", src, &Options::default()).unwrap();
    let hir = p.hir();
    let names: Vec<&str> = hir
        .texture_routines
        .iter()
        .map(|&r| hir.routines[r as usize].name.as_str())
        .collect();
    assert_eq!(names, ["leaf", "mid", "bump", "table"]);
    assert_eq!(
        hir.bump.map(|r| hir.routines[r as usize].key.as_str()),
        Some("bump")
    );
}
