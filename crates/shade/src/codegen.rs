//! Code generation: a specialised [`ir::Function`] (structured, scalar semantics) → flat
//! masked [`vm::Code`] for the batched VM. Owns mask introduction, constant registers,
//! fault checks and loop counters; knows nothing about the scene language or about how the VM
//! runs an instruction.
//!
//! Schematically, for
//! ```text
//! if x > 0.5 then v := sin(x) else v := 0;  while v < 1 do v := v * 2
//! ```
//! we generate code that resembles (every line is one loop over the batch's lanes):
//! ```text
//!     c0 := 0.5; c1 := 0; c2 := 1; c3 := 2          (constant registers, loaded once per call)
//!     t0 := x > c0                                    (a mask)
//!     m1 := t0                 SkipIfNone m1 → L1     (then-side under mask m1)
//!     t1 := sin(x);  v := m1 ? t1 : v
//! L1: m2 := ¬t0                SkipIfNone m2 → L2     (else-side under mask m2)
//!     v := m2 ? c1 : v
//! L2: a := all-true                                   (lanes still looping)
//! L3: t2 := v < c2;  a := a ∧ t2
//!     LoopTest a → L4          (leave when no lane is active; count an iteration on each
//!                               active lane, fault when one passes the per-call limit)
//!     t3 := v * c3;  v := a ? t3 : v
//!     Jump L3
//! L4: CheckFinite out …        (outputs; inputs on entry; values that may be NaN or infinite
//!                               where they are made, under the current mask: finite_checks)
//! ```
//! Both sides of a branch run under their masks (skipped when no lane takes them); a variable
//! assigned under a mask keeps its old value on inactive lanes, temporaries are written on all
//! lanes (their inactive lanes are never read). Divisions are preceded by a zero check under
//! the current mask, so a lane that took the other branch never faults; integer results that
//! may leave the f32-exact range, `clamp` bounds and ticks (calls, unrolled loops) get their
//! checks too (lib.rs, "Faults").

use crate::ShadeError;
use crate::ir::{self, BinOp, Block, Function, Imm, Node, NoiseFn, Op, Operand, RegKind, Ty, UnOp};
use crate::opt;
use crate::vm::{Code, CodeParts, Inst};
use std::collections::{HashMap, HashSet};

struct Gen<'a> {
    f: &'a Function,
    insts: Vec<Inst>,
    nregs: u32,
    consts: HashMap<u32, u32>,
    const_list: Vec<(u32, f32)>,
    iter_reg: Option<u32>,
    true_reg: Option<u32>,
    /// Exit set of the current masked region (see `is_var`).
    exit: HashSet<u32>,
    /// Reads of each IR register (for the multiply-add peephole).
    uses: HashMap<u32, usize>,
    /// Index of the last jump target (see `here`).
    label: usize,
    /// The NaN and infinity checks (see [`finite_checks`]).
    finite: FiniteChecks,
    /// Whether ticks are emitted at all (see [`generate_with`]).
    ticks: bool,
}

fn imm_bits(i: &Imm) -> Result<f32, ShadeError> {
    Ok(match i {
        Imm::Real(r) if !(*r as f32).is_finite() => {
            return Err(ShadeError(format!(
                "the real {r} does not fit in the compiled code's f32 lanes"
            )));
        }
        Imm::Real(r) => *r as f32,
        // Integers are exact f32 lanes below 2²⁴ (module docs of lib.rs): a larger constant
        // would compute something other than the interpreter's i64.
        Imm::Int(n) if n.unsigned_abs() >= 1 << 24 => {
            return Err(ShadeError(format!(
                "the integer {n} is beyond what the compiled code holds exactly (|n| < 2^24)"
            )));
        }
        Imm::Int(n) => *n as f32,
        Imm::Bool(true) => f32::from_bits(u32::MAX),
        Imm::Bool(false) => 0.0,
        Imm::Str(s) => {
            return Err(ShadeError(format!(
                "the string '{s}' is used at run time (only figure-name comparisons that fold per figure are compiled)"
            )));
        }
    })
}

