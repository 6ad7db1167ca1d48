//! The batched virtual machine: executes generated [`Code`] over a batch of up to [`BATCH`]
//! points held structure-of-arrays in a register file of `wide::f32x8`. Owns the op loops, the
//! run-time fault checks and the AVX2 dispatch; knows nothing about the scene language or how
//! the code was produced (codegen.rs).
//!
//! # Design
//! The register file is `nregs × CHUNKS` vectors: register `r` is `CHUNKS = BATCH/8`
//! consecutive `f32x8`. Executing an instruction is one `match` on its op code and then a tight
//! loop over the batch's chunks with the op's lane function inlined: no per-lane dispatch and
//! no function pointers (the project's measurements: a `fn` pointer per op loses 30–40 %; a `match`
//! per op per batch measured equal to hand-written SIMD). Register indices are checked once,
//! when the code is built ([`Code::new`], the only way to make a `Code`), so the loops index
//! without bounds checks and no safe caller can make them read out of bounds.
//!
//! # AVX2
//! `wide` chooses its implementation of `f32x8` at compile time: with the default x86-64 target
//! it is two SSE halves, with `-C target-cpu=x86-64-v3` (or `-C target-feature=+avx2,+fma`) one
//! AVX register. The whole batch loop is compiled twice: once for the baseline target and once
//! inside `#[target_feature(enable = "avx2")]` for machines with AVX2 (picked at run time by
//! `is_x86_feature_detected!("avx2")`, cached, through [`Isa::detect`]). In that second copy
//! the common instructions — arithmetic, comparisons, masks, `Select`, the multiply-add,
//! `exp`, `sin`, `cos`, Hasard (with AVX2 gathers), `SkipIfNone` and `CheckFinite` — run on
//! 256-bit registers (vm256.rs, simd256.rs: one instruction where `wide`'s baseline code has
//! two; callgrind: photo 22's frame 2.25 → 1.35 G instructions, benches/llvmpipe.md "Session
//! 7, texture functions"; photo 20's bump, "Session 8, texture functions"); the rest is
//! `wide`'s code with SSE4.1's rounding (`floor`, `ceil` in one instruction instead of a call
//! per lane). (Session 3 measured `wide`'s
//! SSE code re-encoded as VEX slower on the sine-heavy table wood, 20.5 against 18.6 ns per
//! point, on a loaded machine; with the 256-bit instructions the copy is compiled for AVX2.)
//! Both copies perform the same IEEE operations in the same order (no fused multiply-add), so
//! they give the same bits (tested). Full-width 256-bit `wide` code everywhere needs the build
//! flag above, the documented way to build soltex for a known machine
//! (`RUSTFLAGS="-C target-cpu=native" cargo build --release`); the default build stays
//! portable to every x86-64.

use crate::ShadeError;
use crate::ir::{BinOp, Loc, TernOp, UnOp};
use crate::simd;
use soltex_syntax::Span;
use wide::f32x8;

/// Points per batch: 64 lanes, 8 chunks of 8. Measured (benches/texfn.rs, min-of-400
/// ratios to hand-written SIMD) with 32 / 64 / 128 / 256: the table wood gave 1.20 / 1.12 /
/// 1.19 / 1.22, the orange 1.04 / 1.02 / 1.06 / 1.02 — 64 keeps a program's registers and
/// the span's columns in L1 while still amortising the per-op dispatch.
pub const BATCH: usize = 64;
/// `f32x8` chunks per register.
pub const CHUNKS: usize = BATCH / 8;

pub type R = u32;

