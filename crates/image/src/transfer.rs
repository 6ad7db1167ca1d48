//! The display transform of PNG output: clamp, sRGB transfer (or raw), quantisation to 8 or 16
//! bits by rounding, or ordered dithering to `d` levels. Knows nothing about file formats.
//!
//! Schematically, for each colour channel c of pixel (x, y):
//! ```text
//! v = clamp(c, 0, 1)                       // NaN → 0 here; writers reject NaN earlier
//! v = srgb_oetf(v)                         // unless DisplayMode::Raw
//! q = round(v · max)                       // no dithering (max = 255 or 65535)
//! q = round(k / (L) · max)                 // dithering to L+1 levels, k from the Bayer test
//! ```

use crate::{DisplayMode, OutputOptions};
use soltex_raster::Frame;

mod srgb8;
use srgb8::Srgb8;

/// The exact piecewise sRGB opto-electronic transfer function (IEC 61966-2-1) for a linear
/// value in [0, 1]: `12.92·v` up to 0.0031308, `1.055·v^(1/2.4) − 0.055` above.
pub fn srgb_oetf(v: f64) -> f64 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// The display value in [0, 1] of one linear channel value: clamped (NaN → 0), then through
/// the sRGB transfer unless `mode` is raw.
pub fn display_value(c: f32, mode: DisplayMode) -> f64 {
    let v = if c.is_nan() {
        0.0
    } else {
        f64::from(c).clamp(0.0, 1.0)
    };
    match mode {
        DisplayMode::Srgb => srgb_oetf(v),
        DisplayMode::Raw => v,
    }
}

/// The 8×8 Bayer index matrix (values 0…63, each once), built by interleaving the bits of
/// `x ^ y` and `y` — the standard recursive construction `M₂ₙ = [[4M, 4M+2], [4M+3, 4M+1]]`.
const BAYER8: [[u8; 8]; 8] = {
    let mut m = [[0u8; 8]; 8];
    let mut y = 0;
    while y < 8 {
        let mut x = 0;
        while x < 8 {
            let xy = x ^ y;
            let mut v = 0;
            let mut i = 0;
            while i < 3 {
                v |= ((xy >> i) & 1) << (2 * (2 - i) + 1);
                v |= ((y >> i) & 1) << (2 * (2 - i));
                i += 1;
            }
            m[y][x] = v as u8;
            x += 1;
        }
        y += 1;
    }
    m
};

/// Quantises a display value `v` ∈ [0, 1] of pixel (x, y) to an integer in 0…`max`.
///
/// Without dithering it rounds to nearest. With `dither = d` it picks one of `L + 1` levels
/// (`L = max(d, 2) − 1`, so d = 1 is a black/white threshold): with `s = v·L`, the level is
/// `⌊s⌋ + 1` when the fractional part of s exceeds the Bayer threshold `(B(x, y) + ½)/64`, else
/// `⌊s⌋`; level k is written as `round(k/L · max)`. The average over an 8×8 block reproduces
/// v to within 1/64 of a level step.
pub fn quantise(v: f64, x: u32, y: u32, dither: u32, max: u32) -> u32 {
    let max_f = f64::from(max);
    if dither == 0 {
        return (v * max_f).round().clamp(0.0, max_f) as u32;
    }
    let steps = f64::from(dither.max(2) - 1);
    let s = v.clamp(0.0, 1.0) * steps;
    let floor = s.floor();
    let threshold = (f64::from(BAYER8[(y % 8) as usize][(x % 8) as usize]) + 0.5) / 64.0;
    let k = if s - floor > threshold {
        floor + 1.0
    } else {
        floor
    }
    .min(steps);
    (k / steps * max_f).round().clamp(0.0, max_f) as u32
}

/// Pixel i of the frame, or transparent black when the frame holds fewer pixels than its size
/// says (writers validate frames first; this keeps the conversion total).
fn pixel(frame: &Frame, i: usize) -> [f32; 4] {
    frame.rgba.get(i).copied().unwrap_or([0.0; 4])
}

fn srgb8() -> &'static Srgb8 {
    static T: std::sync::OnceLock<Srgb8> = std::sync::OnceLock::new();
    T.get_or_init(Srgb8::new)
}

/// The table for 8-bit sRGB codes without dithering, when `opts` and `max` ask for them.
fn table(opts: &OutputOptions, max: u32) -> Option<&'static Srgb8> {
    (max == 255 && opts.dither == 0 && opts.display == DisplayMode::Srgb).then(srgb8)
}

/// The display code (0…`max`) of one linear channel value of absolute pixel (x, y): the
/// display transform and quantisation of the module doc (by table where that is exact).
#[inline]
fn code(t: Option<&Srgb8>, c: f32, x: u32, y: u32, opts: &OutputOptions, max: u32) -> u32 {
    match t {
        Some(t) => u32::from(t.code(c)),
        None => quantise(display_value(c, opts.display), x, y, opts.dither, max),
    }
}

