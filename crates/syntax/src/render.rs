//! Renders a [`Diagnostic`] to text: `file:line:col: error: message`, the source line, a caret
//! under the primary span, then secondary labels and notes. Knows nothing about how the
//! diagnostic arose.
//!
//! Hand-written rather than through `codespan-reporting`: codespan's rich style puts the
//! location on a second line (`┌─ file:line:col`) and its short style drops the snippet, while
//! soltex's contract (SPEC §8, tests) is the one-line `file:line:col: error: message` header
//! *followed by* the snippet, as compilers in the gcc tradition print it:
//!
//! ```text
//! scene.stx:3:5: error: unknown name `foo`
//!   |
//! 3 |   foo := 1;
//!   |   ^^^ not declared
//!   = note: …
//! ```
//!
//! Lines and columns are 1-based, columns in characters. Output is deterministic; colour (ANSI)
//! only when asked for.

use crate::diag::{Diagnostic, Label, Severity};
use crate::span::{SourceFile, SourceMap};
use std::fmt::Write;

struct Style {
    on: bool,
}

impl Style {
    fn paint(&self, code: &str, s: &str) -> String {
        if self.on {
            format!("\x1b[{code}m{s}\x1b[0m")
        } else {
            s.to_string()
        }
    }
}

/// Where a label lands: its line, 1-based column and caret width, in characters.
struct Place<'a> {
    file: &'a SourceFile,
    line: usize,
    col: usize,
    width: usize,
}

fn place<'a>(map: &'a SourceMap, label: &Label) -> Option<Place<'a>> {
    let file = map.files().get(label.span.file.0 as usize)?;
    let start = (label.span.start as usize).min(file.text.len());
    let end = (label.span.end as usize).clamp(start, file.text.len());
    let (mut line, mut col) = file.line_col(start);
    // An error at the very end of a file that ends with a newline is shown at the end of
    // the last non-empty line, where the missing text belongs.
    if start == file.text.len() && line > 1 && file.line_text(line).is_empty() {
        line -= 1;
        col = file.line_text(line).chars().count() + 1;
    }
    let (end_line, end_col) = file.line_col(end);
    let width = if end_line == line {
        end_col.saturating_sub(col).max(1)
    } else {
        // A span over several lines: underline to the end of its first line.
        (file.line_text(line).chars().count() + 1)
            .saturating_sub(col)
            .max(1)
    };
    Some(Place {
        file,
        line,
        col,
        width,
    })
}

/// The source line as shown: control characters other than tab become U+FFFD so that input
/// cannot drive the terminal (one character for one, so columns still line up).
fn shown_line(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() && c != '\t' {
                '\u{fffd}'
            } else {
                c
            }
        })
        .collect()
}

/// Longest source line shown whole; a longer one is cut to a window around the caret.
const MAX_LINE: usize = 160;
const WINDOW_BEFORE: usize = 60;
const WINDOW: usize = 120;

/// The line as shown (see [`shown_line`]; cut to a window with `…` when very long), the blank
/// lead up to the caret (tabs kept so the caret lines up), and the caret width.
fn window(line: &str, col: usize, width: usize) -> (String, String, usize) {
    let chars: Vec<char> = shown_line(line).chars().collect();
    let at = (col - 1).min(chars.len());
    let (lo, hi) = if chars.len() > MAX_LINE {
        let lo = at.saturating_sub(WINDOW_BEFORE);
        (lo, (lo + WINDOW).min(chars.len()))
    } else {
        (0, chars.len())
    };
    let mut text = String::new();
    let mut lead = String::new();
    if lo > 0 {
        text.push('…');
        lead.push(' ');
    }
    text.extend(&chars[lo..hi]);
    if hi < chars.len() {
        text.push('…');
    }
    lead.extend(
        chars[lo..at]
            .iter()
            .map(|&c| if c == '\t' { '\t' } else { ' ' }),
    );
    let width = if hi < chars.len() {
        width.min(hi - at).max(1)
    } else {
        width
    };
    (text, lead, width)
}

