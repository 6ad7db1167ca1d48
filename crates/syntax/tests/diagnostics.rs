//! Diagnostics snapshot tests: a broken scene and the exact rendered message beside it
//! (naga's `tests/wgsl_errors.rs`). Knows nothing about checking or running scenes.

use soltex_syntax::{SourceMap, diag, parse};

fn check(src: &str) -> String {
    let mut map = SourceMap::new();
    let id = map.add("scene.stx", src);
    let (_, diags) = parse(id, &map.get(id).text);
    diags
        .iter()
        .map(|d| diag::render(&map, d, false))
        .collect::<Vec<_>>()
        .join("\n")
}

#[track_caller]
fn assert_diag(src: &str, want: &str) {
    let got = check(src);
    assert_eq!(got, want, "\n--- got ---\n{got}\n--- want ---\n{want}");
}

#[test]
fn missing_semicolon_between_statements() {
    assert_diag(
        r#"begin
  x := 1
  y := 2
end.
"#,
        r#"scene.stx:2:9: error: expected `;` or `end`, found a name `y`
  |
2 |   x := 1
  |         ^ a `;` may be missing here
  = scene.stx:3:3
  |
3 |   y := 2
  |   - the next statement starts here
"#,
    );
}

#[test]
fn unterminated_string() {
    assert_diag(
        r#"x := 'abc;
"#,
        r#"scene.stx:1:6: error: unterminated string
  |
1 | x := 'abc;
  |      ^^^^^ this string has no closing quote on its line
  = note: a quote inside a string is written twice: 'l''orange'
"#,
    );
}

#[test]
fn ocr_comma_before_then() {
    assert_diag(
        r#"function b(x, y, z: real; nom: alfa): real;
begin
  if Nom = 'VASE' , then b := 1
end;
"#,
        r#"scene.stx:3:19: error: expected `then`, found `,`
  |
3 |   if Nom = 'VASE' , then b := 1
  |                   ^
"#,
    );
}

#[test]
fn equals_instead_of_assign() {
    assert_diag(
        r#"if x = 1 then y = 2;
"#,
        r#"scene.stx:1:17: error: expected `:=`, found `=`
  |
1 | if x = 1 then y = 2;
  |                 ^ assignment is written `:=`
"#,
    );
}

#[test]
fn stray_character_is_not_echoed() {
    assert_diag(
        r#"x := 1 @ 2;
"#,
        r#"scene.stx:1:8: error: unexpected character `@`
  |
1 | x := 1 @ 2;
  |        ^
"#,
    );
}

#[test]
fn unterminated_comment() {
    assert_diag(
        r#"{ a comment
x := 1;
"#,
        r#"scene.stx:1:1: error: unterminated comment: `{` has no closing `}`
  |
1 | { a comment
  | ^ comment starts here
  = note: everything after it is part of the comment
"#,
    );
}

#[test]
fn three_errors_three_diagnostics() {
    assert_diag(
        r#"x := ;
y := (1 + 2;
procedure p(a: ); begin end;
"#,
        r#"scene.stx:1:6: error: expected an expression, found `;`
  |
1 | x := ;
  |      ^

scene.stx:2:12: error: expected `)`, found `;`
  |
2 | y := (1 + 2;
  |            ^

scene.stx:3:16: error: expected a type, found `)`
  |
3 | procedure p(a: ); begin end;
  |                ^
"#,
    );
}

#[test]
fn missing_end_at_eof() {
    assert_diag(
        r#"begin
  x := 1;
"#,
        r#"scene.stx:2:10: error: expected `end`, found end of file
  |
2 |   x := 1;
  |          ^
"#,
    );
}

#[test]
fn vector_literal_arity() {
    assert_diag(
        r#"var v: vector;
v := <<1, 2, 3, 4>>;
"#,
        r#"scene.stx:2:6: error: a vector literal has 2 or 3 components, not 4
  |
2 | v := <<1, 2, 3, 4>>;
  |      ^^^^^^^^^^^^^^
"#,
    );
}

#[test]
fn chained_comparison() {
    assert_diag(
        r#"x := a < b < c;
"#,
        r#"scene.stx:1:12: error: comparisons cannot be chained
  |
1 | x := a < b < c;
  |            ^
  = note: use parentheses and `and`: (a < b) and (b < c)
"#,
    );
}

#[test]
fn procedure_with_result_type() {
    assert_diag(
        r#"procedure p: real; extern;
"#,
        r#"scene.stx:1:12: error: only a function has a result type
  |
1 | procedure p: real; extern;
  |            ^
"#,
    );
}

#[test]
fn program_without_final_dot() {
    assert_diag(
        r#"program p;
begin
end
"#,
        r#"scene.stx:3:4: error: expected `.` after the main block's `end`
  |
3 | end
  |    ^
  = note: a program ends with `end.`
"#,
    );
}

#[test]
fn type_section() {
    assert_diag(
        r#"MODULE M;
TYPE
  RecCoul = RECORD
    Coul : Color;
  END;
PROCEDURE P; BEGIN END;
END.
"#,
        r#"scene.stx:2:1: error: `type` sections are not supported
  |
2 | TYPE
  | ^^^^ delete this section
  = note: the report's record types are built in: `color` (r, g, b), `reccoul` (coul: color; w, n: real), `alfa`; files are read with `load(...)`
"#,
    );
}

#[test]
fn extra_end_before_else() {
    assert_diag(
        r#"procedure p;
begin
  if z < 1 then begin
    r := 1;
  end;
end else begin
  r := 2;
end;
end;
"#,
        r#"scene.stx:6:4: error: expected `;` after the body of `p`, found `else`
  |
6 | end else begin
  |    ^
  = note: an `else` must follow its `if … then` statement directly: look for a `;` or an extra `end` before it (`if c then s1 else s2`)

scene.stx:9:1: error: `end` without a matching `begin`
  |
9 | end;
  | ^^^
"#,
    );
}
