//! Tokens to [`crate::ast::File`] (SPEC §3): a recursive-descent parser that never aborts. Owns the
//! grammar, error recovery and the nesting-depth cap. Knows nothing about types, names or
//! files: `uses` paths are returned as items.
//!
//! Recovery: a construct that does not parse reports one diagnostic and yields an
//! [`ExprKind::Error`] or an empty statement; the enclosing list (block, section, file) then
//! skips to the next `;`, `end` or declaration keyword and goes on. Two diagnostics are never
//! reported at the same place, so one slip does not cascade.
//!
//! Grammar decisions worth knowing:
//! - Unary minus binds like Pascal's sign: `-a*b` is `-(a*b)`. A sign is also accepted after
//!   a multiplicative operator (`a * -b`), which Pascal rejects.
//! - Relational operators do not chain: `a < b < c` is an error.
//! - A `var` section's entries after the first must start `a, b:` or `a:`; an entry `a := e`
//!   is only read as a declaration right after the `var` keyword, so `var x: real; x := 1;`
//!   is a declaration then an assignment.
//! - At file level, a `begin … end` followed by `.` is the main block; followed by anything
//!   else it is a compound statement.
//!   With a `program` header, a final `begin … end` without the `.` is reported and still
//!   taken as the main block. A bare `end.` closes a `module` only.
//! - Nesting deeper than [`MAX_DEPTH`] is reported once and the rest of that construct
//!   skipped, so no input can overflow the stack. Each operator of a chain (`a + b + …`,
//!   `a.b.c`, `a[i][j]`) counts as a level, because the tree it builds is that deep: so the
//!   tree handed to later stages is never deeper than about [`MAX_DEPTH`] either.
//! - Empty statements inside `begin … end` and `repeat … until` are dropped (`begin end` has
//!   no statements); as the branch of `if`/`for`/`while`/`with` they are kept
//!   ([`StmtKind::Empty`]: the report's `ELSE IF Nom = 'TABLE' THEN;`).
//! - `( e )` is not a node: the inner expression's span is widened to the parentheses.
//! - `-45` is `Unary(Neg, Int(45))`; no constant folding happens here.
//! - `true`/`false` are literals; `PI` and every built-in are plain names.
//! - A vector literal must have 2 or 3 components (checked here). `param` and `uses` are
//!   accepted only at file level (a diagnostic otherwise).
//!
//! This file holds the entry points, token access, reporting and recovery; the grammar is in
//! [`decl`] (file level, declarations, routines, types), [`stmt`] and [`expr`].

use crate::ast::*;
use crate::diag::Diagnostic;
use crate::lexer::{Token, TokenKind as T, lex};
use crate::span::{FileId, Span};

mod decl;
mod expr;
mod stmt;

const ELSE_NOTE: &str = "an `else` must follow its `if … then` statement directly: look for a \
                         `;` or an extra `end` before it (`if c then s1 else s2`)";

trait NoteIf {
    fn with_note_if(self, cond: bool, note: &str) -> Self;
}

impl NoteIf for Diagnostic {
    fn with_note_if(self, cond: bool, note: &str) -> Diagnostic {
        if cond { self.with_note(note) } else { self }
    }
}

/// How deeply statements, expressions and types may nest.
pub const MAX_DEPTH: u32 = 256;
/// After this many diagnostics the parser stops reporting (it still finishes the tree).
const MAX_DIAGNOSTICS: usize = 100;

/// Parses one scene or module file. The tree is always returned; it is usable where the
/// diagnostics are empty.
pub fn parse(file: FileId, text: &str) -> (File, Vec<Diagnostic>) {
    let mut p = Parser::new(file, text);
    let f = p.file();
    (f, p.finish())
}

/// Parses a single expression (for `soltex eval 'EXPR'`); text after it is an error.
pub fn parse_expr(file: FileId, text: &str) -> (Expr, Vec<Diagnostic>) {
    let mut p = Parser::new(file, text);
    let e = p.expr();
    if !p.at(&T::Eof) {
        p.error_here("expected end of expression");
    }
    (e, p.finish())
}

