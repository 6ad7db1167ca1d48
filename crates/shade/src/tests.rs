//! Unit tests of the whole compile → run path on hand-written IR: every op against the scalar
//! f64 meaning of the IR (`ir::eval`), divergent control flow under masks, located faults, and
//! the texshade differential tests of the orange bump and the table wood against plain f64
//! Rust. Owns no production code.

use crate::ir::*;
use crate::texshade::*;
use crate::*;
use glam::Vec3;
use soltex_syntax::{SourceMap, Span};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f32 {
        (lo + (hi - lo) * self.next()) as f32
    }
}

fn opts() -> Options {
    Options::default()
}

/// Runs `f` compiled over `pts` (one Vec of inputs per point) and compares every output with
/// `ir::eval` in f64 (inputs rounded to f32 first). Returns the worst error, measured as
/// |a − b| / max(1, |b|).
fn compare_with_eval(f: &Function, name: &str, pts: &[Vec<f32>]) -> f64 {
    let k = Kernel::compile(f, name, &opts()).unwrap_or_else(|e| panic!("{e}"));
    let nin = f.inputs.len();
    let cols: Vec<Vec<f32>> = (0..nin)
        .map(|j| pts.iter().map(|p| p[j]).collect())
        .collect();
    let ins: Vec<&[f32]> = cols.iter().map(|c| c.as_slice()).collect();
    let mut outs: Vec<Vec<f32>> = vec![vec![0.0; pts.len()]; f.outputs.len()];
    {
        let mut o: Vec<&mut [f32]> = outs.iter_mut().map(|c| c.as_mut_slice()).collect();
        k.run_soa(&ins, &mut o).unwrap_or_else(|e| panic!("{e}"));
    }
    let mut worst = 0.0f64;
    for (i, p) in pts.iter().enumerate() {
        let imm: Vec<Imm> = f
            .inputs
            .iter()
            .zip(p)
            .map(|(r, v)| match f.ty(*r) {
                Ty::Bool => Imm::Bool(*v != 0.0),
                Ty::Int => Imm::Int(*v as i64),
                _ => Imm::Real(f64::from(*v)),
            })
            .collect();
        let r = eval(f, &imm, name, 10_000).unwrap_or_else(|e| panic!("{e:?}"));
        for (j, rv) in r.iter().enumerate() {
            let got = outs[j][i];
            let want = rv.as_f64();
            let got = if f.ty(f.outputs[j]) == Ty::Bool {
                f64::from(u8::from(got.to_bits() != 0))
            } else {
                f64::from(got)
            };
            let e = (got - want).abs() / want.abs().max(1.0);
            assert!(
                e.is_finite(),
                "output {j} at point {i} {p:?}: {got} vs {want}"
            );
            worst = worst.max(e);
        }
    }
    worst
}

/// A function `out := op(inputs…)` with `n` real inputs.
fn one_op(op: impl FnOnce(&[Reg]) -> Op, n: usize, out_ty: Ty) -> Function {
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let ins: Vec<Reg> = (0..n)
        .map(|i| b.input(Ty::Real, &format!("a{i}")))
        .collect();
    let out = b.var(out_ty, "out");
    b.emit(out, op(&ins), l);
    b.output(out);
    b.finish().unwrap()
}

fn points(n: usize, dims: usize, lo: f64, hi: f64, seed: u64) -> Vec<Vec<f32>> {
    let mut g = Lcg(seed);
    (0..n)
        .map(|_| (0..dims).map(|_| g.range(lo, hi)).collect())
        .collect()
}

#[test]
fn every_unary_op_matches_f64() {
    use UnOp::*;
    // (op, range, tolerance): the simd.rs accuracy plus the f32 rounding of the input.
    let cases = [
        (Neg, -100.0, 100.0, 0.0),
        (Abs, -100.0, 100.0, 0.0),
        (Sqr, -100.0, 100.0, 1e-7),
        (Sqrt, 0.0, 1e4, 1e-7),
        (Sin, -100.0, 100.0, 7e-6),
        (Cos, -100.0, 100.0, 7e-6),
        (Tan, -1.5, 1.5, 2e-6),
        (Atan, -100.0, 100.0, 3e-7),
        (Exp, -20.0, 20.0, 5e-7),
        (Ln, 1e-3, 1e4, 3e-7),
        (Log10, 1e-3, 1e4, 3e-7),
        (Floor, -100.0, 100.0, 0.0),
        (Ceil, -100.0, 100.0, 0.0),
        (Trunc, -100.0, 100.0, 0.0),
        (Round, -100.0, 100.0, 0.0),
        (Frac, -100.0, 100.0, 1e-6),
    ];
    for (u, lo, hi, tol) in cases {
        let ty = if matches!(u, Floor | Ceil | Trunc | Round) {
            Ty::Int
        } else {
            Ty::Real
        };
        let f = one_op(|r| Op::Un(u, r[0].into()), 1, ty);
        let e = compare_with_eval(&f, "", &points(300, 1, lo, hi, 3));
        assert!(e <= tol, "{u:?}: {e:e} > {tol:e}");
    }
    let not = one_op(|r| Op::Un(UnOp::Not, Operand::Reg(r[0])), 1, Ty::Bool);
    // Not of a real register is meaningless; test it through a comparison instead below.
    let _ = not;
}

