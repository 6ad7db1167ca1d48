//! Command-line tests of issue #16's first-hour items, through the real binary: colour by
//! flag, `NO_COLOR` and terminal; output checks before the scene runs and their exit codes;
//! `check`/`params`/`batch` consistency; JSON outputs parsed; `-o -` and a scene on stdin;
//! completions and the man page generated. Terminal cases run under `script(1)` (a pty).

mod util;

use std::io::Write;
use std::process::{Command, Stdio};
use util::{Dir, Run, TestCommand};

/// A small scene with a param, a line of script output (to tell whether it ran) and one image.
const SCENE: &str = "
param radius: real := 40 'sphere radius';
var f: fig;
begin
  writeln('the script ran');
  f := sphere(radius, 24, 16);
  putnamefig(f, 'ball');
  putcolor(f, 150, 0.5, 0.8);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  bckcolor(0, 0.75, 1);
  draw f;
  image;
end.
";

const BROKEN: &str = "begin\n  x := ;\nend.\n";

/// Variables to set (`Some`) or remove (`None`) for one run.
type Env<'a> = &'a [(&'a str, Option<&'a str>)];

fn with_env(mut c: TestCommand, vars: Env) -> TestCommand {
    for (k, v) in vars {
        match v {
            Some(v) => c.cmd.env(k, v),
            None => c.cmd.env_remove(k),
        };
    }
    c
}

fn ansi(text: &str) -> bool {
    text.contains("\x1b[")
}

#[test]
fn colour_follows_the_flag_no_color_and_clicolor_force() {
    let d = Dir::new("colour");
    d.write("bad.stx", BROKEN);
    // (extra args, environment, colour expected) for a scene error and a clap usage error.
    let cases: &[(&[&str], Env, bool)] = &[
        // Piped, auto: plain.
        (&[], &[("NO_COLOR", None)], false),
        (&["--color", "auto"], &[("NO_COLOR", None)], false),
        (&["--color", "always"], &[("NO_COLOR", None)], true),
        // The flag beats the environment.
        (&["--color=always"], &[("NO_COLOR", Some("1"))], true),
        (
            &["--color", "never"],
            &[("CLICOLOR_FORCE", Some("1"))],
            false,
        ),
        // auto: CLICOLOR_FORCE forces it, NO_COLOR wins over that.
        (
            &[],
            &[("NO_COLOR", None), ("CLICOLOR_FORCE", Some("1"))],
            true,
        ),
        (
            &[],
            &[("NO_COLOR", Some("1")), ("CLICOLOR_FORCE", Some("1"))],
            false,
        ),
    ];
    for (extra, env, want) in cases {
        let mut args = vec!["check", "bad.stx"];
        args.extend_from_slice(extra);
        let r = with_env(d.soltex(&args), env).fails_with(2);
        assert_eq!(ansi(&r.stderr), *want, "{args:?} {env:?}:\n{}", r.stderr);
        assert!(r.stderr.contains("bad.stx:2:8"), "{}", r.stderr);
        // Clap's own usage error (an unknown command) follows the same choice.
        let mut args = vec!["rendr"];
        args.extend_from_slice(extra);
        let r = with_env(d.soltex(&args), env).fails_with(2);
        assert_eq!(ansi(&r.stderr), *want, "{args:?} {env:?}:\n{}", r.stderr);
        assert!(r.stderr.contains("rendr"), "{}", r.stderr);
    }
    // Warnings keep their colours; a scene's own output stays escaped whatever the choice.
    d.write(
        "warn.stx",
        "var c: color;\nprocedure p(var k: color);\nvar h: real;\nbegin\n  h := 1;\n  \
         with k do r := h;\nend;\nbegin\n  writeln('\u{1b}[2J');\n  p(c);\n  image\nend.\n",
    );
    let r = with_env(
        d.soltex(&["check", "warn.stx", "--color", "always"]),
        &[("NO_COLOR", None)],
    )
    .ok();
    let (warning, rest) = r.stderr.split_once('\n').unwrap();
    assert!(warning.starts_with("warn.stx:6:"), "{}", r.stderr);
    assert!(
        warning.contains("\x1b[") && !warning.contains("\\u{1b}"),
        "{warning:?}"
    );
    assert!(
        rest.contains("\\u{1b}[2J") && !rest.contains("\x1b[2J"),
        "{rest:?}"
    );
    // An unlocated error's `error:` is coloured too.
    let r = with_env(
        d.soltex(&["check", "nope.stx", "--color", "always"]),
        &[("NO_COLOR", None)],
    )
    .fails_with(1);
    assert!(r.stderr.starts_with("\x1b["), "{:?}", r.stderr);
}

