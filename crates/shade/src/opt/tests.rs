//! Tests of the folding, dead-code and liveness passes of `opt.rs`.

use super::*;
use soltex_syntax::Span;

fn eval1(f: &Function, inputs: &[f64], name: &str) -> Vec<f64> {
    let ins: Vec<Imm> = inputs.iter().map(|v| Imm::Real(*v)).collect();
    match eval(f, &ins, name, 10_000) {
        Ok(v) => v.iter().map(Imm::as_f64).collect(),
        Err(e) => panic!("{e:?}"),
    }
}

/// BUMP dispatching on the figure name, as DEBUT_TEX does.
fn dispatching_bump() -> Function {
    let mut b = Builder::new("BUMP", Span::default());
    let l = b.loc(Span::default());
    let x = b.input(Ty::Real, "x");
    let res = b.var(Ty::Real, "bump");
    let name = b.val(Op::FigureName, l);
    let is_vase = b.bin(BinOp::Eq, name.clone(), Operand::str("VASE  "), l);
    b.if_(
        is_vase,
        l,
        |b| {
            let s = b.un(UnOp::Sin, x, l);
            b.assign(res, s, l);
        },
        |b| {
            let is_murs = b.bin(BinOp::Eq, name, Operand::str("MURS"), l);
            b.if_(
                is_murs,
                l,
                |b| {
                    let c = b.un(UnOp::Cos, x, l);
                    b.assign(res, c, l);
                },
                |_| {},
            );
        },
    );
    b.output(res);
    b.finish().unwrap()
}

#[test]
fn figure_names_fold_to_straight_functions() {
    let f = dispatching_bump();
    for (name, sins, coss) in [("VASE", 1, 0), ("MURS", 0, 1), ("TABLE", 0, 0)] {
        let mut g = f.clone();
        optimise(&mut g, name);
        let ifs = g
            .body
            .iter()
            .filter(|n| matches!(n, Node::If { .. }))
            .count();
        assert_eq!(ifs, 0, "{name}: {:#?}", g.body);
        assert_eq!(
            g.count_ops(&|o| matches!(o, Op::Un(UnOp::Sin, _))),
            sins,
            "{name}"
        );
        assert_eq!(
            g.count_ops(&|o| matches!(o, Op::Un(UnOp::Cos, _))),
            coss,
            "{name}"
        );
        for x in [0.0, 0.3, 1.7] {
            assert_eq!(eval1(&f, &[x], name), eval1(&g, &[x], name), "{name} {x}");
        }
    }
    let mut t = f.clone();
    optimise(&mut t, "TABLE");
    assert!(t.inst_count() <= 1, "TABLE returns 0: {:#?}", t.body);
}

#[test]
fn cse_and_copy_propagation() {
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let x = b.input(Ty::Real, "x");
    let v = b.var(Ty::Real, "v");
    let a1 = b.bin(BinOp::Mul, Operand::real(2.0), x, l);
    let s1 = b.un(UnOp::Sin, a1, l);
    b.assign(v, x, l);
    let a2 = b.bin(BinOp::Mul, v, Operand::real(2.0), l);
    let s2 = b.un(UnOp::Sin, a2, l);
    let r = b.bin(BinOp::Add, s1, s2, l);
    let out = b.var(Ty::Real, "out");
    b.assign(out, r, l);
    b.output(out);
    let f = b.finish().unwrap();
    let mut g = f.clone();
    optimise(&mut g, "");
    assert_eq!(
        g.count_ops(&|o| matches!(o, Op::Un(UnOp::Sin, _))),
        1,
        "{:#?}",
        g.body
    );
    assert_eq!(g.count_ops(&|o| matches!(o, Op::Bin(BinOp::Mul, ..))), 1);
    assert!(g.inst_count() <= 4, "{:#?}", g.body);
    assert_eq!(eval1(&f, &[0.7], ""), eval1(&g, &[0.7], ""));
}

#[test]
fn reassigned_variables_are_not_propagated_past_loops() {
    // v := 1; while v < x do v := v * 2; out := v  — v is not a constant after the loop.
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let x = b.input(Ty::Real, "x");
    let v = b.var(Ty::Real, "v");
    b.assign(v, Operand::real(1.0), l);
    b.while_(
        l,
        |b| b.bin(BinOp::Lt, v, x, l),
        |b| {
            let d = b.bin(BinOp::Mul, v, Operand::real(2.0), l);
            b.assign(v, d, l);
        },
    );
    b.output(v);
    let f = b.finish().unwrap();
    let mut g = f.clone();
    optimise(&mut g, "");
    for x in [0.5, 3.0, 100.0] {
        assert_eq!(eval1(&f, &[x], ""), eval1(&g, &[x], ""));
    }
    assert_eq!(eval1(&g, &[100.0], ""), vec![128.0]);
}

