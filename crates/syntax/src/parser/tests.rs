//! Unit tests of the parser: one per construct, compared as S-expressions
//! ([`crate::dump`]), plus recovery and depth-cap checks. Knows nothing about rendering.

use super::*;
use crate::dump;

fn ok(src: &str) -> String {
    let (f, d) = parse(FileId(0), src);
    assert!(d.is_empty(), "unexpected diagnostics for {src:?}: {d:#?}");
    dump::file(&f)
}

fn errs(src: &str) -> Vec<String> {
    parse(FileId(0), src)
        .1
        .into_iter()
        .map(|d| d.message)
        .collect()
}

fn ex(src: &str) -> String {
    let (e, d) = parse_expr(FileId(0), src);
    assert!(d.is_empty(), "unexpected diagnostics for {src:?}: {d:#?}");
    dump::expr_string(&e)
}

#[test]
fn precedence() {
    assert_eq!(ex("1 + 2 * 3"), "(+ 1 (* 2 3))");
    assert_eq!(ex("1 - 2 - 3"), "(- (- 1 2) 3)");
    assert_eq!(ex("-a * b"), "(neg (* a b))");
    assert_eq!(ex("-a + b"), "(+ (neg a) b)");
    assert_eq!(ex("a * -b"), "(* a (neg b))");
    assert_eq!(ex("not a and b"), "(and (not a) b)");
    assert_eq!(ex("a or b and c"), "(or a (and b c))");
    assert_eq!(ex("a + b = c * d"), "(= (+ a b) (* c d))");
    assert_eq!(ex("x div 2 mod 3 / 4"), "(/ (mod (div x 2) 3) 4)");
    assert_eq!(ex("(1 + 2) * 3"), "(* (+ 1 2) 3)");
    assert_eq!(ex("a <> b"), "(<> a b)");
    assert_eq!(ex("a <= b"), "(<= a b)");
    assert_eq!(ex("a >= b"), "(>= a b)");
    assert_eq!(ex("+a"), "(pos a)");
}

#[test]
fn relational_does_not_chain() {
    let (_, d) = parse_expr(FileId(0), "a < b < c");
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].message, "comparisons cannot be chained");
}

#[test]
fn primaries_and_postfix() {
    assert_eq!(ex("12"), "12");
    assert_eq!(ex("0.5"), "0.5");
    assert_eq!(ex("1e-3"), "0.001");
    assert_eq!(ex("'l''a'"), "'l''a'");
    assert_eq!(ex("TRUE"), "true");
    assert_eq!(ex("false"), "false");
    assert_eq!(ex("PI"), "PI");
    assert_eq!(ex("f(a, b)"), "(call f a b)");
    assert_eq!(ex("f()"), "(call f)");
    assert_eq!(ex("Couleur.Coul.R"), "(. (. Couleur Coul) R)");
    assert_eq!(ex("p[i + 1].x"), "(. (idx p (+ i 1)) x)");
    assert_eq!(ex("a[b[1]]"), "(idx a (idx b 1))");
}

#[test]
fn vector_literals() {
    assert_eq!(ex("<<0, 0>>"), "<<0 0>>");
    assert_eq!(ex("<< -45, -45>>"), "<<(neg 45) (neg 45)>>");
    assert_eq!(
        ex("<<PROJX(XMin) + 1, PROJX(XMax), ProjX(XMax)>>"),
        "<<(+ (call PROJX XMin) 1) (call PROJX XMax) (call ProjX XMax)>>"
    );
    assert_eq!(
        ex("<<1, 2, 3>> + <<<<1,2>>.x, 0>>"),
        "(+ <<1 2 3>> <<(. <<1 2>> x) 0>>)"
    );
    let (_, d) = parse_expr(FileId(0), "<<1>>");
    assert_eq!(
        d[0].message,
        "a vector literal has 2 or 3 components, not 1"
    );
    let (_, d) = parse_expr(FileId(0), "<<1, 2, 3, 4>>");
    assert_eq!(
        d[0].message,
        "a vector literal has 2 or 3 components, not 4"
    );
}

#[test]
fn parse_expr_rejects_trailing_text() {
    let (_, d) = parse_expr(FileId(0), "1 + 2 3");
    assert_eq!(d.len(), 1);
    assert_eq!(
        d[0].message,
        "expected end of expression, found a number `3`"
    );
    let (e, d) = parse_expr(FileId(0), "");
    assert!(matches!(e.kind, ExprKind::Error));
    assert_eq!(d[0].message, "expected an expression, found end of file");
}

