//! Scene-language text to a syntax tree and diagnostics.
//!
//! The central type is [`ast::File`]: one scene or module, as written, every node with a
//! [`Span`]. [`parse`] never stops at the first error: it returns a tree *and* every
//! [`Diagnostic`] it found, recovering at statement and declaration boundaries, so that a
//! user sees all of their typos at once (rust-analyzer's parser invariant). Diagnostics are
//! data; [`diag::render`] is the one place they become text.
//!
//! This crate knows nothing about types, name resolution or the file system: `uses` lines are
//! returned as items for the script stage to resolve.
//!
//! Entry points: [`parse`] (a file), [`parse_expr`] (one expression, for `soltex eval`),
//! [`diag::render`] (a diagnostic as `file:line:col: error: …` plus a caret snippet),
//! [`dump::file`] (a compact S-expression of a tree, for snapshot tests). The lexical and
//! grammatical choices (reserved words, `-a*b = -(a*b)`, how a `var` section ends, main block
//! versus compound statement, the nesting cap) are listed in [`lexer`] and [`parser`].

pub mod ast;
pub mod diag;
pub mod dump;
pub mod lexer;
pub mod parser;
mod render;
pub mod span;

pub use diag::{Diagnostic, Label, Severity};
pub use parser::{parse, parse_expr};
pub use span::{FileId, SourceFile, SourceMap, Span};
