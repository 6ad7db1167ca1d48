//! The VM's common instructions on 256-bit AVX registers, for its AVX2 copy (vm.rs
//! `run_body::<true>`, compiled with `avx2` enabled). `wide::f32x8` on the baseline target is
//! two SSE halves, so each of its operations is two instructions (and two loads, two stores);
//! here one. Owns only the lane operations of those instructions; the batch, the registers and
//! the faults stay vm.rs's.
//!
//! Every operation is the IEEE operation `wide` performs on each half, so the bits are the
//! same: `+ − · /` and comparisons are single instructions in both (a comparison's
//! signalling flavour changes no result); `Neg` flips the sign bit, `Abs` clears it, `Not`,
//! `And`, `Or` and `Select` are bitwise as `wide`'s baseline code is (`Select` as its
//! `n ^ ((n ^ y) & mask)`, whatever the mask's bits); the multiply-add is a multiply then an
//! add (no FMA). `exp` is simd.rs's `exp_chunks_avx2`; `sin`, `cos` and Hasard simd256.rs's,
//! each one call per instruction over the chunks. Tested against the baseline copy (tests.rs,
//! `baseline_and_avx2_copies…`).
//! An instruction this file does not take, or a check that finds a fault, goes to vm.rs's own
//! code, which does the same work and reports the fault.

#![cfg(target_arch = "x86_64")]

use crate::ir::{BinOp, TernOp, UnOp};
use crate::vm::{CHUNKS, Inst, R};
use core::arch::x86_64::*;
use wide::f32x8;

