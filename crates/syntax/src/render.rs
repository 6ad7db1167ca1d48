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
//! Lines and columns are 1-based, columns in characters. Output is deterministic; colour (ANSI
//! sequences from `anstyle`) only when asked for, by the caller or process-wide
//! ([`crate::diag::set_color`]).
//!
//! Everything shown is bounded and inert, whatever the scene (SECURITY.md, "Diagnostics"):
//! control and bidi characters are escaped ([`needs_escape`], `\u{202e}`) in source lines,
//! messages and file names; a long source line is cut to a window around the caret, a long
//! word of a message (an identifier, a number, a path) or a long message with `…`, widths
//! counted in shown characters so the caret stays under its text; [`render_all`] shows the
//! first [`MAX_SHOWN`] diagnostics and sums up the rest. Rendering is linear in the lines it
//! quotes and looks at nothing else.

use crate::diag::{Diagnostic, Label, Severity};
use crate::span::{SourceFile, SourceMap};
use std::fmt::Write;

use anstyle::{AnsiColor, Style as Ansi};

/// The styles of a rendered diagnostic (`anstyle`'s ANSI sequences; none when colour is off).
const BOLD: Ansi = Ansi::new().bold();
pub(crate) const RED: Ansi = BOLD.fg_color(Some(anstyle::Color::Ansi(AnsiColor::Red)));
pub(crate) const YELLOW: Ansi = BOLD.fg_color(Some(anstyle::Color::Ansi(AnsiColor::Yellow)));
const BLUE: Ansi = BOLD.fg_color(Some(anstyle::Color::Ansi(AnsiColor::Blue)));

struct Style {
    on: bool,
}

