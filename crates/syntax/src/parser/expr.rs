//! Expressions: relational (not chained), additive and multiplicative chains, signs, postfix
//! field and index access, calls and primaries.

use super::*;

impl Parser<'_> {
    pub(super) fn error_expr(&self, start: usize) -> Expr {
        let end = self.prev_end().max(start);
        Expr {
            kind: ExprKind::Error,
            span: Span::new(self.file, start, end),
        }
    }

    pub(super) fn expr(&mut self) -> Expr {
        let start = self.start();
        if !self.enter() {
            return self.error_expr(start);
        }
        let e = self.relational();
        self.leave();
        e
    }

    pub(super) fn relational(&mut self) -> Expr {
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

    pub(super) fn simple(&mut self) -> Expr {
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

    pub(super) fn term(&mut self) -> Expr {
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

    pub(super) fn factor(&mut self) -> Expr {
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

    pub(super) fn postfix(&mut self) -> Expr {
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
    pub(super) fn args(&mut self, close: &T) -> Vec<Expr> {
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

    pub(super) fn primary(&mut self) -> Expr {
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
