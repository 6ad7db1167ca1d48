//! Renders a [`Diagnostic`] to text: `file:line:col: error: message`, the source line, a caret
//! under the primary span, then secondary labels and notes. Knows nothing about how the
//! diagnostic arose.

use crate::diag::{Diagnostic, Severity};
use crate::span::SourceMap;

/// Renders one diagnostic. `color` adds ANSI colours (never in tests or when piped).
pub fn render(map: &SourceMap, d: &Diagnostic, color: bool) -> String {
    let _ = color;
    let sev = match d.severity {
        Severity::Error => "error",
        Severity::Warning => "warning",
    };
    let mut out = String::new();
    match d.primary_span() {
        Some(span) => out.push_str(&format!("{}: {}: {}\n", map.locate(span), sev, d.message)),
        None => out.push_str(&format!("{}: {}\n", sev, d.message)),
    }
    for (i, label) in d.labels.iter().enumerate() {
        let f = map.get(label.span.file);
        let (line, col) = f.line_col(label.span.start as usize);
        let (end_line, end_col) = f.line_col(label.span.end as usize);
        let text = f.line_text(line);
        let width = if end_line == line {
            end_col.saturating_sub(col).max(1)
        } else {
            1
        };
        let gutter = line.to_string();
        let pad = " ".repeat(gutter.len());
        if i > 0 {
            out.push_str(&format!("{pad} = {}:{}:{}\n", f.name, line, col));
        }
        out.push_str(&format!("{pad} |\n{gutter} | {text}\n"));
        let lead: String = text
            .chars()
            .take(col - 1)
            .map(|c| if c == '\t' { '\t' } else { ' ' })
            .collect();
        let mark = if i == 0 { "^" } else { "-" };
        out.push_str(&format!("{pad} | {lead}{}", mark.repeat(width)));
        if !label.message.is_empty() {
            out.push(' ');
            out.push_str(&label.message);
        }
        out.push('\n');
    }
    for n in &d.notes {
        out.push_str(&format!("  = note: {n}\n"));
    }
    out
}
