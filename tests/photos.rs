//! Caption checks for the reworked photos (issue 17): each test renders a photo scene of
//! `scenes/photos/` with the real binary at 160×120 (or, for the fine textures of photos 08,
//! 28 and 29, a 160×120 region of the full 767×575 frame) and measures, in its EXR layers
//! (`normal`, `texcoord`, the colour) or through `soltex pick`, what the photo's caption
//! claims: photo 01 has twice the relief of photo 02 (and the check fails when it has not),
//! photo 35's floor fog is a gradient that reaches the table top, photo 18's relief is a
//! spread of slopes rather than two tones, photo 25's centres show as even rings with no seam
//! where the copies meet, photo 28 keeps the sandpaper's random part and its relief is steep
//! and varied enough to read as ridges and valleys, photo 08's centre is mirrored four ways,
//! and photo 29 shows no seam at the edges of Hasard's cells and no stripes. The golden
//! images (`tests/golden.rs`) pin the pixels; these tests pin the meaning.

mod util;

use util::{Dir, Exr, repo};

const W: usize = 160;
const H: usize = 120;

/// Renders `scene` at 160×120 to an EXR with the `normal` and `texcoord` layers.
fn render(d: &Dir, scene: &std::path::Path, out: &str, sets: &[&str]) -> Exr {
    let size = format!("{W}x{H}");
    run_render(d, scene, out, sets, &["--size", &size]);
    Exr::read(&d.join(out))
}

/// Renders the 160×120 middle of `scene`'s own 767×575 frame (`--region`): the full
/// resolution, where a texture finer than the small renders' pixels is resolved.
fn render_middle(d: &Dir, scene: &std::path::Path, out: &str) -> Exr {
    render_middle_with(d, scene, out, &[])
}

/// As [`render_middle`], with `--set` overrides.
fn render_middle_with(d: &Dir, scene: &std::path::Path, out: &str, sets: &[&str]) -> Exr {
    let (x0, y0) = ((767 - W) / 2, (575 - H) / 2);
    let region = format!("{x0},{y0},{},{}", x0 + W, y0 + H);
    run_render(d, scene, out, sets, &["--region", &region]);
    let stem = out.trim_end_matches(".exr");
    Exr::read(&d.join(&format!(
        "{stem}.region-{x0}-{y0}-{}-{}.exr",
        x0 + W,
        y0 + H
    )))
}

fn run_render(d: &Dir, scene: &std::path::Path, out: &str, sets: &[&str], extra: &[&str]) {
    let out = d.join(out);
    let lib = repo("shaders-cpu");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--aov",
        "normal,texcoord",
        "--lib",
        lib.to_str().unwrap(),
        "-q",
    ];
    args.extend_from_slice(extra);
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    d.soltex(&args).ok();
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

/// The median tilt (degrees) of `bumped`'s normals away from `smooth`'s.
fn median_tilt(bumped: &Exr, smooth: &Exr) -> f32 {
    let t = tilts(bumped, smooth);
    assert!(t.len() > 3000, "the vase covers {} pixels", t.len());
    quantile(&t, 0.5)
}