/// Runs `soltex ARGS` in `d` with a pseudo-terminal as its standard streams (`script -qec`),
/// returning what the terminal showed; `None` where `script(1)` is not installed.
fn on_terminal(d: &Dir, args: &[&str], env: &[(&str, &str)]) -> Option<String> {
    let bin = env!("CARGO_BIN_EXE_soltex");
    let line = std::iter::once(bin)
        .chain(args.iter().copied())
        .map(|a| format!("'{a}'"))
        .collect::<Vec<_>>()
        .join(" ");
    let mut cmd = Command::new("script");
    cmd.current_dir(&d.path)
        .args(["-qec", &line, "/dev/null"])
        .env_remove("NO_COLOR")
        .env_remove("CLICOLOR_FORCE")
        .env("TERM", "xterm")
        .stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    match cmd.output() {
        Ok(out) => Some(String::from_utf8_lossy(&out.stdout).into_owned()),
        Err(_) => {
            eprintln!("skipped: script(1) is not installed");
            None
        }
    }
}

#[test]
fn on_a_terminal_colour_is_on_unless_no_color_and_a_render_says_what_it_wrote() {
    let d = Dir::new("tty");
    d.write("bad.stx", BROKEN);
    d.write("s.stx", SCENE);
    let Some(shown) = on_terminal(&d, &["check", "bad.stx"], &[]) else {
        return;
    };
    assert!(ansi(&shown) && shown.contains("bad.stx:2:8"), "{shown:?}");
    let shown = on_terminal(&d, &["check", "bad.stx"], &[("NO_COLOR", "1")]).unwrap();
    assert!(!ansi(&shown) && shown.contains("bad.stx:2:8"), "{shown:?}");
    // One summary line on a terminal (files written, time)…
    let shown = on_terminal(
        &d,
        &["render", "s.stx", "-o", "t.png", "--size", "32x24", "-q"],
        &[],
    )
    .unwrap();
    assert!(!shown.contains("wrote"), "-q: {shown:?}");
    let shown = on_terminal(
        &d,
        &["render", "s.stx", "-o", "t.png", "--size", "32x24"],
        &[],
    )
    .unwrap();
    let line = shown
        .lines()
        .find(|l| l.contains("wrote 1 file, t.png in "))
        .unwrap_or_else(|| panic!("no summary line in {shown:?}"));
    assert!(line.trim_end().ends_with(" s"), "{line:?}");
    // A frame done in well under half a second draws no progress bar at all.
    assert!(
        !shown.contains("bands"),
        "a bar for a 32×24 frame: {shown:?}"
    );
    // … and nothing but the scene's own line when piped.
    let r = d
        .soltex(&["render", "s.stx", "-o", "p.png", "--size", "32x24"])
        .ok();
    assert_eq!(r.stderr, "the script ran\n");
}

/// `args` is a usage error (exit 2, the clap hint) saying `says`, refused before the scene ran.
fn refused_before_running(d: &Dir, args: &[&str], says: &str) {
    let r = d.soltex(args).fails_with(2);
    assert!(r.stderr.contains(says), "{args:?}:\n{}", r.stderr);
    assert!(
        !r.stderr.contains("the script ran"),
        "{args:?}: the scene ran:\n{}",
        r.stderr
    );
    assert!(
        r.stderr.contains("For more information, try '--help'."),
        "{}",
        r.stderr
    );
}

