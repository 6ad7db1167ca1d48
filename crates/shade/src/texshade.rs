//! "texshade" (test and benchmark support, not part of the library: a `#[cfg(test)]` module of
//! soltex-shade, and included by `benches/texfn.rs`): evaluate texture functions over a grid
//! of points without the rasteriser (OSL's `testshade`), plus the two reference textures of
//! the issue written three ways — hand-lowered IR (what the lowering produces for the
//! report's source), plain `f64` Rust, and hand-written `wide::f32x8` Rust — used by the
//! differential tests and by `benches/texfn.rs`. Owns no compiler logic.
//!
//! The textures:
//! - the orange bump `0.8·sin(2π(2x + 4(0.6·hasard(x,y,z,0) + 1 + cos 2πy)))`;
//! - the table wood of photo 35 (DEBUT_TEX's `MODIFCOUL`, report Appendix B):
//!   ```text
//!   IF Nom = 'TABLE' THEN BEGIN X := PROJX(OldCoord); Y := …; Z := …;
//!     IF Y > 0.99 THEN BEGIN C := 1; Temp := 0; TempY := 0; W := 2*PI*Omega;
//!       FOR I := 1 TO N DO BEGIN
//!         Temp  := C*(SIN(W*X + PX*sin(2*pi*Z)) + 1) + Temp;
//!         TEMPY := C*(SIN(W*Z + PY*SIN(2*PI*X)) + 1) + TempY;
//!         W := 2*W; C := 0.707*C END;
//!       TT := 0.5 + FactT*(Temp*TempY); IF TT > 1 THEN TT := 1;
//!       WITH Couleur.Coul DO BEGIN R := TT*R; G := TT*G; B := TT*B END END END
//!   ```
//!   with photo 35's parameters: N = 3, Omega = 4 (w₁ = 8π), PX = PY = 8 (K₁ = K₂ = 8),
//!   FactT = 0.125.

// Through `super`, not `crate`: benches/texfn.rs includes this file in a module beside
// `soltex_shade::{ir, simd}`.
use super::ir::{BinOp, Builder, Function, NoiseFn, Op, Operand, Ty, UnOp};
use super::simd;
use glam::Vec3;
use soltex_scene::{ModCoulIo, TexFault, TextureFns};
use soltex_syntax::Span;
use wide::f32x8;

/// The report's `PI` constant in DEBUT_TEX and ORANGE (its own, 7-digit value, on purpose).
#[allow(clippy::approx_constant)]
pub const REPORT_PI: f64 = 3.1415926;

/// Photo 35's table parameters (see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct WoodParams {
    pub n: i64,
    pub omega: f64,
    pub px: f64,
    pub py: f64,
    pub fact_t: f64,
}

pub const PHOTO35: WoodParams = WoodParams {
    n: 3,
    omega: 4.0,
    px: 8.0,
    py: 8.0,
    fact_t: 0.125,
};

/// `n³` points filling the box `lo..hi`, each cell sampled off-centre (at 0.37 of its width)
/// so that no point lies on a hasard lattice face for power-of-two grids.
pub fn grid(n: usize, lo: Vec3, hi: Vec3) -> Vec<Vec3> {
    let mut v = Vec::with_capacity(n * n * n);
    let step = (hi - lo) / n as f32;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let c = Vec3::new(i as f32, j as f32, k as f32) + Vec3::splat(0.37);
                v.push(lo + c * step);
            }
        }
    }
    v
}

/// The bump of `figure` at each point.
pub fn eval_bump(tex: &dyn TextureFns, figure: usize, pts: &[Vec3]) -> Result<Vec<f32>, TexFault> {
    let mut out = vec![0.0; pts.len()];
    tex.bump(figure, pts, &mut out)?;
    Ok(out)
}

/// Largest |a − b| and where.
pub fn max_err(a: &[f32], b: &[f64]) -> (f64, usize) {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(i, (x, y))| ((f64::from(*x) - y).abs(), i))
        .fold((0.0, 0), |m, e| if e.0 > m.0 { e } else { m })
}

