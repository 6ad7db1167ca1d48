//! The texture IR: one texture function (a `BUMP` for one figure, a `MODIFCOUL`, a `FOG`) as a
//! structured program over typed scalar registers. Owns the data structure, its builder, a
//! validator and a scalar `f64` evaluator (the IR's meaning, used by tests); it knows nothing
//! about source text (locations are spans, kept as data), batches or SIMD.
//!
//! # Model
//! Each register holds one scalar *per point*; the code generator (codegen.rs) turns every
//! instruction into a loop over a whole batch, so the IR is structure-of-arrays by
//! construction: a vector or colour of the scene language is three `Real` registers, a
//! `reccoul` five. Register types:
//! - `Real`: an `f32` lane at run time (`f64` while folding constants).
//! - `Int`: also an `f32` lane, holding an exact integer; exact while |n| < 2²⁴ (16 777 216),
//!   which every texture function of the report stays far below (loop counters, periods).
//!   `div`/`mod` are exact in that range (simd.rs).
//! - `Bool`: a mask lane (all bits set = true).
//! - `Str`: compile time only (figure names, `'VASE'`): specialisation must fold every string
//!   operation away, else code generation refuses the function.
//!
//! Operands are registers or immediates; frozen globals arrive as immediates. Control flow is
//! structured (`If`, `Loop`, `For`) so that the code generator can execute both sides of a
//! branch under masks and run loops while any lane is active. `Var` registers are the
//! language's variables (assigned under masks); `Temp` registers are single-assignment
//! expression temporaries used only in the region that defines them.
//!
//! Every instruction carries a [`Loc`]: an index into [`Function::locs`], the span in the
//! scene's sources a run-time fault there is located at (data; rendered only when reported).

use crate::ShadeError;
use soltex_syntax::Span;
use std::sync::Arc;