struct Parser<'a> {
    file: FileId,
    text: &'a str,
    toks: Vec<Token>,
    pos: usize,
    diags: Vec<Diagnostic>,
    depth: u32,
    /// Set once the depth cap was hit: everything up to the next statement boundary is dropped.
    too_deep: bool,
    /// Token index of the last reported error: no second error before a token is consumed.
    last_error_at: Option<usize>,
    /// Start offsets of the lexer's diagnostics: a parse error right after one of them is its
    /// echo (`x := 1 @ 2` is a stray `@`, not a missing `;`) and is not reported.
    lex_errors: Vec<u32>,
}

/// Where list recovery may resume.
fn is_sync(k: &T) -> bool {
    matches!(
        k,
        T::Semi
            | T::End
            | T::Until
            | T::Begin
            | T::Const
            | T::Var
            | T::Param
            | T::Uses
            | T::Function
            | T::Procedure
            | T::Transform
            | T::Eof
    )
}

fn is_decl_start(k: &T) -> bool {
    matches!(
        k,
        T::Const | T::Var | T::Param | T::Uses | T::Function | T::Procedure | T::Transform
    )
}

impl<'a> Parser<'a> {
    fn new(file: FileId, text: &'a str) -> Parser<'a> {
        let (toks, diags) = lex(file, text);
        let mut lex_errors: Vec<u32> = diags
            .iter()
            .filter_map(|d| d.primary_span())
            .map(|s| s.start)
            .collect();
        lex_errors.sort_unstable();
        Parser {
            file,
            text,
            toks,
            pos: 0,
            diags,
            depth: 0,
            too_deep: false,
            last_error_at: None,
            lex_errors,
        }
    }

    fn finish(mut self) -> Vec<Diagnostic> {
        self.diags
            .sort_by_key(|d| d.primary_span().map(|s| (s.start, s.end)));
        if self.diags.len() > MAX_DIAGNOSTICS {
            self.diags.truncate(MAX_DIAGNOSTICS);
            if let Some(last) = self.diags.last_mut() {
                last.notes.push(crate::diag::TRUNCATED_NOTE.into());
            }
        }
        self.diags
    }

    // ----- token access ---------------------------------------------------------------

    fn tok(&self) -> &Token {
        // The last token is always Eof and is never consumed past.
        &self.toks[self.pos.min(self.toks.len() - 1)]
    }

    fn kind(&self) -> &T {
        &self.tok().kind
    }

    fn nth(&self, n: usize) -> &T {
        &self.toks[(self.pos + n).min(self.toks.len() - 1)].kind
    }

    fn at(&self, k: &T) -> bool {
        self.kind() == k
    }

    fn bump(&mut self) -> Token {
        let t = self.tok().clone();
        if self.pos < self.toks.len() - 1 {
            self.pos += 1;
        }
        t
    }

    fn eat(&mut self, k: &T) -> bool {
        if self.at(k) {
            self.bump();
            true
        } else {
            false
        }
    }

    fn start(&self) -> usize {
        self.tok().span.start as usize
    }

    /// End of the last consumed token.
    fn prev_end(&self) -> usize {
        if self.pos == 0 {
            0
        } else {
            self.toks[self.pos - 1].span.end as usize
        }
    }

    fn span_from(&self, start: usize) -> Span {
        Span::new(self.file, start, self.prev_end().max(start))
    }

    fn text_of(&self, t: &Token) -> &'a str {
        &self.text[t.span.range()]
    }

    /// How the current token is named in "found …".
    fn found(&self) -> String {
        let t = self.tok();
        match &t.kind {
            T::Ident | T::Int(_) | T::Real(_) => {
                let text = crate::diag::clip(self.text_of(t), crate::lexer::SHOWN_TOKEN);
                format!("{} `{text}`", t.kind.describe())
            }
            k => k.describe(),
        }
    }

    // ----- diagnostics ----------------------------------------------------------------

    fn report(&mut self, d: Diagnostic) {
        if self.diags.len() > 2 * MAX_DIAGNOSTICS {
            return;
        }
        let at = d.primary_span().map(|s| s.start);
        if self.last_error_at == Some(self.pos)
            || self
                .diags
                .iter()
                .any(|e| e.primary_span().map(|s| s.start) == at)
        {
            return;
        }
        self.last_error_at = Some(self.pos);
        let (lo, hi) = (self.prev_end() as u32, self.tok().span.end);
        let i = self.lex_errors.partition_point(|&s| s < lo);
        if self.lex_errors.get(i).is_some_and(|&s| s <= hi) {
            return;
        }
        if self.too_deep && !d.message.starts_with("nesting") {
            return;
        }
        self.diags.push(d);
    }

