//! Statements: blocks and statement lists (with their recovery), `if`/`for`/`while`/`repeat`/
//! `with`/`draw`, assignments and calls.

use super::*;

impl Parser<'_> {
    pub(super) fn block(&mut self) -> Block {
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
    pub(super) fn stmt_list(&mut self, closers: &[T]) -> Vec<Stmt> {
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

    pub(super) fn empty_stmt(&self) -> Stmt {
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

    pub(super) fn stmt(&mut self) -> Stmt {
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

    pub(super) fn stmt_inner(&mut self) -> Stmt {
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

    pub(super) fn assign_or_call(&mut self) -> Stmt {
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
}

fn starts_stmt(k: &T) -> bool {
    matches!(
        k,
        T::Ident | T::Begin | T::If | T::For | T::While | T::Repeat | T::With | T::Draw
    )
}
