//! The shading stages over one band's fragments, each a separate pass:
//! material → texture (bump, then `MODIFCOUL`, in `texture.rs`) → lighting → fog →
//! transparency composite and resolve. Knows nothing about rasterisation (see `band`).

use crate::band::{BandFrags, Frag, Raster};
use crate::bump::{TexMap, V3};
use crate::setup::depth_at;
use crate::view::View;
use crate::{Aov, RenderError};
use glam::Vec3;
use soltex_scene::{Refl, Scene, TextureFns};
use wide::f32x8;

/// Initial material of every fragment: the figure's colour, the face's W and n, the figure's
/// transparency parameters, and (`with_t`: when a later pass reads it, the texture pass or a
/// texture-coordinate AOV) the texture coordinate t (SPEC §7.1) or, for a figure without
/// `init_text`, its world coordinates (the figure's object coordinates as drawn). Without
/// `with_t`, t keeps the value the fragment came with.
pub fn material(scene: &Scene, frags: &mut [Frag], transparency_on: bool, with_t: bool) {
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() {
        // Safety: the CPU supports avx2 (checked just above).
        return unsafe { material_avx2(scene, frags, transparency_on, with_t) };
    }
    material_in(scene, frags, transparency_on, with_t)
}

/// [`material`] compiled with AVX2 (the same operations: t's lanes compare, multiply and
/// floor, all exact or correctly rounded in either copy).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn material_avx2(scene: &Scene, frags: &mut [Frag], transparency_on: bool, with_t: bool) {
    material_in(scene, frags, transparency_on, with_t)
}

#[inline(always)]
fn material_in(scene: &Scene, frags: &mut [Frag], transparency_on: bool, with_t: bool) {
    for f in frags.iter_mut() {
        let fig = &scene.figures[f.fig as usize];
        f.color = fig.color;
        let r = fig
            .refl
            .get((f.face as usize).wrapping_sub(1))
            .copied()
            .unwrap_or_default();
        let Refl { w, n } = r;
        f.w = w;
        f.nexp = n;
        match fig.transp {
            Some(t) => {
                f.tmin = t.tmin;
                f.tmax = t.tmax;
                f.m = t.m;
                f.trans = transparency_on;
            }
            // The values every fragment comes with (`Frag::default()`'s, in `attrs` and
            // `band::fragment` alike): nothing to write.
            None => debug_assert!(f.tmin == 0.0 && f.tmax == 0.0 && f.m == 0.0 && !f.trans),
        }
        // Replaced below where the figure has a texture space.
        if with_t {
            f.t = f.p;
        }
    }
    if !with_t {
        return;
    }
    // t eight fragments at a time where eight in a row belong to one textured figure (the
    // same bits as `tex_coord`, see `TexMap::tex_coord`), else one by one.
    let mut map: Option<(u32, TexMap)> = None;
    for chunk in frags.chunks_mut(8) {
        let fig = chunk[0].fig;
        let ts = scene.figures[fig as usize].texture.as_ref();
        let Some(ts) = ts.filter(|_| chunk.len() == 8 && chunk.iter().all(|f| f.fig == fig)) else {
            for f in chunk.iter_mut() {
                if let Some(ts) = &scene.figures[f.fig as usize].texture {
                    f.t = crate::texture::tex_coord(ts, f.p);
                }
            }
            continue;
        };
        if map.as_ref().is_none_or(|m| m.0 != fig) {
            map = Some((fig, TexMap::new(ts)));
        }
        let Some((_, m)) = &map else { continue };
        let t = m.tex_coord(V3::gather(&*chunk, &std::array::from_fn(|l| l), |f| f.p));
        for (l, f) in chunk.iter_mut().enumerate() {
            f.t = t.lane(l);
        }
    }
}

/// Phong as SPEC §6: `I = Ia·C + Σj Lj·C·max(0, N·Lj) + W·Σj Lj·max(0, N·Mj)^n`, with
/// `Lj = −normalize(direction)`, `Mj = normalize(Lj + V)`, V toward the eye, N the shading
/// normal (already facing the eye). Linear and unclamped.
pub fn lighting(scene: &Scene, view: &View, frags: &mut [Frag]) {
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() {
        // Safety: the CPU supports avx2 (checked just above).
        return unsafe { lighting_avx2(scene, view, frags) };
    }
    lighting_in(scene, view, frags)
}