// ---------------------------------------------------------------------------------------------
// Orange bump.

/// Plain f64 Rust.
pub fn orange_f64(x: f64, y: f64, z: f64) -> f64 {
    let pi = REPORT_PI;
    0.8 * (2.0
        * pi
        * (2.0 * x + 4.0 * (0.6 * soltex_noise::hasard(x, y, z, 0.0) + 1.0 + (2.0 * pi * y).cos())))
    .sin()
}

/// Plain scalar f32 Rust (benchmark (a); hasard through the noise crate in f64).
pub fn orange_scalar(t: &[Vec3], out: &mut [f32]) {
    let pi = REPORT_PI as f32;
    for (p, o) in t.iter().zip(out.iter_mut()) {
        let h = soltex_noise::hasard(f64::from(p.x), f64::from(p.y), f64::from(p.z), 0.0) as f32;
        *o = 0.8 * (2.0 * pi * (2.0 * p.x + 4.0 * (0.6 * h + 1.0 + (2.0 * pi * p.y).cos()))).sin();
    }
}

/// Hand-written `wide` f32x8 Rust (benchmark (b)), same input and output as the trait call.
pub fn orange_wide(t: &[Vec3], out: &mut [f32]) {
    orange_wide_body(t, out)
}

/// [`orange_wide`] compiled with `avx2,fma` enabled (as the VM's AVX2 copy is); falls back to
/// the baseline on machines without them.
pub fn orange_wide_avx2(t: &[Vec3], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() {
        #[target_feature(enable = "avx2,fma")]
        unsafe fn go(t: &[Vec3], out: &mut [f32]) {
            orange_wide_body(t, out)
        }
        // Safety: the CPU has avx2 and fma (just checked).
        return unsafe { go(t, out) };
    }
    orange_wide_body(t, out)
}

#[inline(always)]
fn orange_wide_body(t: &[Vec3], out: &mut [f32]) {
    let n = t.len().min(out.len());
    let two_pi = f32x8::splat(2.0 * REPORT_PI as f32);
    let mut i = 0;
    while i < n {
        let len = (n - i).min(8);
        let mut xs = [0f32; 8];
        let mut ys = [0f32; 8];
        let mut zs = [0f32; 8];
        for l in 0..8 {
            let p = t[i + l.min(len - 1)];
            xs[l] = p.x;
            ys[l] = p.y;
            zs[l] = p.z;
        }
        let (x, y, z) = (f32x8::new(xs), f32x8::new(ys), f32x8::new(zs));
        let h = simd::hasard(x, y, z, f32x8::ZERO);
        let inner = f32x8::splat(0.6) * h + f32x8::ONE + simd::cos(two_pi * y);
        let r = f32x8::splat(0.8)
            * simd::sin(two_pi * (f32x8::splat(2.0) * x + f32x8::splat(4.0) * inner));
        out[i..i + len].copy_from_slice(&r.to_array()[..len]);
        i += len;
    }
}

/// The orange bump as the lowering writes it (`FUNCTION BUMP(X, Y, Z: REAL): REAL`, expression
/// tree in source order, `PI` a frozen constant).
pub fn orange_ir() -> Function {
    let mut b = Builder::new("BUMP", Span::default());
    let l = b.loc(Span::default());
    let x = b.input(Ty::Real, "x");
    let y = b.input(Ty::Real, "y");
    let z = b.input(Ty::Real, "z");
    let res = b.var(Ty::Real, "bump");
    let pi = Operand::real(REPORT_PI);
    let two_pi = b.bin(BinOp::Mul, Operand::real(2.0), pi.clone(), l);
    let two_x = b.bin(BinOp::Mul, Operand::real(2.0), x, l);
    let h = b.val(
        Op::Noise(
            NoiseFn::Hasard,
            Box::new([
                x.into(),
                y.into(),
                z.into(),
                Operand::real(0.0),
                Operand::int(0),
            ]),
        ),
        l,
    );
    let a = b.bin(BinOp::Mul, Operand::real(0.6), h, l);
    let a = b.bin(BinOp::Add, a, Operand::real(1.0), l);
    let two_pi2 = b.bin(BinOp::Mul, Operand::real(2.0), pi, l);
    let ty = b.bin(BinOp::Mul, two_pi2, y, l);
    let c = b.un(UnOp::Cos, ty, l);
    let a = b.bin(BinOp::Add, a, c, l);
    let a = b.bin(BinOp::Mul, Operand::real(4.0), a, l);
    let s = b.bin(BinOp::Add, two_x, a, l);
    let s = b.bin(BinOp::Mul, two_pi, s, l);
    let s = b.un(UnOp::Sin, s, l);
    let r = b.bin(BinOp::Mul, Operand::real(0.8), s, l);
    b.assign(res, r, l);
    b.output(res);
    b.finish().expect("the orange IR is well formed")
}

