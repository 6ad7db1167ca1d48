//! No input panics, overflows the stack or yields a diagnostic outside the text: arbitrary
//! bytes, soups of real tokens, and pathological nesting (the fuzz-target invariant of SPEC §8,
//! run as property tests). Knows nothing about what the trees mean.

use proptest::prelude::*;
use soltex_syntax::ast::*;
use soltex_syntax::{SourceMap, Span, diag, parse, parse_expr};

/// Every node's span, for the invariant that spans are ordered and inside the text.
mod walk {
    use super::*;

    pub fn file(f: &File, out: &mut Vec<Span>) {
        out.push(f.span);
        if let Some(h) = &f.header {
            out.push(h.span);
            out.push(h.name.span);
            out.extend(h.params.iter().map(|i| i.span));
        }
        f.items.iter().for_each(|i| item(i, out));
        if let Some(b) = &f.main {
            block(b, out);
        }
    }

    fn item(i: &Item, out: &mut Vec<Span>) {
        match i {
            Item::Uses { span, .. } => out.push(*span),
            Item::Const(c) => {
                out.extend([c.span, c.name.span]);
                c.ty.iter().for_each(|t| ty(t, out));
                expr(&c.value, out);
            }
            Item::Var(v) => {
                out.push(v.span);
                out.extend(v.names.iter().map(|n| n.span));
                v.ty.iter().for_each(|t| ty(t, out));
                v.init.iter().for_each(|e| expr(e, out));
            }
            Item::Param(p) => {
                out.extend([p.span, p.name.span]);
                ty(&p.ty, out);
                expr(&p.default, out);
            }
            Item::Routine(r) => {
                out.extend([r.span, r.name.span]);
                sig(&r.sig, out);
                if let RoutineBody::Block { decls, body } = &r.body {
                    decls.iter().for_each(|d| item(d, out));
                    block(body, out);
                }
            }
            Item::Stmt(s) => stmt(s, out),
        }
    }

    fn sig(s: &Signature, out: &mut Vec<Span>) {
        for g in &s.params {
            out.push(g.span);
            out.extend(g.names.iter().map(|n| n.span));
            g.ty.iter().for_each(|t| ty(t, out));
            g.sig.iter().for_each(|s| sig(s, out));
        }
        s.ret.iter().for_each(|t| ty(t, out));
    }

    fn ty(t: &TypeExpr, out: &mut Vec<Span>) {
        out.push(t.span());
        if let TypeExpr::Array { lo, hi, elem, .. } = t {
            expr(lo, out);
            expr(hi, out);
            ty(elem, out);
        }
    }

    fn block(b: &Block, out: &mut Vec<Span>) {
        out.push(b.span);
        b.stmts.iter().for_each(|s| stmt(s, out));
    }

    fn stmt(s: &Stmt, out: &mut Vec<Span>) {
        out.push(s.span);
        match &s.kind {
            StmtKind::Empty => {}
            StmtKind::Assign { target, value } => {
                expr(target, out);
                expr(value, out);
            }
            StmtKind::Call { callee, args } => {
                out.push(callee.span);
                args.iter().for_each(|a| expr(a, out));
            }
            StmtKind::Block(b) => block(b, out),
            StmtKind::If {
                cond,
                then_branch,
                else_branch,
            } => {
                expr(cond, out);
                stmt(then_branch, out);
                else_branch.iter().for_each(|e| stmt(e, out));
            }
            StmtKind::For {
                var,
                from,
                to,
                body,
                ..
            } => {
                out.push(var.span);
                expr(from, out);
                expr(to, out);
                stmt(body, out);
            }
            StmtKind::While { cond, body } => {
                expr(cond, out);
                stmt(body, out);
            }
            StmtKind::Repeat { body, cond } => {
                body.iter().for_each(|s| stmt(s, out));
                expr(cond, out);
            }
            StmtKind::With { records, body } => {
                records.iter().for_each(|r| expr(r, out));
                stmt(body, out);
            }
            StmtKind::Draw(fs) => fs.iter().for_each(|f| expr(f, out)),
        }
    }

    pub fn expr(e: &Expr, out: &mut Vec<Span>) {
        out.push(e.span);
        match &e.kind {
            ExprKind::Vector(cs) => cs.iter().for_each(|c| expr(c, out)),
            ExprKind::Name(i) => out.push(i.span),
            ExprKind::Call { callee, args } => {
                out.push(callee.span);
                args.iter().for_each(|a| expr(a, out));
            }
            ExprKind::Field { base, field } => {
                expr(base, out);
                out.push(field.span);
            }
            ExprKind::Index { base, index } => {
                expr(base, out);
                expr(index, out);
            }
            ExprKind::Unary { operand, .. } => expr(operand, out),
            ExprKind::Binary { lhs, rhs, .. } => {
                expr(lhs, out);
                expr(rhs, out);
            }
            _ => {}
        }
    }
}