#[test]
fn every_binary_and_ternary_op_matches_f64() {
    use BinOp::*;
    let cases = [
        (Add, 1.2e-7),
        (Sub, 1.2e-7),
        (Mul, 1e-7),
        (Div, 1e-7),
        (Min, 0.0),
        (Max, 0.0),
        (Atan2, 4e-7),
        (Lt, 0.0),
        (Le, 0.0),
        (Gt, 0.0),
        (Ge, 0.0),
        (Eq, 0.0),
        (Ne, 0.0),
    ];
    for (o, tol) in cases {
        let ty = if matches!(o, Lt | Le | Gt | Ge | Eq | Ne) {
            Ty::Bool
        } else {
            Ty::Real
        };
        let f = one_op(|r| Op::Bin(o, r[0].into(), r[1].into()), 2, ty);
        let mut pts = points(300, 2, -10.0, 10.0, 9);
        pts.push(vec![2.5, 2.5]); // equality
        let e = compare_with_eval(&f, "", &pts);
        assert!(e <= tol, "{o:?}: {e:e} > {tol:e}");
    }
    let pow = one_op(|r| Op::Bin(Pow, r[0].into(), r[1].into()), 2, Ty::Real);
    let pts: Vec<Vec<f32>> = points(300, 2, 0.0, 1.0, 4)
        .into_iter()
        .map(|p| vec![1e-3 + p[0] * 20.0, p[1] * 6.0 - 3.0])
        .collect();
    assert!(compare_with_eval(&pow, "", &pts) <= 3e-6);
    // Integer div and mod on integral inputs.
    for o in [IDiv, Mod] {
        let f = one_op(|r| Op::Bin(o, r[0].into(), r[1].into()), 2, Ty::Int);
        let pts: Vec<Vec<f32>> = points(300, 2, -50.0, 50.0, 5)
            .into_iter()
            .map(|p| {
                vec![
                    p[0].trunc(),
                    if p[1].trunc() == 0.0 {
                        3.0
                    } else {
                        p[1].trunc()
                    },
                ]
            })
            .collect();
        assert_eq!(compare_with_eval(&f, "", &pts), 0.0, "{o:?}");
    }
    // And / Or / Not over comparison masks; Select.
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let (x, y) = (b.input(Ty::Real, "x"), b.input(Ty::Real, "y"));
    let p = b.bin(BinOp::Gt, x, Operand::real(0.0), l);
    let q = b.bin(BinOp::Lt, y, Operand::real(1.0), l);
    let a = b.bin(BinOp::And, p.clone(), q.clone(), l);
    let o = b.bin(BinOp::Or, p, q, l);
    let na = b.un(UnOp::Not, a.clone(), l);
    let s = b.val(Op::Tern(TernOp::Select, o.clone(), x.into(), y.into()), l);
    let outs = [
        b.var(Ty::Bool, "a"),
        b.var(Ty::Bool, "o"),
        b.var(Ty::Bool, "na"),
        b.var(Ty::Real, "s"),
    ];
    for (r, v) in outs.iter().zip([a, o, na, s]) {
        b.assign(*r, v, l);
        b.output(*r);
    }
    let f = b.finish().unwrap();
    assert_eq!(
        compare_with_eval(&f, "", &points(300, 2, -3.0, 3.0, 6)),
        0.0
    );
    // Ternaries.
    for (t, lo, hi, tol) in [
        (TernOp::Clamp, -5.0, 5.0, 0.0),
        (TernOp::Mix, -5.0, 5.0, 1e-6),
        (TernOp::Smoothstep, -5.0, 5.0, 1e-6),
    ] {
        let f = match t {
            TernOp::Smoothstep | TernOp::Clamp => one_op(
                |r| Op::Tern(t, r[0].into(), Operand::real(-1.0), Operand::real(2.0)),
                1,
                Ty::Real,
            ),
            _ => one_op(
                |r| Op::Tern(t, r[0].into(), r[1].into(), r[2].into()),
                3,
                Ty::Real,
            ),
        };
        let f = if t == TernOp::Smoothstep {
            one_op(
                |r| Op::Tern(t, Operand::real(-1.0), Operand::real(2.0), r[0].into()),
                1,
                Ty::Real,
            )
        } else {
            f
        };
        let e = compare_with_eval(&f, "", &points(300, 3, lo, hi, 8));
        assert!(e <= tol, "{t:?}: {e:e}");
    }
}

#[test]
fn noise_ops_match_f64() {
    for (nf, a3, a4, tol) in [
        (NoiseFn::Hasard, Operand::real(2.0), Operand::int(0), 2e-6),
        (NoiseFn::Noise, Operand::int(4), Operand::int(0), 3e-6),
        (NoiseFn::Fbm, Operand::int(5), Operand::int(0), 5e-6),
        (NoiseFn::Turbulence, Operand::int(5), Operand::int(2), 5e-6),
    ] {
        let f = one_op(
            |r| {
                Op::Noise(
                    nf,
                    Box::new([
                        r[0].into(),
                        r[1].into(),
                        r[2].into(),
                        a3.clone(),
                        a4.clone(),
                    ]),
                )
            },
            3,
            Ty::Real,
        );
        // Hasard: keep away from cell faces (see simd::hasard).
        let pts: Vec<Vec<f32>> = (0..400)
            .map(|i| {
                let c = |k: usize| ((i * 7 + k * 13) % 64) as f32 / 64.0 + 0.37 / 64.0 - 0.5;
                vec![c(0) * 3.0, c(1) * 3.0, c(2) * 3.0]
            })
            .collect();
        let e = compare_with_eval(&f, "", &pts);
        assert!(e <= tol, "{nf:?}: {e:e}");
    }
}

