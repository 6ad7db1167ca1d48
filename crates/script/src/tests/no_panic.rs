//! No panic on generated programs: soups of keywords and statements over a fixed header are
//! checked, run and evaluated; every outcome is a result, never a panic.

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