/// [`lighting`] compiled with AVX2: the same lane operations in three-operand form (Rust
/// fuses no multiply and add by itself); the scalar [`lit`] is one copy for both.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lighting_avx2(scene: &Scene, view: &View, frags: &mut [Frag]) {
    lighting_in(scene, view, frags)
}

#[inline(always)]
fn lighting_in(scene: &Scene, view: &View, frags: &mut [Frag]) {
    let lights: Vec<(Vec3, Vec3)> = scene
        .lights
        .iter()
        .filter_map(|l| {
            let d = (-l.direction).try_normalize()?;
            Some((d, l.color))
        })
        .collect();
    let mut chunks = frags.chunks_exact_mut(8);
    for chunk in &mut chunks {
        lit8(scene, view, &lights, chunk);
    }
    for f in chunks.into_remainder() {
        f.lit = lit(scene, view, &lights, f);
    }
}

/// The colour of one fragment after [`lighting`] (`lights`: (L, colour) per light). Never
/// inlined: one compiled copy, whichever copy of the lanes calls it (`f32::max`'s sign of
/// zero is the compiler's choice).
#[inline(never)]
fn lit(scene: &Scene, view: &View, lights: &[(Vec3, Vec3)], f: &Frag) -> Vec3 {
    let c = f.color;
    let n = f.ns;
    let v = view.to_eye(f.p);
    let mut i = scene.ambient * c;
    for &(l, lc) in lights {
        i += lc * c * n.dot(l).max(0.0);
        if f.w != 0.0
            && let Some(m) = (l + v).try_normalize()
        {
            i += f.w * lc * n.dot(m).max(0.0).powf(f.nexp);
        }
    }
    i
}

/// [`lit`] of eight fragments in lanes, the same operations in the same order (so the same
/// bits; `powf` stays the library's, per lane). A lane where `max(0, N·L)` or `max(0, N·M)`
/// meets a zero or a NaN (where `f32::max`'s choice of zero sign is the compiler's) is
/// computed by [`lit`] instead.
#[inline(always)]
fn lit8(scene: &Scene, view: &View, lights: &[(Vec3, Vec3)], chunk: &mut [Frag]) {
    let zero = f32x8::ZERO;
    let idx: [usize; 8] = std::array::from_fn(|l| l);
    let c = V3::gather(chunk, &idx, |f| f.color);
    let n = V3::gather(chunk, &idx, |f| f.ns);
    let v = if view.perspective {
        // `View::to_eye`: (eye − P).normalize_or(−forward).
        let (t, ok) = V3::splat(view.eye)
            .sub(V3::gather(chunk, &idx, |f| f.p))
            .try_normalize();
        V3::select(ok, t, V3::splat(-view.forward))
    } else {
        V3::splat(-view.forward)
    };
    let w = f32x8::from(std::array::from_fn::<f32, 8, _>(|l| chunk[l].w));
    let nexp: [f32; 8] = std::array::from_fn(|l| chunk[l].nexp);
    let mut i = V3::splat(scene.ambient).mul(c);
    let mut scalar = zero.simd_ne(zero);
    for &(l, lc) in lights {
        let (l, lc) = (V3::splat(l), V3::splat(lc));
        let d = n.dot(l);
        scalar |= !(d.simd_gt(zero) | d.simd_lt(zero));
        i = i.add(lc.mul(c).scale(d.simd_gt(zero).select(d, zero)));
        let (m, ok) = l.add(v).try_normalize();
        let on = ok & w.simd_ne(zero);
        if on.any() {
            let e = n.dot(m);
            scalar |= on & !(e.simd_gt(zero) | e.simd_lt(zero));
            let e = e.simd_gt(zero).select(e, zero).to_array();
            let run = on.to_array();
            let pw = f32x8::from(std::array::from_fn::<f32, 8, _>(|k| {
                if run[k] != 0.0 {
                    e[k].powf(nexp[k])
                } else {
                    0.0
                }
            }));
            i = V3::select(on, i.add(lc.scale(w).scale(pw)), i);
        }
    }
    let scalar = scalar.to_array();
    for (k, f) in chunk.iter_mut().enumerate() {
        f.lit = if scalar[k] != 0.0 {
            lit(scene, view, lights, f)
        } else {
            i.lane(k)
        };
    }
}

