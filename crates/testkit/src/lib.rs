//! Golden-image testing for soltex: compare a rendered 8-bit RGBA picture with a reference
//! PNG under `tests/golden/`, bless references, and leave `-actual`/`-diff` images behind when
//! a comparison fails. A dev-only helper used by the root `tests/`; it knows nothing about
//! scenes or rendering, only about pictures.
//!
//! # The metric
//!
//! For each pixel, its *difference* is the largest absolute difference of its four 8-bit
//! channels (R, G, B, A). A [`Comparison`] holds the histogram of these differences, from
//! which it answers:
//! - `max_diff` — the largest pixel difference;
//! - [`Comparison::fraction_over`]`(t)` — the fraction of pixels whose difference exceeds t;
//! - `psnr` — peak signal-to-noise ratio over all channels, `10·log10(255² / MSE)` in dB
//!   (infinite for identical pictures);
//! - `mean_abs` — the mean absolute channel difference.
//!
//! A picture passes a [`Tolerance`] `{ max_channel_diff: t, max_fraction: f }` when at most
//! the fraction f of its pixels differ by more than t. Pictures of different sizes never pass.
//!
//! # Where the thresholds come from
//!
//! On one machine soltex is deterministic (same bytes whatever the thread count), so a golden
//! image compared on the machine that blessed it differs by exactly 0. Other machines may
//! differ by floating-point details: the last ulp of `sin`/`exp`/`pow` from another libm, fused
//! multiply-adds, SSE versus AVX lane widths in the batched texture code. Such an error is a
//! relative 1e-7-ish change of a linear value, which moves an 8-bit display value by at most
//! one code, and only when it sits on a rounding boundary: hence a small `max_channel_diff`
//! (2 codes, one for the error and one of margin). Rarely the same tiny change flips a
//! discrete decision — an anti-aliasing sample on a silhouette, a dithering threshold, a
//! texture branch — and that pixel then moves by a lot; these events are few and isolated,
//! hence a small `max_fraction` (0.5 % of pixels) instead of a bound on their size.
//! [`Tolerance::RENDER`] encodes that model. It was chosen from this error model, not
//! measured across machines (only one machine was available); revisit it with real data.
//!
//! # Blessing
//!
//! A missing reference, or `SOLTEX_BLESS=1` in the environment, writes the actual picture as
//! the reference and passes, printing that it blessed. Review blessed PNGs before committing.

use image::{ImageFormat, Rgba, RgbaImage};
use std::fs;
use std::path::{Path, PathBuf};

/// How far a picture may stray from its reference (see the crate doc for the metric).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Per-channel absolute difference allowed on 8-bit values.
    pub max_channel_diff: u8,
    /// Fraction of pixels (0…1) allowed to exceed `max_channel_diff`.
    pub max_fraction: f64,
}

impl Tolerance {
    /// Bit-exact: for pictures that involve no floating-point decisions (or same-machine tests).
    pub const EXACT: Tolerance = Tolerance {
        max_channel_diff: 0,
        max_fraction: 0.0,
    };
    /// Rendered pictures compared across machines: 2 codes everywhere, 0.5 % of pixels free
    /// (crate doc: "Where the thresholds come from").
    pub const RENDER: Tolerance = Tolerance {
        max_channel_diff: 2,
        max_fraction: 0.005,
    };
}

impl Default for Tolerance {
    /// [`Tolerance::RENDER`].
    fn default() -> Self {
        Tolerance::RENDER
    }
}

/// The differences between two pictures (see the crate doc for the metric).
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Size of the first picture.
    pub width: u32,
    pub height: u32,
    /// False when the pictures differ in size; then every statistic is the worst possible.
    pub same_size: bool,
    /// Largest per-pixel difference (max over channels), 0…255.
    pub max_diff: u8,
    /// Mean absolute channel difference, 0…255.
    pub mean_abs: f64,
    /// Peak signal-to-noise ratio in dB over all channels; infinite for identical pictures.
    pub psnr: f64,
    /// `histogram[d]` = number of pixels whose difference is d.
    pub histogram: Box<[u64; 256]>,
}

