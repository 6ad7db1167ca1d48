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

use crate::ast::*;
use crate::diag::Diagnostic;
use crate::lexer::{Token, TokenKind as T, lex};
use crate::span::{FileId, Span};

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

    // ----- file level -----------------------------------------------------------------

    fn file(&mut self) -> File {
        let start = 0;
        let header = self.header();
        let is_module = header
            .as_ref()
            .is_some_and(|h| h.kind == HeaderKind::Module);
        let is_program = header
            .as_ref()
            .is_some_and(|h| h.kind == HeaderKind::Program);
        let mut items = Vec::new();
        let mut main = None;
        loop {
            let before = self.pos;
            match self.kind() {
                T::Eof => break,
                T::Semi => {
                    self.bump();
                }
                T::Begin => {
                    let b = self.block();
                    if self.eat(&T::Dot) {
                        main = Some(b);
                        self.after_final_end();
                        break;
                    }
                    if is_program && self.at(&T::Eof) {
                        let e = self.prev_end();
                        self.report(
                            Diagnostic::error(
                                "expected `.` after the main block's `end`",
                                Span::new(self.file, e, e),
                            )
                            .with_note("a program ends with `end.`"),
                        );
                        main = Some(b);
                        break;
                    }
                    let span = b.span;
                    items.push(Item::Stmt(Stmt {
                        kind: StmtKind::Block(b),
                        span,
                    }));
                    self.end_of_top_stmt();
                }
                T::End => {
                    let t = self.bump();
                    if self.at(&T::Dot) && is_module {
                        self.bump();
                        self.after_final_end();
                        break;
                    }
                    let last = matches!(self.kind(), T::Eof)
                        || (matches!(self.kind(), T::Semi) && matches!(self.nth(1), T::Eof));
                    let msg = if is_module && last {
                        "expected `.` after the module's final `end`"
                    } else {
                        "`end` without a matching `begin`"
                    };
                    self.report(Diagnostic::error(msg, t.span));
                    self.eat(&T::Dot);
                }
                k if is_decl_start(k) => self.decl_section(&mut items, true),
                _ if self.at_type_section() => self.skip_type_section(),
                _ => {
                    let s = self.stmt();
                    if matches!(s.kind, StmtKind::Empty) && self.pos == before {
                        let span = self.tok().span;
                        let d = Diagnostic::error(
                            format!(
                                "expected a declaration or a statement, found {}",
                                self.found()
                            ),
                            span,
                        )
                        .with_note_if(self.at(&T::Else), ELSE_NOTE);
                        self.report(d);
                        self.skip_stray();
                    } else {
                        items.push(Item::Stmt(s));
                        self.end_of_top_stmt();
                    }
                }
            }
            if self.pos == before {
                // Defensive: every branch above consumes; never loop without progress.
                self.bump();
            }
        }
        File {
            header,
            items,
            main,
            span: Span::new(self.file, start, self.text.len()),
        }
    }

    fn after_final_end(&mut self) {
        if !self.at(&T::Eof) {
            let span = self.tok().span;
            self.report(Diagnostic::error(
                format!(
                    "expected end of file after the final `end.`, found {}",
                    self.found()
                ),
                span,
            ));
            while !self.at(&T::Eof) {
                self.bump();
            }
        }
    }

    fn end_of_top_stmt(&mut self) {
        if self.at(&T::Eof) || self.eat(&T::Semi) {
            return;
        }
        self.expect(&T::Semi);
        self.recover();
    }

    fn header(&mut self) -> Option<Header> {
        let kind = match self.kind() {
            T::Program => HeaderKind::Program,
            T::Module => HeaderKind::Module,
            _ => return None,
        };
        let start = self.start();
        self.bump();
        let name = self
            .ident("a program or module name")
            .unwrap_or_else(|| self.missing_ident());
        let mut params = Vec::new();
        if self.eat(&T::LParen) {
            while let Some(i) = self.ident("a name") {
                params.push(i);
                if !self.eat(&T::Comma) {
                    break;
                }
            }
            if !self.expect(&T::RParen) {
                self.recover();
            }
        }
        if !self.expect(&T::Semi) {
            self.recover();
        }
        self.eat(&T::Semi);
        Some(Header {
            kind,
            name,
            params,
            span: self.span_from(start),
        })
    }

    /// One `uses`/`const`/`var`/`param` section or one routine, appended to `items`.
    fn decl_section(&mut self, items: &mut Vec<Item>, top: bool) {
        match self.kind() {
            T::Uses => self.uses(items),
            T::Const => {
                self.bump();
                loop {
                    let before = self.pos;
                    if let Some(c) = self.const_entry() {
                        items.push(Item::Const(c));
                    }
                    self.end_entry(before);
                    if !(self.at(&T::Ident) && matches!(self.nth(1), T::Eq | T::Colon)) {
                        break;
                    }
                }
            }
            T::Var => {
                self.bump();
                loop {
                    let before = self.pos;
                    if let Some(v) = self.var_entry() {
                        items.push(Item::Var(v));
                    }
                    self.end_entry(before);
                    if !(self.at(&T::Ident) && matches!(self.nth(1), T::Comma | T::Colon)) {
                        break;
                    }
                }
            }
            T::Param => {
                let kw = self.bump();
                if !top {
                    self.report(
                        Diagnostic::error(
                            "`param` declarations are only allowed at file level",
                            kw.span,
                        )
                        .with_note("a param is a global the user sets with `--set NAME=VALUE`"),
                    );
                }
                loop {
                    let before = self.pos;
                    if let Some(pd) = self.param_entry() {
                        items.push(Item::Param(pd));
                    }
                    self.end_entry(before);
                    if !(self.at(&T::Ident) && matches!(self.nth(1), T::Colon)) {
                        break;
                    }
                }
            }
            T::Function | T::Procedure | T::Transform => {
                if let Some(r) = self.routine() {
                    items.push(Item::Routine(r));
                }
            }
            _ => {
                self.error_here("expected a declaration");
                self.bump();
                self.recover();
            }
        }
    }

    /// After a section entry: `;`, or recovery to the next one.
    fn end_entry(&mut self, before: usize) {
        if self.eat(&T::Semi) {
            return;
        }
        self.expect(&T::Semi);
        if self.pos == before {
            self.bump();
        }
        self.recover();
        self.eat(&T::Semi);
    }

    fn uses(&mut self, items: &mut Vec<Item>) {
        self.bump();
        loop {
            match self.kind().clone() {
                T::Str(path) => {
                    let t = self.bump();
                    items.push(Item::Uses { path, span: t.span });
                }
                _ => {
                    self.error_here("expected a quoted file name after `uses`");
                    break;
                }
            }
            if !self.eat(&T::Comma) {
                break;
            }
        }
        if !self.expect(&T::Semi) {
            self.recover();
        }
        self.eat(&T::Semi);
    }

    fn const_entry(&mut self) -> Option<ConstDecl> {
        let start = self.start();
        let name = self.ident("a constant name")?;
        let ty = if self.eat(&T::Colon) {
            Some(self.ty())
        } else {
            None
        };
        if !self.expect(&T::Eq) {
            if self.at(&T::Assign) {
                self.bump();
            } else {
                return None;
            }
        }
        let value = self.expr();
        Some(ConstDecl {
            name,
            ty,
            value,
            span: self.span_from(start),
        })
    }

    fn var_entry(&mut self) -> Option<VarDecl> {
        let start = self.start();
        let mut names = vec![self.ident("a variable name")?];
        while self.eat(&T::Comma) {
            names.push(self.ident("a variable name")?);
        }
        let ty = if self.eat(&T::Colon) {
            Some(self.ty())
        } else {
            None
        };
        let init = if self.eat(&T::Assign) {
            Some(self.expr())
        } else {
            None
        };
        if ty.is_none() && init.is_none() {
            self.error_here("expected `:` and a type, or `:=` and a value");
            return None;
        }
        Some(VarDecl {
            names,
            ty,
            init,
            span: self.span_from(start),
        })
    }

    fn param_entry(&mut self) -> Option<ParamDecl> {
        let start = self.start();
        let name = self.ident("a param name")?;
        if !self.expect(&T::Colon) {
            return None;
        }
        let ty = self.ty();
        if !self.expect(&T::Assign) {
            return None;
        }
        let default = self.expr();
        let prompt = match self.kind().clone() {
            T::Str(s) => {
                self.bump();
                Some(s)
            }
            _ => None,
        };
        // `range LO..HI`: `range` is not a keyword, only a name in this place.
        let range = if self.at(&T::Ident) && self.text_of(self.tok()).eq_ignore_ascii_case("range")
        {
            self.bump();
            let lo = self.expr();
            if !self.expect(&T::DotDot) {
                return None;
            }
            Some((lo, self.expr()))
        } else {
            None
        };
        Some(ParamDecl {
            name,
            ty,
            default,
            prompt,
            range,
            span: self.span_from(start),
        })
    }

    // ----- routines -------------------------------------------------------------------

    fn routine_kind(&self) -> Option<RoutineKind> {
        match self.kind() {
            T::Function => Some(RoutineKind::Function),
            T::Procedure => Some(RoutineKind::Procedure),
            T::Transform => Some(RoutineKind::Transform),
            _ => None,
        }
    }

    fn routine(&mut self) -> Option<Routine> {
        let start = self.start();
        let kind = self.routine_kind()?;
        self.bump();
        if !self.enter() {
            self.recover();
            return None;
        }
        let r = self.routine_rest(start, kind);
        self.leave();
        r
    }

    /// At `extern`, `external` or `forward` (ordinary names elsewhere).
    fn at_extern(&self) -> bool {
        self.at(&T::Ident) && {
            let w = self.text_of(self.tok());
            ["extern", "external", "forward"]
                .iter()
                .any(|k| k.eq_ignore_ascii_case(w))
        }
    }

    /// At a Pascal `TYPE name =` section (not part of the language: SPEC §3, §9).
    fn at_type_section(&self) -> bool {
        self.at(&T::Ident)
            && self.text_of(self.tok()).eq_ignore_ascii_case("type")
            && *self.nth(1) == T::Ident
            && *self.nth(2) == T::Eq
    }

    /// Reports a `TYPE` section once and skips it up to the next declaration or `begin`.
    fn skip_type_section(&mut self) {
        let kw = self.bump();
        self.report(
            Diagnostic::error("`type` sections are not supported", kw.span)
                .with_primary_text("delete this section")
                .with_note(
                    "the report's record types are built in: `color` (r, g, b), `reccoul` \
                     (coul: color; w, n: real), `alfa`; files are read with `load(...)`",
                ),
        );
        while !self.at(&T::Eof) && !self.at(&T::Begin) && !is_decl_start(self.kind()) {
            self.bump();
        }
    }

    fn routine_rest(&mut self, start: usize, kind: RoutineKind) -> Option<Routine> {
        let name = match self.ident("a routine name") {
            Some(n) => n,
            None => {
                self.recover();
                self.eat(&T::Semi);
                return None;
            }
        };
        let sig = self.signature(kind);
        if !self.expect(&T::Semi) && !self.at_extern() {
            self.recover();
            self.eat(&T::Semi);
        }
        if self.at_extern() {
            self.bump();
            self.expect(&T::Semi);
            return Some(Routine {
                kind,
                name,
                sig,
                body: RoutineBody::Extern,
                span: self.span_from(start),
            });
        }
        let mut decls = Vec::new();
        while is_decl_start(self.kind()) || self.at_type_section() {
            if self.at_type_section() {
                self.skip_type_section();
                continue;
            }
            if self.at(&T::Uses) {
                let t = self.tok().span;
                self.report(Diagnostic::error("`uses` is only allowed at file level", t));
            }
            self.decl_section(&mut decls, false);
        }
        let body = if self.at(&T::Begin) {
            self.block()
        } else {
            self.error_here(&format!(
                "expected `begin` (the body of `{}`) or `extern`",
                crate::diag::clip(&name.name, crate::lexer::SHOWN_TOKEN)
            ));
            self.recover();
            let s = self.start();
            Block {
                stmts: Vec::new(),
                span: Span::new(self.file, s, s),
            }
        };
        // The routine's closing `;` (a final `end.` of the file belongs to the file).
        if !self.at(&T::Dot) && !self.eat(&T::Semi) {
            let e = self.prev_end();
            let d = Diagnostic::error(
                format!(
                    "expected `;` after the body of `{}`, found {}",
                    crate::diag::clip(&name.name, crate::lexer::SHOWN_TOKEN),
                    self.found()
                ),
                Span::new(self.file, e, e),
            )
            .with_note_if(self.at(&T::Else), ELSE_NOTE);
            self.report(d);
        }
        Some(Routine {
            kind,
            name,
            sig,
            body: RoutineBody::Block { decls, body },
            span: self.span_from(start),
        })
    }

    /// `[ '(' groups ')' ] [':' type]`
    fn signature(&mut self, kind: RoutineKind) -> Signature {
        let mut params = Vec::new();
        if self.eat(&T::LParen) {
            if !self.at(&T::RParen) {
                while let Some(g) = self.param_group() {
                    params.push(g);
                    if !self.eat(&T::Semi) {
                        break;
                    }
                }
            }
            if !self.expect(&T::RParen) {
                // Skip to the `)` of this list if it is on the way; never past a `;`+keyword.
                while !matches!(self.kind(), T::RParen | T::Eof | T::Begin | T::End)
                    && !is_decl_start(self.kind())
                {
                    if self.at(&T::Semi) && !matches!(self.nth(1), T::Ident | T::Var) {
                        break;
                    }
                    self.bump();
                }
                self.eat(&T::RParen);
            }
        }
        let ret = if self.at(&T::Colon) {
            let colon = self.bump();
            let t = self.ty();
            if kind != RoutineKind::Function {
                self.report(Diagnostic::error(
                    "only a function has a result type",
                    colon.span,
                ));
            }
            Some(t)
        } else {
            if kind == RoutineKind::Function {
                let e = self.prev_end();
                self.report(Diagnostic::error(
                    format!(
                        "expected `:` and the function's result type, found {}",
                        self.found()
                    ),
                    Span::new(self.file, e, e),
                ));
            }
            None
        };
        Signature { params, ret }
    }

    fn param_group(&mut self) -> Option<ParamGroup> {
        let start = self.start();
        if let Some(kind) = self.routine_kind() {
            self.bump();
            if !self.enter() {
                return None;
            }
            let name = self.ident("a parameter name");
            let sig = self.signature(kind);
            self.leave();
            let name = name?;
            return Some(ParamGroup {
                mode: ParamMode::Routine(kind),
                names: vec![name],
                ty: None,
                sig: Some(Box::new(sig)),
                span: self.span_from(start),
            });
        }
        let mode = if self.eat(&T::Var) {
            ParamMode::Var
        } else {
            ParamMode::Value
        };
        let mut names = vec![self.ident("a parameter name")?];
        while self.eat(&T::Comma) {
            names.push(self.ident("a parameter name")?);
        }
        if !self.expect(&T::Colon) {
            return None;
        }
        let ty = self.ty();
        Some(ParamGroup {
            mode,
            names,
            ty: Some(ty),
            sig: None,
            span: self.span_from(start),
        })
    }

    // ----- types ----------------------------------------------------------------------

    fn ty(&mut self) -> TypeExpr {
        let start = self.start();
        if !self.enter() {
            return TypeExpr::Named(self.missing_ident());
        }
        let t = self.ty_inner(start);
        self.leave();
        t
    }

    fn ty_inner(&mut self, start: usize) -> TypeExpr {
        let packed = self.eat(&T::Packed);
        if self.eat(&T::Array) {
            let bad = |p: &Parser| {
                let s = p.start();
                TypeExpr::Named(Ident::new("", Span::new(p.file, s, s)))
            };
            if !self.expect(&T::LBracket) {
                return bad(self);
            }
            let lo = self.expr();
            if !self.expect(&T::DotDot) {
                return bad(self);
            }
            let hi = self.expr();
            if self.at(&T::Comma) {
                let sp = self.tok().span;
                self.report(Diagnostic::error("arrays have one dimension", sp));
                return bad(self);
            }
            if !self.expect(&T::RBracket) || !self.expect(&T::Of) {
                return bad(self);
            }
            let elem = self.ty();
            return TypeExpr::Array {
                lo: Box::new(lo),
                hi: Box::new(hi),
                elem: Box::new(elem),
                span: self.span_from(start),
            };
        }
        if packed {
            self.error_here("expected `array` after `packed`");
        }
        match self.ident("a type") {
            Some(i) => TypeExpr::Named(i),
            None => TypeExpr::Named(self.missing_ident()),
        }
    }

    // ----- statements -----------------------------------------------------------------

    fn block(&mut self) -> Block {
        let start = self.start();
        self.expect(&T::Begin);
        let stmts = self.stmt_list(&[T::End]);
        if !self.expect(&T::End) {
            // `end` missing: resume at the enclosing level.
        }
        Block {
            stmts,
            span: self.span_from(start),
        }
    }

    /// Statements separated by `;` up to one of `closers` (not consumed).
    fn stmt_list(&mut self, closers: &[T]) -> Vec<Stmt> {
        let mut stmts = Vec::new();
        loop {
            let before = self.pos;
            let s = self.stmt();
            // An empty statement in a list carries nothing (`begin end`, `x := 1;;`).
            if !matches!(s.kind, StmtKind::Empty) {
                stmts.push(s);
            }
            if self.eat(&T::Semi) {
                continue;
            }
            if closers.contains(self.kind()) || self.at(&T::Eof) || is_decl_start(self.kind()) {
                break;
            }
            // Something that is neither `;` nor a closer: report and resume.
            let want = closers
                .iter()
                .map(|c| c.describe())
                .collect::<Vec<_>>()
                .join(" or ");
            let msg = format!("expected `;` or {want}, found {}", self.found());
            let span = self.tok().span;
            if starts_stmt(self.kind()) && self.pos > 0 {
                // Most likely a `;` forgotten at the end of the previous statement.
                let e = self.prev_end();
                let d = Diagnostic::error(msg, Span::new(self.file, e, e))
                    .with_primary_text("a `;` may be missing here")
                    .with_label(span, "the next statement starts here");
                self.report(d);
            } else {
                self.report(
                    Diagnostic::error(msg, span).with_note_if(self.at(&T::Else), ELSE_NOTE),
                );
            }
            if self.pos == before || !starts_stmt(self.kind()) {
                self.skip_stray();
                self.eat(&T::Semi);
            }
            if closers.contains(self.kind()) || self.at(&T::Eof) || is_decl_start(self.kind()) {
                break;
            }
        }
        stmts
    }

    fn empty_stmt(&self) -> Stmt {
        let s = if self.pos == 0 {
            self.start()
        } else {
            self.prev_end()
        };
        Stmt {
            kind: StmtKind::Empty,
            span: Span::new(self.file, s, s),
        }
    }

    fn stmt(&mut self) -> Stmt {
        if !starts_stmt(self.kind()) {
            return self.empty_stmt();
        }
        if !self.enter() {
            self.skip_nested_stmt();
            return self.empty_stmt();
        }
        let s = self.stmt_inner();
        self.leave();
        s
    }

    fn stmt_inner(&mut self) -> Stmt {
        let start = self.start();
        let kind = match self.kind() {
            T::Ident => return self.assign_or_call(),
            T::Begin => StmtKind::Block(self.block()),
            T::If => {
                self.bump();
                let cond = self.expr();
                self.expect_skipping(&T::Then);
                let then_branch = Box::new(self.stmt());
                let else_branch = if self.eat(&T::Else) {
                    Some(Box::new(self.stmt()))
                } else {
                    None
                };
                StmtKind::If {
                    cond,
                    then_branch,
                    else_branch,
                }
            }
            T::For => {
                self.bump();
                let var = self
                    .ident("the loop variable")
                    .unwrap_or_else(|| self.missing_ident());
                self.expect(&T::Assign);
                let from = self.expr();
                let downto = match self.kind() {
                    T::To => false,
                    T::Downto => true,
                    _ => {
                        self.error_here("expected `to` or `downto`");
                        false
                    }
                };
                if matches!(self.kind(), T::To | T::Downto) {
                    self.bump();
                }
                let to = self.expr();
                self.expect_skipping(&T::Do);
                let body = Box::new(self.stmt());
                StmtKind::For {
                    var,
                    from,
                    to,
                    downto,
                    body,
                }
            }
            T::While => {
                self.bump();
                let cond = self.expr();
                self.expect_skipping(&T::Do);
                StmtKind::While {
                    cond,
                    body: Box::new(self.stmt()),
                }
            }
            T::Repeat => {
                self.bump();
                let body = self.stmt_list(&[T::Until]);
                self.expect(&T::Until);
                let cond = self.expr();
                StmtKind::Repeat { body, cond }
            }
            T::With => {
                self.bump();
                let mut records = vec![self.expr()];
                while self.eat(&T::Comma) {
                    records.push(self.expr());
                }
                self.expect_skipping(&T::Do);
                StmtKind::With {
                    records,
                    body: Box::new(self.stmt()),
                }
            }
            T::Draw => {
                self.bump();
                let mut figs = vec![self.expr()];
                while self.eat(&T::Comma) {
                    figs.push(self.expr());
                }
                StmtKind::Draw(figs)
            }
            _ => return self.empty_stmt(),
        };
        Stmt {
            kind,
            span: self.span_from(start),
        }
    }

    fn assign_or_call(&mut self) -> Stmt {
        let start = self.start();
        let target = self.postfix();
        if self.at(&T::Assign) {
            let op = self.bump();
            let value = self.expr();
            if !matches!(
                target.kind,
                ExprKind::Name(_)
                    | ExprKind::Field { .. }
                    | ExprKind::Index { .. }
                    | ExprKind::Error
            ) {
                self.report(
                    Diagnostic::error("cannot assign to this", target.span)
                        .with_primary_text("not a variable, field or array element")
                        .with_label(op.span, ""),
                );
            }
            return Stmt {
                kind: StmtKind::Assign { target, value },
                span: self.span_from(start),
            };
        }
        let kind = match target.kind {
            ExprKind::Name(callee) => StmtKind::Call {
                callee,
                args: Vec::new(),
            },
            ExprKind::Call { callee, args } => StmtKind::Call { callee, args },
            ExprKind::Error => StmtKind::Empty,
            _ => {
                let span = target.span;
                let msg = if self.at(&T::Eq) {
                    "expected a statement; did you mean `:=`?".to_string()
                } else {
                    format!("expected `:=` after this, found {}", self.found())
                };
                let d = Diagnostic::error(msg, span)
                    .with_note("a field or element alone is not a statement");
                self.report(d);
                StmtKind::Empty
            }
        };
        if matches!(kind, StmtKind::Call { .. }) && self.at(&T::Eq) {
            let span = self.tok().span;
            self.report(
                Diagnostic::error("expected `:=`, found `=`", span)
                    .with_primary_text("assignment is written `:=`"),
            );
            self.bump();
            let value = self.expr();
            let target = match kind {
                StmtKind::Call { callee, args } if args.is_empty() => {
                    let span = callee.span;
                    Expr {
                        kind: ExprKind::Name(callee),
                        span,
                    }
                }
                _ => Expr {
                    kind: ExprKind::Error,
                    span,
                },
            };
            return Stmt {
                kind: StmtKind::Assign { target, value },
                span: self.span_from(start),
            };
        }
        Stmt {
            kind,
            span: self.span_from(start),
        }
    }

    // ----- expressions ----------------------------------------------------------------

    fn error_expr(&self, start: usize) -> Expr {
        let end = self.prev_end().max(start);
        Expr {
            kind: ExprKind::Error,
            span: Span::new(self.file, start, end),
        }
    }

    fn expr(&mut self) -> Expr {
        let start = self.start();
        if !self.enter() {
            return self.error_expr(start);
        }
        let e = self.relational();
        self.leave();
        e
    }

    fn relational(&mut self) -> Expr {
        let start = self.start();
        let lhs = self.simple();
        let Some(op) = rel_op(self.kind()) else {
            return lhs;
        };
        self.bump();
        let rhs = self.simple();
        let e = binary(op, lhs, rhs, self.span_from(start));
        if rel_op(self.kind()).is_some() {
            let span = self.tok().span;
            self.report(
                Diagnostic::error("comparisons cannot be chained", span)
                    .with_note("use parentheses and `and`: (a < b) and (b < c)"),
            );
            self.bump();
            let _ = self.simple();
            return self.error_expr(start);
        }
        e
    }

    fn simple(&mut self) -> Expr {
        let start = self.start();
        let sign = match self.kind() {
            T::Minus => Some(UnaryOp::Neg),
            T::Plus => Some(UnaryOp::Plus),
            _ => None,
        };
        let mut lhs = if let Some(op) = sign {
            self.bump();
            let operand = self.term();
            Expr {
                kind: ExprKind::Unary {
                    op,
                    operand: Box::new(operand),
                },
                span: self.span_from(start),
            }
        } else {
            self.term()
        };
        let mut chain = 0;
        loop {
            let op = match self.kind() {
                T::Plus => BinaryOp::Add,
                T::Minus => BinaryOp::Sub,
                T::Or => BinaryOp::Or,
                _ => break,
            };
            // Each operator of a chain deepens the (left-leaning) tree: count it.
            if !self.enter() {
                break;
            }
            chain += 1;
            self.bump();
            let rhs = self.term();
            lhs = binary(op, lhs, rhs, self.span_from(start));
        }
        self.depth -= chain;
        lhs
    }

    fn term(&mut self) -> Expr {
        let start = self.start();
        let mut lhs = self.factor();
        let mut chain = 0;
        loop {
            let op = match self.kind() {
                T::Star => BinaryOp::Mul,
                T::Slash => BinaryOp::Div,
                T::Div => BinaryOp::IntDiv,
                T::Mod => BinaryOp::Mod,
                T::And => BinaryOp::And,
                _ => break,
            };
            if !self.enter() {
                break;
            }
            chain += 1;
            self.bump();
            let rhs = self.factor();
            lhs = binary(op, lhs, rhs, self.span_from(start));
        }
        self.depth -= chain;
        lhs
    }

    fn factor(&mut self) -> Expr {
        let start = self.start();
        let op = match self.kind() {
            T::Not => UnaryOp::Not,
            T::Minus => UnaryOp::Neg,
            T::Plus => UnaryOp::Plus,
            _ => return self.postfix(),
        };
        self.bump();
        if !self.enter() {
            return self.error_expr(start);
        }
        let operand = self.factor();
        self.leave();
        Expr {
            kind: ExprKind::Unary {
                op,
                operand: Box::new(operand),
            },
            span: self.span_from(start),
        }
    }

    fn postfix(&mut self) -> Expr {
        let start = self.start();
        let mut e = self.primary();
        let mut chain = 0;
        loop {
            if matches!(self.kind(), T::LParen | T::Dot | T::LBracket) {
                if !self.enter() {
                    break;
                }
                chain += 1;
            }
            match self.kind() {
                T::LParen => {
                    let lp = self.bump();
                    let args = self.args(&T::RParen);
                    e = match e.kind {
                        ExprKind::Name(callee) => Expr {
                            kind: ExprKind::Call { callee, args },
                            span: self.span_from(start),
                        },
                        ExprKind::Error => self.error_expr(start),
                        _ => {
                            self.report(
                                Diagnostic::error("only a routine name can be called", lp.span)
                                    .with_label(e.span, "this is not a name"),
                            );
                            self.error_expr(start)
                        }
                    };
                }
                T::Dot if matches!(self.nth(1), T::Ident) => {
                    self.bump();
                    let t = self.bump();
                    let field = Ident::new(self.text_of(&t), t.span);
                    e = Expr {
                        kind: ExprKind::Field {
                            base: Box::new(e),
                            field,
                        },
                        span: self.span_from(start),
                    };
                }
                T::LBracket => {
                    self.bump();
                    let index = self.expr();
                    if self.at(&T::Comma) {
                        let sp = self.tok().span;
                        self.report(Diagnostic::error(
                            "arrays have one dimension: one index only",
                            sp,
                        ));
                        while self.eat(&T::Comma) {
                            let _ = self.expr();
                        }
                    }
                    self.expect(&T::RBracket);
                    e = Expr {
                        kind: ExprKind::Index {
                            base: Box::new(e),
                            index: Box::new(index),
                        },
                        span: self.span_from(start),
                    };
                }
                _ => break,
            }
        }
        self.depth -= chain;
        e
    }

    /// Comma-separated expressions up to `close` (consumed).
    fn args(&mut self, close: &T) -> Vec<Expr> {
        let mut args = Vec::new();
        if self.eat(close) {
            return args;
        }
        loop {
            args.push(self.expr());
            if !self.eat(&T::Comma) {
                break;
            }
        }
        if !self.expect(close) {
            // Skip a garbled argument tail up to the closer, staying inside the statement.
            let mut depth = 0usize;
            while !self.at(&T::Eof) && !is_sync(self.kind()) {
                if self.at(close) && depth == 0 {
                    self.bump();
                    break;
                }
                match self.kind() {
                    T::LParen | T::LBracket | T::LVec => depth += 1,
                    T::RParen | T::RBracket | T::RVec => depth = depth.saturating_sub(1),
                    _ => {}
                }
                self.bump();
            }
        }
        args
    }

    fn primary(&mut self) -> Expr {
        let start = self.start();
        let kind = match self.kind().clone() {
            T::Int(v) => ExprKind::Int(v),
            T::Real(v) => ExprKind::Real(v),
            T::Str(s) => ExprKind::Str(s),
            T::True => ExprKind::Bool(true),
            T::False => ExprKind::Bool(false),
            T::Ident => {
                let t = self.bump();
                return Expr {
                    kind: ExprKind::Name(Ident::new(self.text_of(&t), t.span)),
                    span: t.span,
                };
            }
            T::LParen => {
                self.bump();
                let inner = self.expr();
                self.expect(&T::RParen);
                // Parentheses are not a node; widen the span to include them.
                return Expr {
                    kind: inner.kind,
                    span: self.span_from(start),
                };
            }
            T::LVec => {
                self.bump();
                let comps = self.args(&T::RVec);
                let span = self.span_from(start);
                if !(2..=3).contains(&comps.len())
                    && !comps.iter().any(|c| matches!(c.kind, ExprKind::Error))
                {
                    self.report(Diagnostic::error(
                        format!(
                            "a vector literal has 2 or 3 components, not {}",
                            comps.len()
                        ),
                        span,
                    ));
                }
                return Expr {
                    kind: ExprKind::Vector(comps),
                    span,
                };
            }
            _ => {
                self.error_here("expected an expression");
                return self.error_expr(start);
            }
        };
        self.bump();
        Expr {
            kind,
            span: self.span_from(start),
        }
    }
}

fn starts_stmt(k: &T) -> bool {
    matches!(
        k,
        T::Ident | T::Begin | T::If | T::For | T::While | T::Repeat | T::With | T::Draw
    )
}

fn rel_op(k: &T) -> Option<BinaryOp> {
    Some(match k {
        T::Eq => BinaryOp::Eq,
        T::Ne => BinaryOp::Ne,
        T::Lt => BinaryOp::Lt,
        T::Le => BinaryOp::Le,
        T::Gt => BinaryOp::Gt,
        T::Ge => BinaryOp::Ge,
        _ => return None,
    })
}

fn binary(op: BinaryOp, lhs: Expr, rhs: Expr, span: Span) -> Expr {
    Expr {
        kind: ExprKind::Binary {
            op,
            lhs: Box::new(lhs),
            rhs: Box::new(rhs),
        },
        span,
    }
}

#[cfg(test)]
#[path = "parser_tests.rs"]
mod tests;