    fn error_here(&mut self, msg: &str) {
        let span = self.tok().span;
        let d = Diagnostic::error(format!("{msg}, found {}", self.found()), span);
        self.report(d);
    }

    /// Consumes `k` or reports "expected `k`". A missing `;` is reported just after the
    /// previous token, where it belongs.
    fn expect(&mut self, k: &T) -> bool {
        if self.eat(k) {
            return true;
        }
        let msg = format!("expected {}, found {}", k.describe(), self.found());
        let span = if *k == T::Semi && self.pos > 0 {
            let e = self.prev_end();
            Span::new(self.file, e, e)
        } else {
            self.tok().span
        };
        self.report(Diagnostic::error(msg, span));
        false
    }

    /// Like [`Parser::expect`], but when `k` is missing and appears further on before the
    /// next statement boundary, skips to it: `if a , then b` is one slip, not a cascade.
    fn expect_skipping(&mut self, k: &T) -> bool {
        if self.expect(k) {
            return true;
        }
        let mut n = 0;
        loop {
            let t = self.nth(n);
            if t == k {
                for _ in 0..=n {
                    self.bump();
                }
                return false;
            }
            if is_sync(t) || matches!(t, T::Then | T::Do | T::Else) || n > 64 {
                return false;
            }
            n += 1;
        }
    }

    fn ident(&mut self, what: &str) -> Option<Ident> {
        if self.at(&T::Ident) {
            let t = self.bump();
            Some(Ident::new(self.text_of(&t), t.span))
        } else {
            self.error_here(&format!("expected {what}"));
            None
        }
    }

    /// A stand-in name for one that failed to parse (already reported).
    fn missing_ident(&self) -> Ident {
        let s = self.start();
        Ident::new("", Span::new(self.file, s, s))
    }

    /// Skips an unexpected token and what hangs on it. A stray `else` takes the statement
    /// after it along (the rest of an `if` chain cut off by an extra `end`), so that the
    /// chain's remaining `end … else` do not each report again.
    fn skip_stray(&mut self) {
        if self.eat(&T::Else) {
            let _ = self.stmt();
        } else {
            self.bump();
        }
        self.recover();
    }

    /// Skips to a point where a list may resume (does not consume the sync token).
    fn recover(&mut self) {
        while !is_sync(self.kind()) {
            self.bump();
        }
        self.too_deep = false;
    }

    /// Skips a statement too deep to parse, with everything nested in it: up to the `;`,
    /// `end` or `until` that closes it (not consumed), counting `begin … end` and
    /// `repeat … until` pairs, so that 100 000 nested `begin`s are one diagnostic, not one
    /// per `begin`. Linear in the tokens skipped.
    fn skip_nested_stmt(&mut self) {
        let mut depth = 0usize;
        loop {
            match self.kind() {
                T::Eof => return,
                T::Begin | T::Repeat => depth += 1,
                T::End | T::Until if depth == 0 => return,
                T::End | T::Until => depth -= 1,
                T::Semi if depth == 0 => return,
                k if depth == 0 && is_decl_start(k) => return,
                _ => {}
            }
            self.bump();
        }
    }

    /// Enters one nesting level; false (and one diagnostic) when too deep.
    fn enter(&mut self) -> bool {
        if self.depth >= MAX_DEPTH {
            if !self.too_deep {
                let span = self.tok().span;
                self.report(
                    Diagnostic::error(
                        format!("nesting is too deep (more than {MAX_DEPTH} levels)"),
                        span,
                    )
                    .with_primary_text("parsing stopped here")
                    .with_note("split the expression or statement into smaller parts"),
                );
                self.too_deep = true;
            }
            return false;
        }
        self.depth += 1;
        true
    }

    fn leave(&mut self) {
        self.depth -= 1;
    }
}

#[cfg(test)]
mod tests;