/// v := 0; if x > 0.5 then v := sin(x) else v := cos(x)*2;
/// while v < y do v := v*2 + 0.1;  (divergent trip counts)
/// repeat v := v - 0.25 until v < x;
/// for i := 1 to round(y) do v := v + i   (bounds not constant: a real loop)
fn divergent() -> Function {
    let mut b = Builder::new("div", Span::default());
    let l = b.loc(Span::default());
    let (x, y) = (b.input(Ty::Real, "x"), b.input(Ty::Real, "y"));
    let v = b.var(Ty::Real, "v");
    let i = b.var(Ty::Int, "i");
    let c = b.bin(BinOp::Gt, x, Operand::real(0.5), l);
    b.if_(
        c,
        l,
        |b| {
            let s = b.un(UnOp::Sin, x, l);
            b.assign(v, s, l);
        },
        |b| {
            let s = b.un(UnOp::Cos, x, l);
            let s = b.bin(BinOp::Mul, s, Operand::real(2.0), l);
            b.assign(v, s, l);
        },
    );
    b.while_(
        l,
        |b| b.bin(BinOp::Lt, v, y, l),
        |b| {
            let d = b.bin(BinOp::Mul, v, Operand::real(2.0), l);
            let d = b.bin(BinOp::Add, d, Operand::real(0.1), l);
            b.assign(v, d, l);
        },
    );
    b.repeat(
        l,
        |b| {
            let d = b.bin(BinOp::Sub, v, Operand::real(0.25), l);
            b.assign(v, d, l);
        },
        |b| b.bin(BinOp::Lt, v, x, l),
    );
    let hi = b.un(UnOp::Round, y, l);
    b.for_(i, Operand::int(1), hi, false, l, |b| {
        let d = b.bin(BinOp::Add, v, i, l);
        b.assign(v, d, l);
    });
    b.output(v);
    b.finish().unwrap()
}

#[test]
fn divergent_if_while_repeat_for_under_masks() {
    let f = divergent();
    // Many batch sizes, including a partial chunk and more than one batch.
    for n in [1usize, 7, 13, 128, 300] {
        let pts = points(n, 2, 0.0, 1.0, n as u64)
            .into_iter()
            .map(|p| vec![p[0], p[1] * 40.0])
            .collect::<Vec<_>>();
        let e = compare_with_eval(&f, "", &pts);
        assert!(e <= 1e-5, "n = {n}: {e:e}");
    }
}

#[test]
fn then_side_does_not_clobber_what_the_else_side_reads() {
    // v := x; if x > 0.5 then begin v := 2; out := v end else out := v + 1
    // (v is dead after the if, but the else-side, generated after the then-side, reads it.)
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let x = b.input(Ty::Real, "x");
    let (v, out) = (b.var(Ty::Real, "v"), b.var(Ty::Real, "out"));
    let s = b.un(UnOp::Sin, x, l);
    b.assign(v, s, l);
    let c = b.bin(BinOp::Gt, x, Operand::real(0.5), l);
    b.if_(
        c,
        l,
        |b| {
            b.assign(v, Operand::real(2.0), l);
            let w = b.bin(BinOp::Mul, v, x, l);
            b.assign(out, w, l);
        },
        |b| {
            let w = b.bin(BinOp::Add, v, Operand::real(1.0), l);
            b.assign(out, w, l);
        },
    );
    b.output(out);
    let f = b.finish().unwrap();
    assert!(compare_with_eval(&f, "", &points(100, 1, 0.0, 1.0, 12)) <= 1e-6);
}

#[test]
fn loop_inside_a_branch_with_region_local_variables() {
    // if x > 0.3 then begin s := 0; i := 0; while i < y do begin s := s + x; i := i + 1 end;
    //   out := s end else out := -1
    // (s and i are dead after the if: their writes need no select, except s inside the loop,
    // which lanes that already left must keep).
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let (x, y) = (b.input(Ty::Real, "x"), b.input(Ty::Real, "y"));
    let (s, i, out) = (
        b.var(Ty::Real, "s"),
        b.var(Ty::Real, "i"),
        b.var(Ty::Real, "out"),
    );
    let c = b.bin(BinOp::Gt, x, Operand::real(0.3), l);
    b.if_(
        c,
        l,
        |b| {
            b.assign(s, Operand::real(0.0), l);
            b.assign(i, Operand::real(0.0), l);
            b.while_(
                l,
                |b| b.bin(BinOp::Lt, i, y, l),
                |b| {
                    let t = b.bin(BinOp::Add, s, x, l);
                    b.assign(s, t, l);
                    let t = b.bin(BinOp::Add, i, Operand::real(1.0), l);
                    b.assign(i, t, l);
                },
            );
            b.assign(out, s, l);
        },
        |b| b.assign(out, Operand::real(-1.0), l),
    );
    b.output(out);
    let f = b.finish().unwrap();
    let pts: Vec<Vec<f32>> = points(200, 2, 0.0, 1.0, 21)
        .into_iter()
        .map(|p| vec![p[0], (p[1] * 12.0).floor()])
        .collect();
    assert!(compare_with_eval(&f, "", &pts) <= 1e-6);
}

#[test]
fn loop_limit_fault_is_located() {
    // while x < 10 do x := x * 1  — never ends on lanes with x < 10.
    let mut sources = SourceMap::new();
    let text =
        "\n\nfunction bump(x, y, z: real): real;\nbegin\n  while x < 10 do x := x * 1;\nend;\n";
    let file = sources.add("scene.stx", text);
    let at = |s: &str| {
        let i = text.find(s).unwrap();
        Span::new(file, i, i + s.len())
    };
    let mut b = Builder::new("BUMP", at("function"));
    let l = b.loc(at("while x < 10"));
    let x = b.input(Ty::Real, "x");
    let _y = b.input(Ty::Real, "y");
    let _z = b.input(Ty::Real, "z");
    let v = b.var(Ty::Real, "v");
    b.assign(v, x, l);
    b.while_(
        l,
        |b| b.bin(BinOp::Lt, v, Operand::real(10.0), l),
        |b| {
            let d = b.bin(BinOp::Mul, v, Operand::real(1.0001), l);
            let d = b.bin(BinOp::Sub, d, Operand::real(0.0001), l);
            b.assign(v, d, l);
        },
    );
    b.output(v);
    let f = b.finish().unwrap();
    let k = Kernel::compile(&f, "", &opts()).unwrap();
    let xs = [20.0f32, 30.0, 1.0, 40.0];
    let zero = [0.0f32; 4];
    let mut out = [0.0f32; 4];
    let err = k
        .run_soa(&[&xs, &zero, &zero], &mut [&mut out])
        .unwrap_err();
    // A fault is data: the span it happened at; rendered only when shown.
    assert_eq!(err.diagnostic().primary_span(), Some(at("while x < 10")));
    let shown = soltex_syntax::diag::render(&sources, err.diagnostic(), false);
    assert!(
        shown.starts_with("scene.stx:5:3: error: the loop limit of 10000 iterations was passed"),
        "{shown}"
    );
    assert!(shown.contains("while x < 10"), "{shown}");
    // Lanes that all leave the loop run fine.
    let xs = [20.0f32, 30.0, 11.0, 40.0];
    k.run_soa(&[&xs, &zero, &zero], &mut [&mut out]).unwrap();
    assert_eq!(out, xs);
}