pub type Reg = u32;
/// Index into [`Function::locs`].
pub type Loc = u32;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Ty {
    Real,
    Int,
    Bool,
    Str,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RegKind {
    /// A language variable, parameter or result: may be assigned many times.
    Var,
    /// An expression temporary: written once, read only in the region that wrote it.
    Temp,
}

#[derive(Clone, Debug)]
pub struct RegInfo {
    pub ty: Ty,
    pub kind: RegKind,
    pub name: String,
}

/// An immediate value.
#[derive(Clone, Debug, PartialEq)]
pub enum Imm {
    Real(f64),
    Int(i64),
    Bool(bool),
    Str(Arc<str>),
}

impl Imm {
    pub fn as_f64(&self) -> f64 {
        match self {
            Imm::Real(r) => *r,
            Imm::Int(i) => *i as f64,
            Imm::Bool(b) => f64::from(u8::from(*b)),
            Imm::Str(_) => f64::NAN,
        }
    }

    /// The immediate of type `ty` holding `v`.
    pub fn of(ty: Ty, v: f64) -> Imm {
        match ty {
            Ty::Real => Imm::Real(v),
            Ty::Int => Imm::Int(v as i64),
            Ty::Bool => Imm::Bool(v != 0.0),
            Ty::Str => Imm::Str(Arc::from("")),
        }
    }

    /// Bitwise identity (so that NaN constants and ±0 are told apart for CSE).
    pub fn key(&self) -> ImmKey {
        match self {
            Imm::Real(r) => ImmKey::Real(r.to_bits()),
            Imm::Int(i) => ImmKey::Int(*i),
            Imm::Bool(b) => ImmKey::Bool(*b),
            Imm::Str(s) => ImmKey::Str(s.clone()),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ImmKey {
    Real(u64),
    Int(i64),
    Bool(bool),
    Str(Arc<str>),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Operand {
    Reg(Reg),
    Imm(Imm),
}

impl Operand {
    pub fn real(v: f64) -> Operand {
        Operand::Imm(Imm::Real(v))
    }
    pub fn int(v: i64) -> Operand {
        Operand::Imm(Imm::Int(v))
    }
    pub fn bool(v: bool) -> Operand {
        Operand::Imm(Imm::Bool(v))
    }
    pub fn str(s: &str) -> Operand {
        Operand::Imm(Imm::Str(Arc::from(s)))
    }
    pub fn reg(self) -> Option<Reg> {
        match self {
            Operand::Reg(r) => Some(r),
            Operand::Imm(_) => None,
        }
    }
    pub fn imm(&self) -> Option<&Imm> {
        match self {
            Operand::Imm(i) => Some(i),
            Operand::Reg(_) => None,
        }
    }
}

impl From<Reg> for Operand {
    fn from(r: Reg) -> Operand {
        Operand::Reg(r)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum UnOp {
    Neg,
    Not,
    Abs,
    Sqr,
    Sqrt,
    Sin,
    Cos,
    Tan,
    Atan,
    Exp,
    Ln,
    Log10,
    Floor,
    Ceil,
    Trunc,
    Round,
    Frac,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    /// Real division.
    Div,
    /// Integer `div` (truncating).
    IDiv,
    /// Integer `mod` (sign of the dividend).
    Mod,
    Min,
    Max,
    Pow,
    Atan2,
    And,
    Or,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TernOp {
    Clamp,
    Mix,
    Smoothstep,
    /// `a·b + c`, rounded twice (a multiplication then an addition, not a fused FMA, so
    /// results do not depend on the machine). Made by the code generator's peephole.
    MulAdd,
    /// `a ? b : c` with `a` a mask.
    Select,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NoiseFn {
    /// args: x, y, z, rep (a register or immediate).
    Hasard,
    /// args: x, y, z, period (an immediate after specialisation; 0 = none).
    Noise,
    /// args: x, y, z, octaves, period (immediates after specialisation).
    Fbm,
    Turbulence,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    Copy(Operand),
    Un(UnOp, Operand),
    Bin(BinOp, Operand, Operand),
    Tern(TernOp, Operand, Operand, Operand),
    /// A noise built-in; `args` as [`NoiseFn`] says (unused trailing ones are `Int(0)`).
    Noise(NoiseFn, Box<[Operand; 5]>),
    /// `elems[index − lo]`: an array element chosen by a run-time index (the `Int` operand).
    /// Folds to a copy once the index is a constant (e.g. in an unrolled loop); otherwise the
    /// elements must all be immediates (a frozen global array: a table lookup).
    Pick(Box<[Operand]>, Operand, i64),
    /// The name of the figure being shaded (`Str`): replaced by a constant in specialisation
    /// (opt.rs), so that `Nom = 'VASE'` folds per figure.
    FigureName,
    /// Counts `n` against the call's iteration budget (which the interpreter charges for
    /// every call as well as every loop iteration): an inlined call, or the iterations of a
    /// `For` that was unrolled. Its destination is a dummy register that is never read; it is
    /// never folded or removed.
    Tick(u32),
}

impl Op {
    /// Every operand, in order.
    pub fn operands(&self) -> Vec<&Operand> {
        match self {
            Op::Copy(a) | Op::Un(_, a) => vec![a],
            Op::Bin(_, a, b) => vec![a, b],
            Op::Tern(_, a, b, c) => vec![a, b, c],
            Op::Noise(_, args) => args.iter().collect(),
            Op::Pick(e, i, _) => e.iter().chain(std::iter::once(i)).collect(),
            Op::FigureName | Op::Tick(_) => vec![],
        }
    }

    pub fn operands_mut(&mut self) -> Vec<&mut Operand> {
        match self {
            Op::Copy(a) | Op::Un(_, a) => vec![a],
            Op::Bin(_, a, b) => vec![a, b],
            Op::Tern(_, a, b, c) => vec![a, b, c],
            Op::Noise(_, args) => args.iter_mut().collect(),
            Op::Pick(e, i, _) => e.iter_mut().chain(std::iter::once(i)).collect(),
            Op::FigureName | Op::Tick(_) => vec![],
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Inst {
    pub dst: Reg,
    pub op: Op,
    pub loc: Loc,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Node {
    Inst(Inst),
    If {
        cond: Operand,
        then_: Block,
        else_: Block,
        loc: Loc,
    },
    /// `loop { head; if !cond { break } body }` — `while c do S` is `head = [c]`, `body = S`;
    /// `repeat S until c` is `head = [S; ¬c]`, `body = []`.
    Loop {
        head: Block,
        cond: Operand,
        body: Block,
        loc: Loc,
    },
    /// `for var := from to|downto to do body` (bounds evaluated once, Pascal semantics: no
    /// iteration when the range is empty).
    For {
        var: Reg,
        from: Operand,
        to: Operand,
        down: bool,
        body: Block,
        loc: Loc,
    },
}

pub type Block = Vec<Node>;

/// One texture function, ready to specialise and compile.
#[derive(Clone, Debug)]
pub struct Function {
    pub name: String,
    pub regs: Vec<RegInfo>,
    /// Registers filled from the batch before the body runs, in the caller's order.
    pub inputs: Vec<Reg>,
    /// Registers read back after the body, in the caller's order.
    pub outputs: Vec<Reg>,
    pub body: Block,
    /// Source spans, interned (what a [`Loc`] indexes).
    pub locs: Vec<Span>,
    /// The function's own location (a NaN reaching an output is reported there).
    pub loc: Loc,
}

impl Function {
    pub fn ty(&self, r: Reg) -> Ty {
        self.regs[r as usize].ty
    }

    pub fn operand_ty(&self, o: &Operand) -> Ty {
        match o {
            Operand::Reg(r) => self.ty(*r),
            Operand::Imm(Imm::Real(_)) => Ty::Real,
            Operand::Imm(Imm::Int(_)) => Ty::Int,
            Operand::Imm(Imm::Bool(_)) => Ty::Bool,
            Operand::Imm(Imm::Str(_)) => Ty::Str,
        }
    }

    /// Checks that every register exists and every location exists.
    pub fn validate(&self) -> Result<(), ShadeError> {
        let n = self.regs.len() as u32;
        let nl = self.locs.len() as u32;
        let bad_reg = |r: Reg| -> Result<(), ShadeError> {
            if r < n {
                Ok(())
            } else {
                Err(ShadeError(format!("register r{r} out of range")))
            }
        };
        let bad_op = |o: &Operand| match o {
            Operand::Reg(r) => bad_reg(*r),
            Operand::Imm(_) => Ok(()),
        };
        let bad_loc = |l: Loc| {
            if l < nl {
                Ok(())
            } else {
                Err(ShadeError(format!("location {l} out of range")))
            }
        };
        fn walk(
            b: &Block,
            r: &dyn Fn(Reg) -> Result<(), ShadeError>,
            o: &dyn Fn(&Operand) -> Result<(), ShadeError>,
            l: &dyn Fn(Loc) -> Result<(), ShadeError>,
        ) -> Result<(), ShadeError> {
            for node in b {
                match node {
                    Node::Inst(i) => {
                        r(i.dst)?;
                        l(i.loc)?;
                        for a in i.op.operands() {
                            o(a)?;
                        }
                    }
                    Node::If {
                        cond,
                        then_,
                        else_,
                        loc,
                    } => {
                        o(cond)?;
                        l(*loc)?;
                        walk(then_, r, o, l)?;
                        walk(else_, r, o, l)?;
                    }
                    Node::Loop {
                        head,
                        cond,
                        body,
                        loc,
                    } => {
                        o(cond)?;
                        l(*loc)?;
                        walk(head, r, o, l)?;
                        walk(body, r, o, l)?;
                    }
                    Node::For {
                        var,
                        from,
                        to,
                        body,
                        loc,
                        ..
                    } => {
                        r(*var)?;
                        o(from)?;
                        o(to)?;
                        l(*loc)?;
                        walk(body, r, o, l)?;
                    }
                }
            }
            Ok(())
        }
        for &r in self.inputs.iter().chain(&self.outputs) {
            bad_reg(r)?;
        }
        bad_loc(self.loc)?;
        walk(&self.body, &bad_reg, &bad_op, &bad_loc)
    }

    /// Number of instructions (not counting structure), for tests and dumps.
    pub fn inst_count(&self) -> usize {
        fn count(b: &Block) -> usize {
            b.iter()
                .map(|n| match n {
                    Node::Inst(_) => 1,
                    Node::If { then_, else_, .. } => count(then_) + count(else_),
                    Node::Loop { head, body, .. } => count(head) + count(body),
                    Node::For { body, .. } => count(body),
                })
                .sum()
        }
        count(&self.body)
    }

    /// How many instructions of `f` satisfy `pred` (e.g. count the sines after CSE).
    pub fn count_ops(&self, pred: &dyn Fn(&Op) -> bool) -> usize {
        fn count(b: &Block, p: &dyn Fn(&Op) -> bool) -> usize {
            b.iter()
                .map(|n| match n {
                    Node::Inst(i) => usize::from(p(&i.op)),
                    Node::If { then_, else_, .. } => count(then_, p) + count(else_, p),
                    Node::Loop { head, body, .. } => count(head, p) + count(body, p),
                    Node::For { body, .. } => count(body, p),
                })
                .sum()
        }
        count(&self.body, pred)
    }
}

// ---------------------------------------------------------------------------------------------
// Builder.

/// Builds a [`Function`] block by block. Used by the lowering (lower.rs) and by tests that
/// hand-write programs.
pub struct Builder {
    f: Function,
    blocks: Vec<Block>,
}

impl Builder {
    /// A new function; `loc` is its own span (its declaration).
    pub fn new(name: &str, loc: Span) -> Builder {
        let f = Function {
            name: name.to_string(),
            regs: Vec::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            body: Vec::new(),
            locs: vec![loc],
            loc: 0,
        };
        Builder {
            f,
            blocks: vec![Vec::new()],
        }
    }

    /// Interns a source span.
    pub fn loc(&mut self, span: Span) -> Loc {
        if let Some(i) = self.f.locs.iter().position(|l| *l == span) {
            return i as Loc;
        }
        self.f.locs.push(span);
        (self.f.locs.len() - 1) as Loc
    }

    /// The function's own location.
    pub fn fn_loc(&self) -> Loc {
        self.f.loc
    }

    pub fn reg(&mut self, ty: Ty, kind: RegKind, name: &str) -> Reg {
        self.f.regs.push(RegInfo {
            ty,
            kind,
            name: name.to_string(),
        });
        (self.f.regs.len() - 1) as Reg
    }

    /// A variable register (assignable many times; starts at 0 unless an input).
    pub fn var(&mut self, ty: Ty, name: &str) -> Reg {
        self.reg(ty, RegKind::Var, name)
    }

    pub fn temp(&mut self, ty: Ty) -> Reg {
        self.reg(ty, RegKind::Temp, "")
    }

    /// A new input variable (filled from the batch, in call order).
    pub fn input(&mut self, ty: Ty, name: &str) -> Reg {
        let r = self.var(ty, name);
        self.f.inputs.push(r);
        r
    }

    pub fn output(&mut self, r: Reg) {
        self.f.outputs.push(r);
    }

    pub fn ty(&self, r: Reg) -> Ty {
        self.f.ty(r)
    }

    pub fn operand_ty(&self, o: &Operand) -> Ty {
        self.f.operand_ty(o)
    }

    pub fn emit(&mut self, dst: Reg, op: Op, loc: Loc) {
        self.push(Node::Inst(Inst { dst, op, loc }));
    }

    fn push(&mut self, n: Node) {
        if let Some(b) = self.blocks.last_mut() {
            b.push(n);
        }
    }

    /// `dst := op` into a new temporary of type `ty`.
    pub fn op(&mut self, ty: Ty, op: Op, loc: Loc) -> Operand {
        let t = self.temp(ty);
        self.emit(t, op, loc);
        Operand::Reg(t)
    }

    fn result_ty(&self, op: &Op) -> Ty {
        match op {
            Op::Copy(a) => self.operand_ty(a),
            Op::Un(UnOp::Not, _) => Ty::Bool,
            Op::Un(UnOp::Floor | UnOp::Ceil | UnOp::Trunc | UnOp::Round, _) => Ty::Int,
            Op::Un(UnOp::Neg | UnOp::Abs | UnOp::Sqr, a) => self.operand_ty(a),
            Op::Un(..) => Ty::Real,
            Op::Bin(
                BinOp::And
                | BinOp::Or
                | BinOp::Lt
                | BinOp::Le
                | BinOp::Gt
                | BinOp::Ge
                | BinOp::Eq
                | BinOp::Ne,
                ..,
            ) => Ty::Bool,
            Op::Bin(BinOp::IDiv | BinOp::Mod, ..) => Ty::Int,
            Op::Bin(BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Min | BinOp::Max, a, b) => {
                if self.operand_ty(a) == Ty::Int && self.operand_ty(b) == Ty::Int {
                    Ty::Int
                } else {
                    Ty::Real
                }
            }
            Op::Bin(..) => Ty::Real,
            Op::Tern(TernOp::Select, _, b, _) => self.operand_ty(b),
            Op::Tern(TernOp::Clamp, a, b, c) => {
                if [a, b, c].iter().all(|o| self.operand_ty(o) == Ty::Int) {
                    Ty::Int
                } else {
                    Ty::Real
                }
            }
            Op::Tern(..) | Op::Noise(..) => Ty::Real,
            Op::Pick(e, ..) => e.first().map_or(Ty::Real, |o| self.operand_ty(o)),
            Op::FigureName => Ty::Str,
            Op::Tick(_) => Ty::Int,
        }
    }

    /// A new temporary holding `op`, its type inferred.
    pub fn val(&mut self, op: Op, loc: Loc) -> Operand {
        let ty = self.result_ty(&op);
        self.op(ty, op, loc)
    }

    pub fn un(&mut self, u: UnOp, a: impl Into<Operand>, loc: Loc) -> Operand {
        self.val(Op::Un(u, a.into()), loc)
    }

    pub fn bin(
        &mut self,
        o: BinOp,
        a: impl Into<Operand>,
        b: impl Into<Operand>,
        loc: Loc,
    ) -> Operand {
        self.val(Op::Bin(o, a.into(), b.into()), loc)
    }

    /// `var := value`.
    pub fn assign(&mut self, var: Reg, value: impl Into<Operand>, loc: Loc) {
        self.emit(var, Op::Copy(value.into()), loc);
    }

    /// `if cond then … else …`, each side built by a closure.
    pub fn if_(
        &mut self,
        cond: impl Into<Operand>,
        loc: Loc,
        then_: impl FnOnce(&mut Builder),
        else_: impl FnOnce(&mut Builder),
    ) {
        let t = self.sub(then_);
        let e = self.sub(else_);
        self.push(Node::If {
            cond: cond.into(),
            then_: t,
            else_: e,
            loc,
        });
    }

    /// `while cond do body`: `cond` builds the condition's code and returns its operand.
    pub fn while_(
        &mut self,
        loc: Loc,
        cond: impl FnOnce(&mut Builder) -> Operand,
        body: impl FnOnce(&mut Builder),
    ) {
        self.blocks.push(Vec::new());
        let c = cond(self);
        let head = self.blocks.pop().unwrap_or_default();
        let body = self.sub(body);
        self.push(Node::Loop {
            head,
            cond: c,
            body,
            loc,
        });
    }

    /// `repeat body until cond`.
    pub fn repeat(
        &mut self,
        loc: Loc,
        body: impl FnOnce(&mut Builder),
        cond: impl FnOnce(&mut Builder) -> Operand,
    ) {
        self.blocks.push(Vec::new());
        body(self);
        let c = cond(self);
        let nc = self.un(UnOp::Not, c, loc);
        let head = self.blocks.pop().unwrap_or_default();
        self.push(Node::Loop {
            head,
            cond: nc,
            body: Vec::new(),
            loc,
        });
    }

    /// `for var := from to|downto to do body`.
    pub fn for_(
        &mut self,
        var: Reg,
        from: impl Into<Operand>,
        to: impl Into<Operand>,
        down: bool,
        loc: Loc,
        body: impl FnOnce(&mut Builder),
    ) {
        let body = self.sub(body);
        self.push(Node::For {
            var,
            from: from.into(),
            to: to.into(),
            down,
            body,
            loc,
        });
    }

    /// Starts collecting nodes into a new block (for callers that cannot use closures).
    pub fn begin_block(&mut self) {
        self.blocks.push(Vec::new());
    }

    /// Ends the block begun by [`Builder::begin_block`] and returns it.
    pub fn end_block(&mut self) -> Block {
        if self.blocks.len() > 1 {
            self.blocks.pop().unwrap_or_default()
        } else {
            Vec::new()
        }
    }

    /// Appends a node (or a whole block) to the current block.
    pub fn push_node(&mut self, n: Node) {
        self.push(n);
    }

    pub fn extend(&mut self, b: Block) {
        for n in b {
            self.push(n);
        }
    }

    fn sub(&mut self, f: impl FnOnce(&mut Builder)) -> Block {
        self.blocks.push(Vec::new());
        f(self);
        self.blocks.pop().unwrap_or_default()
    }

    pub fn finish(mut self) -> Result<Function, ShadeError> {
        if self.blocks.len() != 1 {
            return Err(ShadeError("unbalanced blocks in the IR builder".into()));
        }
        self.f.body = self.blocks.pop().unwrap_or_default();
        self.f.validate()?;
        Ok(self.f)
    }
}

// ---------------------------------------------------------------------------------------------
// Scalar evaluation: the meaning of the IR, in f64, one point at a time.

/// Value of an operation on immediates (f64 arithmetic; integers truncated). `None` for
/// string operations other than comparisons, and for noise calls with non-immediate
/// arguments. Used by constant folding and by [`eval`].
pub fn fold_op(op: &Op, vals: &[Imm], dst_ty: Ty) -> Option<Imm> {
    let f = |i: usize| vals.get(i).map(Imm::as_f64).unwrap_or(f64::NAN);
    let b = |i: usize| matches!(vals.get(i), Some(Imm::Bool(true)));
    let v = match op {
        Op::Copy(_) => return vals.first().cloned().map(|v| retype(v, dst_ty)),
        Op::FigureName | Op::Tick(_) => return None,
        Op::Pick(e, _, lo) => {
            let k = vals.get(e.len())?.as_f64() as i64 - lo;
            if k < 0 || k as usize >= e.len() {
                return None;
            }
            return vals.get(k as usize).cloned().map(|v| retype(v, dst_ty));
        }
        Op::Un(u, _) => {
            let x = f(0);
            match u {
                UnOp::Neg => -x,
                UnOp::Not => return Some(Imm::Bool(!b(0))),
                UnOp::Abs => x.abs(),
                UnOp::Sqr => x * x,
                UnOp::Sqrt => x.sqrt(),
                UnOp::Sin => x.sin(),
                UnOp::Cos => x.cos(),
                UnOp::Tan => x.tan(),
                UnOp::Atan => x.atan(),
                UnOp::Exp => x.exp(),
                UnOp::Ln => x.ln(),
                UnOp::Log10 => x.log10(),
                UnOp::Floor => x.floor(),
                UnOp::Ceil => x.ceil(),
                UnOp::Trunc => x.trunc(),
                UnOp::Round => x.round(),
                UnOp::Frac => x - x.trunc(),
            }
        }
        Op::Bin(o, ..) => {
            if let (Some(Imm::Str(a)), Some(Imm::Str(c))) = (vals.first(), vals.get(1)) {
                let (a, c) = (a.trim_end_matches(' '), c.trim_end_matches(' '));
                let r = match o {
                    BinOp::Eq => a == c,
                    BinOp::Ne => a != c,
                    BinOp::Lt => a < c,
                    BinOp::Le => a <= c,
                    BinOp::Gt => a > c,
                    BinOp::Ge => a >= c,
                    _ => return None,
                };
                return Some(Imm::Bool(r));
            }
            let (x, y) = (f(0), f(1));
            match o {
                BinOp::Add => x + y,
                BinOp::Sub => x - y,
                BinOp::Mul => x * y,
                BinOp::Div => x / y,
                BinOp::IDiv => (x / y).trunc(),
                BinOp::Mod => x - y * (x / y).trunc(),
                BinOp::Min => x.min(y),
                BinOp::Max => x.max(y),
                BinOp::Pow => x.powf(y),
                BinOp::Atan2 => x.atan2(y),
                BinOp::And => return Some(Imm::Bool(b(0) && b(1))),
                BinOp::Or => return Some(Imm::Bool(b(0) || b(1))),
                BinOp::Lt => return Some(Imm::Bool(x < y)),
                BinOp::Le => return Some(Imm::Bool(x <= y)),
                BinOp::Gt => return Some(Imm::Bool(x > y)),
                BinOp::Ge => return Some(Imm::Bool(x >= y)),
                BinOp::Eq => return Some(Imm::Bool(vals.first() == vals.get(1) || x == y)),
                BinOp::Ne => return Some(Imm::Bool(!(vals.first() == vals.get(1) || x == y))),
            }
        }
        Op::Tern(t, ..) => {
            let (x, y, z) = (f(0), f(1), f(2));
            match t {
                TernOp::Clamp => x.max(y).min(z),
                TernOp::Mix => x + (y - x) * z,
                TernOp::MulAdd => x * y + z,
                TernOp::Smoothstep => {
                    if x == y {
                        return Some(Imm::of(dst_ty, if z < x { 0.0 } else { 1.0 }));
                    }
                    let t = ((z - x) / (y - x)).clamp(0.0, 1.0);
                    t * t * (3.0 - 2.0 * t)
                }
                TernOp::Select => {
                    return vals
                        .get(if b(0) { 1 } else { 2 })
                        .cloned()
                        .map(|v| retype(v, dst_ty));
                }
            }
        }
        Op::Noise(n, _) => {
            let (x, y, z) = (f(0), f(1), f(2));
            let per = |v: f64| if v >= 1.0 { Some(v as u32) } else { None };
            match n {
                NoiseFn::Hasard => soltex_noise::hasard(x, y, z, f(3)),
                NoiseFn::Noise => soltex_noise::noise(x, y, z, per(f(3))),
                NoiseFn::Fbm => soltex_noise::fbm(x, y, z, f(3).max(0.0) as u32, per(f(4))),
                NoiseFn::Turbulence => {
                    soltex_noise::turbulence(x, y, z, f(3).max(0.0) as u32, per(f(4)))
                }
            }
        }
    };
    Some(Imm::of(dst_ty, v))
}

fn retype(v: Imm, ty: Ty) -> Imm {
    match (&v, ty) {
        (Imm::Str(_), _) | (_, Ty::Str) => v,
        (Imm::Bool(_), Ty::Bool) => v,
        _ => Imm::of(ty, v.as_f64()),
    }
}

/// A fault of the scalar evaluator (mirrors the VM's faults).
#[derive(Clone, Debug, PartialEq)]
pub enum EvalFault {
    DivZero(Loc),
    LoopLimit(Loc),
    Unsupported(String),
}

/// Evaluates `f` on one point in f64 (`inputs` in [`Function::inputs`] order); returns the
/// outputs. `figure_name` answers [`Op::FigureName`]. Loops stop with a fault after
/// `loop_limit` iterations.
pub fn eval(
    f: &Function,
    inputs: &[Imm],
    figure_name: &str,
    loop_limit: u64,
) -> Result<Vec<Imm>, EvalFault> {
    let mut regs: Vec<Imm> = f.regs.iter().map(|r| Imm::of(r.ty, 0.0)).collect();
    for (r, v) in f.inputs.iter().zip(inputs) {
        regs[*r as usize] = v.clone();
    }
    let name = Imm::Str(Arc::from(figure_name));
    let mut budget = Budget {
        used: 0,
        limit: loop_limit,
    };
    eval_block(f, &f.body, &mut regs, &name, &mut budget)?;
    Ok(f.outputs
        .iter()
        .map(|r| regs[*r as usize].clone())
        .collect())
}

/// Loop iterations of one call: shared by all its loops, as in the interpreter.
struct Budget {
    used: u64,
    limit: u64,
}

impl Budget {
    fn tick(&mut self, loc: Loc) -> Result<(), EvalFault> {
        self.used += 1;
        if self.used > self.limit {
            Err(EvalFault::LoopLimit(loc))
        } else {
            Ok(())
        }
    }
}

fn eval_block(
    f: &Function,
    b: &Block,
    regs: &mut Vec<Imm>,
    name: &Imm,
    limit: &mut Budget,
) -> Result<(), EvalFault> {
    let get = |regs: &Vec<Imm>, o: &Operand| match o {
        Operand::Reg(r) => regs[*r as usize].clone(),
        Operand::Imm(i) => i.clone(),
    };
    for node in b {
        match node {
            Node::Inst(i) => {
                let vals: Vec<Imm> = i.op.operands().into_iter().map(|o| get(regs, o)).collect();
                if let Op::Bin(BinOp::Div | BinOp::IDiv | BinOp::Mod, _, _) = i.op
                    && vals[1].as_f64() == 0.0
                {
                    return Err(EvalFault::DivZero(i.loc));
                }
                if let Op::Tick(n) = i.op {
                    for _ in 0..n {
                        limit.tick(i.loc)?;
                    }
                    continue;
                }
                let v = if i.op == Op::FigureName {
                    name.clone()
                } else {
                    fold_op(&i.op, &vals, f.ty(i.dst))
                        .ok_or_else(|| EvalFault::Unsupported(format!("{:?}", i.op)))?
                };
                regs[i.dst as usize] = v;
            }
            Node::If {
                cond, then_, else_, ..
            } => {
                if get(regs, cond) == Imm::Bool(true) {
                    eval_block(f, then_, regs, name, limit)?;
                } else {
                    eval_block(f, else_, regs, name, limit)?;
                }
            }
            Node::Loop {
                head,
                cond,
                body,
                loc,
            } => loop {
                eval_block(f, head, regs, name, limit)?;
                if get(regs, cond) != Imm::Bool(true) {
                    break;
                }
                limit.tick(*loc)?;
                eval_block(f, body, regs, name, limit)?;
            },
            Node::For {
                var,
                from,
                to,
                down,
                body,
                loc,
            } => {
                let (a, z) = (
                    get(regs, from).as_f64() as i64,
                    get(regs, to).as_f64() as i64,
                );
                let ty = f.ty(*var);
                let mut i = a;
                while (!down && i <= z) || (*down && i >= z) {
                    limit.tick(*loc)?;
                    regs[*var as usize] = Imm::of(ty, i as f64);
                    eval_block(f, body, regs, name, limit)?;
                    i += if *down { -1 } else { 1 };
                }
            }
        }
    }
    Ok(())
}
