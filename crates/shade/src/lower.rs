//! Lowering: the script's checked program (`soltex_script::hir`) and the globals frozen at
//! `image` → one [`ir::Function`] per texture function and figure. Owns the translation of
//! the scene language's statements, places, records and calls; knows nothing about
//! optimisation (opt.rs) or SIMD.
//!
//! - Globals are read as immediates (their values at `image`); a texture function never writes
//!   one (the checker forbids it).
//! - Every value is flattened into scalar registers: a vector or colour into 3, a `reccoul`
//!   into 5 (r, g, b, w, n), a fixed array into its elements. `var` parameters and `with`
//!   records alias the caller's registers, which is exactly by-reference semantics.
//! - Calls are inlined (user routines, routine parameters such as MODIFCOUL's `hauteur`, which
//!   is the figure's own BUMP); recursion is a compile error. Each inlined call (and the
//!   entry itself) leaves an [`ir::Op::Tick`]: the interpreter charges calls to the budget.
//! - The figure name (BUMP's `Nom`, MODIFCOUL's `nom`) is [`ir::Op::FigureName`], left for
//!   specialisation to fold per figure.
//! - `and` / `or` whose right side could fault or loop are lowered as conditionals, keeping
//!   the interpreter's short-circuit evaluation.
//!
//! Anything else (figures, `random`, output, arrays indexed by a run-time value, strings at
//! run time, noise periods that are not constant) is a [`ShadeError`]: the caller keeps the
//! interpreter for the scene.

use crate::ShadeError;
use crate::ir::{self, BinOp, Builder, Imm, NoiseFn, Op, Operand, Reg, Ty, UnOp};
use soltex_script::builtins::B;
use soltex_script::hir::{
    self, Arg, Callee, CmpOp, CmpTy, Expr, ExprKind, Hir, PlaceExpr, RoutineId, RoutineRef, Stmt,
    StmtKind,
};
use soltex_script::interp::FigBump;
use soltex_script::types::Type;
use soltex_script::value::Value;
use soltex_syntax::Span;
use std::sync::Arc;

/// Nested inlined calls allowed (deeper is treated like recursion).
const MAX_INLINE_DEPTH: usize = 32;

type R<T> = Result<T, ShadeError>;

/// Routine `id` of the checked program.
fn routine(hir: &Hir, id: RoutineId) -> R<&hir::Routine> {
    hir.routines
        .get(id as usize)
        .ok_or_else(|| ShadeError("unknown routine".into()))
}

/// Routine `id`, called with `nargs` arguments (as many as it has parameters).
fn called(hir: &Hir, id: RoutineId, nargs: usize) -> R<&hir::Routine> {
    let r = routine(hir, id)?;
    if nargs != r.sig.params.len() {
        return err(format!("{} called with {nargs} arguments", r.name));
    }
    Ok(r)
}

fn err<T>(msg: impl Into<String>) -> R<T> {
    Err(ShadeError(msg.into()))
}

/// Scalar types of a value of type `ty`, flattened.
fn flat(ty: &Type) -> R<Vec<Ty>> {
    Ok(match ty {
        Type::Int => vec![Ty::Int],
        Type::Real => vec![Ty::Real],
        Type::Bool => vec![Ty::Bool],
        Type::Str => vec![Ty::Str],
        Type::Vector | Type::Color => vec![Ty::Real; 3],
        Type::RecCoul => vec![Ty::Real; 5],
        Type::Array(a) => {
            let e = flat(&a.elem)?;
            let mut v = Vec::with_capacity(e.len() * a.len());
            for _ in 0..a.len() {
                v.extend(e.iter().copied());
            }
            v
        }
        other => {
            return err(format!(
                "a value of type {other} in a texture function is not compiled"
            ));
        }
    })
}

/// A frozen value as immediates, flattened like [`flat`].
fn imms(v: &Value, out: &mut Vec<Imm>) -> R<()> {
    match v {
        Value::Int(i) => out.push(Imm::Int(*i)),
        Value::Real(r) => out.push(Imm::Real(*r)),
        Value::Bool(b) => out.push(Imm::Bool(*b)),
        Value::Str(s) => out.push(Imm::Str(Arc::from(&s[..]))),
        Value::Vector(d) | Value::Color(d) => {
            out.extend([Imm::Real(d.x), Imm::Real(d.y), Imm::Real(d.z)])
        }
        Value::RecCoul { coul, w, n } => out.extend([
            Imm::Real(coul.x),
            Imm::Real(coul.y),
            Imm::Real(coul.z),
            Imm::Real(*w),
            Imm::Real(*n),
        ]),
        Value::Array(items) => {
            for i in items {
                imms(i, out)?;
            }
        }
        other => return err(format!("the value {other} is not compiled")),
    }
    Ok(())
}

/// Offset and length of field `i` inside a flattened record of type `ty`.
fn field_range(ty: &Type, i: u8) -> R<(usize, usize, Type)> {
    match (ty, i) {
        (Type::Vector | Type::Color, 0..=2) => Ok((i as usize, 1, Type::Real)),
        (Type::RecCoul, 0) => Ok((0, 3, Type::Color)),
        (Type::RecCoul, 1) => Ok((3, 1, Type::Real)),
        (Type::RecCoul, 2) => Ok((4, 1, Type::Real)),
        _ => err(format!("field {i} of {ty}")),
    }
}

