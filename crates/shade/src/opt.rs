//! Specialisation: the optimising pass between lowering and code generation (OSL's
//! `RuntimeOptimizer` before its back ends). Owns the rewrites of a [`Function`]; knows nothing
//! about SIMD, batches or the scene language's source.
//!
//! 1. [`specialise`] replaces the figure name by a constant, so that `Nom = 'VASE'` folds and a
//!    `BUMP` that dispatches on the name becomes one straight function per figure.
//! 2. [`fold`] is one forward pass doing, together:
//!    constant folding (frozen globals are already immediates), copy propagation,
//!    common-subexpression elimination (a table keyed by operation and operands, commutative
//!    operands sorted), dead-branch removal (an `If` whose condition folded keeps one side),
//!    and full unrolling of `For` loops with constant bounds and a small trip count (so that the
//!    loop-invariant `sin(2πz)` of the report's table function is computed once: 12 sines → 8).
//!    Facts are dropped for every register a region may write; at the end of an `If` only the
//!    facts both sides agree on survive; inside a loop only the facts about registers the loop
//!    does not write.
//! 3. [`dce`] removes instructions whose results are never read (backward liveness; loops to a
//!    fixpoint), except those that could fault (the interpreter evaluates them anyway).
//!
//! Nothing that would fault is folded: a division by zero, a NaN or infinity, an integer
//! outside what the lanes hold exactly (|n| ≥ 2²⁴), `clamp` with lo > hi, a bad noise period
//! is left for the run time. An unrolled `For` leaves an [`Op::Tick`] of its trip count.
//!
//! [`optimise`] runs them in order until nothing changes (at most a few rounds).

use crate::ir::*;
use std::collections::{HashMap, HashSet};

/// Largest trip count of a `For` that [`fold`] unrolls.
pub const UNROLL_MAX_TRIPS: i64 = 64;
/// Largest number of instructions an unrolled `For` may produce.
pub const UNROLL_MAX_INSTS: usize = 4000;

/// Replaces [`Op::FigureName`] by the constant `name`.
pub fn specialise(f: &mut Function, name: &str) {
    fn walk(b: &mut Block, name: &str) {
        for n in b {
            match n {
                Node::Inst(i) => {
                    if i.op == Op::FigureName {
                        i.op = Op::Copy(Operand::str(name));
                    }
                }
                Node::If { then_, else_, .. } => {
                    walk(then_, name);
                    walk(else_, name);
                }
                Node::Loop { head, body, .. } => {
                    walk(head, name);
                    walk(body, name);
                }
                Node::For { body, .. } => walk(body, name),
            }
        }
    }
    walk(&mut f.body, name);
}

