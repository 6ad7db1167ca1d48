//! File level and declarations: the header, `uses`, `const`/`var`/`param` sections, routines
//! (signatures, `extern`, the report's `type` sections skipped) and type expressions.

use super::*;

impl Parser<'_> {
    pub(super) fn file(&mut self) -> File {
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

    pub(super) fn after_final_end(&mut self) {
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

    pub(super) fn end_of_top_stmt(&mut self) {
        if self.at(&T::Eof) || self.eat(&T::Semi) {
            return;
        }
        self.expect(&T::Semi);
        self.recover();
    }

    pub(super) fn header(&mut self) -> Option<Header> {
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
    pub(super) fn decl_section(&mut self, items: &mut Vec<Item>, top: bool) {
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
    pub(super) fn end_entry(&mut self, before: usize) {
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

    pub(super) fn uses(&mut self, items: &mut Vec<Item>) {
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

    pub(super) fn const_entry(&mut self) -> Option<ConstDecl> {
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

    pub(super) fn var_entry(&mut self) -> Option<VarDecl> {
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

    pub(super) fn param_entry(&mut self) -> Option<ParamDecl> {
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

    pub(super) fn routine_kind(&self) -> Option<RoutineKind> {
        match self.kind() {
            T::Function => Some(RoutineKind::Function),
            T::Procedure => Some(RoutineKind::Procedure),
            T::Transform => Some(RoutineKind::Transform),
            _ => None,
        }
    }

    pub(super) fn routine(&mut self) -> Option<Routine> {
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
    pub(super) fn at_extern(&self) -> bool {
        self.at(&T::Ident) && {
            let w = self.text_of(self.tok());
            ["extern", "external", "forward"]
                .iter()
                .any(|k| k.eq_ignore_ascii_case(w))
        }
    }

    /// At a Pascal `TYPE name =` section (not part of the language: SPEC §3, §9).
    pub(super) fn at_type_section(&self) -> bool {
        self.at(&T::Ident)
            && self.text_of(self.tok()).eq_ignore_ascii_case("type")
            && *self.nth(1) == T::Ident
            && *self.nth(2) == T::Eq
    }

    /// Reports a `TYPE` section once and skips it up to the next declaration or `begin`.
    pub(super) fn skip_type_section(&mut self) {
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

    pub(super) fn routine_rest(&mut self, start: usize, kind: RoutineKind) -> Option<Routine> {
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
    pub(super) fn signature(&mut self, kind: RoutineKind) -> Signature {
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

    pub(super) fn param_group(&mut self) -> Option<ParamGroup> {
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

    pub(super) fn ty(&mut self) -> TypeExpr {
        let start = self.start();
        if !self.enter() {
            return TypeExpr::Named(self.missing_ident());
        }
        let t = self.ty_inner(start);
        self.leave();
        t
    }

    pub(super) fn ty_inner(&mut self, start: usize) -> TypeExpr {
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
}
