//! Routine bodies and statements: locals, `with`, assignment targets and coercion.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn routine_body(&mut self, id: RoutineId) -> Body {
        let r = self.routines[id as usize].ast;
        let sig = self.sig_of(id);
        let mut cx = Ctx::new(Some(id));
        let mut i = 0;
        if r.kind == ast::RoutineKind::Transform {
            cx.slot("figure", Type::Fig, LocalKind::Param);
            i = 1;
        }
        for g in &r.sig.params {
            for name in &g.names {
                let p = &sig.params[i];
                i += 1;
                let kind = match (g.mode, p.mode) {
                    (ast::ParamMode::Routine(_), _) => LocalKind::RoutineParam,
                    (_, Mode::Var) => LocalKind::VarParam,
                    _ => LocalKind::Param,
                };
                if cx.names.contains_key(&name.key) {
                    self.diags.push(dup_error(name, "parameter"));
                }
                let s = cx.slot(&name.name, p.ty.clone(), kind);
                cx.names.insert(name.key.clone(), LSym::Slot(s));
            }
        }
        if let Some(ret) = &sig.ret {
            cx.slot(&r.name.name, ret.clone(), LocalKind::Result);
        }
        let mut stmts = Vec::new();
        let ast::RoutineBody::Block { decls, body } = &r.body else {
            return Body::default();
        };
        for d in decls {
            match d {
                ast::Item::Var(v) => {
                    let ty = v.ty.as_ref().map(|t| self.resolve_type(t));
                    let init = v.init.as_ref().map(|e| self.expr(&mut cx, e));
                    let ty = match (ty, &init) {
                        (Some(t), _) => t,
                        (None, Some(e)) if !matches!(e.ty, Type::Void | Type::Routine(_)) => {
                            e.ty.clone()
                        }
                        _ => Type::Error,
                    };
                    for name in &v.names {
                        if cx.names.contains_key(&name.key) {
                            self.diags.push(dup_error(name, "local"));
                        }
                        let s = cx.slot(&name.name, ty.clone(), LocalKind::Var);
                        cx.names.insert(name.key.clone(), LSym::Slot(s));
                        if let Some(e) = &init {
                            let value = self.coerce(e.clone(), &ty, "the initial value");
                            stmts.push(Stmt {
                                kind: StmtKind::Assign {
                                    target: PlaceExpr::Local(s),
                                    value,
                                },
                                span: v.span,
                            });
                        }
                    }
                }
                ast::Item::Const(c) => {
                    let e = self.expr(&mut cx, &c.value);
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
                    if cx.names.contains_key(&c.name.key) {
                        self.diags.push(dup_error(&c.name, "local"));
                    }
                    let v = self
                        .const_value(&e)
                        .unwrap_or_else(|| Value::default_of(&ty));
                    let ty = if let Value::Int(_) = v { Type::Int } else { ty };
                    cx.names.insert(c.name.key.clone(), LSym::Const(v, ty));
                }
                ast::Item::Routine(nr) => self.err(
                    format!(
                        "nested routines are not supported: declare `{}` at file level",
                        nr.name.name
                    ),
                    nr.name.span,
                ),
                ast::Item::Param(p) => self.err("params are declared at file level only", p.span),
                ast::Item::Uses { span, .. } => self.err("`uses` belongs at file level", *span),
                ast::Item::Stmt(s) => self.stmt(&mut cx, s, &mut stmts),
            }
        }
        for s in &body.stmts {
            self.stmt(&mut cx, s, &mut stmts);
        }
        Body {
            frame: cx.frame,
            stmts,
        }
    }

    pub(super) fn block(&mut self, cx: &mut Ctx, s: &ast::Stmt) -> Vec<Stmt> {
        let mut out = Vec::new();
        self.stmt(cx, s, &mut out);
        out
    }

    pub(super) fn cond(&mut self, cx: &mut Ctx, e: &ast::Expr, what: &str) -> Expr {
        let c = self.expr(cx, e);
        if c.ty != Type::Bool && !c.ty.is_error() {
            self.err(
                format!("the condition of {what} must be boolean, not {}", c.ty),
                e.span,
            );
        }
        c
    }

    pub(super) fn stmt(&mut self, cx: &mut Ctx, s: &ast::Stmt, out: &mut Vec<Stmt>) {
        let span = s.span;
        let kind = match &s.kind {
            ast::StmtKind::Empty => return,
            ast::StmtKind::Block(b) => {
                for s in &b.stmts {
                    self.stmt(cx, s, out);
                }
                return;
            }
            ast::StmtKind::Assign { target, value } => {
                let Some((place, ty)) = self.assign_target(cx, target) else {
                    let _ = self.expr(cx, value);
                    return;
                };
                self.note_place_write(cx, &place, target.span);
                let v = self.expr(cx, value);
                let v = self.coerce(v, &ty, "the assigned value");
                StmtKind::Assign {
                    target: place,
                    value: v,
                }
            }
            ast::StmtKind::Call { callee, args } => {
                let Some(call) = self.call(cx, callee, args, span, false) else {
                    return;
                };
                StmtKind::Call(call.0)
            }
            ast::StmtKind::If {
                cond,
                then_branch,
                else_branch,
            } => {
                let c = self.cond(cx, cond, "`if`");
                let t = self.block(cx, then_branch);
                let e = else_branch
                    .as_ref()
                    .map(|e| self.block(cx, e))
                    .unwrap_or_default();
                StmtKind::If {
                    cond: c,
                    then_branch: t,
                    else_branch: e,
                }
            }
            ast::StmtKind::While { cond, body } => {
                let c = self.cond(cx, cond, "`while`");
                StmtKind::While {
                    cond: c,
                    body: self.block(cx, body),
                }
            }
            ast::StmtKind::Repeat { body, cond } => {
                let mut b = Vec::new();
                for s in body {
                    self.stmt(cx, s, &mut b);
                }
                let c = self.cond(cx, cond, "`until`");
                StmtKind::Repeat { body: b, cond: c }
            }
            ast::StmtKind::For {
                var,
                from,
                to,
                downto,
                body,
            } => {
                let target = ast::Expr {
                    kind: ast::ExprKind::Name(var.clone()),
                    span: var.span,
                };
                let place = self.assign_target(cx, &target);
                if let Some((p, _)) = &place {
                    self.note_place_write(cx, p, var.span);
                }
                let f = self.expr(cx, from);
                let t = self.expr(cx, to);
                let b = self.block(cx, body);
                let Some((p, ty)) = place else { return };
                if ty != Type::Int && !ty.is_error() {
                    self.err(
                        format!("a `for` variable must be an integer, not {ty}"),
                        var.span,
                    );
                    return;
                }
                let f = self.coerce(f, &Type::Int, "the start of the loop");
                let t = self.coerce(t, &Type::Int, "the end of the loop");
                let limit = cx.slot("for limit", Type::Int, LocalKind::Hidden);
                StmtKind::For {
                    var: p,
                    from: f,
                    to: t,
                    limit,
                    downto: *downto,
                    body: b,
                }
            }
            ast::StmtKind::With { records, body } => {
                let mut slots = Vec::new();
                for r in records {
                    let e = self.expr(cx, r);
                    let place = match e.kind {
                        ExprKind::Place(p) if e.ty.is_record() => p,
                        _ => {
                            if !e.ty.is_error() {
                                self.err(
                                    format!("`with` needs a record variable (vector, color or reccoul), not {}", e.ty),
                                    r.span,
                                );
                            }
                            continue;
                        }
                    };
                    let slot = cx.slot("with record", e.ty.clone(), LocalKind::Hidden);
                    cx.withs.push((slot, e.ty.clone()));
                    cx.with_places.insert(slot, place.clone());
                    slots.push((slot, place));
                }
                let mut inner = self.block(cx, body);
                for (slot, place) in slots.into_iter().rev() {
                    cx.withs.pop();
                    inner = vec![Stmt {
                        kind: StmtKind::With {
                            slot,
                            record: place,
                            body: inner,
                        },
                        span,
                    }];
                }
                out.extend(inner);
                return;
            }
            ast::StmtKind::Draw(figs) => {
                let mut v = Vec::new();
                for f in figs {
                    let e = self.expr(cx, f);
                    if e.ty != Type::Fig && !e.ty.is_error() {
                        self.err(format!("`draw` takes figures, not {}", e.ty), f.span);
                    }
                    v.push(e);
                }
                self.effect(cx, Effect::Builtin("draw", Kind::Scene), span);
                StmtKind::Draw(v)
            }
        };
        out.push(Stmt { kind, span });
    }

    /// The place an assignment writes: a variable, field or element, or the current
    /// function's result.
    pub(super) fn assign_target(
        &mut self,
        cx: &mut Ctx,
        target: &ast::Expr,
    ) -> Option<(PlaceExpr, Type)> {
        if let ast::ExprKind::Name(id) = &target.kind
            && let Some(r) = cx.routine
            && self.routines[r as usize].ast.name.key == id.key
            && !cx.names.contains_key(&id.key)
            && !cx.withs.iter().any(|(_, t)| t.field(&id.key).is_some())
        {
            return match cx.frame.iter().position(|l| l.kind == LocalKind::Result) {
                Some(s) => Some((PlaceExpr::Local(s as Slot), cx.frame[s].ty.clone())),
                None => {
                    self.err(
                        format!("`{}` is a procedure: it has no result to assign", id.name),
                        id.span,
                    );
                    None
                }
            };
        }
        let e = self.expr(cx, target);
        if e.ty.is_error() {
            return None;
        }
        match e.kind {
            ExprKind::Place(p) => {
                if let PlaceExpr::Local(s) = &p
                    && cx.frame[*s as usize].kind == LocalKind::RoutineParam
                {
                    self.err("a routine parameter cannot be assigned", target.span);
                    return None;
                }
                Some((p, e.ty))
            }
            _ => {
                self.err(
                    "this cannot be assigned: it is not a variable, a field or an array element",
                    target.span,
                );
                None
            }
        }
    }

    /// Converts `e` to `ty` (widening integers), or reports the mismatch.
    pub(super) fn coerce(&mut self, e: Expr, ty: &Type, what: &str) -> Expr {
        if e.ty == *ty || e.ty.is_error() || ty.is_error() {
            return e;
        }
        if *ty == Type::Real && e.ty == Type::Int {
            let span = e.span;
            return Expr {
                kind: ExprKind::Widen(Box::new(e)),
                ty: Type::Real,
                span,
            };
        }
        self.err(format!("{what} is {} but {ty} is expected", e.ty), e.span);
        Expr {
            kind: ExprKind::Lit(Value::default_of(ty)),
            ty: Type::Error,
            span: e.span,
        }
    }
}
