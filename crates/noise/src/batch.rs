//! Slice-at-a-time forms of the noise functions for the compiled texture code, in `f32`.
//! Owns the looping and the `wide::f32x8` kernel of Perlin noise; the definitions are in
//! `hasard.rs` and `perlin.rs`.
//!
//! Each function processes `n = min(len of every slice)` points and leaves the rest of `out`
//! untouched (mismatched lengths are the caller's bug, not a panic).
//!
//! - `noise_batch`, `fbm_batch`, `turbulence_batch`: eight points at a time in `f32x8` (floor,
//!   fade, gradient dot products and the trilinear blend); the lattice hashing is a per-lane
//!   table walk, as there is no gather. Lanes with a coordinate that is not finite or beyond
//!   ±2^23 (where `f32` has no fraction left) take the scalar `f64` path. Results agree with
//!   the scalar functions to about 1e-6 (tested).
//! - `hasard_batch`: a scalar loop over the `f64` function. Hasard is six table reads and five
//!   lerps, and it is discontinuous at cell faces, so an `f32` kernel would buy little and
//!   could disagree with the interpreter by a whole jump next to a face; the loop keeps them
//!   bit-identical after rounding.

use crate::hasard;
use crate::lanes;
use crate::perlin::{MAX_OCTAVES, modulus, noise_mod, perm};
use wide::f32x8;

fn len4(x: &[f32], y: &[f32], z: &[f32], out: &[f32]) -> usize {
    x.len().min(y.len()).min(z.len()).min(out.len())
}

/// `out[i] = hasard(x[i], y[i], z[i], rep)` for each point (scalar loop, see the module doc).
pub fn hasard_batch(x: &[f32], y: &[f32], z: &[f32], rep: f32, out: &mut [f32]) {
    let n = len4(x, y, z, out);
    for i in 0..n {
        out[i] = hasard(
            f64::from(x[i]),
            f64::from(y[i]),
            f64::from(z[i]),
            f64::from(rep),
        ) as f32;
    }
}

