//! Diagnostics as data — message, labelled spans (primary first), notes — and the one place
//! they are rendered to text. Knows nothing about parsing or checking.

use crate::span::Span;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    Error,
    Warning,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    pub span: Span,
    pub message: String,
}

/// One reported problem. `labels[0]` is the primary location.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub severity: Severity,
    pub message: String,
    pub labels: Vec<Label>,
    pub notes: Vec<String>,
}

impl Diagnostic {
    pub fn error(message: impl Into<String>, span: Span) -> Diagnostic {
        Diagnostic {
            severity: Severity::Error,
            message: message.into(),
            labels: vec![Label {
                span,
                message: String::new(),
            }],
            notes: Vec::new(),
        }
    }

    pub fn with_label(mut self, span: Span, message: impl Into<String>) -> Diagnostic {
        self.labels.push(Label {
            span,
            message: message.into(),
        });
        self
    }

    /// Sets the primary label's text.
    pub fn with_primary_text(mut self, message: impl Into<String>) -> Diagnostic {
        if let Some(l) = self.labels.first_mut() {
            l.message = message.into();
        }
        self
    }

    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    pub fn primary_span(&self) -> Option<Span> {
        self.labels.first().map(|l| l.span)
    }
}

/// Whether this process renders diagnostics in colour: set once by the binary (`--color`,
/// `NO_COLOR`, whether standard error is a terminal), read by [`render`] so that every
/// caller — the parser, the checker, the script, texture faults — gets the same choice.
/// Off unless set: libraries and tests render plain text.
static COLOR: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Sets the process-wide colour choice (see [`color`]).
pub fn set_color(on: bool) {
    COLOR.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// The process-wide colour choice: whether [`render`] adds ANSI colours.
pub fn color() -> bool {
    COLOR.load(std::sync::atomic::Ordering::Relaxed)
}

/// `text` (a message not rendered from a [`Diagnostic`], such as `error: cannot read x`) with
/// the `error:`/`warning:` that starts a line in the colour [`render`] gives it, when the
/// process renders in colour; unchanged otherwise.
pub fn paint_unlocated(text: &str) -> std::borrow::Cow<'_, str> {
    if !color() {
        return text.into();
    }
    let lines: Vec<String> = text
        .split('\n')
        .map(|line| {
            for (word, style) in [
                ("error", crate::render::RED),
                ("warning", crate::render::YELLOW),
            ] {
                if let Some(rest) = line.strip_prefix(word)
                    && rest.starts_with(':')
                {
                    return format!("{style}{word}{style:#}{rest}");
                }
            }
            line.to_string()
        })
        .collect();
    lines.join("\n").into()
}

pub use crate::render::{
    MAX_MESSAGE, MAX_SHOWN, MAX_WORD, clip, escape, needs_escape, render, render_all, render_each,
};

/// The note a stage puts on its last diagnostic when it stopped collecting them (the parser
/// after 100): [`render_all`] then says "at least N more".
pub const TRUNCATED_NOTE: &str = "further errors were not reported";

/// Whether a rendered message contains a located header, `something:LINE:COL` (what
/// [`render`] writes for every diagnostic with a span). The tests and the fuzz harness use it
/// to hold every scene error to a location.
pub fn is_located(text: &str) -> bool {
    let b = text.as_bytes();
    let digits = |mut i: usize| {
        let start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        (i > start).then_some(i)
    };
    (1..b.len()).any(|i| {
        b[i] == b':'
            && !b[i - 1].is_ascii_whitespace()
            && digits(i + 1).is_some_and(|j| j < b.len() && b[j] == b':' && digits(j + 1).is_some())
    })
}

#[cfg(test)]
mod located_tests {
    use super::is_located;

    #[test]
    fn located_headers() {
        assert!(is_located("fuzz.stx:3:12: error: division by zero"));
        assert!(is_located("x\n./a b.stx:10:1: error"));
        assert!(!is_located("error: cannot read x.stx: No such file"));
        assert!(!is_located(
            "error: cannot read a.stx: Is a directory (os error 21)"
        ));
        assert!(!is_located("at 3:4"));
    }
}
