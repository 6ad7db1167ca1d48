//! Parser. (being written)
use crate::{ast, diag::Diagnostic, span::FileId};
pub fn parse(_file: FileId, _text: &str) -> (ast::File, Vec<Diagnostic>) { unimplemented!() }