/// One instruction of generated code.
#[derive(Clone, Debug, PartialEq)]
pub enum Inst {
    Copy {
        d: R,
        a: R,
    },
    Un {
        op: UnOp,
        d: R,
        a: R,
    },
    Bin {
        op: BinOp,
        d: R,
        a: R,
        b: R,
    },
    Tern {
        op: TernOp,
        d: R,
        a: R,
        b: R,
        c: R,
    },
    Hasard {
        d: R,
        x: R,
        y: R,
        z: R,
        rep: R,
    },
    Noise {
        d: R,
        x: R,
        y: R,
        z: R,
        period: u32,
    },
    Fbm {
        d: R,
        x: R,
        y: R,
        z: R,
        octaves: u32,
        period: u32,
    },
    Turbulence {
        d: R,
        x: R,
        y: R,
        z: R,
        octaves: u32,
        period: u32,
    },
    /// `d := table[idx − lo]` per lane (a frozen global array read at a run-time index);
    /// an index outside the table faults.
    Table {
        d: R,
        idx: R,
        lo: i64,
        table: std::sync::Arc<[f32]>,
        loc: Loc,
    },
    /// Jump to `to` when no lane of `mask` is set.
    SkipIfNone {
        mask: R,
        to: u32,
    },
    Jump {
        to: u32,
    },
    /// Leaves the loop (jump to `exit`) when no lane of `active` is set; otherwise counts one
    /// iteration on every active lane (in [`Code::iter_reg`], zeroed at the start of each
    /// batch) and faults when a lane passes the per-call limit. As in the interpreter, the
    /// budget is per call (per point), shared by all the loops of the call.
    LoopTest {
        active: R,
        exit: u32,
        loc: Loc,
    },
    /// Faults if `src` is 0 on a lane where `mask` (or every lane, `None`) is set.
    CheckNonZero {
        src: R,
        mask: Option<R>,
        loc: Loc,
    },
    /// Faults if `src` is NaN or infinite on a lane where `mask` is set.
    CheckFinite {
        src: R,
        mask: Option<R>,
        loc: Loc,
    },
    /// Faults if `src` is not an integer f32 holds exactly (|n| < 2²⁴ = [`INT_EXACT`], so NaN
    /// and infinities fault too) on a lane where `mask` is set: an integer result the lanes
    /// cannot represent (the interpreter's i64 decides what it is; see lib.rs).
    CheckIntRange {
        src: R,
        mask: Option<R>,
        loc: Loc,
    },
    /// Faults unless `a <= b` (`clamp`'s lo and hi; NaN faults) on a lane where `mask` is set.
    CheckLe {
        a: R,
        b: R,
        mask: Option<R>,
        loc: Loc,
    },
    /// Counts `n` calls (or the iterations of an unrolled loop) on every lane of `mask` in
    /// [`Code::iter_reg`], the per-call budget the loops share, and faults when a lane passes
    /// the limit.
    Tick {
        n: u32,
        mask: Option<R>,
        loc: Loc,
    },
}

/// Integers of compiled code are f32 lanes, exact while |n| < 2²⁴.
pub const INT_EXACT: f32 = 16_777_216.0;

/// `Some(f(d))` for the instructions that write a register `d`, else `None` (one list of
/// them for [`Inst::dest`] and [`Inst::dest_mut`]).
macro_rules! with_dest {
    ($i:expr, |$d:ident| $e:expr) => {
        match $i {
            Inst::Copy { $d, .. }
            | Inst::Un { $d, .. }
            | Inst::Bin { $d, .. }
            | Inst::Tern { $d, .. }
            | Inst::Hasard { $d, .. }
            | Inst::Noise { $d, .. }
            | Inst::Fbm { $d, .. }
            | Inst::Turbulence { $d, .. }
            | Inst::Table { $d, .. } => Some($e),
            Inst::SkipIfNone { .. }
            | Inst::Jump { .. }
            | Inst::LoopTest { .. }
            | Inst::CheckNonZero { .. }
            | Inst::CheckFinite { .. }
            | Inst::CheckIntRange { .. }
            | Inst::CheckLe { .. }
            | Inst::Tick { .. } => None,
        }
    };
}

impl Inst {
    /// The register the instruction writes, if it writes one.
    pub fn dest(&self) -> Option<R> {
        with_dest!(*self, |d| d)
    }

    /// The same, to rewrite it.
    pub fn dest_mut(&mut self) -> Option<&mut R> {
        with_dest!(self, |d| d)
    }

