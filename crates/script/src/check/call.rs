//! Calls: user routines (argument modes, routine-valued arguments) and built-ins.

use super::*;

impl<'a> Checker<'a> {
    /// Resolves and checks a call. `want_value`: the call stands in an expression.
    pub(super) fn call(
        &mut self,
        cx: &mut Ctx,
        callee: &ast::Ident,
        args: &[ast::Expr],
        span: Span,
        want_value: bool,
    ) -> Option<(Call, Type)> {
        // A routine parameter of the current routine.
        if let Some(LSym::Slot(s)) = cx.names.get(&callee.key).cloned() {
            let Type::Routine(sig) = cx.frame[s as usize].ty.clone() else {
                self.err(
                    format!("`{}` is a variable, not a routine", callee.name),
                    callee.span,
                );
                return None;
            };
            let args = self.user_args(cx, callee, &sig, args, span)?;
            let ty = self.result_type(&sig, callee, want_value)?;
            return Some((
                Call {
                    callee: Callee::Param(s),
                    args,
                    span,
                },
                ty,
            ));
        }
        match self.globals.get(&callee.key).cloned() {
            Some(GSym::Routine(id)) => {
                let sig = self.sig_of(id);
                self.note_call(cx, id);
                let args = self.user_args(cx, callee, &sig, args, span)?;
                let ty = self.result_type(&sig, callee, want_value)?;
                return Some((
                    Call {
                        callee: Callee::User(id),
                        args,
                        span,
                    },
                    ty,
                ));
            }
            Some(_) => {
                self.err(
                    format!("`{}` is a variable or constant, not a routine", callee.name),
                    callee.span,
                );
                return None;
            }
            None => {}
        }
        let Some(b) = builtins::lookup(&callee.key) else {
            for a in args {
                let _ = self.expr(cx, a);
            }
            let d = Diagnostic::error(format!("unknown routine `{}`", callee.name), callee.span);
            let d = self.with_suggestion(d, cx, &callee.key);
            self.diags.push(d);
            return None;
        };
        self.builtin_call(cx, b, callee, args, span, want_value)
    }

    pub(super) fn result_type(
        &mut self,
        sig: &RoutineSig,
        callee: &ast::Ident,
        want_value: bool,
    ) -> Option<Type> {
        match (&sig.ret, want_value) {
            (Some(t), _) => Some(t.clone()),
            (None, false) => Some(Type::Void),
            (None, true) => {
                self.err(
                    format!("`{}` is a procedure: it has no value", callee.name),
                    callee.span,
                );
                None
            }
        }
    }

    pub(super) fn user_args(
        &mut self,
        cx: &mut Ctx,
        callee: &ast::Ident,
        sig: &RoutineSig,
        args: &[ast::Expr],
        span: Span,
    ) -> Option<Vec<Arg>> {
        if args.len() != sig.params.len() {
            for a in args {
                let _ = self.expr(cx, a);
            }
            self.err(
                format!(
                    "`{}` takes {} argument(s), {} given",
                    callee.name,
                    sig.params.len(),
                    args.len()
                ),
                span,
            );
            return None;
        }
        let mut out = Vec::new();
        let mut ok = true;
        for (a, p) in args.iter().zip(&sig.params) {
            match self.arg(cx, a, p) {
                Some(x) => out.push(x),
                None => ok = false,
            }
        }
        ok.then_some(out)
    }