#[derive(Clone, Copy, Debug)]
enum Rb {
    User(RoutineId),
    /// The figure's height function (MODIFCOUL's `hauteur`).
    FigureBump,
}

#[derive(Clone, Debug)]
enum Slot {
    Regs(Vec<Reg>),
    Routine(Rb),
}

struct Frame {
    slots: Vec<Slot>,
    tys: Vec<Type>,
}

/// Where a place lives: registers, a frozen global's immediates, or (an array element at a
/// run-time index) values that can be read but not written.
enum Place {
    Regs(Vec<Reg>),
    Const(Vec<Imm>),
    Values(Vec<Operand>),
}

fn index_span(e: &Expr) -> Span {
    e.span
}

struct Lowerer<'a> {
    hir: &'a Hir,
    globals: &'a [Value],
    b: Builder,
    /// The routines being inlined (recursion check).
    stack: Vec<RoutineId>,
    /// This figure's height function, for `hauteur`.
    fig_bump: Option<&'a FigBump>,
    /// This figure's name, to recognise it in `FigBump::name`.
    fig_name: &'a str,
    /// The dummy destination of [`Op::Tick`]s.
    ticks: Option<Reg>,
}

impl<'a> Lowerer<'a> {
    fn loc(&mut self, span: Span) -> ir::Loc {
        self.b.loc(span)
    }

    fn fresh(&mut self, ty: &Type, name: &str) -> R<Vec<Reg>> {
        Ok(flat(ty)?.into_iter().map(|t| self.b.var(t, name)).collect())
    }

    fn zero_init(&mut self, regs: &[Reg], loc: ir::Loc) {
        for &r in regs {
            let z = match self.b.ty(r) {
                Ty::Str => Operand::str(""),
                t => Operand::Imm(Imm::of(t, 0.0)),
            };
            self.b.assign(r, z, loc);
        }
    }

    fn place_ty(&self, p: &PlaceExpr, fr: &Frame) -> R<Type> {
        Ok(match p {
            PlaceExpr::Local(s) => fr.tys.get(*s as usize).cloned().unwrap_or(Type::Error),
            PlaceExpr::Global(g) => self
                .hir
                .globals
                .get(*g as usize)
                .map(|g| g.ty.clone())
                .unwrap_or(Type::Error),
            PlaceExpr::Field(b, i) => field_range(&self.place_ty(b, fr)?, *i)?.2,
            PlaceExpr::Index { base, .. } => match self.place_ty(base, fr)? {
                Type::Array(a) => a.elem.clone(),
                t => return err(format!("indexing a {t}")),
            },
        })
    }

    /// The element number of an index: `Ok(k)` when known now, else the run-time operand.
    fn index(&mut self, e: &Expr, fr: &mut Frame, lo: i64, hi: i64) -> R<Result<usize, Operand>> {
        let v = self.scalar(e, fr)?;
        match v {
            Operand::Imm(i) => {
                let k = i.as_f64() as i64;
                if k < lo || k > hi {
                    return err(format!("array index {k} outside {lo}..{hi}"));
                }
                Ok(Ok((k - lo) as usize))
            }
            r => Ok(Err(r)),
        }
    }

    /// Element `which` (of `size` scalars) of the flattened array `all`: a slice when the
    /// index is known, else one [`Op::Pick`] per scalar (folded later if the index becomes a
    /// constant, e.g. in an unrolled loop).
    fn element(
        &mut self,
        all: Vec<Operand>,
        size: usize,
        which: Result<usize, Operand>,
        lo: i64,
        loc: ir::Loc,
    ) -> Vec<Operand> {
        match which {
            Ok(k) => all
                .get(k * size..(k + 1) * size)
                .unwrap_or_default()
                .to_vec(),
            Err(ix) => {
                let n = all.len().checked_div(size).unwrap_or(0);
                (0..size)
                    .map(|c| {
                        let elems: Vec<Operand> =
                            (0..n).map(|k| all[k * size + c].clone()).collect();
                        self.b.val(Op::Pick(elems.into(), ix.clone(), lo), loc)
                    })
                    .collect()
            }
        }
    }

