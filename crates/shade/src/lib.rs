//! soltex-shade: the scene's texture functions compiled to batched SIMD code.
//!
//! The texture functions (`BUMP`, `MODIFCOUL`, `FOG` and whatever they call) run for every
//! shaded fragment — four times each for the bump's central differences — so they are the hot
//! path of a render. This crate turns them into code that processes a whole span of fragments
//! at once, eight lanes at a time with `wide::f32x8`, the way OSL's batched back end does.
//!
//! # What is compiled
//! At `image` the script stage freezes every global the texture functions read. From there:
//!
//! ```text
//! script's checked program ──lower.rs──▶ ir::Function (one per texture function; globals are
//!   (+ frozen globals)                    immediates, calls inlined, vectors split into x,y,z)
//!        ──opt.rs──▶ one specialised Function per figure (figure name folded, constants
//!                    folded, dead branches dropped, CSE, DCE, small loops unrolled)
//!        ──codegen.rs──▶ vm::Code (flat, masked: both sides of a branch under masks,
//!                        loops while any lane is active, fault checks)
//!        ──regalloc.rs──▶ the same code over shared register slots (live ranges)
//!        ──vm.rs──▶ run over batches of BATCH points (simd.rs: the built-ins on f32x8)
//! ```
//! Compiler and runtime meet at data structures (the IR, then `Code`), never at source text.
//!
//! # How batches flow
//! The renderer calls [`CompiledTextures`] through `soltex_scene::TextureFns` with a span of
//! fragments. Each call is cut into batches of [`vm::BATCH`] points; each batch's inputs are
//! written lane by lane into the input registers of a per-thread register file (the tail of a
//! partial chunk repeats the last point, so it neither faults nor loops on its own), the code
//! runs, and the outputs are read back. A fault (see "Faults") stops the call with a
//! [`TexFault`] holding the span in the scene (data, rendered where it is reported).
//!
//! # Numbers
//! Reals are `f32` in compiled code (the interpreter uses `f64`); booleans are lane masks;
//! integers are `f32` lanes too, exact while |n| < 2²⁴. That choice (rather than i32 or
//! paired-f32 lanes) keeps one lane type, one register file and every op loop as it is; its
//! cost is that the lanes cannot hold the interpreter's i64 beyond 2²⁴. So: an integer
//! constant at or past 2²⁴ is a compile error (the interpreter is kept); an integer sum,
//! product, square or real-to-integer conversion (`trunc`, `round`, `floor`, `ceil`) whose
//! result leaves the exact range is detected at run time ([`vm::Inst::CheckIntRange`], one
//! mask reduction per batch) and the batch goes to the interpreter (below), whose i64 gives
//! the exact result or raises its `integer overflow` / `does not fit in an integer` where it
//! does. `div`, `mod`, `min`, `max`, `abs`, negation and `clamp` of exact integers stay exact.
//! Compiled code never computes an integer other than the interpreter's.
//!
//! # Faults
//! The interpreter checks, inside texture functions: division by zero (`/`, `div`, `mod`), a
//! NaN or infinite result of every real operation and built-in (domain errors: `sqrt` of a
//! negative number, `ln` of a non-positive one, `normalize` of a zero vector), integer
//! overflow, `trunc`/`round`/`floor`/`ceil` out of range, `clamp` with lo > hi, array bounds,
//! noise periods and octave counts, the per-call iteration budget (loop iterations and calls)
//! and the recursion depth. The compiled code detects each of them, per batch:
//! - zero divisors ([`vm::Inst::CheckNonZero`]) and table bounds ([`vm::Inst::Table`]) under
//!   the current mask, as before;
//! - NaN and infinity ([`vm::Inst::CheckFinite`]): every value made by an operation that can
//!   create one (sums, products, quotients, `exp`, `pow`, `sqrt`, `ln`, `tan`, `mix`,
//!   noise…), unless all its reads are operations of the same block that carry a NaN or
//!   infinity on (`+ − · /`, `sqrt`, `sin`, `cos`, `mix`, a copy), whose own check then covers
//!   it; every variable write of such a value; an input on entry when something other than
//!   a carrying operation reads it (codegen.rs `finite_checks`). So variables always hold
//!   finite values, and in straight arithmetic only the end of each expression is checked;
//! - integers leaving the exact range (above); `clamp` bounds ([`vm::Inst::CheckLe`]);
//! - the budget: loops count per lane as before, every inlined call and every iteration of an
//!   unrolled `for` counts too ([`ir::Op::Tick`]; code without loops whose calls cannot pass
//!   the budget counts nothing); noise periods and octave counts are constants after
//!   specialisation, checked at compile time (out of range: not compiled); recursion is not
//!   compiled (calls are inlined), so a recursive texture function stays interpreted.
//!
//! Operations that may fault are never folded at compile time nor removed as dead code (the
//! interpreter evaluates dead values too); only copies, comparisons, selects and operations
//! that are finite on finite operands are.
//!
//! What a detected fault becomes: with [`compile_with_reference`] (what the renderer uses) the
//! batch is run again by the reference interpreter the code was compiled from. The interpreter then
//! raises the language's fault — the same `file:line:col`, message, values and call trace as
//! `--interpret`, since it is the interpreter's — or finds none (an f32 overflow f64 does not
//! have, an integer past 2²⁴ that fits an i64), and its results are the batch's. So the
//! checks only need to be conservative, never exact, and `render` and `render --interpret`
//! fail alike. Without a reference ([`compile`], [`CompiledTextures::from_program`]) the
//! fault is reported from the compiled code: the same span as the interpreter for zero
//! divisors, bounds, `clamp` and loops, the kind of fault in the compiled code's words. A
//! fault is data either way ([`TexFault`]: a diagnostic holding the span every instruction
//! keeps from the lowering, [`ir::Function::locs`]), rendered only where it is reported.
//!
//! Hot-path cost: a check is one pass over the batch (load, compare, or) and one branch;
//! nothing per lane. Straight arithmetic is checked once per variable written or value read
//! by a non-carrying operation (a comparison, `exp`, a noise…), inputs once if so read; the
//! old NaN check of every result is gone (variables are checked when written). Over the
//! project's scenes (`check_counts`): 1 432 checks in 8 620 instructions (orange: 4 of 14;
//! the holes vase: 401 of 2 243, mostly its `dx := dx − 1` branches), all cheap next to the
//! sines, noises and exponentials around them. Ticks cost nothing in loop-free code; in a
//! loop, one pass per run of a block that calls.