// ---------------------------------------------------------------------------------------------
// Table wood (photo 35).

/// TT of the table function at texture point (x, y, z) in f64; `None` where the report's
/// `IF Y > 0.99` leaves the colour alone.
pub fn wood_tt_f64(x: f64, y: f64, z: f64, p: &WoodParams) -> Option<f64> {
    if y <= 0.99 {
        return None;
    }
    let pi = REPORT_PI;
    let (mut c, mut temp, mut temp_y) = (1.0, 0.0, 0.0);
    let mut w = 2.0 * pi * p.omega;
    for _ in 1..=p.n {
        temp += c * ((w * x + p.px * (2.0 * pi * z).sin()).sin() + 1.0);
        temp_y += c * ((w * z + p.py * (2.0 * pi * x).sin()).sin() + 1.0);
        w *= 2.0;
        c *= 0.707;
    }
    Some((0.5 + p.fact_t * (temp * temp_y)).min(1.0))
}

/// Plain scalar f32 Rust `MODIFCOUL` for the table (benchmark (a)).
pub fn wood_scalar(io: &mut [ModCoulIo], p: &WoodParams) {
    let pi = REPORT_PI as f32;
    for f in io {
        let (x, y, z) = (f.old_coord.x, f.old_coord.y, f.old_coord.z);
        if y > 0.99 {
            let (mut c, mut temp, mut temp_y) = (1.0f32, 0.0f32, 0.0f32);
            let mut w = 2.0 * pi * p.omega as f32;
            for _ in 1..=p.n {
                temp += c * ((w * x + p.px as f32 * (2.0 * pi * z).sin()).sin() + 1.0);
                temp_y += c * ((w * z + p.py as f32 * (2.0 * pi * x).sin()).sin() + 1.0);
                w *= 2.0;
                c *= 0.707;
            }
            let tt = (0.5 + p.fact_t as f32 * (temp * temp_y)).min(1.0);
            f.color *= tt;
        }
    }
}

/// Hand-written `wide` f32x8 `MODIFCOUL` for the table (benchmark (b)): the invariant
/// `sin(2πz)`, `sin(2πx)` hoisted by hand (8 sines), the `IF Y > 0.99` as a select.
pub fn wood_wide(io: &mut [ModCoulIo], p: &WoodParams) {
    wood_wide_body(io, p)
}

/// [`wood_wide`] compiled with `avx2,fma` enabled; falls back to the baseline elsewhere.
pub fn wood_wide_avx2(io: &mut [ModCoulIo], p: &WoodParams) {
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() {
        #[target_feature(enable = "avx2,fma")]
        unsafe fn go(io: &mut [ModCoulIo], p: &WoodParams) {
            wood_wide_body(io, p)
        }
        // Safety: the CPU has avx2 and fma (just checked).
        return unsafe { go(io, p) };
    }
    wood_wide_body(io, p)
}