    fn place(&mut self, p: &PlaceExpr, fr: &mut Frame) -> R<Place> {
        Ok(match p {
            PlaceExpr::Local(s) => match fr.slots.get(*s as usize) {
                Some(Slot::Regs(r)) => Place::Regs(r.clone()),
                _ => return err("a routine parameter used as a value"),
            },
            PlaceExpr::Global(g) => {
                let mut v = Vec::new();
                imms(
                    self.globals
                        .get(*g as usize)
                        .ok_or_else(|| ShadeError("unknown global".into()))?,
                    &mut v,
                )?;
                Place::Const(v)
            }
            PlaceExpr::Field(b, i) => {
                let (off, len, _) = field_range(&self.place_ty(b, fr)?, *i)?;
                match self.place(b, fr)? {
                    Place::Regs(r) => {
                        Place::Regs(r.get(off..off + len).unwrap_or_default().to_vec())
                    }
                    Place::Const(v) => {
                        Place::Const(v.get(off..off + len).unwrap_or_default().to_vec())
                    }
                    Place::Values(v) => {
                        Place::Values(v.get(off..off + len).unwrap_or_default().to_vec())
                    }
                }
            }
            PlaceExpr::Index {
                base,
                index,
                lo,
                hi,
            } => {
                let elem = self.place_ty(p, fr)?;
                let size = flat(&elem)?.len();
                let which = self.index(index, fr, *lo, *hi)?;
                let loc = self.loc(index_span(index));
                match (self.place(base, fr)?, which) {
                    (Place::Regs(r), Ok(k)) => {
                        Place::Regs(r.get(k * size..(k + 1) * size).unwrap_or_default().to_vec())
                    }
                    (Place::Const(v), Ok(k)) => {
                        Place::Const(v.get(k * size..(k + 1) * size).unwrap_or_default().to_vec())
                    }
                    (base, which) => {
                        let all: Vec<Operand> = match base {
                            Place::Regs(r) => r.into_iter().map(Operand::Reg).collect(),
                            Place::Const(v) => v.into_iter().map(Operand::Imm).collect(),
                            Place::Values(v) => v,
                        };
                        Place::Values(self.element(all, size, which, *lo, loc))
                    }
                }
            }
        })
    }

    /// `regs := vals`, through temporaries when a source is also a target.
    fn assign(&mut self, regs: &[Reg], vals: Vec<Operand>, loc: ir::Loc) -> R<()> {
        if regs.len() != vals.len() {
            return err("internal error: assignment of mismatched sizes");
        }
        let overlap = regs.len() > 1
            && vals
                .iter()
                .any(|v| matches!(v, Operand::Reg(r) if regs.contains(r)));
        let vals = if overlap {
            vals.into_iter()
                .map(|v| {
                    let ty = self.b.operand_ty(&v);
                    self.b.op(ty, Op::Copy(v), loc)
                })
                .collect()
        } else {
            vals
        };
        for (r, v) in regs.iter().zip(vals) {
            self.b.assign(*r, v, loc);
        }
        Ok(())
    }

    fn block(&mut self, stmts: &[Stmt], fr: &mut Frame) -> R<()> {
        for s in stmts {
            self.stmt(s, fr)?;
        }
        Ok(())
    }

    fn stmt(&mut self, s: &Stmt, fr: &mut Frame) -> R<()> {
        let loc = self.loc(s.span);
        match &s.kind {
            StmtKind::Assign { target, value } => {
                let vals = self.expr(value, fr)?;
                match self.place(target, fr)? {
                    Place::Regs(r) => self.assign(&r, vals, loc)?,
                    Place::Const(_) => return err("a texture function assigns a global"),
                    Place::Values(_) => {
                        return err(
                            "an assignment to an array element at a run-time index is not compiled",
                        );
                    }
                }
            }
            StmtKind::Call(c) => {
                self.call(c, fr)?;
            }
            StmtKind::If {
                cond,
                then_branch,
                else_branch,
            } => {
                let c = self.scalar(cond, fr)?;
                self.b.begin_block();
                self.block(then_branch, fr)?;
                let t = self.b.end_block();
                self.b.begin_block();
                self.block(else_branch, fr)?;
                let e = self.b.end_block();
                self.b.push_node(ir::Node::If {
                    cond: c,
                    then_: t,
                    else_: e,
                    loc,
                });
            }
            StmtKind::For {
                var,
                from,
                to,
                downto,
                body,
                ..
            } => {
                let v = match self.place(var, fr)? {
                    Place::Regs(r) if r.len() == 1 => r[0],
                    _ => return err("a for-loop variable that is not a local integer"),
                };
                let a = self.scalar(from, fr)?;
                let z = self.scalar(to, fr)?;
                self.b.begin_block();
                self.block(body, fr)?;
                let bd = self.b.end_block();
                self.b.push_node(ir::Node::For {
                    var: v,
                    from: a,
                    to: z,
                    down: *downto,
                    body: bd,
                    loc,
                });
            }
            StmtKind::While { cond, body } => {
                self.b.begin_block();
                let c = self.scalar(cond, fr)?;
                let head = self.b.end_block();
                self.b.begin_block();
                self.block(body, fr)?;
                let bd = self.b.end_block();
                self.b.push_node(ir::Node::Loop {
                    head,
                    cond: c,
                    body: bd,
                    loc,
                });
            }
            StmtKind::Repeat { body, cond } => {
                // The interpreter counts every run of the body; the loop's test counts the
                // runs after the first.
                let ticks = *self
                    .ticks
                    .get_or_insert_with(|| self.b.var(Ty::Int, "ticks"));
                self.b.emit(ticks, Op::Tick(1), loc);
                self.b.begin_block();
                self.block(body, fr)?;
                let c = self.scalar(cond, fr)?;
                let nc = self.b.un(UnOp::Not, c, loc);
                let head = self.b.end_block();
                self.b.push_node(ir::Node::Loop {
                    head,
                    cond: nc,
                    body: Vec::new(),
                    loc,
                });
            }
            StmtKind::With { slot, record, body } => {
                let regs = match self.place(record, fr)? {
                    Place::Regs(r) => r,
                    Place::Values(_) => {
                        return err("`with` on an array element at a run-time index");
                    }
                    Place::Const(v) => {
                        // A frozen global record: a local copy (it is never written back).
                        let ty = self.place_ty(record, fr)?;
                        let r = self.fresh(&ty, "with")?;
                        self.assign(&r, v.into_iter().map(Operand::Imm).collect(), loc)?;
                        r
                    }
                };
                if let Some(sl) = fr.slots.get_mut(*slot as usize) {
                    *sl = Slot::Regs(regs);
                }
                self.block(body, fr)?;
            }
            StmtKind::Draw(_) => return err("`draw` in a texture function"),
        }
        Ok(())
    }