/// Photos 01 and 02 (§II-3): "exactly the same texture, except that the amplitude of the
/// height variation is twice as large in 1 as in 2". The two scenes must differ in Fact
/// alone, and the median tilt of the normal (the `normal` AOV against the smooth vase) must
/// be at least 1.5 times larger in 01: the doubling is visible, not lost to a saturated
/// relief. The control renders 01 with Fact = 1 (what 02 has): the same check must fail there,
/// so it measures Fact and nothing else.
#[test]
fn photo01_has_twice_the_relief_of_photo02() {
    let (s1, s2) = (
        std::fs::read_to_string(photo("photo01")).unwrap(),
        std::fs::read_to_string(photo("photo02")).unwrap(),
    );
    let code = |s: &str| s[s.find('}').unwrap()..].to_string();
    assert_eq!(
        code(&s1).replace("param fact: real := 2 ", "param fact: real := 1 "),
        code(&s2),
        "photos 01 and 02 should differ in Fact alone"
    );
    let d = Dir::new("photo01-02");
    let smooth = render(&d, &photo("photo02"), "flat.exr", &["fact=0"]);
    let one = render(&d, &photo("photo01"), "p01.exr", &[]);
    let two = render(&d, &photo("photo02"), "p02.exr", &[]);
    let halved = render(&d, &photo("photo01"), "p01-fact1.exr", &["fact=1"]);
    let (m1, m2, mh) = (
        median_tilt(&one, &smooth),
        median_tilt(&two, &smooth),
        median_tilt(&halved, &smooth),
    );
    eprintln!(
        "median tilt: photo 01 {m1:.2}°, photo 02 {m2:.2}°, ratio {:.3}; photo 01 at Fact = 1 {mh:.2}°, ratio {:.3}",
        m1 / m2,
        mh / m2
    );
    assert!(
        m2 > 3.0,
        "photo 02's relief should be visible: median tilt {m2}°"
    );
    assert!(
        m1 >= 1.5 * m2,
        "photo 01 should show clearly more relief than photo 02: median tilt {m1}° vs {m2}°"
    );
    assert!(
        mh < 1.5 * m2 && (mh - m2).abs() < 0.05 * m2,
        "the control (photo 01 at Fact = 1) should match photo 02: {mh}° vs {m2}°"
    );
    // What one sees: the change of luminance the relief makes against the smooth vase.
    let shade = |e: &Exr| {
        let v: Vec<f32> = (0..H)
            .flat_map(|y| (0..W).map(move |x| (x, y)))
            .filter(|&(x, y)| normal(e, x, y).is_some() && normal(&smooth, x, y).is_some())
            .map(|(x, y)| (lum(e, x, y) - lum(&smooth, x, y)).abs())
            .collect();
        quantile(&v, 0.5)
    };
    let (s1, s2) = (shade(&one), shade(&two));
    eprintln!(
        "median luminance change: photo 01 {s1:.4}, photo 02 {s2:.4}, ratio {:.3}",
        s1 / s2
    );
    assert!(
        s1 >= 1.5 * s2,
        "photo 01's relief should shade clearly more than photo 02's: {s1} vs {s2}"
    );
}

/// Photo 35: the fog is a function of height only (DEBUT_TEX's FOG), so each pixel's fog
/// amount is `(L − L₀) / (1 − L₀)`, L its luminance and L₀ that of the same pixel with fog
/// off (the scene with `SetFog( FALSE )`). The floor in the lower half of the picture must
/// be neither pure white (amount 1) nor clear (amount 0) and its fog must thicken with
/// height in the picture (a vertical gradient); the table top must be in the fog.
#[test]
fn photo35_floor_fog_is_a_gradient_and_reaches_the_table_top() {
    let d = Dir::new("photo35");
    let scene = photo("photo35");
    let text = std::fs::read_to_string(&scene).unwrap();
    assert!(text.contains("SetFog( TRUE );"));
    let clear = d.write(
        "clear.stx",
        &text.replace("SetFog( TRUE );", "SetFog( FALSE );"),
    );
    let fog = render(&d, &scene, "fog.exr", &[]);
    let nofog = render(&d, &clear, "clear.exr", &[]);
    let amount = |x: usize, y: usize| {
        let (l, l0) = (lum(&fog, x, y), lum(&nofog, x, y));
        (l - l0) / (1.0 - l0).max(1e-6)
    };
    // The floor: a column left of the table, from the bottom row up to the middle row.
    let x = 20;
    for y in [H / 2 + 2, (3 * H) / 4, H - 1] {
        assert_eq!(pick(&d, &scene, x, y), "PLANCHER", "pixel ({x}, {y})");
    }
    let rows: Vec<f32> = (H / 2 + 2..H).map(|y| amount(x, y)).collect();
    eprintln!("floor fog by row (top to bottom): {rows:.3?}");
    for (i, a) in rows.iter().enumerate() {
        assert!(
            (0.03..=0.97).contains(a),
            "floor row {}: fog amount {a} (0 = clear, 1 = pure white)",
            H / 2 + 2 + i
        );
    }
    let (top, bottom) = (rows[0], rows[rows.len() - 1]);
    assert!(
        top - bottom > 0.3,
        "the floor's fog should thicken towards the back (up the picture): {top} at the top, {bottom} at the bottom"
    );
    for w in rows.windows(4).step_by(4) {
        assert!(
            w[0] >= w[3] - 0.01,
            "the gradient should be monotonic: {rows:?}"
        );
    }
    // The table top: the surfaces facing straight up near the middle of the picture that the
    // fog lightens by less than half (the floor is tilted 2°, its n.y < 0.9995); `pick` names one.
    let table: Vec<(usize, usize)> = (0..W)
        .flat_map(|x| (0..H).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            (W / 2 - 30..W / 2 + 30).contains(&x)
                && normal(&fog, x, y).is_some_and(|n| n[1] > 0.9999)
                && amount(x, y) < 0.5
                && y < H / 2 + 10
        })
        .collect();
    assert!(table.len() > 40, "table top pixels found: {}", table.len());
    let (tx, ty) = table[table.len() / 2];
    assert_eq!(pick(&d, &scene, tx, ty), "TABLE", "pixel ({tx}, {ty})");
    let fogged: Vec<f32> = table.iter().map(|&(x, y)| amount(x, y)).collect();
    let m = quantile(&fogged, 0.5);
    eprintln!(
        "table top: {} pixels, median fog amount {m:.3}",
        table.len()
    );
    assert!(
        m > 0.05,
        "the table top should be in the fog: median amount {m}"
    );
}