impl Comparison {
    /// Number of pixels compared.
    pub fn pixels(&self) -> u64 {
        self.histogram.iter().sum()
    }

    /// Fraction (0…1) of pixels whose difference exceeds `threshold`; 1 for pictures of
    /// different sizes, 0 for two empty pictures.
    pub fn fraction_over(&self, threshold: u8) -> f64 {
        if !self.same_size {
            return 1.0;
        }
        let n = self.pixels();
        if n == 0 {
            return 0.0;
        }
        let over: u64 = self.histogram[threshold as usize + 1..].iter().sum();
        over as f64 / n as f64
    }

    /// Whether the pictures agree within `tol`.
    pub fn passes(&self, tol: Tolerance) -> bool {
        self.same_size && self.fraction_over(tol.max_channel_diff) <= tol.max_fraction
    }

    /// A one-line summary: size, max diff, fraction over `threshold`, PSNR, mean abs.
    pub fn summary(&self, threshold: u8) -> String {
        format!(
            "{}×{}{}: max diff {}, {:.4}% of pixels over {}, PSNR {:.2} dB, mean abs {:.4}",
            self.width,
            self.height,
            if self.same_size {
                ""
            } else {
                " (sizes differ)"
            },
            self.max_diff,
            100.0 * self.fraction_over(threshold),
            threshold,
            self.psnr,
            self.mean_abs
        )
    }
}

/// Compares two pictures channel by channel (see the crate doc for the metric).
pub fn compare(a: &RgbaImage, b: &RgbaImage) -> Comparison {
    let mut histogram = Box::new([0u64; 256]);
    if a.dimensions() != b.dimensions() {
        histogram[255] = u64::from(a.width()) * u64::from(a.height());
        return Comparison {
            width: a.width(),
            height: a.height(),
            same_size: false,
            max_diff: 255,
            mean_abs: 255.0,
            psnr: 0.0,
            histogram,
        };
    }
    let (mut sum_abs, mut sum_sq) = (0u64, 0u64);
    for (pa, pb) in a.pixels().zip(b.pixels()) {
        let mut d_max = 0u8;
        for (&ca, &cb) in pa.0.iter().zip(&pb.0) {
            let d = ca.abs_diff(cb);
            d_max = d_max.max(d);
            sum_abs += u64::from(d);
            sum_sq += u64::from(d) * u64::from(d);
        }
        histogram[d_max as usize] += 1;
    }
    let channels = (u64::from(a.width()) * u64::from(a.height()) * 4).max(1) as f64;
    let mse = sum_sq as f64 / channels;
    let psnr = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    let max_diff = histogram.iter().rposition(|&n| n > 0).unwrap_or(0) as u8;
    Comparison {
        width: a.width(),
        height: a.height(),
        same_size: true,
        max_diff,
        mean_abs: sum_abs as f64 / channels,
        psnr,
        histogram,
    }
}

/// The difference picture written on failure: each channel's difference amplified ×16
/// (so a 1-code difference is visible), opaque; pixels over the threshold are tinted magenta
/// where the amplified difference alone would be faint.
pub fn diff_image(a: &RgbaImage, b: &RgbaImage, threshold: u8) -> RgbaImage {
    let (w, h) = (a.width().min(b.width()), a.height().min(b.height()));
    RgbaImage::from_fn(w, h, |x, y| {
        let (pa, pb) = (a.get_pixel(x, y).0, b.get_pixel(x, y).0);
        let d: Vec<u8> = (0..4).map(|c| pa[c].abs_diff(pb[c])).collect();
        let amp = |v: u8| (u32::from(v) * 16).min(255) as u8;
        let over = d.iter().any(|&v| v > threshold);
        let (r, g, bl) = (
            amp(d[0].max(d[3])),
            amp(d[1].max(d[3])),
            amp(d[2].max(d[3])),
        );
        if over {
            Rgba([r.max(128), g, bl.max(128), 255])
        } else {
            Rgba([r, g, bl, 255])
        }
    })
}