#[test]
fn headers() {
    assert_eq!(
        ok("program Scene(input, output, fichier); begin end."),
        "(program Scene input output fichier)\n(main)\n"
    );
    assert_eq!(ok("PROGRAM p; BEGIN END."), "(program p)\n(main)\n");
    assert_eq!(
        ok("module M(input); var x: real; end."),
        "(module M input)\n(var (x) real)\n"
    );
    assert_eq!(
        errs("program p; end."),
        vec!["`end` without a matching `begin`"]
    );
}

#[test]
fn uses_const_var_param() {
    assert_eq!(
        ok("uses 'a.stx', 'b.stx'; uses 'c.stx';"),
        "(uses 'a.stx')\n(uses 'b.stx')\n(uses 'c.stx')\n"
    );
    assert_eq!(
        ok("const PI = 3.1415926; PI2 = 2 * PI; N: integer = 3;"),
        "(const PI 3.1415926)\n(const PI2 (* 2 PI))\n(const N integer 3)\n"
    );
    assert_eq!(
        ok("var a, b: real; d: vector := <<1, 2>>; c := 1;"),
        "(var (a b) real)\n(var (d) vector := <<1 2>>)\n(:= c 1)\n"
    );
    assert_eq!(
        ok("var c := 1; d: real;"),
        "(var (c) _ := 1)\n(var (d) real)\n"
    );
    assert_eq!(
        ok("param fact: real := 1.0 'relief amplitude'; rep: integer := 2;"),
        "(param fact real 1.0 'relief amplitude')\n(param rep integer 2)\n"
    );
    assert_eq!(
        ok("var p: array[1..6] of vector; q: packed array [ 1..10 ] of char;"),
        "(var (p) (array 1..6 vector))\n(var (q) (array 1..10 char))\n"
    );
    assert_eq!(
        ok("var m: array[0..n - 1] of array[1..2] of real;"),
        "(var (m) (array 0..(- n 1) (array 1..2 real)))\n"
    );
}

#[test]
fn routines() {
    assert_eq!(
        ok("function F(x, y: real; var c: vector): real; begin F := x end;"),
        "(function F ((val x y: real) (var c: vector)): real (begin (:= F x)))\n"
    );
    assert_eq!(ok("procedure P; begin end;"), "(procedure P () (begin))\n");
    assert_eq!(
        ok("procedure P(); begin end;"),
        "(procedure P () (begin))\n"
    );
    assert_eq!(
        ok("PROCEDURE ClearMonitor; EXTERN;"),
        "(procedure ClearMonitor () extern)\n"
    );
    assert_eq!(
        ok("function f: vector; external;"),
        "(function f (): vector extern)\n"
    );
    assert_eq!(
        ok("procedure f(a: real); forward;"),
        "(procedure f ((val a: real)) extern)\n"
    );
    assert_eq!(
        ok("TRANSFORM PutColor ( H, L, S : REAL ); EXTERN;"),
        "(transform PutColor ((val H L S: REAL)) extern)\n"
    );
    assert_eq!(
        ok(
            "procedure m(FUNCTION Hauteur( X, Y, Z : REAL ):REAL; procedure q(a: integer); procedure r); extern;"
        ),
        "(procedure m ((function Hauteur ((val X Y Z: REAL)): REAL) (procedure q ((val a: integer))) (procedure r ())) extern)\n"
    );
    assert_eq!(
        ok(
            "function b(x: real): real; const k = 2; var r: real; function g: real; begin g := 1 end; begin b := k * g end;"
        ),
        "(function b ((val x: real)): real (const k 2) (var (r) real) (function g (): real (begin (:= g 1))) (begin (:= b (* k g))))\n"
    );
}

#[test]
fn routine_signature_errors() {
    assert_eq!(
        errs("function f(x: real); extern;"),
        vec!["expected `:` and the function's result type, found `;`"]
    );
    assert_eq!(
        errs("procedure p: real; extern;"),
        vec!["only a function has a result type"]
    );
}

