//! Command-line tests that drive the real `soltex` binary: each subcommand, exit codes, located
//! messages, and that a failed render leaves no file. Knows nothing about the crates' internals.

mod util;

use util::{Dir, repo};

const SPHERE: &str = "
var f: fig;
begin
  f := sphere(40, 24, 16);
  putcolor(f, 150, 0.5, 0.8);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  diffuse(<<0.2, 0.2, 0.2>>);
  bckcolor(0, 0.75, 1);
  draw f;
  image;
end.
";

#[test]
fn version_and_help() {
    let d = Dir::new("version");
    let r = d.soltex(&["--version"]).ok();
    assert!(r.stdout.starts_with("soltex "), "{}", r.stdout);
    let r = d.soltex(&["--help"]).ok();
    for cmd in ["render", "check", "params", "eval", "pick", "batch"] {
        assert!(
            r.stdout.contains(cmd),
            "--help does not mention {cmd}:\n{}",
            r.stdout
        );
    }
}

#[test]
fn eval_prints_values() {
    let d = Dir::new("eval");
    assert_eq!(d.soltex(&["eval", "1 + 2 * 3"]).ok().stdout.trim(), "7");
    assert_eq!(d.soltex(&["eval", "7 div 2"]).ok().stdout.trim(), "3");
    assert_eq!(
        d.soltex(&["eval", "<<1, 2>> + <<1, 1, 1>>"])
            .ok()
            .stdout
            .trim(),
        "<<2, 3, 1>>"
    );
    let h: f64 = d
        .soltex(&["eval", "hasard(0.1, 0.2, 0.3)"])
        .ok()
        .stdout
        .trim()
        .parse()
        .unwrap();
    assert!((h - soltex_noise::hasard(0.1, 0.2, 0.3, 0.0)).abs() < 1e-12);
    let r = d.soltex(&["eval", "1 +"]).fails_with(2);
    assert!(r.stderr.contains("error:"), "{}", r.stderr);
}

#[test]
fn check_accepts_the_report_ports() {
    let d = Dir::new("ports");
    for scene in [
        "scenes/report/orange.stx",
        "scenes/report/scene.stx",
        "scenes/report/die_mcube.stx",
        "scenes/report/vase_mzact.stx",
    ] {
        let path = repo(scene);
        let r = d.soltex(&["check", path.to_str().unwrap()]).ok();
        assert!(r.stderr.contains("ok (1 image)"), "{scene}: {}", r.stderr);
    }
}

#[test]
fn params_lists_the_scene_prompts() {
    let d = Dir::new("params");
    let path = repo("scenes/report/scene.stx");
    let r = d.soltex(&["params", path.to_str().unwrap()]).ok();
    for name in ["Repetition_Vase", "Per_X", "FactT", "Omega"] {
        assert!(
            r.stdout.contains(name),
            "params lacks {name}:\n{}",
            r.stdout
        );
    }
    assert!(
        r.stdout.contains("+Periode en X (Vase) ?"),
        "prompt missing:\n{}",
        r.stdout
    );
}

#[test]
fn set_overrides_and_rejects_unknown_params() {
    let d = Dir::new("set");
    d.write(
        "p.stx",
        "param n: integer := 3 'how many';\nbegin writeln(n * 2); image; end.\n",
    );
    let r = d.soltex(&["check", "p.stx", "--set", "n=5"]).ok();
    assert!(r.stderr.contains("10"), "{}", r.stderr);
    let r = d.soltex(&["check", "p.stx", "--set", "m=5"]).fails_with(2);
    assert!(
        r.stderr.contains('m') && r.stderr.contains('n'),
        "{}",
        r.stderr
    );
    let r = d
        .soltex(&["check", "p.stx", "--set", "n=abc"])
        .fails_with(2);
    assert!(r.stderr.contains("abc"), "{}", r.stderr);
}

#[test]
fn a_typo_is_located_with_a_caret() {
    let d = Dir::new("typo");
    d.write(
        "t.stx",
        "var f: fig;\nbegin\n  f := sphere(40, 24, 16);\n  drow f;\nend.\n",
    );
    let r = d.soltex(&["check", "t.stx"]).fails_with(2);
    let first = r.stderr.lines().next().unwrap_or("");
    assert!(
        first.starts_with("t.stx:4:"),
        "first line should locate the typo: {}",
        r.stderr
    );
    assert!(
        r.stderr.contains("drow f;"),
        "source line missing: {}",
        r.stderr
    );
    assert!(r.stderr.contains('^'), "caret missing: {}", r.stderr);
}

