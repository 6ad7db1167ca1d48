//! Declarations: type expressions, constant folding (`const` values, array bounds), routine
//! signatures and `extern` lines.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn resolve_type(&mut self, t: &ast::TypeExpr) -> Type {
        match t {
            ast::TypeExpr::Named(id) => match id.key.as_str() {
                "real" => Type::Real,
                "integer" => Type::Int,
                "boolean" => Type::Bool,
                "vector" => Type::Vector,
                "color" => Type::Color,
                "reccoul" => Type::RecCoul,
                "alfa" | "string" => Type::Str,
                "fig" => Type::Fig,
                _ => {
                    self.diags.push(
                        Diagnostic::error(format!("unknown type `{}`", id.name), id.span).with_note(
                            "the types are real, integer, boolean, vector, color, reccoul, alfa, fig \
                             and array[lo..hi] of T (TYPE sections are not supported)",
                        ),
                    );
                    Type::Error
                }
            },
            ast::TypeExpr::Array { lo, hi, elem, span } => {
                let lo_v = self.const_int(lo);
                let hi_v = self.const_int(hi);
                let elem = self.resolve_type(elem);
                match (lo_v, hi_v) {
                    (Some(lo), Some(hi)) => {
                        if hi < lo || hi.saturating_sub(lo) >= MAX_ARRAY_LEN {
                            self.err(
                                format!("array bounds {lo}..{hi} are empty or too large (at most {MAX_ARRAY_LEN} elements)"),
                                *span,
                            );
                            return Type::Error;
                        }
                        Type::Array(Arc::new(ArrayType { lo, hi, elem }))
                    }
                    _ => Type::Error,
                }
            }
        }
    }

    pub(super) fn const_int(&mut self, e: &ast::Expr) -> Option<i64> {
        let mut cx = Ctx::new(None);
        let x = self.expr(&mut cx, e);
        if x.ty.is_error() {
            return None;
        }
        if x.ty != Type::Int {
            self.err(
                format!("an array bound must be an integer constant, not {}", x.ty),
                e.span,
            );
            return None;
        }
        match self.const_value(&x) {
            Some(Value::Int(i)) => Some(i),
            _ => None,
        }
    }

    /// Evaluates a constant expression, reporting it when it is not one.
    pub(super) fn const_value(&mut self, e: &Expr) -> Option<Value> {
        if e.ty.is_error() {
            return None;
        }
        if !is_const(e) {
            self.err(
                "this must be a constant expression (literals, constants and pure built-ins)",
                e.span,
            );
            return None;
        }
        match crate::interp::eval_const(e) {
            Ok(v) => Some(v),
            Err(err) => {
                self.diags.push(err.into_diagnostic());
                None
            }
        }
    }

    pub(super) fn resolve_sig(
        &mut self,
        sig: &ast::Signature,
        kind: ast::RoutineKind,
    ) -> RoutineSig {
        let mut params = Vec::new();
        if kind == ast::RoutineKind::Transform {
            params.push(ParamSig {
                mode: Mode::Value,
                ty: Type::Fig,
            });
        }
        for g in &sig.params {
            let (mode, ty) = self.group_type(g);
            for _ in &g.names {
                params.push(ParamSig {
                    mode,
                    ty: ty.clone(),
                });
            }
        }
        let ret = match (&sig.ret, kind) {
            (Some(t), _) => Some(self.resolve_type(t)),
            (None, ast::RoutineKind::Function) => Some(Type::Error),
            (None, _) => None,
        };
        RoutineSig { params, ret }
    }

    pub(super) fn group_type(&mut self, g: &ast::ParamGroup) -> (Mode, Type) {
        match g.mode {
            ast::ParamMode::Value | ast::ParamMode::Var => {
                let mode = if g.mode == ast::ParamMode::Var {
                    Mode::Var
                } else {
                    Mode::Value
                };
                let ty = match &g.ty {
                    Some(t) => self.resolve_type(t),
                    None => Type::Error,
                };
                (mode, ty)
            }
            ast::ParamMode::Routine(k) => {
                let sig = match &g.sig {
                    Some(s) => self.resolve_sig(s, k),
                    None => RoutineSig {
                        params: vec![],
                        ret: None,
                    },
                };
                (Mode::Value, Type::Routine(Arc::new(sig)))
            }
        }
    }

    pub(super) fn check_extern(&mut self, r: &'a ast::Routine) {
        let mut n: usize = r.sig.params.iter().map(|g| g.names.len()).sum();
        if r.kind == ast::RoutineKind::Transform {
            n += 1;
        }
        match self.globals.get(&r.name.key) {
            Some(GSym::Routine(id)) => {
                let sig = self.routines[*id as usize].sig.clone();
                let have = sig.map_or(0, |s| s.params.len());
                if have != n {
                    let other = self.routines[*id as usize].ast.name.span;
                    self.diags.push(
                        Diagnostic::error(
                            format!("`{}` is declared extern with {n} parameter(s) but the routine has {have}", r.name.name),
                            r.name.span,
                        )
                        .with_label(other, "the routine is defined here"),
                    );
                }
            }
            Some(_) => self.err(format!("`{}` is declared extern but is a variable or constant", r.name.name), r.name.span),
            None => match builtins::lookup(&r.name.key) {
                Some(b) => {
                    if !b.arity_ok(n) {
                        self.diags.push(
                            Diagnostic::error(
                                format!("`{}` is declared extern with {n} parameter(s); the built-in is {}", r.name.name, b.describe()),
                                r.name.span,
                            )
                            .with_note(if r.kind == ast::RoutineKind::Transform {
                                "a transform's listed parameters follow the figure it is applied to"
                            } else {
                                "extern lines are checked against the built-in's arity"
                            }),
                        );
                    }
                }
                None => self.diags.push(
                    Diagnostic::error(
                        format!("`{}` is declared extern but names no built-in and no routine of a used module", r.name.name),
                        r.name.span,
                    )
                    .with_note("add a `uses 'file.stx';` line for the module that defines it"),
                ),
            },
        }
    }
}

/// Whether an expression can be evaluated at check time.
fn is_const(e: &Expr) -> bool {
    match &e.kind {
        ExprKind::Lit(_) => true,
        ExprKind::Place(_) | ExprKind::Routine(_) => false,
        ExprKind::FieldOf(b, _) | ExprKind::Widen(b) | ExprKind::Unary(_, b) => is_const(b),
        ExprKind::IndexOf { base, index, .. } => is_const(base) && is_const(index),
        ExprKind::Vector(c) => c.iter().all(is_const),
        ExprKind::Binary(_, l, r) => is_const(l) && is_const(r),
        ExprKind::Call(c) => {
            matches!(c.callee, Callee::Builtin(b) if builtins::BUILTINS.iter().any(|x| x.id == b && x.kind == Kind::Pure))
                && c.args
                    .iter()
                    .all(|a| matches!(a, Arg::Value(e) if is_const(e)))
        }
    }
}