    /// Calls `f` on every register the instruction mentions (read or written).
    pub fn for_each_reg(&mut self, mut f: impl FnMut(&mut R)) {
        match self {
            Inst::Copy { d, a } | Inst::Un { d, a, .. } => {
                f(d);
                f(a);
            }
            Inst::Bin { d, a, b, .. } => {
                f(d);
                f(a);
                f(b);
            }
            Inst::Tern { d, a, b, c, .. } => {
                f(d);
                f(a);
                f(b);
                f(c);
            }
            Inst::Hasard { d, x, y, z, rep } => {
                f(d);
                f(x);
                f(y);
                f(z);
                f(rep);
            }
            Inst::Noise { d, x, y, z, .. }
            | Inst::Fbm { d, x, y, z, .. }
            | Inst::Turbulence { d, x, y, z, .. } => {
                f(d);
                f(x);
                f(y);
                f(z);
            }
            Inst::Table { d, idx, .. } => {
                f(d);
                f(idx);
            }
            Inst::SkipIfNone { mask, .. } => f(mask),
            Inst::Jump { .. } => {}
            Inst::LoopTest { active, .. } => f(active),
            Inst::CheckNonZero { src, mask, .. }
            | Inst::CheckFinite { src, mask, .. }
            | Inst::CheckIntRange { src, mask, .. } => {
                f(src);
                if let Some(m) = mask {
                    f(m);
                }
            }
            Inst::CheckLe { a, b, mask, .. } => {
                f(a);
                f(b);
                if let Some(m) = mask {
                    f(m);
                }
            }
            Inst::Tick { mask, .. } => {
                if let Some(m) = mask {
                    f(m);
                }
            }
        }
    }

    /// The instruction index a jump goes to (`SkipIfNone`, `Jump`, a loop's exit), to read
    /// or patch.
    pub fn target_mut(&mut self) -> Option<&mut u32> {
        match self {
            Inst::SkipIfNone { to, .. } | Inst::Jump { to } => Some(to),
            Inst::LoopTest { exit, .. } => Some(exit),
            _ => None,
        }
    }
}

/// The parts of generated code for one specialised texture function, as plain data: what
/// code generation and register allocation build and rewrite. Nothing runs it until
/// [`Code::new`] has checked it.
#[derive(Clone, Debug)]
pub struct CodeParts {
    pub name: String,
    pub insts: Vec<Inst>,
    pub nregs: u32,
    /// Registers preloaded with a constant (bit pattern) at the start of a call.
    pub consts: Vec<(R, f32)>,
    pub inputs: Vec<R>,
    pub outputs: Vec<R>,
    /// Per register: whether it is a constant register (same value in every chunk).
    pub is_const: Vec<bool>,
    /// Per input: whether the code reads it (the caller may skip loading the others).
    pub inputs_needed: Vec<bool>,
    /// Per output: whether the code may change it (the others are inputs passed through).
    pub outputs_written: Vec<bool>,
    /// The per-lane iteration count register, when the code has loops.
    pub iter_reg: Option<R>,
    /// The source span of each [`Loc`] the instructions name.
    pub locs: Vec<Span>,
    /// Iterations allowed per loop per call (SPEC §5: 10⁴ per texture call).
    pub loop_limit: u32,
}

/// Generated code that [`run_batch`] may run: [`CodeParts`] that [`Code::new`] validated
/// (every register below `nregs`, every jump inside the code, every location, constant and
/// per-input / per-output / per-register table of the right length, a loop register when
/// there are loops, noise octave counts in range). The only way to make one, so a safe
/// caller cannot hand the VM's unchecked loops an index out of bounds. Read its parts through
/// `Deref`; [`Code::into_parts`] to rewrite them (and [`Code::new`] again).
#[derive(Clone, Debug)]
pub struct Code(CodeParts);

impl std::ops::Deref for Code {
    type Target = CodeParts;
    fn deref(&self) -> &CodeParts {
        &self.0
    }
}