#[test]
fn division_by_zero_is_located_and_masked() {
    // v := 1 / x;   and, guarded:   if x <> 0 then w := 1 / x
    let mut sources = SourceMap::new();
    let text = "function bump(x, y, z: real): real;\nbegin\n\n  bump := 1 / x;\nend;\n";
    let file = sources.add("scene.stx", text);
    let build = |guarded: bool| {
        let mut b = Builder::new("BUMP", Span::new(file, 0, 8));
        let l = b.loc(Span::new(
            file,
            text.find("1 / x").unwrap(),
            text.find(";\nend").unwrap(),
        ));
        let x = b.input(Ty::Real, "x");
        let v = b.var(Ty::Real, "v");
        if guarded {
            let c = b.bin(BinOp::Ne, x, Operand::real(0.0), l);
            b.if_(
                c,
                l,
                |b| {
                    let d = b.bin(BinOp::Div, Operand::real(1.0), x, l);
                    b.assign(v, d, l);
                },
                |_| {},
            );
        } else {
            let d = b.bin(BinOp::Div, Operand::real(1.0), x, l);
            b.assign(v, d, l);
        }
        b.output(v);
        b.finish().unwrap()
    };
    let xs = [2.0f32, 4.0, 0.0, 8.0, 1.0];
    let mut out = [0.0f32; 5];
    let e = Kernel::compile(&build(false), "", &opts())
        .unwrap()
        .run_soa(&[&xs], &mut [&mut out])
        .unwrap_err();
    let shown = soltex_syntax::diag::render(&sources, e.diagnostic(), false);
    assert!(
        shown.starts_with("scene.stx:4:11: error: division by zero"),
        "{shown}"
    );
    Kernel::compile(&build(true), "", &opts())
        .unwrap()
        .run_soa(&[&xs], &mut [&mut out])
        .unwrap();
    assert_eq!(out, [0.5, 0.25, 0.0, 0.125, 1.0]);
}

#[test]
fn nan_reaching_an_output_is_an_error() {
    let f = one_op(|r| Op::Un(UnOp::Sqrt, r[0].into()), 1, Ty::Real);
    let k = Kernel::compile(&f, "", &opts()).unwrap();
    let mut out = [0.0f32; 3];
    let e = k
        .run_soa(&[&[1.0, -1.0, 4.0]], &mut [&mut out])
        .unwrap_err();
    assert!(e.message().contains("gave NaN"), "{e}");
}

fn program(bump: Function, names: &[&str]) -> IrProgram {
    IrProgram {
        figures: names
            .iter()
            .map(|n| IrFigure {
                name: n.to_string(),
                bump: Some(0),
            })
            .collect(),
        bumps: vec![bump],
        modifcoul: None,
        fog: None,
    }
}

/// Orange bump: compiled vs f64 Rust over a 32³ grid of [0,1]³. Epsilon 2e-5: the sine's
/// argument reaches 2π·12.4 ≈ 78, where f32 rounding of the argument alone is ≈ 5e-6.
#[test]
fn differential_orange_bump() {
    let tex = CompiledTextures::from_program(&program(orange_ir(), &["ORANGE"]), &opts()).unwrap();
    let pts = grid(32, Vec3::ZERO, Vec3::ONE);
    let got = eval_bump(&tex, 0, &pts).unwrap();
    let want: Vec<f64> = pts
        .iter()
        .map(|p| orange_f64(p.x.into(), p.y.into(), p.z.into()))
        .collect();
    let (e, i) = max_err(&got, &want);
    assert!(e <= 2e-5, "orange: {e:e} at {:?}", pts[i]);
    // The hand-written benchmark versions agree too.
    let mut w = vec![0.0; pts.len()];
    orange_wide(&pts, &mut w);
    assert!(max_err(&w, &want).0 <= 2e-5);
    orange_scalar(&pts, &mut w);
    assert!(max_err(&w, &want).0 <= 2e-5);
    let mut a = vec![0.0; pts.len()];
    orange_wide_avx2(&pts, &mut a);
    orange_wide(&pts, &mut w);
    assert_eq!(a, w, "the AVX2 copy of the hand-written orange");
    // 2π is folded once; one sin, one cos, one hasard remain.
    let k = tex.bump_kernel(0).unwrap().code();
    let count = |p: &dyn Fn(&vm::Inst) -> bool| k.insts.iter().filter(|i| p(i)).count();
    assert_eq!(
        count(&|i| matches!(i, vm::Inst::Un { op: UnOp::Sin, .. })),
        1
    );
    assert_eq!(count(&|i| matches!(i, vm::Inst::Hasard { .. })), 1);
}