impl Style {
    fn paint(&self, style: Ansi, s: &str) -> String {
        if self.on {
            format!("{style}{s}{style:#}")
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
    // Offsets inside a character (a span not made by the lexer) move back to its start.
    let floor = |i: usize| {
        let i = i.min(file.text.len());
        (0..=i)
            .rev()
            .find(|&j| file.text.is_char_boundary(j))
            .unwrap_or(0)
    };
    let start = floor(label.span.start as usize);
    let end = floor(label.span.end as usize).max(start);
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

/// Whether a character is shown escaped (`\u{202e}`) rather than raw, in quoted source lines
/// and in messages: C0 and C1 controls and DEL (they drive terminals), the bidirectional
/// embeddings, overrides and isolates U+202A–U+202E and U+2066–U+2069 and the marks U+200E,
/// U+200F, U+061C (they reorder what is shown, "Trojan Source"), and the line and paragraph
/// separators U+2028, U+2029 (they break lines). A tab is kept in source lines only.
pub fn needs_escape(c: char) -> bool {
    c.is_control()
        || matches!(
            c,
            '\u{202a}'..='\u{202e}'
                | '\u{2066}'..='\u{2069}'
                | '\u{200e}'
                | '\u{200f}'
                | '\u{061c}'
                | '\u{2028}'
                | '\u{2029}'
        )
}

/// How many characters `c` takes once shown in a source line (a tab is kept, as one).
fn shown_width(c: char) -> usize {
    if c == '\t' { 1 } else { escaped_width(c) }
}

/// How many characters `c` takes once shown in a message (everything escaped).
fn escaped_width(c: char) -> usize {
    if needs_escape(c) {
        // `\u{` + hex digits + `}`
        let digits = (32 - (c as u32 | 1).leading_zeros()).div_ceil(4) as usize;
        4 + digits
    } else {
        1
    }
}

fn push_shown(out: &mut String, c: char, keep_tab: bool) {
    if (keep_tab && c == '\t') || !needs_escape(c) {
        out.push(c);
    } else {
        let _ = write!(out, "\\u{{{:x}}}", c as u32);
    }
}

/// `text` with every character of [`needs_escape`] written `\u{…}` (tabs too).
pub fn escape(text: &str) -> std::borrow::Cow<'_, str> {
    if !text.chars().any(needs_escape) {
        return text.into();
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        push_shown(&mut out, c, false);
    }
    out.into()
}

/// At most `max` characters of `text`, with `…` in place of the rest (not escaped: pair it
/// with [`escape`] or leave that to [`render`]). For messages that name user text:
/// `format!("unknown name `{}`", clip(name, 40))`.
pub fn clip(text: &str, max: usize) -> std::borrow::Cow<'_, str> {
    match text.char_indices().nth(max) {
        None => text.into(),
        Some((i, _)) => format!("{}…", &text[..i]).into(),
    }
}

/// Longest run of non-blank characters a rendered message keeps (an identifier, a path, a
/// number), and the longest message line; past them the text is cut with `…`.
pub const MAX_WORD: usize = 100;
pub const MAX_MESSAGE: usize = 600;

/// A message, label or note as shown: escaped ([`needs_escape`]), each run of non-blank
/// characters longer than [`MAX_WORD`] cut with `…` (keeping its closing punctuation, so
/// `` `aaa…` `` still closes), the whole cut at [`MAX_MESSAGE`] characters.
fn shown_message(text: &str) -> String {
    let mut out = String::new();
    // Shown characters so far (an escape counts for all of its characters).
    let mut count = 0;
    let mut rest = text;
    while !rest.is_empty() {
        // Words are split at ASCII blanks (a byte search; other blanks are escaped anyway).
        let bytes = rest.as_bytes();
        let blank = bytes
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .unwrap_or(rest.len());
        let word_len = bytes[blank..]
            .iter()
            .position(u8::is_ascii_whitespace)
            .unwrap_or(rest.len() - blank);
        let (gap, word) = (&rest[..blank], &rest[blank..blank + word_len]);
        rest = &rest[blank + word_len..];
        for c in gap.chars() {
            if count >= MAX_MESSAGE {
                out.push('…');
                return out;
            }
            // Blanks other than a space are escaped too (a tab, a line feed).
            push_shown(&mut out, c, false);
            count += escaped_width(c);
        }
        let mut width = 0;
        let mut kept = word.len();
        for (i, c) in word.char_indices() {
            if width + escaped_width(c) > MAX_WORD {
                kept = i;
                break;
            }
            width += escaped_width(c);
        }
        for c in word[..kept].chars() {
            push_shown(&mut out, c, false);
        }
        count += width;
        if kept < word.len() {
            // Keep the word's closing punctuation (at most 3 characters): `…`, '…', (…).
            let tail = word
                .char_indices()
                .rev()
                .take(3)
                .take_while(|(_, c)| c.is_ascii_punctuation())
                .last()
                .map_or(word.len(), |(i, _)| i.max(kept));
            out.push('…');
            out.push_str(&word[tail..]);
            count += 1 + word.len() - tail;
        }
        if count >= MAX_MESSAGE && !rest.is_empty() {
            out.push('…');
            return out;
        }
    }
    out
}

/// Longest source line shown whole, in shown characters; a longer one is cut to a window of
/// [`WINDOW`] around the caret, [`WINDOW_BEFORE`] of them before it.
const MAX_LINE: usize = 160;
const WINDOW_BEFORE: usize = 60;
const WINDOW: usize = 120;

/// The line as shown (escaped, see [`needs_escape`]; cut to a window with `…` when very
/// long), the blank lead up to the caret (tabs kept so the caret lines up), and the caret
/// width, all in shown characters, so the caret stays under its text however the line was
/// escaped or cut. Linear in the line's length.
fn window(line: &str, col: usize, width: usize) -> (String, String, usize) {
    // Whether the line is too long to show whole: looks at most at MAX_LINE + 1 characters.
    let mut total = 0;
    let long = line.chars().any(|c| {
        total += shown_width(c);
        total > MAX_LINE
    });
    // Byte offsets from here on: the caret's, and the window's `lo..hi`.
    let at = line
        .char_indices()
        .nth(col - 1)
        .map_or(line.len(), |(i, _)| i);
    let (lo, hi) = if long {
        let mut lo = at;
        let mut before = 0;
        for (i, c) in line[..at].char_indices().rev() {
            before += shown_width(c);
            if before > WINDOW_BEFORE {
                break;
            }
            lo = i;
        }
        let mut hi = lo;
        let mut shown = 0;
        for (i, c) in line[lo..].char_indices() {
            shown += shown_width(c);
            if lo + i > at && shown > WINDOW {
                break;
            }
            hi = lo + i + c.len_utf8();
        }
        (lo, hi)
    } else {
        (0, line.len())
    };
    let mut text = String::new();
    let mut lead = String::new();
    if lo > 0 {
        text.push('…');
        lead.push(' ');
    }
    for c in line[lo..hi].chars() {
        push_shown(&mut text, c, true);
    }
    if hi < line.len() {
        text.push('…');
    }
    for c in line[lo..at.max(lo)].chars() {
        if c == '\t' {
            lead.push('\t');
        } else {
            lead.extend(std::iter::repeat_n(' ', shown_width(c)));
        }
    }
    // The caret covers the span's characters inside the window; past the end of the line
    // (a missing `;`) it is as wide as the span reaches beyond it.
    let mut under = 0;
    let mut taken = 0;
    for c in line[at.min(hi)..hi].chars().take(width) {
        under += shown_width(c);
        taken += 1;
    }
    // At most one column past the end of the line (where a missing `;` goes).
    let beyond = if hi == line.len() {
        (width - taken).min(1)
    } else {
        0
    };
    let width = (under + beyond).max(1);
    (text, lead, width)
}

/// Diagnostics [`render_all`] shows before summing up the rest.
pub const MAX_SHOWN: usize = 20;

/// Renders a list of diagnostics, blank-line separated: the first [`MAX_SHOWN`], then one
/// line `… and N more errors` (or warnings) for the rest, so no input can make the report
/// grow without bound. A list cut short by its stage (its last diagnostic carries
/// [`crate::diag::TRUNCATED_NOTE`]) says "at least".
pub fn render_all(map: &SourceMap, diags: &[Diagnostic], color: bool) -> String {
    render_each(map, diags, color).join("\n")
}

/// [`render_all`] as a list: one text per diagnostic shown, then the summary line if any.
pub fn render_each(map: &SourceMap, diags: &[Diagnostic], color: bool) -> Vec<String> {
    let mut out: Vec<String> = diags
        .iter()
        .take(MAX_SHOWN)
        .map(|d| render(map, d, color))
        .collect();
    let hidden = &diags[diags.len().min(MAX_SHOWN)..];
    if !hidden.is_empty() {
        let n = hidden.len();
        let errors = hidden.iter().any(|d| d.severity == Severity::Error);
        let what = match (errors, n) {
            (true, 1) => "error",
            (true, _) => "errors",
            (false, 1) => "warning",
            (false, _) => "warnings",
        };
        let cut = diags
            .last()
            .is_some_and(|d| d.notes.iter().any(|n| n == crate::diag::TRUNCATED_NOTE));
        let at_least = if cut { "at least " } else { "" };
        out.push(format!("… and {at_least}{n} more {what}\n"));
    }
    out
}

/// A file's name as shown in a header: escaped, and cut when absurdly long (a module path
/// comes from the scene's text).
fn shown_name(file: &SourceFile) -> String {
    let mut out = String::new();
    let mut width = 0;
    for c in file.name.chars() {
        width += escaped_width(c);
        if width > 2 * MAX_WORD {
            out.push('…');
            break;
        }
        push_shown(&mut out, c, false);
    }
    out
}

/// Renders one diagnostic. `color` adds ANSI colours; so does the process-wide choice
/// ([`crate::diag::set_color`], made once by the binary from `--color`, `NO_COLOR` and
/// whether standard error is a terminal), so every caller gets it. Tests and pipes: plain.
pub fn render(map: &SourceMap, d: &Diagnostic, color: bool) -> String {
    let st = Style {
        on: color || crate::diag::color(),
    };
    let (sev, sev_code) = match d.severity {
        Severity::Error => ("error", RED),
        Severity::Warning => ("warning", YELLOW),
    };
    let places: Vec<Option<Place>> = d.labels.iter().map(|l| place(map, l)).collect();
    let gutter_w = places
        .iter()
        .flatten()
        .map(|p| p.line.to_string().len())
        .max()
        .unwrap_or(1);
    let pad = " ".repeat(gutter_w);
    let bar = st.paint(BLUE, "|");

    let mut out = String::new();
    let head = format!(
        "{}: {}",
        st.paint(sev_code, sev),
        st.paint(BOLD, &shown_message(&d.message))
    );
    match places.first() {
        Some(Some(p)) => {
            let _ = writeln!(out, "{}:{}:{}: {head}", shown_name(p.file), p.line, p.col);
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
                st.paint(BLUE, "="),
                shown_name(p.file),
                p.line,
                p.col
            );
        }
        let (text, lead, width) = window(p.file.line_text(p.line), p.col, p.width);
        let (mark, code) = if i == 0 { ("^", sev_code) } else { ("-", BLUE) };
        let _ = writeln!(out, "{pad} {bar}");
        let _ = writeln!(
            out,
            "{} {bar} {text}",
            st.paint(BLUE, &format!("{:>gutter_w$}", p.line))
        );
        let mut caret = format!("{pad} {bar} {lead}{}", st.paint(code, &mark.repeat(width)));
        if !label.message.is_empty() {
            caret.push(' ');
            caret.push_str(&st.paint(code, &shown_message(&label.message)));
        }
        let _ = writeln!(out, "{caret}");
    }
    for n in &d.notes {
        let _ = writeln!(
            out,
            "{pad} {} {}",
            st.paint(BLUE, "= note:"),
            shown_message(n)
        );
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
    fn spans_inside_a_character_or_past_the_line_are_bounded() {
        // Byte 2 is inside `é`; byte 40 is past everything.
        let text = "xé".to_string() + &"\u{fffd}".repeat(500) + "\nnext";
        for (start, end) in [(2, 3), (2, 1000), (1, 1502), (1400, 1600), (40, 10_000)] {
            let (map, d) = one(&text, start, end, "m");
            let r = render(&map, &d, false);
            for l in r.lines() {
                assert!(l.chars().count() < MAX_LINE, "{start}..{end}: {r}");
            }
        }
        let (map, d) = one(&text, 2, 3, "m");
        assert!(render(&map, &d, false).starts_with("scene.stx:1:2: "));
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
        assert!(c.contains(&format!("{RED}error{RED:#}")), "{c:?}");
        assert!(c.contains("\x1b[31merror\x1b[0m"), "{c:?}");
        assert!(c.starts_with("scene.stx:1:1: "));
    }

    /// The shown source line and the caret line's marks, without their gutters.
    fn snippet(r: &str) -> (String, String) {
        let lines: Vec<&str> = r.lines().collect();
        let strip = |l: &str| {
            l.split_once(" | ")
                .map_or(String::new(), |(_, t)| t.to_string())
        };
        (strip(lines[2]), strip(lines[3]))
    }

    /// Checks that the caret starts under the first character of `want` in the shown line.
    fn caret_under(r: &str, want: &str) {
        let (line, caret) = snippet(r);
        let lead = caret.chars().take_while(|&c| c == ' ' || c == '\t').count();
        let shown: String = line.chars().skip(lead).collect();
        assert!(shown.starts_with(want), "caret not under {want:?}:\n{r}");
    }

    /// Every code point the issue lists (C0 and C1 controls, DEL, the bidi embeddings,
    /// overrides and isolates) and the marks and separators we add.
    fn listed() -> Vec<char> {
        (0..0x20u32)
            .chain([0x7f])
            .chain(0x80..0xa0)
            .chain(0x202a..=0x202e)
            .chain(0x2066..=0x2069)
            .chain([0x200e, 0x200f, 0x061c, 0x2028, 0x2029])
            .filter_map(char::from_u32)
            .collect()
    }

    #[test]
    fn every_listed_character_is_escaped_in_source_lines_and_messages() {
        for c in listed() {
            assert!(needs_escape(c), "{:x}", c as u32);
            let esc = format!("\\u{{{:x}}}", c as u32);
            if c != '\n' {
                // In a source line (a tab is kept there, so that carets line up).
                let text = format!("ab{c}cd := x{c};");
                let at = text.find(":=").unwrap();
                let name = format!("unknown `b{c}c`");
                let (map, d) = one(&text, at, at + 2, &name);
                let d = d
                    .with_primary_text(format!("label {c}"))
                    .with_note(format!("n{c}"));
                let r = render(&map, &d, false);
                if c == '\t' {
                    assert!(r.contains("1 | ab\tcd := x\t;"), "{r}");
                } else {
                    assert!(!r.contains(c), "raw {:x} in\n{r}", c as u32);
                    assert!(r.contains(&format!("1 | ab{esc}cd := x{esc};")), "{r}");
                }
                assert!(r.contains(&format!("unknown `b{esc}c`")), "{r}");
                assert!(r.contains(&format!("label {esc}")), "{r}");
                assert!(r.contains(&format!("note: n{esc}")), "{r}");
                caret_under(&r, ":=");
            }
            assert_eq!(escape(&format!("x{c}y")), format!("x{esc}y"));
        }
        // Printable text, including other non-ASCII letters, is left alone.
        assert_eq!(escape("Lumière π → ok"), "Lumière π → ok");
        assert!(!needs_escape('é') && !needs_escape(' ') && !needs_escape('\u{fffd}'));
    }

    #[test]
    fn the_file_name_is_escaped() {
        let mut map = SourceMap::new();
        let f = map.add("a\u{202e}b.stx", "x");
        let r = render(&map, &Diagnostic::error("m", Span::new(f, 0, 1)), false);
        assert!(r.starts_with("a\\u{202e}b.stx:1:1: error: m\n"), "{r}");
    }

    #[test]
    fn escapes_before_the_caret_keep_it_in_place() {
        // Short line: the caret moves right by what the escapes added.
        let text = "\u{202e}\u{1b}x := y";
        let at = text.find('y').unwrap();
        let (map, d) = one(text, at, at + 1, "m");
        let r = render(&map, &d, false);
        assert!(
            r.starts_with("scene.stx:1:8: error: m\n"),
            "columns count source characters: {r}"
        );
        caret_under(&r, "y");
        // A span that contains an escape is underlined over all of it.
        let (map, d) = one("a\u{202e}b", 0, 5, "m");
        let (_, caret) = snippet(&render(&map, &d, false));
        assert_eq!(caret, "^".repeat(10));
    }

    #[test]
    fn long_lines_with_escapes_are_cut_to_a_bounded_width_with_the_caret_right() {
        for (before, after) in [("\u{202e}", "x"), ("x", "\u{2066}"), ("\u{0}", "\u{9f}")] {
            for n in [0, 5, 59, 60, 61, 200, 5000] {
                let text = format!("{}@{}", before.repeat(n), after.repeat(3000));
                let at = text.find('@').unwrap();
                let (map, d) = one(&text, at, at + 1, "m");
                let r = render(&map, &d, false);
                caret_under(&r, "@");
                let (line, caret) = snippet(&r);
                assert!(line.chars().count() <= WINDOW + 2 + 10, "{n}: {line}");
                assert_eq!(caret.trim_start(), "^");
                assert!(line.ends_with('…'), "{line}");
                let prefix = n * shown_width(before.chars().next().unwrap());
                assert_eq!(line.starts_with('…'), prefix > WINDOW_BEFORE, "{n}: {line}");
                for l in r.lines() {
                    assert!(l.chars().count() < MAX_LINE, "{l}");
                }
            }
        }
        // A wide span on a cut line is underlined up to the window's end.
        let text = "a".repeat(5000);
        let (map, d) = one(&text, 10, 5000, "m");
        let (line, caret) = snippet(&render(&map, &d, false));
        assert_eq!(line, format!("{}…", "a".repeat(WINDOW)));
        assert_eq!(
            caret,
            format!("{}{}", " ".repeat(10), "^".repeat(WINDOW - 10))
        );
    }

    #[test]
    fn messages_cut_long_words_and_keep_their_closing_quote() {
        let name = "n".repeat(10_000);
        let (map, d) = one(
            "x",
            0,
            1,
            &format!("unknown name `{name}`; did you mean `x`?"),
        );
        let d = d.with_note(format!("looked in: {name}, {name}"));
        let r = render(&map, &d, false);
        let cut = format!("`{}…`;", "n".repeat(MAX_WORD - 1));
        assert!(
            r.starts_with(&format!(
                "scene.stx:1:1: error: unknown name {cut} did you mean `x`?\n"
            )),
            "{r}"
        );
        assert!(
            r.contains(&format!(
                "looked in: {}…, {}…\n",
                "n".repeat(MAX_WORD),
                "n".repeat(MAX_WORD)
            )),
            "{r}"
        );
        // Many short words: the whole message is cut.
        let (map, d) = one("x", 0, 1, &"word ".repeat(100_000));
        let r = render(&map, &d, false);
        assert!(
            r.lines().next().unwrap().chars().count() < MAX_MESSAGE + 40,
            "{r}"
        );
        assert!(r.lines().next().unwrap().ends_with('…'));
        // Widths are counted as shown: escapes count for all their characters.
        let (map, d) = one("x", 0, 1, &format!("m '{}'", "\u{2066}".repeat(10_000)));
        let head = render(&map, &d, false).lines().next().unwrap().to_string();
        let want = format!("'{}…'", "\\u{2066}".repeat(MAX_WORD / 8));
        assert!(head.ends_with(&want), "{head}");
        let (map, d) = one("x", 0, 1, &"\t".repeat(10_000));
        let head = render(&map, &d, false).lines().next().unwrap().to_string();
        assert!(head.chars().count() < MAX_MESSAGE + 40, "{head}");
        assert_eq!(clip("abcdef", 3), "abc…");
        assert_eq!(clip("abc", 3), "abc");
        assert_eq!(clip("été", 1), "é…");
    }

    #[test]
    fn a_huge_line_renders_in_bounded_output() {
        // 1 MB on one line, the error in the middle: the rendering is a few hundred bytes.
        let text = "x := ".to_string() + &"a".repeat(1 << 20) + " @ " + &"b".repeat(1 << 20);
        let at = text.find('@').unwrap();
        let (map, d) = one(&text, at, at + 1, "m");
        let r = render(&map, &d, false);
        assert!(r.len() < 600, "{}", r.len());
        caret_under(&r, "@");
    }

    #[test]
    fn render_all_stops_after_max_shown() {
        let mut map = SourceMap::new();
        let f = map.add("s.stx", "x\n".repeat(100));
        let diag = |i: usize| Diagnostic::error(format!("e{i}"), Span::new(f, 2 * i, 2 * i + 1));
        let few: Vec<Diagnostic> = (0..MAX_SHOWN).map(diag).collect();
        let r = render_all(&map, &few, false);
        assert_eq!(r.matches(": error: ").count(), MAX_SHOWN);
        assert!(!r.contains("more"), "{r}");
        let many: Vec<Diagnostic> = (0..10_000).map(|i| diag(i % 100)).collect();
        let r = render_all(&map, &many, false);
        assert_eq!(r.matches(": error: ").count(), MAX_SHOWN);
        assert!(
            r.ends_with(&format!("\n… and {} more errors\n", 10_000 - MAX_SHOWN)),
            "{r}"
        );
        let mut one_more: Vec<Diagnostic> = (0..=MAX_SHOWN).map(diag).collect();
        assert!(render_all(&map, &one_more, false).ends_with("\n… and 1 more error\n"));
        one_more
            .last_mut()
            .unwrap()
            .notes
            .push(crate::diag::TRUNCATED_NOTE.into());
        assert!(render_all(&map, &one_more, false).ends_with("\n… and at least 1 more error\n"));
        let warns: Vec<Diagnostic> = (0..MAX_SHOWN + 2)
            .map(|i| Diagnostic {
                severity: Severity::Warning,
                ..diag(i)
            })
            .collect();
        assert!(render_all(&map, &warns, false).ends_with("\n… and 2 more warnings\n"));
    }
}
