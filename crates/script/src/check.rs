//! The checker: syntax trees of the scene and its modules → one resolved, typed [`Hir`].
//!
//! Owns name resolution (case-insensitive; `with` fields shadow locals shadow globals shadow
//! built-ins), typing with integer → real widening, `extern` lines, constant folding of
//! `const` declarations and array bounds, the signatures the renderer expects of BUMP,
//! MODIFCOUL and FOG, and the purity rule of texture functions (SPEC §5). It reports every
//! error it can in one pass. Knows nothing about files or the scene being built.

use crate::builtins::{self, Builtin, Kind, P, R};
use crate::hir::*;
use crate::types::{ArrayType, Mode, ParamSig, RoutineSig, Type};
use crate::value::Value;
use soltex_syntax::ast;
use soltex_syntax::{Diagnostic, Span};
use std::collections::HashMap;
use std::sync::Arc;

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

/// What a routine does that a texture function may not.
#[derive(Clone, Debug)]
enum Effect {
    GlobalWrite(String),
    Builtin(&'static str, Kind),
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

    // ---------------------------------------------------------------- types and signatures

    fn resolve_type(&mut self, t: &ast::TypeExpr) -> Type {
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

    fn const_int(&mut self, e: &ast::Expr) -> Option<i64> {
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
    fn const_value(&mut self, e: &Expr) -> Option<Value> {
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

    fn resolve_sig(&mut self, sig: &ast::Signature, kind: ast::RoutineKind) -> RoutineSig {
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

    fn group_type(&mut self, g: &ast::ParamGroup) -> (Mode, Type) {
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

    fn check_extern(&mut self, r: &'a ast::Routine) {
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

    // ---------------------------------------------------------------- texture entry points

    fn sig_of(&self, id: RoutineId) -> Arc<RoutineSig> {
        self.routines[id as usize].sig.clone().unwrap_or_else(|| {
            Arc::new(RoutineSig {
                params: vec![],
                ret: None,
            })
        })
    }

    fn sig_error(&mut self, id: RoutineId, what: &str, expected: &str) {
        let r = self.routines[id as usize].ast;
        self.diags.push(
            Diagnostic::error(
                format!("{what} does not have the signature the renderer calls it with"),
                r.name.span,
            )
            .with_note(format!("expected: {expected}")),
        );
    }

    fn check_bump_sig(&mut self, id: RoutineId) {
        let s = self.sig_of(id);
        let real =
            |p: &ParamSig| p.mode == Mode::Value && p.ty.accepts(&Type::Real) && p.ty != Type::Int;
        let ok = (s.params.len() == 3 || s.params.len() == 4)
            && s.params[..3].iter().all(real)
            && s.params
                .get(3)
                .is_none_or(|p| p.ty == Type::Str || p.ty.is_error())
            && s.ret
                .as_ref()
                .is_some_and(|t| *t == Type::Real || t.is_error());
        if !ok {
            self.sig_error(
                id,
                "BUMP",
                "function bump(x, y, z: real [; var nom: alfa]): real",
            );
        }
    }

    fn check_modifcoul_sig(&mut self, id: RoutineId) {
        let s = self.sig_of(id);
        let want: [(Option<Mode>, Type); 10] = [
            (Some(Mode::Value), Type::Vector),
            (Some(Mode::Value), Type::Vector),
            (Some(Mode::Value), Type::Vector),
            (
                Some(Mode::Value),
                Type::Routine(Arc::new(builtins::fn3_sig())),
            ),
            (None, Type::Str),
            (Some(Mode::Var), Type::RecCoul),
            (Some(Mode::Var), Type::Real),
            (Some(Mode::Var), Type::Real),
            (Some(Mode::Var), Type::Real),
            (Some(Mode::Var), Type::Bool),
        ];
        let ok = s.params.len() == 10
            && s.ret.is_none()
            && s.params.iter().zip(want.iter()).all(|(p, (m, t))| {
                m.is_none_or(|m| m == p.mode) && (p.ty == *t || p.ty.is_error())
            });
        if !ok {
            self.sig_error(
                id,
                "MODIFCOUL",
                "procedure modifcoul(oldcoord, coord, normale: vector; function hauteur(x, y, z: real): real; \
                 var nom: alfa; var couleur: reccoul; var tmin, tmax, m: real; var trans: boolean)",
            );
        }
    }

    fn check_fog_sig(&mut self, id: RoutineId) {
        let s = self.sig_of(id);
        let ok = s.params.len() == 3
            && s.ret.is_none()
            && s.params[0]
                == ParamSig {
                    mode: Mode::Value,
                    ty: Type::Vector,
                }
            && s.params[1]
                == ParamSig {
                    mode: Mode::Value,
                    ty: Type::Vector,
                }
            && s.params[2]
                == ParamSig {
                    mode: Mode::Var,
                    ty: Type::Color,
                };
        if !ok {
            self.sig_error(
                id,
                "FOG",
                "procedure fog(point, oeil: vector; var cc: color)",
            );
        }
    }

    /// Texture functions and everything they call may not assign globals nor build the scene
    /// (SPEC §5).
    /// Returns every routine reachable from a root.
    fn check_purity(&mut self, roots: &[(RoutineId, String)]) -> Vec<RoutineId> {
        let n = self.routines.len();
        let mut reported = vec![false; n];
        let mut reachable = vec![false; n];
        for (root, what) in roots {
            // Breadth-first from the root, remembering how each routine was reached.
            let mut parent: Vec<Option<RoutineId>> = vec![None; n];
            let mut seen = vec![false; n];
            let mut queue = std::collections::VecDeque::from([*root]);
            seen[*root as usize] = true;
            while let Some(r) = queue.pop_front() {
                reachable[r as usize] = true;
                if !reported[r as usize] && !self.effects[r as usize].is_empty() {
                    reported[r as usize] = true;
                    let mut chain = vec![self.routines[r as usize].ast.name.name.clone()];
                    let mut at = r;
                    while let Some(p) = parent[at as usize] {
                        chain.push(self.routines[p as usize].ast.name.name.clone());
                        at = p;
                    }
                    chain.reverse();
                    let effects = self.effects[r as usize].clone();
                    for (e, span) in effects {
                        let msg = match e {
                            Effect::GlobalWrite(g) => {
                                format!("texture functions may not assign the global `{g}`")
                            }
                            Effect::Builtin(b, Kind::Scene) => {
                                format!("texture functions may not call `{b}`: it builds the scene")
                            }
                            Effect::Builtin(b, Kind::Random) => {
                                format!(
                                    "texture functions may not call `{b}`: use hasard or noise, which are deterministic"
                                )
                            }
                            Effect::Builtin(b, _) => {
                                format!("texture functions may not call `{b}`")
                            }
                        };
                        self.diags.push(
                            Diagnostic::error(msg, span)
                                .with_note(format!("reached from {what}: {}", chain.join(" → ")))
                                .with_note("texture functions run during rendering, where globals are frozen (SPEC §5)"),
                        );
                    }
                }
                for &c in &self.calls[r as usize] {
                    if (c as usize) < n && !seen[c as usize] {
                        seen[c as usize] = true;
                        parent[c as usize] = Some(r);
                        queue.push_back(c);
                    }
                }
            }
        }
        (0..n as RoutineId)
            .filter(|&r| reachable[r as usize])
            .collect()
    }

    // ---------------------------------------------------------------- bodies

    fn routine_body(&mut self, id: RoutineId) -> Body {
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

    fn owner(&self, cx: &Ctx) -> usize {
        cx.routine.map_or(self.main_owner, |r| r as usize)
    }

    fn effect(&mut self, cx: &Ctx, e: Effect, span: Span) {
        let o = self.owner(cx);
        if let Some(v) = self.effects.get_mut(o) {
            v.push((e, span));
        }
    }

    fn note_call(&mut self, cx: &Ctx, id: RoutineId) {
        let o = self.owner(cx);
        if let Some(v) = self.calls.get_mut(o) {
            v.push(id);
        }
    }

    fn note_place_write(&mut self, cx: &Ctx, p: &PlaceExpr, span: Span) {
        let mut at = p;
        loop {
            match at {
                PlaceExpr::Local(s) => match cx.with_places.get(s) {
                    Some(p) => at = p,
                    None => return,
                },
                PlaceExpr::Global(g) => {
                    let name = self.global_defs[*g as usize].name.clone();
                    self.effect(cx, Effect::GlobalWrite(name), span);
                    return;
                }
                PlaceExpr::Field(b, _) => at = b,
                PlaceExpr::Index { base, .. } => at = base,
            }
        }
    }

    fn block(&mut self, cx: &mut Ctx, s: &ast::Stmt) -> Vec<Stmt> {
        let mut out = Vec::new();
        self.stmt(cx, s, &mut out);
        out
    }

    fn cond(&mut self, cx: &mut Ctx, e: &ast::Expr, what: &str) -> Expr {
        let c = self.expr(cx, e);
        if c.ty != Type::Bool && !c.ty.is_error() {
            self.err(
                format!("the condition of {what} must be boolean, not {}", c.ty),
                e.span,
            );
        }
        c
    }

    fn stmt(&mut self, cx: &mut Ctx, s: &ast::Stmt, out: &mut Vec<Stmt>) {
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
    fn assign_target(&mut self, cx: &mut Ctx, target: &ast::Expr) -> Option<(PlaceExpr, Type)> {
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
    fn coerce(&mut self, e: Expr, ty: &Type, what: &str) -> Expr {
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

    // ---------------------------------------------------------------- expressions

    fn error_expr(span: Span) -> Expr {
        Expr {
            kind: ExprKind::Lit(Value::Real(0.0)),
            ty: Type::Error,
            span,
        }
    }

    fn expr(&mut self, cx: &mut Ctx, e: &ast::Expr) -> Expr {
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

    fn binary(&mut self, op: ast::BinaryOp, l: Expr, r: Expr, span: Span) -> Expr {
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
    fn name(&mut self, cx: &mut Ctx, id: &ast::Ident) -> Expr {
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
    fn with_suggestion(&self, d: Diagnostic, cx: &Ctx, key: &str) -> Diagnostic {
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

    fn global_const(&mut self, idx: usize) -> Option<(Value, Type)> {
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

    /// Resolves and checks a call. `want_value`: the call stands in an expression.
    fn call(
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

    fn result_type(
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

    fn user_args(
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
    fn arg(&mut self, cx: &mut Ctx, a: &ast::Expr, p: &ParamSig) -> Option<Arg> {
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

    fn routine_arg(&mut self, cx: &mut Ctx, a: &ast::Expr, want: &Arc<RoutineSig>) -> Option<Expr> {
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

    fn builtin_call(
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
                    Diagnostic::error(format!("`{}` is accepted in extern lines only; it does nothing here", callee.name), span)
                        .with_note("figures come from load('file.obj') or a generator such as sphere(...) (SPEC §9)"),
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

/// Longest name (in characters) a "did you mean" search compares; a longer one gets none.
const MAX_SUGGEST_LEN: usize = 64;

/// The closest of `names` to `key` within a small edit distance (ties: the alphabetically
/// first, so the answer does not depend on a hash map's order). Bounded: a key or candidate
/// longer than [`MAX_SUGGEST_LEN`] is skipped, so is a candidate whose length differs by more
/// than the allowed distance, and the distance is computed in a band of that width with an
/// early exit, so one search costs O(candidates × MAX_SUGGEST_LEN).
fn suggest<'n>(key: &str, names: impl Iterator<Item = &'n str>) -> Option<&'n str> {
    if key.len() > 4 * MAX_SUGGEST_LEN {
        return None;
    }
    let key: Vec<char> = key.chars().collect();
    if key.len() > MAX_SUGGEST_LEN {
        return None;
    }
    let limit = if key.len() <= 3 { 1 } else { 2 };
    let mut best: Option<(usize, &str)> = None;
    let mut cand: Vec<char> = Vec::with_capacity(MAX_SUGGEST_LEN);
    for n in names {
        // Bytes bound characters from above: a quick filter before decoding.
        if n.len() + limit < key.len() || n.len() > 4 * (key.len() + limit) {
            continue;
        }
        cand.clear();
        cand.extend(n.chars());
        if cand.len().abs_diff(key.len()) > limit {
            continue;
        }
        let Some(d) = edit_distance_within(&key, &cand, limit) else {
            continue;
        };
        if best.is_none_or(|(bd, bn)| d < bd || (d == bd && n < bn)) {
            best = Some((d, n));
        }
    }
    best.map(|(_, n)| n)
}

/// The Levenshtein distance of `a` and `b` if it is at most `limit` (Ukkonen's band: only
/// cells within `limit` of the diagonal are computed; stops as soon as a row exceeds it).
fn edit_distance_within(a: &[char], b: &[char], limit: usize) -> Option<usize> {
    if a.len().abs_diff(b.len()) > limit {
        return None;
    }
    let big = limit + 1;
    let mut prev: Vec<usize> = (0..=b.len()).map(|j| j.min(big)).collect();
    let mut cur = vec![big; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        let lo = (i + 1).saturating_sub(limit).max(1);
        let hi = (i + 1 + limit).min(b.len());
        cur.fill(big);
        cur[0] = (i + 1).min(big);
        let mut row_min = cur[0];
        for j in lo..=hi {
            let sub = prev[j - 1] + usize::from(*ca != b[j - 1]);
            let v = sub.min(prev[j] + 1).min(cur[j - 1] + 1).min(big);
            cur[j] = v;
            row_min = row_min.min(v);
        }
        if row_min > limit {
            return None;
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    let d = prev[b.len()];
    (d <= limit).then_some(d)
}

#[cfg(test)]
mod suggest_tests {
    use super::*;

    fn full_distance(a: &[char], b: &[char]) -> usize {
        let mut prev: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.iter().enumerate() {
            let mut cur = vec![i + 1; b.len() + 1];
            for (j, cb) in b.iter().enumerate() {
                cur[j + 1] = (prev[j] + usize::from(ca != cb))
                    .min(prev[j + 1] + 1)
                    .min(cur[j] + 1);
            }
            prev = cur;
        }
        prev[b.len()]
    }

    #[test]
    fn the_banded_distance_agrees_with_the_full_one_within_its_limit() {
        let words = [
            "",
            "a",
            "ab",
            "ba",
            "abc",
            "acb",
            "vase",
            "vaze",
            "vasee",
            "vas",
            "putcolor",
            "putcolour",
            "putclr",
            "été",
            "ete",
            "xxxxxxxx",
            "xxxxyxxx",
            "kitten",
            "sitting",
        ];
        for a in words {
            for b in words {
                let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
                let d = full_distance(&a, &b);
                for limit in 0..4 {
                    let want = (d <= limit).then_some(d);
                    assert_eq!(
                        edit_distance_within(&a, &b, limit),
                        want,
                        "{a:?} {b:?} {limit}"
                    );
                }
            }
        }
    }

    #[test]
    fn suggestions_are_bounded_and_deterministic() {
        let names = ["vasf", "vasd", "putcolor", "zz"];
        // Ties go to the alphabetically first, whatever the order.
        assert_eq!(suggest("vase", names.iter().copied()), Some("vasd"));
        assert_eq!(suggest("vase", names.iter().rev().copied()), Some("vasd"));
        assert_eq!(suggest("putcolr", names.iter().copied()), Some("putcolor"));
        assert_eq!(suggest("qqqqqq", names.iter().copied()), None);
        // A huge key is not compared at all; nor is a huge candidate.
        let huge = "a".repeat(10_000_000);
        assert_eq!(suggest(&huge, [huge.as_str()].into_iter()), None);
        assert_eq!(
            suggest("aaaa", [huge.as_str(), "aaab"].into_iter()),
            Some("aaab")
        );
        let long = "b".repeat(MAX_SUGGEST_LEN + 1);
        assert_eq!(suggest(&long, [long.as_str()].into_iter()), None);
    }
}

#[cfg(test)]
mod suggest_budget_tests {
    #[test]
    fn only_errors_that_will_be_shown_get_a_search() {
        let mut src = String::from("var vase: real;\nbegin\n");
        for _ in 0..50 {
            src.push_str("vse := 1;\n");
        }
        src.push_str("end.\n");
        let (file, diags) = soltex_syntax::parse(soltex_syntax::FileId(0), &src);
        assert!(diags.is_empty(), "{diags:?}");
        let (_, diags) = super::check(&[&file]);
        assert_eq!(diags.len(), 50);
        let with =
            |d: &soltex_syntax::Diagnostic| d.notes.iter().any(|n| n.contains("did you mean"));
        let shown = soltex_syntax::diag::MAX_SHOWN;
        assert!(diags[..shown].iter().all(with));
        assert!(!diags[shown..].iter().any(with));
    }
}