//! # AVX2
//! See vm.rs: the batch loop is compiled for the baseline target and again for machines with
//! AVX2 (its common instructions on 256-bit registers, vm256.rs; AVX2 gathers), selected at
//! run time; full-width AVX for `wide`'s own code needs `-C target-cpu=x86-64-v3`.
//!
//! # Entry points
//! [`compile`] takes the script's frozen [`TextureProgram`] (plain data: the checked program,
//! the globals at `image`, each figure's height function, the sources) and returns
//! [`CompiledTextures`] or a [`ShadeError`] — the caller then runs the script's
//! `InterpretedTextures` instead; [`compile_with_reference`] compiles the program of an
//! `InterpretedTextures` and keeps it as the reference for faults. One error type,
//! [`ShadeError`], for everything refused on the way (lowering, IR checks, code generation,
//! [`vm::Code::new`]'s validation). [`CompiledTextures::working_set_bytes`] is what the
//! compiled code needs in memory. [`CompiledTextures::from_program`] compiles hand-built IR
//! ([`IrProgram`]: tests, benchmarks).
//!
//! # Where compiled code differs from the interpreter (by design, documented)
//! - Arithmetic is `f32` (the interpreter's is `f64`); the differential tests hold every
//!   project scene to 2e-4 (relative above 1), and measure ≤ 2e-4 worst, ≤ 1e-5 typical. A
//!   fault that depends on the last bits (a branch taken in f64 but not in f32, a value just
//!   above or below a domain bound) can differ: the compiled code faults by its own values,
//!   the interpreter decides by its own on that batch.
//! - A batch handed to the interpreter gets the interpreter's (f64) results.
//! - `for` loops with constant bounds are unrolled (≤ 64 trips); their iterations count
//!   towards the budget all at once, before the first, so the compiled code may suspect a
//!   budget passed earlier than the interpreter (it then decides).

pub mod codegen;
pub mod ir;
pub mod lower;
pub mod opt;
pub mod regalloc;
pub mod simd;
mod simd256;
pub mod vm;
mod vm256;

#[cfg(test)]
mod difftests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod texshade;

use glam::Vec3;
use soltex_scene::{ModCoulIo, TexFault, TextureFns};
use soltex_script::{InterpretedTextures, TextureProgram};
use soltex_syntax::Diagnostic;
use std::cell::RefCell;
use std::fmt;
use std::sync::Arc;
use wide::f32x8;