    /// One argument for a parameter of a known signature.
    pub(super) fn arg(&mut self, cx: &mut Ctx, a: &ast::Expr, p: &ParamSig) -> Option<Arg> {
        if let Type::Routine(want) = &p.ty {
            return self.routine_arg(cx, a, want).map(Arg::Value);
        }
        match p.mode {
            Mode::Value => {
                let e = self.expr(cx, a);
                if e.ty.is_error() {
                    return None;
                }
                if matches!(e.ty, Type::Void) {
                    self.err("this has no value to pass", a.span);
                    return None;
                }
                let e = self.coerce(e, &p.ty, "the argument");
                (!e.ty.is_error()).then_some(Arg::Value(e))
            }
            Mode::Var => {
                let e = self.expr(cx, a);
                if e.ty.is_error() {
                    return None;
                }
                match e.kind {
                    ExprKind::Place(place) => {
                        if e.ty != p.ty && !p.ty.is_error() {
                            self.err(
                                format!(
                                    "this var argument is {} but the parameter is var {}",
                                    e.ty, p.ty
                                ),
                                a.span,
                            );
                            return None;
                        }
                        self.note_place_write(cx, &place, a.span);
                        Some(Arg::Var(place, a.span))
                    }
                    _ => {
                        self.err(
                            "a var parameter needs a variable, a field or an array element",
                            a.span,
                        );
                        None
                    }
                }
            }
        }
    }

    pub(super) fn routine_arg(
        &mut self,
        cx: &mut Ctx,
        a: &ast::Expr,
        want: &Arc<RoutineSig>,
    ) -> Option<Expr> {
        let ast::ExprKind::Name(id) = &a.kind else {
            self.err(
                format!(
                    "expected the name of a routine ({})",
                    Type::Routine(want.clone())
                ),
                a.span,
            );
            return None;
        };
        let (r, sig) = if let Some(LSym::Slot(s)) = cx.names.get(&id.key) {
            match &cx.frame[*s as usize].ty {
                Type::Routine(sig) => (RoutineRef::Local(*s), sig.clone()),
                t => {
                    self.err(format!("`{}` is {t}, not a routine", id.name), a.span);
                    return None;
                }
            }
        } else if let Some(GSym::Routine(rid)) = self.globals.get(&id.key) {
            let rid = *rid;
            self.note_call(cx, rid);
            (RoutineRef::User(rid), self.sig_of(rid))
        } else {
            let what = if builtins::lookup(&id.key).is_some() {
                "built-ins cannot be passed as routine arguments; wrap it in a function"
            } else {
                "no routine of that name"
            };
            self.err(format!("`{}`: {what}", id.name), a.span);
            return None;
        };
        if !sig_compatible(&sig, want) {
            self.err(
                format!(
                    "`{}` is {} but {} is expected",
                    id.name,
                    Type::Routine(sig.clone()),
                    Type::Routine(want.clone())
                ),
                a.span,
            );
            return None;
        }
        Some(Expr {
            kind: ExprKind::Routine(r),
            ty: Type::Routine(sig),
            span: a.span,
        })
    }

