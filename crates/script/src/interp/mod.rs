//! The reference interpreter of the checked program ([`Hir`]): statements, expressions, calls
//! with value / `var` / routine parameters, the pure built-ins (math, vectors, random, noise),
//! and every runtime limit (iterations and calls, recursion depth, memory, time, division by
//! zero, integer overflow, non-finite reals, array bounds, unassigned figures), each a located
//! [`RtError`].
//!
//! Limits: one tick per loop iteration *and* per call counts against `Limits::iterations`
//! (so an exponential recursion without loops ends too); every tick 1024th looks at the
//! [`Budget`]'s deadline. Memory is charged to the [`Budget`] before it is taken: a call's
//! frame when its locals hold [`FRAME_CHARGE_MIN`] bytes or more (local arrays), released when
//! the call returns; the text of `write` calls waiting for their `writeln`.
//!
//! Locals live on one value stack: a frame is the slots `base..base + frame.len()`; a `var`
//! parameter or a `with` record is a [`Value::Ref`] to a [`Place`] in an older frame or in the
//! globals. Scene-building built-ins, `draw` and output go to a [`World`]; this module knows
//! nothing about figures, cameras or the renderer.
//!
//! Files: this one (the interpreter: places, statements, expressions, calls, limits),
//! `error.rs` ([`RtError`] and the memory cost of values and frames), `pure.rs` (built-in
//! calls and the pure built-ins).

use crate::ErrorKind;
use crate::builtins::{self, B};
use crate::hir::*;
use crate::types::Mode;
use crate::value::{Place, Root, RoutineVal, Value, str_cmp, str_eq};
use glam::DVec3;
use soltex_scene::Budget;
use soltex_syntax::Span;

mod error;
mod pure;
use error::TRACE_SHOWN;
pub use error::{FRAME_CHARGE_MIN, Rt, RtError, frame_bytes, over_budget, type_bytes};
pub use pure::pure;
use pure::{real_op, unreachable_bool};

/// What the interpreter cannot do by itself: build the scene and print.
pub trait World {
    /// A built-in of kind [`Kind::Scene`](crate::builtins::Kind::Scene). `args` hold the evaluated arguments; for `var`
    /// parameters (`extrema`) the world writes the results into them.
    /// `globals` are the script's globals as they stand (frozen into the texture functions at
    /// `image`).
    fn scene_builtin(
        &mut self,
        id: B,
        args: &mut [Value],
        span: Span,
        globals: &[Value],
    ) -> Rt<Value>;
    fn draw(&mut self, figs: &[Value], span: Span) -> Rt<()>;
    fn output(&mut self, text: &str);
}

/// A world with no scene (constant folding, `eval`, texture functions). The checker keeps
/// scene built-ins out of texture functions, so reaching these is reported, not assumed away.
pub struct NoWorld;

impl World for NoWorld {
    fn scene_builtin(
        &mut self,
        id: B,
        _args: &mut [Value],
        span: Span,
        _globals: &[Value],
    ) -> Rt<Value> {
        let name = builtins::BUILTINS
            .iter()
            .find(|b| b.id == id)
            .map_or("?", |b| b.name);
        Err(RtError::new(
            format!("`{name}` builds the scene and cannot be used here"),
            span,
        ))
    }
    fn draw(&mut self, _figs: &[Value], span: Span) -> Rt<()> {
        Err(RtError::new("`draw` cannot be used here", span))
    }
    fn output(&mut self, _text: &str) {}
}

/// The global variables: owned by the script run, or a frozen copy shared by texture calls.
pub enum Globals<'a> {
    Owned(&'a mut Vec<Value>),
    Frozen(&'a [Value]),
}

impl Globals<'_> {
    fn get(&self, i: usize) -> Option<&Value> {
        match self {
            Globals::Owned(v) => v.get(i),
            Globals::Frozen(v) => v.get(i),
        }
    }
}

/// The height function behind `RoutineVal::FigureBump(n)`: the routine to call and, for a
/// global BUMP declaring a 4th parameter, the figure's name to pass.
#[derive(Clone, Debug, PartialEq)]
pub struct FigBump {
    pub routine: RoutineId,
    pub name: Option<std::sync::Arc<str>>,
}