/// Photo 18: the stripes read as relief when the tilts of the normals spread over a range
/// instead of piling up at grazing (two tones of full light and full shade).
#[test]
fn photo18_relief_is_spread_not_two_valued() {
    let d = Dir::new("photo18");
    let smooth = render(&d, &photo("photo18"), "flat.exr", &["fact=0"]);
    let bumped = render(&d, &photo("photo18"), "p18.exr", &[]);
    let t = tilts(&bumped, &smooth);
    assert!(t.len() > 10000, "the column covers {} pixels", t.len());
    let mut bins = [0usize; 9];
    for a in &t {
        bins[((a / 10.0) as usize).min(8)] += 1;
    }
    let share: Vec<f32> = bins.iter().map(|&b| b as f32 / t.len() as f32).collect();
    eprintln!(
        "photo 18 tilt quartiles {:.1}° {:.1}° {:.1}°, share per 10° bin {share:.3?}",
        quantile(&t, 0.25),
        quantile(&t, 0.5),
        quantile(&t, 0.75)
    );
    let largest = share.iter().cloned().fold(0.0f32, f32::max);
    assert!(
        largest < 0.5,
        "one 10° bin holds {largest} of the tilts: {share:?}"
    );
    let populated = share.iter().filter(|&&s| s >= 0.1).count();
    assert!(
        populated >= 3,
        "the tilts should spread over at least three 10° bins holding 10 % each: {share:?}"
    );
    assert!(
        share[8] < 0.1,
        "{} of the normals are tilted past 80° (saturated relief)",
        share[8]
    );
}

/// Steps of the perturbed normal between adjacent covered pixels that straddle an edge
/// (`across(t_a, t_b)` on the two pixels' texture coordinates), each compared with the steps
/// of the pairs just before and after it on the same row or column that straddle none (so a
/// perspective, whose far pixels both cross more edges and step more, does not bias it):
/// (mean step across edges, mean step of their neighbours, pairs across).
fn steps(e: &Exr, across: impl Fn([f32; 3], [f32; 3]) -> bool) -> (f32, f32, usize) {
    let t = |x, y| {
        [
            e.at("texcoord.X", x, y),
            e.at("texcoord.Y", x, y),
            e.at("texcoord.Z", x, y),
        ]
    };
    // The step from pixel p to pixel q, with whether it crosses an edge; None off the figure.
    let step = |p: (usize, usize), q: (usize, usize)| -> Option<(f32, bool)> {
        let (a, b) = (normal(e, p.0, p.1)?, normal(e, q.0, q.1)?);
        Some((angle(a, b), across(t(p.0, p.1), t(q.0, q.1))))
    };
    let (mut sa, mut sn, mut n) = (0.0f64, 0.0f64, 0usize);
    for y in 1..H - 2 {
        for x in 1..W - 2 {
            for (dx, dy) in [(1, 0), (0, 1)] {
                let at = |k: usize| (x + k * dx - dx, y + k * dy - dy);
                // Pairs (k, k + 1) for k = 0, 1, 2: the middle one across, its neighbours not.
                let (Some(before), Some(mid), Some(after)) =
                    (step(at(0), at(1)), step(at(1), at(2)), step(at(2), at(3)))
                else {
                    continue;
                };
                if mid.1 && !before.1 && !after.1 {
                    sa += mid.0 as f64;
                    sn += (before.0 + after.0) as f64 / 2.0;
                    n += 1;
                }
            }
        }
    }
    assert!(n > 50, "pairs across edges with clean neighbours: {n}");
    ((sa / n as f64) as f32, (sn / n as f64) as f32, n)
}

