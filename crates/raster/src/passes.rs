//! The shading stages over one band's fragments, each a separate pass:
//! material → texture (bump, then `MODIFCOUL`, in `texture.rs`) → lighting → fog →
//! transparency composite and resolve. Knows nothing about rasterisation (see `band`).

use crate::band::{BandFrags, Frag, Raster, full_mask};
use crate::bump::{TexMap, V3};
#[cfg(target_arch = "x86_64")]
use crate::lanes256::Avx2;
use crate::setup::depth_at;
use crate::view::View;
use crate::{Aov, RenderError};
use glam::Vec3;
use soltex_scene::{Refl, Scene, TextureFns};
use wide::f32x8;

/// The AVX2 copies of `lit8` and of the material pass's t, on 256-bit registers.
#[cfg(target_arch = "x86_64")]
mod avx;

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
    material_in::<false>(scene, frags, transparency_on, with_t)
}

/// [`material`] compiled with AVX2 (the same operations: t's lanes compare, multiply and
/// floor, all exact or correctly rounded in either copy; on 256-bit registers, `avx::TexMap`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn material_avx2(scene: &Scene, frags: &mut [Frag], transparency_on: bool, with_t: bool) {
    material_in::<true>(scene, frags, transparency_on, with_t)
}

#[inline(always)]
fn material_in<const AVX2: bool>(
    scene: &Scene,
    frags: &mut [Frag],
    transparency_on: bool,
    with_t: bool,
) {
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
    #[cfg(target_arch = "x86_64")]
    let mut map256: Option<(u32, avx::TexMap)> = None;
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
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            if map256.as_ref().is_none_or(|m| m.0 != fig) {
                // Safety: `AVX2` is true only in `material_avx2` (the CPU has avx2).
                map256 = Some((fig, avx::TexMap::new(unsafe { Avx2::assume() }, ts)));
            }
            if let Some((_, m)) = &map256 {
                m.tex_coords(chunk);
            }
            continue;
        }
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
    lighting_in::<false>(scene, view, frags)
}

/// [`lighting`] compiled with AVX2: the same lane operations on 256-bit registers
/// ([`avx::lit8`]); the scalar [`lit`] is one copy for both.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lighting_avx2(scene: &Scene, view: &View, frags: &mut [Frag]) {
    lighting_in::<true>(scene, view, frags)
}

#[inline(always)]
fn lighting_in<const AVX2: bool>(scene: &Scene, view: &View, frags: &mut [Frag]) {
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
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // Safety: `AVX2` is true only in `lighting_avx2` (the CPU has avx2).
            let k = unsafe { Avx2::assume() };
            let lanes = avx::lit8(k, scene, view, &lights, chunk);
            store_lit8(scene, view, &lights, chunk, lanes);
            continue;
        }
        let lanes = lit8(scene, view, &lights, chunk);
        store_lit8(scene, view, &lights, chunk, lanes);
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

/// What [`lit8`] gives for eight fragments: the colours (x, y, z columns) and, bit `l`,
/// the lanes that [`lit`] computes instead.
type Lit8 = ([[f32; 8]; 3], u32);

/// Writes a chunk's colours: the lanes', or [`lit`]'s for the lanes it must compute.
#[inline(always)]
fn store_lit8(
    scene: &Scene,
    view: &View,
    lights: &[(Vec3, Vec3)],
    chunk: &mut [Frag],
    lanes: Lit8,
) {
    let ([x, y, z], scalar) = lanes;
    for (k, f) in chunk.iter_mut().enumerate() {
        f.lit = if scalar >> k & 1 != 0 {
            lit(scene, view, lights, f)
        } else {
            Vec3::new(x[k], y[k], z[k])
        };
    }
}