/// What went wrong, and where.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    DivZero,
    IndexRange,
    /// A NaN or an infinity (an input, a result, an operand that would hide one).
    NonFinite,
    LoopLimit,
    /// An integer result outside what f32 lanes hold exactly (|n| ≥ 2²⁴): not a fault of the
    /// language unless the interpreter's i64 overflows too (see lib.rs).
    IntRange,
    /// `clamp` with lo > hi.
    ClampRange,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    pub kind: FaultKind,
    pub loc: Loc,
    /// Index in the batch of the first faulting point.
    pub lane: usize,
}

impl Code {
    /// Checks `parts` (see [`Code`]) and makes them runnable.
    pub fn new(parts: CodeParts) -> Result<Code, ShadeError> {
        parts
            .validate()
            .map_err(|e| ShadeError(format!("invalid code for {}: {e}", parts.name)))?;
        Ok(Code(parts))
    }

    /// The parts, to rewrite (register allocation) and check again with [`Code::new`].
    pub fn into_parts(self) -> CodeParts {
        self.0
    }

    /// Length of the register file, in `f32x8`.
    pub fn file_len(&self) -> usize {
        self.nregs as usize * CHUNKS
    }

    /// Writes the constants into a register file of [`Code::file_len`] vectors.
    pub fn load_consts(&self, regs: &mut [f32x8]) {
        for &(r, v) in &self.consts {
            let base = r as usize * CHUNKS;
            if let Some(dst) = regs.get_mut(base..base + CHUNKS) {
                dst.fill(f32x8::splat(v));
            }
        }
    }
}

impl CodeParts {
    /// Checks every register, jump target, location and table length, so that [`run_batch`]
    /// may index unchecked.
    fn validate(&self) -> Result<(), String> {
        let n = self.nregs;
        let len = self.insts.len() as u32;
        let ok = |r: R| {
            if r < n {
                Ok(())
            } else {
                Err(format!("register {r} ≥ {n}"))
            }
        };
        let target = |t: u32| {
            if t <= len {
                Ok(())
            } else {
                Err(format!("jump to {t} > {len}"))
            }
        };
        let loc = |l: Loc| {
            if (l as usize) < self.locs.len() {
                Ok(())
            } else {
                Err(format!("location {l}"))
            }
        };
        for i in &self.insts {
            let mut i = i.clone();
            let mut bad = Ok(());
            i.for_each_reg(|r| {
                if bad.is_ok() {
                    bad = ok(*r);
                }
            });
            bad?;
            if let Some(t) = i.target_mut() {
                target(*t)?;
            }
            match i {
                Inst::Table { loc: l, .. }
                | Inst::CheckNonZero { loc: l, .. }
                | Inst::CheckFinite { loc: l, .. }
                | Inst::CheckIntRange { loc: l, .. }
                | Inst::CheckLe { loc: l, .. } => loc(l)?,
                Inst::LoopTest { loc: l, .. } | Inst::Tick { loc: l, .. } => {
                    loc(l)?;
                    if self.iter_reg.is_none() {
                        return Err("a loop without an iteration register".into());
                    }
                }
                _ => {}
            }
        }
        for &(r, _) in &self.consts {
            ok(r)?;
        }
        for &r in self
            .inputs
            .iter()
            .chain(&self.outputs)
            .chain(&self.iter_reg)
        {
            ok(r)?;
        }
        if self.is_const.len() != n as usize {
            return Err(format!(
                "{} constant flags for {n} registers",
                self.is_const.len()
            ));
        }
        if self.inputs_needed.len() != self.inputs.len()
            || self.outputs_written.len() != self.outputs.len()
        {
            return Err("one flag per input and per output expected".into());
        }
        if self.loop_limit as f32 >= INT_EXACT {
            return Err(format!(
                "loop limit {} not exact in a lane",
                self.loop_limit
            ));
        }
        Ok(())
    }
}