#[test]
fn outputs_are_checked_before_the_scene_runs() {
    let d = Dir::new("preflight");
    d.write("s.stx", SCENE);
    std::fs::create_dir(d.join("sub")).unwrap();
    let usage = |args: &[&str], says: &str| {
        let mut all = vec!["render", "s.stx", "--size", "32x24"];
        all.extend_from_slice(args);
        refused_before_running(&d, &all, says);
    };
    usage(&["-o", "nowhere/x.png"], "`nowhere` (-o): no such folder");
    d.write("file", "");
    usage(&["-o", "file/x.png"], "it is not a folder");
    usage(
        &["-o", "sub/x.png", "--aov", "depth"],
        "--aov needs an EXR output",
    );
    usage(
        &["-o", "x.exr", "--depth", "16"],
        "--depth only applies to PNG",
    );
    usage(
        &[
            "-o",
            "x.exr",
            "--display",
            "raw",
            "--png-compression",
            "best",
        ],
        "--display, --png-compression only apply to PNG",
    );
    usage(&["-o", "x.png", "--half"], "--half only applies to EXR");
    usage(
        &["-o", "x.png", "--half", "--exr-compression", "piz"],
        "--half, --exr-compression only apply to EXR",
    );
    usage(
        &["-o", "x.png", "--format", "exr"],
        "--format exr disagrees",
    );
    usage(&["-o", "-"], "add --format png or --format exr");
    usage(
        &["-o", "-", "--format", "png", "--tiles", "2"],
        "--tiles need output files",
    );
    // Defaults are not "given": an EXR with the default depth is fine, AOVs too.
    d.soltex(&[
        "render",
        "s.stx",
        "--size",
        "32x24",
        "-o",
        "sub/a.exr",
        "--aov",
        "depth",
    ])
    .ok();
    assert_eq!(d.files().iter().filter(|f| f.ends_with(".png")).count(), 0);
}

/// Runs soltex with `args` in `d` as a user to whom root's 0o555 folders are read-only: as
/// itself, or as `nobody` when it is root (root may write anywhere). `None` (and a note) when
/// root cannot drop its rights (no setpriv(1)).
fn run_unprivileged(d: &Dir, args: &[&str]) -> Option<Run> {
    let root = std::fs::metadata("/proc/self").map(|m| {
        use std::os::unix::fs::MetadataExt;
        m.uid() == 0
    });
    if !root.unwrap_or(false) {
        return Some(d.soltex(args).run());
    }
    let mut c = d.soltex(&[]);
    c.cmd = Command::new("setpriv");
    c.cmd
        .current_dir(&d.path)
        .env("NO_COLOR", "1")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .arg(env!("CARGO_BIN_EXE_soltex"))
        .args(args);
    match c.cmd.output() {
        Ok(out) => Some(Run {
            code: out.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }),
        Err(_) => {
            eprintln!("skipped: running as root without setpriv(1)");
            None
        }
    }
}

#[test]
fn an_unwritable_output_folder_is_a_usage_error() {
    use std::os::unix::fs::PermissionsExt;
    let d = Dir::new("unwritable");
    d.write("s.stx", SCENE);
    let ro = d.join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    // render and stitch write there: both refused alike, before the scene runs. frames only
    // reads: a read-only folder is fine.
    let render: &[&str] = &["render", "s.stx", "-o", "ro/x.png", "--size", "32x24"];
    let stitch: &[&str] = &[
        "stitch", "s.stx", "-o", "ro/x.png", "--size", "32x24", "--tiles", "2",
    ];
    for args in [render, stitch] {
        let Some(r) = run_unprivileged(&d, args) else {
            return;
        };
        assert_eq!(r.code, 2, "{args:?}: {}", r.stderr);
        assert!(
            r.stderr
                .contains("cannot write into `ro` (-o): Permission denied"),
            "{args:?}: {}",
            r.stderr
        );
        assert!(!r.stderr.contains("the script ran"), "{}", r.stderr);
    }
    let frames = [
        "frames",
        "s.stx",
        "--missing",
        "-o",
        "ro/x.png",
        "--size",
        "32x24",
    ];
    let Some(r) = run_unprivileged(&d, &frames) else {
        return;
    };
    assert_eq!((r.code, r.stdout.as_str()), (0, "1\n"), "{}", r.stderr);
}

#[test]
fn pick_outside_the_image_and_batched_scene_errors_exit_2() {
    let d = Dir::new("codes");
    d.write("s.stx", SCENE);
    let r = d
        .soltex(&["pick", "s.stx", "32", "5", "--size", "32x24"])
        .fails_with(2);
    assert!(r.stderr.contains("outside the 32×24 image"), "{}", r.stderr);
    d.write("in/a.stx", SCENE);
    d.write("in/b.stx", BROKEN);
    let r = d
        .soltex(&["batch", "in", "-o", "out", "--size", "32x24"])
        .fails_with(2);
    assert!(r.stderr.contains("b.stx:2:8"), "{}", r.stderr);
    assert!(d.join("out/a.png").is_file());
}