/// [`lit`] of eight fragments in lanes, the same operations in the same order (so the same
/// bits; `powf` stays the library's, per lane). A lane where `max(0, N·L)` or `max(0, N·M)`
/// meets a zero or a NaN (where `f32::max`'s choice of zero sign is the compiler's) is
/// to be computed by [`lit`] instead (the mask returned).
#[inline(always)]
fn lit8(scene: &Scene, view: &View, lights: &[(Vec3, Vec3)], chunk: &[Frag]) -> Lit8 {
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
    ([i.x, i.y, i.z].map(f32x8::to_array), scalar.to_bitmask())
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

/// [`composite_samples`]'s buffers, reused from pixel to pixel (and through a band): the
/// pixel's fragments as compact records, one sample's transparent keys, the samples' offsets
/// and a small cache of depth planes by surface (a surface is in several neighbouring pixels).
#[derive(Default)]
struct Layered {
    /// Per fragment of the pixel, what the per-sample walk reads of it.
    layers: Vec<Layer>,
    /// The pixel's fragments by nearest depth, when that is every sample's order.
    order: Vec<u32>,
    /// One sample's transparent fragments in front of its nearest opaque one so far, as sort
    /// keys in increasing order.
    front: Vec<u128>,
    /// `(k + 0.5) / n` for k in 0..n, for `n` (0: not yet computed).
    offsets: (u32, Vec<f64>),
    /// Depth planes by surface, direct-mapped on the surface's low bits (tag `u64::MAX`:
    /// empty), filled on first use.
    plane_cache: Vec<(u64, [f64; 3])>,
}

/// What [`composite_samples`] reads of a fragment (72 bytes, not the 176 of a [`Frag`]).
#[derive(Clone, Copy)]
struct Layer {
    plane: [f64; 3],
    /// The depth at every sample of the pixel lies in `[lo, hi]` ([`depth_range`]).
    lo: f64,
    hi: f64,
    mask: u64,
    surf: u32,
    /// The transmittance ([`transmittance`]) of a transparent fragment, else 0.
    t: f32,
    lit: Vec3,
    trans: bool,
}

/// Entries of [`Layered::plane_cache`] (a power of two).
const PLANE_CACHE: usize = 1024;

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
/// ordered by the exact depth at the sample (ties by surface, then index: [`sample_key`]),
/// front to back, `C = T·C_behind + (1 − T)·C_layer`, down to the first opaque one or the
/// background; the mean colour and the covered share of the samples. A transparent
/// fragment's transmittance is computed once per pixel.
///
/// A sample's walk in key order stops at its nearest opaque fragment, so only the
/// transparent keys below the nearest opaque key are kept, in order (inserted one by one):
/// the fragments a sort of all the sample's keys would walk, in the same order, so the same
/// operations and the same bits.
#[inline(never)]
fn composite_samples(
    cx: &Raster<'_>,
    bg: Vec3,
    fr: &[Frag],
    at: (u32, u32),
    scratch: &mut Layered,
) -> (Vec3, f32) {
    let (setup, view) = (cx.setup, cx.view);
    composite_with(view, cx.n, bg, fr, at, scratch, |surf| {
        setup.depth_plane(view, surf)
    })
}

/// [`composite_samples`] with surface `s`'s depth plane given by `plane_of(s)` (the set-up's
/// [`crate::setup::Setup::depth_plane`]; a test's own planes).
#[inline(always)]
fn composite_with(
    view: &View,
    n: u32,
    bg: Vec3,
    fr: &[Frag],
    (px, py): (u32, u32),
    scratch: &mut Layered,
    plane_of: impl Fn(u32) -> [f64; 3],
) -> (Vec3, f32) {
    let Layered {
        layers,
        order,
        front,
        offsets,
        plane_cache,
    } = scratch;
    let (nu, nn) = (n as usize, (n * n) as usize);
    if offsets.0 != n {
        *offsets = (n, (0..n).map(|k| (k as f64 + 0.5) / n as f64).collect());
    }
    if plane_cache.is_empty() {
        plane_cache.resize(PLANE_CACHE, (u64::MAX, [0.0; 3]));
    }
    // The extreme samples' positions (see `at` below).
    let (pxf, pyf) = (px as f64, py as f64);
    let xr = (pxf + offsets.1[0], pxf + offsets.1[nu - 1]);
    let yr = (pyf + offsets.1[0], pyf + offsets.1[nu - 1]);
    // Each fragment's depth plane, derived once for all its samples (and cached by surface
    // across pixels: the same values), and the rest of its compact record.
    layers.clear();
    let mut ranged = true;
    for f in fr {
        let slot = &mut plane_cache[f.surf as usize & (PLANE_CACHE - 1)];
        if slot.0 != u64::from(f.surf) {
            *slot = (u64::from(f.surf), plane_of(f.surf));
        }
        let (lo, hi) = depth_range(view, &slot.1, xr, yr).unwrap_or_else(|| {
            ranged = false;
            (0.0, 0.0)
        });
        layers.push(Layer {
            plane: slot.1,
            lo,
            hi,
            mask: f.mask,
            surf: f.surf,
            t: if f.trans { transmittance(f, view) } else { 0.0 },
            lit: f.lit,
            trans: f.trans,
        });
    }
    let mut c = Vec3::ZERO;
    let mut covered = 0u32;
    let all = full_mask(n);
    if ranged && layers.len() <= 64 && one_order(layers, order, all) {
        let (c, covered) = walk_in_order(layers, order, (nn, all), bg);
        return (c / nn as f32, covered as f32 / nn as f32);
    }
    // Sample `smp`'s position: `px + ((smp % n) + 0.5) / n`, `py + ((smp / n) + 0.5) / n`, the
    // same operations (n ≤ 8: `antialias` is checked to be in 1..8 before any band renders).
    let mut at = [(0.0f64, 0.0f64); 64];
    for (j, &oy) in offsets.1.iter().enumerate() {
        for (i, &ox) in offsets.1.iter().enumerate() {
            at[(j * nu + i) & 63] = (pxf + ox, pyf + oy);
        }
    }
    for (smp, &(sx, sy)) in at.iter().enumerate().take(nn) {
        // The nearest opaque fragment's key (`u128::MAX`: none so far; no key is that large,
        // its index being below 2³²−1) and the transparent keys below it.
        let mut stop = u128::MAX;
        front.clear();
        for (i, l) in layers.iter().enumerate() {
            if l.mask >> smp & 1 == 0 {
                continue;
            }
            let d = depth_at(view, &l.plane, sx, sy);
            let k = sample_key(d as f32, l.surf, i);
            if k >= stop {
                continue;
            }
            if !l.trans {
                stop = k;
                continue;
            }
            // Insertion in increasing order (few keys: usually one or none).
            front.push(k);
            let mut j = front.len() - 1;
            while j > 0 && front[j - 1] > k {
                front[j] = front[j - 1];
                j -= 1;
            }
            front[j] = k;
        }
        // Any fragment covering the sample set `stop` or was kept in `front`.
        if stop == u128::MAX && front.is_empty() {
            c += bg;
            continue;
        }
        covered += 1;
        let mut acc = Vec3::ZERO;
        let mut through = 1.0f32;
        for &k in front.iter() {
            if k > stop {
                break;
            }
            let l = &layers[k as u32 as usize];
            acc += l.lit * (through * (1.0 - l.t));
            through *= l.t;
        }
        if stop != u128::MAX {
            acc += layers[stop as u32 as usize].lit * through;
            through = 0.0;
        }
        c += acc + bg * through;
    }
    (c / nn as f32, covered as f32 / nn as f32)
}

/// [`composite_samples`]' sums `(Σ colour, covered samples)` where every sample's fragments
/// are in `order` (at most 64 of them): each sample's walk front to back without depths. A
/// sample's result depends only on which fragments cover it, so a run of samples covered
/// by the same ones reuses it (`c` still adds it sample by sample, as the walk would);
/// `(nn, all)`: the pixel's samples and their mask.
fn walk_in_order(
    layers: &[Layer],
    order: &[u32],
    (nn, all): (usize, u64),
    bg: Vec3,
) -> (Vec3, u32) {
    // Per sample, the positions in `order` of the fragments covering it.
    let mut cover = [0u64; 64];
    for (p, &i) in order.iter().enumerate() {
        let mut m = layers[i as usize].mask & all;
        while m != 0 {
            cover[m.trailing_zeros() as usize & 63] |= 1 << p;
            m &= m - 1;
        }
    }
    let mut c = Vec3::ZERO;
    let mut covered = 0u32;
    let mut last = (0u64, Vec3::ZERO);
    for &pat in cover.iter().take(nn) {
        if pat == 0 {
            c += bg;
            continue;
        }
        covered += 1;
        if pat != last.0 {
            let mut acc = Vec3::ZERO;
            let mut through = 1.0f32;
            let mut m = pat;
            while m != 0 {
                let l = &layers[order[m.trailing_zeros() as usize] as usize];
                m &= m - 1;
                if l.trans {
                    acc += l.lit * (through * (1.0 - l.t));
                    through *= l.t;
                } else {
                    acc += l.lit * through;
                    through = 0.0;
                    break;
                }
            }
            last = (pat, acc + bg * through);
        }
        c += last.1;
    }
    (c, covered)
}

/// The depths of plane `plane` over a pixel's samples, whose columns span `xr` and rows
/// `yr`: `(lo, hi)` such that [`depth_at`] at any sample, rounded to `f32`, is within a
/// relative 10⁻⁹ of `[lo, hi]`, and both are positive normal `f32` values; `None` where that
/// is not sure (a plane crossing zero in the pixel, NaNs, a sum that cancels too much).
///
/// `v = a·x + b·y + c` is affine, so its values at the samples lie between those at the
/// four extreme samples, and the depth (`1/v`, or `v` for a parallel view) is monotonic in
/// `v` where `v > 0`. Each computed `v` is within `3·2⁻⁵³·(|a·x| + |b·y| + |c|)` of the exact
/// one; asking that sum to be at most 10⁶·v bounds the relative error by 4·10⁻¹⁰.
#[inline]
fn depth_range(
    view: &View,
    plane: &[f64; 3],
    xr: (f64, f64),
    yr: (f64, f64),
) -> Option<(f64, f64)> {
    let v = |x: f64, y: f64| plane[0] * x + plane[1] * y + plane[2];
    let vs = [v(xr.0, yr.0), v(xr.1, yr.0), v(xr.0, yr.1), v(xr.1, yr.1)];
    // NaN fails the test.
    if !vs.iter().all(|&v| v > 0.0) {
        return None;
    }
    let vmin = vs[0].min(vs[1]).min(vs[2]).min(vs[3]);
    let vmax = vs[0].max(vs[1]).max(vs[2]).max(vs[3]);
    let sum = plane[0].abs() * xr.0.abs().max(xr.1.abs())
        + plane[1].abs() * yr.0.abs().max(yr.1.abs())
        + plane[2].abs();
    if !(sum <= vmin * 1e6) {
        return None;
    }
    let (lo, hi) = if view.perspective {
        (1.0 / vmax, 1.0 / vmin)
    } else {
        (vmin, vmax)
    };
    (lo >= 2.0 * f64::from(f32::MIN_POSITIVE) && hi <= 0.5 * f64::from(f32::MAX))
        .then_some((lo, hi))
}

/// Puts the pixel's fragments in `order` by nearest depth and tells whether, at every sample
/// (of the `all` mask), the fragments covering it are in that order in [`sample_key`]'s:
/// true when each two fragments that share a sample have depth ranges apart by a relative
/// 10⁻⁶ (so their `f32` depths differ at every sample, in that order, whatever the surfaces
/// and indices; see [`depth_range`] for the ranges' error). Fragments sharing no sample may
/// be in any order.
fn one_order(layers: &[Layer], order: &mut Vec<u32>, all: u64) -> bool {
    order.clear();
    order.extend(0..layers.len() as u32);
    order.sort_unstable_by(|&a, &b| layers[a as usize].lo.total_cmp(&layers[b as usize].lo));
    for (p, &a) in order.iter().enumerate() {
        let la = &layers[a as usize];
        for &b in &order[p + 1..] {
            let lb = &layers[b as usize];
            if la.mask & lb.mask & all != 0 && !(lb.lo > la.hi * (1.0 + 1e-6)) {
                return false;
            }
        }
    }
    true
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

    /// The per-sample composite as it was written first: at each sample every covering
    /// fragment's key, all of them sorted, walked front to back. [`composite_with`] must give
    /// its bits.
    fn composite_by_sorting(
        view: &View,
        n: u32,
        bg: Vec3,
        fr: &[Frag],
        (px, py): (u32, u32),
        plane_of: &dyn Fn(u32) -> [f64; 3],
    ) -> (Vec3, f32) {
        let nn = (n * n) as usize;
        let offs: Vec<f64> = (0..n).map(|k| (k as f64 + 0.5) / n as f64).collect();
        let trans: Vec<f32> = fr
            .iter()
            .map(|f| if f.trans { transmittance(f, view) } else { 0.0 })
            .collect();
        let (mut c, mut covered) = (Vec3::ZERO, 0u32);
        for smp in 0..nn {
            let sx = px as f64 + offs[smp % n as usize];
            let sy = py as f64 + offs[smp / n as usize];
            let mut order: Vec<u128> = fr
                .iter()
                .enumerate()
                .filter(|(_, f)| f.mask >> smp & 1 == 1)
                .map(|(i, f)| {
                    sample_key(depth_at(view, &plane_of(f.surf), sx, sy) as f32, f.surf, i)
                })
                .collect();
            if order.is_empty() {
                c += bg;
                continue;
            }
            covered += 1;
            order.sort_unstable();
            let (mut acc, mut through) = (Vec3::ZERO, 1.0f32);
            for &k in &order {
                let i = k as u32 as usize;
                if fr[i].trans {
                    acc += fr[i].lit * (through * (1.0 - trans[i]));
                    through *= trans[i];
                } else {
                    acc += fr[i].lit * through;
                    through = 0.0;
                    break;
                }
            }
            c += acc + bg * through;
        }
        (c / nn as f32, covered as f32 / nn as f32)
    }

    /// [`composite_with`] against [`composite_by_sorting`], bit for bit, over random pixels
    /// of layers: well apart, crossing inside the pixel, equal (ties by surface and index),
    /// a few ulps apart, behind the eye, NaN and zero planes, shared surfaces; 1 to 8 samples
    /// a side, perspective and parallel views. Both of `composite_with`'s paths are taken.
    #[test]
    fn composite_is_the_sorted_walk() {
        let mut rnd = crate::tests::xorshift(0x5eed_c0de);
        let mut unit = move || (rnd() >> 11) as f64 / (1u64 << 53) as f64;
        let (mut fast, mut slow) = (0, 0);
        for parallel in [false, true] {
            let mut scene = sphere_scene(64, 48, 1);
            if parallel {
                scene.camera = pixel_camera(64, 48);
            }
            let view = View::new(&scene.camera, 64, 48).unwrap();
            for case in 0..3000 {
                let n = [1u32, 2, 3, 4, 8][case % 5];
                let all = full_mask(n);
                let (px, py) = ((unit() * 64.0) as u32, (unit() * 48.0) as u32);
                // Up to 6 surfaces, each a plane through a depth at the pixel's centre.
                let nsurf = 1 + (unit() * 6.0) as u32;
                let base = 50.0 + 200.0 * unit();
                let planes: Vec<[f64; 3]> = (0..nsurf)
                    .map(|s| {
                        let kind = (unit() * 10.0) as u32;
                        let d = match kind {
                            0 => base,                                 // equal depths
                            1 => base * (1.0 + 1e-7 * unit()),         // a few f32 ulps
                            _ => base + 100.0 * unit() * f64::from(s), // apart
                        };
                        let slope = if kind == 2 { 0.5 } else { 1e-3 } * (unit() - 0.5);
                        let (a, b) = if view.perspective {
                            (slope / (d * d), -slope / (d * d))
                        } else {
                            (slope * d, -slope * d)
                        };
                        let v0 = if view.perspective { 1.0 / d } else { d };
                        let (cx, cy) = (px as f64 + 0.5, py as f64 + 0.5);
                        match (unit() * 40.0) as u32 {
                            0 => [f64::NAN, 0.0, 1.0],
                            1 => [0.0; 3],
                            2 => [a, b, -v0 - a * cx - b * cy],
                            _ => [a, b, v0 - a * cx - b * cy],
                        }
                    })
                    .collect();
                let k = 1 + (unit() * 7.0) as usize;
                let fr: Vec<Frag> = (0..k)
                    .map(|_| {
                        let full = unit() < 0.5;
                        let mask = if full {
                            all
                        } else {
                            (unit() * all as f64) as u64 & all
                        };
                        let ns =
                            Vec3::new(unit() as f32 - 0.5, unit() as f32 - 0.5, -1.0).normalize();
                        Frag {
                            surf: (unit() * nsurf as f64) as u32,
                            mask,
                            trans: unit() < 0.6,
                            tmin: unit() as f32,
                            tmax: unit() as f32,
                            m: 0.5 + 3.0 * unit() as f32,
                            ns,
                            p: Vec3::new(unit() as f32, unit() as f32, unit() as f32) * 40.0,
                            lit: Vec3::new(unit() as f32, unit() as f32, unit() as f32) * 2.0,
                            ..Frag::default()
                        }
                    })
                    .collect();
                let plane_of = |s: u32| planes[s as usize];
                let bg = Vec3::new(0.1, 0.2, 0.3);
                let want = composite_by_sorting(&view, n, bg, &fr, (px, py), &plane_of);
                let mut scratch = Layered::default();
                let got = composite_with(&view, n, bg, &fr, (px, py), &mut scratch, plane_of);
                let bits = |(c, a): (Vec3, f32)| (c.to_array().map(f32::to_bits), a.to_bits());
                assert_eq!(
                    bits(got),
                    bits(want),
                    "case {case} parallel {parallel}: {fr:?}"
                );
                let ranged = scratch.layers.iter().all(|l| l.hi > 0.0);
                if ranged && fr.len() <= 64 && one_order(&scratch.layers, &mut Vec::new(), all) {
                    fast += 1;
                } else {
                    slow += 1;
                }
            }
        }
        assert!(fast > 1000 && slow > 1000, "fast {fast}, slow {slow}");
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