    fn scalar(&mut self, e: &Expr, fr: &mut Frame) -> R<Operand> {
        let mut v = self.expr(e, fr)?;
        if v.len() != 1 {
            return err("internal error: a scalar expected");
        }
        Ok(v.remove(0))
    }

    fn expr(&mut self, e: &Expr, fr: &mut Frame) -> R<Vec<Operand>> {
        let loc = self.loc(e.span);
        Ok(match &e.kind {
            ExprKind::Lit(v) => {
                let mut out = Vec::new();
                imms(v, &mut out)?;
                out.into_iter().map(Operand::Imm).collect()
            }
            ExprKind::Place(p) => match self.place(p, fr)? {
                Place::Regs(r) => r.into_iter().map(Operand::Reg).collect(),
                Place::Const(v) => v.into_iter().map(Operand::Imm).collect(),
                Place::Values(v) => v,
            },
            ExprKind::FieldOf(b, i) => {
                let (off, len, _) = field_range(&b.ty, *i)?;
                let v = self.expr(b, fr)?;
                v.get(off..off + len).unwrap_or_default().to_vec()
            }
            ExprKind::IndexOf {
                base,
                index,
                lo,
                hi,
            } => {
                let size = match &base.ty {
                    Type::Array(a) => flat(&a.elem)?.len(),
                    t => return err(format!("indexing a {t}")),
                };
                let v = self.expr(base, fr)?;
                let which = self.index(index, fr, *lo, *hi)?;
                self.element(v, size, which, *lo, loc)
            }
            ExprKind::Widen(a) => {
                let v = self.scalar(a, fr)?;
                vec![match v {
                    Operand::Imm(i) => Operand::real(i.as_f64()),
                    r => self.b.op(Ty::Real, Op::Copy(r), loc),
                }]
            }
            ExprKind::Vector(cs) => {
                let mut out = Vec::with_capacity(3);
                for c in cs.iter() {
                    out.push(self.scalar(c, fr)?);
                }
                out
            }
            ExprKind::Unary(op, a) => {
                let v = self.expr(a, fr)?;
                let u = match op {
                    hir::UnOp::Not => UnOp::Not,
                    _ => UnOp::Neg,
                };
                v.into_iter().map(|x| self.b.un(u, x, loc)).collect()
            }
            ExprKind::Binary(op, l, r) => self.binary(*op, l, r, fr, loc)?,
            ExprKind::Call(c) => match self.call(c, fr)? {
                Some(v) => v,
                None => return err("a procedure used as a value"),
            },
            ExprKind::Routine(_) => return err("a routine used as a value outside a call"),
        })
    }