/// Default iterations allowed per loop per texture call (SPEC §5).
pub const LOOP_LIMIT: u32 = 10_000;

/// Why the texture functions could not be compiled (a construct the compiler does not take,
/// recursion, malformed IR or code): the caller runs the interpreter instead. The one error
/// type of this crate.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadeError(pub String);

impl fmt::Display for ShadeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ShadeError {}

/// Compilation options.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    pub loop_limit: u32,
    pub isa: vm::Isa,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            loop_limit: LOOP_LIMIT,
            isa: vm::Isa::detect(),
        }
    }
}

/// One compiled, specialised texture function.
#[derive(Debug)]
pub struct Kernel {
    code: vm::Code,
    isa: vm::Isa,
}

thread_local! {
    /// Per-thread register file, reused across calls.
    static SCRATCH: RefCell<Vec<f32x8>> = const { RefCell::new(Vec::new()) };
}

/// The input registers of one batch, written lane by lane.
pub struct Lanes<'a> {
    file: &'a mut [f32],
    regs: &'a [u32],
    /// `inputs_needed` or `outputs_written`.
    flags: &'a [bool],
}

impl Lanes<'_> {
    /// Whether input `j` is read by the code (loading the others may be skipped), or output
    /// `j` may have changed (storing the others may be skipped).
    #[inline(always)]
    pub fn used(&self, j: usize) -> bool {
        self.flags.get(j).copied().unwrap_or(true)
    }

    /// Input (or output) `j`, lane `i` (< `vm::BATCH`).
    /// Input `j`'s lanes (`vm::BATCH` of them), to fill in one loop.
    #[inline(always)]
    pub fn column_mut(&mut self, j: usize) -> &mut [f32] {
        let r = self.regs.get(j).map_or(0, |r| *r as usize);
        self.file
            .get_mut(r * vm::BATCH..(r + 1) * vm::BATCH)
            .unwrap_or_default()
    }

    /// Output `j`'s lanes.
    #[inline(always)]
    pub fn column(&self, j: usize) -> &[f32] {
        let r = self.regs.get(j).map_or(0, |r| *r as usize);
        self.file
            .get(r * vm::BATCH..(r + 1) * vm::BATCH)
            .unwrap_or_default()
    }

    #[inline(always)]
    pub fn set(&mut self, j: usize, i: usize, v: f32) {
        let r = self.regs[j] as usize;
        self.file[r * vm::BATCH + i] = v;
    }

    #[inline(always)]
    pub fn get(&self, j: usize, i: usize) -> f32 {
        let r = self.regs[j] as usize;
        self.file[r * vm::BATCH + i]
    }

    #[inline(always)]
    pub fn set_bool(&mut self, j: usize, i: usize, b: bool) {
        self.set(j, i, if b { f32::from_bits(u32::MAX) } else { 0.0 });
    }

    #[inline(always)]
    pub fn get_bool(&self, j: usize, i: usize) -> bool {
        self.get(j, i).to_bits() != 0
    }
}

/// The fault `f` of `code` as data: the interpreter's wording, located at the span the
/// faulting instruction kept from the lowering.
fn fault(code: &vm::Code, f: vm::Fault) -> TexFault {
    let span = code.locs.get(f.loc as usize).copied().unwrap_or_default();
    // The interpreter's wording (soltex-script interp.rs).
    let what = match f.kind {
        vm::FaultKind::DivZero => "division by zero".to_string(),
        vm::FaultKind::IndexRange => "array index out of range".to_string(),
        vm::FaultKind::NonFinite => "this expression gave NaN or an infinite value".to_string(),
        vm::FaultKind::LoopLimit => format!(
            "the loop limit of {} iterations was passed",
            code.loop_limit
        ),
        vm::FaultKind::IntRange => {
            "an integer beyond what compiled code holds exactly (|n| ≥ 2^24)".to_string()
        }
        vm::FaultKind::ClampRange => "`clamp` needs lo <= hi".to_string(),
    };
    TexFault::new(Diagnostic::error(what, span))
}

impl Kernel {
    /// Specialises `f` for `figure_name`, optimises and generates code.
    pub fn compile(
        f: &ir::Function,
        figure_name: &str,
        opts: &Options,
    ) -> Result<Kernel, ShadeError> {
        let mut g = f.clone();
        opt::optimise(&mut g, figure_name);
        let code = codegen::generate(&g, opts.loop_limit)?;
        Ok(Kernel {
            code,
            isa: opts.isa,
        })
    }