/// Whether two texture coordinates lie in different cells of a lattice of `n` cells per
/// unit along the axes `axes` (the texture box's own faces are the lattice with n = 1).
fn different_cells(a: [f32; 3], b: [f32; 3], n: f32, axes: &[usize]) -> bool {
    axes.iter()
        .any(|&i| (a[i] * n).floor() != (b[i] * n).floor() || (a[i] - b[i]).abs() > 0.5)
}

/// Photo 25: the rings repeat with the texture space; where the copies meet (t wraps from 1
/// to 0, and at the thirds where the former 3 × 3 layout had its cells) the normal must not
/// step more than it does anywhere else.
#[test]
fn photo25_rings_have_no_seams() {
    let d = Dir::new("photo25");
    let e = render(&d, &photo("photo25"), "p25.exr", &[]);
    let (wrap, within, n) = steps(&e, |a, b| different_cells(a, b, 1.0, &[0, 2]));
    eprintln!(
        "photo 25: mean normal step {wrap:.3}° across the copies' edges ({n} pairs), {within:.3}° beside them"
    );
    assert!(
        within > 0.05,
        "the rings should tilt the normals ({within}°)"
    );
    assert!(
        wrap < 1.5 * within,
        "a seam where the copies meet: {wrap}° vs {within}°"
    );
    let (thirds, within3, _) = steps(&e, |a, b| different_cells(a, b, 3.0, &[0, 2]));
    assert!(
        thirds < 1.5 * within3,
        "a seam at the thirds of the space: {thirds}° vs {within3}°"
    );
}

/// Photo 25: each centre shows as a ring. Per covered pixel, its distance r to the nearest
/// centre of the texture space's copies (from the `texcoord` layer; the centre is the middle
/// of each copy) and its luminance: the mean luminance by ring of width 0.02 must peak at a
/// radius r₀ with 0.06 ≤ r₀ ≤ 0.42, a fifth above both the darkest of the disc inside it and
/// of the ground outside it, and the ring must be lit the same all the way round (a mound lit from one side
/// is bright on one side and dark on the other: the mean luminance by eighth of the ring then
/// varies about as much as the ring stands out).
#[test]
fn photo25_centres_show_as_even_rings() {
    let d = Dir::new("photo25-rings");
    let e = render(&d, &photo("photo25"), "p25.exr", &[]);
    const BINS: usize = 25;
    let (mut sum, mut count) = ([0.0f64; BINS], [0usize; BINS]);
    let mut pixels = Vec::new();
    for y in 0..H {
        for x in 0..W {
            if normal(&e, x, y).is_none() {
                continue;
            }
            let (u, v) = (
                e.at("texcoord.X", x, y) - 0.5,
                e.at("texcoord.Z", x, y) - 0.5,
            );
            let r = (u * u + v * v).sqrt();
            let l = lum(&e, x, y);
            let b = (r / 0.02) as usize;
            if b < BINS {
                sum[b] += l as f64;
                count[b] += 1;
            }
            pixels.push((r, v.atan2(u), l));
        }
    }
    let profile: Vec<f32> = (0..BINS)
        .map(|b| (sum[b] / count[b].max(1) as f64) as f32)
        .collect();
    eprintln!("photo 25: mean luminance by radius (bins of 0.02): {profile:.3?}");
    assert!(count.iter().take(BINS - 1).all(|&c| c > 10), "{count:?}");
    let peak = (3..BINS - 3)
        .max_by(|&a, &b| profile[a].total_cmp(&profile[b]))
        .unwrap();
    let r0 = (peak as f32 + 0.5) * 0.02;
    let low = |r: std::ops::Range<usize>| profile[r].iter().cloned().fold(f32::MAX, f32::min);
    let (inside, outside, ring) = (low(2..peak), low(peak..BINS), profile[peak]);
    eprintln!(
        "photo 25: ring at r = {r0:.2}: {ring:.3}, the disc inside {inside:.3}, the ground outside {outside:.3}"
    );
    assert!(
        (0.06..=0.42).contains(&r0),
        "the ring should lie around the centre, not at the copies' edges: r = {r0}"
    );
    assert!(
        ring > 1.2 * inside && ring > 1.2 * outside,
        "the ring should stand out: {ring} at r = {r0}, {inside} inside, {outside} outside"
    );
    // The ring's eighths: the pixels within 0.03 of r₀, by the angle about the centre.
    let mut eighth = [(0.0f64, 0usize); 8];
    for &(r, a, l) in &pixels {
        if (r - r0).abs() < 0.03 {
            let k = (((a + std::f32::consts::PI) / (std::f32::consts::PI / 4.0)) as usize).min(7);
            eighth[k].0 += l as f64;
            eighth[k].1 += 1;
        }
    }
    let means: Vec<f32> = eighth
        .iter()
        .map(|&(s, n)| {
            assert!(n > 10, "ring eighths: {eighth:?}");
            (s / n as f64) as f32
        })
        .collect();
    let (lo, hi) = means
        .iter()
        .fold((f32::MAX, f32::MIN), |(lo, hi), &m| (lo.min(m), hi.max(m)));
    eprintln!("photo 25: the ring's eighths {means:.3?}");
    assert!(
        hi - lo < 0.25 * (ring - inside.max(outside)),
        "the ring should be even all round: eighths from {lo} to {hi}, the ring stands {} out",
        ring - inside.max(outside)
    );
}