/// The repository root: two levels above this crate's manifest (`crates/testkit`).
pub fn repo_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .and_then(Path::parent)
        .unwrap_or(manifest)
        .to_path_buf()
}

/// What a golden check did when it did not fail.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The reference was written (missing, or blessing was asked for).
    Blessed(PathBuf),
    /// The picture matched the reference within the tolerance.
    Matched(Comparison),
}

/// Compares `actual` with `<root>/tests/golden/<name>.png` without panicking: blesses when the
/// reference is missing or `bless` is true; on a mismatch writes
/// `<root>/target/golden-failures/<name>-actual.png` and `<name>-diff.png` and returns the
/// failure message. `name` is letters, digits, `_` and `-` only.
pub fn check_golden(
    root: &Path,
    name: &str,
    actual: &RgbaImage,
    tol: Tolerance,
    bless: bool,
) -> Result<Outcome, String> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(format!(
            "golden name `{name}`: use letters, digits, `_` and `-` only"
        ));
    }
    let reference = root
        .join("tests")
        .join("golden")
        .join(format!("{name}.png"));
    let failures = root.join("target").join("golden-failures");
    let actual_path = failures.join(format!("{name}-actual.png"));
    let diff_path = failures.join(format!("{name}-diff.png"));
    if bless || !reference.exists() {
        save_png(actual, &reference)?;
        return Ok(Outcome::Blessed(reference));
    }
    let expected = image::open(&reference)
        .map_err(|e| format!("cannot read golden image {}: {e}", reference.display()))?
        .to_rgba8();
    let cmp = compare(actual, &expected);
    if cmp.passes(tol) {
        // Leave no stale failure pictures of an earlier run behind.
        let _ = fs::remove_file(&actual_path);
        let _ = fs::remove_file(&diff_path);
        return Ok(Outcome::Matched(cmp));
    }
    save_png(actual, &actual_path)?;
    let mut wrote = format!("wrote {}", actual_path.display());
    if cmp.same_size {
        save_png(
            &diff_image(actual, &expected, tol.max_channel_diff),
            &diff_path,
        )?;
        wrote.push_str(&format!(" and {}", diff_path.display()));
    } else {
        let _ = fs::remove_file(&diff_path);
        wrote.push_str(&format!(
            "; reference is {}×{}",
            expected.width(),
            expected.height()
        ));
    }
    Err(format!(
        "golden image `{name}` differs: {} (allowed: {:.4}% over {}); {wrote}; \
         re-bless with SOLTEX_BLESS=1 if the change is intended",
        cmp.summary(tol.max_channel_diff),
        100.0 * tol.max_fraction,
        tol.max_channel_diff
    ))
}

/// Asserts that `actual` matches the golden image `<repo>/tests/golden/<name>.png` within
/// `tol` ([`check_golden`] with the repository root of [`repo_root`] and blessing when
/// `SOLTEX_BLESS=1`). Panics with the metric on a mismatch.
pub fn assert_golden(name: &str, actual: &RgbaImage, tol: Tolerance) {
    assert_golden_in(&repo_root(), name, actual, tol);
}

/// [`assert_golden`] with an explicit repository root.
pub fn assert_golden_in(root: &Path, name: &str, actual: &RgbaImage, tol: Tolerance) {
    let bless = std::env::var("SOLTEX_BLESS").is_ok_and(|v| v == "1");
    match check_golden(root, name, actual, tol, bless) {
        Ok(Outcome::Blessed(path)) => eprintln!("blessed golden image {}", path.display()),
        Ok(Outcome::Matched(_)) => {}
        Err(message) => panic!("{message}"),
    }
}