/// Gradient of hash value `h & 15` as a vector: `grad(h, x, y, z) = G[h]·(x, y, z)`.
const GRAD: [[f32; 3]; 16] = [
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [-1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [-1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, -1.0, 1.0],
    [0.0, 1.0, -1.0],
    [0.0, -1.0, -1.0],
    [1.0, 1.0, 0.0],
    [0.0, -1.0, 1.0],
    [-1.0, 1.0, 0.0],
    [0.0, -1.0, -1.0],
];

/// Largest magnitude the `f32` kernel accepts: beyond it `f32` has no fractional bits.
const SIMD_LIMIT: f32 = 8_388_608.0; // 2^23

#[inline]
fn fade8(t: f32x8) -> f32x8 {
    t * t * t * (t * (t * f32x8::splat(6.0) - f32x8::splat(15.0)) + f32x8::splat(10.0))
}

#[inline]
fn lerp8(t: f32x8, a: f32x8, b: f32x8) -> f32x8 {
    a + t * (b - a)
}

/// Perlin noise of eight points with the lattice wrapping every `m` units (the kernel).
#[inline]
fn noise8(x: [f32; 8], y: [f32; 8], z: [f32; 8], m: u64) -> [f32; 8] {
    let ok = |v: f32| v.is_finite() && v.abs() < SIMD_LIMIT;
    let good: [bool; 8] = std::array::from_fn(|l| ok(x[l]) && ok(y[l]) && ok(z[l]));
    // Out-of-range lanes are computed as 0 here and replaced by the scalar path below.
    let clean = |a: [f32; 8]| f32x8::new(std::array::from_fn(|l| if good[l] { a[l] } else { 0.0 }));
    let (vx, vy, vz) = (clean(x), clean(y), clean(z));
    let (x0, y0, z0) = (lanes::floor(vx), lanes::floor(vy), lanes::floor(vz));
    let (fx, fy, fz) = (vx - x0, vy - y0, vz - z0);
    let (x0, y0, z0) = (x0.to_array(), y0.to_array(), z0.to_array());
    // Corner gradients, per corner and axis, one lane per point. Corner c has offsets
    // (c & 1, c >> 1 & 1, c >> 2 & 1).
    let mut g = [[[0.0f32; 8]; 3]; 8];
    let mm = m as i64;
    let pow2 = m.is_power_of_two();
    for l in 0..8 {
        let cell = |v: f32| {
            let i = if pow2 {
                (v as i64 as u64) & (m - 1)
            } else {
                (v as i64).rem_euclid(mm) as u64
            };
            [i, if i + 1 == m { 0 } else { i + 1 }]
        };
        let (cx, cy, cz) = (cell(x0[l]), cell(y0[l]), cell(z0[l]));
        // Perlin's nested hash P[P[P[x] + y] + z], sharing the inner lookups between corners.
        let px = [perm(cx[0]), perm(cx[1])];
        let pxy = [
            perm(px[0] + (cy[0] & 255)),
            perm(px[1] + (cy[0] & 255)),
            perm(px[0] + (cy[1] & 255)),
            perm(px[1] + (cy[1] & 255)),
        ];
        for (c, gc) in g.iter_mut().enumerate() {
            let h = perm(pxy[c & 3] + (cz[(c >> 2) & 1] & 255)) & 15;
            let v = GRAD[h as usize];
            gc[0][l] = v[0];
            gc[1][l] = v[1];
            gc[2][l] = v[2];
        }
    }
    let one = f32x8::splat(1.0);
    let dot = |c: usize| {
        let ox = if c & 1 == 0 { fx } else { fx - one };
        let oy = if (c >> 1) & 1 == 0 { fy } else { fy - one };
        let oz = if (c >> 2) & 1 == 0 { fz } else { fz - one };
        f32x8::new(g[c][0]) * ox + f32x8::new(g[c][1]) * oy + f32x8::new(g[c][2]) * oz
    };
    let (u, v, w) = (fade8(fx), fade8(fy), fade8(fz));
    // The same trilinear blend as the scalar code (Perlin 2002).
    let n = lerp8(
        w,
        lerp8(v, lerp8(u, dot(0), dot(1)), lerp8(u, dot(2), dot(3))),
        lerp8(v, lerp8(u, dot(4), dot(5)), lerp8(u, dot(6), dot(7))),
    );
    let mut out = n.max(f32x8::splat(-1.0)).min(one).to_array();
    for l in 0..8 {
        if !good[l] {
            out[l] = noise_mod(f64::from(x[l]), f64::from(y[l]), f64::from(z[l]), m) as f32;
        }
    }
    out
}

#[inline]
fn chunk(s: &[f32], i: usize) -> [f32; 8] {
    std::array::from_fn(|l| s[i + l])
}

/// Apply `kernel` to eight points at a time and `scalar` to the remainder.
#[inline]
fn drive(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    out: &mut [f32],
    kernel: impl Fn([f32; 8], [f32; 8], [f32; 8]) -> [f32; 8],
) {
    let n = len4(x, y, z, out);
    let mut i = 0;
    while i + 8 <= n {
        out[i..i + 8].copy_from_slice(&kernel(chunk(x, i), chunk(y, i), chunk(z, i)));
        i += 8;
    }
    if i < n {
        // Pad the tail to a full chunk with zeros (a lattice point) and keep what is needed.
        let pad = |s: &[f32]| -> [f32; 8] {
            std::array::from_fn(|l| s.get(i + l).copied().unwrap_or(0.0))
        };
        let r = kernel(pad(&x[..n]), pad(&y[..n]), pad(&z[..n]));
        out[i..n].copy_from_slice(&r[..n - i]);
    }
}

/// `out[i] = noise(x[i], y[i], z[i], period)` for each point.
pub fn noise_batch(x: &[f32], y: &[f32], z: &[f32], period: Option<u32>, out: &mut [f32]) {
    let m = modulus(period);
    drive(x, y, z, out, |a, b, c| noise8(a, b, c, m));
}

/// Octave sum over the kernel: `Σ f(noise(2^i p; 2^i·period)) / 2^i`, as `perlin::sum_octaves`.
#[inline]
fn octaves8(
    x: [f32; 8],
    y: [f32; 8],
    z: [f32; 8],
    octaves: u32,
    period: Option<u32>,
    abs: bool,
) -> [f32; 8] {
    let base = match period {
        Some(p) if p > 0 => Some(u64::from(p)),
        _ => None,
    };
    let mut sum = f32x8::splat(0.0);
    let mut scale = 1.0f32;
    for i in 0..octaves.min(MAX_OCTAVES) {
        let m = base.map_or(256, |p| p << i);
        let s = |a: [f32; 8]| a.map(|v| v * scale);
        let n = f32x8::new(noise8(s(x), s(y), s(z), m));
        sum += if abs { n.abs() } else { n } * f32x8::splat(1.0 / scale);
        scale *= 2.0;
    }
    sum.to_array()
}

/// `out[i] = fbm(x[i], y[i], z[i], octaves, period)` for each point.
pub fn fbm_batch(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    octaves: u32,
    period: Option<u32>,
    out: &mut [f32],
) {
    drive(x, y, z, out, |a, b, c| {
        octaves8(a, b, c, octaves, period, false)
    });
}

/// `out[i] = turbulence(x[i], y[i], z[i], octaves, period)` for each point.
pub fn turbulence_batch(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    octaves: u32,
    period: Option<u32>,
    out: &mut [f32],
) {
    drive(x, y, z, out, |a, b, c| {
        octaves8(a, b, c, octaves, period, true)
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perlin::grad;
    use crate::{fbm, noise, turbulence};

    fn points(n: usize, spread: f32) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let mut s: u64 = 12345;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 2.0 * spread
        };
        let x = (0..n).map(|_| next()).collect();
        let y = (0..n).map(|_| next()).collect();
        let z = (0..n).map(|_| next()).collect();
        (x, y, z)
    }

    #[test]
    fn gradient_table_matches_grad() {
        for (h, g) in GRAD.iter().enumerate() {
            let h = h as u64;
            assert_eq!(grad(h, 1.0, 0.0, 0.0) as f32, g[0]);
            assert_eq!(grad(h, 0.0, 1.0, 0.0) as f32, g[1]);
            assert_eq!(grad(h, 0.0, 0.0, 1.0) as f32, g[2]);
        }
    }

    #[test]
    fn noise_kernel_matches_scalar() {
        for spread in [1.0f32, 10.0, 300.0, 1e5] {
            let (x, y, z) = points(1003, spread);
            for period in [None, Some(1), Some(3), Some(256), Some(1000)] {
                let mut out = vec![0.0f32; 1003];
                noise_batch(&x, &y, &z, period, &mut out);
                for i in 0..1003 {
                    let s = noise(f64::from(x[i]), f64::from(y[i]), f64::from(z[i]), period);
                    assert!(
                        (f64::from(out[i]) - s).abs() < 2e-6,
                        "{i} {period:?}: {} vs {s}",
                        out[i]
                    );
                }
            }
        }
        // Lanes the kernel cannot take go through the scalar path.
        let x = [
            0.5,
            f32::NAN,
            1e9,
            -3e7,
            0.25,
            0.75,
            f32::INFINITY,
            2.5,
            0.1,
        ];
        let y = [0.3f32; 9];
        let z = [0.7f32; 9];
        let mut out = [0.0f32; 9];
        noise_batch(&x, &y, &z, None, &mut out);
        for i in 0..9 {
            let s = noise(f64::from(x[i]), 0.3f32.into(), 0.7f32.into(), None) as f32;
            assert!(
                s.is_nan() && out[i].is_nan() || (s - out[i]).abs() < 2e-6,
                "{i}"
            );
        }
    }

    #[test]
    fn octave_kernels_match_scalar() {
        let (x, y, z) = points(77, 20.0);
        let mut out = vec![0.0f32; 77];
        for (oct, period) in [(0, None), (1, None), (5, None), (6, Some(4)), (40, None)] {
            fbm_batch(&x, &y, &z, oct, period, &mut out);
            for i in 0..77 {
                let s = fbm(
                    f64::from(x[i]),
                    f64::from(y[i]),
                    f64::from(z[i]),
                    oct,
                    period,
                );
                assert!(
                    (f64::from(out[i]) - s).abs() < 1e-5,
                    "fbm {oct}: {} vs {s}",
                    out[i]
                );
            }
            turbulence_batch(&x, &y, &z, oct, period, &mut out);
            for i in 0..77 {
                let s = turbulence(
                    f64::from(x[i]),
                    f64::from(y[i]),
                    f64::from(z[i]),
                    oct,
                    period,
                );
                assert!(
                    (f64::from(out[i]) - s).abs() < 1e-5,
                    "turb {oct}: {} vs {s}",
                    out[i]
                );
            }
        }
    }

    #[test]
    fn batches_respect_lengths() {
        let (x, y, _) = points(100, 3.0);
        let (z, _, _) = points(90, 3.0);
        let mut out = vec![-7.0f32; 100];
        noise_batch(&x, &y, &z, Some(4), &mut out);
        assert!(out[90..].iter().all(|&v| v == -7.0), "tail untouched");
        hasard_batch(&x, &y, &z, 2.0, &mut out);
        for i in 0..90 {
            let s = hasard(f64::from(x[i]), f64::from(y[i]), f64::from(z[i]), 2.0) as f32;
            assert_eq!(out[i], s);
        }
        assert!(out[90..].iter().all(|&v| v == -7.0));
        noise_batch(&[], &[], &[], None, &mut out);
        let mut short = [0.0f32; 3];
        fbm_batch(&x, &y, &z, 3, None, &mut short);
        turbulence_batch(&x, &y, &z, 3, None, &mut short);
        assert!(short.iter().all(|v| (0.0..2.0).contains(v)));
    }
}

#[cfg(test)]
mod timing {
    /// Rough throughput check, run by hand: `cargo test -p soltex-noise --release -- --ignored
    /// --nocapture`.
    #[test]
    #[ignore]
    fn noise_throughput() {
        let n = 1 << 16;
        let x: Vec<f32> = (0..n).map(|i| i as f32 * 0.013).collect();
        let y: Vec<f32> = (0..n).map(|i| i as f32 * 0.007 + 0.3).collect();
        let z: Vec<f32> = (0..n).map(|i| 5.0 - i as f32 * 0.011).collect();
        let mut out = vec![0.0f32; n];
        // Time on this thread's CPU (the machine is shared, wall time is meaningless).
        let cpu_ns = || -> f64 {
            std::fs::read_to_string("/proc/thread-self/schedstat")
                .ok()
                .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
                .unwrap_or(0.0)
        };
        let t = cpu_ns();
        for _ in 0..20 {
            super::noise_batch(&x, &y, &z, None, &mut out);
        }
        let simd = (cpu_ns() - t) / (20.0 * n as f64);
        let t = cpu_ns();
        let mut acc = 0.0;
        for _ in 0..20 {
            for i in 0..n {
                acc += crate::noise(x[i].into(), y[i].into(), z[i].into(), None);
            }
        }
        let scalar = (cpu_ns() - t) / (20.0 * n as f64);
        eprintln!("noise: batch {simd:.1} ns/point, scalar f64 {scalar:.1} ns/point ({acc})");
    }
}