#[test]
fn render_writes_png_and_exr() {
    let d = Dir::new("render");
    d.write("s.stx", SPHERE);
    d.soltex(&["render", "s.stx", "-o", "s.png", "--size", "64x48"])
        .ok();
    let img = image::open(d.join("s.png"))
        .expect("png decodes")
        .to_rgba8();
    assert_eq!(img.dimensions(), (64, 48));
    // The background is hls(0, 0.75, 1) = (0.5, 0.5, 1) linear: sRGB 188, 188, 255.
    assert_eq!(img.get_pixel(0, 0).0, [188, 188, 255, 255]);
    // --png-compression best: a smaller (or equal) file with the same pixels.
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "best.png",
        "--size",
        "64x48",
        "--png-compression",
        "best",
    ])
    .ok();
    let best = image::open(d.join("best.png"))
        .expect("png decodes")
        .to_rgba8();
    assert_eq!(best.as_raw(), img.as_raw());
    let size = |f: &str| std::fs::metadata(d.join(f)).map(|m| m.len()).unwrap_or(0);
    assert!(size("best.png") <= size("s.png"));
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "x.png",
        "--png-compression",
        "tiny",
    ])
    .fails_with(2);
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "s.exr",
        "--size",
        "64x48",
        "--aov",
        "depth,normal",
    ])
    .ok();
    assert!(d.join("s.exr").is_file());
    assert_eq!(
        d.files().iter().filter(|f| f.contains("tmp")).count(),
        0,
        "temp files left: {:?}",
        d.files()
    );
}

#[test]
fn render_is_deterministic_across_thread_counts() {
    let d = Dir::new("threads");
    d.write("s.stx", SPHERE);
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "a.png",
        "--size",
        "96x64",
        "--aa",
        "3",
        "--threads",
        "1",
    ])
    .ok();
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "b.png",
        "--size",
        "96x64",
        "--aa",
        "3",
        "--threads",
        "2",
    ])
    .ok();
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "c.png",
        "--size",
        "96x64",
        "--aa",
        "3",
        "--threads",
        "3",
    ])
    .ok();
    let a = std::fs::read(d.join("a.png")).unwrap();
    assert_eq!(a, std::fs::read(d.join("b.png")).unwrap());
    assert_eq!(a, std::fs::read(d.join("c.png")).unwrap());
}

#[test]
fn each_image_writes_the_next_frame() {
    let d = Dir::new("frames");
    d.write(
        "two.stx",
        &SPHERE.replace(
            "image;\nend.",
            "image;\n  translate(f, <<20, 0, 0>>);\n  image;\nend.",
        ),
    );
    d.soltex(&["render", "two.stx", "-o", "out.png", "--size", "32x24"])
        .ok();
    assert!(d.join("out.png").is_file());
    assert!(d.join("out-0002.png").is_file());
}

#[test]
fn failed_renders_leave_no_file() {
    let d = Dir::new("nofile");
    d.write("s.stx", SPHERE);
    // Missing output directory: a usage error, before the scene runs.
    let r = d
        .soltex(&[
            "render",
            "s.stx",
            "-o",
            "missing/dir/s.png",
            "--size",
            "32x24",
        ])
        .fails_with(2);
    assert!(r.stderr.contains("missing"), "{}", r.stderr);
    // A runtime error in the script after `image` started nothing.
    d.write(
        "late.stx",
        &SPHERE.replace("image;", "image;\n  f := sphere(1/0, 3, 3);"),
    );
    d.soltex(&["render", "late.stx", "-o", "late.png", "--size", "32x24"])
        .fails_with(2);
    // Too large for the memory limit: render error, nothing written.
    let r = d
        .soltex(&[
            "render",
            "s.stx",
            "-o",
            "big.png",
            "--size",
            "16384x16384",
            "--aa",
            "8",
            "--max-memory",
            "64",
        ])
        .fails_with(3);
    assert!(r.stderr.contains("max-memory"), "{}", r.stderr);
    assert!(!d.join("big.png").exists());
    // A bad extension is refused before the scene runs, as a usage error.
    let r = d
        .soltex(&["render", "s.stx", "-o", "s.jpg", "--size", "32x24"])
        .fails_with(2);
    assert!(
        r.stderr.contains("must end in .png or .exr"),
        "{}",
        r.stderr
    );
    let left: Vec<_> = d
        .files()
        .into_iter()
        .filter(|f| !f.ends_with(".stx") && f != "late.png")
        .collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}