#[inline(always)]
fn wood_wide_body(io: &mut [ModCoulIo], p: &WoodParams) {
    let n = io.len();
    let pi = REPORT_PI as f32;
    let two_pi = f32x8::splat(2.0 * pi);
    let mut i = 0;
    while i < n {
        let len = (n - i).min(8);
        let mut xs = [0f32; 8];
        let mut ys = [0f32; 8];
        let mut zs = [0f32; 8];
        for l in 0..8 {
            let f = &io[i + l.min(len - 1)];
            xs[l] = f.old_coord.x;
            ys[l] = f.old_coord.y;
            zs[l] = f.old_coord.z;
        }
        let (x, y, z) = (f32x8::new(xs), f32x8::new(ys), f32x8::new(zs));
        let m = y.simd_gt(f32x8::splat(0.99));
        if m.any() {
            let sz = f32x8::splat(p.px as f32) * simd::sin(two_pi * z);
            let sx = f32x8::splat(p.py as f32) * simd::sin(two_pi * x);
            let (mut temp, mut temp_y) = (f32x8::ZERO, f32x8::ZERO);
            let mut w = 2.0 * pi * p.omega as f32;
            let mut c = 1.0f32;
            for _ in 1..=p.n {
                let (wv, cv) = (f32x8::splat(w), f32x8::splat(c));
                temp += cv * (simd::sin(wv * x + sz) + f32x8::ONE);
                temp_y += cv * (simd::sin(wv * z + sx) + f32x8::ONE);
                w *= 2.0;
                c *= 0.707;
            }
            let tt = (f32x8::splat(0.5) + f32x8::splat(p.fact_t as f32) * (temp * temp_y))
                .min(f32x8::ONE);
            let tt = m.select(tt, f32x8::ONE).to_array();
            for l in 0..len {
                io[i + l].color *= tt[l];
            }
        }
        i += len;
    }
}