    pub fn code(&self) -> &vm::Code {
        &self.code
    }

    pub fn with_isa(mut self, isa: vm::Isa) -> Kernel {
        self.isa = isa;
        self
    }

    /// Runs over `n` points: `load(base, lanes)` fills inputs for points `base..base+len`
    /// (lane `i` is point `base + i`), `store(base, lanes)` reads the outputs back.
    pub fn run(
        &self,
        n: usize,
        load: impl FnMut(usize, usize, &mut Lanes),
        store: impl FnMut(usize, usize, &Lanes),
    ) -> Result<(), TexFault> {
        self.run_or(n, load, store, |_, _, f| Err(f))
    }

    /// [`Kernel::run`], with `redo(base, len, fault)` called for a batch on which the code
    /// faulted (its outputs are then not stored): it may compute the batch otherwise (the
    /// reference interpreter, see [`CompiledTextures`]) and return `Ok`, or return the fault.
    pub fn run_or(
        &self,
        n: usize,
        mut load: impl FnMut(usize, usize, &mut Lanes),
        mut store: impl FnMut(usize, usize, &Lanes),
        mut redo: impl FnMut(usize, usize, TexFault) -> Result<(), TexFault>,
    ) -> Result<(), TexFault> {
        let mut go = |file: &mut Vec<f32x8>| -> Result<(), TexFault> {
            let code = &self.code;
            // No clearing: every register is written before it is read (inputs, constants,
            // live-in variables zeroed by the code itself, temporaries), so stale values from
            // an earlier call are never observed.
            if file.len() < code.file_len() {
                file.resize(code.file_len(), f32x8::ZERO);
            }
            code.load_consts(file);
            let mut base = 0;
            while base < n {
                let len = (n - base).min(vm::BATCH);
                let nchunks = len.div_ceil(8);
                {
                    let flat: &mut [f32] = bytemuck::cast_slice_mut(file.as_mut_slice());
                    let mut lanes = Lanes {
                        file: flat,
                        regs: &code.inputs,
                        flags: &code.inputs_needed,
                    };
                    load(base, len, &mut lanes);
                    // Pad the last chunk with copies of the last point.
                    if !len.is_multiple_of(8) {
                        for j in 0..code.inputs.len() {
                            let col = lanes.column_mut(j);
                            let last = col[len - 1];
                            col[len..nchunks * 8].fill(last);
                        }
                    }
                }
                if let Err(mut f) = vm::run_batch(code, file, nchunks, self.isa) {
                    f.lane = base + f.lane.min(len - 1);
                    redo(base, len, fault(code, f))?;
                    base += len;
                    continue;
                }
                let flat: &mut [f32] = bytemuck::cast_slice_mut(file.as_mut_slice());
                let lanes = Lanes {
                    file: flat,
                    regs: &code.outputs,
                    flags: &code.outputs_written,
                };
                store(base, len, &lanes);
                base += len;
            }
            Ok(())
        };
        SCRATCH.with(|s| match s.try_borrow_mut() {
            Ok(mut file) => go(&mut file),
            Err(_) => go(&mut Vec::new()),
        })
    }

    /// Structure-of-arrays form: `inputs[j][i]` is input `j` of point `i`.
    pub fn run_soa(&self, inputs: &[&[f32]], outputs: &mut [&mut [f32]]) -> Result<(), TexFault> {
        let n = inputs.iter().map(|s| s.len()).min().unwrap_or(0);
        let n = outputs.iter().map(|s| s.len()).fold(n, usize::min);
        if inputs.len() != self.code.inputs.len() || outputs.len() != self.code.outputs.len() {
            let span = self.code.locs.first().copied().unwrap_or_default();
            return Err(TexFault::new(Diagnostic::error(
                format!(
                    "internal error: {} called with {} inputs and {} outputs (expects {} and {})",
                    self.code.name,
                    inputs.len(),
                    outputs.len(),
                    self.code.inputs.len(),
                    self.code.outputs.len()
                ),
                span,
            )));
        }
        self.run(
            n,
            |base, len, l| {
                for (j, s) in inputs.iter().enumerate() {
                    for i in 0..len {
                        l.set(j, i, s[base + i]);
                    }
                }
            },
            |base, len, l| {
                for (j, s) in outputs.iter_mut().enumerate() {
                    for i in 0..len {
                        s[base + i] = l.get(j, i);
                    }
                }
            },
        )
    }
}

