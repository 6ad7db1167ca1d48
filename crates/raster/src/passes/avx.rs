//! The AVX2 copies of the lighting pass's lanes (`passes::lit8`) and of the material
//! pass's texture coordinates (bump.rs's `TexMap::tex_coord`), on 256-bit registers
//! (lanes256.rs): each `f32x8` operation of the baseline copy is the one AVX instruction that
//! is its IEEE operation, in the same order, so the same bits (tested below against the
//! baseline copies on random and extreme inputs). Owns nothing else; the baseline copies,
//! the scalar `lit` and the passes themselves are passes.rs's.

use super::Lit8;
use crate::band::Frag;
use crate::lanes256::{Avx2, F8, L, Offsets, W3, finite};
use crate::texspace::FACE_TOLERANCE;
use crate::view::View;
use glam::Vec3;
use soltex_scene::{Scene, TextureSpace};
use std::mem::offset_of;

/// f32s per fragment record.
const STRIDE: usize = size_of::<Frag>() / 4;

/// The element offsets of a chunk's eight fragments.
#[inline(always)]
fn frag_offsets(k: Avx2) -> Offsets {
    const { assert!(size_of::<Frag>().is_multiple_of(4)) };
    k.offsets(&std::array::from_fn(|l| (l * STRIDE) as i32))
}

/// The `f32` field at byte offset `at` of a chunk's eight fragments (one gather).
#[inline(always)]
fn field(k: Avx2, chunk: &[Frag], at: usize) -> F8 {
    assert!(chunk.len() == L);
    // Safety: every lane reads the field of one of the chunk's eight fragments.
    unsafe { k.gather(chunk.as_ptr().cast::<f32>().add(at / 4), frag_offsets(k)) }
}

/// The `Vec3` field at byte offset `at` of a chunk's eight fragments (three gathers).
#[inline(always)]
fn field3(k: Avx2, chunk: &[Frag], at: usize) -> W3 {
    assert!(chunk.len() == L);
    // Safety: every lane reads the three floats of the field of one of the chunk's
    // eight fragments.
    unsafe { k.gather3(chunk.as_ptr().cast::<f32>().add(at / 4), frag_offsets(k)) }
}

/// [`super::lit8`] on 256-bit registers.
#[inline(always)]
pub(super) fn lit8(
    k: Avx2,
    scene: &Scene,
    view: &View,
    lights: &[(Vec3, Vec3)],
    chunk: &[Frag],
) -> Lit8 {
    let zero = k.zero();
    let c = field3(k, chunk, offset_of!(Frag, color));
    let n = field3(k, chunk, offset_of!(Frag, ns));
    let v = if view.perspective {
        let (t, ok) = k
            .w3(view.eye)
            .sub(field3(k, chunk, offset_of!(Frag, p)))
            .try_normalize(k);
        W3::select(ok, t, k.w3(-view.forward))
    } else {
        k.w3(-view.forward)
    };
    let w = field(k, chunk, offset_of!(Frag, w));
    let nexp: [f32; L] = std::array::from_fn(|l| chunk[l].nexp);
    let mut i = k.w3(scene.ambient).mul(c);
    let mut scalar = zero.simd_ne(zero);
    for &(l, lc) in lights {
        let (l, lc) = (k.w3(l), k.w3(lc));
        let d = n.dot(l);
        scalar = scalar | !(d.simd_gt(zero) | d.simd_lt(zero));
        i = i.add(lc.mul(c).scale(d.simd_gt(zero).select(d, zero)));
        let (m, ok) = l.add(v).try_normalize(k);
        let on = ok & w.simd_ne(zero);
        if on.any() {
            let e = n.dot(m);
            scalar = scalar | (on & !(e.simd_gt(zero) | e.simd_lt(zero)));
            let e = e.simd_gt(zero).select(e, zero).to_array();
            let run = on.bitmask();
            let pw = k.load(&std::array::from_fn(|j| {
                if run >> j & 1 != 0 {
                    e[j].powf(nexp[j])
                } else {
                    0.0
                }
            }));
            i = W3::select(on, i.add(lc.scale(w).scale(pw)), i);
        }
    }
    (i.to_arrays(), scalar.bitmask())
}

