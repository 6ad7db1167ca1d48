//! Perlin's improved gradient noise (Perlin 2002, "Improving Noise") with an optional lattice
//! period, and the 1985 sums `fbm` and `turbulence` built on it. Knows nothing about `Hasard`.
//!
//! Without a period this is Perlin's reference implementation bit for bit (his permutation,
//! his 12 gradient directions padded to 16, the quintic fade), so `noise(3.14, 42, 7)` is the
//! well-known 0.136919958784. With a period `p` the integer lattice coordinates are reduced
//! modulo `p` before hashing, so the noise repeats every `p` units on each axis and
//! `noise(p·x, p·y, p·z, Some(p))` tiles the unit cube.

/// Perlin's permutation of 0..256 (from his reference Java code).
pub const PERM: [u8; 256] = [
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69,
    142, 8, 99, 37, 240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219,
    203, 117, 35, 11, 32, 57, 177, 33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175,
    74, 165, 71, 134, 139, 48, 27, 166, 77, 146, 158, 231, 83, 111, 229, 122, 60, 211, 133, 230,
    220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25, 63, 161, 1, 216, 80, 73, 209, 76,
    132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100, 109, 198, 173,
    186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206,
    59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163,
    70, 221, 153, 101, 155, 167, 43, 172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232,
    178, 185, 112, 104, 218, 246, 97, 228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162,
    241, 81, 51, 145, 235, 249, 14, 239, 107, 49, 192, 214, 31, 181, 199, 106, 157, 184, 84, 204,
    176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205, 93, 222, 114, 67, 29, 24, 72, 243, 141,
    128, 195, 78, 66, 215, 61, 156, 180,
];

/// `fbm` and `turbulence` sum at most this many octaves (more would only add terms below
/// 2^-32 and, with a period, overflow the period's doubling); larger requests are clamped.
pub const MAX_OCTAVES: u32 = 32;

#[inline]
pub(crate) fn perm(i: u64) -> u64 {
    u64::from(PERM[(i & 255) as usize])
}

#[inline]
fn hash(ix: u64, iy: u64, iz: u64) -> u64 {
    perm(perm(perm(ix) + (iy & 255)) + (iz & 255))
}

#[inline]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[inline]
fn lerp(t: f64, a: f64, b: f64) -> f64 {
    a + t * (b - a)
}