/// One figure as the compiled texture stage sees it.
#[derive(Clone, Debug)]
pub struct IrFigure {
    /// The name given by `putnamefig` ('' when none).
    pub name: String,
    /// Index into [`IrProgram::bumps`] of its height function, if it has one.
    pub bump: Option<usize>,
}

/// The texture functions of a scene in IR form, before specialisation.
///
/// Interfaces (inputs → outputs, in this order):
/// - a bump: `x, y, z` → `h`;
/// - `modifcoul`: `old.xyz, coord.xyz, normal.xyz, color.rgb, w, n, tmin, tmax, m, trans` →
///   `color.rgb, w, n, tmin, tmax, m, trans` (`trans` Bool, the rest Real);
/// - `fog`: `point.xyz, eye.xyz, cc.rgb` → `cc.rgb`.
#[derive(Clone, Debug, Default)]
pub struct IrProgram {
    pub figures: Vec<IrFigure>,
    pub bumps: Vec<ir::Function>,
    /// `modifcoul` for each figure, before specialisation (its `hauteur` is that figure's bump,
    /// already inlined by the lowering): indexed like `figures`.
    pub modifcoul: Option<Vec<ir::Function>>,
    pub fog: Option<ir::Function>,
}

/// The compiled texture functions of a scene.
pub struct CompiledTextures {
    bump: Vec<Option<Arc<Kernel>>>,
    modifcoul: Option<Vec<Arc<Kernel>>>,
    fog: Option<Kernel>,
    /// The reference the code was compiled from ([`compile_with_reference`]): a batch on
    /// which the compiled code faults is run again by it, which raises the language's fault
    /// with its exact message, or none (see the module docs, "Faults").
    reference: Option<InterpretedTextures>,
}

impl fmt::Debug for CompiledTextures {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CompiledTextures")
            .field("bump", &self.bump)
            .field("modifcoul", &self.modifcoul)
            .field("fog", &self.fog)
            .field("reference", &self.reference.is_some())
            .finish()
    }
}

/// Number of inputs/outputs of each interface.
const BUMP_IO: (usize, usize) = (3, 1);
const MODCOUL_IO: (usize, usize) = (18, 9);
const FOG_IO: (usize, usize) = (9, 3);

fn check_io(f: &ir::Function, io: (usize, usize), what: &str) -> Result<(), ShadeError> {
    if f.inputs.len() != io.0 || f.outputs.len() != io.1 {
        return Err(ShadeError(format!(
            "{what} {} has {} inputs and {} outputs; the interface wants {} and {}",
            f.name,
            f.inputs.len(),
            f.outputs.len(),
            io.0,
            io.1
        )));
    }
    Ok(())
}

impl CompiledTextures {
    /// Specialises and compiles every function of `p` (one kernel per distinct figure name and
    /// function).
    pub fn from_program(p: &IrProgram, opts: &Options) -> Result<CompiledTextures, ShadeError> {
        let mut cache: std::collections::HashMap<(usize, String), Arc<Kernel>> = Default::default();
        let mut bump = Vec::with_capacity(p.figures.len());
        for fig in &p.figures {
            let k = match fig.bump {
                None => None,
                Some(i) => {
                    let f = p
                        .bumps
                        .get(i)
                        .ok_or_else(|| ShadeError(format!("bump {i} missing")))?;
                    check_io(f, BUMP_IO, "bump")?;
                    let key = (i, fig.name.trim_end().to_string());
                    Some(match cache.get(&key) {
                        Some(k) => k.clone(),
                        None => {
                            let k = Arc::new(Kernel::compile(f, &fig.name, opts)?);
                            cache.insert(key, k.clone());
                            k
                        }
                    })
                }
            };
            bump.push(k);
        }
        let modifcoul = match &p.modifcoul {
            None => None,
            Some(fs) => {
                if fs.len() != p.figures.len() {
                    return Err(ShadeError("one modifcoul per figure expected".into()));
                }
                let mut v = Vec::with_capacity(fs.len());
                for (f, fig) in fs.iter().zip(&p.figures) {
                    check_io(f, MODCOUL_IO, "modifcoul")?;
                    v.push(Arc::new(Kernel::compile(f, &fig.name, opts)?));
                }
                Some(v)
            }
        };
        let fog = match &p.fog {
            None => None,
            Some(f) => {
                check_io(f, FOG_IO, "fog")?;
                Some(Kernel::compile(f, "", opts)?)
            }
        };
        Ok(CompiledTextures {
            bump,
            modifcoul,
            fog,
            reference: None,
        })
    }