/// The structure-of-arrays entry (the renderer's) gives the same bits as the `&[Vec3]` one,
/// for spans that end inside a batch and inside a chunk, and writes only `out.len()` values.
#[test]
fn bump_soa_is_bump() {
    let tex = CompiledTextures::from_program(&program(orange_ir(), &["ORANGE"]), &opts()).unwrap();
    let pts = grid(9, Vec3::ZERO, Vec3::ONE);
    for n in [1, 7, 8, 63, 64, 65, 200, pts.len()] {
        let t = &pts[..n];
        let mut a = vec![0.0; n];
        tex.bump(0, t, &mut a).unwrap();
        let col = |j: usize| t.iter().map(|p| p[j]).chain([9.0; 3]).collect::<Vec<f32>>();
        let mut b = vec![f32::NAN; n + 3];
        tex.bump_soa(0, &col(0), &col(1), &col(2), &mut b[..n])
            .unwrap();
        assert_eq!(
            a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b[..n].iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "{n} points"
        );
        assert!(b[n..].iter().all(|x| x.is_nan()));
    }
    // No height function: heights of 0, as through `bump`.
    let mut z = vec![1.0; 5];
    tex.bump_soa(7, &[0.5; 5], &[0.5; 5], &[0.5; 5], &mut z)
        .unwrap();
    assert_eq!(z, vec![0.0; 5]);
}

/// Table wood (photo 35): compiled MODIFCOUL vs f64 Rust over a 64² grid of the table top, and
/// untouched colour on other figures and below y = 0.99. Epsilon 1e-5 on the colour (f32 sines
/// of arguments up to 4·8π + 8 ≈ 109).
#[test]
fn differential_table_wood() {
    let wood = wood_ir(&PHOTO35);
    let names = ["VASE", "TABLE"];
    let p = IrProgram {
        figures: names
            .iter()
            .map(|n| IrFigure {
                name: n.to_string(),
                bump: None,
            })
            .collect(),
        bumps: vec![],
        modifcoul: Some(vec![wood.clone(), wood]),
        fog: None,
    };
    let tex = CompiledTextures::from_program(&p, &opts()).unwrap();
    let mut io = table_top(64);
    // A few points below the top: unchanged.
    for f in io.iter_mut().step_by(17) {
        f.old_coord.y = 0.5;
    }
    let orig = io.clone();
    tex.modifcoul(1, &mut io).unwrap();
    let mut worst = 0.0f64;
    for (a, o) in io.iter().zip(&orig) {
        let t = o.old_coord;
        match wood_tt_f64(t.x.into(), t.y.into(), t.z.into(), &PHOTO35) {
            None => assert_eq!(a.color, o.color),
            Some(tt) => {
                for c in 0..3 {
                    let want = tt * f64::from(o.color[c]);
                    worst = worst.max((f64::from(a.color[c]) - want).abs());
                }
            }
        }
    }
    assert!(worst <= 1e-5, "wood: {worst:e}");
    // Another figure: MODIFCOUL does nothing, and compiles to (almost) nothing.
    let mut io2 = orig.clone();
    tex.modifcoul(0, &mut io2).unwrap();
    assert_eq!(io2, orig);
    let vase = tex.modifcoul_kernel(0).unwrap().code();
    assert!(
        !vase
            .insts
            .iter()
            .any(|i| matches!(i, vm::Inst::Un { op: UnOp::Sin, .. }))
    );
    // CSE + unrolling: 12 sines in the source loop become 8 (STACK.md).
    let table = tex.modifcoul_kernel(1).unwrap().code();
    let sines = table
        .insts
        .iter()
        .filter(|i| matches!(i, vm::Inst::Un { op: UnOp::Sin, .. }))
        .count();
    assert_eq!(sines, 8);
    // Hand-written versions agree.
    let mut w = orig.clone();
    wood_wide(&mut w, &PHOTO35);
    let mut s = orig.clone();
    wood_scalar(&mut s, &PHOTO35);
    for ((a, b), c) in w.iter().zip(&s).zip(&io) {
        assert!((a.color - c.color).abs().max_element() <= 2e-5);
        assert!((b.color - c.color).abs().max_element() <= 2e-5);
    }
    let mut a = orig.clone();
    wood_wide_avx2(&mut a, &PHOTO35);
    assert_eq!(a, w, "the AVX2 copy of the hand-written wood");
}

