//! Colour conversions of the period: Tektronix HLS (SPEC §6) to linear RGB. Knows nothing about
//! lighting.

use glam::Vec3;

/// Tektronix HLS to RGB: hue in degrees with 0° = blue, 120° = red, 240° = green; lightness
/// and saturation in [0, 1] (clamped). `hls_to_rgb(0, 0.75, 1)` is (0.5, 0.5, 1).
///
/// This is Foley & van Dam's HLS double-hexcone with the hue origin turned by 120°: the
/// classic model puts red at 0°, Tektronix puts blue there.
pub fn hls_to_rgb(h: f64, l: f64, s: f64) -> Vec3 {
    let l = l.clamp(0.0, 1.0);
    let s = s.clamp(0.0, 1.0);
    if s == 0.0 {
        return Vec3::splat(l as f32);
    }
    // Tektronix 0° (blue) is classic 240°; Tektronix 120° (red) is classic 0°.
    let h = (h - 120.0).rem_euclid(360.0);
    let m2 = if l <= 0.5 {
        l * (1.0 + s)
    } else {
        l + s - l * s
    };
    let m1 = 2.0 * l - m2;
    let channel = |hue: f64| {
        let hue = hue.rem_euclid(360.0);
        if hue < 60.0 {
            m1 + (m2 - m1) * hue / 60.0
        } else if hue < 180.0 {
            m2
        } else if hue < 240.0 {
            m1 + (m2 - m1) * (240.0 - hue) / 60.0
        } else {
            m1
        }
    };
    Vec3::new(
        channel(h + 120.0) as f32,
        channel(h) as f32,
        channel(h - 120.0) as f32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() < 1e-6
    }

    #[test]
    fn tektronix_primaries() {
        assert!(close(hls_to_rgb(0.0, 0.5, 1.0), Vec3::new(0.0, 0.0, 1.0)));
        assert!(close(hls_to_rgb(120.0, 0.5, 1.0), Vec3::new(1.0, 0.0, 0.0)));
        assert!(close(hls_to_rgb(240.0, 0.5, 1.0), Vec3::new(0.0, 1.0, 0.0)));
        assert!(close(hls_to_rgb(0.0, 0.75, 1.0), Vec3::new(0.5, 0.5, 1.0)));
        assert!(close(hls_to_rgb(77.0, 0.3, 0.0), Vec3::splat(0.3)));
    }
}