    /// Every distinct kernel, once.
    fn kernels(&self) -> Vec<&Kernel> {
        let mut v: Vec<&Kernel> = Vec::new();
        let all = self
            .bump
            .iter()
            .flatten()
            .map(|k| &**k)
            .chain(self.modifcoul.iter().flatten().map(|k| &**k))
            .chain(self.fog.as_ref());
        for k in all {
            if !v.iter().any(|w| std::ptr::eq(*w, k)) {
                v.push(k);
            }
        }
        v
    }

    /// Bytes the compiled code needs while rendering on `threads` worker threads: each worker
    /// keeps one register file, sized for the largest kernel (`nregs × BATCH` f32 lanes; the
    /// scene's local arrays and records are flattened into registers, so they are in it), and
    /// the kernels' code, constants and lookup tables (frozen global arrays read at a run-time
    /// index) are shared by all. What the memory budget charges for the texture stage; a batch
    /// handed back to the reference interpreter uses that interpreter's own stack on top.
    pub fn working_set_bytes(&self, threads: usize) -> u64 {
        let ks = self.kernels();
        let file = ks
            .iter()
            .map(|k| k.code.file_len() as u64 * std::mem::size_of::<f32x8>() as u64)
            .max()
            .unwrap_or(0);
        let shared: u64 = ks
            .iter()
            .map(|k| {
                let c = &k.code;
                let tables: usize = c
                    .insts
                    .iter()
                    .map(|i| match i {
                        vm::Inst::Table { table, .. } => table.len() * 4,
                        _ => 0,
                    })
                    .sum();
                (c.insts.len() * std::mem::size_of::<vm::Inst>()
                    + c.consts.len() * 8
                    + tables
                    + c.locs.len() * std::mem::size_of::<soltex_syntax::Span>())
                    as u64
            })
            .sum();
        file.saturating_mul(threads.max(1) as u64)
            .saturating_add(shared)
    }

    /// The heights of `n` points of `figure` into `out[..n]`, their inputs put into the lanes
    /// by `load` (both `bump` entry points). Like the interpreter, no height function means
    /// heights of 0 (all of `out`).
    fn heights(
        &self,
        figure: usize,
        n: usize,
        out: &mut [f32],
        load: impl FnMut(usize, usize, &mut Lanes),
        redo: impl Fn(usize, usize, &mut [f32], &InterpretedTextures) -> Result<(), TexFault>,
    ) -> Result<(), TexFault> {
        let Some(k) = self.bump_kernel(figure) else {
            out.fill(0.0);
            return Ok(());
        };
        let out = RefCell::new(out);
        k.run_or(
            n,
            load,
            |base, len, l| {
                out.borrow_mut()[base..base + len].copy_from_slice(&l.column(0)[..len]);
            },
            |base, len, fault| match &self.reference {
                Some(r) => redo(base, len, &mut out.borrow_mut()[base..base + len], r),
                None => Err(fault),
            },
        )
    }

    /// The compiled bump of `figure` (for tests and benchmarks).
    pub fn bump_kernel(&self, figure: usize) -> Option<&Kernel> {
        self.bump.get(figure).and_then(|k| k.as_deref())
    }

    pub fn modifcoul_kernel(&self, figure: usize) -> Option<&Kernel> {
        self.modifcoul
            .as_ref()
            .and_then(|v| v.get(figure))
            .map(|k| &**k)
    }

    pub fn fog_kernel(&self) -> Option<&Kernel> {
        self.fog.as_ref()
    }
}

impl TextureFns for CompiledTextures {
    /// One worker's share: its register file and (counted per worker, so a little over) the
    /// shared code and tables; the renderer multiplies it by its workers.
    fn working_set_bytes(&self) -> u64 {
        CompiledTextures::working_set_bytes(self, 1)
    }

    fn has_bump(&self, figure: usize) -> bool {
        self.bump.get(figure).is_some_and(|k| k.is_some())
    }

    fn has_modcoul(&self) -> bool {
        self.modifcoul.is_some()
    }

    fn has_fog(&self) -> bool {
        self.fog.is_some()
    }

    fn modcoul_acts_on(&self, figure: usize) -> bool {
        // Specialised for this figure to no instruction at all (its name fails every test):
        // nothing to change, nothing that could fault.
        self.modifcoul_kernel(figure)
            .is_some_and(|k| !k.code().insts.is_empty())
    }