#[test]
fn baseline_and_avx2_copies_give_the_same_bits() {
    let f = divergent();
    let pts = points(200, 2, 0.0, 1.0, 77);
    let xs: Vec<f32> = pts.iter().map(|p| p[0]).collect();
    let ys: Vec<f32> = pts.iter().map(|p| p[1] * 30.0).collect();
    let mut a = vec![0.0; 200];
    let mut b = vec![0.0; 200];
    let k = Kernel::compile(&f, "", &opts()).unwrap();
    k.with_isa(vm::Isa::Baseline)
        .run_soa(&[&xs, &ys], &mut [&mut a])
        .unwrap();
    let k = Kernel::compile(&f, "", &opts()).unwrap();
    k.with_isa(vm::Isa::Avx2)
        .run_soa(&[&xs, &ys], &mut [&mut b])
        .unwrap();
    // The same operations in the same order: the same bits.
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.to_bits(), y.to_bits(), "{x} {y}");
    }
    // And on the two benchmark functions (Hasard's gathers, floors, sines).
    let orange = |isa| {
        let o = Options { isa, ..opts() };
        let tex = CompiledTextures::from_program(&program(orange_ir(), &["ORANGE"]), &o).unwrap();
        let pts = grid(17, Vec3::splat(-0.3), Vec3::splat(1.7));
        eval_bump(&tex, 0, &pts).unwrap()
    };
    assert_eq!(
        orange(vm::Isa::Baseline)
            .iter()
            .map(|h| h.to_bits())
            .collect::<Vec<_>>(),
        orange(vm::Isa::Avx2)
            .iter()
            .map(|h| h.to_bits())
            .collect::<Vec<_>>()
    );
    let wood = |isa| {
        let o = Options { isa, ..opts() };
        let p = IrProgram {
            figures: vec![IrFigure {
                name: "TABLE".into(),
                bump: None,
            }],
            bumps: vec![],
            modifcoul: Some(vec![wood_ir(&PHOTO35)]),
            fog: None,
        };
        let tex = CompiledTextures::from_program(&p, &o).unwrap();
        let mut io = table_top(40);
        tex.modifcoul(0, &mut io).unwrap();
        io.iter()
            .map(|f| f.color.to_array().map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(wood(vm::Isa::Baseline), wood(vm::Isa::Avx2));
    // Every instruction vm256.rs runs on 256-bit registers, on values that reach exp's
    // underflow and overflow edges, in a full and a partial batch.
    let mut b = Builder::new("all256", Span::default());
    let l = b.loc(Span::default());
    let (x, y) = (b.input(Ty::Real, "x"), b.input(Ty::Real, "y"));
    let v = b.var(Ty::Real, "v");
    let nx = b.un(UnOp::Neg, x, l);
    let ax = b.un(UnOp::Abs, nx, l);
    let sq = b.un(UnOp::Sqr, y, l);
    let q = b.bin(BinOp::Div, ax, Operand::real(3.0), l);
    let t = b.bin(BinOp::Mul, q, sq, l);
    let t = b.bin(BinOp::Add, t, x, l);
    let t = b.bin(BinOp::Sub, t, Operand::real(60.0), l);
    let e = b.un(UnOp::Exp, t, l);
    b.assign(v, e, l);
    let c1 = b.bin(BinOp::Le, x, y, l);
    let c2 = b.bin(BinOp::Ge, x, Operand::real(0.5), l);
    let c3 = b.bin(BinOp::Ne, y, Operand::real(1.0), l);
    let c4 = b.bin(BinOp::Eq, x, Operand::real(0.25), l);
    let c = b.bin(BinOp::And, c1, c2, l);
    let c = b.bin(BinOp::Or, c, c4, l);
    let c = b.un(UnOp::Not, c, l);
    let c = b.bin(BinOp::And, c, c3, l);
    b.if_(
        c,
        l,
        |b| {
            let w = b.bin(BinOp::Mul, v, Operand::real(0.5), l);
            let w = b.bin(BinOp::Add, w, y, l);
            b.assign(v, w, l);
        },
        |_| {},
    );
    b.output(v);
    let f = b.finish().unwrap();
    for n in [64usize, 203] {
        let pts = points(n, 2, 0.0, 1.0, 5);
        let xs: Vec<f32> = pts.iter().map(|p| p[0] * 90.0 - 45.0).collect();
        // exp's argument spans −105..45: zero, subnormal and normal results.
        let ys: Vec<f32> = pts.iter().map(|p| p[1] * 4.0 - 2.0).collect();
        let run = |isa| {
            let mut out = vec![0.0; n];
            let k = Kernel::compile(&f, "", &opts()).unwrap().with_isa(isa);
            k.run_soa(&[&xs, &ys], &mut [&mut out]).unwrap();
            out.iter().map(|h| h.to_bits()).collect::<Vec<_>>()
        };
        assert_eq!(run(vm::Isa::Baseline), run(vm::Isa::Avx2), "{n} points");
    }
}

#[test]
fn unsupported_string_use_is_a_compile_error() {
    // out := (name = other_input_string): a string compared at run time cannot be compiled.
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let s = b.input(Ty::Str, "s");
    let _x = b.input(Ty::Real, "x");
    let c = b.bin(BinOp::Eq, s, Operand::str("A"), l);
    let out = b.var(Ty::Bool, "out");
    b.assign(out, c, l);
    b.output(out);
    let f = b.finish().unwrap();
    assert!(Kernel::compile(&f, "", &opts()).is_err());
}

#[test]
fn every_rs_file_opens_with_a_module_doc() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "rs") {
            let s = std::fs::read_to_string(&p).unwrap();
            assert!(
                s.starts_with("//!"),
                "{} lacks a //! module doc",
                p.display()
            );
        }
    }
}

#[test]
#[ignore]
fn dump_wood_code() {
    let wood = wood_ir(&PHOTO35);
    let mut g = wood.clone();
    crate::opt::optimise(&mut g, "TABLE");
    for n in &g.body {
        match n {
            Node::Inst(i) => eprintln!("top {:?} := {:?}", i.dst, i.op),
            Node::If { cond, then_, .. } => eprintln!("top if {cond:?} ({} nodes)", then_.len()),
            _ => eprintln!("top other"),
        }
    }
    let k = Kernel::compile(&wood, "TABLE", &opts()).unwrap();
    for (i, inst) in k.code().insts.iter().enumerate() {
        eprintln!("{i:3} {inst:?}");
    }
    eprintln!("nregs {} consts {}", k.code().nregs, k.code().consts.len());
    eprintln!(
        "in {:?} out {:?}",
        k.code().inputs_needed,
        k.code().outputs_written
    );
}

/// A figure for which MODIFCOUL specialises to nothing is skipped by the renderer
/// (`modcoul_acts_on`); the table keeps its code.
#[test]
fn modifcoul_folded_away_for_other_figures_is_skipped() {
    let p = IrProgram {
        figures: vec![
            IrFigure {
                name: "TABLE".into(),
                bump: None,
            },
            IrFigure {
                name: "WALL".into(),
                bump: None,
            },
        ],
        bumps: vec![],
        modifcoul: Some(vec![wood_ir(&PHOTO35), wood_ir(&PHOTO35)]),
        fog: None,
    };
    let tex = CompiledTextures::from_program(&p, &opts()).unwrap();
    assert!(tex.modcoul_acts_on(0));
    assert!(!tex.modcoul_acts_on(1));
    assert!(!tex.modcoul_acts_on(2), "no such figure");
    // And running it anyway changes nothing.
    let mut io = table_top(4);
    let before = io.clone();
    tex.modifcoul(1, &mut io).unwrap();
    assert_eq!(io, before);
}