/// Specialise for `figure_name`, then fold and remove dead code to a fixpoint.
pub fn optimise(f: &mut Function, figure_name: &str) {
    specialise(f, figure_name);
    for _ in 0..4 {
        let before = f.body.clone();
        fold(f);
        dce(f);
        if f.body == before {
            break;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Forward pass.

#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum OpKey {
    R(Reg),
    I(ImmKey),
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum Key {
    Un(UnOp, OpKey),
    Bin(BinOp, OpKey, OpKey),
    Tern(TernOp, OpKey, OpKey, OpKey),
    Noise(NoiseFn, [OpKey; 5]),
}

impl Key {
    fn uses(&self, r: Reg) -> bool {
        self.uses_any(&|x| x == r)
    }

    /// Whether an operand is a register for which `hit` holds.
    fn uses_any(&self, hit: &dyn Fn(Reg) -> bool) -> bool {
        let u = |k: &OpKey| matches!(k, OpKey::R(r) if hit(*r));
        match self {
            Key::Un(_, a) => u(a),
            Key::Bin(_, a, b) => u(a) || u(b),
            Key::Tern(_, a, b, c) => u(a) || u(b) || u(c),
            Key::Noise(_, a) => a.iter().any(u),
        }
    }
}

fn opkey(o: &Operand) -> OpKey {
    match o {
        Operand::Reg(r) => OpKey::R(*r),
        Operand::Imm(i) => OpKey::I(i.key()),
    }
}

fn key_of(op: &Op) -> Option<Key> {
    Some(match op {
        Op::Un(u, a) => Key::Un(*u, opkey(a)),
        Op::Bin(b, x, y) => {
            let (mut kx, mut ky) = (opkey(x), opkey(y));
            let commutative = matches!(
                b,
                BinOp::Add
                    | BinOp::Mul
                    | BinOp::Min
                    | BinOp::Max
                    | BinOp::And
                    | BinOp::Or
                    | BinOp::Eq
                    | BinOp::Ne
            );
            // Any order that tells all keys apart makes a commutative pair's key one.
            if commutative && ky < kx {
                std::mem::swap(&mut kx, &mut ky);
            }
            Key::Bin(*b, kx, ky)
        }
        Op::Tern(t, a, b, c) => Key::Tern(*t, opkey(a), opkey(b), opkey(c)),
        Op::Noise(n, a) => Key::Noise(
            *n,
            [
                opkey(&a[0]),
                opkey(&a[1]),
                opkey(&a[2]),
                opkey(&a[3]),
                opkey(&a[4]),
            ],
        ),
        Op::Copy(_) | Op::FigureName | Op::Pick(..) | Op::Tick(_) => return None,
    })
}

/// What the forward pass knows at a point of the code. Every change to it is a [`Env::kill`]
/// of a register followed, perhaps, by a fact about that register (its constant, its copy, the
/// value it holds), so the facts that do not mention a register in [`Env::log`] are those it
/// started from: [`Env::meet`] looks up only the others.
#[derive(Clone, Default, Debug)]
struct Env {
    consts: HashMap<Reg, Imm>,
    /// dst → src: `dst` currently holds the same value as `src`.
    copies: HashMap<Reg, Reg>,
    cse: HashMap<Key, Reg>,
    /// The registers killed since this environment was forked (in any order, repeats kept).
    log: Vec<Reg>,
    /// Every register a fact of `copies` (as the source) or `cse` (in the key or as the
    /// value) has mentioned since the pass began, as bits: a superset, never cleared. A
    /// register not in it has no such fact to kill, so [`Env::kill`] skips the scans (most
    /// kills are of a temporary's first and only write).
    mentioned: Regs,
}

/// A set of registers as bits (registers are small dense indices).
#[derive(Clone, Default, Debug)]
struct Regs(Vec<u64>);

impl Regs {
    fn insert(&mut self, r: Reg) {
        let (w, b) = (r as usize / 64, r % 64);
        if w >= self.0.len() {
            self.0.resize(w + 1, 0);
        }
        self.0[w] |= 1 << b;
    }

    fn contains(&self, r: Reg) -> bool {
        self.0
            .get(r as usize / 64)
            .is_some_and(|w| w & (1 << (r % 64)) != 0)
    }
}

impl Env {
    /// A copy to fold a branch or a loop in, with an empty log.
    fn fork(&mut self) -> Env {
        let log = std::mem::take(&mut self.log);
        let e = self.clone();
        self.log = log;
        e
    }

    /// Takes `other`'s state, with its log appended to this one's (`other` was forked from
    /// this environment, or from one it took the state of).
    fn adopt(&mut self, mut other: Env) {
        let mut log = std::mem::take(&mut self.log);
        log.append(&mut other.log);
        *self = other;
        self.log = log;
    }

    fn kill(&mut self, r: Reg) {
        self.log.push(r);
        self.consts.remove(&r);
        if !self.mentioned.contains(r) {
            // No fact names `r` but, perhaps, its own copy entry.
            self.copies.remove(&r);
            return;
        }
        self.copies.retain(|d, s| *d != r && *s != r);
        self.cse.retain(|k, v| *v != r && !k.uses(r));
    }

    /// Records `dst` ← copy of `src`.
    fn copy(&mut self, dst: Reg, src: Reg) {
        self.mentioned.insert(src);
        self.copies.insert(dst, src);
    }

    /// Records that `dst` holds the value `key` names.
    fn computed(&mut self, key: Key, dst: Reg) {
        self.mentioned.insert(dst);
        let mut mention = |k: &OpKey| {
            if let OpKey::R(r) = k {
                self.mentioned.insert(*r);
            }
        };
        match &key {
            Key::Un(_, a) => mention(a),
            Key::Bin(_, a, b) => {
                mention(a);
                mention(b);
            }
            Key::Tern(_, a, b, c) => {
                mention(a);
                mention(b);
                mention(c);
            }
            Key::Noise(_, a) => a.iter().for_each(mention),
        }
        self.cse.insert(key, dst);
    }

    fn subst(&self, o: &mut Operand) {
        if let Operand::Reg(r) = o {
            if let Some(c) = self.consts.get(r) {
                *o = Operand::Imm(c.clone());
            } else if let Some(s) = self.copies.get(r) {
                *o = Operand::Reg(*s);
            }
        }
    }

    /// The facts both environments hold, when both were forked from one environment: a
    /// fact that mentions no register either of them killed since is in both (the type's
    /// doc), so only the others are looked up in `b`. The result's log is both logs.
    fn meet(mut a: Env, mut b: Env) -> Env {
        #[cfg(test)]
        let naive = Env::meet_everything(&a, &b);
        let mut touched = Regs::default();
        a.log.iter().chain(&b.log).for_each(|&r| touched.insert(r));
        let t = |r: Reg| touched.contains(r);
        a.consts
            .retain(|k, v| !t(*k) || b.consts.get(k).is_some_and(|w| w.key() == v.key()));
        a.copies
            .retain(|k, v| !(t(*k) || t(*v)) || b.copies.get(k) == Some(v));
        a.cse
            .retain(|k, v| !(t(*v) || k.uses_any(&t)) || b.cse.get(k) == Some(v));
        a.log.append(&mut b.log);
        #[cfg(test)]
        {
            // Every test that folds a branch checks the lookup above against the whole
            // intersection.
            let key = |e: &Env| {
                let mut c: Vec<_> = e.consts.iter().map(|(k, v)| (*k, v.key())).collect();
                let mut p: Vec<_> = e.copies.iter().map(|(k, v)| (*k, *v)).collect();
                let mut x: Vec<_> = e.cse.iter().map(|(k, v)| (format!("{k:?}"), *v)).collect();
                c.sort_by_key(|e| e.0);
                p.sort();
                x.sort();
                (format!("{c:?}"), p, x)
            };
            assert_eq!(key(&a), key(&naive), "meet");
        }
        a
    }

    /// The facts both hold, looked up one by one (the reference of [`Env::meet`]).
    #[cfg(test)]
    fn meet_everything(a: &Env, b: &Env) -> Env {
        Env {
            consts: a
                .consts
                .iter()
                .filter(|(k, v)| b.consts.get(k).is_some_and(|w| w.key() == v.key()))
                .map(|(k, v)| (*k, v.clone()))
                .collect(),
            copies: a
                .copies
                .iter()
                .filter(|(k, v)| b.copies.get(k) == Some(v))
                .map(|(k, v)| (*k, *v))
                .collect(),
            cse: a
                .cse
                .iter()
                .filter(|(k, v)| b.cse.get(k) == Some(v))
                .map(|(k, v)| (k.clone(), *v))
                .collect(),
            ..Env::default()
        }
    }
}

/// Registers written anywhere in `b`.
pub fn written(b: &Block, out: &mut HashSet<Reg>) {
    for n in b {
        match n {
            Node::Inst(i) => {
                out.insert(i.dst);
            }
            Node::If { then_, else_, .. } => {
                written(then_, out);
                written(else_, out);
            }
            Node::Loop { head, body, .. } => {
                written(head, out);
                written(body, out);
            }
            Node::For { var, body, .. } => {
                out.insert(*var);
                written(body, out);
            }
        }
    }
}

fn is_nonzero_imm(o: &Operand) -> bool {
    o.imm()
        .is_some_and(|i| !matches!(i, Imm::Str(_)) && i.as_f64() != 0.0)
}

/// Integers folded (and held by compiled code) only below this magnitude: f32 lanes hold
/// them exactly, and f64 folding of their sums and products is exact.
const INT_EXACT: u64 = 1 << 24;

/// Whether folding `op` over the immediates `vals` gives what the interpreter computes
/// without a fault: integer operands in the exact range, `clamp` with lo ≤ hi, valid noise
/// periods and octave counts. Otherwise the operation is left for the run time, which
/// raises the interpreter's fault (or hands the point to the interpreter, lib.rs).
fn folds_cleanly(op: &Op, vals: &[Imm], dst_ty: Ty) -> bool {
    let ints_exact = vals
        .iter()
        .all(|v| !matches!(v, Imm::Int(n) if n.unsigned_abs() >= INT_EXACT));
    let _ = dst_ty;
    match op {
        Op::Tern(TernOp::Clamp, ..) => {
            ints_exact && vals.len() == 3 && vals[1].as_f64() <= vals[2].as_f64()
        }
        Op::Noise(n, _) => {
            let period_ok = |v: Option<&Imm>| {
                v.is_none_or(|v| {
                    let p = v.as_f64();
                    p == 0.0 || (p >= 1.0 && p <= f64::from(1u32 << 20) && p.fract() == 0.0)
                })
            };
            match n {
                NoiseFn::Hasard => true,
                NoiseFn::Noise => period_ok(vals.get(3)),
                NoiseFn::Fbm | NoiseFn::Turbulence => {
                    let o = vals.get(3).map_or(0.0, Imm::as_f64);
                    (0.0..=32.0).contains(&o) && period_ok(vals.get(4))
                }
            }
        }
        _ => ints_exact,
    }
}

/// Algebraic identities that need no constant on both sides.
fn simplify(op: &Op) -> Option<Op> {
    let is = |o: &Operand, v: f64| {
        o.imm()
            .is_some_and(|i| matches!(i, Imm::Real(_) | Imm::Int(_)) && i.as_f64() == v)
    };
    match op {
        Op::Bin(BinOp::Add, a, b) if is(b, 0.0) => Some(Op::Copy(a.clone())),
        Op::Bin(BinOp::Add, a, b) if is(a, 0.0) => Some(Op::Copy(b.clone())),
        Op::Bin(BinOp::Sub, a, b) if is(b, 0.0) => Some(Op::Copy(a.clone())),
        Op::Bin(BinOp::Mul, a, b) if is(b, 1.0) => Some(Op::Copy(a.clone())),
        Op::Bin(BinOp::Mul, a, b) if is(a, 1.0) => Some(Op::Copy(b.clone())),
        Op::Bin(BinOp::Div, a, b) if is(b, 1.0) => Some(Op::Copy(a.clone())),
        Op::Bin(BinOp::And, a, Operand::Imm(Imm::Bool(true)))
        | Op::Bin(BinOp::And, Operand::Imm(Imm::Bool(true)), a)
        | Op::Bin(BinOp::Or, a, Operand::Imm(Imm::Bool(false)))
        | Op::Bin(BinOp::Or, Operand::Imm(Imm::Bool(false)), a) => Some(Op::Copy(a.clone())),
        Op::Bin(BinOp::And, _, Operand::Imm(Imm::Bool(false)))
        | Op::Bin(BinOp::And, Operand::Imm(Imm::Bool(false)), _) => {
            Some(Op::Copy(Operand::bool(false)))
        }
        Op::Bin(BinOp::Or, _, Operand::Imm(Imm::Bool(true)))
        | Op::Bin(BinOp::Or, Operand::Imm(Imm::Bool(true)), _) => {
            Some(Op::Copy(Operand::bool(true)))
        }
        Op::Pick(e, Operand::Imm(i), lo) => {
            let k = i.as_f64() as i64 - lo;
            if k >= 0 && (k as usize) < e.len() {
                Some(Op::Copy(e[k as usize].clone()))
            } else {
                None
            }
        }
        Op::Tern(TernOp::Select, Operand::Imm(Imm::Bool(c)), a, b) => {
            Some(Op::Copy(if *c { a.clone() } else { b.clone() }))
        }
        _ => None,
    }
}

/// Folds one instruction in place and records what it establishes.
fn fold_inst(f: &mut Function, i: &mut Inst, env: &mut Env) {
    for o in i.op.operands_mut() {
        env.subst(o);
    }
    let dst_ty = f.ty(i.dst);
    let all_imm = i.op != Op::FigureName && i.op.operands().iter().all(|o| o.imm().is_some());
    if all_imm {
        let divides_by_zero = matches!(&i.op, Op::Bin(BinOp::Div | BinOp::IDiv | BinOp::Mod, _, b) if !is_nonzero_imm(b));
        let vals: Vec<Imm> =
            i.op.operands()
                .iter()
                .filter_map(|o| o.imm().cloned())
                .collect();
        if !divides_by_zero
            && folds_cleanly(&i.op, &vals, dst_ty)
            && let Some(v) = fold_op(&i.op, &vals, dst_ty)
        {
            // A NaN or infinity is left to the run time, which reports it where it arises.
            let finite = !matches!(v, Imm::Real(r) if !r.is_finite());
            // So is an integer the lanes cannot hold exactly (f64 folding is exact below 2²⁴).
            let exact = !matches!(v, Imm::Int(n) if n.unsigned_abs() >= INT_EXACT);
            if finite && exact && !matches!(i.op, Op::Tick(_)) {
                i.op = Op::Copy(Operand::Imm(v));
            }
        }
    } else if let Some(s) = simplify(&i.op) {
        i.op = s;
        for o in i.op.operands_mut() {
            env.subst(o);
        }
    }
    match &i.op {
        Op::Copy(Operand::Imm(v)) => {
            let v = v.clone();
            env.kill(i.dst);
            env.consts.insert(i.dst, v);
        }
        Op::Copy(Operand::Reg(s)) => {
            let s = *s;
            if s != i.dst && env.copies.get(&i.dst) != Some(&s) {
                env.kill(i.dst);
                // Copy of a differently typed register (integer → real) is still the same lanes.
                env.copy(i.dst, s);
            }
        }
        op => {
            let key = key_of(op);
            if let Some(k) = &key
                && let Some(&h) = env.cse.get(k)
            {
                if h == i.dst {
                    // `dst` already holds this value (an unrolled loop recomputing a
                    // loop-invariant temporary): the instruction is a no-op.
                    i.op = Op::Copy(Operand::Reg(h));
                    return;
                }
                if f.ty(h) == dst_ty {
                    i.op = Op::Copy(Operand::Reg(h));
                    env.kill(i.dst);
                    env.copy(i.dst, h);
                    return;
                }
            }
            env.kill(i.dst);
            if let Some(k) = key
                && !k.uses(i.dst)
            {
                env.computed(k, i.dst);
            }
        }
    }
}

fn fold_block(f: &mut Function, b: Block, env: &mut Env, out: &mut Block) {
    for node in b {
        match node {
            Node::Inst(mut i) => {
                fold_inst(f, &mut i, env);
                out.push(Node::Inst(i));
            }
            Node::If {
                mut cond,
                then_,
                else_,
                loc,
            } => {
                env.subst(&mut cond);
                match cond {
                    // Dead-branch removal: keep the side the condition selects.
                    Operand::Imm(Imm::Bool(c)) => {
                        fold_block(f, if c { then_ } else { else_ }, env, out);
                    }
                    cond => {
                        let mut et = env.fork();
                        let mut t = Vec::new();
                        fold_block(f, then_, &mut et, &mut t);
                        let mut ee = env.fork();
                        let mut e = Vec::new();
                        fold_block(f, else_, &mut ee, &mut e);
                        env.adopt(Env::meet(et, ee));
                        if !(t.is_empty() && e.is_empty()) {
                            out.push(Node::If {
                                cond,
                                then_: t,
                                else_: e,
                                loc,
                            });
                        }
                    }
                }
            }
            Node::Loop {
                head,
                cond,
                body,
                loc,
            } => {
                let mut w = HashSet::new();
                written(&head, &mut w);
                written(&body, &mut w);
                for r in &w {
                    env.kill(*r);
                }
                let mut eh = env.fork();
                let mut h = Vec::new();
                fold_block(f, head, &mut eh, &mut h);
                let mut cond = cond;
                eh.subst(&mut cond);
                if cond == Operand::bool(false) {
                    // The head runs once and the loop exits.
                    out.extend(h);
                    env.adopt(eh);
                    continue;
                }
                let mut bd = Vec::new();
                fold_block(f, body, &mut eh, &mut bd);
                out.push(Node::Loop {
                    head: h,
                    cond,
                    body: bd,
                    loc,
                });
            }
            Node::For {
                var,
                mut from,
                mut to,
                down,
                body,
                loc,
            } => {
                env.subst(&mut from);
                env.subst(&mut to);
                if let (Some(a), Some(z)) = (from.imm().cloned(), to.imm().cloned()) {
                    let (a, z) = (a.as_f64() as i64, z.as_f64() as i64);
                    let trips = if down { a - z + 1 } else { z - a + 1 }.max(0);
                    let size = block_size(&body);
                    if trips <= UNROLL_MAX_TRIPS
                        && (trips as usize) * (size + 1) <= UNROLL_MAX_INSTS
                    {
                        // The iterations still count against the call's budget, as in the
                        // interpreter (all at once, before the first: a fault comes no later).
                        if trips > 0 {
                            f.regs.push(RegInfo {
                                ty: Ty::Int,
                                kind: RegKind::Var,
                                name: "ticks".into(),
                            });
                            out.push(Node::Inst(Inst {
                                dst: (f.regs.len() - 1) as Reg,
                                op: Op::Tick(trips as u32),
                                loc,
                            }));
                        }
                        // Full unrolling: the counter becomes a constant in each copy.
                        for k in 0..trips {
                            let iv = if down { a - k } else { a + k };
                            let mut set = Inst {
                                dst: var,
                                op: Op::Copy(Operand::int(iv)),
                                loc,
                            };
                            fold_inst(f, &mut set, env);
                            out.push(Node::Inst(set));
                            // Each copy gets its own temporaries, so they stay single-assignment
                            // (the code generator's peephole and masks rely on it).
                            let copy = rename_temps(f, body.clone());
                            fold_block(f, copy, env, out);
                        }
                        continue;
                    }
                }
                let mut w = HashSet::new();
                written(&body, &mut w);
                w.insert(var);
                for r in &w {
                    env.kill(*r);
                }
                let mut eb = env.fork();
                let mut bd = Vec::new();
                fold_block(f, body, &mut eb, &mut bd);
                out.push(Node::For {
                    var,
                    from,
                    to,
                    down,
                    body: bd,
                    loc,
                });
            }
        }
    }
}

fn block_size(b: &Block) -> usize {
    b.iter()
        .map(|n| match n {
            Node::Inst(_) => 1,
            Node::If { then_, else_, .. } => block_size(then_) + block_size(else_),
            Node::Loop { head, body, .. } => block_size(head) + block_size(body),
            Node::For { body, .. } => block_size(body),
        })
        .sum()
}

/// `b` with every temporary it defines replaced by a fresh one (added to `f.regs`).
fn rename_temps(f: &mut Function, mut b: Block) -> Block {
    fn defs(b: &Block, f: &Function, out: &mut Vec<Reg>) {
        for n in b {
            match n {
                Node::Inst(i) => {
                    if f.regs
                        .get(i.dst as usize)
                        .is_some_and(|r| r.kind == RegKind::Temp)
                        && !out.contains(&i.dst)
                    {
                        out.push(i.dst);
                    }
                }
                Node::If { then_, else_, .. } => {
                    defs(then_, f, out);
                    defs(else_, f, out);
                }
                Node::Loop { head, body, .. } => {
                    defs(head, f, out);
                    defs(body, f, out);
                }
                Node::For { body, .. } => defs(body, f, out),
            }
        }
    }
    fn apply(b: &mut Block, m: &HashMap<Reg, Reg>) {
        let o = |x: &mut Operand| {
            if let Operand::Reg(r) = x
                && let Some(n) = m.get(r)
            {
                *r = *n;
            }
        };
        for n in b {
            match n {
                Node::Inst(i) => {
                    if let Some(d) = m.get(&i.dst) {
                        i.dst = *d;
                    }
                    for x in i.op.operands_mut() {
                        o(x);
                    }
                }
                Node::If {
                    cond, then_, else_, ..
                } => {
                    o(cond);
                    apply(then_, m);
                    apply(else_, m);
                }
                Node::Loop {
                    head, cond, body, ..
                } => {
                    o(cond);
                    apply(head, m);
                    apply(body, m);
                }
                Node::For { from, to, body, .. } => {
                    o(from);
                    o(to);
                    apply(body, m);
                }
            }
        }
    }
    let mut d = Vec::new();
    defs(&b, f, &mut d);
    let mut m = HashMap::new();
    for r in d {
        let info = f.regs[r as usize].clone();
        f.regs.push(info);
        m.insert(r, (f.regs.len() - 1) as Reg);
    }
    apply(&mut b, &m);
    b
}

/// Constant folding, copy propagation, CSE, dead-branch removal and unrolling (one pass).
pub fn fold(f: &mut Function) {
    let body = std::mem::take(&mut f.body);
    let mut out = Vec::new();
    let mut env = Env::default();
    fold_block(f, body, &mut env, &mut out);
    f.body = out;
}

// ---------------------------------------------------------------------------------------------
// Liveness and dead-code elimination.

fn op_regs(op: &Op, out: &mut HashSet<Reg>) {
    for o in op.operands() {
        if let Operand::Reg(r) = o {
            out.insert(*r);
        }
    }
}

fn operand_reg(o: &Operand, out: &mut HashSet<Reg>) {
    if let Operand::Reg(r) = o {
        out.insert(*r);
    }
}

/// Registers live before `b`, given those live after it.
pub fn live_in(b: &[Node], live_out: &HashSet<Reg>) -> HashSet<Reg> {
    let mut live = live_out.clone();
    for node in b.iter().rev() {
        match node {
            Node::Inst(i) => {
                live.remove(&i.dst);
                op_regs(&i.op, &mut live);
            }
            Node::If {
                cond, then_, else_, ..
            } => {
                let mut l = live_in(then_, &live);
                l.extend(live_in(else_, &live));
                operand_reg(cond, &mut l);
                live = l;
            }
            Node::Loop {
                head, cond, body, ..
            } => {
                live = loop_live(head, cond, body, &live).0;
            }
            Node::For {
                var,
                from,
                to,
                body,
                ..
            } => {
                live = for_live(*var, from, to, body, &live).0;
            }
        }
    }
    live
}

/// (live before the loop = before the head, live after the head (into the test)).
pub(crate) fn loop_live(
    head: &Block,
    cond: &Operand,
    body: &Block,
    out: &HashSet<Reg>,
) -> (HashSet<Reg>, HashSet<Reg>) {
    let mut lh = out.clone();
    loop {
        let mut after_head = out.clone();
        after_head.extend(live_in(body, &lh));
        operand_reg(cond, &mut after_head);
        let mut next = live_in(head, &after_head);
        next.extend(lh.iter().copied());
        if next == lh {
            return (lh, after_head);
        }
        lh = next;
    }
}

/// (live before the `For`, live after the body).
pub(crate) fn for_live(
    var: Reg,
    from: &Operand,
    to: &Operand,
    body: &Block,
    out: &HashSet<Reg>,
) -> (HashSet<Reg>, HashSet<Reg>) {
    // The code generator reads `var` in the test and increments it after the body.
    let mut lb = out.clone();
    lb.insert(var);
    loop {
        let mut next = live_in(body, &lb);
        next.extend(lb.iter().copied());
        next.insert(var);
        if next == lb {
            break;
        }
        lb = next;
    }
    let mut before = lb.clone();
    before.remove(&var);
    before.extend(out.iter().copied());
    if out.contains(&var) {
        before.insert(var);
    }
    operand_reg(from, &mut before);
    operand_reg(to, &mut before);
    (before, lb)
}

/// Whether an instruction may be deleted when its result is dead: only when it cannot fault
/// in the interpreter (which evaluates it whether or not the value is used). Arithmetic can
/// overflow (real: to an infinity; integer: past i64), the built-ins have domain errors and
/// non-finite results, a table lookup can be out of bounds, a tick can pass the budget; what
/// is left — copies, comparisons, boolean operators, selects, and operations whose result is
/// finite whenever their operands are — goes when unused.
pub(crate) fn removable(i: &Inst) -> bool {
    !may_fault(&i.op)
}

/// Whether `op` can raise a fault in the interpreter (see [`removable`]).
pub(crate) fn may_fault(op: &Op) -> bool {
    match op {
        Op::Copy(_) | Op::FigureName => false,
        Op::Un(u, _) => !matches!(
            u,
            UnOp::Not | UnOp::Neg | UnOp::Abs | UnOp::Sin | UnOp::Cos | UnOp::Atan | UnOp::Frac
        ),
        Op::Bin(b, ..) => !matches!(
            b,
            BinOp::And
                | BinOp::Or
                | BinOp::Lt
                | BinOp::Le
                | BinOp::Gt
                | BinOp::Ge
                | BinOp::Eq
                | BinOp::Ne
                | BinOp::Min
                | BinOp::Max
                | BinOp::Atan2
        ),
        Op::Tern(TernOp::Select, ..) => false,
        Op::Tern(..) | Op::Noise(..) | Op::Pick(..) | Op::Tick(_) => true,
    }
}

fn dce_block(b: &mut Block, live: &mut HashSet<Reg>) {
    let mut out: Vec<Node> = Vec::with_capacity(b.len());
    for node in std::mem::take(b).into_iter().rev() {
        match node {
            Node::Inst(i) => {
                let nop = i.op == Op::Copy(Operand::Reg(i.dst));
                if nop || (!live.contains(&i.dst) && removable(&i)) {
                    continue;
                }
                live.remove(&i.dst);
                op_regs(&i.op, live);
                out.push(Node::Inst(i));
            }
            Node::If {
                cond,
                mut then_,
                mut else_,
                loc,
            } => {
                let mut lt = live.clone();
                dce_block(&mut then_, &mut lt);
                let mut le = live.clone();
                dce_block(&mut else_, &mut le);
                if then_.is_empty() && else_.is_empty() {
                    continue;
                }
                lt.extend(le);
                operand_reg(&cond, &mut lt);
                *live = lt;
                out.push(Node::If {
                    cond,
                    then_,
                    else_,
                    loc,
                });
            }
            Node::Loop {
                mut head,
                cond,
                mut body,
                loc,
            } => {
                let (before, mut after_head) = loop_live(&head, &cond, &body, live);
                let mut lb = before.clone();
                dce_block(&mut body, &mut lb);
                dce_block(&mut head, &mut after_head);
                *live = before;
                out.push(Node::Loop {
                    head,
                    cond,
                    body,
                    loc,
                });
            }
            Node::For {
                var,
                from,
                to,
                down,
                mut body,
                loc,
            } => {
                let (before, mut lb) = for_live(var, &from, &to, &body, live);
                dce_block(&mut body, &mut lb);
                *live = before;
                out.push(Node::For {
                    var,
                    from,
                    to,
                    down,
                    body,
                    loc,
                });
            }
        }
    }
    out.reverse();
    *b = out;
}

/// Removes dead instructions (outputs are live at the end).
pub fn dce(f: &mut Function) {
    let mut live: HashSet<Reg> = f.outputs.iter().copied().collect();
    dce_block(&mut f.body, &mut live);
}

#[cfg(test)]
mod tests;
