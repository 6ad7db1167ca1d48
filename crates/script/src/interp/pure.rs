//! The built-in calls of the interpreter: evaluating a built-in's arguments and dispatching
//! it (pure, scene or output), and the pure built-ins themselves (math, vectors, noise) with
//! the language's checks (domain errors, integer overflow, noise periods and octaves).

use super::{Globals, Interp, Rt, RtError, over_budget, real_ok, splitmix, vec_ok};
use crate::builtins::{self, B, Kind};
use crate::hir::*;
use crate::types::Type;
use crate::value::Value;
use glam::DVec3;
use soltex_syntax::Span;

impl Interp<'_> {
    pub(super) fn builtin(&mut self, id: B, args: &[Arg], base: usize, span: Span) -> Rt<Value> {
        let def = builtins::by_id(id);
        // Pure built-ins (the texture functions' hot path) take at most 5 arguments: evaluate
        // them into a fixed array, without a heap allocation.
        if def.kind == Kind::Pure && args.len() <= 5 {
            let mut vals: [Value; 5] = std::array::from_fn(|_| Value::Int(0));
            for (slot, a) in vals.iter_mut().zip(args) {
                if let Arg::Value(e) = a {
                    *slot = if e.ty == Type::Real {
                        Value::Real(self.eval_real(e, base)?)
                    } else {
                        self.eval(e, base)?
                    };
                }
            }
            return pure(id, def.name, &vals[..args.len()], span);
        }
        let mut vals: Vec<Value> = Vec::with_capacity(args.len());
        for a in args {
            vals.push(match a {
                Arg::Value(e) => self.eval(e, base)?,
                Arg::Var(p, s) => {
                    let pl = self.place(p, base)?;
                    self.read(&pl, *s)?
                }
            });
        }
        let kind = def.kind;
        let name = def.name;
        match kind {
            Kind::Pure => pure(id, name, &vals, span),
            Kind::NoOp => Ok(Value::Real(0.0)),
            Kind::ExternOnly => Err(RtError::new(format!("`{name}` cannot be called"), span)),
            Kind::Random => match id {
                B::Randomize => {
                    self.rng = splitmix(vals.first().map_or(0, |v| v.as_int()) as u64);
                    Ok(Value::Real(0.0))
                }
                _ => {
                    // xorshift64* (Vigna): deterministic for a given seed.
                    let mut x = self.rng;
                    x ^= x >> 12;
                    x ^= x << 25;
                    x ^= x >> 27;
                    self.rng = x;
                    let r = x.wrapping_mul(0x2545_F491_4F6C_DD1D);
                    Ok(Value::Real((r >> 11) as f64 / (1u64 << 53) as f64))
                }
            },
            Kind::Output => {
                let mut text = std::mem::take(&mut self.pending);
                for v in &vals {
                    let piece = v.to_string();
                    // The line waiting for its `writeln` is held in memory: charge its growth.
                    let grown = (text.len() + piece.len()) as u64;
                    if grown > self.pending_charged {
                        let more = grown - self.pending_charged;
                        self.budget.try_charge(more).map_err(|e| {
                            over_budget(
                                "the text written so far (`write` without `writeln`)",
                                e,
                                span,
                            )
                        })?;
                        self.pending_charged = grown;
                    }
                    text.push_str(&piece);
                }
                if id == B::Writeln {
                    self.world.output(&text);
                    self.release_pending();
                } else {
                    self.pending = text;
                }
                Ok(Value::Real(0.0))
            }
            Kind::Scene => {
                let globals: &[Value] = match &self.globals {
                    Globals::Owned(g) => g,
                    Globals::Frozen(g) => g,
                };
                let out = self.world.scene_builtin(id, &mut vals, span, globals)?;
                // Copy `var` results back (extrema).
                for (a, v) in args.iter().zip(vals) {
                    if let Arg::Var(p, s) = a {
                        let pl = self.place(p, base)?;
                        self.write(&pl, v, *s)?;
                    }
                }
                Ok(out)
            }
        }
    }
}

/// A real operation with the language's checks (division by zero, non-finite results).
pub(super) fn real_op(op: BinOp, a: f64, b: f64, span: Span, rhs: Span) -> Rt<f64> {
    let (r, what) = match op {
        BinOp::AddReal => (a + b, "this addition"),
        BinOp::SubReal => (a - b, "this subtraction"),
        BinOp::MulReal => (a * b, "this multiplication"),
        _ => {
            if b == 0.0 {
                return Err(RtError::new("division by zero", rhs));
            }
            (a / b, "this division")
        }
    };
    if r.is_finite() {
        Ok(r)
    } else {
        real_ok(r, span, what).map(|_| r)
    }
}

pub(super) fn unreachable_bool() -> Rt<Value> {
    Ok(Value::Bool(false))
}

fn to_int(r: f64, name: &str, span: Span) -> Rt<Value> {
    if !r.is_finite() || r.abs() >= 9.2e18 {
        return Err(RtError::new(
            format!("`{name}` of {r} does not fit in an integer"),
            span,
        ));
    }
    Ok(Value::Int(r as i64))
}

fn period(v: Option<&Value>, span: Span) -> Rt<Option<u32>> {
    match v {
        None => Ok(None),
        Some(v) => match v.as_int() {
            0 => Ok(None),
            p if p > 0 && p <= 1 << 20 => Ok(Some(p as u32)),
            p => Err(RtError::new(
                format!("a noise period must be a positive integer (at most 2^20), not {p}"),
                span,
            )),
        },
    }
}