/// DEBUT_TEX's `MODIFCOUL` as the lowering writes it: name dispatch, `PROJX`… copies, the `FOR`
/// loop over a frozen `N`, the `WITH Couleur.Coul` assignments. Globals are immediates.
pub fn wood_ir(p: &WoodParams) -> Function {
    let mut b = Builder::new("MODIFCOUL", Span::default());
    let l = b.loc(Span::default());
    let names = [
        "old.x", "old.y", "old.z", "coord.x", "coord.y", "coord.z", "n.x", "n.y", "n.z",
    ];
    let mut ins = Vec::new();
    for nm in names {
        ins.push(b.input(Ty::Real, nm));
    }
    let (cr, cg, cb) = (
        b.input(Ty::Real, "r"),
        b.input(Ty::Real, "g"),
        b.input(Ty::Real, "b"),
    );
    let rest: Vec<_> = ["w", "n", "tmin", "tmax", "m"]
        .iter()
        .map(|n| b.input(Ty::Real, n))
        .collect();
    let trans = b.input(Ty::Bool, "trans");
    let (x, y, z) = (
        b.var(Ty::Real, "x"),
        b.var(Ty::Real, "y"),
        b.var(Ty::Real, "z"),
    );
    let (c, w, temp, temp_y, tt) = (
        b.var(Ty::Real, "c"),
        b.var(Ty::Real, "w"),
        b.var(Ty::Real, "temp"),
        b.var(Ty::Real, "tempy"),
        b.var(Ty::Real, "tt"),
    );
    let i = b.var(Ty::Int, "i");
    let pi = Operand::real(REPORT_PI);
    let nom = b.val(Op::FigureName, l);
    let is_table = b.bin(BinOp::Eq, nom, Operand::str("TABLE"), l);
    let (ox, oy, oz) = (ins[0], ins[1], ins[2]);
    let p = *p;
    b.if_(
        is_table,
        l,
        |b| {
            b.assign(x, ox, l);
            b.assign(y, oy, l);
            b.assign(z, oz, l);
            let top = b.bin(BinOp::Gt, y, Operand::real(0.99), l);
            b.if_(
                top,
                l,
                |b| {
                    b.assign(c, Operand::real(1.0), l);
                    b.assign(temp, Operand::real(0.0), l);
                    b.assign(temp_y, Operand::real(0.0), l);
                    let t = b.bin(BinOp::Mul, Operand::real(2.0), pi.clone(), l);
                    let t = b.bin(BinOp::Mul, t, Operand::real(p.omega), l);
                    b.assign(w, t, l);
                    b.for_(i, Operand::int(1), Operand::int(p.n), false, l, |b| {
                        // Temp := C*(SIN(W*X + PX*sin(2*pi*Z)) + 1) + Temp;
                        let wx = b.bin(BinOp::Mul, w, x, l);
                        let tp = b.bin(BinOp::Mul, Operand::real(2.0), pi.clone(), l);
                        let tz = b.bin(BinOp::Mul, tp, z, l);
                        let sz = b.un(UnOp::Sin, tz, l);
                        let k = b.bin(BinOp::Mul, Operand::real(p.px), sz, l);
                        let a = b.bin(BinOp::Add, wx, k, l);
                        let s = b.un(UnOp::Sin, a, l);
                        let s1 = b.bin(BinOp::Add, s, Operand::real(1.0), l);
                        let m = b.bin(BinOp::Mul, c, s1, l);
                        let nt = b.bin(BinOp::Add, m, temp, l);
                        b.assign(temp, nt, l);
                        // TEMPY := C*(SIN(W*Z + PY*SIN(2*PI*X)) + 1) + TempY;
                        let wz = b.bin(BinOp::Mul, w, z, l);
                        let tp = b.bin(BinOp::Mul, Operand::real(2.0), pi.clone(), l);
                        let tx = b.bin(BinOp::Mul, tp, x, l);
                        let sx = b.un(UnOp::Sin, tx, l);
                        let k = b.bin(BinOp::Mul, Operand::real(p.py), sx, l);
                        let a = b.bin(BinOp::Add, wz, k, l);
                        let s = b.un(UnOp::Sin, a, l);
                        let s1 = b.bin(BinOp::Add, s, Operand::real(1.0), l);
                        let m = b.bin(BinOp::Mul, c, s1, l);
                        let nt = b.bin(BinOp::Add, m, temp_y, l);
                        b.assign(temp_y, nt, l);
                        let w2 = b.bin(BinOp::Mul, Operand::real(2.0), w, l);
                        b.assign(w, w2, l);
                        let c2 = b.bin(BinOp::Mul, Operand::real(0.707), c, l);
                        b.assign(c, c2, l);
                    });
                    let prod = b.bin(BinOp::Mul, temp, temp_y, l);
                    let f = b.bin(BinOp::Mul, Operand::real(p.fact_t), prod, l);
                    let t = b.bin(BinOp::Add, Operand::real(0.5), f, l);
                    b.assign(tt, t, l);
                    let over = b.bin(BinOp::Gt, tt, Operand::real(1.0), l);
                    b.if_(over, l, |b| b.assign(tt, Operand::real(1.0), l), |_| {});
                    for ch in [cr, cg, cb] {
                        let v = b.bin(BinOp::Mul, tt, ch, l);
                        b.assign(ch, v, l);
                    }
                },
                |_| {},
            );
        },
        |_| {},
    );
    for r in [cr, cg, cb] {
        b.output(r);
    }
    for r in &rest {
        b.output(*r);
    }
    b.output(trans);
    b.finish().expect("the wood IR is well formed")
}

/// Texture points on the table top (y > 0.99) over x, z ∈ [0, 1], for the wood function.
pub fn table_top(n: usize) -> Vec<ModCoulIo> {
    let mut v = Vec::with_capacity(n * n);
    for i in 0..n {
        for k in 0..n {
            let t = Vec3::new(
                (i as f32 + 0.37) / n as f32,
                0.995,
                (k as f32 + 0.37) / n as f32,
            );
            v.push(ModCoulIo {
                old_coord: t,
                coord: t * 100.0,
                normal: Vec3::Y,
                color: Vec3::new(0.8, 0.5, 0.3),
                w: 0.5,
                n: 10.0,
                tmin: 0.0,
                tmax: 0.0,
                m: 0.0,
                trans: false,
            });
        }
    }
    v
}