/// Runs `insts[pc]` if it is one of the instructions taken here and returns the next
/// instruction's index, else `None` (nothing has been written then). A run of `CheckFinite`
/// with one mask (a function's checks of its inputs) is taken in one pass.
///
/// # Safety
/// The CPU must have AVX2 (the caller is compiled with it enabled); `pc < insts.len()`; `p`
/// is a register file valid for every register of `insts` times [`CHUNKS`] (vm.rs
/// `run_batch`'s checks), `n` ≤ [`CHUNKS`].
#[inline(always)]
pub(crate) unsafe fn step(
    insts: &[Inst],
    pc: usize,
    p: *mut f32x8,
    n: usize,
    konst: &impl Fn(R) -> bool,
) -> Option<usize> {
    let inst = &insts[pc];
    // Safety (every load and store): as vm.rs's `at`; f32x8 is 32 bytes aligned to 32.
    let at = |r: R, k: usize| unsafe { p.add(r as usize * CHUNKS + k).cast::<f32>() };
    let ld = |r: R, k: usize| unsafe { _mm256_load_ps(at(r, k)) };
    let st = |r: R, k: usize, v: __m256| unsafe { _mm256_store_ps(at(r, k), v) };
    // A full batch takes the loop of constant trip count (vm.rs `lanes!`).
    macro_rules! each {
        (|$k:ident| $body:expr) => {
            if n == CHUNKS {
                for $k in 0..CHUNKS {
                    $body;
                }
            } else {
                for $k in 0..n {
                    $body;
                }
            }
        };
    }
    macro_rules! un {
        ($d:expr, $a:expr, |$x:ident| $e:expr) => {{
            let (d, a) = ($d, $a);
            each!(|k| {
                let $x = ld(a, k);
                st(d, k, $e)
            })
        }};
    }
    // Constant registers (the same vector in every chunk) are loaded once, as vm.rs does.
    macro_rules! bin {
        ($d:expr, $a:expr, $b:expr, |$x:ident, $y:ident| $e:expr) => {{
            let (d, a, b) = ($d, $a, $b);
            if konst(b) {
                let $y = ld(b, 0);
                each!(|k| {
                    let $x = ld(a, k);
                    st(d, k, $e)
                })
            } else if konst(a) {
                let $x = ld(a, 0);
                each!(|k| {
                    let $y = ld(b, k);
                    st(d, k, $e)
                })
            } else {
                each!(|k| {
                    let $x = ld(a, k);
                    let $y = ld(b, k);
                    st(d, k, $e)
                })
            }
        }};
    }
    // Safety: AVX2 (the contract) for every intrinsic; `p` valid for `exp`'s chunks.
    unsafe {
        let sign = _mm256_set1_ps(-0.0);
        let ones = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
        match *inst {
            Inst::Copy { d, a } => un!(d, a, |x| x),
            Inst::Un { op, d, a } => match op {
                UnOp::Neg => un!(d, a, |x| _mm256_xor_ps(x, sign)),
                UnOp::Not => un!(d, a, |x| _mm256_xor_ps(x, ones)),
                UnOp::Abs => un!(d, a, |x| _mm256_andnot_ps(sign, x)),
                UnOp::Sqr => un!(d, a, |x| _mm256_mul_ps(x, x)),
                UnOp::Exp => crate::simd::exp_chunks_avx2(
                    p.add(a as usize * CHUNKS),
                    p.add(d as usize * CHUNKS),
                    n,
                ),
                UnOp::Sin => crate::simd256::sin_cos_chunks_avx2::<false>(
                    p.add(a as usize * CHUNKS),
                    p.add(d as usize * CHUNKS),
                    n,
                ),
                UnOp::Cos => crate::simd256::sin_cos_chunks_avx2::<true>(
                    p.add(a as usize * CHUNKS),
                    p.add(d as usize * CHUNKS),
                    n,
                ),
                _ => return None,
            },
            Inst::Bin { op, d, a, b } => match op {
                BinOp::Add => bin!(d, a, b, |x, y| _mm256_add_ps(x, y)),
                BinOp::Sub => bin!(d, a, b, |x, y| _mm256_sub_ps(x, y)),
                BinOp::Mul => bin!(d, a, b, |x, y| _mm256_mul_ps(x, y)),
                BinOp::Div => bin!(d, a, b, |x, y| _mm256_div_ps(x, y)),
                BinOp::And => bin!(d, a, b, |x, y| _mm256_and_ps(x, y)),
                BinOp::Or => bin!(d, a, b, |x, y| _mm256_or_ps(x, y)),
                BinOp::Lt => bin!(d, a, b, |x, y| _mm256_cmp_ps::<_CMP_LT_OS>(x, y)),
                BinOp::Le => bin!(d, a, b, |x, y| _mm256_cmp_ps::<_CMP_LE_OS>(x, y)),
                BinOp::Gt => bin!(d, a, b, |x, y| _mm256_cmp_ps::<_CMP_LT_OS>(y, x)),
                BinOp::Ge => bin!(d, a, b, |x, y| _mm256_cmp_ps::<_CMP_LE_OS>(y, x)),
                BinOp::Eq => bin!(d, a, b, |x, y| _mm256_cmp_ps::<_CMP_EQ_OQ>(x, y)),
                BinOp::Ne => bin!(d, a, b, |x, y| _mm256_cmp_ps::<_CMP_NEQ_UQ>(x, y)),
                _ => return None,
            },
            Inst::Tern { op, d, a, b, c } => match op {
                TernOp::MulAdd if konst(a) => {
                    let x = ld(a, 0);
                    each!(|k| st(d, k, _mm256_add_ps(_mm256_mul_ps(x, ld(b, k)), ld(c, k))))
                }
                TernOp::MulAdd => each!(|k| st(
                    d,
                    k,
                    _mm256_add_ps(_mm256_mul_ps(ld(a, k), ld(b, k)), ld(c, k))
                )),
                // wide's bit blend: n ^ ((n ^ y) & mask).
                TernOp::Select => each!(|k| {
                    let (m, y, z) = (ld(a, k), ld(b, k), ld(c, k));
                    st(
                        d,
                        k,
                        _mm256_xor_ps(z, _mm256_and_ps(_mm256_xor_ps(z, y), m)),
                    )
                }),
                _ => return None,
            },
            Inst::Hasard { d, x, y, z, rep } => crate::simd256::hasard_chunks_avx2(
                p.add(x as usize * CHUNKS),
                p.add(y as usize * CHUNKS),
                p.add(z as usize * CHUNKS),
                p.add(rep as usize * CHUNKS),
                konst(rep),
                p.add(d as usize * CHUNKS),
                n,
            ),
            Inst::SkipIfNone { mask, to } => {
                let mut acc = _mm256_setzero_ps();
                each!(|k| acc = _mm256_or_ps(acc, ld(mask, k)));
                // Any lane's sign bit, as wide's `any` (movemask) reads it.
                if _mm256_movemask_ps(acc) == 0 {
                    return Some(to as usize);
                }
            }
            Inst::CheckFinite { src, mask, .. } => {
                // A run of up to three checks with the same mask (a function's checks of its
                // inputs; a single check is the run of one) in one pass over the chunks: a lane
                // is bad when |v| < ∞ fails (NaN or an infinity) for any of them. A fault is
                // left to vm.rs, which runs the checks one by one from the first and reports
                // the first that fails, as without the fusion.
                let more = |j: usize| match insts.get(pc + j) {
                    Some(&Inst::CheckFinite { src, mask: m, .. }) if m == mask => Some(src),
                    _ => None,
                };
                let (src2, src3, next) = match more(1) {
                    None => (src, src, pc + 1),
                    Some(s2) => match more(2) {
                        None => (s2, s2, pc + 2),
                        Some(s3) => (s2, s3, pc + 3),
                    },
                };
                let bad = match next - pc {
                    1 => finite_run(p, n, [src], mask),
                    2 => finite_run(p, n, [src, src2], mask),
                    _ => finite_run(p, n, [src, src2, src3], mask),
                };
                if bad {
                    return None;
                }
                return Some(next);
            }
            _ => return None,
        }
    }
    Some(pc + 1)
}