#[test]
fn if_meet_keeps_agreed_constants_only() {
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let x = b.input(Ty::Real, "x");
    let (u, w) = (b.var(Ty::Real, "u"), b.var(Ty::Real, "w"));
    let c = b.bin(BinOp::Gt, x, Operand::real(0.0), l);
    b.if_(
        c,
        l,
        |b| {
            b.assign(u, Operand::real(2.0), l);
            b.assign(w, Operand::real(1.0), l);
        },
        |b| {
            b.assign(u, Operand::real(2.0), l);
            b.assign(w, Operand::real(5.0), l);
        },
    );
    let s = b.bin(BinOp::Add, u, w, l);
    let out = b.var(Ty::Real, "out");
    b.assign(out, s, l);
    b.output(out);
    let f = b.finish().unwrap();
    let mut g = f.clone();
    optimise(&mut g, "");
    for x in [-1.0, 1.0] {
        assert_eq!(eval1(&f, &[x], ""), eval1(&g, &[x], ""));
    }
    // u folded to 2 after the if: the add reads an immediate 2.
    let has_imm_add = g.count_ops(&|o| {
        matches!(o, Op::Bin(BinOp::Add, a, b) if *a == Operand::real(2.0) || *b == Operand::real(2.0))
    });
    assert_eq!(has_imm_add, 1, "{:#?}", g.body);
}

#[test]
fn operations_that_may_fault_survive_dce() {
    // The interpreter evaluates a dead value too, so what can fault stays; what cannot
    // (a comparison, a sine of a finite value) goes.
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let x = b.input(Ty::Real, "x");
    let _dead = b.bin(BinOp::Div, Operand::real(1.0), x, l);
    let _dead2 = b.bin(BinOp::Div, x, Operand::real(4.0), l);
    let _dead3 = b.un(UnOp::Sqrt, x, l);
    let _dead4 = b.bin(BinOp::Lt, x, Operand::real(4.0), l);
    let _dead5 = b.un(UnOp::Sin, x, l);
    let _dead6 = b.val(
        Op::Tern(
            TernOp::Clamp,
            x.into(),
            Operand::real(2.0),
            Operand::real(1.0),
        ),
        l,
    );
    let out = b.var(Ty::Real, "out");
    b.output(out);
    let mut f = b.finish().unwrap();
    optimise(&mut f, "");
    assert_eq!(f.count_ops(&|o| matches!(o, Op::Bin(BinOp::Div, ..))), 2);
    assert_eq!(f.count_ops(&|o| matches!(o, Op::Un(UnOp::Sqrt, _))), 1);
    assert_eq!(
        f.count_ops(&|o| matches!(o, Op::Tern(TernOp::Clamp, ..))),
        1
    );
    assert_eq!(f.inst_count(), 4, "{:#?}", f.body);
}

#[test]
fn faulting_constants_are_not_folded() {
    // clamp(3, 2, 1), 2^23 · 4 (past what f32 lanes hold exactly), sqrt(-1), a noise
    // period of -1: left for the run time (or the interpreter) to fault on.
    let mut b = Builder::new("f", Span::default());
    let l = b.fn_loc();
    let out = b.var(Ty::Real, "out");
    let c = b.val(
        Op::Tern(
            TernOp::Clamp,
            Operand::real(3.0),
            Operand::real(2.0),
            Operand::real(1.0),
        ),
        l,
    );
    let i = b.bin(BinOp::Mul, Operand::int(1 << 23), Operand::int(4), l);
    let s = b.un(UnOp::Sqrt, Operand::real(-1.0), l);
    let n = b.val(
        Op::Noise(
            NoiseFn::Noise,
            Box::new([
                Operand::real(0.5),
                Operand::real(0.5),
                Operand::real(0.5),
                Operand::int(-1),
                Operand::int(0),
            ]),
        ),
        l,
    );
    let ok = b.bin(BinOp::Mul, Operand::int(1 << 11), Operand::int(4), l);
    let w = b.val(Op::Copy(ok), l);
    for v in [c, s, n, w] {
        let t = b.bin(BinOp::Add, out, v, l);
        b.assign(out, t, l);
    }
    let _ = i;
    b.output(out);
    let mut f = b.finish().unwrap();
    optimise(&mut f, "");
    assert_eq!(
        f.count_ops(&|o| matches!(o, Op::Tern(TernOp::Clamp, ..))),
        1
    );
    assert_eq!(
        f.count_ops(&|o| matches!(o, Op::Bin(BinOp::Mul, ..))),
        1,
        "{:#?}",
        f.body
    );
    assert_eq!(f.count_ops(&|o| matches!(o, Op::Un(UnOp::Sqrt, _))), 1);
    assert_eq!(f.count_ops(&|o| matches!(o, Op::Noise(..))), 1);
}