#[test]
fn statements() {
    assert_eq!(
        ok("x := 1; a.b.c := 2; a[i] := 3; a[i].x := 4;"),
        "(:= x 1)\n(:= (. (. a b) c) 2)\n(:= (idx a i) 3)\n(:= (. (idx a i) x) 4)\n"
    );
    assert_eq!(
        ok("p; p(1, 2); writeln; writeln('a', x)"),
        "(call p)\n(call p 1 2)\n(call writeln)\n(call writeln 'a' x)\n"
    );
    assert_eq!(
        ok("begin x := 1; y := 2 end;"),
        "(begin (:= x 1) (:= y 2))\n"
    );
    assert_eq!(ok("begin end; begin ; end"), "(begin)\n(begin)\n");
    assert_eq!(ok("if a then b else c"), "(if a (call b) (call c))\n");
    assert_eq!(
        ok("if a then if b then c else d"),
        "(if a (if b (call c) (call d)))\n"
    );
    assert_eq!(ok("if a then else c"), "(if a (empty) (call c))\n");
    assert_eq!(
        ok("IF Nom = 'A' THEN x := 1 ELSE IF Nom = 'TABLE' THEN;"),
        "(if (= Nom 'A') (:= x 1) (if (= Nom 'TABLE') (empty)))\n"
    );
    assert_eq!(ok("for i := 1 to n do p(i)"), "(for i 1 to n (call p i))\n");
    assert_eq!(
        ok("FOR i := 10 DOWNTO 1 DO ;"),
        "(for i 10 downto 1 (empty))\n"
    );
    assert_eq!(
        ok("while x < 3 do x := x + 1"),
        "(while (< x 3) (:= x (+ x 1)))\n"
    );
    assert_eq!(
        ok("repeat x := x + 1; y until x > 3"),
        "(repeat ((:= x (+ x 1)) (call y)) (> x 3))\n"
    );
    assert_eq!(ok("repeat until true"), "(repeat () true)\n");
    assert_eq!(
        ok("with c.coul, d do r := 1"),
        "(with ((. c coul) d) (:= r 1))\n"
    );
    assert_eq!(ok("draw F1, F2, F3; draw v"), "(draw F1 F2 F3)\n(draw v)\n");
    assert_eq!(ok("x := 1;; y := 2;"), "(:= x 1)\n(:= y 2)\n");
}

#[test]
fn main_block_versus_compound_statement() {
    assert_eq!(
        ok("begin x := 1 end; begin y := 2 end."),
        "(begin (:= x 1))\n(main (:= y 2))\n"
    );
    assert_eq!(
        ok("x := 1; begin y := 2 end"),
        "(:= x 1)\n(begin (:= y 2))\n"
    );
    assert_eq!(
        errs("begin end. x := 1;"),
        vec!["expected end of file after the final `end.`, found a name `x`"]
    );
}

#[test]
fn declarations_in_any_order_with_statements() {
    assert_eq!(
        ok("x := 1; var y: real; procedure p; begin end; y := 2; const c = 3; begin p end."),
        "(:= x 1)\n(var (y) real)\n(procedure p () (begin))\n(:= y 2)\n(const c 3)\n(main (call p))\n"
    );
}

#[test]
fn case_insensitive_keywords_keep_names_as_written() {
    let (f, d) = parse(FileId(0), "VAR Oeil: Vector; BeGiN OEIL := <<1,2>> End.");
    assert!(d.is_empty());
    let Item::Var(v) = &f.items[0] else {
        panic!("{:?}", f.items)
    };
    assert_eq!(v.names[0].name, "Oeil");
    assert_eq!(v.names[0].key, "oeil");
}

#[test]
fn spans_cover_nodes() {
    let src = "x := f(1, 2) + 3;";
    let (f, d) = parse(FileId(0), src);
    assert!(d.is_empty());
    let Item::Stmt(s) = &f.items[0] else { panic!() };
    assert_eq!(&src[s.span.range()], "x := f(1, 2) + 3");
    let StmtKind::Assign { target, value } = &s.kind else {
        panic!()
    };
    assert_eq!(&src[target.span.range()], "x");
    assert_eq!(&src[value.span.range()], "f(1, 2) + 3");
    let ExprKind::Binary { lhs, .. } = &value.kind else {
        panic!()
    };
    assert_eq!(&src[lhs.span.range()], "f(1, 2)");
    let src = "procedure p(a: real); begin end;";
    let (f, _) = parse(FileId(0), src);
    let Item::Routine(r) = &f.items[0] else {
        panic!()
    };
    assert_eq!(&src[r.span.range()], src);
    assert_eq!(&src[r.sig.params[0].span.range()], "a: real");
    let (e, _) = parse_expr(FileId(0), " (1 + 2) ");
    assert_eq!(e.span.range(), 1..8);
}