/// Parses as a file and as an expression, renders every diagnostic, checks spans.
fn exercise(text: &str) {
    let mut map = SourceMap::new();
    let id = map.add("fuzz.stx", text);
    let text = map.get(id).text.clone();
    let (tree, diags) = parse(id, &text);
    let (e, ediags) = parse_expr(id, &text);
    let mut spans = Vec::new();
    walk::file(&tree, &mut spans);
    walk::expr(&e, &mut spans);
    for s in spans {
        assert!(
            s.start <= s.end && text.get(s.range()).is_some(),
            "node span {s:?} bad in {text:?}"
        );
    }
    for d in diags.iter().chain(&ediags) {
        for l in &d.labels {
            assert!(
                text.get(l.span.range()).is_some(),
                "span {:?} outside or inside a char of {text:?}",
                l.span
            );
        }
        let r = diag::render(&map, d, false);
        assert!(r.contains("error"));
    }
}

const TOKENS: &[&str] = &[
    "begin",
    "end",
    "end.",
    "program",
    "module",
    "uses",
    "const",
    "var",
    "param",
    "function",
    "procedure",
    "transform",
    "extern",
    "forward",
    "if",
    "then",
    "else",
    "for",
    "to",
    "downto",
    "do",
    "while",
    "repeat",
    "until",
    "with",
    "draw",
    "array",
    "packed",
    "of",
    "div",
    "mod",
    "and",
    "or",
    "not",
    "true",
    "false",
    "x",
    "Y",
    "f",
    "real",
    "vector",
    "0",
    "12",
    "0.5",
    "1e-3",
    "1..10",
    "'s'",
    "'",
    "''",
    "<<",
    ">>",
    ":=",
    "<=",
    ">=",
    "<>",
    "..",
    ".",
    ",",
    ";",
    ":",
    "(",
    ")",
    "[",
    "]",
    "+",
    "-",
    "*",
    "/",
    "=",
    "<",
    ">",
    "{",
    "}",
    "(*",
    "*)",
    "//",
    "\n",
    "@",
    "é",
    "\u{feff}",
];

fn soup() -> impl Strategy<Value = String> {
    prop::collection::vec((0..TOKENS.len(), any::<bool>()), 0..200).prop_map(|v| {
        let mut s = String::new();
        for (i, space) in v {
            s.push_str(TOKENS[i]);
            if space {
                s.push(' ');
            }
        }
        s
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        exercise(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn arbitrary_strings(s in "\\PC{0,300}") {
        exercise(&s);
    }

    #[test]
    fn token_soups(s in soup()) {
        exercise(&s);
    }

    /// A valid program with one token replaced still parses without panicking, and the
    /// untouched program parses clean.
    #[test]
    fn mutated_program(at in 0usize..60, with in 0..TOKENS.len()) {
        let good = "program p; var a: real; b: array[1..3] of vector;\n\
                    function f(x: real; var y: vector): real; begin f := x * 2 end;\n\
                    begin a := f(1, b[1]); if a > 1 then draw a else repeat a := a - 1 until a < 0 end.";
        let (_, d) = parse(soltex_syntax::FileId(0), good);
        prop_assert!(d.is_empty());
        let mut words: Vec<&str> = good.split(' ').collect();
        let i = at % words.len();
        words[i] = TOKENS[with];
        exercise(&words.join(" "));
    }
}

/// Deep nesting of every recursive construct, on a thread with a small stack.
#[test]
fn deep_nesting_never_overflows() {
    let cases: Vec<String> = vec![
        "(".repeat(100_000),
        "x := ".to_string() + &"(".repeat(100_000),
        "x := ".to_string() + &"f(".repeat(100_000),
        "x := ".to_string() + &"<<".repeat(100_000),
        "x := ".to_string() + &"[".repeat(100_000),
        "x := a".to_string() + &"[i".repeat(100_000),
        "begin ".repeat(100_000),
        "repeat ".repeat(100_000),
        "while x do ".repeat(100_000),
        "for i := 1 to 2 do ".repeat(100_000),
        "with a do ".repeat(100_000),
        "if x then if y then ".repeat(50_000),
        "x := ".to_string() + &"- not + ".repeat(50_000),
        "x := 1".to_string() + &" * 2 + 3".repeat(50_000),
        "function f(".to_string() + &"function g(".repeat(100_000),
        "var a: ".to_string() + &"packed array[1..2] of ".repeat(100_000),
        "begin x := (".repeat(30_000),
    ];
    let h = std::thread::Builder::new()
        .stack_size(1 << 20)
        .spawn(move || {
            for c in &cases {
                let (_, d) = parse(soltex_syntax::FileId(0), c);
                assert!(!d.is_empty(), "{}", &c[..40]);
                assert!(d.len() <= 101, "{} diagnostics for {}", d.len(), &c[..40]);
            }
        })
        .expect("spawn");
    h.join().expect("no panic and no stack overflow");
}