/// `FOG(point, eye, colour)` over every fragment of the band, one batch (SPEC §7.5).
pub fn fog(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    frags: &mut [Frag],
    pts: &mut Vec<Vec3>,
    cols: &mut Vec<Vec3>,
) -> Result<(), RenderError> {
    let Some(tex) = textures else {
        return Ok(());
    };
    if !(scene.flags.fog && tex.has_fog()) || frags.is_empty() {
        return Ok(());
    }
    pts.clear();
    cols.clear();
    pts.extend(frags.iter().map(|f| f.p));
    cols.extend(frags.iter().map(|f| f.lit));
    tex.fog(scene.camera.eye, pts, cols)
        .map_err(RenderError::Texture)?;
    for (f, c) in frags.iter_mut().zip(cols.iter()) {
        f.lit = *c;
    }
    Ok(())
}

/// Kay–Greenberg transmittance (SPEC §7.4): `T = tmin + (tmax − tmin)·(1 − (1 − |Nz|)^m)`,
/// Nz the shading normal's component along the line of sight; clamped to [0, 1].
#[inline]
pub fn transmittance(f: &Frag, view: &View) -> f32 {
    let nz = f.ns.dot(view.to_eye(f.p)).abs().min(1.0);
    let t = f.tmin + (f.tmax - f.tmin) * (1.0 - (1.0 - nz).powf(f.m));
    if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Where a band writes: its rows of the frame (or region) and of each AOV layer. A row is
/// `width` pixels long and starts at absolute column `x0`; a tile of the band writes only
/// its own columns of each row.
pub struct BandOut<'a> {
    pub x0: u32,
    pub width: u32,
    pub rgba: &'a mut [[f32; 4]],
    pub layers: Vec<(Aov, &'a mut [f32])>,
}

/// Composites each pixel's fragments over the background and writes the band's rows.
/// A pixel whose fragments are all opaque-class has disjoint masks: colour is the
/// coverage-weighted sum plus the background for the uncovered rest. Otherwise every sample
/// is composited on its own: its fragments re-sorted by the exact depth at the sample (ties
/// by surface), front to back, `C = T·C_behind + (1 − T)·C_layer`, down to the first opaque
/// surface or the background.
pub fn resolve(
    scene: &Scene,
    cx: &Raster<'_>,
    band: &BandFrags,
    out: &mut BandOut,
) -> Result<(), RenderError> {
    let Raster { layer_fig, .. } = *cx;
    let rect = band.rect;
    let width = rect.width();
    let bg = scene.background;
    // An empty pixel is the background, transparent; checked once here, not per pixel.
    let empty_px = bg.is_finite() && out.layers.is_empty();
    // No pixel needs the per-sample composite when no figure is drawn as layers.
    let opaque_only = !layer_fig.contains(&true);
    let mut layered = Layered::default();
    let (height, w) = (rect.height() as usize, width as usize);
    let starts = &band.start[..=rect.pixels() as usize];
    for ly in 0..height {
        // Absolute pixel coordinates: sample positions and messages never depend on the band.
        let py = rect.y0 + ly as u32;
        // This row's first pixel in the band's rows.
        let row = ly * out.width as usize + (rect.x0 - out.x0) as usize;
        let row_starts = &starts[ly * w..=(ly + 1) * w];
        let mut lx = 0;
        while lx < w {
            let (a, b) = (row_starts[lx] as usize, row_starts[lx + 1] as usize);
            let o = row + lx;
            if a == b && empty_px {
                // A run of empty pixels (the same start), written in one fill.
                let end = lx
                    + 1
                    + row_starts[lx + 2..]
                        .iter()
                        .take_while(|&&s| s as usize == a)
                        .count();
                out.rgba[o..row + end].fill([bg.x, bg.y, bg.z, 0.0]);
                lx = end;
                continue;
            }
            let fr = &band.frags[a..b];
            let px = rect.x0 + lx as u32;
            let (rgb, alpha) = if fr.is_empty() {
                (bg, 0.0)
            } else if opaque_only || fr.iter().all(|f| !layer_fig[f.fig as usize]) {
                let mut c = Vec3::ZERO;
                let mut cov = 0.0;
                for f in fr {
                    c += f.lit * f.coverage;
                    cov += f.coverage;
                }
                (c + bg * (1.0 - cov).max(0.0), cov.min(1.0))
            } else {
                composite_samples(cx, bg, fr, (px, py), &mut layered)
            };
            // `Vec3::is_finite` without its branches.
            let inf = f32::INFINITY;
            if !((rgb.x.abs() < inf) & (rgb.y.abs() < inf) & (rgb.z.abs() < inf)) {
                return Err(not_finite(scene, fr, px, py));
            }
            out.rgba[o] = [rgb.x, rgb.y, rgb.z, alpha];
            if !out.layers.is_empty() {
                write_aovs(scene, fr.first(), o, &mut out.layers);
            }
            lx += 1;
        }
    }
    Ok(())
}

/// [`composite_samples`]'s buffers, reused from pixel to pixel: one sample's fragments as
/// sort keys (depth, surface, index in one `u128`), each fragment's depth plane and
/// transmittance, and the samples' offsets in the pixel.
#[derive(Default)]
struct Layered {
    order: Vec<u128>,
    planes: Vec<[f64; 3]>,
    trans: Vec<f32>,
    /// `(k + 0.5) / n` for k in 0..n, for `n` (0: not yet computed).
    offsets: (u32, Vec<f64>),
}

/// The sort key of a fragment at a sample: `d` by `f32::total_cmp`'s order, then the surface,
/// then the index, as one integer (so the unsigned order of keys is that lexicographic order).
#[inline]
fn sample_key(d: f32, surf: u32, i: usize) -> u128 {
    // `f32::total_cmp`'s key (a signed integer), shifted to an unsigned one of the same order.
    let b = d.to_bits() as i32;
    let ord = (b ^ ((((b >> 31) as u32) >> 1) as i32)) as u32 ^ 0x8000_0000;
    (u128::from(ord) << 64) | (u128::from(surf) << 32) | i as u128
}

/// A pixel with layer fragments `fr`: every sample composited on its own, its fragments
/// re-sorted by the exact depth at the sample (ties by surface), front to back, down to the
/// first opaque one or the background; the mean colour and the covered share of the samples.
/// A transparent fragment's transmittance ([`transmittance`]) is computed once per pixel.
#[inline(never)]
fn composite_samples(
    cx: &Raster<'_>,
    bg: Vec3,
    fr: &[Frag],
    (px, py): (u32, u32),
    scratch: &mut Layered,
) -> (Vec3, f32) {
    let Layered {
        order,
        planes,
        trans,
        offsets,
    } = scratch;
    let (setup, view, n) = (cx.setup, cx.view, cx.n);
    let nn = (n * n) as usize;
    if offsets.0 != n {
        *offsets = (n, (0..n).map(|k| (k as f64 + 0.5) / n as f64).collect());
    }
    let offs = &offsets.1;
    let mut c = Vec3::ZERO;
    let mut covered = 0u32;
    // Each fragment's depth plane, derived once for all its samples (the same values).
    planes.clear();
    planes.extend(fr.iter().map(|f| setup.depth_plane(view, f.surf)));
    trans.clear();
    trans.extend(
        fr.iter()
            .map(|f| if f.trans { transmittance(f, view) } else { 0.0 }),
    );
    let (pxf, pyf) = (px as f64, py as f64);
    for smp in 0..nn {
        order.clear();
        // `px + ((smp % n) + 0.5) / n`, the same operations.
        let sx = pxf + offs[smp % n as usize];
        let sy = pyf + offs[smp / n as usize];
        for (i, f) in fr.iter().enumerate() {
            if f.mask >> smp & 1 == 1 {
                let d = depth_at(view, &planes[i], sx, sy);
                order.push(sample_key(d as f32, f.surf, i));
            }
        }
        if order.is_empty() {
            c += bg;
            continue;
        }
        covered += 1;
        // Keys are distinct (the index is part of them): any sort gives the one order.
        order.sort_unstable();
        let mut acc = Vec3::ZERO;
        let mut through = 1.0f32;
        for &k in order.iter() {
            let i = k as u32 as usize;
            let f = &fr[i];
            if f.trans {
                let t = trans[i];
                acc += f.lit * (through * (1.0 - t));
                through *= t;
            } else {
                acc += f.lit * through;
                through = 0.0;
                break;
            }
        }
        c += acc + bg * through;
    }
    (c / nn as f32, covered as f32 / nn as f32)
}

/// The error of a pixel whose colour is not finite, naming the figure to blame.
#[cold]
fn not_finite(scene: &Scene, fr: &[Frag], px: u32, py: u32) -> RenderError {
    let culprit = fr.iter().find(|f| !f.lit.is_finite()).or(fr.first());
    let name = culprit
        .map(|f| {
            let fig = &scene.figures[f.fig as usize];
            if fig.name.is_empty() {
                format!("figure #{}", f.fig + 1)
            } else {
                format!("figure '{}'", fig.name)
            }
        })
        .unwrap_or_else(|| "the background".to_string());
    RenderError::NaN(format!(
        "a NaN or infinite colour reached pixel ({px}, {py}) from {name}"
    ))
}

/// The AOV layers' values at pixel `o` of the band's rows, from its front fragment.
fn write_aovs(scene: &Scene, front: Option<&Frag>, o: usize, layers: &mut [(Aov, &mut [f32])]) {
    for (aov, data) in layers.iter_mut() {
        match aov {
            Aov::Depth => data[o] = front.map_or(f32::INFINITY, |f| f.depth),
            Aov::Normal | Aov::Position | Aov::TexCoord => {
                let v = front.map_or(Vec3::ZERO, |f| match aov {
                    Aov::Normal => f.ns,
                    Aov::Position => f.p,
                    // t only where the figure has a texture space (Frame's contract).
                    _ if scene.figures[f.fig as usize].texture.is_some() => f.t,
                    _ => Vec3::ZERO,
                });
                data[3 * o..3 * o + 3].copy_from_slice(&v.to_array());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::{pixel_camera, sphere_scene};
    use soltex_scene::Light;

    /// The keys' unsigned order is (depth by `total_cmp`, surface, index): over signed
    /// zeros, infinities, NaNs, subnormals and equal depths.
    #[test]
    fn sample_keys_sort_as_the_tuples() {
        let ds = [
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::MIN_POSITIVE / 2.0,
            -f32::MIN_POSITIVE / 2.0,
            3.5e7,
            1.0 + f32::EPSILON,
        ];
        let mut items = Vec::new();
        for (k, &d) in ds.iter().enumerate() {
            for surf in [0u32, 7, u32::MAX] {
                items.push((d, surf, items.len() * 3 % 37 + k));
            }
        }
        for a in &items {
            for b in &items {
                let want = a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2));
                let got = sample_key(a.0, a.1, a.2).cmp(&sample_key(b.0, b.1, b.2));
                assert_eq!(got, want, "{a:?} {b:?}");
            }
        }
    }

    /// Lit fragments in lanes against [`lit`], bit for bit: varied normals, points, W and n,
    /// among them W = 0, normals perpendicular to a light (N·L = ±0), a NaN normal, and a
    /// point at the eye; perspective and parallel views, a chunk and a remainder.
    #[test]
    fn lit_lanes_are_the_scalar_lit() {
        let mut seed = 0x9e37_79b9u32;
        let mut next = move || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        for parallel in [false, true] {
            let mut scene = sphere_scene(64, 48, 1);
            if parallel {
                scene.camera = pixel_camera(64, 48);
            }
            scene.lights.push(Light {
                number: 2,
                color: Vec3::new(0.3, 0.5, 0.9),
                direction: Vec3::new(0.0, 0.0, 1.0),
            });
            let view = View::new(&scene.camera, 64, 48).unwrap();
            let mut frags: Vec<Frag> = (0..203)
                .map(|k| {
                    let mut ns = Vec3::new(next(), next(), next()).normalize();
                    match k % 13 {
                        3 => ns = Vec3::X, // ⟂ the second light: N·L = 0
                        5 => ns = Vec3::new(f32::NAN, 0.0, 1.0),
                        _ => {}
                    }
                    Frag {
                        p: if k % 17 == 4 {
                            view.eye
                        } else {
                            Vec3::new(next(), next(), next()) * 80.0
                        },
                        ns,
                        color: Vec3::new(next(), next(), next()).abs(),
                        w: if k % 4 == 0 { 0.0 } else { next().abs() },
                        nexp: 1.0 + 40.0 * next().abs(),
                        ..Frag::default()
                    }
                })
                .collect();
            let lights: Vec<(Vec3, Vec3)> = scene
                .lights
                .iter()
                .filter_map(|l| Some(((-l.direction).try_normalize()?, l.color)))
                .collect();
            let want: Vec<Vec3> = frags
                .iter()
                .map(|f| lit(&scene, &view, &lights, f))
                .collect();
            lighting(&scene, &view, &mut frags);
            for (f, w) in frags.iter().zip(&want) {
                let bits = |v: Vec3| v.to_array().map(f32::to_bits);
                assert_eq!(bits(f.lit), bits(*w), "{f:?}");
            }
        }
    }
}