/// Renders one diagnostic. `color` adds ANSI colours (never in tests or when piped).
pub fn render(map: &SourceMap, d: &Diagnostic, color: bool) -> String {
    let st = Style { on: color };
    let (sev, sev_code) = match d.severity {
        Severity::Error => ("error", "1;31"),
        Severity::Warning => ("warning", "1;33"),
    };
    let places: Vec<Option<Place>> = d.labels.iter().map(|l| place(map, l)).collect();
    let gutter_w = places
        .iter()
        .flatten()
        .map(|p| p.line.to_string().len())
        .max()
        .unwrap_or(1);
    let pad = " ".repeat(gutter_w);
    let bar = st.paint("1;34", "|");

    let mut out = String::new();
    let head = format!("{}: {}", st.paint(sev_code, sev), st.paint("1", &d.message));
    match places.first() {
        Some(Some(p)) => {
            let _ = writeln!(out, "{}:{}:{}: {head}", p.file.name, p.line, p.col);
        }
        _ => {
            let _ = writeln!(out, "{head}");
        }
    }
    for (i, (label, p)) in d.labels.iter().zip(&places).enumerate() {
        let Some(p) = p else { continue };
        if i > 0 {
            let _ = writeln!(
                out,
                "{pad} {} {}:{}:{}",
                st.paint("1;34", "="),
                p.file.name,
                p.line,
                p.col
            );
        }
        let (text, lead, width) = window(p.file.line_text(p.line), p.col, p.width);
        let (mark, code) = if i == 0 {
            ("^", sev_code)
        } else {
            ("-", "1;34")
        };
        let _ = writeln!(out, "{pad} {bar}");
        let _ = writeln!(
            out,
            "{} {bar} {text}",
            st.paint("1;34", &format!("{:>gutter_w$}", p.line))
        );
        let mut caret = format!("{pad} {bar} {lead}{}", st.paint(code, &mark.repeat(width)));
        if !label.message.is_empty() {
            caret.push(' ');
            caret.push_str(&st.paint(code, &label.message));
        }
        let _ = writeln!(out, "{caret}");
    }
    for n in &d.notes {
        let _ = writeln!(out, "{pad} {} {n}", st.paint("1;34", "= note:"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::span::Span;

    fn one(text: &str, start: usize, end: usize, msg: &str) -> (SourceMap, Diagnostic) {
        let mut map = SourceMap::new();
        let f = map.add("scene.stx", text);
        (map, Diagnostic::error(msg, Span::new(f, start, end)))
    }

    #[test]
    fn the_contract_shape() {
        let text = "var x: real;\n\n  foo := 1;\n";
        let (map, d) = one(text, 16, 19, "unknown name `foo`");
        let d = d
            .with_primary_text("not declared")
            .with_note("names are declared with `var`");
        assert_eq!(
            render(&map, &d, false),
            "scene.stx:3:3: error: unknown name `foo`\n  |\n3 |   foo := 1;\n  |   ^^^ not declared\n  = note: names are declared with `var`\n"
        );
    }

    #[test]
    fn secondary_labels_and_wide_gutters() {
        let text = "a\n".repeat(11) + "bb := 1;\n";
        let (map, d) = one(&text, 22, 24, "msg");
        let d = d.with_label(Span::new(FileId0, 0, 1), "first seen here");
        assert_eq!(
            render(&map, &d, false),
            "scene.stx:12:1: error: msg\n   |\n12 | bb := 1;\n   | ^^\n   = scene.stx:1:1\n   |\n 1 | a\n   | - first seen here\n"
        );
    }

    #[allow(non_upper_case_globals)]
    const FileId0: crate::span::FileId = crate::span::FileId(0);

    #[test]
    fn columns_are_characters_and_tabs_are_kept() {
        let text = "\tété := x;";
        // `x` is at byte 10, character 9.
        let (map, d) = one(text, 10, 11, "m");
        assert_eq!(
            render(&map, &d, false),
            "scene.stx:1:9: error: m\n  |\n1 | \tété := x;\n  | \t       ^\n"
        );
    }

    #[test]
    fn end_of_file_points_after_the_last_text() {
        let text = "begin\n  x := 1\n";
        let (map, d) = one(
            text,
            text.len(),
            text.len(),
            "expected `end`, found end of file",
        );
        assert_eq!(
            render(&map, &d, false),
            "scene.stx:2:9: error: expected `end`, found end of file\n  |\n2 |   x := 1\n  |         ^\n"
        );
    }

    #[test]
    fn multi_line_span_underlines_its_first_line() {
        let (map, d) = one("ab\ncd", 1, 4, "m");
        assert_eq!(
            render(&map, &d, false),
            "scene.stx:1:2: error: m\n  |\n1 | ab\n  |  ^\n"
        );
    }

    #[test]
    fn long_lines_are_cut_around_the_caret() {
        let text = "x".repeat(1000) + "@" + &"y".repeat(1000);
        let (map, d) = one(&text, 1000, 1001, "m");
        let r = render(&map, &d, false);
        let want_line = format!("1 | …{}@{}…\n", "x".repeat(60), "y".repeat(59));
        let want_caret = format!("  | {}^\n", " ".repeat(61));
        assert!(r.starts_with("scene.stx:1:1001: error: m\n"), "{r}");
        assert!(r.contains(&want_line), "{r}");
        assert!(r.ends_with(&want_caret), "{r}");
        assert!(r.len() < 400);
    }

    #[test]
    fn control_characters_are_not_echoed() {
        let (map, d) = one("a\x1b[31m b", 0, 1, "m");
        assert!(!render(&map, &d, false).contains('\x1b'));
    }

    #[test]
    fn unknown_file_is_not_a_panic() {
        let map = SourceMap::new();
        let d = Diagnostic::error("m", Span::new(crate::span::FileId(7), 0, 1)).with_note("n");
        assert_eq!(render(&map, &d, false), "error: m\n  = note: n\n");
    }

    #[test]
    fn colour_only_when_asked() {
        let (map, d) = one("x", 0, 1, "m");
        assert!(!render(&map, &d, false).contains('\x1b'));
        let c = render(&map, &d, true);
        assert!(c.contains("\x1b[1;31merror\x1b[0m"));
        assert!(c.starts_with("scene.stx:1:1: "));
    }
}