/// Whether some lane of `srcs` (a run of `CheckFinite` with one `mask`) is NaN or infinite
/// where `mask` is set (every lane for `None`): |v| < ∞ fails. One loop for runs of one, two
/// or three registers, each register read once a chunk, the mask's case chosen outside it; a
/// full batch takes the loop of constant trip count (vm.rs `lanes!`).
///
/// # Safety
/// As [`step`].
#[inline(always)]
unsafe fn finite_run<const N: usize>(
    p: *mut f32x8,
    n: usize,
    srcs: [R; N],
    mask: Option<R>,
) -> bool {
    // Safety (every load): as vm.rs's `at`; f32x8 is 32 bytes aligned to 32. AVX2: the
    // caller's contract. Macros, not closures: a closure is compiled on its own, without the
    // caller's AVX2.
    unsafe {
        macro_rules! ld {
            ($r:expr, $k:expr) => {
                _mm256_load_ps(p.add($r as usize * CHUNKS + $k).cast::<f32>())
            };
        }
        let (sign, inf) = (_mm256_set1_ps(-0.0), _mm256_set1_ps(f32::INFINITY));
        macro_rules! bad {
            ($k:expr) => {{
                let mut b = _mm256_setzero_ps();
                for &r in &srcs {
                    let v = _mm256_andnot_ps(sign, ld!(r, $k));
                    b = _mm256_or_ps(b, _mm256_cmp_ps::<_CMP_NLT_UQ>(v, inf));
                }
                b
            }};
        }
        macro_rules! scan {
            ($n:expr) => {{
                let mut acc = _mm256_setzero_ps();
                match mask {
                    Some(m) => {
                        for k in 0..$n {
                            acc = _mm256_or_ps(acc, _mm256_and_ps(bad!(k), ld!(m, k)));
                        }
                    }
                    None => {
                        for k in 0..$n {
                            acc = _mm256_or_ps(acc, bad!(k));
                        }
                    }
                }
                acc
            }};
        }
        let acc = if n == CHUNKS { scan!(CHUNKS) } else { scan!(n) };
        _mm256_movemask_ps(acc) != 0
    }
}