#[test]
fn check_refuses_a_scene_that_never_calls_image() {
    let d = Dir::new("noimage");
    d.write("n.stx", "begin\n  writeln(1);\nend.\n");
    for cmd in ["check", "render"] {
        let r = d
            .soltex(&[cmd, "n.stx", "-o", "n.png"][..if cmd == "check" { 2 } else { 4 }])
            .fails_with(2);
        assert!(
            r.stderr
                .contains("n.stx:3:4: error: the scene never calls `image`"),
            "{cmd}: {}",
            r.stderr
        );
    }
}

#[test]
fn params_applies_set_rejects_unknown_names_and_suggests_the_nearest() {
    let d = Dir::new("params");
    d.write("s.stx", SCENE);
    let r = d.soltex(&["params", "s.stx", "--set", "RADIUS=12.5"]).ok();
    assert_eq!(r.stdout, "radius : real := 12.5    sphere radius\n");
    let r = d
        .soltex(&["params", "s.stx", "--set", "raduis=3"])
        .fails_with(2);
    assert!(
        r.stderr
            .contains("no param `raduis`; did you mean `radius`?"),
        "{}",
        r.stderr
    );
    // Far from every name: no guess.
    let r = d
        .soltex(&["render", "s.stx", "-o", "x.png", "--set", "zzz=3"])
        .fails_with(2);
    assert!(!r.stderr.contains("did you mean"), "{}", r.stderr);
    let r = d
        .soltex(&["params", "s.stx", "--set", "radius=big"])
        .fails_with(2);
    assert!(r.stderr.contains("big"), "{}", r.stderr);
}

#[test]
fn params_and_pick_print_json() {
    let d = Dir::new("json");
    d.write("s.stx", SCENE);
    let r = d
        .soltex(&["params", "s.stx", "--json", "--set", "radius=30"])
        .ok();
    let v: serde_json::Value = serde_json::from_str(&r.stdout).expect(&r.stdout);
    assert_eq!(
        v,
        serde_json::json!([{
            "name": "radius", "type": "real", "default": "40", "value": "30",
            "prompt": "sphere radius"
        }])
    );
    let r = d
        .soltex(&["pick", "s.stx", "16", "12", "--size", "32x24", "--json"])
        .ok();
    let v: serde_json::Value = serde_json::from_str(&r.stdout).expect(&r.stdout);
    assert_eq!((v["x"].as_u64(), v["y"].as_u64()), (Some(16), Some(12)));
    assert_eq!(v["hit"]["figure"], 1);
    assert_eq!(v["hit"]["name"], "ball");
    let p: Vec<f64> = v["hit"]["point"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    // On the sphere of radius 40, facing the eye.
    let r2 = p.iter().map(|c| c * c).sum::<f64>().sqrt();
    assert!((r2 - 40.0).abs() < 0.5 && p[2] < -30.0, "{p:?}");
    // The text form names the same hit.
    let t = d
        .soltex(&["pick", "s.stx", "16", "12", "--size", "32x24"])
        .ok();
    assert!(t.stdout.contains("figure 1 'ball'"), "{}", t.stdout);
    let r = d
        .soltex(&["pick", "s.stx", "0", "0", "--size", "32x24", "--json"])
        .ok();
    let v: serde_json::Value = serde_json::from_str(&r.stdout).expect(&r.stdout);
    assert!(v["hit"].is_null(), "{v}");
}

#[test]
fn render_streams_one_image_to_stdout() {
    let d = Dir::new("stdout");
    d.write("s.stx", SCENE);
    let bin = env!("CARGO_BIN_EXE_soltex");
    let run = |args: &[&str]| {
        Command::new(bin)
            .current_dir(&d.path)
            .env("NO_COLOR", "1")
            .args(args)
            .output()
            .unwrap()
    };
    let base = ["render", "s.stx", "--size", "32x24", "-o"];
    let png = run(&[&base[..], &["-", "--format", "png"]].concat());
    assert!(
        png.status.success(),
        "{}",
        String::from_utf8_lossy(&png.stderr)
    );
    // The same bytes as the file render (metadata included), and no file left behind.
    d.soltex(&[&base[..], &["f.png"]].concat()).ok();
    assert_eq!(png.stdout, std::fs::read(d.join("f.png")).unwrap());
    let img = image::load_from_memory(&png.stdout).unwrap();
    assert_eq!((img.width(), img.height()), (32, 24));
    let exr = run(&[&base[..], &["-", "--format", "exr"]].concat());
    assert!(exr.status.success());
    assert_eq!(&exr.stdout[..4], &[0x76, 0x2f, 0x31, 0x01], "EXR magic");
    assert_eq!(d.files(), ["f.png", "s.stx"]);
    // Two images: refused before the second renders, nothing on stdout.
    d.write("two.stx", &SCENE.replace("image;", "image;\n  image;"));
    let two = run(&[
        "render", "two.stx", "--size", "32x24", "-o", "-", "--format", "png",
    ]);
    assert_eq!(two.status.code(), Some(2));
    assert!(two.stdout.is_empty());
    assert!(String::from_utf8_lossy(&two.stderr).contains("--frames"));
    let one = run(&[
        "render", "two.stx", "--size", "32x24", "-o", "-", "--format", "png", "--frames", "2",
    ]);
    assert!(
        one.status.success(),
        "{}",
        String::from_utf8_lossy(&one.stderr)
    );
    // A reader that closes the pipe at once: a quiet exit 0.
    let mut child = Command::new(bin)
        .current_dir(&d.path)
        .args([
            "render", "s.stx", "--size", "256x192", "-o", "-", "--format", "exr",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err, "the script ran\n");
}

#[test]
fn a_scene_is_read_from_stdin() {
    let d = Dir::new("stdin");
    d.write(
        "lib/m.stx",
        "module m;\nfunction twice(x: real): real;\nbegin\n  twice := 2 * x\nend;\nend.\n",
    );
    let scene = SCENE.replace("sphere(radius,", "sphere(twice(radius) / 2,");
    let scene = format!("uses 'lib/m.stx';\n{scene}");
    let feed = |args: &[&str], text: &str| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_soltex"))
            .current_dir(&d.path)
            .env("NO_COLOR", "1")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(text.as_bytes())
            .unwrap();
        child.wait_with_output().unwrap()
    };
    let out = feed(&["check", "-"], &scene);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("<stdin>: ok (1 image)"), "{err}");
    let out = feed(&["render", "-", "-o", "in.png", "--size", "32x24"], &scene);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(d.join("in.png").is_file());
    let out = feed(&["params", "-", "--json"], &scene);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v[0]["name"], "radius");
    let out = feed(&["check", "-"], BROKEN);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("<stdin>:2:8: error:"));
}

