//! The language on real scene text: statements, parameters, `with`, arrays, constants, built-ins,
//! limits, type errors, `eval`, `show` and the exact messages of errors.

use super::*;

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
