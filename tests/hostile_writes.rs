//! Hostile environments for soltex's writes that the corpus cannot express: signals during a
//! render, SIGKILL at any moment, concurrent batches into one folder, a closed pipe or a full
//! device on standard output, a FIFO at the output, stale temporaries of a killed run, a link
//! planted at the contact sheet's old fixed temporary name. Every run is bounded (a deadline
//! here, `prlimit --as` on the process). Knows nothing about the crates' internals. Unix
//! only: it uses `prlimit`, `kill`, `mkfifo`, symlinks and `/dev/full`.

#![cfg(unix)]

mod util;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use util::{Dir, names};

/// A sphere: renders in a moment.
const SPHERE: &str = "{ A sphere }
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

/// A render that takes minutes: a bump function looping for every fragment.
const SLOW: &str = "{ A slow render }
function bump(x, y, z: real): real;
var i: integer; s: real;
begin
  s := 0;
  for i := 1 to 9000 do
    s := s + sin(x * i + y);
  bump := s / 9000;
end;

var f: fig;
begin
  f := sphere(120, 24, 16);
  init_text(f, -40, 40, -40, 40, -40, 40);
  settexture(true);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  draw f;
  image;
end.
";

/// Many quick large frames, so that a kill often lands while one is encoded or written.
const FRAMES: &str = "{ Frames }
var f: fig; k: integer;
begin
  f := sphere(60, 32, 24);
  putcolor(f, 150, 0.5, 0.8);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  bckcolor(0, 0.75, 1);
  draw f;
  for k := 1 to 40 do
    image;
end.
";

/// Address-space cap of every run (as the adversarial corpus).
const ADDRESS_SPACE: &str = "--as=4294967296";

/// `soltex ARGS` in `dir` under `prlimit` (which execs, so the child's pid is soltex's).
fn spawn(dir: &Dir, args: &[&str]) -> Child {
    Command::new("prlimit")
        .arg(ADDRESS_SPACE)
        .arg("--")
        .arg(env!("CARGO_BIN_EXE_soltex"))
        .args(args)
        .current_dir(&dir.path)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn soltex under prlimit")
}

/// Waits for `child` at most `limit`; kills it and fails the test past that.
fn wait_within(child: &mut Child, limit: Duration, what: &str) -> (ExitStatus, Duration) {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return (status, t0.elapsed());
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn stderr_of(child: &mut Child) -> String {
    let mut s = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut s);
    }
    s
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{name}"))
        .arg(child.id().to_string())
        .status()
        .expect("run kill");
    assert!(ok.success(), "kill -{name} failed");
}

