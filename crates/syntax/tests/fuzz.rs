//! No input panics, overflows the stack or yields a diagnostic outside the text: arbitrary
//! bytes, soups of real tokens, and pathological nesting (the fuzz-target invariant of SPEC §8,
//! run as property tests). Knows nothing about what the trees mean.

use proptest::prelude::*;
use soltex_syntax::{SourceMap, diag, parse, parse_expr};

/// Parses as a file and as an expression, renders every diagnostic, checks spans.
fn exercise(text: &str) {
    let mut map = SourceMap::new();
    let id = map.add("fuzz.stx", text);
    let text = map.get(id).text.clone();
    let (_, diags) = parse(id, &text);
    let (_, ediags) = parse_expr(id, &text);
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