/// Photo 08: blots with the four-way symmetry of the mirror planes at the centre. In the
/// 160 × 120 middle of the full frame (the planes x = 0 and y = 0 cross at its centre), the
/// luminance must correlate with its own mirror images left-right and top-bottom (what one
/// sees is symmetric, not only the relief), and the blots must be there: the normals' tilt
/// varies over the region.
#[test]
fn photo08_centre_blots_are_mirrored_four_ways() {
    let d = Dir::new("photo08");
    let e = render_middle(&d, &photo("photo08"), "p08.exr");
    // The frame is 767 × 575: its centre is pixel (383, 287), the middle region starts at
    // (303, 227), so pixel (x, y) of the region mirrors to (160 − x, y) and (x, 120 − y).
    let corr = |pairs: &[(f32, f32)]| {
        let n = pairs.len() as f64;
        let (ma, mb) = pairs.iter().fold((0.0, 0.0), |(a, b), &(x, y)| {
            (a + x as f64 / n, b + y as f64 / n)
        });
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for &(a, b) in pairs {
            let (a, b) = (a as f64 - ma, b as f64 - mb);
            sab += a * b;
            saa += a * a;
            sbb += b * b;
        }
        (sab / (saa * sbb).sqrt()) as f32
    };
    let (mut lr, mut tb) = (Vec::new(), Vec::new());
    for y in 1..H {
        for x in 1..W {
            lr.push((lum(&e, x, y), lum(&e, W - x, y)));
            tb.push((lum(&e, x, y), lum(&e, x, H - y)));
        }
    }
    // A control: the region against itself shifted by a quarter of its width.
    let shifted: Vec<(f32, f32)> = (1..H)
        .flat_map(|y| (1..W / 2).map(move |x| (x, y)))
        .map(|(x, y)| (lum(&e, x, y), lum(&e, x + W / 4, y)))
        .collect();
    let (clr, ctb, cshift) = (corr(&lr), corr(&tb), corr(&shifted));
    let mut tilt = Vec::new();
    for y in 0..H {
        for x in 0..W {
            let n = normal(&e, x, y).expect("the panel fills the frame");
            tilt.push(angle(n, [0.0, 0.0, -1.0]));
        }
    }
    let (t10, t50, t90) = (
        quantile(&tilt, 0.1),
        quantile(&tilt, 0.5),
        quantile(&tilt, 0.9),
    );
    eprintln!(
        "photo 08: mirror correlation of the luminance left-right {clr:.3}, top-bottom {ctb:.3} (shifted: {cshift:.3}); tilt 10/50/90 % {t10:.1}° {t50:.1}° {t90:.1}°"
    );
    assert!(
        clr > 0.9 && ctb > 0.9,
        "the centre should be mirrored four ways: correlations {clr} (left-right), {ctb} (top-bottom)"
    );
    assert!(
        cshift < 0.5,
        "a shifted copy should not match (the pattern is not uniform): {cshift}"
    );
    assert!(
        t90 - t10 > 10.0 && t90 < 80.0,
        "the blots' slopes should vary without saturating: tilt 10 % {t10}°, 90 % {t90}°"
    );
}

