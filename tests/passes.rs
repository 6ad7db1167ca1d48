//! End-to-end checks of the fog and colour passes through the real binary, where the report
//! gives the exact answer: photo 34's ground fog (report §V-3) on a plane at known heights.
//! Knows nothing about the renderer's internals: it reads the linear EXR the CLI writes.

mod util;

use util::Dir;

/// A vertical plane z = 0 spanning y ∈ [-10, 70], lit by ambient light only (so the lit colour
/// is exactly the figure's colour C), seen by a parallel camera whose window maps pixel row r
/// of a 100×100 image to y = 50 − (r + ½).
const PLANE: &str = "
uses 'fog.stx';
var f: fig;
begin
  f := grid(<<-60, -10, 0>>, <<120, 0, 0>>, <<0, 80, 0>>, 1, 1);
  putrgb(f, 0.2, 0.4, 0.6);
  parcam(<<0, 0, -100>>, <<0, 0, 0>>, <<0, 1, 0>>);
  window(<<-50, -50>>, <<50, 50>>);
  viewport(<<0, 0>>, inqmaxviewport);
  resolution(100, 100);
  diffuse(<<1, 1, 1>>);
  bckcolor(0, 0, 0);
  setfog(true);
  draw f;
  image;
end.
";

fn check_fog(extra: &[&str]) {
    let d = Dir::new("fog34");
    d.write("plane.stx", PLANE);
    let shaders = util::repo("shaders-cpu");
    let mut args = vec![
        "render",
        "plane.stx",
        "-o",
        "plane.exr",
        "--lib",
        shaders.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    d.soltex(&args).ok();
    let img = util::Exr::read(&d.join("plane.exr"));
    let c = [0.2f32, 0.4, 0.6];
    for row in [5usize, 10, 20, 30, 40, 49, 55] {
        let y = 50.0 - (row as f32 + 0.5);
        // Report §V-3, photo 34: IF Y < 40 THEN TT := Y/40; colour := 1 − TT + TT·colour.
        let want: Vec<f32> = c
            .iter()
            .map(|&k| {
                if y < 40.0 {
                    1.0 - y / 40.0 + y / 40.0 * k
                } else {
                    k
                }
            })
            .collect();
        let got = [
            img.at("R", 50, row),
            img.at("G", 50, row),
            img.at("B", 50, row),
        ];
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() < 1e-4,
                "row {row} (y = {y}): got {got:?}, want {want:?}"
            );
        }
    }
}

#[test]
fn photo34_fog_gives_the_reports_blend_compiled() {
    check_fog(&[]);
}

#[test]
fn photo34_fog_gives_the_reports_blend_interpreted() {
    check_fog(&["--interpret"]);
}

/// A plane crossing x = 0 whose texture box starts at x = 0 is mirrored there (report §I-3,
/// photo 5): the perturbed normals at x and −x are mirror images. The same plane moved into
/// x ≥ 0 before `init_text` (the report's recipe to avoid the symmetry) is not mirrored.
fn normals_x(mirrored: bool) -> Vec<(f32, f32)> {
    let setup = if mirrored {
        "init_text(f, 0, 50, 0, 50, 0, 1);"
    } else {
        "translate(f, <<60, 60, 0>>); init_text(f, 10, 110, 10, 110, 0, 1); translate(f, <<-60, -60, 0>>);"
    };
    let scene = format!(
        "function bump(x, y, z: real): real;\nbegin\n  bump := 3 * x * x;\nend;\n\
         var f: fig;\nbegin\n  f := grid(<<-50, -50, 0>>, <<100, 0, 0>>, <<0, 100, 0>>, 4, 4);\n  {setup}\n\
         settexture(true);\n  parcam(<<0, 0, -100>>, <<0, 0, 0>>, <<0, 1, 0>>);\n\
         window(<<-50, -50>>, <<50, 50>>);\n  viewport(<<0, 0>>, inqmaxviewport);\n  resolution(100, 100);\n\
         point(1, <<1, 1, 1>>, <<0, 0, 1>>);\n  draw f;\n  image;\nend.\n"
    );
    let d = Dir::new(if mirrored { "mirror" } else { "nomirror" });
    d.write("m.stx", &scene);
    d.soltex(&["render", "m.stx", "-o", "m.exr", "--aov", "normal"])
        .ok();
    let img = util::Exr::read(&d.join("m.exr"));
    let row = 37;
    (0..50)
        .map(|x| (img.at("normal.X", x, row), img.at("normal.X", 99 - x, row)))
        .collect()
}

#[test]
fn texture_space_is_mirrored_at_x_0() {
    let pairs = normals_x(true);
    let tilt = pairs.iter().map(|(l, _)| l.abs()).fold(0.0f32, f32::max);
    assert!(
        tilt > 0.05,
        "the relief should tilt the normals (max |n.x| = {tilt})"
    );
    for (x, (l, r)) in pairs.iter().enumerate() {
        assert!(
            (l + r).abs() < 2e-3,
            "column {x}: n.x = {l} and mirrored {r} should be opposite"
        );
    }
    let moved = normals_x(false);
    let worst = moved
        .iter()
        .map(|(l, r)| (l + r).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst > 0.05,
        "a figure moved off x = 0 before init_text must not be mirrored ({worst})"
    );
}