#[test]
fn recovery_reports_each_error() {
    let src = "x := ;\ny := 1 +;\nprocedure p(a: ); begin end;\nz := 2;\n";
    let (f, d) = parse(FileId(0), src);
    let msgs: Vec<_> = d.iter().map(|d| d.message.as_str()).collect();
    assert_eq!(
        msgs,
        vec![
            "expected an expression, found `;`",
            "expected an expression, found `;`",
            "expected a type, found `)`",
        ]
    );
    // The statement after the errors is still there.
    assert!(dump::file(&f).contains("(:= z 2)"), "{}", dump::file(&f));
}

#[test]
fn recovery_in_blocks() {
    let src = "begin\n  x := 1\n  y := 2;\n  if then z;\n  w := (3;\nend.";
    let (f, d) = parse(FileId(0), src);
    let msgs: Vec<_> = d.iter().map(|d| d.message.as_str()).collect();
    assert_eq!(
        msgs,
        vec![
            "expected `;` or `end`, found a name `y`",
            "expected an expression, found `then`",
            "expected `)`, found `;`",
        ]
    );
    assert!(f.main.is_some());
    assert_eq!(
        dump::file(&f),
        "(main (:= x 1) (:= y 2) (if <error> (call z)) (:= w 3))\n"
    );
}

#[test]
fn missing_end_recovers_at_next_declaration() {
    let src = "procedure p; begin x := 1;\nprocedure q; begin end;\nbegin q end.";
    let (f, d) = parse(FileId(0), src);
    assert_eq!(d.len(), 1, "{d:#?}");
    assert_eq!(d[0].message, "expected `end`, found `procedure`");
    assert_eq!(f.items.len(), 2);
    assert!(f.main.is_some());
}

#[test]
fn assignment_with_equals_is_diagnosed() {
    assert_eq!(errs("x = 1;"), vec!["expected `:=`, found `=`"]);
    assert_eq!(errs("a.b;"), vec!["expected `:=` after this, found `;`"]);
    assert_eq!(errs("f(1) := 2;"), vec!["cannot assign to this"]);
}

#[test]
fn deep_nesting_is_a_diagnostic() {
    // Run on a small stack to prove the cap really bounds recursion.
    let h = std::thread::Builder::new()
        .stack_size(1 << 20)
        .spawn(|| {
            let mut out = Vec::new();
            for src in [
                "x := ".to_string() + &"(".repeat(100_000),
                "x := ".to_string() + &"-".repeat(100_000) + "1",
                "x := ".to_string() + &"not ".repeat(100_000) + "1",
                "x := 1".to_string() + &" + 1".repeat(100_000),
                "x := a".to_string() + &".b".repeat(100_000),
                "x := a".to_string() + &"[1]".repeat(100_000),
                "x := ".to_string() + &"<<".repeat(100_000),
                "begin ".repeat(100_000),
                "if a then ".repeat(100_000),
                "procedure p(".to_string() + &"procedure q(".repeat(100_000),
                "var a: ".to_string() + &"array[1..2] of ".repeat(100_000),
            ] {
                let (_, d) = parse(FileId(0), &src);
                out.push(
                    d.iter()
                        .any(|d| d.message.starts_with("nesting is too deep")),
                );
            }
            let (_, d) = parse_expr(FileId(0), &"(".repeat(100_000));
            out.push(d.len() == 1 && d[0].message.starts_with("nesting is too deep"));
            out
        })
        .expect("spawn");
    let results = h.join().expect("no stack overflow");
    assert!(results.iter().all(|&b| b), "{results:?}");
}

#[test]
fn deep_nesting_is_one_diagnostic_not_a_cascade() {
    let h = std::thread::Builder::new()
        .stack_size(1 << 20)
        .spawn(|| {
            let mut counts = Vec::new();
            for src in [
                "begin ".repeat(100_000) + "end.",
                "begin ".repeat(100_000) + "x := 1" + &" end".repeat(100_000) + ".",
                "repeat ".repeat(100_000),
                "while a do begin ".repeat(100_000),
                "x := ".to_string() + &"(".repeat(100_000) + "1;",
            ] {
                let (_, d) = parse(FileId(0), &src);
                counts.push(d.len());
            }
            counts
        })
        .expect("spawn");
    let counts = h.join().expect("no stack overflow");
    assert!(counts.iter().all(|&n| n == 1), "{counts:?}");
}