/// Photo 29: Hasard's cells (32 per unit of texture space, SPEC §7.3) must not show as
/// seams: the normal must not step more across a cell edge than inside a cell.
fn no_hasard_seams(stem: &str, axes: &[usize]) {
    let d = Dir::new(stem);
    let e = render_middle(&d, &photo(stem), &format!("{stem}.exr"));
    let (edge, within, n) = steps(&e, |a, b| different_cells(a, b, 32.0, axes));
    eprintln!(
        "{stem}: mean normal step {edge:.3}° across Hasard's cell edges ({n} pairs), {within:.3}° beside them"
    );
    assert!(
        within > 0.05,
        "the relief should tilt the normals ({within}°)"
    );
    assert!(
        edge < 1.3 * within,
        "{stem}: Hasard's cell edges show as seams: {edge}° vs {within}°"
    );
}

#[test]
fn photo29_plaster_has_no_hasard_seams() {
    no_hasard_seams("photo29", &[0, 1, 2]);
}

/// The highest peak of the luminance autocorrelation along the rows of `e` (each row less its
/// mean, summed over rows, over the lag-0 sum), at lags from the end of the central peak (the
/// first lag where it stops falling) to 60 pixels: high when a pattern repeats along the rows
/// (Hasard's zebra stripes repeat once per cell), near 0 for a grain with no period. Returns
/// (peak, its lag).
fn row_period_peak(e: &Exr) -> (f32, usize) {
    let rows: Vec<Vec<f64>> = (0..H)
        .map(|y| {
            let l: Vec<f64> = (0..W).map(|x| lum(e, x, y) as f64).collect();
            let m = l.iter().sum::<f64>() / W as f64;
            l.iter().map(|v| v - m).collect()
        })
        .collect();
    let r = |k: usize| -> f64 {
        rows.iter()
            .map(|l| (0..W - k).map(|x| l[x] * l[x + k]).sum::<f64>() / (W - k) as f64)
            .sum()
    };
    let r0 = r(0);
    assert!(r0 > 0.0, "the wall's luminance does not vary");
    let ac: Vec<f32> = (0..=60).map(|k| (r(k) / r0) as f32).collect();
    // Past the central peak: from the first lag where the correlation stops falling.
    let first = (1..60).find(|&k| ac[k + 1] >= ac[k]).unwrap_or(60);
    (first..=60)
        .map(|k| (ac[k], k))
        .fold((f32::MIN, 0), |a, b| if b.0 > a.0 { b } else { a })
}

/// Photo 29: plaster, not zebra stripes: in the middle of the full frame, the luminance along
/// the rows has no dominant period. The scene it replaces (Hasard's stripes under a 64³ table
/// on a wall parallel to two axes of the texture space) peaks at 0.19 at 23 pixels (0.17 at
/// 11: its stripes repeat every 11 or 12 pixels); this one at 0.05.
#[test]
fn photo29_plaster_has_no_stripes() {
    let d = Dir::new("photo29-stripes");
    let e = render_middle(&d, &photo("photo29"), "p29.exr");
    let (peak, lag) = row_period_peak(&e);
    eprintln!("photo 29: row autocorrelation peaks at {peak:.3} (lag {lag} px)");
    assert!(
        peak < 0.1,
        "photo 29 repeats along its rows (stripes): autocorrelation {peak} at {lag} px"
    );
}

