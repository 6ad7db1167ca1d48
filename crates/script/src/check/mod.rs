//! The checker: syntax trees of the scene and its modules → one resolved, typed [`Hir`].
//!
//! Owns name resolution (case-insensitive; `with` fields shadow locals shadow globals shadow
//! built-ins), typing with integer → real widening, `extern` lines, constant folding of
//! `const` declarations and array bounds, the signatures the renderer expects of BUMP,
//! MODIFCOUL and FOG, and the purity rule of texture functions (docs/language.md). It reports every
//! error it can in one pass. Knows nothing about files or the scene being built.
//!
//! This file holds the checker's state and its passes over the items; the rest, one `impl
//! Checker` block each: [`decls`] (types, constants, signatures, `extern`), [`entry`] (the
//! texture entry points), [`stmt`] (bodies and statements), [`expr`] (expressions and names),
//! [`call`] (calls), [`purity`] (the purity rule) and [`suggest`] ("did you mean").

use crate::builtins::{self, Builtin, Kind, P, R};
use crate::hir::*;
use crate::types::{ArrayType, Mode, ParamSig, RoutineSig, Type};
use crate::value::Value;
use soltex_syntax::ast;
use soltex_syntax::{Diagnostic, Span};
use std::collections::HashMap;
use std::sync::Arc;

mod call;
mod decls;
mod entry;
mod expr;
mod purity;
mod stmt;
mod suggest;

use purity::Effect;
use suggest::suggest;

/// A `param` declaration as checked.
#[derive(Debug, Clone)]
pub struct ParamDef {
    pub global: GlobalId,
    pub name: String,
    pub ty: Type,
    pub default: Value,
    pub prompt: String,
    /// `range LO..HI` of a real or integer param (LO < HI, both constants).
    pub range: Option<(f64, f64)>,
    pub span: Span,
}

/// The checker's output.
#[derive(Debug, Default)]
pub struct Checked {
    pub hir: Hir,
    pub params: Vec<ParamDef>,
    /// Functions passed to `init_text2` anywhere in the script.
    pub table_fns: Vec<RoutineId>,
}

/// Largest array a declaration may ask for.
const MAX_ARRAY_LEN: i64 = 1 << 20;

#[derive(Clone, Debug)]
enum GSym {
    Var(GlobalId),
    Const(usize),
    Routine(RoutineId),
}

enum ConstState<'a> {
    Pending(&'a ast::ConstDecl),
    InProgress,
    Done(Value, Type),
    Failed,
}

#[derive(Clone, Debug)]
enum LSym {
    Slot(Slot),
    Const(Value, Type),
}

/// The context of one body being checked.
struct Ctx {
    /// The routine whose body this is (`None`: the script's main body).
    routine: Option<RoutineId>,
    frame: Vec<Local>,
    names: HashMap<String, LSym>,
    withs: Vec<(Slot, Type)>,
    /// The record each `with` slot refers to (for the purity rule).
    with_places: HashMap<Slot, PlaceExpr>,
    /// (with slot, name) pairs already warned about (one warning per `with` and name).
    warned_aliases: std::collections::HashSet<(Slot, String)>,
}

impl Ctx {
    fn new(routine: Option<RoutineId>) -> Ctx {
        Ctx {
            routine,
            frame: Vec::new(),
            names: HashMap::new(),
            withs: Vec::new(),
            with_places: HashMap::new(),
            warned_aliases: std::collections::HashSet::new(),
        }
    }

    fn slot(&mut self, name: &str, ty: Type, kind: LocalKind) -> Slot {
        self.frame.push(Local {
            name: name.to_string(),
            ty,
            kind,
        });
        self.frame.len() as Slot - 1
    }
}

struct RoutineInfo<'a> {
    ast: &'a ast::Routine,
    sig: Option<Arc<RoutineSig>>,
}

pub struct Checker<'a> {
    diags: Vec<Diagnostic>,
    globals: HashMap<String, GSym>,
    global_defs: Vec<Global>,
    consts: Vec<ConstState<'a>>,
    routines: Vec<RoutineInfo<'a>>,
    bodies: Vec<Option<Body>>,
    effects: Vec<Vec<(Effect, Span)>>,
    calls: Vec<Vec<RoutineId>>,
    params: Vec<ParamDef>,
    table_fns: Vec<(RoutineId, Span)>,
    /// Where the main body's effects and calls go (not checked for purity).
    main_owner: usize,
}

/// Checks a program made of `files` (modules first, the scene last).
pub fn check(files: &[&ast::File]) -> (Checked, Vec<Diagnostic>) {
    let c = Checker {
        diags: Vec::new(),
        globals: HashMap::new(),
        global_defs: Vec::new(),
        consts: Vec::new(),
        routines: Vec::new(),
        bodies: Vec::new(),
        effects: Vec::new(),
        calls: Vec::new(),
        params: Vec::new(),
        table_fns: Vec::new(),
        main_owner: 0,
    };
    c.run(files)
}