fn octaves(v: &Value, span: Span) -> Rt<u32> {
    match v.as_int() {
        o @ 0..=32 => Ok(o as u32),
        o => Err(RtError::new(
            format!("octaves must be between 0 and 32, not {o}"),
            span,
        )),
    }
}

/// The pure built-ins: a function of the arguments only.
pub fn pure(id: B, name: &str, a: &[Value], span: Span) -> Rt<Value> {
    let r = |i: usize| a.get(i).map_or(0.0, |v| v.as_real());
    let iv = |i: usize| a.get(i).map_or(0, |v| v.as_int());
    let v = |i: usize| a.get(i).map_or(DVec3::ZERO, |v| v.as_vec());
    let what = name;
    let is_int = matches!(a.first(), Some(Value::Int(_)));
    let domain = |cond: bool, msg: &str| -> Rt<()> {
        if cond {
            Ok(())
        } else {
            Err(RtError::new(format!("`{name}` {msg}"), span))
        }
    };
    match id {
        B::Abs if is_int => iv(0)
            .checked_abs()
            .map(Value::Int)
            .ok_or_else(|| RtError::new("integer overflow", span)),
        B::Abs => real_ok(r(0).abs(), span, what),
        B::Sqr if is_int => iv(0)
            .checked_mul(iv(0))
            .map(Value::Int)
            .ok_or_else(|| RtError::new("integer overflow", span)),
        B::Sqr => real_ok(r(0) * r(0), span, what),
        B::Sqrt => {
            domain(r(0) >= 0.0, &format!("of a negative number ({})", r(0)))?;
            real_ok(r(0).sqrt(), span, what)
        }
        B::Sin => real_ok(r(0).sin(), span, what),
        B::Cos => real_ok(r(0).cos(), span, what),
        B::Tan => real_ok(r(0).tan(), span, what),
        B::Arctan => real_ok(r(0).atan(), span, what),
        B::Atan2 => real_ok(r(0).atan2(r(1)), span, what),
        B::Exp => real_ok(r(0).exp(), span, what),
        B::Ln | B::Log10 => {
            domain(
                r(0) > 0.0,
                &format!("of a number that is not positive ({})", r(0)),
            )?;
            real_ok(
                if id == B::Ln { r(0).ln() } else { r(0).log10() },
                span,
                what,
            )
        }
        B::Pow => real_ok(r(0).powf(r(1)), span, what),
        B::Floor => to_int(r(0).floor(), name, span),
        B::Ceil => to_int(r(0).ceil(), name, span),
        B::Trunc => to_int(r(0).trunc(), name, span),
        B::Round => to_int(r(0).round(), name, span),
        B::Frac => real_ok(r(0).fract(), span, what),
        B::Min if is_int && matches!(a.get(1), Some(Value::Int(_))) => {
            Ok(Value::Int(iv(0).min(iv(1))))
        }
        B::Max if is_int && matches!(a.get(1), Some(Value::Int(_))) => {
            Ok(Value::Int(iv(0).max(iv(1))))
        }
        B::Min => real_ok(r(0).min(r(1)), span, what),
        B::Max => real_ok(r(0).max(r(1)), span, what),
        B::Clamp if a.iter().all(|x| matches!(x, Value::Int(_))) => {
            domain(iv(1) <= iv(2), "needs lo <= hi")?;
            Ok(Value::Int(iv(0).clamp(iv(1), iv(2))))
        }
        B::Clamp => {
            domain(r(1) <= r(2), "needs lo <= hi")?;
            real_ok(r(0).clamp(r(1), r(2)), span, what)
        }
        B::Mix if matches!(a.first(), Some(Value::Vector(_))) => {
            vec_ok(v(0) + (v(1) - v(0)) * r(2), span, what)
        }
        B::Mix => real_ok(r(0) + (r(1) - r(0)) * r(2), span, what),
        B::Smoothstep => {
            let (e0, e1, x) = (r(0), r(1), r(2));
            if e0 == e1 {
                return Ok(Value::Real(if x < e0 { 0.0 } else { 1.0 }));
            }
            let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
            real_ok(t * t * (3.0 - 2.0 * t), span, what)
        }
        B::ProjX => Ok(Value::Real(v(0).x)),
        B::ProjY => Ok(Value::Real(v(0).y)),
        B::ProjZ => Ok(Value::Real(v(0).z)),
        B::Dot => real_ok(v(0).dot(v(1)), span, what),
        B::Cross => vec_ok(v(0).cross(v(1)), span, what),
        B::Norm => real_ok(v(0).length(), span, what),
        B::Normalize => {
            let l = v(0).length();
            domain(l > 0.0, "of a zero vector")?;
            vec_ok(v(0) / l, span, what)
        }
        B::Vec => vec_ok(DVec3::new(r(0), r(1), r(2)), span, what),
        B::Hasard => real_ok(soltex_noise::hasard(r(0), r(1), r(2), r(3)), span, what),
        B::Noise => real_ok(
            soltex_noise::noise(r(0), r(1), r(2), period(a.get(3), span)?),
            span,
            what,
        ),
        B::Fbm | B::Turbulence => {
            let o = octaves(a.get(3).unwrap_or(&Value::Int(0)), span)?;
            let p = period(a.get(4), span)?;
            let x = if id == B::Fbm {
                soltex_noise::fbm(r(0), r(1), r(2), o, p)
            } else {
                soltex_noise::turbulence(r(0), r(1), r(2), o, p)
            };
            real_ok(x, span, what)
        }
        _ => Err(RtError::new(
            format!("internal error: `{name}` is not a pure built-in"),
            span,
        )),
    }
}