/// Dot product of the offset with one of Perlin's 12 edge gradients (hash low 4 bits).
#[inline]
pub(crate) fn grad(h: u64, x: f64, y: f64, z: f64) -> f64 {
    let h = h & 15;
    let u = if h < 8 { x } else { y };
    let v = if h < 4 {
        y
    } else if h == 12 || h == 14 {
        x
    } else {
        z
    };
    (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
}

/// Lattice cell along one axis: (cell index mod m, next index mod m, fraction).
#[inline]
fn cell(v: f64, m: u64) -> (u64, u64, f64) {
    let f = v.floor();
    let i = f.rem_euclid(m as f64) as u64 % m;
    (i, (i + 1) % m, v - f)
}

/// Noise with the lattice wrapping every `m` units (`m` = 256 is Perlin's own table period).
pub(crate) fn noise_mod(x: f64, y: f64, z: f64, m: u64) -> f64 {
    if !(x.is_finite() && y.is_finite() && z.is_finite()) {
        return f64::NAN;
    }
    let (x0, x1, fx) = cell(x, m);
    let (y0, y1, fy) = cell(y, m);
    let (z0, z1, fz) = cell(z, m);
    let (u, v, w) = (fade(fx), fade(fy), fade(fz));
    // Trilinear blend of the eight corner gradients (Perlin 2002).
    let n = lerp(
        w,
        lerp(
            v,
            lerp(
                u,
                grad(hash(x0, y0, z0), fx, fy, fz),
                grad(hash(x1, y0, z0), fx - 1.0, fy, fz),
            ),
            lerp(
                u,
                grad(hash(x0, y1, z0), fx, fy - 1.0, fz),
                grad(hash(x1, y1, z0), fx - 1.0, fy - 1.0, fz),
            ),
        ),
        lerp(
            v,
            lerp(
                u,
                grad(hash(x0, y0, z1), fx, fy, fz - 1.0),
                grad(hash(x1, y0, z1), fx - 1.0, fy, fz - 1.0),
            ),
            lerp(
                u,
                grad(hash(x0, y1, z1), fx, fy - 1.0, fz - 1.0),
                grad(hash(x1, y1, z1), fx - 1.0, fy - 1.0, fz - 1.0),
            ),
        ),
    );
    // The sum can slightly exceed 1 in magnitude at rare points; the contract is [-1, 1].
    n.clamp(-1.0, 1.0)
}

pub(crate) fn modulus(period: Option<u32>) -> u64 {
    match period {
        Some(p) if p > 0 => u64::from(p),
        // No period (or the meaningless 0): Perlin's own 256-periodic table.
        _ => 256,
    }
}

/// Perlin's improved noise at (x, y, z): in [-1, 1], exactly 0 at integer lattice points,
/// C² smooth. With `period = Some(p)` (p ≥ 1) it repeats every `p` units on each axis;
/// `Some(0)` and `None` both mean Perlin's own table (which repeats every 256 units).
/// Non-finite input gives NaN.
pub fn noise(x: f64, y: f64, z: f64, period: Option<u32>) -> f64 {
    noise_mod(x, y, z, modulus(period))
}

/// Perlin's 1985 fractal sum `Σ_{i<octaves} noise(2^i·p) / 2^i`, in (−2, 2). With a period
/// p, octave i uses period 2^i·p, so the sum repeats every p units like its first octave.
/// `octaves` is clamped to [`MAX_OCTAVES`]; 0 octaves give 0.
pub fn fbm(x: f64, y: f64, z: f64, octaves: u32, period: Option<u32>) -> f64 {
    sum_octaves(x, y, z, octaves, period, |n| n)
}

/// Perlin's 1985 turbulence `Σ_{i<octaves} |noise(2^i·p)| / 2^i`, in [0, 2); periods and
/// octaves as for [`fbm`].
pub fn turbulence(x: f64, y: f64, z: f64, octaves: u32, period: Option<u32>) -> f64 {
    sum_octaves(x, y, z, octaves, period, f64::abs)
}

#[inline]
fn sum_octaves(
    x: f64,
    y: f64,
    z: f64,
    octaves: u32,
    period: Option<u32>,
    f: impl Fn(f64) -> f64,
) -> f64 {
    let base = match period {
        Some(p) if p > 0 => Some(u64::from(p)),
        _ => None,
    };
    let mut sum = 0.0;
    let mut scale = 1.0;
    for i in 0..octaves.min(MAX_OCTAVES) {
        let m = base.map_or(256, |p| p << i);
        sum += f(noise_mod(x * scale, y * scale, z * scale, m)) / scale;
        scale *= 2.0;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn permutation_is_a_permutation() {
        let mut p: Vec<u8> = PERM.to_vec();
        p.sort_unstable();
        assert_eq!(p, (0..=255u8).collect::<Vec<_>>());
    }

    #[test]
    fn matches_perlins_reference_value() {
        // The value Perlin's ImprovedNoise.java gives for (3.14, 42, 7).
        let n = noise(314.0 / 100.0, 42.0, 7.0, None);
        assert!((n - 0.13691995878400012).abs() < 1e-12, "{n}");
    }

    #[test]
    fn zero_at_lattice_points() {
        for x in -5..5 {
            for y in -5..5 {
                for z in -5..5 {
                    let (x, y, z) = (x as f64, y as f64, z as f64);
                    assert_eq!(noise(x, y, z, None), 0.0);
                    assert_eq!(noise(x, y, z, Some(3)), 0.0);
                }
            }
        }
        assert_eq!(noise(1e9, -7e8, 123456.0, None), 0.0);
    }

    #[test]
    fn not_trivially_zero_and_continuous() {
        let mut max: f64 = 0.0;
        for i in 0..1000 {
            let t = i as f64 * 0.0137;
            let a = noise(t, 0.5 * t + 0.3, 1.7 - t, None);
            let b = noise(t + 1e-6, 0.5 * t + 0.3, 1.7 - t, None);
            assert!((a - b).abs() < 1e-5, "gradient is bounded");
            max = max.max(a.abs());
        }
        assert!(max > 0.3, "{max}");
    }

    #[test]
    fn period_tiles() {
        for p in [1u32, 2, 3, 5, 7, 256, 1000] {
            for i in 0..200 {
                let (x, y, z) = (
                    i as f64 * 0.173 - 5.0,
                    i as f64 * 0.311,
                    2.0 - i as f64 * 0.07,
                );
                let a = noise(x, y, z, Some(p));
                let pf = p as f64;
                for (dx, dy, dz) in [(pf, 0.0, 0.0), (0.0, -pf, 0.0), (0.0, 0.0, 2.0 * pf)] {
                    let b = noise(x + dx, y + dy, z + dz, Some(p));
                    assert!((a - b).abs() < 1e-9, "p={p}: {a} vs {b}");
                }
            }
        }
        // noise(p·x, p·y, p·z, p) matches across the unit cube's faces.
        let p = 4u32;
        let pf = 4.0;
        for i in 0..100 {
            let (y, z) = (i as f64 * 0.0091, i as f64 * 0.0077);
            let a = noise(0.0, pf * y, pf * z, Some(p));
            let b = noise(pf, pf * y, pf * z, Some(p));
            assert!((a - b).abs() < 1e-12);
        }
        assert_eq!(noise(0.3, 0.4, 0.5, Some(0)), noise(0.3, 0.4, 0.5, None));
    }

    #[test]
    fn octave_sums() {
        assert_eq!(fbm(0.3, 0.4, 0.5, 0, None), 0.0);
        assert_eq!(fbm(0.3, 0.4, 0.5, 1, None), noise(0.3, 0.4, 0.5, None));
        let two = noise(0.3, 0.4, 0.5, None) + noise(0.6, 0.8, 1.0, None) / 2.0;
        assert!((fbm(0.3, 0.4, 0.5, 2, None) - two).abs() < 1e-15);
        let two = noise(0.3, 0.4, 0.5, None).abs() + noise(0.6, 0.8, 1.0, None).abs() / 2.0;
        assert!((turbulence(0.3, 0.4, 0.5, 2, None) - two).abs() < 1e-15);
        assert_eq!(
            fbm(0.3, 0.4, 0.5, 1000, None),
            fbm(0.3, 0.4, 0.5, MAX_OCTAVES, None)
        );
        // Periodic sums tile with the base period.
        for i in 0..100 {
            let (x, y, z) = (i as f64 * 0.173, i as f64 * 0.311, i as f64 * 0.07);
            let a = fbm(x, y, z, 6, Some(3));
            let b = fbm(x + 3.0, y - 6.0, z + 3.0, 6, Some(3));
            assert!((a - b).abs() < 1e-9);
            let a = turbulence(x, y, z, 6, Some(3));
            let b = turbulence(x + 3.0, y, z - 3.0, 6, Some(3));
            assert!((a - b).abs() < 1e-9);
        }
        assert!(fbm(f64::NAN, 0.0, 0.0, 3, None).is_nan());
    }

    proptest! {
        #[test]
        fn noise_in_range(x in -1e4f64..1e4, y in -1e4f64..1e4, z in -1e4f64..1e4,
                          p in proptest::option::of(0u32..50)) {
            let n = noise(x, y, z, p);
            prop_assert!((-1.0..=1.0).contains(&n));
        }

        #[test]
        fn sums_in_range(x in -100f64..100.0, y in -100f64..100.0, z in -100f64..100.0,
                         oct in 0u32..12, p in proptest::option::of(1u32..20)) {
            let f = fbm(x, y, z, oct, p);
            prop_assert!(f > -2.0 && f < 2.0);
            let t = turbulence(x, y, z, oct, p);
            prop_assert!((0.0..2.0).contains(&t));
        }

        #[test]
        fn zero_on_lattice(x in -1000i32..1000, y in -1000i32..1000, z in -1000i32..1000,
                           p in proptest::option::of(0u32..50)) {
            prop_assert_eq!(noise(x as f64, y as f64, z as f64, p), 0.0);
        }
    }
}