pub struct Limits {
    /// Loop iterations and calls, together.
    pub iterations: u64,
    pub depth: u32,
    /// What one call costs against `iterations` (a loop iteration costs 1): the script's calls
    /// cost [`SCRIPT_CALL_COST`], so that an exponential recursion ends within seconds (a call
    /// takes several times an iteration's time); inside texture functions a call costs 1, as
    /// in the compiled code.
    pub call_cost: u64,
}

/// What a call costs in the script's iteration budget: 10⁸ allows 1.25·10⁷ calls.
pub const SCRIPT_CALL_COST: u64 = 8;

pub struct Interp<'a> {
    pub routines: &'a [Routine],
    pub globals: Globals<'a>,
    pub world: &'a mut dyn World,
    pub fig_bumps: &'a [Option<FigBump>],
    pub stack: Vec<Value>,
    pub limits: Limits,
    pub iterations: u64,
    depth: u32,
    /// Memory and time: shared with the rest of the run.
    pub budget: &'a Budget,
    /// Ticks since the deadline was last looked at.
    since_clock: u32,
    /// Whether ticks look at the deadline (the texture functions look once per fragment
    /// instead, at the function, so a timeout there is reported at one place).
    pub clock_in_tick: bool,
    /// Bytes charged for `pending`.
    pending_charged: u64,
    /// Per routine: its frame's bytes (see [`frame_bytes`]), computed on first call.
    frame_sizes: Vec<u64>,
    rng: u64,
    /// Text of `write` calls not yet ended by a `writeln`.
    pending: String,
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Evaluates a constant expression (the checker has made sure it is one).
pub fn eval_const(e: &Expr) -> Rt<Value> {
    let mut globals = Vec::new();
    let mut world = NoWorld;
    let budget = Budget::unlimited();
    let mut it = Interp::new(
        &[],
        Globals::Owned(&mut globals),
        &mut world,
        &[],
        Limits {
            iterations: 1_000_000,
            depth: 64,
            call_cost: 1,
        },
        &budget,
    );
    it.eval(e, 0)
}

/// `this addition` stays as is; a built-in's name is quoted.
fn quote(what: &str) -> String {
    if what.starts_with("this ") {
        what.to_string()
    } else {
        format!("`{what}`")
    }
}

fn real_ok(r: f64, span: Span, what: &str) -> Rt<Value> {
    if r.is_finite() {
        Ok(Value::Real(r))
    } else {
        let kind = if r.is_nan() {
            "NaN"
        } else {
            "an infinite value"
        };
        Err(RtError::new(format!("{} gave {kind}", quote(what)), span))
    }
}

fn vec_ok(v: DVec3, span: Span, what: &str) -> Rt<Value> {
    if v.is_finite() {
        Ok(Value::Vector(v))
    } else {
        Err(RtError::new(
            format!(
                "{} gave a vector with a NaN or infinite component",
                quote(what)
            ),
            span,
        ))
    }
}

fn read_path(v: &Value, steps: &[u32]) -> Option<Value> {
    let Some((&first, rest)) = steps.split_first() else {
        return Some(v.clone());
    };
    match v {
        Value::Array(items) => read_path(items.get(first as usize)?, rest),
        Value::RecCoul { coul, .. } if first == 0 => read_path(&Value::Color(*coul), rest),
        _ => v.field(first as u8),
    }
}

fn write_path(v: &mut Value, steps: &[u32], new: Value) -> bool {
    let Some((&first, rest)) = steps.split_first() else {
        *v = new;
        return true;
    };
    match v {
        Value::Array(items) => match items.get_mut(first as usize) {
            Some(x) => write_path(x, rest, new),
            None => false,
        },
        Value::Vector(c) | Value::Color(c) => {
            c[first as usize % 3] = new.as_real();
            true
        }
        Value::RecCoul { coul, w, n } => match first {
            0 => {
                let mut c = Value::Color(*coul);
                let ok = write_path(&mut c, rest, new);
                *coul = c.as_vec();
                ok
            }
            1 => {
                *w = new.as_real();
                true
            }
            _ => {
                *n = new.as_real();
                true
            }
        },
        _ => false,
    }
}