    fn binary(
        &mut self,
        op: hir::BinOp,
        l: &Expr,
        r: &Expr,
        fr: &mut Frame,
        loc: ir::Loc,
    ) -> R<Vec<Operand>> {
        use hir::BinOp as H;
        if matches!(op, H::And | H::Or) {
            let a = self.scalar(l, fr)?;
            // Short-circuit (as the interpreter): evaluate the right side separately and keep
            // it unconditional only when it cannot fault or loop.
            self.b.begin_block();
            let c = self.scalar(r, fr)?;
            let rhs = self.b.end_block();
            let risky = rhs.iter().any(|n| match n {
                ir::Node::Inst(i) => matches!(
                    i.op,
                    Op::Bin(BinOp::Div | BinOp::IDiv | BinOp::Mod | BinOp::Pow, ..)
                        | Op::Un(UnOp::Sqrt | UnOp::Ln | UnOp::Log10, _)
                ),
                _ => true,
            });
            let bop = if op == H::And { BinOp::And } else { BinOp::Or };
            if !risky {
                self.b.extend(rhs);
                return Ok(vec![self.b.bin(bop, a, c, loc)]);
            }
            let t = self.b.var(Ty::Bool, "and/or");
            self.b.assign(t, a, loc);
            let mut body = rhs;
            body.push(ir::Node::Inst(ir::Inst {
                dst: t,
                op: Op::Copy(c),
                loc,
            }));
            let cond = if op == H::And {
                Operand::Reg(t)
            } else {
                self.b.un(UnOp::Not, t, loc)
            };
            self.b.push_node(ir::Node::If {
                cond,
                then_: body,
                else_: Vec::new(),
                loc,
            });
            return Ok(vec![Operand::Reg(t)]);
        }
        let a = self.expr(l, fr)?;
        let b = self.expr(r, fr)?;
        let simple = |s: &mut Self, o: BinOp| -> Vec<Operand> {
            vec![s.b.bin(o, a[0].clone(), b[0].clone(), loc)]
        };
        Ok(match op {
            H::AddInt | H::AddReal => simple(self, BinOp::Add),
            H::SubInt | H::SubReal => simple(self, BinOp::Sub),
            H::MulInt | H::MulReal => simple(self, BinOp::Mul),
            // Division faults are reported at the divisor, as the interpreter does.
            H::DivInt | H::Mod | H::DivReal | H::DivVecReal => {
                let o = match op {
                    H::DivInt => BinOp::IDiv,
                    H::Mod => BinOp::Mod,
                    _ => BinOp::Div,
                };
                let dl = self.loc(r.span);
                (0..a.len())
                    .map(|i| self.b.bin(o, a[i].clone(), b[0].clone(), dl))
                    .collect()
            }
            H::AddVec | H::SubVec => {
                let o = if op == H::AddVec {
                    BinOp::Add
                } else {
                    BinOp::Sub
                };
                (0..3)
                    .map(|i| self.b.bin(o, a[i].clone(), b[i].clone(), loc))
                    .collect()
            }
            H::MulVecReal => (0..3)
                .map(|i| self.b.bin(BinOp::Mul, a[i].clone(), b[0].clone(), loc))
                .collect(),
            H::MulRealVec => (0..3)
                .map(|i| self.b.bin(BinOp::Mul, a[0].clone(), b[i].clone(), loc))
                .collect(),
            H::And | H::Or => return err("internal error: and/or"),
            H::Cmp(c, t) => {
                let o = match c {
                    CmpOp::Eq => BinOp::Eq,
                    CmpOp::Ne => BinOp::Ne,
                    CmpOp::Lt => BinOp::Lt,
                    CmpOp::Le => BinOp::Le,
                    CmpOp::Gt => BinOp::Gt,
                    CmpOp::Ge => BinOp::Ge,
                };
                match t {
                    CmpTy::Int | CmpTy::Real | CmpTy::Bool | CmpTy::Str => simple(self, o),
                    CmpTy::Vec if matches!(c, CmpOp::Eq | CmpOp::Ne) => {
                        let e: Vec<Operand> = (0..3)
                            .map(|i| self.b.bin(BinOp::Eq, a[i].clone(), b[i].clone(), loc))
                            .collect();
                        let e01 = self.b.bin(BinOp::And, e[0].clone(), e[1].clone(), loc);
                        let all = self.b.bin(BinOp::And, e01, e[2].clone(), loc);
                        if c == CmpOp::Eq {
                            vec![all]
                        } else {
                            vec![self.b.un(UnOp::Not, all, loc)]
                        }
                    }
                    _ => return err("this comparison is not compiled"),
                }
            }
        })
    }

    /// A call; `Some(result)` for functions.
    fn call(&mut self, c: &hir::Call, fr: &mut Frame) -> R<Option<Vec<Operand>>> {
        match c.callee {
            Callee::Builtin(id) => self.builtin(id, &c.args, fr, c.span).map(Some),
            Callee::User(id) => self.inline(id, &c.args, fr, c.span),
            Callee::Param(slot) => match fr.slots.get(slot as usize) {
                Some(Slot::Routine(Rb::User(id))) => {
                    let id = *id;
                    self.inline(id, &c.args, fr, c.span)
                }
                Some(Slot::Routine(Rb::FigureBump)) => {
                    let mut xyz = Vec::new();
                    for a in &c.args {
                        match a {
                            Arg::Value(e) => xyz.push(self.scalar(e, fr)?),
                            Arg::Var(..) => return err("a var argument to hauteur"),
                        }
                    }
                    self.figure_bump(xyz, c.span).map(Some)
                }
                _ => err("a call through a routine parameter that holds no routine"),
            },
        }
    }

    /// The figure's height at (x, y, z): its function inlined, or 0 without one.
    fn figure_bump(&mut self, xyz: Vec<Operand>, span: Span) -> R<Vec<Operand>> {
        let Some(fb) = self.fig_bump else {
            return Ok(vec![Operand::real(0.0)]);
        };
        let mut args = xyz;
        if let Some(n) = &fb.name {
            args.push(self.name_operand(n, span));
        }
        self.inline_values(fb.routine, args, span)
    }

    fn name_operand(&mut self, n: &str, span: Span) -> Operand {
        if n == self.fig_name {
            let loc = self.loc(span);
            self.b.val(Op::FigureName, loc)
        } else {
            Operand::str(n)
        }
    }

    /// Inlines `id` with already-evaluated value arguments (all by value).
    fn inline_values(&mut self, id: RoutineId, args: Vec<Operand>, span: Span) -> R<Vec<Operand>> {
        let routine = called(self.hir, id, args.len())?;
        let mut slots = Vec::new();
        let loc = self.loc(span);
        for (a, p) in args.into_iter().zip(&routine.sig.params) {
            let regs = self.fresh(&p.ty, "arg")?;
            self.assign(&regs, vec![a], loc)?;
            slots.push(Slot::Regs(regs));
        }
        self.enter(id, slots, span)?
            .ok_or_else(|| ShadeError("a procedure used as a height".into()))
    }