#[test]
fn io_and_scene_errors_have_distinct_codes() {
    let d = Dir::new("codes");
    d.soltex(&["check", "nothere.stx"]).fails_with(1);
    d.soltex(&["check", "."]).fails_with(1);
    d.write("div.stx", "var x: real;\nbegin\n  x := 1/0;\nend.\n");
    let r = d.soltex(&["check", "div.stx"]).fails_with(2);
    assert!(
        r.stderr
            .starts_with("div.stx:3:10: error: division by zero"),
        "{}",
        r.stderr
    );
    d.write("empty.stx", "");
    d.soltex(&["render", "empty.stx", "-o", "e.png"])
        .fails_with(2);
    d.write_bytes("bin.stx", &[0xff, 0xfe, 0x00, 0x41]);
    let r = d.soltex(&["check", "bin.stx"]).run();
    assert!(
        r.code == 1 || r.code == 2,
        "invalid UTF-8 exit {}: {}",
        r.code,
        r.stderr
    );
    assert!(!r.stderr.contains("panicked"));
}

#[test]
fn pick_names_the_figure_under_a_pixel() {
    let d = Dir::new("pick");
    d.write(
        "s.stx",
        &SPHERE.replace("putcolor", "putnamefig(f, 'BALL');\n  putcolor"),
    );
    let r = d
        .soltex(&["pick", "s.stx", "32", "24", "--size", "64x48"])
        .ok();
    assert!(r.stdout.contains("'BALL'"), "{}", r.stdout);
    let r = d
        .soltex(&["pick", "s.stx", "0", "0", "--size", "64x48"])
        .ok();
    assert!(r.stdout.contains("background"), "{}", r.stdout);
}

#[test]
fn exr_background_is_the_linear_hls_colour() {
    let d = Dir::new("exr");
    d.write("s.stx", SPHERE);
    d.soltex(&[
        "render",
        "s.stx",
        "-o",
        "s.exr",
        "--size",
        "64x48",
        "--aov",
        "depth,normal,position",
    ])
    .ok();
    let img = util::Exr::read(&d.join("s.exr"));
    let names = img.names();
    for want in ["R", "G", "B", "A", "depth.Z", "normal.X", "position.Y"] {
        assert!(
            names.contains(&want),
            "channel {want} missing from {names:?}"
        );
    }
    let value = |name: &str, x: usize, y: usize| img.at(name, x, y);
    // hls(0, 0.75, 1) in the Tektronix convention is (0.5, 0.5, 1), stored linear as is.
    assert_eq!(
        (
            value("R", 0, 0),
            value("G", 0, 0),
            value("B", 0, 0),
            value("A", 0, 0)
        ),
        (0.5, 0.5, 1.0, 0.0)
    );
    // The sphere covers the centre: alpha 1, depth about 300 - 40.
    assert_eq!(value("A", 32, 24), 1.0);
    let z = value("depth.Z", 32, 24);
    assert!((z - 260.0).abs() < 2.0, "depth at the centre {z}");
}

#[test]
fn obj_and_gltf_models_load_relative_to_the_scene() {
    let d = Dir::new("models");
    for f in ["tetra.obj", "quad.gltf", "tetra.glb"] {
        std::fs::copy(
            repo(&format!("crates/mesh/tests/data/{f}")),
            d.join(&format!("models/{f}")),
        )
        .or_else(|_| {
            std::fs::create_dir_all(d.join("models"))?;
            std::fs::copy(
                repo(&format!("crates/mesh/tests/data/{f}")),
                d.join(&format!("models/{f}")),
            )
        })
        .unwrap();
    }
    d.write(
        "m.stx",
        "var a, b, c: fig;\nbegin\n  a := load('models/tetra.obj');\n  b := load('models/quad.gltf');\n  c := load('models/tetra.glb');\n  writeln(nbpolygones(a), ' ', nbpolygones(b), ' ', nbpolygones(c));\n  scale(a, <<20, 20, 20>>);\n  perscam(<<0, 0, -100>>, <<0, 0, 0>>, <<0, 1, 0>>, 40);\n  point(1, <<1, 1, 1>>, <<0, 0, 1>>);\n  draw a, b, c;\n  image;\nend.\n",
    );
    let r = d
        .soltex(&["render", "m.stx", "-o", "m.png", "--size", "48x32"])
        .ok();
    assert!(r.stderr.contains("4 2"), "polygon counts: {}", r.stderr);
    d.write(
        "missing.stx",
        "var a: fig;\nbegin\n  a := load('models/none.obj');\nend.\n",
    );
    let r = d.soltex(&["check", "missing.stx"]).run();
    assert_ne!(r.code, 0);
    assert!(
        r.stderr.contains("none.obj") && r.stderr.contains("missing.stx:3:"),
        "{}",
        r.stderr
    );
}