#[test]
fn batch_takes_set_threads_verbose_and_exr_with_aovs() {
    let d = Dir::new("batchflags");
    d.write("in/a.stx", SCENE);
    d.write(
        "in/b.stx",
        &SCENE.replace(
            "param radius: real := 40 'sphere radius';",
            "const radius = 40;",
        ),
    );
    let r = d
        .soltex(&[
            "batch",
            "in",
            "-o",
            "out",
            "--size",
            "32x24",
            "--set",
            "radius=20",
            "--threads",
            "2",
            "-v",
            "--format",
            "exr",
            "--aov",
            "depth,normal",
        ])
        .ok();
    assert!(r.stderr.contains("frame 1: render"), "-v: {}", r.stderr);
    for f in ["a.exr", "b.exr", "contact-sheet.png"] {
        assert!(
            d.join("out").join(f).is_file(),
            "{f}: {:?}",
            util::names(&d.join("out"))
        );
    }
    let exr = std::fs::read(d.join("out/a.exr")).unwrap();
    let has = |s: &str| exr.windows(s.len()).any(|w| w == s.as_bytes());
    assert!(has("depth") && has("normal.X"), "AOV channels missing");
    // --set took effect in a.stx only: the smaller sphere covers fewer pixels.
    d.soltex(&[
        "batch",
        "in",
        "-o",
        "big",
        "--size",
        "32x24",
        "--format",
        "exr",
        "--aov",
        "depth,normal",
    ])
    .ok();
    assert_ne!(exr, std::fs::read(d.join("big/a.exr")).unwrap());
    // b.stx has no such param: the same file (fingerprint included) with or without it.
    assert_eq!(
        std::fs::read(d.join("out/b.exr")).unwrap(),
        std::fs::read(d.join("big/b.exr")).unwrap()
    );
    // A name no scene declares: refused before anything renders, with the nearest name.
    let r = d
        .soltex(&["batch", "in", "-o", "none", "--set", "radious=1"])
        .fails_with(2);
    assert!(r.stderr.contains("did you mean `radius`?"), "{}", r.stderr);
    assert!(!d.join("none").exists());
    let r = d
        .soltex(&["batch", "in", "-o", "none", "--aov", "depth"])
        .fails_with(2);
    assert!(r.stderr.contains("--format exr"), "{}", r.stderr);
}