impl Gen<'_> {
    /// Whether a write to `r` under a mask must keep the inactive lanes: `r` is a language
    /// variable (registers made here are temporaries) whose old value may still be read on a
    /// lane outside the mask (it is in the region's exit set).
    fn is_var(&self, r: u32) -> bool {
        self.f
            .regs
            .get(r as usize)
            .is_some_and(|i| i.kind == RegKind::Var)
            && self.exit.contains(&r)
    }

    fn new_reg(&mut self) -> u32 {
        self.nregs += 1;
        self.nregs - 1
    }

    fn konst(&mut self, v: f32) -> u32 {
        if let Some(&r) = self.consts.get(&v.to_bits()) {
            return r;
        }
        let r = self.new_reg();
        self.consts.insert(v.to_bits(), r);
        self.const_list.push((r, v));
        r
    }

    fn operand(&mut self, o: &Operand) -> Result<u32, ShadeError> {
        match o {
            Operand::Reg(r) => {
                if self.f.ty(*r) == Ty::Str {
                    return Err(ShadeError(format!(
                        "a string value ({}) is used at run time in {}",
                        self.f.regs[*r as usize].name, self.f.name
                    )));
                }
                Ok(*r)
            }
            Operand::Imm(i) => {
                let v = imm_bits(i)?;
                Ok(self.konst(v))
            }
        }
    }

    /// A noise call's period (`max` 2²⁰) or octave count (`max` 32): a constant in the range
    /// the interpreter accepts, else the function is not compiled (the interpreter raises the
    /// fault, or not, if the call runs).
    fn imm_u32(&self, o: &Operand, what: &str, max: f64) -> Result<u32, ShadeError> {
        match o {
            Operand::Imm(i)
                if i.as_f64() >= 0.0 && i.as_f64() <= max && i.as_f64().fract() == 0.0 =>
            {
                Ok(i.as_f64() as u32)
            }
            Operand::Imm(i) => Err(ShadeError(format!(
                "a noise {what} of {} is outside what the interpreter accepts",
                i.as_f64()
            ))),
            _ => Err(ShadeError(format!(
                "the {what} of a noise call must be a constant once globals are frozen"
            ))),
        }
    }

    fn all_true(&mut self) -> u32 {
        match self.true_reg {
            Some(r) => r,
            None => {
                let r = self.konst(f32::from_bits(u32::MAX));
                self.true_reg = Some(r);
                r
            }
        }
    }

    /// `dst := value-register`, under `mask` when `dst` is a variable.
    fn write(&mut self, dst: u32, src: u32, mask: Option<u32>) {
        match mask {
            Some(m) if self.is_var(dst) => {
                self.insts.push(Inst::Tern {
                    op: ir::TernOp::Select,
                    d: dst,
                    a: m,
                    b: src,
                    c: dst,
                });
            }
            _ => {
                if src != dst {
                    self.insts.push(Inst::Copy { d: dst, a: src });
                }
            }
        }
    }

    /// The register an op writes: `dst` itself, or a fresh temporary to be selected into it.
    fn target(&mut self, dst: u32, mask: Option<u32>) -> u32 {
        if mask.is_some() && self.is_var(dst) {
            self.new_reg()
        } else {
            dst
        }
    }

    /// The checks on the value `t` just computed for `i.dst` (before it is selected into a
    /// variable): NaN or infinity where [`finite_checks`] asks, and for an integer result
    /// whether the lanes still hold it exactly.
    fn check_result(&mut self, i: &ir::Inst, t: u32, mask: Option<u32>) {
        let checked = match self.f.regs[i.dst as usize].kind {
            RegKind::Temp => self.finite.made.contains(&i.dst),
            RegKind::Var => self
                .finite
                .var_write_checked(i, self.f.ty(i.dst) == Ty::Real),
        };
        if checked {
            self.insts.push(Inst::CheckFinite {
                src: t,
                mask,
                loc: i.loc,
            });
        }
        if self.f.ty(i.dst) == Ty::Int && int_may_leave_range(&i.op) {
            self.insts.push(Inst::CheckIntRange {
                src: t,
                mask,
                loc: i.loc,
            });
        }
    }

    /// Writes the value `t` computed for `i.dst` and checks it: before a masked select into a
    /// variable, or after a plain write (so that `t := op; dst := t` stays adjacent, for the
    /// register allocator to coalesce into `dst := op`).
    fn finish(&mut self, i: &ir::Inst, t: u32, mask: Option<u32>) {
        if mask.is_some() && self.is_var(i.dst) {
            self.check_result(i, t, mask);
            self.write(i.dst, t, mask);
        } else {
            self.write(i.dst, t, mask);
            self.check_result(i, i.dst, mask);
        }
    }

    fn inst(&mut self, i: &ir::Inst, mask: Option<u32>) -> Result<(), ShadeError> {
        if self.f.ty(i.dst) == Ty::Str {
            return Err(ShadeError(format!(
                "a string variable ({}) is assigned at run time in {}",
                self.f.regs[i.dst as usize].name, self.f.name
            )));
        }
        match &i.op {
            Op::Copy(a) => {
                let a = self.operand(a)?;
                self.finish(i, a, mask);
            }
            Op::FigureName => {
                return Err(ShadeError("the figure name was not specialised".into()));
            }
            Op::Tick(n) => {
                if self.ticks && *n > 0 {
                    if self.iter_reg.is_none() {
                        self.iter_reg = Some(self.new_reg());
                    }
                    self.insts.push(Inst::Tick {
                        n: *n,
                        mask,
                        loc: i.loc,
                    });
                }
            }
            Op::Pick(elems, idx, lo) => {
                let mut table = Vec::with_capacity(elems.len());
                for e in elems.iter() {
                    match e {
                        Operand::Imm(v) => table.push(imm_bits(v)?),
                        Operand::Reg(_) => {
                            return Err(ShadeError(
                                "a local array indexed by a value known only at run time".into(),
                            ));
                        }
                    }
                }
                let idx = self.operand(idx)?;
                let t = self.target(i.dst, mask);
                self.insts.push(Inst::Table {
                    d: t,
                    idx,
                    lo: *lo,
                    table: table.into(),
                    loc: i.loc,
                });
                self.finish(i, t, mask);
            }
            Op::Un(op, a) => {
                let a = self.operand(a)?;
                let t = self.target(i.dst, mask);
                self.insts.push(Inst::Un { op: *op, d: t, a });
                self.finish(i, t, mask);
            }
            Op::Bin(op, a, b) => {
                let divisor_checked = matches!(op, BinOp::Div | BinOp::IDiv | BinOp::Mod)
                    && !b.imm().is_some_and(|v| v.as_f64() != 0.0);
                let (a, b) = (self.operand(a)?, self.operand(b)?);
                if divisor_checked {
                    self.insts.push(Inst::CheckNonZero {
                        src: b,
                        mask,
                        loc: i.loc,
                    });
                }
                let t = self.target(i.dst, mask);
                if *op == BinOp::Add {
                    self.add(t, a, b);
                } else {
                    self.insts.push(Inst::Bin {
                        op: *op,
                        d: t,
                        a,
                        b,
                    });
                }
                self.finish(i, t, mask);
            }
            Op::Tern(op, a, b, c) => {
                // `clamp` needs lo ≤ hi (checked first, as the interpreter does).
                let clamp_ok = *op == ir::TernOp::Clamp
                    && matches!((b.imm(), c.imm()), (Some(lo), Some(hi)) if lo.as_f64() <= hi.as_f64());
                let (a, b, c) = (self.operand(a)?, self.operand(b)?, self.operand(c)?);
                if *op == ir::TernOp::Clamp && !clamp_ok {
                    self.insts.push(Inst::CheckLe {
                        a: b,
                        b: c,
                        mask,
                        loc: i.loc,
                    });
                }
                let t = self.target(i.dst, mask);
                self.insts.push(Inst::Tern {
                    op: *op,
                    d: t,
                    a,
                    b,
                    c,
                });
                self.finish(i, t, mask);
            }
            Op::Noise(n, args) => {
                let (x, y, z) = (
                    self.operand(&args[0])?,
                    self.operand(&args[1])?,
                    self.operand(&args[2])?,
                );
                let t = self.target(i.dst, mask);
                let inst = match n {
                    NoiseFn::Hasard => {
                        let rep = self.operand(&args[3])?;
                        Inst::Hasard { d: t, x, y, z, rep }
                    }
                    NoiseFn::Noise => {
                        let period = self.imm_u32(&args[3], "period", f64::from(1u32 << 20))?;
                        Inst::Noise {
                            d: t,
                            x,
                            y,
                            z,
                            period,
                        }
                    }
                    NoiseFn::Fbm | NoiseFn::Turbulence => {
                        let octaves = self.imm_u32(&args[3], "octave count", 32.0)?;
                        let period = self.imm_u32(&args[4], "period", f64::from(1u32 << 20))?;
                        if *n == NoiseFn::Fbm {
                            Inst::Fbm {
                                d: t,
                                x,
                                y,
                                z,
                                octaves,
                                period,
                            }
                        } else {
                            Inst::Turbulence {
                                d: t,
                                x,
                                y,
                                z,
                                octaves,
                                period,
                            }
                        }
                    }
                };
                self.insts.push(inst);
                self.finish(i, t, mask);
            }
        }
        Ok(())
    }

    /// A mask for "`mask` and `cond`" (`negate`: and not `cond`).
    fn and_mask(&mut self, mask: Option<u32>, cond: u32, negate: bool) -> u32 {
        let c = if negate {
            let n = self.new_reg();
            self.insts.push(Inst::Un {
                op: UnOp::Not,
                d: n,
                a: cond,
            });
            n
        } else {
            cond
        };
        match mask {
            None => c,
            Some(m) => {
                let r = self.new_reg();
                self.insts.push(Inst::Bin {
                    op: BinOp::And,
                    d: r,
                    a: m,
                    b: c,
                });
                r
            }
        }
    }

    /// A position other code jumps to (no peephole may reach across it).
    fn here(&mut self) -> u32 {
        self.label = self.insts.len();
        self.insts.len() as u32
    }

    /// Emits `d := a + b`, fusing it with the instruction just emitted when that is
    /// `t := x·y` and `t` is a temporary read only here: `d := x·y + other` (one pass over
    /// the batch instead of two).
    fn add(&mut self, d: u32, a: u32, b: u32) {
        // Look back through the current straight run (after the last jump target, no control
        // instruction in between, so no pending jump patch refers past the removed one) for
        // `t := x·y` with `t` read only here and x, y, t untouched since.
        let mut k = self.insts.len();
        while k > self.label {
            k -= 1;
            match self.insts[k] {
                Inst::Bin {
                    op: BinOp::Mul,
                    d: t,
                    a: x,
                    b: y,
                } if t == a || t == b => {
                    let other = if t == a { b } else { a };
                    let single = self.uses.get(&t) == Some(&1) && !self.is_ir_var(t);
                    let clobbered = self.insts[k + 1..].iter().any(|i| {
                        // `other` may change in between: the fused op reads it where the
                        // addition was. A check in between that reads `t` needs it made.
                        Inst::dest(i).is_some_and(|w| w == x || w == y || w == t)
                            || matches!(*i, Inst::CheckFinite { src, .. }
                                | Inst::CheckIntRange { src, .. } if src == t)
                    });
                    if single && other != t && !clobbered {
                        self.insts.remove(k);
                        self.insts.push(Inst::Tern {
                            op: ir::TernOp::MulAdd,
                            d,
                            a: x,
                            b: y,
                            c: other,
                        });
                        return;
                    }
                    break;
                }
                Inst::SkipIfNone { .. }
                | Inst::Jump { .. }
                | Inst::LoopTest { .. }
                | Inst::Tick { .. } => break,
                _ => {}
            }
        }
        self.insts.push(Inst::Bin {
            op: BinOp::Add,
            d,
            a,
            b,
        });
    }

    fn is_ir_var(&self, r: u32) -> bool {
        self.f
            .regs
            .get(r as usize)
            .is_none_or(|i| i.kind == RegKind::Var)
    }

    fn patch(&mut self, at: usize, to: u32) {
        if let Some(t) = self.insts[at].target_mut() {
            *t = to;
        }
    }

    /// Runs `body` with `exit` added to the region's exit set (the variables whose values on
    /// inactive lanes may still be read: a write to one of them under a mask must select).
    fn region<T>(
        &mut self,
        exit: &HashSet<u32>,
        body: impl FnOnce(&mut Self) -> Result<T, ShadeError>,
    ) -> Result<T, ShadeError> {
        let saved = self.exit.clone();
        self.exit.extend(exit.iter().copied());
        let r = body(self);
        self.exit = saved;
        r
    }

    fn guarded(
        &mut self,
        m: u32,
        b: &Block,
        out: &HashSet<u32>,
        exit: &HashSet<u32>,
    ) -> Result<(), ShadeError> {
        let at = self.insts.len();
        self.insts.push(Inst::SkipIfNone { mask: m, to: 0 });
        self.region(exit, |g| g.block(b, Some(m), out))?;
        let end = self.here();
        self.patch(at, end);
        Ok(())
    }

    /// `loop { head; active ∧= cond; if none active { break } body; tail }`.
    fn lp(
        &mut self,
        mask: Option<u32>,
        exit: &HashSet<u32>,
        head: &dyn Fn(&mut Self, u32) -> Result<u32, ShadeError>,
        body: &dyn Fn(&mut Self, u32) -> Result<(), ShadeError>,
        loc: ir::Loc,
    ) -> Result<(), ShadeError> {
        let active = self.new_reg();
        let start = match mask {
            Some(m) => m,
            None => self.all_true(),
        };
        self.insts.push(Inst::Copy {
            d: active,
            a: start,
        });
        if self.iter_reg.is_none() {
            self.iter_reg = Some(self.new_reg());
        }
        self.region(exit, |g| {
            let top = g.here();
            let cond = head(g, active)?;
            g.insts.push(Inst::Bin {
                op: BinOp::And,
                d: active,
                a: active,
                b: cond,
            });
            let test = g.insts.len();
            g.insts.push(Inst::LoopTest {
                active,
                exit: 0,
                loc,
            });
            body(g, active)?;
            g.insts.push(Inst::Jump { to: top });
            let end = g.here();
            g.patch(test, end);
            Ok(())
        })
    }

    /// Generates `b` under `mask`; `out` is what is live after `b` (scalar semantics).
    fn block(
        &mut self,
        b: &Block,
        mask: Option<u32>,
        out: &HashSet<u32>,
    ) -> Result<(), ShadeError> {
        // What is live after each node.
        let mut after = vec![HashSet::new(); b.len()];
        let mut live = out.clone();
        for (i, node) in b.iter().enumerate().rev() {
            after[i] = live.clone();
            live = opt::live_in(std::slice::from_ref(node), &live);
        }
        // The block's ticks (its inlined calls) are counted together, at the first: a budget
        // passed is reported no later than the interpreter would.
        let ticks: u32 = b
            .iter()
            .map(|n| match n {
                Node::Inst(ir::Inst {
                    op: Op::Tick(k), ..
                }) => *k,
                _ => 0,
            })
            .fold(0, u32::saturating_add);
        let mut ticked = false;
        for (node, out) in b.iter().zip(&after) {
            match node {
                Node::Inst(i) if matches!(i.op, Op::Tick(_)) => {
                    if !ticked {
                        ticked = true;
                        let all = ir::Inst {
                            dst: i.dst,
                            op: Op::Tick(ticks),
                            loc: i.loc,
                        };
                        self.inst(&all, mask)?;
                    }
                }
                Node::Inst(i) => self.inst(i, mask)?,
                Node::If {
                    cond, then_, else_, ..
                } => match cond {
                    Operand::Imm(Imm::Bool(c)) => {
                        self.block(if *c { then_ } else { else_ }, mask, out)?
                    }
                    _ => {
                        let c = self.operand(cond)?;
                        // The then-side runs first: lanes bound for the else-side must keep
                        // what the else-side reads.
                        let mut then_out = opt::live_in(else_, out);
                        then_out.extend(out.iter().copied());
                        if !then_.is_empty() {
                            let m = self.and_mask(mask, c, false);
                            self.guarded(m, then_, &then_out, &then_out)?;
                        }
                        if !else_.is_empty() {
                            let m = self.and_mask(mask, c, true);
                            self.guarded(m, else_, out, out)?;
                        }
                    }
                },
                Node::Loop {
                    head,
                    cond,
                    body,
                    loc,
                } => {
                    let (before, after_head) = opt::loop_live(head, cond, body, out);
                    self.lp(
                        mask,
                        out,
                        &|g, active| {
                            g.block(head, Some(active), &after_head)?;
                            g.operand(cond)
                        },
                        &|g, active| g.block(body, Some(active), &before),
                        *loc,
                    )?;
                }
                Node::For {
                    var,
                    from,
                    to,
                    down,
                    body,
                    loc,
                } => {
                    let (_, body_out) = opt::for_live(*var, from, to, body, out);
                    let from = self.operand(from)?;
                    let to = self.operand(to)?;
                    self.write(*var, from, mask);
                    // The bound is evaluated once (Pascal), into a register of its own.
                    let lim = self.new_reg();
                    self.insts.push(Inst::Copy { d: lim, a: to });
                    let one = self.konst(1.0);
                    let (var, down) = (*var, *down);
                    self.lp(
                        mask,
                        out,
                        &|g, _| {
                            let c = g.new_reg();
                            let op = if down { BinOp::Ge } else { BinOp::Le };
                            g.insts.push(Inst::Bin {
                                op,
                                d: c,
                                a: var,
                                b: lim,
                            });
                            Ok(c)
                        },
                        &|g, active| {
                            g.block(body, Some(active), &body_out)?;
                            let t = g.new_reg();
                            let op = if down { BinOp::Sub } else { BinOp::Add };
                            g.insts.push(Inst::Bin {
                                op,
                                d: t,
                                a: var,
                                b: one,
                            });
                            g.write(var, t, Some(active));
                            Ok(())
                        },
                        *loc,
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// Whether an integer operation's exact result may lie outside what f32 lanes hold exactly
/// although its operands are inside (sums, products, conversions of reals); `div`, `mod`,
/// `min`, `max`, `abs`, negation and `clamp` stay inside.
fn int_may_leave_range(op: &Op) -> bool {
    matches!(
        op,
        Op::Bin(BinOp::Add | BinOp::Sub | BinOp::Mul, ..)
            | Op::Un(
                UnOp::Sqr | UnOp::Floor | UnOp::Ceil | UnOp::Trunc | UnOp::Round,
                _
            )
    )
}

/// Whether `op` can make a NaN or an infinity of finite operands (an overflow, a domain
/// error): every operation the interpreter checks whose result is not finite by
/// construction (`sin`, `atan`, `min`, `clamp`, `frac`… of finite operands are finite).
fn creates_non_finite(op: &Op) -> bool {
    match op {
        // A finite f32 plus or minus a constant of magnitude below 2¹⁰⁰ is finite: the exact
        // sum stays below MAX + 2¹⁰⁰ < 2¹²⁸ − 2¹⁰³, where rounding would reach infinity (a
        // NaN or infinite operand is carried, `propagates`). The holes' `dx := dx − 1`.
        Op::Bin(BinOp::Add | BinOp::Sub, a, b) if small_constant(a) || small_constant(b) => false,
        Op::Bin(b, ..) => matches!(
            b,
            BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Div | BinOp::Pow
        ),
        Op::Un(u, _) => matches!(
            u,
            UnOp::Sqr | UnOp::Sqrt | UnOp::Exp | UnOp::Ln | UnOp::Log10 | UnOp::Tan
        ),
        Op::Tern(t, ..) => !matches!(t, ir::TernOp::Select | ir::TernOp::Clamp),
        Op::Noise(..) => true,
        _ => false,
    }
}

/// An immediate of magnitude below 2¹⁰⁰ (every integer constant the lanes hold).
fn small_constant(o: &Operand) -> bool {
    match o {
        Operand::Imm(Imm::Real(v)) => v.abs() < 2f64.powi(100),
        Operand::Imm(Imm::Int(_)) => true,
        _ => false,
    }
}

/// Whether operand `k` of `op` carries a NaN or infinity into the result on the same lane
/// (IEEE arithmetic: sums, products, `sqrt`, a dividend, `mix`; simd.rs's `sin` and `cos`,
/// which give NaN), so that checking the result checks the operand too (tested:
/// `carrying_ops_carry_nan_and_infinity`).
fn propagates(op: &Op, k: usize) -> bool {
    match op {
        Op::Copy(_) => true,
        Op::Un(u, _) => matches!(
            u,
            UnOp::Neg | UnOp::Abs | UnOp::Sqr | UnOp::Sqrt | UnOp::Sin | UnOp::Cos
        ),
        Op::Bin(BinOp::Add | BinOp::Sub | BinOp::Mul, ..) => true,
        Op::Bin(BinOp::Div, ..) => k == 0,
        Op::Tern(ir::TernOp::Mix | ir::TernOp::MulAdd, ..) => true,
        _ => false,
    }
}

/// The real registers checked for NaN and infinity where they are made, so that every value
/// the interpreter would find not finite is caught (the interpreter checks each operation),
/// and the inputs checked on entry.
///
/// A value that may be non-finite (made by an operation that can create one, or by one that
/// carries one from an operand) is checked unless every read of it is by a carrying
/// operation of the same block (same mask), whose own check then covers it; a value never
/// read is checked too (the interpreter faults on it all the same). Variables are checked on
/// every write of such a value (so reading one needs no check, and a result needs none at the
/// end; `v := a − b` is checked once, on `v`). An input is checked on entry unless every read
/// of it is carried (in any block: the interpreter faults only where an operation reads it).
fn finite_checks(f: &Function) -> FiniteChecks {
    // A second walk knows which values the first one checks (where they are made, inputs on
    // entry): past its check such a value is finite, so what it alone feeds is finite too
    // and needs no check (photo 22's holes: `dx − 1` of a checked `dx`). Reads are the same
    // in both walks, so the second's checks are a subset of the first's and every value it
    // takes as finite is checked or, by induction in program order, made of finite values.
    let first = finite_walk(f, HashSet::new());
    let checked = first.made.union(&first.inputs).copied().collect();
    finite_walk(f, checked)
}

/// One walk of [`finite_checks`]; `checked` are values known finite once made.
fn finite_walk(f: &Function, checked: HashSet<u32>) -> FiniteChecks {
    #[derive(Default)]
    struct W {
        checked: HashSet<u32>,
        next_block: usize,
        def_block: HashMap<u32, usize>,
        /// Per register: whether every read so far is carried into a same-block temporary.
        absorbed: HashMap<u32, bool>,
        maybe: HashSet<u32>,
        inputs: HashSet<u32>,
        order: Vec<u32>,
    }
    fn use_of(w: &mut W, r: u32, absorbs: bool) {
        let e = w.absorbed.entry(r).or_insert(true);
        *e = *e && absorbs;
    }
    fn walk(f: &Function, b: &Block, w: &mut W) {
        let id = w.next_block;
        w.next_block += 1;
        for n in b {
            match n {
                Node::Inst(i) => {
                    let dst_temp = f.regs[i.dst as usize].kind == RegKind::Temp;
                    let mut carried = false;
                    for (k, o) in i.op.operands().into_iter().enumerate() {
                        if let Operand::Reg(r) = o {
                            // Carried into a temporary (checked or carried on in turn) or a
                            // variable (checked on every write that may carry one).
                            let p = propagates(&i.op, k);
                            carried |= p && w.maybe.contains(r) && !w.checked.contains(r);
                            let same = w.inputs.contains(r) || w.def_block.get(r) == Some(&id);
                            use_of(w, *r, p && same);
                        }
                    }
                    // A variable's writes are checked one by one (`var_write_checked`).
                    if dst_temp && f.ty(i.dst) == Ty::Real && (creates_non_finite(&i.op) || carried)
                    {
                        w.maybe.insert(i.dst);
                        w.def_block.insert(i.dst, id);
                        w.order.push(i.dst);
                    }
                }
                Node::If {
                    cond, then_, else_, ..
                } => {
                    if let Operand::Reg(r) = cond {
                        use_of(w, *r, false);
                    }
                    walk(f, then_, w);
                    walk(f, else_, w);
                }
                Node::Loop {
                    head, cond, body, ..
                } => {
                    walk(f, head, w);
                    if let Operand::Reg(r) = cond {
                        use_of(w, *r, false);
                    }
                    walk(f, body, w);
                }
                Node::For { from, to, body, .. } => {
                    for o in [from, to] {
                        if let Operand::Reg(r) = o {
                            use_of(w, *r, false);
                        }
                    }
                    walk(f, body, w);
                }
            }
        }
    }
    let mut w = W {
        checked,
        ..W::default()
    };
    for &r in &f.inputs {
        if f.ty(r) == Ty::Real {
            w.inputs.insert(r);
            w.maybe.insert(r);
        }
    }
    walk(f, &f.body, &mut w);
    let made = w
        .order
        .iter()
        .copied()
        .filter(|r| !w.absorbed.get(r).copied().unwrap_or(false))
        .collect();
    let inputs = w
        .inputs
        .iter()
        .copied()
        .filter(|r| w.absorbed.get(r) == Some(&false))
        .collect();
    FiniteChecks {
        made,
        inputs,
        maybe: w.maybe,
    }
}

/// What [`finite_checks`] found.
#[derive(Default)]
struct FiniteChecks {
    /// Temporaries checked where they are made.
    made: HashSet<u32>,
    /// Inputs checked on entry.
    inputs: HashSet<u32>,
    /// Temporaries and inputs that may hold a NaN or an infinity unchecked.
    maybe: HashSet<u32>,
}

impl FiniteChecks {
    /// Whether the write `i` of a variable is checked: when its value may be non-finite and
    /// was not checked already (a copy of a checked temporary or input is not checked again).
    fn var_write_checked(&self, i: &ir::Inst, real: bool) -> bool {
        let unchecked =
            |r: &u32| self.maybe.contains(r) && !self.made.contains(r) && !self.inputs.contains(r);
        real && (creates_non_finite(&i.op)
            || i.op
                .operands()
                .into_iter()
                .enumerate()
                .any(|(k, o)| propagates(&i.op, k) && matches!(o, Operand::Reg(r) if unchecked(r))))
    }
}

/// Whether `b` has a loop, and the most ticks any run through it can count.
fn tick_bound(b: &Block) -> (bool, u64) {
    let mut loops = false;
    let mut total = 0u64;
    for n in b {
        match n {
            Node::Inst(ir::Inst {
                op: Op::Tick(k), ..
            }) => total += u64::from(*k),
            Node::Inst(_) => {}
            Node::If { then_, else_, .. } => {
                let (l1, t1) = tick_bound(then_);
                let (l2, t2) = tick_bound(else_);
                loops |= l1 || l2;
                total += t1 + t2;
            }
            Node::Loop { .. } | Node::For { .. } => loops = true,
        }
    }
    (loops, total)
}

/// How many times each register is read (operands, conditions, bounds, outputs).
fn count_uses(f: &Function) -> HashMap<u32, usize> {
    fn walk(b: &Block, u: &mut HashMap<u32, usize>) {
        let op = |o: &Operand, u: &mut HashMap<u32, usize>| {
            if let Operand::Reg(r) = o {
                *u.entry(*r).or_insert(0) += 1;
            }
        };
        for n in b {
            match n {
                Node::Inst(i) => {
                    for o in i.op.operands() {
                        op(o, u);
                    }
                }
                Node::If {
                    cond, then_, else_, ..
                } => {
                    op(cond, u);
                    walk(then_, u);
                    walk(else_, u);
                }
                Node::Loop {
                    head, cond, body, ..
                } => {
                    op(cond, u);
                    walk(head, u);
                    walk(body, u);
                }
                Node::For {
                    var,
                    from,
                    to,
                    body,
                    ..
                } => {
                    // The loop reads its variable in the test and the increment.
                    *u.entry(*var).or_insert(0) += 2;
                    op(from, u);
                    op(to, u);
                    walk(body, u);
                }
            }
        }
    }
    let mut u = HashMap::new();
    walk(&f.body, &mut u);
    for r in &f.outputs {
        *u.entry(*r).or_insert(0) += 1;
    }
    u
}

/// Generates VM code for `f` (already specialised and optimised). Fails on what the VM cannot
/// run: a string left at run time, a noise period or octave count that is not a constant.
pub fn generate(f: &Function, loop_limit: u32) -> Result<Code, ShadeError> {
    generate_with(f, loop_limit, true)
}

/// [`generate`], with or without register allocation (`regalloc::compact`; the tests compare
/// the two).
pub(crate) fn generate_with(
    f: &Function,
    loop_limit: u32,
    compact: bool,
) -> Result<Code, ShadeError> {
    f.validate()?;
    // Code without loops whose calls cannot pass the budget needs no tick counted.
    let (loops, most) = tick_bound(&f.body);
    let ticks = loops || most > u64::from(loop_limit);
    let mut g = Gen {
        f,
        insts: Vec::new(),
        nregs: f.regs.len() as u32,
        consts: HashMap::new(),
        const_list: Vec::new(),
        iter_reg: None,
        true_reg: None,
        exit: HashSet::new(),
        uses: count_uses(f),
        label: 0,
        finite: finite_checks(f),
        ticks,
    };
    // Variables read before they are written start at 0 (SPEC §5); inputs are filled.
    let outputs: HashSet<u32> = f.outputs.iter().copied().collect();
    let inputs: HashSet<u32> = f.inputs.iter().copied().collect();
    // Outputs the body never writes that are inputs come back unchanged: the caller need not
    // store them, nor load inputs that only feed them.
    let mut written = HashSet::new();
    opt::written(&f.body, &mut written);
    let outputs_written: Vec<bool> = f
        .outputs
        .iter()
        .map(|r| written.contains(r) || !inputs.contains(r))
        .collect();
    let live_outs: HashSet<u32> = f
        .outputs
        .iter()
        .zip(&outputs_written)
        .filter(|(_, w)| **w)
        .map(|(r, _)| *r)
        .collect();
    let live_at_entry = opt::live_in(&f.body, &live_outs);
    let inputs_needed: Vec<bool> = f.inputs.iter().map(|r| live_at_entry.contains(r)).collect();
    // The inputs read are finite (the interpreter would fault on the first operation on a
    // NaN; see `finite_checks`), reported at the function.
    for (&r, &needed) in f.inputs.iter().zip(&inputs_needed) {
        if needed && g.finite.inputs.contains(&r) {
            g.insts.push(Inst::CheckFinite {
                src: r,
                mask: None,
                loc: f.loc,
            });
        }
    }
    let mut entry: Vec<u32> = opt::live_in(&f.body, &outputs)
        .into_iter()
        .filter(|r| !inputs.contains(r))
        .collect();
    entry.sort_unstable();
    for r in entry {
        if f.ty(r) == Ty::Str {
            return Err(ShadeError(format!(
                "string variable {} read at run time",
                f.regs[r as usize].name
            )));
        }
        let z = g.konst(0.0);
        g.insts.push(Inst::Copy { d: r, a: z });
    }
    g.label = g.insts.len();
    g.block(&f.body, None, &outputs)?;
    // A NaN or infinity cannot reach a result unchecked: every write of a variable is
    // checked, and so is a temporary result (never read) — see `finite_checks`.
    let mut is_const = vec![false; g.nregs as usize];
    for &(r, _) in &g.const_list {
        if let Some(c) = is_const.get_mut(r as usize) {
            *c = true;
        }
    }
    let code = CodeParts {
        is_const,
        name: f.name.clone(),
        insts: g.insts,
        nregs: g.nregs,
        consts: g.const_list,
        inputs: f.inputs.clone(),
        outputs: f.outputs.clone(),
        inputs_needed,
        outputs_written,
        iter_reg: g.iter_reg,
        locs: f.locs.clone(),
        loop_limit,
    };
    // Checked before and after register allocation (which relies on valid code).
    let checked = Code::new(code)?;
    if !compact {
        return Ok(checked);
    }
    let mut code = checked.into_parts();
    crate::regalloc::compact(&mut code);
    Code::new(code)
}