fn convert<T>(frame: &Frame, opts: &OutputOptions, max: u32, cast: impl Fn(u32) -> T) -> Vec<T> {
    let t = table(opts, max);
    let w = frame.width as usize;
    let n = w * frame.height as usize;
    let mut out = Vec::with_capacity(n * 4);
    // The dither matrix is indexed by the pixel's absolute position in the full frame, so a
    // region written alone gives the same bytes as the same pixels of the whole frame.
    let (ox, oy) = frame.origin;
    for i in 0..n {
        let (x, y) = (
            ox.wrapping_add((i % w) as u32),
            oy.wrapping_add((i / w) as u32),
        );
        let p = pixel(frame, i);
        for &c in &p[..3] {
            out.push(cast(code(t, c, x, y, opts, max)));
        }
        // The background is part of the picture: PNG alpha is opaque (see the crate doc).
        out.push(cast(max));
    }
    out
}

/// Row `row` of `frame` as PNG sample bytes into `out` (exactly `width` pixels long): RGB (or
/// RGBA with opaque alpha when `alpha`), 8 bits or 16 bits big-endian per sample as
/// `opts.depth` says, each value [`to_rgba8`]'s or [`to_rgba16`]'s for the same pixel.
/// Dithering is keyed by the absolute position `origin + (x, row)`.
pub fn png_row(
    frame: &Frame,
    row: u32,
    origin: (u32, u32),
    opts: &OutputOptions,
    alpha: bool,
    out: &mut [u8],
) {
    let w = frame.width as usize;
    let start = row as usize * w;
    let y = origin.1.wrapping_add(row);
    let channels = if alpha { 4 } else { 3 };
    let pixels = (start..start + w).map(|i| pixel(frame, i));
    if opts.depth == 8 {
        if let Some(t) = table(opts, 255) {
            match frame.rgba.get(start..start + w) {
                // The row as a slice, a pixel's three codes without bounds checks (and eight
                // pixels at a time on AVX2 machines): `srgb8.rs`.
                Some(src) if alpha => t.row::<4>(src, out),
                Some(src) => t.row::<3>(src, out),
                // A frame shorter than its size: transparent black past its end.
                None => {
                    for (o, p) in out.chunks_exact_mut(channels).zip(pixels) {
                        o[0] = t.code(p[0]);
                        o[1] = t.code(p[1]);
                        o[2] = t.code(p[2]);
                        if alpha {
                            o[3] = 255;
                        }
                    }
                }
            }
            return;
        }
        for (x, (o, p)) in out.chunks_exact_mut(channels).zip(pixels).enumerate() {
            let x = origin.0.wrapping_add(x as u32);
            for (o, &c) in o.iter_mut().zip(&p[..3]) {
                *o = code(None, c, x, y, opts, 255) as u8;
            }
            if alpha {
                o[3] = 255;
            }
        }
    } else {
        for (x, (o, p)) in out.chunks_exact_mut(2 * channels).zip(pixels).enumerate() {
            let x = origin.0.wrapping_add(x as u32);
            for (o, &c) in o.chunks_exact_mut(2).zip(&p[..3]) {
                o.copy_from_slice(&(code(None, c, x, y, opts, 65535) as u16).to_be_bytes());
            }
            if alpha {
                o[6..8].copy_from_slice(&[255, 255]);
            }
        }
    }
}

/// The display-referred 8-bit RGBA bytes of a frame (row-major from the top-left, alpha 255),
/// as written to an 8-bit PNG and shown on the contact sheet. `opts.depth` is ignored here.
pub fn to_rgba8(frame: &Frame, opts: &OutputOptions) -> Vec<u8> {
    // Row by row through the PNG writer's conversion (the same codes, by table when that is
    // exact: a third of `convert`'s instructions on a 767×575 frame), 8 bits whatever
    // `opts.depth` says.
    let opts = OutputOptions { depth: 8, ..*opts };
    let w = frame.width as usize;
    let mut out = vec![0u8; w * frame.height as usize * 4];
    if w > 0 {
        for (row, line) in out.chunks_exact_mut(w * 4).enumerate() {
            png_row(frame, row as u32, frame.origin, &opts, true, line);
        }
    }
    out
}