impl<'a> Interp<'a> {
    pub fn new(
        routines: &'a [Routine],
        globals: Globals<'a>,
        world: &'a mut dyn World,
        fig_bumps: &'a [Option<FigBump>],
        limits: Limits,
        budget: &'a Budget,
    ) -> Interp<'a> {
        Interp {
            routines,
            globals,
            world,
            fig_bumps,
            stack: Vec::with_capacity(256),
            limits,
            iterations: 0,
            depth: 0,
            budget,
            since_clock: 0,
            clock_in_tick: true,
            pending_charged: 0,
            frame_sizes: vec![u64::MAX; routines.len()],
            rng: splitmix(0),
            pending: String::new(),
        }
    }

    /// Runs a body as the outermost frame (the script's main body).
    pub fn run_main(&mut self, body: &Body) -> Rt<()> {
        let bytes = frame_bytes(&body.frame);
        let span = body.stmts.first().map(|s| s.span).unwrap_or_default();
        let budget = self.budget;
        let _frame = budget
            .charge(bytes)
            .map_err(|e| over_budget("the script's variables", e, span))?;
        let base = self.stack.len();
        for l in &body.frame {
            self.stack.push(Value::default_of(&l.ty));
        }
        let r = self.block(&body.stmts, base);
        self.stack.truncate(base);
        if !self.pending.is_empty() {
            let p = std::mem::take(&mut self.pending);
            self.world.output(&p);
            self.release_pending();
        }
        r
    }

    fn release_pending(&mut self) {
        self.budget
            .release(std::mem::take(&mut self.pending_charged));
    }

    /// One loop iteration (`call` false) or one call: counts against the iteration limit and,
    /// now and then, looks at the deadline.
    fn tick(&mut self, span: Span, call: bool) -> Rt<()> {
        self.iterations += if call { self.limits.call_cost } else { 1 };
        if self.iterations > self.limits.iterations {
            let n = self.limits.iterations;
            return Err(if call {
                RtError::new(
                    format!("the limit of {n} loop iterations and calls was passed at this call"),
                    span,
                )
                .note(if self.limits.call_cost > 1 {
                    format!("a recursion that calls itself more than once per level? (each call counts like {} loop iterations)", self.limits.call_cost)
                } else {
                    "a recursion that calls itself more than once per level? (each call counts like a loop iteration)".to_string()
                })
                .note("the limits are 10^8 iterations and calls in all in the script, 10^4 per texture call")
            } else {
                // Worded as before calls were counted (the compiled texture code's faults
                // match it).
                RtError::new(format!("the loop limit of {n} iterations was passed"), span).note(
                    "a loop that never ends? (the limits are 10^8 iterations in all in the script, 10^4 per texture call)",
                )
            });
        }
        self.since_clock += 1;
        if self.since_clock >= 1024 && self.clock_in_tick {
            self.since_clock = 0;
            self.check_time(span)?;
        }
        Ok(())
    }

    /// The deadline, as a render error located at the statement `span` running.
    pub fn check_time(&self, span: Span) -> Rt<()> {
        self.check_time_in(span, "this statement was running when the time ran out")
    }

    /// The deadline, as a render error located at `span` with `note`.
    pub fn check_time_in(&self, span: Span, note: &str) -> Rt<()> {
        self.budget.check_time().map_err(|t| {
            let mut e = RtError::new(t.to_string(), span).note(note);
            e.kind = ErrorKind::Render;
            e
        })
    }

    // ------------------------------------------------------------------ places

    fn place(&mut self, p: &PlaceExpr, base: usize) -> Rt<Place> {
        match p {
            PlaceExpr::Local(s) => {
                let abs = base + *s as usize;
                match self.stack.get(abs) {
                    Some(Value::Ref(pl)) => Ok(*pl),
                    _ => Ok(Place::new(Root::Stack(abs as u32))),
                }
            }
            PlaceExpr::Global(g) => Ok(Place::new(Root::Global(*g))),
            PlaceExpr::Field(b, i) => {
                let mut pl = self.place(b, base)?;
                pl.push(*i as u32);
                Ok(pl)
            }
            PlaceExpr::Index {
                base: b,
                index,
                lo,
                hi,
            } => {
                let mut pl = self.place(b, base)?;
                let i = self.eval(index, base)?.as_int();
                if i < *lo || i > *hi {
                    return Err(RtError::new(
                        format!("index {i} is outside the array's bounds {lo}..{hi}"),
                        index.span,
                    ));
                }
                if !pl.push((i - lo) as u32) {
                    return Err(RtError::new(
                        "this element is nested too deeply",
                        index.span,
                    ));
                }
                Ok(pl)
            }
        }
    }

    fn root(&self, r: Root) -> Option<&Value> {
        match r {
            Root::Stack(i) => self.stack.get(i as usize),
            Root::Global(g) => self.globals.get(g as usize),
        }
    }

    fn read(&self, pl: &Place, span: Span) -> Rt<Value> {
        self.root(pl.root)
            .and_then(|v| read_path(v, pl.steps()))
            .ok_or_else(|| {
                RtError::new("internal error: a place that does not exist was read", span)
            })
    }

    fn write(&mut self, pl: &Place, v: Value, span: Span) -> Rt<()> {
        let slot = match pl.root {
            Root::Stack(i) => self.stack.get_mut(i as usize),
            Root::Global(g) => match &mut self.globals {
                Globals::Owned(gs) => gs.get_mut(g as usize),
                Globals::Frozen(_) => {
                    return Err(RtError::new(
                        "a texture function may not assign a global",
                        span,
                    ));
                }
            },
        };
        let ok = match slot {
            Some(root) => write_path(root, pl.steps(), v),
            None => false,
        };
        if ok {
            Ok(())
        } else {
            Err(RtError::new(
                "internal error: a place that does not exist was written",
                span,
            ))
        }
    }

    // ------------------------------------------------------------------ statements

    fn block(&mut self, stmts: &[Stmt], base: usize) -> Rt<()> {
        for s in stmts {
            self.stmt(s, base)?;
        }
        Ok(())
    }

    fn stmt(&mut self, s: &Stmt, base: usize) -> Rt<()> {
        match &s.kind {
            StmtKind::Assign { target, value } => {
                let v = self.eval(value, base)?;
                let pl = self.place(target, base)?;
                self.write(&pl, v, s.span)
            }
            StmtKind::Call(c) => self.call(c, base).map(|_| ()),
            StmtKind::If {
                cond,
                then_branch,
                else_branch,
            } => {
                if self.eval(cond, base)?.as_bool() {
                    self.block(then_branch, base)
                } else {
                    self.block(else_branch, base)
                }
            }
            StmtKind::While { cond, body } => {
                while self.eval(cond, base)?.as_bool() {
                    self.tick(s.span, false)?;
                    self.block(body, base)?;
                }
                Ok(())
            }
            StmtKind::Repeat { body, cond } => loop {
                self.tick(s.span, false)?;
                self.block(body, base)?;
                if self.eval(cond, base)?.as_bool() {
                    return Ok(());
                }
            },
            StmtKind::For {
                var,
                from,
                to,
                downto,
                body,
                ..
            } => {
                let from = self.eval(from, base)?.as_int();
                let to = self.eval(to, base)?.as_int();
                if (!downto && from > to) || (*downto && from < to) {
                    return Ok(());
                }
                let pl = self.place(var, base)?;
                self.write(&pl, Value::Int(from), s.span)?;
                loop {
                    self.tick(s.span, false)?;
                    self.block(body, base)?;
                    let i = self.read(&pl, s.span)?.as_int();
                    if (!downto && i >= to) || (*downto && i <= to) {
                        return Ok(());
                    }
                    let next = if *downto {
                        i.checked_sub(1)
                    } else {
                        i.checked_add(1)
                    };
                    let Some(next) = next else { return Ok(()) };
                    self.write(&pl, Value::Int(next), s.span)?;
                }
            }
            StmtKind::With { slot, record, body } => {
                let pl = self.place(record, base)?;
                let abs = base + *slot as usize;
                if let Some(v) = self.stack.get_mut(abs) {
                    *v = Value::Ref(pl);
                }
                self.block(body, base)
            }
            StmtKind::Draw(figs) => {
                let mut v = Vec::with_capacity(figs.len());
                for f in figs {
                    v.push(self.eval(f, base)?);
                }
                self.world.draw(&v, s.span)
            }
        }
    }

    // ------------------------------------------------------------------ expressions

    pub fn eval(&mut self, e: &Expr, base: usize) -> Rt<Value> {
        match &e.kind {
            ExprKind::Lit(v) => Ok(v.clone()),
            ExprKind::Place(p) => {
                if let PlaceExpr::Local(s) = p {
                    // Fast path: a plain local.
                    match self.stack.get(base + *s as usize) {
                        Some(Value::Ref(pl)) => {
                            let pl = *pl;
                            return self.read(&pl, e.span);
                        }
                        Some(v) => return Ok(v.clone()),
                        None => {}
                    }
                }
                let pl = self.place(p, base)?;
                self.read(&pl, e.span)
            }
            ExprKind::FieldOf(b, i) => {
                let v = self.eval(b, base)?;
                v.field(*i)
                    .ok_or_else(|| RtError::new("internal error: field of a non-record", e.span))
            }
            ExprKind::IndexOf {
                base: b,
                index,
                lo,
                hi,
            } => {
                let v = self.eval(b, base)?;
                let i = self.eval(index, base)?.as_int();
                if i < *lo || i > *hi {
                    return Err(RtError::new(
                        format!("index {i} is outside the array's bounds {lo}..{hi}"),
                        index.span,
                    ));
                }
                match v {
                    Value::Array(mut items) if ((i - lo) as usize) < items.len() => {
                        Ok(items.swap_remove((i - lo) as usize))
                    }
                    _ => Err(RtError::new("internal error: index of a non-array", e.span)),
                }
            }
            ExprKind::Widen(x) => Ok(Value::Real(self.eval(x, base)?.as_real())),
            ExprKind::Vector(c) => {
                let x = self.eval(&c[0], base)?.as_real();
                let y = self.eval(&c[1], base)?.as_real();
                let z = self.eval(&c[2], base)?.as_real();
                Ok(Value::Vector(DVec3::new(x, y, z)))
            }
            ExprKind::Unary(op, x) => {
                let v = self.eval(x, base)?;
                match op {
                    UnOp::NegInt => v
                        .as_int()
                        .checked_neg()
                        .map(Value::Int)
                        .ok_or_else(|| RtError::new("integer overflow", e.span)),
                    UnOp::NegReal => Ok(Value::Real(-v.as_real())),
                    UnOp::NegVec => Ok(Value::Vector(-v.as_vec())),
                    UnOp::Not => Ok(Value::Bool(!v.as_bool())),
                }
            }
            ExprKind::Binary(op, l, r) => self.binary(*op, l, r, e.span, base),
            ExprKind::Call(c) => self.call(c, base),
            ExprKind::Routine(r) => Ok(match r {
                RoutineRef::User(id) => Value::Routine(RoutineVal::User(*id)),
                RoutineRef::Local(s) => self
                    .stack
                    .get(base + *s as usize)
                    .cloned()
                    .unwrap_or(Value::Real(0.0)),
            }),
        }
    }

    /// Evaluates a real-typed expression to an `f64` without building [`Value`]s on the way:
    /// the texture functions' arithmetic is nearly all real. Same checks as [`Self::eval`].
    fn eval_real(&mut self, e: &Expr, base: usize) -> Rt<f64> {
        match &e.kind {
            ExprKind::Lit(Value::Real(r)) => Ok(*r),
            ExprKind::Place(PlaceExpr::Local(s)) => match self.stack.get(base + *s as usize) {
                Some(Value::Real(r)) => Ok(*r),
                _ => Ok(self.eval(e, base)?.as_real()),
            },
            ExprKind::Place(PlaceExpr::Global(g)) => match self.globals.get(*g as usize) {
                Some(Value::Real(r)) => Ok(*r),
                _ => Ok(self.eval(e, base)?.as_real()),
            },
            ExprKind::Widen(x) => match &x.kind {
                ExprKind::Lit(Value::Int(i)) => Ok(*i as f64),
                ExprKind::Place(PlaceExpr::Global(g)) => match self.globals.get(*g as usize) {
                    Some(Value::Int(i)) => Ok(*i as f64),
                    _ => Ok(self.eval(x, base)?.as_int() as f64),
                },
                _ => Ok(self.eval(x, base)?.as_int() as f64),
            },
            ExprKind::Unary(UnOp::NegReal, x) => Ok(-self.eval_real(x, base)?),
            ExprKind::Binary(
                op @ (BinOp::AddReal | BinOp::SubReal | BinOp::MulReal | BinOp::DivReal),
                l,
                r,
            ) => {
                let a = self.eval_real(l, base)?;
                let b = self.eval_real(r, base)?;
                real_op(*op, a, b, e.span, r.span)
            }
            _ => Ok(self.eval(e, base)?.as_real()),
        }
    }

    fn binary(&mut self, op: BinOp, l: &Expr, r: &Expr, span: Span, base: usize) -> Rt<Value> {
        if let BinOp::AddReal | BinOp::SubReal | BinOp::MulReal | BinOp::DivReal = op {
            let a = self.eval_real(l, base)?;
            let b = self.eval_real(r, base)?;
            return real_op(op, a, b, span, r.span).map(Value::Real);
        }
        if let BinOp::Cmp(c, CmpTy::Real) = op {
            let a = self.eval_real(l, base)?;
            let b = self.eval_real(r, base)?;
            return Ok(Value::Bool(match c {
                CmpOp::Eq => a == b,
                CmpOp::Ne => a != b,
                CmpOp::Lt => a < b,
                CmpOp::Le => a <= b,
                CmpOp::Gt => a > b,
                CmpOp::Ge => a >= b,
            }));
        }
        // Short-circuit boolean operators.
        if op == BinOp::And || op == BinOp::Or {
            let a = self.eval(l, base)?.as_bool();
            if (op == BinOp::And && !a) || (op == BinOp::Or && a) {
                return Ok(Value::Bool(a));
            }
            return Ok(Value::Bool(self.eval(r, base)?.as_bool()));
        }
        let a = self.eval(l, base)?;
        let b = self.eval(r, base)?;
        let ov = || RtError::new("integer overflow", span);
        let int = |x: Option<i64>| x.map(Value::Int).ok_or_else(ov);
        match op {
            BinOp::AddInt => int(a.as_int().checked_add(b.as_int())),
            BinOp::SubInt => int(a.as_int().checked_sub(b.as_int())),
            BinOp::MulInt => int(a.as_int().checked_mul(b.as_int())),
            BinOp::DivInt | BinOp::Mod => {
                if b.as_int() == 0 {
                    let w = if op == BinOp::Mod { "mod" } else { "div" };
                    return Err(RtError::new(
                        format!("division by zero (`{w}` by 0)"),
                        r.span,
                    ));
                }
                if op == BinOp::Mod {
                    int(a.as_int().checked_rem(b.as_int()))
                } else {
                    int(a.as_int().checked_div(b.as_int()))
                }
            }
            BinOp::AddReal => real_ok(a.as_real() + b.as_real(), span, "this addition"),
            BinOp::SubReal => real_ok(a.as_real() - b.as_real(), span, "this subtraction"),
            BinOp::MulReal => real_ok(a.as_real() * b.as_real(), span, "this multiplication"),
            BinOp::DivReal => {
                if b.as_real() == 0.0 {
                    return Err(RtError::new("division by zero", r.span));
                }
                real_ok(a.as_real() / b.as_real(), span, "this division")
            }
            BinOp::AddVec => vec_ok(a.as_vec() + b.as_vec(), span, "this addition"),
            BinOp::SubVec => vec_ok(a.as_vec() - b.as_vec(), span, "this subtraction"),
            BinOp::MulVecReal => vec_ok(a.as_vec() * b.as_real(), span, "this multiplication"),
            BinOp::MulRealVec => vec_ok(b.as_vec() * a.as_real(), span, "this multiplication"),
            BinOp::DivVecReal => {
                if b.as_real() == 0.0 {
                    return Err(RtError::new("division by zero", r.span));
                }
                vec_ok(a.as_vec() / b.as_real(), span, "this division")
            }
            BinOp::And | BinOp::Or => unreachable_bool(),
            BinOp::Cmp(c, t) => {
                use std::cmp::Ordering;
                let ord: Option<Ordering> = match t {
                    CmpTy::Int => Some(a.as_int().cmp(&b.as_int())),
                    CmpTy::Real => a.as_real().partial_cmp(&b.as_real()),
                    CmpTy::Bool => Some(a.as_bool().cmp(&b.as_bool())),
                    CmpTy::Str => Some(str_cmp(a.as_str(), b.as_str())),
                    CmpTy::Vec => Some(if a.as_vec() == b.as_vec() {
                        Ordering::Equal
                    } else {
                        Ordering::Less
                    }),
                    CmpTy::Fig => Some(if a == b {
                        Ordering::Equal
                    } else {
                        Ordering::Less
                    }),
                };
                let eq = match t {
                    CmpTy::Str => str_eq(a.as_str(), b.as_str()),
                    _ => ord == Some(Ordering::Equal),
                };
                Ok(Value::Bool(match c {
                    CmpOp::Eq => eq,
                    CmpOp::Ne => !eq,
                    CmpOp::Lt => ord == Some(Ordering::Less),
                    CmpOp::Le => matches!(ord, Some(Ordering::Less | Ordering::Equal)),
                    CmpOp::Gt => ord == Some(Ordering::Greater),
                    CmpOp::Ge => matches!(ord, Some(Ordering::Greater | Ordering::Equal)),
                }))
            }
        }
    }

    // ------------------------------------------------------------------ calls

    fn call(&mut self, c: &Call, base: usize) -> Rt<Value> {
        match c.callee {
            Callee::User(id) => self.call_user(id, &c.args, base, c.span),
            Callee::Param(s) => match self.stack.get(base + s as usize) {
                Some(Value::Routine(RoutineVal::User(id))) => {
                    let id = *id;
                    self.call_user(id, &c.args, base, c.span)
                }
                Some(Value::Routine(RoutineVal::FigureBump(f))) => {
                    let f = *f;
                    let mut xyz = [0.0; 3];
                    for (i, a) in c.args.iter().take(3).enumerate() {
                        if let Arg::Value(e) = a {
                            xyz[i] = self.eval(e, base)?.as_real();
                        }
                    }
                    self.figure_bump(f, xyz, c.span)
                }
                _ => Err(RtError::new(
                    "internal error: call through a slot holding no routine",
                    c.span,
                )),
            },
            Callee::Builtin(b) => self.builtin(b, &c.args, base, c.span),
        }
    }

    fn enter(&mut self, span: Span) -> Rt<()> {
        self.depth += 1;
        if self.depth > self.limits.depth {
            return Err(RtError::new(
                format!(
                    "the recursion limit of {} nested calls was passed",
                    self.limits.depth
                ),
                span,
            )
            .note("a recursion that never ends?"));
        }
        Ok(())
    }

    /// Charges routine `id`'s frame when it is large; the bytes to release after the call.
    fn charge_frame(&mut self, id: RoutineId, r: &Routine, span: Span) -> Rt<u64> {
        let bytes = match self.frame_sizes.get(id as usize) {
            Some(&b) if b != u64::MAX => b,
            _ => {
                let b = frame_bytes(&r.body.frame);
                if let Some(slot) = self.frame_sizes.get_mut(id as usize) {
                    *slot = b;
                }
                b
            }
        };
        if bytes < FRAME_CHARGE_MIN {
            return Ok(0);
        }
        self.budget.try_charge(bytes).map_err(|e| {
            over_budget(
                &format!("this call of `{}` (its local variables)", r.name),
                e,
                span,
            )
        })?;
        Ok(bytes)
    }

    /// What every call does first: finds routine `id`, counts the call in the iteration
    /// budget, enters one level deeper and charges its frame. On success the caller owes
    /// `self.depth -= 1` and `self.budget.release(charged)`; on failure nothing is owed.
    fn begin_call(&mut self, id: RoutineId, span: Span) -> Rt<(&'a Routine, u64)> {
        let Some(r) = self.routines.get(id as usize) else {
            return Err(RtError::new("internal error: unknown routine", span));
        };
        self.tick(span, true)?;
        self.enter(span)?;
        match self.charge_frame(id, r, span) {
            Ok(charged) => Ok((r, charged)),
            Err(e) => {
                self.depth -= 1;
                Err(e)
            }
        }
    }

    fn call_user(&mut self, id: RoutineId, args: &[Arg], base: usize, span: Span) -> Rt<Value> {
        let (r, charged) = self.begin_call(id, span)?;
        let new_base = self.stack.len();
        for a in args {
            let v = match a {
                Arg::Value(e) => self.eval(e, base),
                Arg::Var(p, _) => self.place(p, base).map(Value::Ref),
            };
            match v {
                Ok(v) => self.stack.push(v),
                Err(e) => {
                    self.stack.truncate(new_base);
                    self.depth -= 1;
                    self.budget.release(charged);
                    return Err(e);
                }
            }
        }
        let out = self.run_frame(r, new_base).map_err(|mut e| {
            // Only the innermost calls are kept, each run of the same call as one entry
            // (until the first other call, so the count stays that of the innermost run).
            let all_kept = e.trace_total == e.trace.iter().map(|t| t.2).sum::<usize>();
            let room = e.trace.len() < TRACE_SHOWN;
            match e.trace.last_mut() {
                Some(last) if all_kept && last.0 == span && last.1 == r.name => last.2 += 1,
                _ if all_kept && room => e.trace.push((span, r.name.clone(), 1)),
                _ => {}
            }
            e.trace_total += 1;
            e
        });
        self.stack.truncate(new_base);
        self.depth -= 1;
        self.budget.release(charged);
        out
    }

    /// Runs routine `r` whose arguments are already at `new_base..`.
    fn run_frame(&mut self, r: &'a Routine, new_base: usize) -> Rt<Value> {
        for l in &r.body.frame[r.sig.params.len().min(r.body.frame.len())..] {
            self.stack.push(Value::default_of(&l.ty));
        }
        self.block(&r.body.stmts, new_base)?;
        Ok(match r.result {
            Some(s) => std::mem::replace(&mut self.stack[new_base + s as usize], Value::Int(0)),
            None => Value::Real(0.0),
        })
    }

    /// Calls a routine with plain values; `var` parameters get a reference to their value's
    /// copy, and the (possibly changed) values are returned beside the result.
    pub fn call_values(
        &mut self,
        id: RoutineId,
        vals: Vec<Value>,
        span: Span,
    ) -> Rt<(Value, Vec<Value>)> {
        let (r, charged) = self.begin_call(id, span)?;
        let scratch = self.stack.len();
        let n = vals.len();
        self.stack.extend(vals);
        let new_base = self.stack.len();
        for i in 0..n {
            let var = r.sig.params.get(i).is_some_and(|p| p.mode == Mode::Var);
            let v = if var {
                Value::Ref(Place::new(Root::Stack((scratch + i) as u32)))
            } else {
                self.stack[scratch + i].clone()
            };
            self.stack.push(v);
        }
        let out = self.run_frame(r, new_base);
        self.stack.truncate(new_base);
        let back: Vec<Value> = self.stack.drain(scratch..).collect();
        self.depth -= 1;
        self.budget.release(charged);
        out.map(|v| (v, back))
    }

    /// The height of figure `f` at `xyz` (MODIFCOUL's `hauteur`).
    pub fn figure_bump(&mut self, f: u32, xyz: [f64; 3], span: Span) -> Rt<Value> {
        let Some(Some(fb)) = self.fig_bumps.get(f as usize) else {
            return Ok(Value::Real(0.0));
        };
        let routine = fb.routine;
        let mut vals = Vec::with_capacity(4);
        vals.extend([
            Value::Real(xyz[0]),
            Value::Real(xyz[1]),
            Value::Real(xyz[2]),
        ]);
        if let Some(n) = &fb.name {
            vals.push(Value::Str(n.clone()));
        }
        let (v, _) = self.call_values(routine, vals, span)?;
        Ok(v)
    }
}

impl Drop for Interp<'_> {
    fn drop(&mut self) {
        self.release_pending();
    }
}