#[cfg(test)]
mod tests {
    use crate::vm::{self, CHUNKS, CodeParts, Inst, Isa};
    use soltex_syntax::Span;
    use wide::f32x8;

    /// Registers 0–2 checked, 3 and 4 masks; `insts` over them.
    fn code(insts: Vec<Inst>) -> vm::Code {
        vm::Code::new(CodeParts {
            name: "checks".into(),
            insts,
            nregs: 5,
            consts: vec![],
            inputs: vec![0, 1, 2, 3, 4],
            outputs: vec![0],
            is_const: vec![false; 5],
            inputs_needed: vec![true; 5],
            outputs_written: vec![false],
            iter_reg: None,
            locs: vec![Span::default(); 4],
            loop_limit: 10,
        })
        .unwrap()
    }

    fn check(src: u32, mask: Option<u32>, loc: u32) -> Inst {
        Inst::CheckFinite { src, mask, loc }
    }

    /// Runs of `CheckFinite` (taken in one pass in the AVX2 copy) fault as the baseline copy's
    /// one-by-one checks do: the same check (its location), the same first lane, for a bad
    /// value in any register, lane and chunk, masked in or out, on full and short batches.
    #[test]
    fn fused_finite_checks_fault_as_the_baseline() {
        if Isa::detect() != Isa::Avx2 {
            return; // Nothing to compare on this CPU.
        }
        let programs = [
            vec![check(0, None, 0), check(1, None, 1), check(2, None, 2)],
            vec![check(0, None, 0), check(1, None, 1)],
            vec![
                check(2, Some(3), 0),
                check(0, Some(3), 1),
                check(1, Some(3), 2),
            ],
            // Different masks: not one run.
            vec![
                check(0, Some(3), 0),
                check(1, Some(4), 1),
                check(2, Some(4), 2),
            ],
            vec![check(1, None, 0), check(2, Some(4), 1), check(0, None, 3)],
        ];
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
        let mut faults = 0;
        for insts in programs {
            let c = code(insts);
            for nchunks in [CHUNKS, 3] {
                for (case, &(reg, at)) in [(0, 5), (1, 0), (2, 63), (1, 17), (2, 30), (0, 9)]
                    .iter()
                    .enumerate()
                {
                    let mut regs = vec![f32x8::splat(0.5); c.file_len()];
                    let flat: &mut [f32] = bytemuck::cast_slice_mut(&mut regs);
                    // Mask 3 set on even lanes, mask 4 on lanes ≥ 20.
                    for i in 0..vm::BATCH {
                        let on = |b: bool| if b { f32::from_bits(u32::MAX) } else { 0.0 };
                        flat[3 * vm::BATCH + i] = on(i % 2 == 0);
                        flat[4 * vm::BATCH + i] = on(i >= 20);
                    }
                    flat[reg * vm::BATCH + at] = bad[case % 3];
                    // In odd cases a second bad value in another register (the first
                    // failing check still wins); in the others the bad value is alone.
                    if case % 2 == 1 {
                        flat[((reg + 1) % 3) * vm::BATCH + (at + 7) % vm::BATCH] = f32::NAN;
                    }
                    let run = |isa| {
                        let mut r = regs.clone();
                        vm::run_batch(&c, &mut r, nchunks, isa)
                    };
                    let want = run(Isa::Baseline);
                    faults += usize::from(want.is_err());
                    assert_eq!(run(Isa::Avx2), want, "{:?} {nchunks} {reg} {at}", c.insts);
                }
            }
            let mut regs = vec![f32x8::splat(0.5); c.file_len()];
            assert_eq!(vm::run_batch(&c, &mut regs, CHUNKS, Isa::Avx2), Ok(()));
        }
        assert!(faults > 30, "{faults} faulting cases");
    }
}