/// Checks a lone expression over the built-ins (for `soltex eval`).
pub fn check_expr(e: &ast::Expr) -> (Expr, Vec<Diagnostic>) {
    let mut c = Checker {
        diags: Vec::new(),
        globals: HashMap::new(),
        global_defs: Vec::new(),
        consts: Vec::new(),
        routines: Vec::new(),
        bodies: Vec::new(),
        effects: vec![Vec::new()],
        calls: vec![Vec::new()],
        params: Vec::new(),
        table_fns: Vec::new(),
        main_owner: 0,
    };
    let mut cx = Ctx::new(None);
    let out = c.expr(&mut cx, e);
    (out, c.diags)
}

fn dup_error(name: &ast::Ident, what: &str) -> Diagnostic {
    Diagnostic::error(format!("`{}` is declared twice", name.name), name.span)
        .with_primary_text(format!("a second {what} with this name"))
}

impl<'a> Checker<'a> {
    fn err(&mut self, msg: impl Into<String>, span: Span) {
        self.diags.push(Diagnostic::error(msg, span));
    }

    fn run(mut self, files: &[&'a ast::File]) -> (Checked, Vec<Diagnostic>) {
        // Pass A: names of constants and routines.
        let mut externs: Vec<&'a ast::Routine> = Vec::new();
        for f in files {
            for item in &f.items {
                match item {
                    ast::Item::Const(c) => {
                        if self.globals.contains_key(&c.name.key) {
                            self.diags.push(dup_error(&c.name, "constant"));
                            continue;
                        }
                        self.consts.push(ConstState::Pending(c));
                        self.globals
                            .insert(c.name.key.clone(), GSym::Const(self.consts.len() - 1));
                    }
                    ast::Item::Routine(r) => match r.body {
                        ast::RoutineBody::Extern => externs.push(r),
                        ast::RoutineBody::Block { .. } => {
                            if self.globals.contains_key(&r.name.key) {
                                self.diags.push(dup_error(&r.name, "routine"));
                                continue;
                            }
                            let id = self.routines.len() as RoutineId;
                            self.routines.push(RoutineInfo { ast: r, sig: None });
                            self.globals.insert(r.name.key.clone(), GSym::Routine(id));
                        }
                    },
                    _ => {}
                }
            }
        }
        let n = self.routines.len();
        self.bodies = (0..n).map(|_| None).collect();
        self.effects = vec![Vec::new(); n + 1];
        self.calls = vec![Vec::new(); n + 1];
        self.main_owner = n;

        // Pass B: typed globals, params, routine signatures.
        for f in files {
            for item in &f.items {
                match item {
                    ast::Item::Var(v) if v.ty.is_some() => {
                        let ty = self.resolve_type(v.ty.as_ref().expect("checked"));
                        for name in &v.names {
                            self.add_global(name, ty.clone(), GlobalKind::Var);
                        }
                    }
                    ast::Item::Param(p) => self.param(p),
                    _ => {}
                }
            }
        }
        for id in 0..n {
            let r = self.routines[id].ast;
            let sig = self.resolve_sig(&r.sig, r.kind);
            self.routines[id].sig = Some(Arc::new(sig));
        }
        for r in &externs {
            self.check_extern(r);
        }

        // Pass C: globals whose type comes from their initialiser, then every body.
        let mut main = Ctx::new(None);
        let mut stmts = Vec::new();
        for f in files {
            for item in &f.items {
                match item {
                    ast::Item::Var(v) => self.global_var_init(&mut main, v, &mut stmts),
                    ast::Item::Stmt(s) => self.stmt(&mut main, s, &mut stmts),
                    _ => {}
                }
            }
            if let Some(b) = &f.main {
                for s in &b.stmts {
                    self.stmt(&mut main, s, &mut stmts);
                }
            }
        }
        for id in 0..n {
            let body = self.routine_body(id as RoutineId);
            self.bodies[id] = Some(body);
        }

        // Texture entry points and their purity.
        let bump = self.entry("bump");
        let modifcoul = self.entry("modifcoul");
        let fog = self.entry("fog");
        if let Some(id) = bump {
            self.check_bump_sig(id);
        }
        if let Some(id) = modifcoul {
            self.check_modifcoul_sig(id);
        }
        if let Some(id) = fog {
            self.check_fog_sig(id);
        }
        let mut roots: Vec<(RoutineId, String)> = Vec::new();
        for (id, what) in [(bump, "BUMP"), (modifcoul, "MODIFCOUL"), (fog, "FOG")] {
            if let Some(id) = id {
                roots.push((id, what.to_string()));
            }
        }
        let table_fns = self.table_fns.clone();
        for (id, _) in &table_fns {
            let name = self.routines[*id as usize].ast.name.name.clone();
            roots.push((*id, format!("{name} (passed to init_text2)")));
        }
        let texture_routines = self.check_purity(&roots);

        let routines = (0..n)
            .map(|id| {
                let r = self.routines[id].ast;
                let body = self.bodies[id].take().unwrap_or_default();
                let result = body
                    .frame
                    .iter()
                    .position(|l| l.kind == LocalKind::Result)
                    .map(|s| s as Slot);
                Routine {
                    name: r.name.name.clone(),
                    key: r.name.key.clone(),
                    sig: self.routines[id].sig.clone().unwrap_or_else(|| {
                        Arc::new(RoutineSig {
                            params: vec![],
                            ret: None,
                        })
                    }),
                    result,
                    body,
                    span: r.span,
                }
            })
            .collect();
        let mut tf: Vec<RoutineId> = table_fns.iter().map(|(id, _)| *id).collect();
        tf.sort_unstable();
        tf.dedup();
        let hir = Hir {
            globals: std::mem::take(&mut self.global_defs),
            routines,
            main: Body {
                frame: main.frame,
                stmts,
            },
            bump,
            modifcoul,
            fog,
            texture_routines,
        };
        (
            Checked {
                hir,
                params: self.params,
                table_fns: tf,
            },
            self.diags,
        )
    }

    fn entry(&self, key: &str) -> Option<RoutineId> {
        match self.globals.get(key) {
            Some(GSym::Routine(id)) => Some(*id),
            _ => None,
        }
    }

    fn add_global(&mut self, name: &ast::Ident, ty: Type, kind: GlobalKind) -> Option<GlobalId> {
        if self.globals.contains_key(&name.key) {
            self.diags.push(dup_error(name, "global"));
            return None;
        }
        let id = self.global_defs.len() as GlobalId;
        self.global_defs.push(Global {
            name: name.name.clone(),
            ty,
            kind,
            span: name.span,
        });
        self.globals.insert(name.key.clone(), GSym::Var(id));
        Some(id)
    }

    fn param(&mut self, p: &'a ast::ParamDecl) {
        let ty = self.resolve_type(&p.ty);
        if !matches!(
            ty,
            Type::Int | Type::Real | Type::Bool | Type::Str | Type::Vector | Type::Error
        ) {
            self.err(
                format!("a param must be real, integer, boolean, alfa or vector, not {ty}"),
                p.ty.span(),
            );
        }
        let mut cx = Ctx::new(None);
        let e = self.expr(&mut cx, &p.default);
        let e = self.coerce(e, &ty, "the param's default");
        let default = self
            .const_value(&e)
            .unwrap_or_else(|| Value::default_of(&ty));
        let range = p
            .range
            .as_ref()
            .and_then(|(lo, hi)| self.param_range(&ty, lo, hi));
        if let Some(global) = self.add_global(&p.name, ty.clone(), GlobalKind::Param) {
            self.params.push(ParamDef {
                global,
                name: p.name.name.clone(),
                ty,
                default,
                prompt: p.prompt.clone().unwrap_or_default(),
                range,
                span: p.span,
            });
        }
    }

    /// A param's `range LO..HI`: two numeric constants, LO below HI, on a real or integer param.
    fn param_range(
        &mut self,
        ty: &Type,
        lo: &'a ast::Expr,
        hi: &'a ast::Expr,
    ) -> Option<(f64, f64)> {
        let span = lo.span.to(hi.span);
        if !matches!(ty, Type::Int | Type::Real | Type::Error) {
            self.err(
                format!("only a real or integer param has a range, not a {ty} one"),
                span,
            );
            return None;
        }
        let mut bound = |e: &'a ast::Expr| {
            let mut cx = Ctx::new(None);
            let x = self.expr(&mut cx, e);
            let x = self.coerce(x, &Type::Real, "a range bound");
            match self.const_value(&x) {
                Some(Value::Real(v)) if v.is_finite() => Some(v),
                Some(Value::Int(v)) => Some(v as f64),
                // Not a constant: `const_value` said so.
                None => None,
                Some(_) => {
                    self.err("a range bound must be a finite number", e.span);
                    None
                }
            }
        };
        let (lo, hi) = (bound(lo)?, bound(hi)?);
        if lo >= hi {
            self.err(format!("this range is empty: {lo} is not below {hi}"), span);
            return None;
        }
        Some((lo, hi))
    }

    fn global_var_init(&mut self, main: &mut Ctx, v: &'a ast::VarDecl, stmts: &mut Vec<Stmt>) {
        let Some(init) = &v.init else { return };
        let e = self.expr(main, init);
        let ids: Vec<Option<GlobalId>> = if v.ty.is_some() {
            v.names
                .iter()
                .map(|n| match self.globals.get(&n.key) {
                    Some(GSym::Var(id)) => Some(*id),
                    _ => None,
                })
                .collect()
        } else {
            if matches!(e.ty, Type::Void) {
                self.err(
                    "this expression has no value to initialise a variable with",
                    init.span,
                );
            }
            let ty = if matches!(e.ty, Type::Void | Type::Routine(_)) {
                Type::Error
            } else {
                e.ty.clone()
            };
            v.names
                .iter()
                .map(|n| self.add_global(n, ty.clone(), GlobalKind::Var))
                .collect()
        };
        for id in ids.into_iter().flatten() {
            let ty = self.global_defs[id as usize].ty.clone();
            let value = self.coerce(e.clone(), &ty, "the initial value");
            stmts.push(Stmt {
                kind: StmtKind::Assign {
                    target: PlaceExpr::Global(id),
                    value,
                },
                span: v.span,
            });
        }
    }
}