/// Register allocation: the table wood's code (18 inputs, 9 outputs, 11 constants, its loop
/// unrolled) needed one register per IR value, 139; sharing slots between values whose live
/// ranges do not meet leaves what is live at once. The differential tests above check that
/// the shared slots change no result (loops, masks and both sides of branches included).
#[test]
fn registers_are_shared_between_disjoint_live_ranges() {
    let k = Kernel::compile(&wood_ir(&PHOTO35), "TABLE", &opts()).unwrap();
    let c = k.code();
    let pinned = 18 + c.consts.len();
    assert!(
        (c.nregs as usize) < pinned + 16,
        "{} registers for {pinned} pinned ones",
        c.nregs
    );
    // Inputs, outputs and constants keep slots of their own.
    let mut seen = std::collections::HashSet::new();
    for &r in c.inputs.iter().chain(c.consts.iter().map(|(r, _)| r)) {
        assert!(seen.insert(r), "register {r} pinned twice");
    }
}

/// Random structured programs (assignments, nested `if`, `while` loops whose trip count
/// differs per lane, `repeat`), compiled with and without register allocation: every output
/// lane has the same bits, or both fault alike. The allocator only renames storage, so any
/// difference is a liveness bug (a slot reused while its value is still needed — across a
/// loop's back edge, on the other side of a branch, under a mask).
#[test]
fn register_allocation_changes_no_bit_of_random_programs() {
    use std::cell::Cell;
    struct Rng(Cell<u64>);
    impl Rng {
        fn below(&self, n: u32) -> u32 {
            let s = self
                .0
                .get()
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0.set(s);
            ((s >> 33) % u64::from(n)) as u32
        }
    }
    fn expr(b: &mut Builder, r: &Rng, regs: &[Reg], depth: u32, l: Loc) -> Operand {
        match r.below(if depth == 0 { 3 } else { 7 }) {
            0 | 1 => regs[r.below(regs.len() as u32) as usize].into(),
            2 => Operand::real([0.5, -1.25, 2.0, 3.0, 0.1][r.below(5) as usize]),
            3 | 4 => {
                let op = [BinOp::Add, BinOp::Sub, BinOp::Mul, BinOp::Min, BinOp::Max]
                    [r.below(5) as usize];
                let a = expr(b, r, regs, depth - 1, l);
                let c = expr(b, r, regs, depth - 1, l);
                b.bin(op, a, c, l)
            }
            _ => {
                let op = [
                    UnOp::Sin,
                    UnOp::Cos,
                    UnOp::Abs,
                    UnOp::Floor,
                    UnOp::Frac,
                    UnOp::Neg,
                ][r.below(6) as usize];
                let a = expr(b, r, regs, depth - 1, l);
                b.un(op, a, l)
            }
        }
    }
    /// `v := clamp(e, -50, 50)` (bounded, so no infinity or NaN arises).
    fn assign(b: &mut Builder, r: &Rng, v: Reg, regs: &[Reg], l: Loc) {
        let e = expr(b, r, regs, 3, l);
        let lo = b.bin(BinOp::Max, e, Operand::real(-50.0), l);
        let e = b.bin(BinOp::Min, lo, Operand::real(50.0), l);
        b.assign(v, e, l);
    }
    fn block(b: &mut Builder, r: &Rng, vars: &[Reg], regs: &[Reg], depth: u32, l: Loc) {
        for _ in 0..1 + r.below(3) {
            let v = vars[r.below(vars.len() as u32) as usize];
            match r.below(if depth == 0 { 1 } else { 4 }) {
                0 => assign(b, r, v, regs, l),
                1 => {
                    let e = expr(b, r, regs, 2, l);
                    let c = b.bin(BinOp::Gt, e, Operand::real(0.3), l);
                    b.if_(
                        c,
                        l,
                        |b| block(b, r, vars, regs, depth - 1, l),
                        |b| block(b, r, vars, regs, depth - 1, l),
                    );
                }
                2 => {
                    // k := 0; while k < floor(4·x + 1) do begin …; k := k + 1 end
                    let k = b.var(Ty::Real, "k");
                    b.assign(k, Operand::real(0.0), l);
                    let x = regs[0];
                    b.while_(
                        l,
                        |b| {
                            let t = b.bin(BinOp::Mul, x, Operand::real(4.0), l);
                            let t = b.bin(BinOp::Add, t, Operand::real(1.0), l);
                            let n = b.un(UnOp::Floor, t, l);
                            b.bin(BinOp::Lt, k, n, l)
                        },
                        |b| {
                            block(b, r, vars, regs, depth - 1, l);
                            let k1 = b.bin(BinOp::Add, k, Operand::real(1.0), l);
                            b.assign(k, k1, l);
                        },
                    );
                }
                _ => {
                    // repeat …; v := v + 1 until v > y (at most ~100 rounds: v ≥ −50)
                    let y = regs[1];
                    b.repeat(
                        l,
                        |b| {
                            block(b, r, vars, regs, depth - 1, l);
                            let v1 = b.bin(BinOp::Add, v, Operand::real(1.0), l);
                            b.assign(v, v1, l);
                        },
                        |b| b.bin(BinOp::Gt, v, y, l),
                    );
                }
            }
        }
    }
    let pts = points(150, 2, 0.0, 1.0, 99);
    let cols: Vec<Vec<f32>> = (0..2).map(|j| pts.iter().map(|p| p[j]).collect()).collect();
    let mut tried = 0;
    for seed in 0..150u64 {
        let r = Rng(Cell::new(seed * 7919 + 1));
        let mut b = Builder::new("f", Span::default());
        let l = b.fn_loc();
        let (x, y) = (b.input(Ty::Real, "x"), b.input(Ty::Real, "y"));
        let vars: Vec<Reg> = (0..3).map(|i| b.var(Ty::Real, &format!("v{i}"))).collect();
        let regs: Vec<Reg> = [x, y].into_iter().chain(vars.iter().copied()).collect();
        for &v in &vars {
            b.assign(v, x, l);
        }
        block(&mut b, &r, &vars, &regs, 3, l);
        let (s, t) = (b.bin(BinOp::Add, vars[0], vars[1], l), vars[2]);
        let out = b.var(Ty::Real, "out");
        let sum = b.bin(BinOp::Add, s, t, l);
        b.assign(out, sum, l);
        b.output(out);
        let f = b.finish().unwrap();
        let mut g = f.clone();
        crate::opt::optimise(&mut g, "");
        let run = |compact: bool, isa: vm::Isa| {
            let code = crate::codegen::generate_with(&g, 10_000, compact).unwrap();
            let k = Kernel { code, isa };
            let mut o = vec![0.0f32; pts.len()];
            let res = k.run_soa(&[&cols[0], &cols[1]], &mut [&mut o]);
            (
                res.map_err(|e| e.message().to_string()),
                o.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            )
        };
        let want = run(false, vm::Isa::Baseline);
        for isa in [vm::Isa::Baseline, vm::Isa::Avx2] {
            assert_eq!(run(true, isa), want, "seed {seed}, {isa:?}");
        }
        tried += 1;
    }
    assert_eq!(tried, 150);
}