#[test]
fn batch_survives_a_broken_scene() {
    let d = Dir::new("batch");
    d.write("in/a.stx", &format!("{{ First: a sphere }}\n{SPHERE}"));
    d.write("in/b.stx", "{ Broken }\nbegin\n  x := ;\nend.\n");
    d.write(
        "in/c.stx",
        &format!(
            "{{ Third: another sphere }}\n{}",
            SPHERE.replace("150", "30")
        ),
    );
    let r = d
        .soltex(&["batch", "in", "-o", "out", "--size", "48x32"])
        .run();
    assert_ne!(
        r.code, 0,
        "a failing scene must fail the batch: {}",
        r.stderr
    );
    assert!(
        r.stderr.contains("b.stx"),
        "failure not listed: {}",
        r.stderr
    );
    assert!(
        d.join("out/a.png").is_file() && d.join("out/c.png").is_file(),
        "{}",
        r.stderr
    );
    let sheet = image::open(d.join("out/contact-sheet.png"))
        .expect("contact sheet")
        .to_rgba8();
    assert!(
        sheet.width() > 256,
        "sheet should hold two tiles side by side: {}",
        sheet.width()
    );
}

/// Scenes rendering at once print what they print (`writeln`) with their `ok` line, in scene
/// order: `a` is slow (a long loop before its image), so `b` and `c` finish first.
#[test]
fn batch_prints_each_scenes_lines_in_scene_order_with_scenes_at_once() {
    let d = Dir::new("batch-order");
    let scene = |name: &str, loops: u32| {
        SPHERE.replace(
            "begin\n",
            &format!(
                "    i: integer; x: real;\nbegin\n  for i := 1 to {loops} do x := x + sin(i);\n  \
                 writeln('scene {name} says');\n"
            ),
        )
    };
    d.write("in/a.stx", &scene("a", 500_000));
    d.write("in/b.stx", &scene("b", 1));
    d.write("in/c.stx", &scene("c", 1));
    for jobs in ["3", "1"] {
        let r = d
            .soltex(&[
                "batch", "in", "-o", "out", "--size", "32x24", "--jobs", jobs, "-q",
            ])
            .ok();
        let at = |needle: &str| {
            r.stderr
                .find(needle)
                .unwrap_or_else(|| panic!("no `{needle}` in: {}", r.stderr))
        };
        let order = [
            at("scene a says"),
            at("a.stx ("),
            at("scene b says"),
            at("b.stx ("),
            at("scene c says"),
            at("c.stx ("),
        ];
        assert!(
            order.windows(2).all(|w| w[0] < w[1]),
            "--jobs {jobs}: {}",
            r.stderr
        );
    }
}

/// The scene printed in README.md runs and renders as written.
#[test]
fn readme_scene_renders() {
    let readme = std::fs::read_to_string(repo("README.md")).unwrap();
    let start = readme.find("{ A grooved vase. }").expect("README scene");
    let end = start + readme[start..].find("end.").expect("end.") + 4;
    let d = Dir::new("readme");
    d.write("vase.stx", &readme[start..end]);
    d.soltex(&[
        "render", "vase.stx", "-o", "vase.png", "--size", "64x48", "--set", "fact=2",
    ])
    .ok();
    assert!(d.join("vase.png").is_file());
}

/// `-v` prints the time of each stage; without it (and piped) nothing but the scene's output.
#[test]
fn verbose_prints_stage_times() {
    let d = Dir::new("verbose");
    d.write("s.stx", SPHERE);
    let r = d
        .soltex(&["render", "s.stx", "-o", "s.png", "--size", "32x24", "-v"])
        .ok();
    for stage in [
        "parse+check",
        "script",
        "compile",
        "rasterise",
        "texture",
        "lighting",
        "fog",
        "resolve",
        "write",
    ] {
        assert!(
            r.stderr.contains(stage),
            "-v does not time `{stage}`:\n{}",
            r.stderr
        );
    }
    let r = d
        .soltex(&["render", "s.stx", "-o", "s.png", "--size", "32x24"])
        .ok();
    assert!(
        r.stderr.trim().is_empty(),
        "a quiet render printed:\n{}",
        r.stderr
    );
}