/// Which compiled copy of the batch loop runs: soltex's one AVX2 policy
/// ([`soltex_noise::lanes::Isa`], shared with the renderer's bump step). `Avx2` here is the
/// copy compiled with `avx2` (vm256.rs's 256-bit instructions, AVX2 gathers).
pub use soltex_noise::lanes::Isa;

/// Runs `code` over one batch whose inputs are already in `regs` (constants loaded), using
/// `nchunks` ≤ [`CHUNKS`] chunks. Faults name the first faulting lane.
pub fn run_batch(code: &Code, regs: &mut [f32x8], nchunks: usize, isa: Isa) -> Result<(), Fault> {
    // The unchecked indexing below relies on these (Code::new checked the registers).
    if regs.len() < code.file_len() || nchunks > CHUNKS {
        return Err(Fault {
            kind: FaultKind::NonFinite,
            loc: 0,
            lane: 0,
        });
    }
    if let Some(r) = code.iter_reg {
        let base = r as usize * CHUNKS;
        regs[base..base + CHUNKS].fill(f32x8::ZERO);
    }
    #[cfg(target_arch = "x86_64")]
    if isa == Isa::Avx2 && Isa::detect() == Isa::Avx2 {
        // Safety: the CPU supports avx2 and fma, hence SSE4.1 (checked just above).
        return unsafe { run_avx2_machine(code, regs, nchunks) };
    }
    let _ = isa;
    run_body::<false>(code, regs, nchunks)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_avx2_machine(code: &Code, regs: &mut [f32x8], nchunks: usize) -> Result<(), Fault> {
    run_body::<true>(code, regs, nchunks)
}

/// The op loops. `p` is the register file's base; `d`, `a`, … register numbers. A full
/// batch (`n == CHUNKS`, every batch but a call's last) takes a copy of the loop with a
/// constant trip count, which the compiler unrolls: no counter, compare and branch per chunk
/// (callgrind: 10 % of photo 22's instructions were those). Same operations, same bits.
macro_rules! lanes {
    ($p:ident, $n:ident, |$k:ident| $body:expr) => {
        if $n == CHUNKS {
            for $k in 0..CHUNKS {
                $body;
            }
        } else {
            for $k in 0..$n {
                $body;
            }
        }
    };
}

/// `ROUND`: this is the copy for AVX2 machines (SSE4.1's rounding, AVX2's gathers; see
/// `simd::floor_r`; the common instructions on 256-bit registers, vm256.rs).
#[inline(always)]
fn run_body<const ROUND: bool>(code: &Code, regs: &mut [f32x8], n: usize) -> Result<(), Fault> {
    let p = regs.as_mut_ptr();
    // Safety (for every `at`): `r < code.nregs` for every register of `code` (validated when the
    // code was generated), `k < n ≤ CHUNKS` and `regs.len() ≥ nregs·CHUNKS` (checked by
    // run_batch), so `r·CHUNKS + k` is in bounds. Reads and writes go through the raw pointer
    // one element at a time, so a destination equal to a source is fine.
    let at = |r: R, k: usize| unsafe { p.add(r as usize * CHUNKS + k) };
    macro_rules! un {
        ($d:expr, $a:expr, |$x:ident| $e:expr) => {{
            let (d, a) = ($d, $a);
            lanes!(p, n, |k| unsafe {
                let $x = *at(a, k);
                *at(d, k) = $e;
            })
        }};
    }
    // A constant register holds the same vector in every chunk: its load is hoisted out of
    // the chunk loop (one load per op instead of one per chunk).
    let konst = |r: R| code.is_const.get(r as usize).copied().unwrap_or(false);
    macro_rules! bin {
        ($d:expr, $a:expr, $b:expr, |$x:ident, $y:ident| $e:expr) => {{
            let (d, a, b) = ($d, $a, $b);
            if konst(b) {
                // Safety: as `at` (chunk 0 exists).
                let $y = unsafe { *at(b, 0) };
                lanes!(p, n, |k| unsafe {
                    let $x = *at(a, k);
                    *at(d, k) = $e;
                })
            } else if konst(a) {
                // Safety: as `at`.
                let $x = unsafe { *at(a, 0) };
                lanes!(p, n, |k| unsafe {
                    let $y = *at(b, k);
                    *at(d, k) = $e;
                })
            } else {
                lanes!(p, n, |k| unsafe {
                    let $x = *at(a, k);
                    let $y = *at(b, k);
                    *at(d, k) = $e;
                })
            }
        }};
    }
    macro_rules! tern {
        ($d:expr, $a:expr, $b:expr, $c:expr, |$x:ident, $y:ident, $z:ident| $e:expr) => {{
            let (d, a, b, c) = ($d, $a, $b, $c);
            lanes!(p, n, |k| unsafe {
                let $x = *at(a, k);
                let $y = *at(b, k);
                let $z = *at(c, k);
                *at(d, k) = $e;
            })
        }};
    }
    let any = |m: R| -> bool {
        let mut acc = f32x8::ZERO;
        // Safety: as `at`.
        lanes!(p, n, |k| acc |= unsafe { *at(m, k) });
        acc.any()
    };
    let first_lane = |bad: &dyn Fn(usize) -> f32x8| -> usize {
        for k in 0..n {
            let m = bad(k).to_bitmask();
            if m != 0 {
                return k * 8 + m.trailing_zeros() as usize;
            }
        }
        0
    };
    let bool_of = |m: f32x8| m;
    // One mask reduction per batch; the faulting lane is looked for only on a fault.
    macro_rules! check {
        ($bad:ident, $kind:expr, $loc:expr) => {{
            let mut acc = f32x8::ZERO;
            lanes!(p, n, |k| acc |= $bad(k));
            if acc.any() {
                return Err(Fault {
                    kind: $kind,
                    loc: $loc,
                    lane: first_lane(&$bad),
                });
            }
        }};
    }
    let t = simd::mask_true();
    let mut pc = 0usize;
    let insts = &code.insts[..];
    while pc < insts.len() {
        #[cfg(target_arch = "x86_64")]
        if ROUND {
            // Safety: the `ROUND` copy runs only on AVX2 machines, compiled with AVX2
            // (run_avx2_machine); `p` and `n` as `at`.
            if let Some(next) = unsafe { crate::vm256::step(insts, pc, p, n, &konst) } {
                pc = next;
                continue;
            }
        }
        match insts[pc] {
            Inst::Copy { d, a } => un!(d, a, |x| x),
            Inst::Un { op, d, a } => match op {
                UnOp::Neg => un!(d, a, |x| -x),
                UnOp::Not => un!(d, a, |x| x ^ t),
                UnOp::Abs => un!(d, a, |x| simd::abs(x)),
                UnOp::Sqr => un!(d, a, |x| x * x),
                UnOp::Sqrt => un!(d, a, |x| simd::sqrt(x)),
                UnOp::Sin => un!(d, a, |x| simd::sin(x)),
                UnOp::Cos => un!(d, a, |x| simd::cos(x)),
                UnOp::Tan => un!(d, a, |x| simd::tan(x)),
                UnOp::Atan => un!(d, a, |x| simd::atan(x)),
                UnOp::Exp => un!(d, a, |x| simd::exp(x)),
                UnOp::Ln => un!(d, a, |x| simd::ln(x)),
                UnOp::Log10 => un!(d, a, |x| simd::log10(x)),
                UnOp::Floor => un!(d, a, |x| simd::floor_r::<ROUND>(x)),
                UnOp::Ceil => un!(d, a, |x| simd::ceil_r::<ROUND>(x)),
                UnOp::Trunc => un!(d, a, |x| simd::trunc(x)),
                UnOp::Round => un!(d, a, |x| simd::round(x)),
                UnOp::Frac => un!(d, a, |x| simd::frac(x)),
            },
            Inst::Bin { op, d, a, b } => match op {
                BinOp::Add => bin!(d, a, b, |x, y| x + y),
                BinOp::Sub => bin!(d, a, b, |x, y| x - y),
                BinOp::Mul => bin!(d, a, b, |x, y| x * y),
                BinOp::Div => bin!(d, a, b, |x, y| x / y),
                BinOp::IDiv => bin!(d, a, b, |x, y| simd::int_div(x, y)),
                BinOp::Mod => bin!(d, a, b, |x, y| simd::int_mod(x, y)),
                BinOp::Min => bin!(d, a, b, |x, y| simd::min(x, y)),
                BinOp::Max => bin!(d, a, b, |x, y| simd::max(x, y)),
                BinOp::Pow => bin!(d, a, b, |x, y| simd::pow(x, y)),
                BinOp::Atan2 => bin!(d, a, b, |x, y| simd::atan2(x, y)),
                BinOp::And => bin!(d, a, b, |x, y| x & y),
                BinOp::Or => bin!(d, a, b, |x, y| x | y),
                BinOp::Lt => bin!(d, a, b, |x, y| bool_of(x.simd_lt(y))),
                BinOp::Le => bin!(d, a, b, |x, y| bool_of(x.simd_le(y))),
                BinOp::Gt => bin!(d, a, b, |x, y| bool_of(x.simd_gt(y))),
                BinOp::Ge => bin!(d, a, b, |x, y| bool_of(x.simd_ge(y))),
                BinOp::Eq => bin!(d, a, b, |x, y| bool_of(x.simd_eq(y))),
                BinOp::Ne => bin!(d, a, b, |x, y| bool_of(x.simd_ne(y))),
            },
            Inst::Tern { op, d, a, b, c } => match op {
                TernOp::Clamp => tern!(d, a, b, c, |x, y, z| simd::clamp(x, y, z)),
                TernOp::Mix => tern!(d, a, b, c, |x, y, z| simd::mix(x, y, z)),
                TernOp::Smoothstep => tern!(d, a, b, c, |x, y, z| simd::smoothstep(x, y, z)),
                TernOp::MulAdd if konst(a) => {
                    // Safety: as `at`.
                    let x = unsafe { *at(a, 0) };
                    lanes!(p, n, |k| unsafe { *at(d, k) = x * *at(b, k) + *at(c, k) })
                }
                TernOp::MulAdd => tern!(d, a, b, c, |x, y, z| x * y + z),
                TernOp::Select => tern!(d, a, b, c, |m, y, z| m.select(y, z)),
            },
            Inst::Hasard { d, x, y, z, rep } => {
                for k in 0..n {
                    // Safety: as `at`.
                    unsafe {
                        *at(d, k) =
                            simd::hasard_r::<ROUND>(*at(x, k), *at(y, k), *at(z, k), *at(rep, k));
                    }
                }
            }
            Inst::Noise { d, x, y, z, period } => {
                tern!(d, x, y, z, |a, b, c| simd::noise_r::<ROUND>(
                    a, b, c, period
                ))
            }
            Inst::Fbm {
                d,
                x,
                y,
                z,
                octaves,
                period,
            } => {
                tern!(d, x, y, z, |a, b, c| simd::fbm_r::<ROUND>(
                    a, b, c, octaves, period
                ))
            }
            Inst::Turbulence {
                d,
                x,
                y,
                z,
                octaves,
                period,
            } => {
                tern!(d, x, y, z, |a, b, c| simd::turbulence_r::<ROUND>(
                    a, b, c, octaves, period
                ))
            }
            Inst::Table {
                d,
                idx,
                lo,
                ref table,
                loc,
            } => {
                for k in 0..n {
                    // Safety: as `at`.
                    let ix = unsafe { *at(idx, k) }.to_array();
                    let mut v = [0f32; 8];
                    for l in 0..8 {
                        let i = ix[l] as i64 - lo;
                        match usize::try_from(i).ok().and_then(|i| table.get(i)) {
                            Some(x) => v[l] = *x,
                            None => {
                                return Err(Fault {
                                    kind: FaultKind::IndexRange,
                                    loc,
                                    lane: k * 8 + l,
                                });
                            }
                        }
                    }
                    // Safety: as `at`.
                    unsafe { *at(d, k) = f32x8::new(v) };
                }
            }
            Inst::SkipIfNone { mask, to } => {
                if !any(mask) {
                    pc = to as usize;
                    continue;
                }
            }
            Inst::Jump { to } => {
                pc = to as usize;
                continue;
            }
            Inst::LoopTest { active, exit, loc } => {
                let it = code.iter_reg.unwrap_or(0);
                let limit = f32x8::splat(code.loop_limit as f32);
                let mut live = f32x8::ZERO;
                let mut over = f32x8::ZERO;
                for k in 0..n {
                    // Safety: as `at`.
                    unsafe {
                        let a = *at(active, k);
                        let c = *at(it, k) + (a & f32x8::ONE);
                        *at(it, k) = c;
                        live |= a;
                        over |= c.simd_gt(limit);
                    }
                }
                if !live.any() {
                    pc = exit as usize;
                    continue;
                }
                if over.any() {
                    // Safety: as `at`.
                    let lane = first_lane(&|k| unsafe { (*at(it, k)).simd_gt(limit) });
                    return Err(Fault {
                        kind: FaultKind::LoopLimit,
                        loc,
                        lane,
                    });
                }
            }
            Inst::CheckNonZero { src, mask, loc } => {
                // Safety: as `at`.
                let bad = |k: usize| unsafe {
                    let z = (*at(src, k)).simd_eq(f32x8::ZERO);
                    match mask {
                        Some(m) => z & *at(m, k),
                        None => z,
                    }
                };
                let mut acc = f32x8::ZERO;
                lanes!(p, n, |k| acc |= bad(k));
                if acc.any() {
                    return Err(Fault {
                        kind: FaultKind::DivZero,
                        loc,
                        lane: first_lane(&bad),
                    });
                }
            }
            Inst::CheckFinite { src, mask, loc } => {
                // Safety: as `at`. |v| < ∞ is false for NaN and for infinities.
                let inf = f32x8::splat(f32::INFINITY);
                let bad = |k: usize| unsafe {
                    let z = !(*at(src, k)).abs().simd_lt(inf);
                    match mask {
                        Some(m) => z & *at(m, k),
                        None => z,
                    }
                };
                check!(bad, FaultKind::NonFinite, loc);
            }
            Inst::CheckIntRange { src, mask, loc } => {
                // Safety: as `at`.
                let bad = |k: usize| unsafe {
                    let z = !(*at(src, k)).abs().simd_lt(f32x8::splat(INT_EXACT));
                    match mask {
                        Some(m) => z & *at(m, k),
                        None => z,
                    }
                };
                check!(bad, FaultKind::IntRange, loc);
            }
            Inst::CheckLe { a, b, mask, loc } => {
                // Safety: as `at`.
                let bad = |k: usize| unsafe {
                    let z = !(*at(a, k)).simd_le(*at(b, k));
                    match mask {
                        Some(m) => z & *at(m, k),
                        None => z,
                    }
                };
                check!(bad, FaultKind::ClampRange, loc);
            }
            Inst::Tick { n: step, mask, loc } => {
                let it = code.iter_reg.unwrap_or(0);
                let limit = f32x8::splat(code.loop_limit as f32);
                let step = f32x8::splat(step as f32);
                let mut over = f32x8::ZERO;
                for k in 0..n {
                    // Safety: as `at`.
                    unsafe {
                        let add = match mask {
                            Some(m) => *at(m, k) & step,
                            None => step,
                        };
                        let c = *at(it, k) + add;
                        *at(it, k) = c;
                        over |= c.simd_gt(limit);
                    }
                }
                if over.any() {
                    // Safety: as `at`.
                    let lane = first_lane(&|k| unsafe { (*at(it, k)).simd_gt(limit) });
                    return Err(Fault {
                        kind: FaultKind::LoopLimit,
                        loc,
                        lane,
                    });
                }
            }
        }
        pc += 1;
    }
    Ok(())
}