    fn bump(&self, figure: usize, t: &[Vec3], out: &mut [f32]) -> Result<(), TexFault> {
        let n = t.len().min(out.len());
        self.heights(
            figure,
            n,
            out,
            |base, len, l| {
                let span = &t[base..base + len];
                for j in 0..3 {
                    for (d, p) in l.column_mut(j).iter_mut().zip(span) {
                        *d = p[j];
                    }
                }
            },
            |base, len, out, r| r.bump(figure, &t[base..base + len], out),
        )
    }

    fn bump_soa(
        &self,
        figure: usize,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        out: &mut [f32],
    ) -> Result<(), TexFault> {
        let n = out.len();
        let cols = [&x[..n], &y[..n], &z[..n]];
        self.heights(
            figure,
            n,
            out,
            |base, len, l| {
                for (j, c) in cols.iter().enumerate() {
                    if l.used(j) {
                        l.column_mut(j)[..len].copy_from_slice(&c[base..base + len]);
                    }
                }
            },
            |base, len, out, r| {
                let [x, y, z] = cols.map(|c| &c[base..base + len]);
                r.bump_soa(figure, x, y, z, out)
            },
        )
    }

    fn modifcoul(&self, figure: usize, io: &mut [ModCoulIo]) -> Result<(), TexFault> {
        // Like the interpreter: no MODIFCOUL (or no such figure) changes nothing.
        let Some(k) = self.modifcoul_kernel(figure) else {
            return Ok(());
        };
        let n = io.len();
        // Two closures need the slice (one reads, one writes, never at once).
        let io_cell = RefCell::new(io);
        k.run_or(
            n,
            |base, len, l| {
                let io = io_cell.borrow();
                let span = &io[base..base + len];
                // Column by column, only the inputs the code reads (each loop inlined).
                macro_rules! col {
                    ($j:expr, |$f:ident| $e:expr) => {
                        if l.used($j) {
                            for (d, $f) in l.column_mut($j).iter_mut().zip(span) {
                                *d = $e;
                            }
                        }
                    };
                }
                col!(0, |f| f.old_coord.x);
                col!(1, |f| f.old_coord.y);
                col!(2, |f| f.old_coord.z);
                col!(3, |f| f.coord.x);
                col!(4, |f| f.coord.y);
                col!(5, |f| f.coord.z);
                col!(6, |f| f.normal.x);
                col!(7, |f| f.normal.y);
                col!(8, |f| f.normal.z);
                col!(9, |f| f.color.x);
                col!(10, |f| f.color.y);
                col!(11, |f| f.color.z);
                col!(12, |f| f.w);
                col!(13, |f| f.n);
                col!(14, |f| f.tmin);
                col!(15, |f| f.tmax);
                col!(16, |f| f.m);
                if l.used(17) {
                    for (i, f) in span.iter().enumerate() {
                        l.set_bool(17, i, f.trans);
                    }
                }
            },
            |base, len, l| {
                let mut io = io_cell.borrow_mut();
                let span = &mut io[base..base + len];
                macro_rules! col {
                    ($j:expr, |$f:ident, $v:ident| $e:expr) => {
                        if l.used($j) {
                            for ($f, $v) in span.iter_mut().zip(l.column($j)) {
                                let $v = *$v;
                                $e;
                            }
                        }
                    };
                }
                col!(0, |f, v| f.color.x = v);
                col!(1, |f, v| f.color.y = v);
                col!(2, |f, v| f.color.z = v);
                col!(3, |f, v| f.w = v);
                col!(4, |f, v| f.n = v);
                col!(5, |f, v| f.tmin = v);
                col!(6, |f, v| f.tmax = v);
                col!(7, |f, v| f.m = v);
                if l.used(8) {
                    for (i, f) in span.iter_mut().enumerate() {
                        f.trans = l.get_bool(8, i);
                    }
                }
            },
            // The batch is as it was loaded (a faulting batch is not stored).
            |base, len, fault| match &self.reference {
                Some(r) => r.modifcoul(figure, &mut io_cell.borrow_mut()[base..base + len]),
                None => Err(fault),
            },
        )
    }

