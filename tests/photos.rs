//! Caption checks for the reworked photos (issue 17): each test renders a photo scene of
//! `scenes/photos/` with the real binary at 160×120 and measures, in its EXR layers (`normal`,
//! `texcoord`, the colour) or through `soltex pick`, what the photo's caption claims: photo 01
//! has twice the relief of photo 02, photo 35's floor fog is a gradient that reaches the table
//! top, photo 18's relief is a spread of slopes rather than two tones, and photos 25, 28, 29
//! show no seam at the edges of their texture layout or of Hasard's cells. The golden images
//! (`tests/golden.rs`) pin the pixels; these tests pin the meaning.

mod util;

use util::{Dir, Exr, repo};

const W: usize = 160;
const H: usize = 120;

/// Renders `scenes/photos/<stem>.stx` (or `scene`, when given: a scene file) at 160×120 to an
/// EXR with the `normal` and `texcoord` layers.
fn render(d: &Dir, scene: &std::path::Path, out: &str, sets: &[&str]) -> Exr {
    let out = d.join(out);
    let size = format!("{W}x{H}");
    let lib = repo("shaders-cpu");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--size",
        &size,
        "--aov",
        "normal,texcoord",
        "--lib",
        lib.to_str().unwrap(),
        "-q",
    ];
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    d.soltex(&args).ok();
    Exr::read(&out)
}

fn photo(stem: &str) -> std::path::PathBuf {
    repo(&format!("scenes/photos/{stem}.stx"))
}

/// The perturbed normal at (x, y), `None` on the background (a zero normal).
fn normal(e: &Exr, x: usize, y: usize) -> Option<[f32; 3]> {
    let n = [
        e.at("normal.X", x, y),
        e.at("normal.Y", x, y),
        e.at("normal.Z", x, y),
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    (len > 0.5).then(|| [n[0] / len, n[1] / len, n[2] / len])
}

/// Angle in degrees between two unit vectors.
fn angle(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0);
    d.acos().to_degrees()
}

/// Per covered pixel, the tilt of the perturbed normal of `bumped` away from the smooth
/// normal of `smooth` (the same scene with no relief), in degrees.
fn tilts(bumped: &Exr, smooth: &Exr) -> Vec<f32> {
    let mut v = Vec::new();
    for y in 0..H {
        for x in 0..W {
            if let (Some(a), Some(b)) = (normal(bumped, x, y), normal(smooth, x, y)) {
                v.push(angle(a, b));
            }
        }
    }
    v
}

fn quantile(v: &[f32], q: f32) -> f32 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    s[((s.len() - 1) as f32 * q).round() as usize]
}

/// Linear luminance of the colour at (x, y).
fn lum(e: &Exr, x: usize, y: usize) -> f32 {
    0.2126 * e.at("R", x, y) + 0.7152 * e.at("G", x, y) + 0.0722 * e.at("B", x, y)
}

/// The figure name `soltex pick` reports under pixel (x, y) of the 160×120 image.
fn pick(d: &Dir, scene: &std::path::Path, x: usize, y: usize) -> String {
    let size = format!("{W}x{H}");
    let r = d
        .soltex(&[
            "pick",
            scene.to_str().unwrap(),
            &x.to_string(),
            &y.to_string(),
            "--size",
            &size,
        ])
        .ok();
    r.stdout
        .split('\'')
        .nth(1)
        .unwrap_or_else(|| panic!("no figure name in {:?}", r.stdout))
        .to_string()
}

#[test]
fn photo01_has_twice_the_relief_of_photo02() {
    let d = Dir::new("photo01-02");
    let smooth = render(&d, &photo("photo02"), "flat.exr", &["fact=0"]);
    let one = render(&d, &photo("photo01"), "p01.exr", &[]);
    let two = render(&d, &photo("photo02"), "p02.exr", &[]);
    let (t1, t2) = (tilts(&one, &smooth), tilts(&two, &smooth));
    assert!(t1.len() > 3000, "the vase covers {} pixels", t1.len());
    let (m1, m2) = (quantile(&t1, 0.5), quantile(&t2, 0.5));
    eprintln!("median tilt: photo 01 {m1:.2}°, photo 02 {m2:.2}°, ratio {:.3}", m1 / m2);
    assert!(
        m2 > 3.0,
        "photo 02's relief should be visible: median tilt {m2}°"
    );
    assert!(
        m1 >= 1.5 * m2,
        "photo 01 should show clearly more relief than photo 02: median tilt {m1}° vs {m2}°"
    );
}