/// Waits until `child` catches SIGHUP, SIGINT and SIGTERM (the `SigCgt` mask of
/// `/proc/PID/status`), at most 30 s; where there is no `/proc`, waits 1.5 s.
fn wait_for_handlers(child: &Child) {
    let status = format!("/proc/{}/status", child.id());
    if !Path::new("/proc/self/status").exists() {
        std::thread::sleep(Duration::from_millis(1500));
        return;
    }
    // Bit n − 1 for signal n: HUP 1, INT 2, TERM 15.
    let wanted: u64 = (1 << 0) | (1 << 1) | (1 << 14);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(30) {
        let caught = std::fs::read_to_string(&status)
            .ok()
            .and_then(|text| {
                let line = text.lines().find(|l| l.starts_with("SigCgt:"))?;
                u64::from_str_radix(line["SigCgt:".len()..].trim(), 16).ok()
            })
            .unwrap_or(0);
        if caught & wanted == wanted {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("soltex did not install its signal handlers within 30 s");
}

#[test]
fn sigint_and_sigterm_mid_render_exit_130_and_143_leaving_nothing() {
    for (sig, code) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let d = Dir::new(&format!("signal-{sig}"));
        d.write("slow.stx", SLOW);
        let mut child = spawn(
            &d,
            &[
                "render", "slow.stx", "-o", "out.png", "--size", "320x240", "-q",
            ],
        );
        // Once soltex catches the signals, let the render get going (it takes minutes).
        wait_for_handlers(&child);
        std::thread::sleep(Duration::from_millis(1000));
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the render ended before SIG{sig}: {}",
            stderr_of(&mut child)
        );
        signal(&child, sig);
        let (status, took) = wait_within(&mut child, Duration::from_secs(10), sig);
        let stderr = stderr_of(&mut child);
        assert_eq!(status.code(), Some(code), "SIG{sig}: {status:?}\n{stderr}");
        assert!(
            took < Duration::from_secs(5),
            "SIG{sig} took {took:?} to stop"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert_eq!(names(&d.path), vec!["slow.stx"], "SIG{sig} left files");
    }
}

/// PNG files in `dir` decode completely at the expected size; no other file appeared.
fn assert_only_complete_frames(dir: &Path, when: &str) {
    for name in names(dir) {
        if name == "frames.stx" {
            continue;
        }
        assert!(
            name.starts_with("out") && name.ends_with(".png") && !name.starts_with('.'),
            "{when}: unexpected file {name:?} in {:?}",
            names(dir)
        );
        let img = image::open(dir.join(&name))
            .unwrap_or_else(|e| panic!("{when}: {name} is not a complete PNG: {e}"));
        assert_eq!((img.width(), img.height()), (640, 480), "{when}: {name}");
    }
}

#[test]
fn sigkill_at_any_moment_leaves_no_partial_file() {
    // Kills spread over a run that renders and writes frame after frame.
    for (i, delay_ms) in [150u64, 400, 700, 1000, 1300, 1700, 2200, 2900]
        .into_iter()
        .enumerate()
    {
        let d = Dir::new(&format!("sigkill-{i}"));
        d.write("frames.stx", FRAMES);
        let mut child = spawn(
            &d,
            &[
                "render",
                "frames.stx",
                "-o",
                "out.png",
                "--size",
                "640x480",
                "--png-compression",
                "best",
                "-q",
            ],
        );
        std::thread::sleep(Duration::from_millis(delay_ms));
        let _ = child.kill();
        let (status, _) = wait_within(&mut child, Duration::from_secs(10), "SIGKILL");
        let when = format!("killed after {delay_ms} ms ({status:?})");
        assert_only_complete_frames(&d.path, &when);
        // The next run into the folder works and leaves only complete frames.
        let r = d
            .soltex(&["render", "frames.stx", "-o", "out.png", "--size", "64x48"])
            .cmd
            .output()
            .expect("run");
        assert_eq!(r.status.code(), Some(0), "{when}");
        for name in names(&d.path) {
            assert!(!name.starts_with('.'), "{when}: {name} left after a rerun");
        }
    }
}

#[test]
fn two_batches_into_one_folder_at_once_both_succeed() {
    let d = Dir::new("batches");
    for name in ["a", "b", "c", "d"] {
        d.write(&format!("in/{name}.stx"), SPHERE);
    }
    let args = ["batch", "in", "-o", "out", "--size", "96x72", "-q"];
    let mut one = spawn(&d, &args);
    let mut two = spawn(&d, &args);
    let (s1, _) = wait_within(&mut one, Duration::from_secs(120), "batch one");
    let (s2, _) = wait_within(&mut two, Duration::from_secs(120), "batch two");
    let (e1, e2) = (stderr_of(&mut one), stderr_of(&mut two));
    assert_eq!(s1.code(), Some(0), "{e1}");
    assert_eq!(s2.code(), Some(0), "{e2}");
    assert_eq!(
        names(&d.join("out")),
        vec!["a.png", "b.png", "c.png", "contact-sheet.png", "d.png"]
    );
    for name in names(&d.join("out")) {
        image::open(d.join("out").join(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn contact_sheet_ignores_a_link_at_its_old_fixed_temporary_name() {
    let d = Dir::new("sheet-link");
    d.write("in/a.stx", SPHERE);
    d.write("victim.txt", "precious");
    std::fs::create_dir_all(d.join("out")).unwrap();
    let planted = d.join("out/.contact-sheet.png.tmp");
    std::os::unix::fs::symlink(d.join("victim.txt"), &planted).unwrap();
    d.soltex(&["batch", "in", "-o", "out", "--size", "48x32", "-q"])
        .ok();
    assert_eq!(
        std::fs::read_to_string(d.join("victim.txt")).unwrap(),
        "precious"
    );
    assert!(
        std::fs::symlink_metadata(&planted)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let sheet = image::open(d.join("out/contact-sheet.png")).expect("sheet");
    assert!(sheet.width() > 256, "{}", sheet.width());
}

#[test]
fn closed_pipe_ends_quietly_and_a_full_device_is_an_io_error() {
    let d = Dir::new("pipes");
    // More params than a pipe buffer holds, so writes go on after the reader has gone.
    let mut scene = String::new();
    for i in 0..4000 {
        scene.push_str(&format!(
            "param p{i}: real := {i} 'a parameter with a long prompt to fill the pipe';\n"
        ));
    }
    scene.push_str("begin\nend.\n");
    d.write("s.stx", &scene);
    let mut child = Command::new(env!("CARGO_BIN_EXE_soltex"))
        .args(["params", "s.stx"])
        .current_dir(&d.path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut first = String::new();
    {
        let mut out = BufReader::new(child.stdout.take().expect("stdout"));
        out.read_line(&mut first).expect("read a line");
        // `head -1`: the reader goes away.
    }
    let (status, _) = wait_within(&mut child, Duration::from_secs(30), "params | head -1");
    let stderr = stderr_of(&mut child);
    assert!(first.starts_with("p0 : real := 0"), "{first}");
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(
        stderr.is_empty(),
        "a closed pipe should end quietly: {stderr}"
    );

    // `> /dev/full`: every command that prints on stdout fails with exit 1, never a panic.
    let full = Path::new("/dev/full");
    if !full.exists() {
        return;
    }
    d.write("sphere.stx", SPHERE);
    for args in [
        &["eval", "1"][..],
        &["params", "s.stx"],
        &["pick", "sphere.stx", "16", "12", "--size", "32x24"],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_soltex"))
            .args(args)
            .current_dir(&d.path)
            .stdout(std::fs::File::create(full).expect("open /dev/full"))
            .output()
            .expect("run");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains("error: cannot write to standard output")
                && stderr.contains("No space left on device"),
            "{args:?}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[test]
fn a_fifo_output_is_refused_at_once_not_opened() {
    let d = Dir::new("fifo");
    d.write("s.stx", SPHERE);
    let made = Command::new("mkfifo").arg(d.join("out.png")).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo");
    let mut child = spawn(&d, &["render", "s.stx", "-o", "out.png", "--size", "32x24"]);
    let (status, took) = wait_within(&mut child, Duration::from_secs(20), "render to a FIFO");
    let stderr = stderr_of(&mut child);
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("`out.png`: it is a named pipe (FIFO)"),
        "{stderr}"
    );
    assert!(took < Duration::from_secs(10), "took {took:?}");
    assert_eq!(names(&d.path), vec!["out.png", "s.stx"]);
    // A batch whose output is a FIFO refuses before rendering anything.
    d.write("in/a.stx", SPHERE);
    d.write("in/b.stx", SPHERE);
    std::fs::create_dir(d.join("out")).unwrap();
    let made = Command::new("mkfifo").arg(d.join("out/b.png")).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo");
    let mut child = spawn(&d, &["batch", "in", "-o", "out", "--size", "32x24"]);
    let (status, _) = wait_within(&mut child, Duration::from_secs(20), "batch to a FIFO");
    let stderr = stderr_of(&mut child);
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("out/b.png"), "{stderr}");
    assert_eq!(names(&d.join("out")), vec!["b.png"], "{stderr}");
}

/// The pid of a process that has exited.
fn dead_pid() -> u32 {
    let mut child = Command::new("true").spawn().expect("spawn true");
    let pid = child.id();
    child.wait().expect("wait");
    pid
}

#[test]
fn the_next_run_removes_stale_temporaries_of_a_killed_one() {
    let d = Dir::new("stale");
    d.write("s.stx", SPHERE);
    let dead = dead_pid();
    let stale = format!(".out.png.{dead}-0123456789abcdef.soltex-tmp");
    d.write(&stale, "half a PNG");
    // A live process's (pid 1 exists), and files that only look alike, stay.
    let live = ".out.png.1-0123456789abcdef.soltex-tmp";
    d.write(live, "being written");
    d.write(".out.png.tmp-12-0", "an old-style name: not ours to remove");
    d.soltex(&["render", "s.stx", "-o", "out.png", "--size", "32x24"])
        .ok();
    assert_eq!(
        names(&d.path),
        vec![
            ".out.png.1-0123456789abcdef.soltex-tmp",
            ".out.png.tmp-12-0",
            "out.png",
            "s.stx"
        ]
    );
}

/// A scene that fails in a batch fails with exactly the message `render` gives for it:
/// located `file:line:col`, its source line and caret, the same notes.
#[test]
fn a_batched_scene_fails_with_the_message_render_gives() {
    let d = Dir::new("batch-located");
    d.write("in/syntax.stx", "{ Broken }\nbegin\n  x := ;\nend.\n");
    d.write(
        "in/fault.stx",
        "function bump(x, y, z: real): real;
var i: integer;
begin
  while true do
    i := i + 1;
  bump := i;
end;

var f: fig;
begin
  f := sphere(40, 12, 8);
  init_text(f, -40, 40, -40, 40, -40, 40);
  settexture(true);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  draw f;
  image;
end.
",
    );
    d.write(
        "in/noimage.stx",
        "var f: fig;\nbegin\n  f := sphere(40, 12, 8);\nend.\n",
    );
    let batch = d
        .soltex(&["batch", "in", "-o", "out", "--size", "32x24", "-q"])
        .fails_with(3);
    for name in ["fault", "noimage", "syntax"] {
        let scene = format!("in/{name}.stx");
        let render = d
            .soltex(&["render", &scene, "-o", "x.png", "--size", "32x24"])
            .run();
        assert!(render.code == 2 || render.code == 3, "{}", render.stderr);
        assert!(
            render.stderr.contains(&format!("{scene}:")),
            "{}",
            render.stderr
        );
        let section = format!("--- {scene}\n{}", render.stderr);
        assert!(
            batch.stderr.contains(&section),
            "batch's message for {scene} is not render's:\n{}\n--- render said\n{}",
            batch.stderr,
            render.stderr
        );
    }
    assert!(
        !d.join("out").exists(),
        "a batch that wrote nothing left its folder"
    );
}
