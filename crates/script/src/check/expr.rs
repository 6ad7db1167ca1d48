//! Expressions: literals, operators, names (with "did you mean" notes) and global constants.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn error_expr(span: Span) -> Expr {
        Expr {
            kind: ExprKind::Lit(Value::Real(0.0)),
            ty: Type::Error,
            span,
        }
    }

    pub(super) fn expr(&mut self, cx: &mut Ctx, e: &ast::Expr) -> Expr {
        let span = e.span;
        let lit = |v: Value, ty: Type| Expr {
            kind: ExprKind::Lit(v),
            ty,
            span,
        };
        match &e.kind {
            ast::ExprKind::Int(i) => lit(Value::Int(*i), Type::Int),
            ast::ExprKind::Real(r) => lit(Value::Real(*r), Type::Real),
            ast::ExprKind::Str(s) => lit(Value::Str(s.as_str().into()), Type::Str),
            ast::ExprKind::Bool(b) => lit(Value::Bool(*b), Type::Bool),
            ast::ExprKind::Error => Self::error_expr(span),
            ast::ExprKind::Vector(items) => {
                if items.len() < 2 || items.len() > 3 {
                    self.err("a vector has two or three components", span);
                    return Self::error_expr(span);
                }
                let mut comps: Vec<Expr> = items
                    .iter()
                    .map(|c| {
                        let x = self.expr(cx, c);
                        self.coerce(x, &Type::Real, "a vector component")
                    })
                    .collect();
                if comps.len() == 2 {
                    comps.push(Expr {
                        kind: ExprKind::Lit(Value::Real(0.0)),
                        ty: Type::Real,
                        span,
                    });
                }
                let arr: [Expr; 3] = match comps.try_into() {
                    Ok(a) => a,
                    Err(_) => return Self::error_expr(span),
                };
                Expr {
                    kind: ExprKind::Vector(Box::new(arr)),
                    ty: Type::Vector,
                    span,
                }
            }
            ast::ExprKind::Name(id) => self.name(cx, id),
            ast::ExprKind::Call { callee, args } => match self.call(cx, callee, args, span, true) {
                Some((call, ty)) => Expr {
                    kind: ExprKind::Call(Box::new(call)),
                    ty,
                    span,
                },
                None => Self::error_expr(span),
            },
            ast::ExprKind::Field { base, field } => {
                let b = self.expr(cx, base);
                if b.ty.is_error() {
                    return Self::error_expr(span);
                }
                let Some((idx, fty)) = b.ty.field(&field.key) else {
                    self.diags.push(
                        Diagnostic::error(
                            format!("{} has no field `{}`", b.ty, field.name),
                            field.span,
                        )
                        .with_note(format!("its fields are: {}", b.ty.field_names())),
                    );
                    return Self::error_expr(span);
                };
                let kind = match b.kind {
                    ExprKind::Place(p) => ExprKind::Place(PlaceExpr::Field(Box::new(p), idx)),
                    _ => ExprKind::FieldOf(Box::new(b), idx),
                };
                Expr {
                    kind,
                    ty: fty,
                    span,
                }
            }
            ast::ExprKind::Index { base, index } => {
                let b = self.expr(cx, base);
                let i = self.expr(cx, index);
                if b.ty.is_error() {
                    return Self::error_expr(span);
                }
                let Type::Array(a) = &b.ty else {
                    self.err(
                        format!("only arrays can be indexed, not {}", b.ty),
                        base.span,
                    );
                    return Self::error_expr(span);
                };
                let a = a.clone();
                let i = self.coerce(i, &Type::Int, "an array index");
                let kind = match b.kind {
                    ExprKind::Place(p) => ExprKind::Place(PlaceExpr::Index {
                        base: Box::new(p),
                        index: Box::new(i),
                        lo: a.lo,
                        hi: a.hi,
                    }),
                    _ => ExprKind::IndexOf {
                        base: Box::new(b),
                        index: Box::new(i),
                        lo: a.lo,
                        hi: a.hi,
                    },
                };
                Expr {
                    kind,
                    ty: a.elem.clone(),
                    span,
                }
            }
            ast::ExprKind::Unary { op, operand } => {
                let x = self.expr(cx, operand);
                let (op, ty) = match (op, &x.ty) {
                    (_, Type::Error) => return Self::error_expr(span),
                    (ast::UnaryOp::Plus, Type::Int | Type::Real | Type::Vector) => return x,
                    (ast::UnaryOp::Neg, Type::Int) => (UnOp::NegInt, Type::Int),
                    (ast::UnaryOp::Neg, Type::Real) => (UnOp::NegReal, Type::Real),
                    (ast::UnaryOp::Neg, Type::Vector) => (UnOp::NegVec, Type::Vector),
                    (ast::UnaryOp::Not, Type::Bool) => (UnOp::Not, Type::Bool),
                    (op, t) => {
                        let o = match op {
                            ast::UnaryOp::Not => "not",
                            _ => "a sign",
                        };
                        self.err(format!("{o} cannot be applied to {t}"), span);
                        return Self::error_expr(span);
                    }
                };
                Expr {
                    kind: ExprKind::Unary(op, Box::new(x)),
                    ty,
                    span,
                }
            }
            ast::ExprKind::Binary { op, lhs, rhs } => {
                let l = self.expr(cx, lhs);
                let r = self.expr(cx, rhs);
                self.binary(*op, l, r, span)
            }
        }
    }

    pub(super) fn binary(&mut self, op: ast::BinaryOp, l: Expr, r: Expr, span: Span) -> Expr {
        use ast::BinaryOp as A;
        if l.ty.is_error() || r.ty.is_error() {
            return Self::error_expr(span);
        }
        let widen = |e: Expr| -> Expr {
            if e.ty == Type::Int {
                let s = e.span;
                Expr {
                    kind: ExprKind::Widen(Box::new(e)),
                    ty: Type::Real,
                    span: s,
                }
            } else {
                e
            }
        };
        let mk = |op: BinOp, l: Expr, r: Expr, ty: Type| Expr {
            kind: ExprKind::Binary(op, Box::new(l), Box::new(r)),
            ty,
            span,
        };
        let (lt, rt) = (l.ty.clone(), r.ty.clone());
        let num = lt.is_numeric() && rt.is_numeric();
        let ints = lt == Type::Int && rt == Type::Int;
        let cmp = |o: A| match o {
            A::Eq => Some(CmpOp::Eq),
            A::Ne => Some(CmpOp::Ne),
            A::Lt => Some(CmpOp::Lt),
            A::Le => Some(CmpOp::Le),
            A::Gt => Some(CmpOp::Gt),
            A::Ge => Some(CmpOp::Ge),
            _ => None,
        };
        match op {
            A::Add | A::Sub | A::Mul if ints => {
                let o = match op {
                    A::Add => BinOp::AddInt,
                    A::Sub => BinOp::SubInt,
                    _ => BinOp::MulInt,
                };
                return mk(o, l, r, Type::Int);
            }
            A::Add | A::Sub | A::Mul | A::Div if num => {
                let o = match op {
                    A::Add => BinOp::AddReal,
                    A::Sub => BinOp::SubReal,
                    A::Mul => BinOp::MulReal,
                    _ => BinOp::DivReal,
                };
                return mk(o, widen(l), widen(r), Type::Real);
            }
            A::Add | A::Sub if lt == Type::Vector && rt == Type::Vector => {
                let o = if op == A::Add {
                    BinOp::AddVec
                } else {
                    BinOp::SubVec
                };
                return mk(o, l, r, Type::Vector);
            }
            A::Mul if lt == Type::Vector && rt.is_numeric() => {
                return mk(BinOp::MulVecReal, l, widen(r), Type::Vector);
            }
            A::Mul if lt.is_numeric() && rt == Type::Vector => {
                return mk(BinOp::MulRealVec, widen(l), r, Type::Vector);
            }
            A::Div if lt == Type::Vector && rt.is_numeric() => {
                return mk(BinOp::DivVecReal, l, widen(r), Type::Vector);
            }
            A::IntDiv | A::Mod if ints => {
                let o = if op == A::IntDiv {
                    BinOp::DivInt
                } else {
                    BinOp::Mod
                };
                return mk(o, l, r, Type::Int);
            }
            A::And | A::Or if lt == Type::Bool && rt == Type::Bool => {
                let o = if op == A::And { BinOp::And } else { BinOp::Or };
                return mk(o, l, r, Type::Bool);
            }
            _ => {}
        }
        if let Some(c) = cmp(op) {
            let ordered = !matches!(c, CmpOp::Eq | CmpOp::Ne);
            let family = if ints {
                Some(CmpTy::Int)
            } else if num {
                Some(CmpTy::Real)
            } else if lt == rt {
                match lt {
                    Type::Bool => Some(CmpTy::Bool),
                    Type::Str => Some(CmpTy::Str),
                    Type::Vector | Type::Color if !ordered => Some(CmpTy::Vec),
                    Type::Fig if !ordered => Some(CmpTy::Fig),
                    _ => None,
                }
            } else {
                None
            };
            if let Some(f) = family {
                let (l, r) = if f == CmpTy::Real {
                    (widen(l), widen(r))
                } else {
                    (l, r)
                };
                return mk(BinOp::Cmp(c, f), l, r, Type::Bool);
            }
        }
        let name = match op {
            A::Add => "+",
            A::Sub => "-",
            A::Mul => "*",
            A::Div => "/",
            A::IntDiv => "div",
            A::Mod => "mod",
            A::And => "and",
            A::Or => "or",
            A::Eq => "=",
            A::Ne => "<>",
            A::Lt => "<",
            A::Le => "<=",
            A::Gt => ">",
            A::Ge => ">=",
        };
        let hint = match op {
            A::IntDiv | A::Mod => " (div and mod take integers; use / for reals)",
            _ => "",
        };
        self.err(
            format!("`{name}` cannot be applied to {lt} and {rt}{hint}"),
            span,
        );
        Self::error_expr(span)
    }

    /// A bare name in an expression.
    pub(super) fn name(&mut self, cx: &mut Ctx, id: &ast::Ident) -> Expr {
        let span = id.span;
        // 1. Fields of the records opened by `with`, innermost first.
        for (slot, ty) in cx.withs.iter().rev() {
            if let Some((idx, fty)) = ty.field(&id.key) {
                // `h`, `l`, `s` are a colour's r, g, b under their HLS names: a local of that
                // name (a sum `s`, say) is hidden here, which is easy to miss.
                let alias = *ty == Type::Color && matches!(id.key.as_str(), "h" | "l" | "s");
                if alias
                    && matches!(cx.names.get(&id.key), Some(LSym::Slot(_)))
                    && cx.warned_aliases.insert((*slot, id.key.clone()))
                {
                    let field = ["r", "g", "b"][idx as usize];
                    let mut d = Diagnostic::error(
                        format!(
                            "`{}` here is the colour's field {field} (its HLS name), not the local `{}`",
                            id.key, id.key
                        ),
                        span,
                    )
                    .with_note(
                        "inside `with`, a colour's h, l, s name its r, g, b; rename the local to reach it",
                    );
                    d.severity = soltex_syntax::Severity::Warning;
                    self.diags.push(d);
                }
                return Expr {
                    kind: ExprKind::Place(PlaceExpr::Field(Box::new(PlaceExpr::Local(*slot)), idx)),
                    ty: fty,
                    span,
                };
            }
        }
        // 2. Locals and parameters.
        if let Some(sym) = cx.names.get(&id.key) {
            return match sym.clone() {
                LSym::Slot(s) => {
                    let ty = cx.frame[s as usize].ty.clone();
                    if let Type::Routine(sig) = &ty {
                        if sig.params.is_empty() && sig.ret.is_some() {
                            let call = Call {
                                callee: Callee::Param(s),
                                args: vec![],
                                span,
                            };
                            let ty = sig.ret.clone().unwrap_or(Type::Error);
                            return Expr {
                                kind: ExprKind::Call(Box::new(call)),
                                ty,
                                span,
                            };
                        }
                        return Expr {
                            kind: ExprKind::Routine(RoutineRef::Local(s)),
                            ty,
                            span,
                        };
                    }
                    Expr {
                        kind: ExprKind::Place(PlaceExpr::Local(s)),
                        ty,
                        span,
                    }
                }
                LSym::Const(v, ty) => Expr {
                    kind: ExprKind::Lit(v),
                    ty,
                    span,
                },
            };
        }
        // The current function's own name: its result when it has parameters.
        if let Some(r) = cx.routine
            && self.routines[r as usize].ast.name.key == id.key
            && !self.sig_of(r).params.is_empty()
            && let Some(s) = cx.frame.iter().position(|l| l.kind == LocalKind::Result)
        {
            return Expr {
                kind: ExprKind::Place(PlaceExpr::Local(s as Slot)),
                ty: cx.frame[s].ty.clone(),
                span,
            };
        }
        // 3. Globals.
        if let Some(sym) = self.globals.get(&id.key).cloned() {
            return match sym {
                GSym::Var(g) => {
                    let ty = self.global_defs[g as usize].ty.clone();
                    Expr {
                        kind: ExprKind::Place(PlaceExpr::Global(g)),
                        ty,
                        span,
                    }
                }
                GSym::Const(c) => match self.global_const(c) {
                    Some((v, ty)) => Expr {
                        kind: ExprKind::Lit(v),
                        ty,
                        span,
                    },
                    None => Self::error_expr(span),
                },
                GSym::Routine(rid) => {
                    let sig = self.sig_of(rid);
                    if sig.params.is_empty() {
                        match self.call(cx, id, &[], span, true) {
                            Some((call, ty)) => Expr {
                                kind: ExprKind::Call(Box::new(call)),
                                ty,
                                span,
                            },
                            None => Self::error_expr(span),
                        }
                    } else {
                        Expr {
                            kind: ExprKind::Routine(RoutineRef::User(rid)),
                            ty: Type::Routine(sig),
                            span,
                        }
                    }
                }
            };
        }
        // 4. Built-ins, called without parentheses.
        if let Some(b) = builtins::lookup(&id.key) {
            return match self.call(cx, id, &[], span, true) {
                Some((call, ty)) => Expr {
                    kind: ExprKind::Call(Box::new(call)),
                    ty,
                    span,
                },
                None => {
                    let _ = b;
                    Self::error_expr(span)
                }
            };
        }
        if id.key == "pi" {
            return Expr {
                kind: ExprKind::Lit(Value::Real(std::f64::consts::PI)),
                ty: Type::Real,
                span,
            };
        }
        let d = Diagnostic::error(format!("unknown name `{}`", id.name), span);
        let d = self.with_suggestion(d, cx, &id.key);
        self.diags.push(d);
        Self::error_expr(span)
    }

    /// Adds "did you mean …?" when a name in scope is one or two edits away. Only while
    /// fewer errors than are shown ([`soltex_syntax::diag::MAX_SHOWN`]) were found: a search
    /// for an error nobody sees is skipped, so 5 000 unknown names against 10 000 globals
    /// cost 20 searches, each bounded (see [`suggest`]).
    pub(super) fn with_suggestion(&self, d: Diagnostic, cx: &Ctx, key: &str) -> Diagnostic {
        let shown = soltex_syntax::diag::MAX_SHOWN;
        let errors = self
            .diags
            .iter()
            .filter(|d| d.severity == soltex_syntax::Severity::Error)
            .take(shown)
            .count();
        if errors >= shown {
            return d;
        }
        let names = cx
            .names
            .keys()
            .map(String::as_str)
            .chain(self.globals.keys().map(String::as_str))
            .chain(builtins::BUILTINS.iter().map(|b| b.name));
        match suggest(key, names) {
            Some(n) => d.with_note(format!("did you mean `{n}`?")),
            None => d,
        }
    }

    pub(super) fn global_const(&mut self, idx: usize) -> Option<(Value, Type)> {
        match std::mem::replace(&mut self.consts[idx], ConstState::InProgress) {
            ConstState::Done(v, t) => {
                self.consts[idx] = ConstState::Done(v.clone(), t.clone());
                Some((v, t))
            }
            ConstState::Failed => {
                self.consts[idx] = ConstState::Failed;
                None
            }
            ConstState::InProgress => {
                self.consts[idx] = ConstState::Failed;
                None
            }
            ConstState::Pending(c) => {
                let mut cx = Ctx::new(None);
                // A constant referring to itself comes back here as InProgress.
                let e = self.expr(&mut cx, &c.value);
                if let ConstState::Failed = self.consts[idx] {
                    self.err(
                        format!(
                            "the constant `{}` is defined in terms of itself",
                            c.name.name
                        ),
                        c.name.span,
                    );
                    return None;
                }
                let (e, ty) = match &c.ty {
                    Some(t) => {
                        let ty = self.resolve_type(t);
                        (self.coerce(e, &ty, "the constant's value"), ty)
                    }
                    None => {
                        let ty = e.ty.clone();
                        (e, ty)
                    }
                };
                match self.const_value(&e) {
                    Some(v) => {
                        self.consts[idx] = ConstState::Done(v.clone(), ty.clone());
                        Some((v, ty))
                    }
                    None => {
                        self.consts[idx] = ConstState::Failed;
                        None
                    }
                }
            }
        }
    }
}