    fn inline(
        &mut self,
        id: RoutineId,
        args: &[Arg],
        fr: &mut Frame,
        span: Span,
    ) -> R<Option<Vec<Operand>>> {
        let routine = called(self.hir, id, args.len())?;
        let loc = self.loc(span);
        let mut slots = Vec::with_capacity(args.len());
        for (a, p) in args.iter().zip(&routine.sig.params) {
            slots.push(match a {
                Arg::Value(e) => match (&p.ty, &e.kind) {
                    (Type::Routine(_), ExprKind::Routine(RoutineRef::User(r))) => {
                        Slot::Routine(Rb::User(*r))
                    }
                    (Type::Routine(_), ExprKind::Routine(RoutineRef::Local(s))) => {
                        match fr.slots.get(*s as usize) {
                            Some(Slot::Routine(rb)) => Slot::Routine(*rb),
                            _ => return err("a routine parameter passed on that holds no routine"),
                        }
                    }
                    _ => {
                        let v = self.expr(e, fr)?;
                        let regs = self.fresh(&p.ty, "arg")?;
                        self.assign(&regs, v, loc)?;
                        Slot::Regs(regs)
                    }
                },
                Arg::Var(pl, _) => match self.place(pl, fr)? {
                    Place::Regs(r) => Slot::Regs(r),
                    Place::Values(_) => return err("a var argument at a run-time array index"),
                    Place::Const(v) => {
                        let regs = self.fresh(&p.ty, "arg")?;
                        self.assign(&regs, v.into_iter().map(Operand::Imm).collect(), loc)?;
                        Slot::Regs(regs)
                    }
                },
            });
        }
        self.enter(id, slots, span)
    }

    /// Runs the body of `id` with its parameter slots bound; returns its result.
    fn enter(
        &mut self,
        id: RoutineId,
        mut slots: Vec<Slot>,
        span: Span,
    ) -> R<Option<Vec<Operand>>> {
        let hir = self.hir;
        let routine = routine(hir, id)?;
        if self.stack.contains(&id) {
            return err(format!(
                "{} is recursive (recursion is not compiled)",
                routine.name
            ));
        }
        if self.stack.len() >= MAX_INLINE_DEPTH {
            return err("calls nested too deep to inline");
        }
        let loc = self.loc(span);
        // The interpreter charges every call to the call's iteration budget.
        let ticks = *self
            .ticks
            .get_or_insert_with(|| self.b.var(Ty::Int, "ticks"));
        self.b.emit(ticks, Op::Tick(1), loc);
        let tys: Vec<Type> = routine.body.frame.iter().map(|l| l.ty.clone()).collect();
        for l in routine.body.frame.iter().skip(slots.len()) {
            // Locals, the result and hidden temporaries start at 0 (SPEC §5) on every call.
            let regs = match l.ty {
                Type::Routine(_) => return err("a routine-typed local"),
                // A `with` slot is bound when its statement runs.
                _ if l.kind == hir::LocalKind::Hidden && l.ty.is_record() => Vec::new(),
                _ if l.kind == hir::LocalKind::Hidden
                    && !matches!(l.ty, Type::Int | Type::Real | Type::Bool) =>
                {
                    Vec::new()
                }
                _ => {
                    let r = self.fresh(&l.ty, &l.name)?;
                    self.zero_init(&r, loc);
                    r
                }
            };
            slots.push(Slot::Regs(regs));
        }
        let mut fr = Frame { slots, tys };
        self.stack.push(id);
        let r = self.block(&routine.body.stmts, &mut fr);
        self.stack.pop();
        r?;
        Ok(match routine.result {
            Some(s) => match fr.slots.get(s as usize) {
                Some(Slot::Regs(r)) => Some(r.iter().map(|x| Operand::Reg(*x)).collect()),
                _ => return err("a function without a result slot"),
            },
            None => None,
        })
    }