/// `TexMap::tex_coord`'s `wrap` of one coordinate (a function, not a closure: a closure
/// here was compiled without AVX, and its intrinsics were calls).
#[inline(always)]
fn wrap(k: Avx2, v: F8) -> F8 {
    let (zero, one) = (k.zero(), k.splat(1.0));
    let kept = v.simd_lt(zero).select(zero, v.simd_gt(one).select(one, v));
    let inside = v.simd_ge(k.splat(-FACE_TOLERANCE)) & v.simd_le(k.splat(1.0 + FACE_TOLERANCE));
    if inside.bitmask() == 0xff {
        return kept;
    }
    let frac = v - v.floor();
    inside.select(kept, finite(v).select(frac, zero))
}

/// bump.rs's `TexMap` (the texture space's map from world points to t) on 256-bit
/// registers.
pub(super) struct TexMap {
    k: Avx2,
    cols: [W3; 3],
    translation: W3,
    min: W3,
    inv_extent: W3,
}

impl TexMap {
    #[inline(always)]
    pub(super) fn new(k: Avx2, ts: &TextureSpace) -> TexMap {
        let m = ts.init_from_world;
        TexMap {
            k,
            cols: [
                k.w3(m.matrix3.x_axis.into()),
                k.w3(m.matrix3.y_axis.into()),
                k.w3(m.matrix3.z_axis.into()),
            ],
            translation: k.w3(m.translation.into()),
            min: k.w3(ts.min),
            inv_extent: k.w3(ts.extent.recip()),
        }
    }