#[test]
fn completions_and_the_man_page_are_generated_from_the_flags() {
    let d = Dir::new("completions");
    for shell in ["bash", "zsh", "fish"] {
        let r = d.soltex(&["completions", shell]).ok();
        for word in ["render", "batch", "color", "frames", "completions"] {
            assert!(r.stdout.contains(word), "{shell} lacks {word}");
        }
    }
    // The bash script is valid bash.
    let bash = d.soltex(&["completions", "bash"]).ok().stdout;
    let path = d.write("soltex.bash", &bash);
    if let Ok(out) = Command::new("bash").arg("-n").arg(&path).output() {
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let man = d.soltex(&["man"]).ok().stdout;
    assert!(
        man.starts_with(".ie") || man.contains(".TH soltex"),
        "{}",
        &man[..200]
    );
    for word in ["render", "batch", "completions"] {
        assert!(man.contains(word), "man lacks {word}");
    }
    let page = d.soltex(&["man", "render"]).ok().stdout;
    assert!(
        page.contains("soltex\\-render"),
        "{}",
        &page[..300.min(page.len())]
    );
    assert!(page.contains("\\-\\-aov"), "render's page lacks --aov");
    d.soltex(&["man", "rendr"]).fails_with(2);
    // Formatted by groff where it is installed: no warnings.
    if let Ok(mut child) = Command::new("groff")
        .args(["-man", "-Tutf8", "-ww", "-z"])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
    {
        child
            .stdin
            .take()
            .unwrap()
            .write_all(page.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn the_built_in_modules_are_found_after_the_binary_is_copied_elsewhere() {
    // Outside the repository: no `shaders-cpu/` above the copy, nor beside the scene.
    let base = std::env::temp_dir().join(format!("soltex-copied-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    if base.ancestors().any(|a| a.join("shaders-cpu").exists()) {
        eprintln!(
            "skipped: a shaders-cpu folder lies above {}",
            base.display()
        );
        return;
    }
    std::fs::create_dir_all(base.join("bin")).unwrap();
    std::fs::create_dir_all(base.join("work")).unwrap();
    let bin = base.join("bin/soltex");
    std::fs::copy(env!("CARGO_BIN_EXE_soltex"), &bin).unwrap();
    let scene = util::repo("scenes/report/die_mcube.stx");
    std::fs::copy(&scene, base.join("work/die_mcube.stx")).unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(&bin)
            .current_dir(base.join("work"))
            .env("NO_COLOR", "1")
            .env_remove("SOLTEX_SHADERS")
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = run(&["check", "die_mcube.stx"]);
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = run(&["render", "die_mcube.stx", "-o", "d.png", "--size", "48x36"]);
    assert_eq!(code, Some(0), "{err}");
    // The same pixels as the build in the repository, which reads shaders-cpu/ from disk.
    let d = Dir::new("copied");
    d.soltex(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        "d.png",
        "--size",
        "48x36",
    ])
    .ok();
    let a = image::open(base.join("work/d.png")).unwrap().to_rgba8();
    let b = image::open(d.join("d.png")).unwrap().to_rgba8();
    assert_eq!(a, b);
    // A file on disk takes precedence over the built-in copy; a module neither is, is not
    // found.
    std::fs::write(base.join("work/die.stx"), "module die;\nbogus\n").unwrap();
    let (code, err) = run(&["check", "die_mcube.stx"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("die.stx:2:"), "{err}");
    std::fs::write(
        base.join("work/u.stx"),
        "uses 'nope.stx';\nbegin image end.\n",
    )
    .unwrap();
    let (code, err) = run(&["check", "u.stx"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("module 'nope.stx' not found"), "{err}");
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn stitch_and_frames_check_outputs_before_the_scene_runs() {
    let d = Dir::new("preflight-farm");
    d.write("s.stx", SCENE);
    d.write("file", "");
    let usage = |args: &[&str], says: &str| refused_before_running(&d, args, says);
    let stitch = |more: &[&str], says: &str| {
        let mut all = vec!["stitch", "s.stx", "--size", "32x24"];
        all.extend_from_slice(more);
        usage(&all, says);
    };
    stitch(
        &["-o", "nowhere/x.png", "--tiles", "2"],
        "`nowhere` (-o): no such folder",
    );
    stitch(&["-o", "file/x.png", "--tiles", "2"], "it is not a folder");
    stitch(
        &["-o", "x.png", "--aov", "depth"],
        "--aov needs an EXR output",
    );
    stitch(
        &["-o", "x.exr", "--depth", "16", "--tiles", "2"],
        "--depth only applies to PNG",
    );
    stitch(&["-o", "x.png", "--half"], "--half only applies to EXR");
    stitch(
        &["-o", "x.png", "--format", "exr"],
        "--format exr disagrees",
    );
    stitch(
        &["-o", "-", "--tiles", "2"],
        "add --format png or --format exr",
    );
    stitch(
        &["-o", "-", "--format", "png", "--tiles", "2"],
        "add --from OUT",
    );
    stitch(
        &["-o", "-", "--format", "png", "--from", "t.png"],
        "needs --tiles",
    );
    stitch(
        &[
            "-o",
            "-",
            "--format",
            "png",
            "--from",
            "t.png",
            "--tiles",
            "2",
            "--remove-tiles",
        ],
        "--remove-tiles need output files",
    );
    stitch(
        &[
            "-o", "-", "--format", "exr", "--from", "t.png", "--tiles", "2",
        ],
        "the tiles of `t.png` are PNG and the output is EXR",
    );
    stitch(
        &["-o", "x.png", "--from", "gone/t.png", "--tiles", "2"],
        "`gone` (--from): no such folder",
    );
    stitch(
        &["-o", "x.png", "--from", "t.png"],
        "--from `t.png` names tiles to assemble, and without --tiles there are none",
    );
    let frames = |more: &[&str], says: &str| {
        let mut all = vec!["frames", "s.stx", "--size", "32x24", "--missing"];
        all.extend_from_slice(more);
        usage(&all, says);
    };
    frames(&["-o", "nowhere/x.png"], "`nowhere` (-o): no such folder");
    frames(&["-o", "file/x.png"], "it is not a folder");
    frames(
        &["-o", "x.exr", "--display", "raw"],
        "--display only applies to PNG",
    );
    frames(
        &["-o", "x.png", "--aov", "normal"],
        "--aov needs an EXR output",
    );
    // Defaults are not "given": an EXR job with AOVs is a job like any other.
    let r = d
        .soltex(&[
            "frames",
            "s.stx",
            "--size",
            "32x24",
            "--missing",
            "-o",
            "x.exr",
            "--aov",
            "depth",
        ])
        .ok();
    assert_eq!(r.stdout, "1\n");
    assert_eq!(d.files(), ["file", "s.stx"]);
}

#[test]
fn stitch_streams_one_frame_to_stdout() {
    let d = Dir::new("stitch-stdout");
    d.write("s.stx", SCENE);
    d.write("two.stx", &SCENE.replace("image;", "image;\n  image;"));
    std::fs::create_dir(d.join("t")).unwrap();
    let bin = env!("CARGO_BIN_EXE_soltex");
    let run = |args: &[&str]| {
        Command::new(bin)
            .current_dir(&d.path)
            .env("NO_COLOR", "1")
            .args(args)
            .output()
            .unwrap()
    };
    let size = ["--size", "32x24"];
    for (out, format, extra) in [
        ("f.png", "png", &[][..]),
        ("g.exr", "exr", &["--half", "--aov", "depth"][..]),
    ] {
        // The whole frame rendered in one go, and as three tiles in t/.
        let whole = [&["render", "s.stx", "-q", "-o", out][..], &size, extra].concat();
        d.soltex(&whole).ok();
        let tiled_out = format!("t/{out}");
        let tiled = [
            &["render", "s.stx", "-q", "-o", &tiled_out, "--tiles", "3"][..],
            &size,
            extra,
        ]
        .concat();
        d.soltex(&tiled).ok();
        let stitch = [
            &[
                "stitch", "s.stx", "-o", "-", "--format", format, "--from", &tiled_out, "--tiles",
                "3",
            ][..],
            &size,
            extra,
        ]
        .concat();
        let got = run(&stitch);
        assert!(
            got.status.success(),
            "{format}: {}",
            String::from_utf8_lossy(&got.stderr)
        );
        // The bytes of the whole render, metadata included; the tiles stay, nothing else.
        assert_eq!(
            got.stdout,
            std::fs::read(d.join(out)).unwrap(),
            "{format}: stitched to stdout differs from the whole render"
        );
        assert_eq!(
            util::names(&d.join("t")).len(),
            3 * (1 + usize::from(format == "exr"))
        );
    }
    let img = image::load_from_memory(&std::fs::read(d.join("f.png")).unwrap()).unwrap();
    assert_eq!((img.width(), img.height()), (32, 24));
    assert!(!d.join("-").exists());
    // Two frames: stdout holds one, chosen with --frames.
    d.soltex(&[
        "render",
        "two.stx",
        "-o",
        "t/two.png",
        "--tiles",
        "2",
        "--size",
        "32x24",
        "-q",
    ])
    .ok();
    let two = [
        "stitch",
        "two.stx",
        "-o",
        "-",
        "--format",
        "png",
        "--from",
        "t/two.png",
    ];
    let r = run(&[&two[..], &["--tiles", "2", "--size", "32x24"]].concat());
    assert_eq!(r.status.code(), Some(2));
    assert!(r.stdout.is_empty());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("choose one with --frames K"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let r = run(&[
        &two[..],
        &["--tiles", "2", "--size", "32x24", "--frames", "2"],
    ]
    .concat());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let png = image::load_from_memory(&r.stdout).unwrap();
    assert_eq!((png.width(), png.height()), (32, 24));
    // A missing tile: exit 1, nothing on stdout.
    std::fs::remove_file(d.join("t/two-0002.tile-1-of-2.png")).unwrap();
    let r = run(&[
        &two[..],
        &["--tiles", "2", "--size", "32x24", "--frames", "2"],
    ]
    .concat());
    assert_eq!(r.status.code(), Some(1));
    assert!(r.stdout.is_empty());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("two-0002.tile-1-of-2.png: missing"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn batch_writes_half_float_exr() {
    use exr::prelude::*;
    let d = Dir::new("batchhalf");
    d.write("in/a.stx", SCENE);
    let batch = |out: &str, more: &[&str]| {
        let mut args = vec![
            "batch", "in", "-o", out, "--size", "32x24", "--format", "exr",
        ];
        args.extend_from_slice(more);
        d.soltex(&args).ok();
        read_all_flat_layers_from_file(d.join(out).join("a.exr")).expect("EXR reads back")
    };
    let half = batch("half", &["--half", "--aov", "depth"]);
    let full = batch("full", &["--aov", "depth"]);
    assert!(d.join("half/contact-sheet.png").is_file());
    let kinds = |img: &FlatImage| -> Vec<(String, bool)> {
        img.layer_data[0]
            .channel_data
            .list
            .iter()
            .map(|c| {
                (
                    c.name.to_string(),
                    matches!(c.sample_data, FlatSamples::F16(_)),
                )
            })
            .collect()
    };
    // Colour and alpha in 16-bit floats, the AOV layer in 32-bit; without --half all 32-bit.
    assert_eq!(
        kinds(&half),
        [
            ("A", true),
            ("B", true),
            ("G", true),
            ("R", true),
            ("depth.Z", false)
        ]
        .map(|(n, h)| (n.to_string(), h))
    );
    assert!(kinds(&full).iter().all(|(_, h)| !h), "{:?}", kinds(&full));
    // The same picture within half precision.
    let value = |img: &FlatImage, ch: usize, i: usize| {
        img.layer_data[0].channel_data.list[ch]
            .sample_data
            .value_by_flat_index(i)
            .to_f32()
    };
    for ch in 0..4 {
        for i in 0..32 * 24 {
            let (h, f) = (value(&half, ch, i), value(&full, ch, i));
            assert!(
                (h - f).abs() <= 1e-3 * f.abs().max(1.0),
                "channel {ch} pixel {i}: {h} vs {f}"
            );
        }
    }
    // --half with PNG outputs: a usage error before anything runs.
    let r = d
        .soltex(&["batch", "in", "-o", "png", "--half"])
        .fails_with(2);
    assert!(
        r.stderr.contains("--half needs EXR outputs") && r.stderr.contains("--format exr"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("the script ran"), "{}", r.stderr);
    assert!(!d.join("png").exists());
}