    fn builtin(&mut self, id: B, args: &[Arg], fr: &mut Frame, span: Span) -> R<Vec<Operand>> {
        let loc = self.loc(span);
        let mut v: Vec<Vec<Operand>> = Vec::with_capacity(args.len());
        let mut tys: Vec<Ty> = Vec::new();
        for a in args {
            let x = match a {
                Arg::Value(e) => self.expr(e, fr)?,
                Arg::Var(p, _) => match self.place(p, fr)? {
                    Place::Regs(r) => r.into_iter().map(Operand::Reg).collect(),
                    Place::Const(c) => c.into_iter().map(Operand::Imm).collect(),
                    Place::Values(v) => v,
                },
            };
            tys.push(x.first().map(|o| self.b.operand_ty(o)).unwrap_or(Ty::Real));
            v.push(x);
        }
        let s = |i: usize| -> Operand {
            v.get(i)
                .and_then(|x| x.first().cloned())
                .unwrap_or(Operand::real(0.0))
        };
        let c = |i: usize, k: usize| -> Operand {
            v.get(i)
                .and_then(|x| x.get(k).cloned())
                .unwrap_or(Operand::real(0.0))
        };
        let un = |me: &mut Self, u: UnOp| vec![me.b.un(u, s(0), loc)];
        let real = |o: Operand| match o {
            Operand::Imm(Imm::Int(i)) => Operand::real(i as f64),
            o => o,
        };
        Ok(match id {
            B::Abs => un(self, UnOp::Abs),
            B::Sqr => un(self, UnOp::Sqr),
            B::Sqrt => un(self, UnOp::Sqrt),
            B::Sin => un(self, UnOp::Sin),
            B::Cos => un(self, UnOp::Cos),
            B::Tan => un(self, UnOp::Tan),
            B::Arctan => un(self, UnOp::Atan),
            B::Exp => un(self, UnOp::Exp),
            B::Ln => un(self, UnOp::Ln),
            B::Log10 => un(self, UnOp::Log10),
            B::Floor => un(self, UnOp::Floor),
            B::Ceil => un(self, UnOp::Ceil),
            B::Trunc => un(self, UnOp::Trunc),
            B::Round => un(self, UnOp::Round),
            B::Frac => un(self, UnOp::Frac),
            B::Atan2 => vec![self.b.bin(BinOp::Atan2, s(0), s(1), loc)],
            B::Pow => vec![self.b.bin(BinOp::Pow, s(0), s(1), loc)],
            B::Min => vec![self.b.bin(BinOp::Min, s(0), s(1), loc)],
            B::Max => vec![self.b.bin(BinOp::Max, s(0), s(1), loc)],
            B::Clamp => vec![
                self.b
                    .val(Op::Tern(ir::TernOp::Clamp, s(0), s(1), s(2)), loc),
            ],
            B::Smoothstep => vec![
                self.b
                    .val(Op::Tern(ir::TernOp::Smoothstep, s(0), s(1), s(2)), loc),
            ],
            B::Mix if v.first().is_some_and(|x| x.len() == 3) => (0..3)
                .map(|k| {
                    self.b
                        .val(Op::Tern(ir::TernOp::Mix, c(0, k), c(1, k), s(2)), loc)
                })
                .collect(),
            B::Mix => vec![self.b.val(Op::Tern(ir::TernOp::Mix, s(0), s(1), s(2)), loc)],
            B::ProjX => vec![c(0, 0)],
            B::ProjY => vec![c(0, 1)],
            B::ProjZ => vec![c(0, 2)],
            B::Vec => vec![s(0), s(1), s(2)],
            B::Dot | B::Norm => {
                let other = if id == B::Dot { 1 } else { 0 };
                let p: Vec<Operand> = (0..3)
                    .map(|k| self.b.bin(BinOp::Mul, c(0, k), c(other, k), loc))
                    .collect();
                let s01 = self.b.bin(BinOp::Add, p[0].clone(), p[1].clone(), loc);
                let d = self.b.bin(BinOp::Add, s01, p[2].clone(), loc);
                if id == B::Dot {
                    vec![d]
                } else {
                    vec![self.b.un(UnOp::Sqrt, d, loc)]
                }
            }
            B::Normalize => {
                let p: Vec<Operand> = (0..3)
                    .map(|k| self.b.bin(BinOp::Mul, c(0, k), c(0, k), loc))
                    .collect();
                let s01 = self.b.bin(BinOp::Add, p[0].clone(), p[1].clone(), loc);
                let d = self.b.bin(BinOp::Add, s01, p[2].clone(), loc);
                let len = self.b.un(UnOp::Sqrt, d, loc);
                (0..3)
                    .map(|k| self.b.bin(BinOp::Div, c(0, k), len.clone(), loc))
                    .collect()
            }
            B::Cross => {
                let m =
                    |me: &mut Self, i: usize, j: usize| me.b.bin(BinOp::Mul, c(0, i), c(1, j), loc);
                let mut out = Vec::with_capacity(3);
                for (i, j) in [(1, 2), (2, 0), (0, 1)] {
                    let a = m(self, i, j);
                    let b = m(self, j, i);
                    out.push(self.b.bin(BinOp::Sub, a, b, loc));
                }
                out
            }
            B::Hasard => {
                let rep = if v.len() > 3 {
                    real(s(3))
                } else {
                    Operand::real(0.0)
                };
                vec![self.b.val(
                    Op::Noise(
                        NoiseFn::Hasard,
                        Box::new([s(0), s(1), s(2), rep, Operand::int(0)]),
                    ),
                    loc,
                )]
            }
            B::Noise => {
                let per = if v.len() > 3 { s(3) } else { Operand::int(0) };
                vec![self.b.val(
                    Op::Noise(
                        NoiseFn::Noise,
                        Box::new([s(0), s(1), s(2), per, Operand::int(0)]),
                    ),
                    loc,
                )]
            }
            B::Fbm | B::Turbulence => {
                let per = if v.len() > 4 { s(4) } else { Operand::int(0) };
                let f = if id == B::Fbm {
                    NoiseFn::Fbm
                } else {
                    NoiseFn::Turbulence
                };
                vec![
                    self.b
                        .val(Op::Noise(f, Box::new([s(0), s(1), s(2), s(3), per])), loc),
                ]
            }
            B::ClearMonitor | B::Monitor => Vec::new(),
            other => return err(format!("the built-in {other:?} is not compiled")),
        })
    }
}