    pub(super) fn builtin_call(
        &mut self,
        cx: &mut Ctx,
        b: &'static Builtin,
        callee: &ast::Ident,
        args: &[ast::Expr],
        span: Span,
        want_value: bool,
    ) -> Option<(Call, Type)> {
        let candidates: Vec<&builtins::Sig> =
            b.sigs.iter().filter(|s| s.arity_ok(args.len())).collect();
        let Some(first) = candidates.first() else {
            for a in args {
                let _ = self.expr(cx, a);
            }
            self.diags.push(
                Diagnostic::error(
                    format!("`{}` does not take {} argument(s)", callee.name, args.len()),
                    span,
                )
                .with_note(format!("expected {}", b.describe())),
            );
            return None;
        };
        match b.kind {
            Kind::ExternOnly => {
                self.diags.push(
                    Diagnostic::error(
                        format!(
                            "`{}` is accepted in extern lines only; it does nothing here",
                            callee.name
                        ),
                        span,
                    )
                    .with_note(
                        "figures come from load('file.obj') or a generator such as sphere(...)",
                    ),
                );
                return None;
            }
            Kind::Scene | Kind::Random | Kind::Output => {
                self.effect(cx, Effect::Builtin(b.name, b.kind), span)
            }
            Kind::Pure | Kind::NoOp => {}
        }
        // Check each argument once, by the parameter family of the first overload (overloads
        // differ only in scalar types).
        let mut hir_args = Vec::new();
        let mut ok = true;
        for (i, a) in args.iter().enumerate() {
            let p = first
                .params
                .get(i)
                .copied()
                .or(first.rest)
                .unwrap_or(P::Any);
            let arg = match p {
                P::Fn3 => self
                    .routine_arg(cx, a, &Arc::new(builtins::fn3_sig()))
                    .map(Arg::Value),
                P::VarVector => self.arg(
                    cx,
                    a,
                    &ParamSig {
                        mode: Mode::Var,
                        ty: Type::Vector,
                    },
                ),
                _ => {
                    let e = self.expr(cx, a);
                    if matches!(e.ty, Type::Void) {
                        self.err("this has no value to pass", a.span);
                        None
                    } else if matches!(e.ty, Type::Routine(_)) && p != P::Fn3 {
                        self.err("a routine cannot be passed here", a.span);
                        None
                    } else {
                        (!e.ty.is_error()).then_some(Arg::Value(e))
                    }
                }
            };
            match arg {
                Some(x) => hir_args.push(x),
                None => ok = false,
            }
        }
        if !ok {
            return None;
        }
        let arg_ty = |a: &Arg| match a {
            Arg::Value(e) => e.ty.clone(),
            Arg::Var(..) => Type::Vector,
        };
        let fits = |s: &builtins::Sig, exact: bool| {
            hir_args.iter().enumerate().all(|(i, a)| {
                let p = s.params.get(i).copied().or(s.rest).unwrap_or(P::Any);
                let t = arg_ty(a);
                match p {
                    P::Any | P::Fn3 | P::VarVector => true,
                    P::VecArray => matches!(&t, Type::Array(at) if at.elem == Type::Vector),
                    _ => {
                        let want = p.ty().unwrap_or(Type::Error);
                        if exact { want == t } else { want.accepts(&t) }
                    }
                }
            })
        };
        let chosen = candidates
            .iter()
            .find(|s| fits(s, true))
            .or_else(|| candidates.iter().find(|s| fits(s, false)));
        let Some(sig) = chosen else {
            let given: Vec<String> = hir_args.iter().map(|a| arg_ty(a).to_string()).collect();
            self.diags.push(
                Diagnostic::error(
                    format!(
                        "`{}` cannot be called with ({})",
                        callee.name,
                        given.join(", ")
                    ),
                    span,
                )
                .with_note(format!("expected {}", b.describe())),
            );
            return None;
        };
        // Widen integer arguments where the overload wants reals.
        let mut final_args = Vec::new();
        for (i, a) in hir_args.into_iter().enumerate() {
            let p = sig.params.get(i).copied().or(sig.rest).unwrap_or(P::Any);
            final_args.push(match (a, p.ty()) {
                (Arg::Value(e), Some(t)) if p != P::Fn3 => {
                    Arg::Value(self.coerce(e, &t, "the argument"))
                }
                (a, _) => a,
            });
        }
        if b.id == builtins::B::InitText2
            && let Some(Arg::Value(Expr {
                kind: ExprKind::Routine(RoutineRef::User(rid)),
                ..
            })) = final_args.get(7)
        {
            self.table_fns.push((*rid, span));
        }
        let ty = match sig.ret {
            R::None if want_value => {
                self.err(
                    format!("`{}` is a procedure: it has no value", callee.name),
                    callee.span,
                );
                return None;
            }
            r => r.ty(),
        };
        Some((
            Call {
                callee: Callee::Builtin(b.id),
                args: final_args,
                span,
            },
            ty,
        ))
    }
}

fn sig_compatible(have: &RoutineSig, want: &RoutineSig) -> bool {
    have.params.len() == want.params.len()
        && have.ret == want.ret
        && have
            .params
            .iter()
            .zip(&want.params)
            .all(|(a, b)| a.mode == b.mode && a.ty == b.ty)
}