/// Photo 28 keeps the sandpaper's random part (§V-1: C > 0.3) and it shows: the scene's C
/// is above 0.3, and the same view with C = 0 tilts the normals differently (the median
/// angle between the two renders' normals is large), so the random phase is not lost in
/// the table.
#[test]
fn photo28_keeps_the_random_part() {
    let d = Dir::new("photo28-random");
    let out = d
        .soltex(&["params", photo("photo28").to_str().unwrap()])
        .ok()
        .stdout;
    let c: f64 = out
        .lines()
        .find_map(|l| {
            let mut w = l.split_whitespace();
            (w.next() == Some("c")).then(|| w.find_map(|v| v.parse().ok()))?
        })
        .unwrap_or_else(|| panic!("no param c in {out:?}"));
    assert!(c > 0.3, "photo 28's random part C = {c} is not above 0.3");
    let with = render_middle(&d, &photo("photo28"), "c.exr");
    let without = render_middle_with(&d, &photo("photo28"), "c0.exr", &["c=0"]);
    let t = tilts(&with, &without);
    assert!(t.len() > 10000, "the land covers {} pixels", t.len());
    let median = quantile(&t, 0.5);
    eprintln!("photo 28: median angle between the normals with C = {c} and C = 0: {median:.1}°");
    assert!(
        median > 10.0,
        "photo 28's random part barely changes the relief: {median}°"
    );
}

/// Photo 28: relief that reads as a landscape of ridges and valleys, not as gently rolling
/// ground. In the middle of the full frame (the table's cells are a few pixels wide: a
/// 160×120 render smooths them away), the tilts of the normals (against the same land with
/// no relief) spread over a range with a median of at least 15° and few saturated past 80°,
/// and the low sun leaves a real share of the ground in shade and lit: the diffuse term
/// N·L of the perturbed normal against the flat land's, darker or lighter by a quarter (the
/// colour comes from height, so the normals rather than the luminance are compared).
#[test]
fn photo28_relief_reads_as_ridges_and_valleys() {
    let d = Dir::new("photo28");
    let smooth = render_middle_with(&d, &photo("photo28"), "flat.exr", &["fact=0"]);
    let bumped = render_middle(&d, &photo("photo28"), "p28.exr");
    let t = tilts(&bumped, &smooth);
    assert!(t.len() > 10000, "the plain covers {} pixels", t.len());
    let mut bins = [0usize; 9];
    for a in &t {
        bins[((a / 10.0) as usize).min(8)] += 1;
    }
    let share: Vec<f32> = bins.iter().map(|&b| b as f32 / t.len() as f32).collect();
    let median = quantile(&t, 0.5);
    eprintln!(
        "photo 28 tilt quartiles {:.1}° {median:.1}° {:.1}°, share per 10° bin {share:.3?}",
        quantile(&t, 0.25),
        quantile(&t, 0.75)
    );
    assert!(
        median >= 15.0,
        "the relief is too gentle: median tilt {median}°"
    );
    assert!(
        share[8] < 0.1,
        "{} of the normals are tilted past 80° (saturated relief)",
        share[8]
    );
    let populated = share.iter().filter(|&&s| s >= 0.1).count();
    assert!(
        populated >= 3,
        "the tilts should spread over at least three 10° bins holding 10 % each: {share:?}"
    );
    // Lit and shaded: N·L against the flat land's, with L towards the scene's sun (it shines
    // along (-1, -0.25, 0.2)).
    let l = {
        let v = [1.0f32, 0.25, -0.2];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / n, v[1] / n, v[2] / n]
    };
    let ndotl = |n: [f32; 3]| (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
    let (mut dark, mut light, mut n) = (0usize, 0usize, 0usize);
    for y in 0..H {
        for x in 0..W {
            if let (Some(a), Some(b)) = (normal(&bumped, x, y), normal(&smooth, x, y)) {
                let (s, s0) = (ndotl(a), ndotl(b));
                n += 1;
                dark += (s < 0.75 * s0) as usize;
                light += (s > 1.25 * s0) as usize;
            }
        }
    }
    let (dark, light) = (dark as f32 / n as f32, light as f32 / n as f32);
    eprintln!("photo 28: {dark:.3} of the ground in shade, {light:.3} lit");
    assert!(
        dark > 0.2 && light > 0.2,
        "a low sun over ridges should leave both shaded and lit slopes: {dark} in shade, {light} lit"
    );
}