fn save_png(img: &RgbaImage, path: &Path) -> Result<(), String> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    img.save_with_format(path, ImageFormat::Png)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker(w: u32, h: u32) -> RgbaImage {
        RgbaImage::from_fn(w, h, |x, y| {
            let v = if (x + y) % 2 == 0 { 40 } else { 200 };
            Rgba([v, 255 - v, (x * 7) as u8, 255])
        })
    }

    struct TempRoot(PathBuf);
    impl TempRoot {
        fn new(tag: &str) -> TempRoot {
            let dir =
                std::env::temp_dir().join(format!("soltex-testkit-{tag}-{}", std::process::id()));
            let _ = fs::remove_dir_all(&dir);
            fs::create_dir_all(&dir).unwrap();
            TempRoot(dir)
        }
    }
    impl Drop for TempRoot {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn identical_pictures() {
        let a = checker(8, 6);
        let c = compare(&a, &a.clone());
        assert!(c.same_size);
        assert_eq!(c.max_diff, 0);
        assert_eq!(c.mean_abs, 0.0);
        assert!(c.psnr.is_infinite());
        assert_eq!(c.fraction_over(0), 0.0);
        assert_eq!(c.pixels(), 48);
        assert!(c.passes(Tolerance::EXACT));
    }

    #[test]
    fn one_changed_pixel() {
        let a = checker(10, 10);
        let mut b = a.clone();
        b.get_pixel_mut(3, 4).0[1] = b.get_pixel(3, 4).0[1].wrapping_sub(10);
        let c = compare(&a, &b);
        assert_eq!(c.max_diff, 10);
        assert_eq!(c.fraction_over(9), 0.01);
        assert_eq!(c.fraction_over(10), 0.0);
        assert!((c.mean_abs - 10.0 / 400.0).abs() < 1e-12);
        let want_psnr = 10.0 * (255.0f64 * 255.0 / (100.0 / 400.0)).log10();
        assert!((c.psnr - want_psnr).abs() < 1e-9, "{}", c.psnr);
        assert!(!c.passes(Tolerance::EXACT));
        assert!(c.passes(Tolerance {
            max_channel_diff: 10,
            max_fraction: 0.0
        }));
        assert!(c.passes(Tolerance {
            max_channel_diff: 2,
            max_fraction: 0.01
        }));
        assert!(!c.passes(Tolerance {
            max_channel_diff: 2,
            max_fraction: 0.009
        }));
        assert!(c.summary(2).contains("max diff 10"), "{}", c.summary(2));
    }

    #[test]
    fn alpha_counts_and_max_is_over_channels() {
        let a = RgbaImage::from_pixel(2, 1, Rgba([0, 0, 0, 255]));
        let mut b = a.clone();
        b.put_pixel(0, 0, Rgba([1, 3, 2, 250]));
        let c = compare(&a, &b);
        assert_eq!(c.max_diff, 5);
        assert_eq!(c.histogram[5], 1);
        assert_eq!(c.histogram[0], 1);
        assert!((c.mean_abs - 11.0 / 8.0).abs() < 1e-12);
    }

    #[test]
    fn different_sizes_never_pass() {
        let c = compare(&checker(4, 4), &checker(4, 5));
        assert!(!c.same_size);
        assert_eq!(c.fraction_over(254), 1.0);
        assert!(!c.passes(Tolerance {
            max_channel_diff: 255,
            max_fraction: 1.0
        }));
        assert_eq!(c.psnr, 0.0);
    }

    #[test]
    fn diff_image_amplifies() {
        let a = RgbaImage::from_pixel(2, 1, Rgba([100, 100, 100, 255]));
        let mut b = a.clone();
        b.put_pixel(1, 0, Rgba([101, 100, 100, 255]));
        let d = diff_image(&a, &b, 2);
        assert_eq!(d.get_pixel(0, 0).0, [0, 0, 0, 255]);
        assert_eq!(d.get_pixel(1, 0).0, [16, 0, 0, 255]);
        b.put_pixel(1, 0, Rgba([100, 110, 100, 255]));
        assert_eq!(
            diff_image(&a, &b, 2).get_pixel(1, 0).0,
            [128, 160, 128, 255]
        );
    }

    #[test]
    fn golden_flow_bless_match_fail() {
        let root = TempRoot::new("flow");
        let img = checker(16, 8);
        // Missing reference: blessed.
        let out = check_golden(&root.0, "flow", &img, Tolerance::EXACT, false).unwrap();
        let reference = root.0.join("tests/golden/flow.png");
        assert_eq!(out, Outcome::Blessed(reference.clone()));
        assert_eq!(image::open(&reference).unwrap().to_rgba8(), img);
        // Same picture: matches.
        assert!(matches!(
            check_golden(&root.0, "flow", &img, Tolerance::EXACT, false),
            Ok(Outcome::Matched(_))
        ));
        // Small noise within tolerance passes RENDER.
        let mut noisy = img.clone();
        noisy.get_pixel_mut(0, 0).0[0] += 2;
        assert!(check_golden(&root.0, "flow", &noisy, Tolerance::RENDER, false).is_ok());
        // A real change fails and leaves the actual and diff pictures.
        let mut changed = img.clone();
        for x in 0..16 {
            changed.put_pixel(x, 3, Rgba([255, 0, 0, 255]));
        }
        let err = check_golden(&root.0, "flow", &changed, Tolerance::RENDER, false).unwrap_err();
        assert!(
            err.contains("max diff 215") && err.contains("12.5000%") && err.contains("PSNR"),
            "{err}"
        );
        let failures = root.0.join("target/golden-failures");
        assert_eq!(
            image::open(failures.join("flow-actual.png"))
                .unwrap()
                .to_rgba8(),
            changed
        );
        let diff = image::open(failures.join("flow-diff.png"))
            .unwrap()
            .to_rgba8();
        assert_eq!(diff.get_pixel(0, 0).0, [0, 0, 0, 255]);
        assert_ne!(diff.get_pixel(0, 3).0, [0, 0, 0, 255]);
        // The reference is untouched by a failure; a later pass clears the failure files.
        assert_eq!(image::open(&reference).unwrap().to_rgba8(), img);
        assert!(check_golden(&root.0, "flow", &img, Tolerance::EXACT, false).is_ok());
        assert!(!failures.join("flow-actual.png").exists());
        // Blessing replaces the reference.
        let out = check_golden(&root.0, "flow", &changed, Tolerance::EXACT, true).unwrap();
        assert!(matches!(out, Outcome::Blessed(_)));
        assert_eq!(image::open(&reference).unwrap().to_rgba8(), changed);
        // Size mismatch fails with a message naming both sizes.
        let err =
            check_golden(&root.0, "flow", &checker(4, 4), Tolerance::RENDER, false).unwrap_err();
        assert!(
            err.contains("sizes differ") && err.contains("16×8"),
            "{err}"
        );
    }

    #[test]
    fn bad_names_are_refused() {
        let root = TempRoot::new("names");
        let img = checker(2, 2);
        for name in ["", "../x", "a/b", "a.png"] {
            assert!(
                check_golden(&root.0, name, &img, Tolerance::EXACT, false).is_err(),
                "{name}"
            );
        }
        assert!(!root.0.join("tests").exists());
    }

    #[test]
    fn assert_golden_panics_with_the_metric() {
        let root = TempRoot::new("panic");
        let img = checker(4, 4);
        assert_golden_in(&root.0, "p", &img, Tolerance::EXACT); // blesses (unless env says so)
        let other = RgbaImage::from_pixel(4, 4, Rgba([0, 0, 0, 255]));
        let caught = std::panic::catch_unwind(|| {
            assert_golden_in(&root.0, "p", &other, Tolerance::EXACT);
        });
        if std::env::var("SOLTEX_BLESS").is_ok_and(|v| v == "1") {
            assert!(caught.is_ok());
        } else {
            let payload = caught.unwrap_err();
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_default();
            assert!(msg.contains("golden image `p` differs"), "{msg}");
        }
    }

    #[test]
    fn repo_root_holds_the_workspace() {
        assert!(
            repo_root()
                .join("crates")
                .join("testkit")
                .join("Cargo.toml")
                .exists()
        );
    }
}