/// The display-referred 16-bit RGBA values of a frame (alpha 65535), as written to a 16-bit PNG.
pub fn to_rgba16(frame: &Frame, opts: &OutputOptions) -> Vec<u16> {
    convert(frame, opts, 65535, |q| q as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_known_points() {
        assert_eq!(srgb_oetf(0.0), 0.0);
        assert!((srgb_oetf(1.0) - 1.0).abs() < 1e-12);
        // Linear segment and its joint with the power segment (continuous to ~1e-7).
        assert!((srgb_oetf(0.002) - 0.025_84).abs() < 1e-12);
        let below = 12.92 * 0.003_130_8;
        let above = 1.055 * 0.003_130_8f64.powf(1.0 / 2.4) - 0.055;
        assert!((below - above).abs() < 1e-6);
        // Middle grey: linear 0.18 → 0.4614 (sRGB 118 of 255); 0.5 → 0.7354 (188).
        assert!((srgb_oetf(0.18) - 0.461_356).abs() < 1e-5);
        assert!((srgb_oetf(0.5) - 0.735_357).abs() < 1e-5);
        assert_eq!(quantise(srgb_oetf(0.18), 0, 0, 0, 255), 118);
        assert_eq!(quantise(srgb_oetf(0.5), 0, 0, 0, 255), 188);
        // Monotonic over [0, 1].
        let mut last = -1.0;
        for i in 0..=1000 {
            let v = srgb_oetf(f64::from(i) / 1000.0);
            assert!(v > last);
            last = v;
        }
    }

    #[test]
    fn display_value_clamps_and_raw_passes_through() {
        assert_eq!(display_value(-3.0, DisplayMode::Srgb), 0.0);
        assert!((display_value(7.0, DisplayMode::Srgb) - 1.0).abs() < 1e-12);
        assert_eq!(display_value(f32::NAN, DisplayMode::Srgb), 0.0);
        assert_eq!(display_value(f32::INFINITY, DisplayMode::Raw), 1.0);
        assert_eq!(display_value(0.25, DisplayMode::Raw), 0.25);
        assert_eq!(quantise(0.5, 0, 0, 0, 255), 128); // rounds half up
        assert_eq!(quantise(0.25, 0, 0, 0, 65535), 16384);
    }

    #[test]
    fn bayer_is_a_permutation() {
        let mut seen = [false; 64];
        for row in BAYER8 {
            for v in row {
                assert!(!seen[v as usize]);
                seen[v as usize] = true;
            }
        }
        assert_eq!(BAYER8[0][..4], [0, 32, 8, 40]);
        assert_eq!(BAYER8[1][..4], [48, 16, 56, 24]);
    }

    #[test]
    fn dithering_uses_only_d_levels_and_keeps_the_mean() {
        for d in [1u32, 2, 3, 4, 8, 32] {
            let levels = d.max(2);
            let allowed: Vec<u32> = (0..levels)
                .map(|k| (f64::from(k) / f64::from(levels - 1) * 255.0).round() as u32)
                .collect();
            for v in [0.0, 0.1, 0.33, 0.5, 0.77, 1.0] {
                let mut sum = 0.0;
                for y in 0..8 {
                    for x in 0..8 {
                        let q = quantise(v, x, y, d, 255);
                        assert!(allowed.contains(&q), "d={d} v={v} gave {q}");
                        assert_eq!(q, quantise(v, x + 8, y + 16, d, 255), "tiles every 8");
                        sum += f64::from(q);
                    }
                }
                let mean = sum / 64.0 / 255.0;
                let step = 1.0 / f64::from(levels - 1);
                // Each level is itself rounded to 8 bits: up to half a code of extra error.
                assert!(
                    (mean - v).abs() <= step / 64.0 + 0.5 / 255.0,
                    "d={d} v={v} mean={mean}"
                );
            }
        }
        // Exact ends stay exact.
        assert_eq!(quantise(0.0, 3, 5, 4, 255), 0);
        assert_eq!(quantise(1.0, 3, 5, 4, 255), 255);
    }

    #[test]
    fn conversion_is_opaque_and_sized() {
        let mut f = Frame::filled(3, 2, glam::Vec3::new(0.5, 0.0, 1.0));
        f.rgba[1] = [0.18, 0.18, 0.18, 1.0];
        let o = OutputOptions::default();
        let b = to_rgba8(&f, &o);
        assert_eq!(b.len(), 24);
        assert_eq!(&b[..4], &[188, 0, 255, 255]);
        assert_eq!(&b[4..8], &[118, 118, 118, 255]);
        let raw = to_rgba8(
            &f,
            &OutputOptions {
                display: DisplayMode::Raw,
                ..o
            },
        );
        assert_eq!(&raw[..4], &[128, 0, 255, 255]);
        let w = to_rgba16(&f, &o);
        assert_eq!(w.len(), 24);
        assert_eq!(w[3], 65535);
        assert_eq!(w[0], (srgb_oetf(0.5) * 65535.0).round() as u16);
        // A frame shorter than its size does not panic.
        f.rgba.truncate(2);
        assert_eq!(to_rgba8(&f, &o).len(), 24);
    }

    #[test]
    fn rgba8_by_rows_gives_the_per_pixel_conversion() {
        let mut f = Frame::filled(37, 11, glam::Vec3::new(0.2, 0.4, 0.6));
        for (i, p) in f.rgba.iter_mut().enumerate() {
            let v = i as f32 / 407.0;
            *p = [v, 1.2 - v, (v * 9.0).fract(), 1.0];
        }
        for origin in [(0, 0), (5, 3)] {
            f.origin = origin;
            for display in [DisplayMode::Srgb, DisplayMode::Raw] {
                for dither in [0, 1, 4] {
                    for depth in [8, 16] {
                        let o = OutputOptions {
                            display,
                            dither,
                            depth,
                            ..OutputOptions::default()
                        };
                        let want = convert(&f, &o, 255, |q| q as u8);
                        assert_eq!(
                            to_rgba8(&f, &o),
                            want,
                            "{origin:?} {display:?} {dither} {depth}"
                        );
                    }
                }
            }
        }
    }
}