#[test]
fn nesting_below_the_cap_is_fine() {
    let src = "x := ".to_string() + &"(".repeat(100) + "1" + &")".repeat(100) + ";";
    ok(&src);
    let src = "x := 0".to_string() + &" + 1".repeat(200) + ";";
    ok(&src);
}

#[test]
fn lexer_errors_come_through() {
    let (_, d) = parse(FileId(0), "x := 'abc;\ny := 2;");
    assert_eq!(d.len(), 2, "{d:#?}");
    assert_eq!(d[0].message, "unterminated string");
}

#[test]
fn param_only_at_file_level() {
    assert_eq!(
        errs("procedure p; param a: real := 1; begin end;"),
        vec!["`param` declarations are only allowed at file level"]
    );
}

#[test]
fn semicolon_before_else_gets_a_note() {
    for src in ["if a then b; else c;", "begin if a then b; else c end."] {
        let (_, d) = parse(FileId(0), src);
        assert_eq!(d.len(), 1, "{src}: {d:#?}");
        assert!(d[0].notes[0].contains("an `else` must follow"), "{src}");
    }
}

#[test]
fn missing_semicolon_before_extern_is_one_error() {
    let (f, d) = parse(
        FileId(0),
        "procedure p(a: real) extern;\nprocedure q; extern;",
    );
    assert_eq!(d.len(), 1, "{d:#?}");
    assert_eq!(d[0].message, "expected `;`, found a name `extern`");
    assert_eq!(f.items.len(), 2);
}

#[test]
fn stray_token_before_then_or_do_is_one_error_each() {
    let src = "begin\n if a = 'VASE' , then x := 1\n else if a = 'MURS' , then begin y := 2 end\n else if b, then;\n while c ) do z := 3\nend.";
    let (f, d) = parse(FileId(0), src);
    let msgs: Vec<_> = d.iter().map(|d| d.message.as_str()).collect();
    assert_eq!(
        msgs,
        vec![
            "expected `then`, found `,`",
            "expected `then`, found `,`",
            "expected `then`, found `,`",
            "expected `do`, found `)`",
        ]
    );
    assert_eq!(
        dump::file(&f),
        "(main (if (= a 'VASE') (:= x 1) (if (= a 'MURS') (begin (:= y 2)) (if b (empty)))) (while c (:= z 3)))\n"
    );
}

#[test]
fn type_sections_are_one_clear_error() {
    let src = "MODULE M;\nTYPE\n  alfa = PACKED ARRAY [ 1..10 ] OF CHAR;\n  RecCoul = RECORD\n    Coul : Color;\n    W,N : Real;\n  END;\n\nPROCEDURE P; BEGIN END;\nEND.";
    let (f, d) = parse(FileId(0), src);
    assert_eq!(d.len(), 1, "{d:#?}");
    assert_eq!(d[0].message, "`type` sections are not supported");
    assert_eq!(dump::file(&f), "(module M)\n(procedure P () (begin))\n");
    // `type` is still an ordinary name elsewhere.
    assert_eq!(
        ok("type := 1; var type: integer;"),
        "(:= type 1)\n(var (type) integer)\n"
    );
}

#[test]
fn an_extra_end_inside_an_if_chain_is_not_a_cascade() {
    // MZACT as transcribed: an `END;` repeated at a page break cuts the `else if` chain.
    let src = "MODULE M;\nPROCEDURE P;\nBEGIN\n  IF Z < 1 THEN BEGIN\n    R := 1;\n  END;\nEND ELSE IF Z < 2 THEN BEGIN\n  R := 2;\nEND ELSE IF Z < 3 THEN BEGIN\n  R := 3;\nEND ELSE BEGIN\n  R := 4;\nEND;\nEND;\nEND.";
    let (f, d) = parse(FileId(0), src);
    let msgs: Vec<_> = d.iter().map(|d| d.message.as_str()).collect();
    assert_eq!(
        msgs,
        vec![
            "expected `;` after the body of `P`, found `else`",
            "`end` without a matching `begin`"
        ]
    );
    assert!(d[0].notes[0].contains("extra `end`"));
    assert_eq!(f.items.len(), 1);
}
