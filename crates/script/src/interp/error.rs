//! Runtime errors of the interpreter ([`RtError`], located, with the call trace) and what
//! values and frames cost in memory (what the [`Budget`](soltex_scene::Budget) is charged).

use crate::ErrorKind;
use crate::hir::{Local, LocalKind};
use crate::types::Type;
use crate::value::Value;
use soltex_scene::OverBudget;
use soltex_syntax::{Diagnostic, Span};

/// Frames smaller than this are not charged (their total is bounded by the recursion limit).
pub const FRAME_CHARGE_MIN: u64 = 1024;

/// Bytes a value of type `ty` holds: the value itself and the elements it owns.
pub fn type_bytes(ty: &Type) -> u64 {
    let v = std::mem::size_of::<Value>() as u64;
    match ty {
        Type::Array(a) => (a.len() as u64)
            .saturating_mul(type_bytes(&a.elem))
            .saturating_add(v),
        _ => v,
    }
}

/// Bytes of a frame: its locals, `var` parameters (references) counted as one value.
pub fn frame_bytes(frame: &[Local]) -> u64 {
    frame
        .iter()
        .map(|l| match l.kind {
            LocalKind::VarParam | LocalKind::RoutineParam | LocalKind::Hidden => {
                std::mem::size_of::<Value>() as u64
            }
            _ => type_bytes(&l.ty),
        })
        .fold(0u64, u64::saturating_add)
}

/// "out of memory: WHAT needs …" located at `span` (a scene error).
pub fn over_budget(what: &str, e: OverBudget, span: Span) -> Box<RtError> {
    RtError::new(format!("out of memory: {what} {e}"), span)
}

/// A located runtime error.
#[derive(Debug, Clone)]
pub struct RtError {
    pub kind: ErrorKind,
    pub message: String,
    pub span: Span,
    pub notes: Vec<String>,
    /// The calls that led here, innermost first: each call's span, the routine called and
    /// how many times in a row that same call was made (a recursion counts once per level).
    /// At most [`TRACE_SHOWN`] entries are kept; `trace_total` counts every call.
    pub trace: Vec<(Span, String, usize)>,
    pub trace_total: usize,
    /// A diagnostic located elsewhere (a fault in a texture function during `image`, handed
    /// back by the host): reported as it is, with where the script called `image` as a note,
    /// instead of `message` at `span`.
    pub located: Option<Box<Diagnostic>>,
}

/// How many calls of the trace a diagnostic shows.
pub(super) const TRACE_SHOWN: usize = 4;

impl RtError {
    /// Boxed: errors are rare, and a small `Err` keeps every interpreter frame small (deep
    /// texture recursion runs on the renderer's ordinary thread stacks).
    pub fn new(message: impl Into<String>, span: Span) -> Box<RtError> {
        Box::new(RtError {
            kind: ErrorKind::Scene,
            message: message.into(),
            span,
            notes: Vec::new(),
            trace: Vec::new(),
            trace_total: 0,
            located: None,
        })
    }

    pub fn note(mut self: Box<Self>, n: impl Into<String>) -> Box<RtError> {
        self.notes.push(n.into());
        self
    }

    pub fn into_diagnostic(self) -> Diagnostic {
        if let Some(mut d) = self.located {
            d.notes.extend(self.notes);
            return *d;
        }
        let mut d = Diagnostic::error(self.message, self.span);
        let shown: usize = self.trace.iter().map(|t| t.2).sum();
        let hidden = self.trace_total.saturating_sub(shown);
        for (span, name, times) in self.trace {
            let label = match times {
                1 => format!("in `{name}`, called here"),
                n => format!("in `{name}`, called here ({n} nested calls)"),
            };
            d = d.with_label(span, label);
        }
        d.notes = self.notes;
        if hidden > 0 {
            let s = if hidden == 1 { "" } else { "s" };
            d.notes.push(format!("… and {hidden} more call{s}"));
        }
        d
    }
}

pub type Rt<T> = Result<T, Box<RtError>>;