    fn fog(&self, eye: Vec3, points: &[Vec3], colors: &mut [Vec3]) -> Result<(), TexFault> {
        let Some(k) = self.fog.as_ref() else {
            return Ok(());
        };
        let n = points.len().min(colors.len());
        let cell = RefCell::new(colors);
        k.run_or(
            n,
            |base, len, l| {
                let colors = cell.borrow();
                let (pts, cols) = (&points[base..base + len], &colors[base..base + len]);
                // Column by column, only the inputs the code reads, each a loop of its own
                // over the batch (as `modifcoul`'s; a loop over the lanes with a `match` on the
                // input inside was most of photo 28's fog: 151 M instructions at aa 4).
                macro_rules! col {
                    ($j:expr, $src:expr, |$f:ident| $e:expr) => {
                        if l.used($j) {
                            for (d, $f) in l.column_mut($j).iter_mut().zip($src) {
                                *d = $e;
                            }
                        }
                    };
                }
                col!(0, pts, |p| p.x);
                col!(1, pts, |p| p.y);
                col!(2, pts, |p| p.z);
                for j in 3..6 {
                    if l.used(j) {
                        l.column_mut(j)
                            .iter_mut()
                            .take(len)
                            .for_each(|d| *d = eye[j - 3]);
                    }
                }
                col!(6, cols, |c| c.x);
                col!(7, cols, |c| c.y);
                col!(8, cols, |c| c.z);
            },
            |base, len, l| {
                let mut colors = cell.borrow_mut();
                let span = &mut colors[base..base + len];
                macro_rules! col {
                    ($j:expr, |$c:ident, $v:ident| $e:expr) => {
                        if l.used($j) {
                            for ($c, $v) in span.iter_mut().zip(l.column($j)) {
                                $e = *$v;
                            }
                        }
                    };
                }
                col!(0, |c, v| c.x);
                col!(1, |c, v| c.y);
                col!(2, |c, v| c.z);
            },
            |base, len, fault| match &self.reference {
                Some(r) => r.fog(
                    eye,
                    &points[base..base + len],
                    &mut cell.borrow_mut()[base..base + len],
                ),
                None => Err(fault),
            },
        )
    }
}

/// Compiles the texture functions of `program` (one kernel per figure and function,
/// specialised for the figure's name). Returns `Err` for anything not compiled (the caller
/// runs the script's `InterpretedTextures` then). Faults are reported from the compiled code;
/// [`compile_with_reference`] is what a renderer wants.
pub fn compile(program: &TextureProgram) -> Result<CompiledTextures, ShadeError> {
    let opts = Options {
        loop_limit: u32::try_from(program.iteration_limit).unwrap_or(u32::MAX),
        ..Options::default()
    };
    compile_with(program, &opts)
}

/// [`compile`] of `reference`'s program, keeping `reference`: a batch on which the compiled
/// code faults is run again by it, so that every fault is the interpreter's, with its exact
/// message, and a fault the compiled code only suspects (an f32 overflow f64 does not have,
/// an integer past 2²⁴) is not one. What the renderer uses.
pub fn compile_with_reference(
    reference: &InterpretedTextures,
) -> Result<CompiledTextures, ShadeError> {
    let mut c = compile(reference.program())?;
    c.reference = Some(reference.clone());
    Ok(c)
}

/// [`compile`] with explicit options.
pub fn compile_with(
    program: &TextureProgram,
    opts: &Options,
) -> Result<CompiledTextures, ShadeError> {
    let hir = &*program.hir;
    let globals = &program.globals[..];
    let mut p = IrProgram::default();
    for fig in &program.figures {
        let bump = match &fig.bump {
            Some(fb) => {
                let f = lower::lower(
                    hir,
                    globals,
                    lower::Entry::Bump,
                    fb.routine,
                    Some(fb),
                    &fig.name,
                )?;
                p.bumps.push(f);
                Some(p.bumps.len() - 1)
            }
            None => None,
        };
        p.figures.push(IrFigure {
            name: fig.name.clone(),
            bump,
        });
    }
    if let Some(m) = hir.modifcoul {
        let mut v = Vec::with_capacity(p.figures.len());
        for fig in &program.figures {
            v.push(lower::lower(
                hir,
                globals,
                lower::Entry::Modifcoul,
                m,
                fig.bump.as_ref(),
                &fig.name,
            )?);
        }
        p.modifcoul = Some(v);
    }
    if let Some(fg) = hir.fog {
        p.fog = Some(lower::lower(hir, globals, lower::Entry::Fog, fg, None, "")?);
    }
    CompiledTextures::from_program(&p, opts)
}