/// The operations `codegen::propagates` trusts to carry a NaN or an infinity from an operand
/// into their result (so that only the result is checked) do so, on every lane, for every
/// non-finite operand.
#[test]
fn carrying_ops_carry_nan_and_infinity() {
    use wide::f32x8;
    let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    let fine = [0.0f32, -0.0, 1.0, -2.5, 1e30, -1e-30, 3.0e38, 7.0];
    let all_bad = |v: f32x8, what: &str| {
        for x in v.to_array() {
            assert!(!x.is_finite(), "{what}: {x}");
        }
    };
    for b in bad {
        let nb = f32x8::splat(b);
        let f = f32x8::new(fine);
        all_bad(-nb, "neg");
        all_bad(simd::abs(nb), "abs");
        all_bad(nb * nb, "sqr");
        all_bad(simd::sqrt(nb), "sqrt");
        all_bad(simd::sin(nb), "sin");
        all_bad(simd::cos(nb), "cos");
        all_bad(nb + f, "add");
        all_bad(f + nb, "add");
        all_bad(nb - f, "sub");
        all_bad(f - nb, "sub");
        all_bad(nb * f, "mul");
        all_bad(f * nb, "mul");
        all_bad(nb / f, "div");
        for (x, y, z) in [(nb, f, f), (f, nb, f), (f, f, nb)] {
            all_bad(simd::mix(x, y, z), "mix");
            all_bad(x * y + z, "muladd");
        }
    }
}

/// codegen's `creates_non_finite`: a finite value plus or minus a constant below 2¹⁰⁰ stays
/// finite in f32 (so it is not checked), down to the largest finite values; a constant of
/// 2¹⁰⁴ (one ulp of MAX) does overflow, so the bound is not vacuous.
#[test]
fn finite_plus_a_small_constant_is_finite() {
    let below = 2f32.powi(100).next_down();
    for a in [f32::MAX, f32::MIN, 3.0e38, -1.0, 0.0, 1e-30] {
        for c in [below, -below, 1.0, -1.0, 1e30, 0.5] {
            assert!((a + c).is_finite() && (a - c).is_finite(), "{a:e} ± {c:e}");
        }
    }
    assert!((f32::MAX + 2f32.powi(104)).is_infinite());
}

/// `vm::Code` is only made by `Code::new`, which refuses parts the VM's unchecked loops could
/// index out of bounds with; a safe caller cannot reach them otherwise.
#[test]
fn hand_built_invalid_code_is_refused() {
    let valid = || vm::CodeParts {
        name: "t".into(),
        insts: vec![vm::Inst::Bin {
            op: BinOp::Add,
            d: 2,
            a: 0,
            b: 1,
        }],
        nregs: 3,
        consts: vec![],
        inputs: vec![0, 1],
        outputs: vec![2],
        is_const: vec![false; 3],
        inputs_needed: vec![true, true],
        outputs_written: vec![true],
        iter_reg: None,
        locs: vec![Span::default()],
        loop_limit: 10,
    };
    let code = vm::Code::new(valid()).unwrap();
    let mut regs = vec![wide::f32x8::splat(2.0); code.file_len()];
    vm::run_batch(&code, &mut regs, vm::CHUNKS, vm::Isa::Baseline).unwrap();
    assert_eq!(regs[2 * vm::CHUNKS].to_array(), [4.0; 8]);
    type Break = fn(&mut vm::CodeParts);
    let broken: &[(&str, Break)] = &[
        ("a register past nregs", |c| {
            c.insts[0] = vm::Inst::Bin {
                op: BinOp::Add,
                d: 2,
                a: 0,
                b: 3,
            }
        }),
        ("an input past nregs", |c| c.inputs[1] = 9),
        ("an output past nregs", |c| c.outputs[0] = 3),
        ("a constant past nregs", |c| c.consts.push((7, 1.0))),
        ("a jump past the end", |c| {
            c.insts.push(vm::Inst::Jump { to: 5 })
        }),
        ("a location past locs", |c| {
            c.insts.push(vm::Inst::CheckFinite {
                src: 0,
                mask: None,
                loc: 4,
            })
        }),
        ("a loop without its counter", |c| {
            c.insts.push(vm::Inst::LoopTest {
                active: 0,
                exit: 1,
                loc: 0,
            })
        }),
        ("a mask past nregs", |c| {
            c.insts.push(vm::Inst::SkipIfNone { mask: 100, to: 0 })
        }),
        ("too few constant flags", |c| {
            c.is_const.pop().map(drop).unwrap_or(())
        }),
        ("too few input flags", |c| c.inputs_needed.clear()),
        ("a loop limit lanes do not hold", |c| {
            c.loop_limit = u32::MAX
        }),
    ];
    for (what, f) in broken {
        let mut c = valid();
        f(&mut c);
        assert!(vm::Code::new(c).is_err(), "{what} was accepted");
    }
}