/// Which texture function to lower.
pub enum Entry {
    /// A height function (BUMP or an `init_text2` function): inputs x, y, z → h.
    Bump,
    Modifcoul,
    Fog,
}

/// Lowers one texture function for one figure. `fig_bump` is the figure's height function
/// (inlined where MODIFCOUL calls `hauteur`, or the function itself for [`Entry::Bump`]).
pub fn lower(
    hir: &Hir,
    globals: &[Value],
    entry: Entry,
    routine: RoutineId,
    fig_bump: Option<&FigBump>,
    fig_name: &str,
) -> Result<ir::Function, ShadeError> {
    let r = self::routine(hir, routine)?;
    let mut l = Lowerer {
        hir,
        globals,
        b: Builder::new(&r.name, r.span),
        stack: Vec::new(),
        fig_bump,
        fig_name,
        ticks: None,
    };
    let loc = l.b.fn_loc();
    let params = &r.sig.params;
    let ty_is = |i: usize, t: &Type| params.get(i).is_some_and(|p| p.ty == *t);
    let mut outs: Vec<Reg> = Vec::new();
    let slots: Vec<Slot> = match entry {
        Entry::Bump => {
            if !(params.len() == 3 || params.len() == 4) || !(0..3).all(|i| ty_is(i, &Type::Real)) {
                return err(format!(
                    "{} is not a height function (x, y, z: real)",
                    r.name
                ));
            }
            let mut s: Vec<Slot> = ["x", "y", "z"]
                .iter()
                .map(|n| Slot::Regs(vec![l.b.input(Ty::Real, n)]))
                .collect();
            if params.len() == 4 {
                let name = match fig_bump.and_then(|f| f.name.as_deref()) {
                    Some(n) => l.name_operand(n, r.span),
                    None => Operand::str(""),
                };
                let reg = l.b.var(Ty::Str, "nom");
                l.b.assign(reg, name, loc);
                s.push(Slot::Regs(vec![reg]));
            }
            s
        }
        Entry::Modifcoul => {
            let want = [Type::Vector, Type::Vector, Type::Vector];
            if params.len() != 10
                || !(0..3).all(|i| ty_is(i, &want[i]))
                || !matches!(params[3].ty, Type::Routine(_))
                || !ty_is(4, &Type::Str)
                || !ty_is(5, &Type::RecCoul)
                || !(6..9).all(|i| ty_is(i, &Type::Real))
                || !ty_is(9, &Type::Bool)
            {
                return err("MODIFCOUL does not have the report's parameter list");
            }
            let mut s = Vec::new();
            for n in ["oldcoord", "coord", "normale"] {
                s.push(Slot::Regs((0..3).map(|_| l.b.input(Ty::Real, n)).collect()));
            }
            s.push(Slot::Routine(Rb::FigureBump));
            let nom = l.b.var(Ty::Str, "nom");
            let fname = l.b.val(Op::FigureName, loc);
            l.b.assign(nom, fname, loc);
            s.push(Slot::Regs(vec![nom]));
            let coul: Vec<Reg> = ["r", "g", "b", "w", "n"]
                .iter()
                .map(|n| l.b.input(Ty::Real, n))
                .collect();
            outs.extend(&coul);
            s.push(Slot::Regs(coul));
            for n in ["tmin", "tmax", "m"] {
                let r = l.b.input(Ty::Real, n);
                outs.push(r);
                s.push(Slot::Regs(vec![r]));
            }
            let t = l.b.input(Ty::Bool, "trans");
            outs.push(t);
            s.push(Slot::Regs(vec![t]));
            s
        }
        Entry::Fog => {
            if params.len() != 3
                || !ty_is(0, &Type::Vector)
                || !ty_is(1, &Type::Vector)
                || !ty_is(2, &Type::Color)
            {
                return err(
                    "FOG does not have the report's parameter list (point, oeil: vector; var cc: color)",
                );
            }
            let mut s = Vec::new();
            for n in ["point", "oeil"] {
                s.push(Slot::Regs((0..3).map(|_| l.b.input(Ty::Real, n)).collect()));
            }
            let cc: Vec<Reg> = ["r", "g", "b"]
                .iter()
                .map(|n| l.b.input(Ty::Real, n))
                .collect();
            outs.extend(&cc);
            s.push(Slot::Regs(cc));
            s
        }
    };
    let result = l.enter(routine, slots, r.span)?;
    if let Entry::Bump = entry {
        let h = match result.as_deref() {
            Some([h]) => h.clone(),
            _ => return err(format!("{} does not return a real", r.name)),
        };
        let out = l.b.var(Ty::Real, "height");
        l.b.assign(out, h, loc);
        outs.push(out);
    }
    for o in outs {
        l.b.output(o);
    }
    l.b.finish()
}