    /// `TexMap::tex_coord` of a chunk's eight points, written to their `t` (the same
    /// bits: the affine map `((a·x + b·y) + c·z) + t`, then `wrap` with `f32::clamp`'s
    /// comparisons; `floor` is `roundps`, exact as the baseline's).
    #[inline(always)]
    pub(super) fn tex_coords(&self, chunk: &mut [Frag]) {
        let k = self.k;
        let p = field3(k, chunk, offset_of!(Frag, p));
        let [a, b, c] = self.cols;
        let q = a
            .scale(p.x)
            .add(b.scale(p.y))
            .add(c.scale(p.z))
            .add(self.translation);
        let t = W3 {
            x: wrap(k, (q.x.abs() - self.min.x) * self.inv_extent.x),
            y: wrap(k, (q.y.abs() - self.min.y) * self.inv_extent.y),
            z: wrap(k, (q.z.abs() - self.min.z) * self.inv_extent.z),
        };
        let [x, y, z] = t.to_arrays();
        for (l, f) in chunk.iter_mut().enumerate() {
            f.t = Vec3::new(x[l], y[l], z[l]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Lit8, lit8};
    use super::TexMap as TexMap256;
    use super::*;
    use crate::bump::{TexMap, V3};
    use crate::tests::{pixel_camera, sphere_scene};

    /// The AVX2 copy of [`lit8`] against the baseline copy, bit for bit (every NaN as one:
    /// see `lanes256::testing::nan_bits`), the colours of
    /// every lane (also those [`lit`] recomputes) and the mask of those: ordinary chunks
    /// (unit normals, W = 0 in a quarter of the fragments, one to four lights), then with a
    /// share of the colours, normals, points, W, n, lights, ambient and eye replaced by NaN,
    /// ±∞, ±0, subnormals, huge values and random bits; perspective and parallel views.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lit8_is_the_baseline_lit8() {
        use crate::lanes256::testing::{has_avx2, nan_bits, value, wild3};
        if !has_avx2() {
            return;
        }
        type Lights<'a> = &'a [(Vec3, Vec3)];
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(scene: &Scene, view: &View, lights: Lights, chunk: &[Frag]) -> Lit8 {
            // Safety: the test runs only on a CPU with AVX2.
            super::lit8(unsafe { Avx2::assume() }, scene, view, lights, chunk)
        }
        let mut scene = sphere_scene(64, 48, 1);
        let views = [
            View::new(&scene.camera, 64, 48).unwrap(),
            View::new(&pixel_camera(64, 48), 64, 48).unwrap(),
        ];
        let mut r = crate::tests::xorshift(0x0bad_5eed_1234_5678);
        let (mut lanes, mut scalar) = (0u32, 0u32);
        for case in 0..20_000 {
            let wild = [0.0, 0.0, 0.01, 0.3][case % 4];
            let mut view = views[case / 4 % 2];
            if wild > 0.0 && r().is_multiple_of(4) {
                view.eye = wild3(&mut r, wild, 200.0);
                view.forward = wild3(&mut r, wild, 1.0);
            }
            scene.ambient = wild3(&mut r, wild, 1.0).abs();
            let lights: Vec<(Vec3, Vec3)> = (0..1 + r() % 4)
                .map(|_| {
                    let d = wild3(&mut r, wild, 1.0);
                    let d = if r().is_multiple_of(8) {
                        d
                    } else {
                        d.normalize_or(Vec3::Z)
                    };
                    (d, wild3(&mut r, wild, 1.0).abs())
                })
                .collect();
            let chunk: Vec<Frag> = (0..8)
                .map(|_| {
                    let ns = wild3(&mut r, wild, 1.0);
                    Frag {
                        p: wild3(&mut r, wild, 80.0),
                        ns: if r().is_multiple_of(8) {
                            ns
                        } else {
                            ns.normalize_or(Vec3::X)
                        },
                        color: wild3(&mut r, wild, 1.0).abs(),
                        w: if r().is_multiple_of(4) {
                            0.0
                        } else {
                            value(&mut r, wild, 1.0).abs()
                        },
                        nexp: 1.0 + 40.0 * value(&mut r, wild, 1.0).abs(),
                        ..Frag::default()
                    }
                })
                .collect();
            let want = lit8(&scene, &view, &lights, &chunk);
            // Safety: as above.
            let got = unsafe { avx2(&scene, &view, &lights, &chunk) };
            let bits = |(c, m): Lit8| (c.map(|c| c.map(nan_bits)), m);
            assert_eq!(bits(got), bits(want), "case {case}: {lights:?} {chunk:?}");
            scalar += want.1.count_ones();
            lanes += 8 - want.1.count_ones();
        }
        assert!(
            lanes > 50_000 && scalar > 5_000,
            "{lanes} lanes, {scalar} scalar"
        );
    }

    /// The AVX2 copy of the material pass's texture coordinates against bump.rs's
    /// `TexMap::tex_coord` (the baseline copy), bit for bit (every NaN as one: see
    /// `lanes256::testing::nan_bits`; `wrap` makes 0 of a NaN, so none is expected): points
    /// inside the texture space (every lane inside, the early return), around it and far
    /// out, and maps, boxes and points with NaN, ±∞, ±0, subnormals, huge values and random
    /// bits among their floats.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_tex_coords_are_the_baseline() {
        use crate::lanes256::testing::{has_avx2, nan_bits, wild3};
        use glam::{Affine3A, Vec3A};
        use soltex_scene::TextureSpace;
        if !has_avx2() {
            return;
        }
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(ts: &TextureSpace, chunk: &mut [Frag]) {
            // Safety: the test runs only on a CPU with AVX2.
            TexMap256::new(unsafe { Avx2::assume() }, ts).tex_coords(chunk)
        }
        let mut r = crate::tests::xorshift(0x7e57_c00d_0000_0001);
        let mut all_inside = 0;
        for case in 0..20_000 {
            let wild = [0.0, 0.0, 0.01, 0.3][case % 4];
            let inside = case % 8 == 0;
            let ts = if inside {
                TextureSpace {
                    min: Vec3::ZERO,
                    extent: Vec3::ONE,
                    init_from_world: Affine3A::IDENTITY,
                    table_size: None,
                }
            } else {
                let (min, extent) = (wild3(&mut r, wild, 1.0), wild3(&mut r, wild, 10.0));
                let mut c = || Vec3A::from(wild3(&mut r, wild, 2.0));
                TextureSpace {
                    min,
                    extent,
                    init_from_world: Affine3A::from_cols(c(), c(), c(), c()),
                    table_size: None,
                }
            };
            let scale = [1.0, 10.0, 1.0e6][case % 3];
            let mut chunk: Vec<Frag> = (0..8)
                .map(|_| Frag {
                    p: if inside {
                        wild3(&mut r, 0.0, 1.0).abs()
                    } else {
                        wild3(&mut r, wild, scale)
                    },
                    ..Frag::default()
                })
                .collect();
            let want =
                TexMap::new(&ts)
                    .tex_coord(V3::gather(&chunk, &std::array::from_fn(|l| l), |f| f.p));
            // Safety: as above.
            unsafe { avx2(&ts, &mut chunk) };
            for (l, f) in chunk.iter().enumerate() {
                let bits = |v: Vec3| v.to_array().map(nan_bits);
                assert_eq!(
                    bits(f.t),
                    bits(want.lane(l)),
                    "case {case} lane {l}: {ts:?} {f:?}"
                );
            }
            if inside {
                all_inside += 1;
            }
        }
        assert!(all_inside > 1000);
    }
}
