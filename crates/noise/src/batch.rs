//! Slice-at-a-time forms of the noise functions for the compiled texture code, in `f32`.
//! Owns only the looping; the mathematics is in `hasard.rs` and `perlin.rs`.
//!
//! Each function processes `n = min(len of every slice)` points and leaves the rest of `out`
//! untouched (mismatched lengths are the caller's bug, not a panic). This first version is a
//! scalar loop over the `f64` functions (so results equal the scalar functions rounded to
//! `f32`); a `wide::f32x8` kernel can replace it without changing these signatures.

use crate::{fbm, hasard, noise, turbulence};

fn len4(x: &[f32], y: &[f32], z: &[f32], out: &[f32]) -> usize {
    x.len().min(y.len()).min(z.len()).min(out.len())
}

/// `out[i] = hasard(x[i], y[i], z[i], rep)` for each point.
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

/// `out[i] = noise(x[i], y[i], z[i], period)` for each point.
pub fn noise_batch(x: &[f32], y: &[f32], z: &[f32], period: Option<u32>, out: &mut [f32]) {
    let n = len4(x, y, z, out);
    for i in 0..n {
        out[i] = noise(f64::from(x[i]), f64::from(y[i]), f64::from(z[i]), period) as f32;
    }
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
    let n = len4(x, y, z, out);
    for i in 0..n {
        out[i] = fbm(
            f64::from(x[i]),
            f64::from(y[i]),
            f64::from(z[i]),
            octaves,
            period,
        ) as f32;
    }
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
    let n = len4(x, y, z, out);
    for i in 0..n {
        out[i] = turbulence(
            f64::from(x[i]),
            f64::from(y[i]),
            f64::from(z[i]),
            octaves,
            period,
        ) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_match_scalar_and_respect_lengths() {
        let x: Vec<f32> = (0..100).map(|i| i as f32 * 0.137 - 3.0).collect();
        let y: Vec<f32> = (0..100).map(|i| i as f32 * 0.071).collect();
        let z: Vec<f32> = (0..90).map(|i| 1.0 - i as f32 * 0.05).collect();
        let mut out = vec![-7.0f32; 100];
        noise_batch(&x, &y, &z, Some(4), &mut out);
        for i in 0..90 {
            let s = noise(f64::from(x[i]), f64::from(y[i]), f64::from(z[i]), Some(4)) as f32;
            assert_eq!(out[i], s);
        }
        assert!(out[90..].iter().all(|&v| v == -7.0), "tail untouched");
        hasard_batch(&x, &y, &z, 2.0, &mut out);
        for i in 0..90 {
            let s = hasard(f64::from(x[i]), f64::from(y[i]), f64::from(z[i]), 2.0) as f32;
            assert_eq!(out[i], s);
        }
        fbm_batch(&x, &y, &z, 4, None, &mut out);
        assert_eq!(
            out[5],
            fbm(f64::from(x[5]), f64::from(y[5]), f64::from(z[5]), 4, None) as f32
        );
        turbulence_batch(&x, &y, &z, 4, None, &mut out);
        assert!(out[..90].iter().all(|&v| v >= 0.0));
    }
}
