//! Hostile reads that the corpus (`tests/adversarial/1xx`) cannot express: a scene read from a
//! pipe whose writer never closes it, a FIFO scene with a writer waiting, and `--allow-read`
//! on the commands the corpus does not drive (`batch`, `params`, `pick`). Each run is bounded:
//! a read that blocks fails the test instead of hanging it.

mod util;

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use util::Dir;

/// A model outside the scene's folder: `d/outside/tri.obj`, scenes go in `d/scene/`.
const TRI: &str = "v -50 -50 0\nv 50 -50 0\nv 0 50 0\nf 1 2 3\n";

fn scene_loading(model: &str) -> String {
    format!(
        "var f: fig;\nbegin\n  f := load('{model}');\n  perscam(<<0, 0, -300>>, <<0, 0, 0>>, \
         <<0, 1, 0>>, 28);\n  draw f;\n  image;\nend.\n"
    )
}

/// Waits for `child` at most `secs`, killing it (and failing) if it is still running.
fn wait_bounded(mut child: std::process::Child, secs: u64) -> std::process::Output {
    let start = Instant::now();
    loop {
        if child.try_wait().expect("try_wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("soltex still running after {secs} s: a read blocked");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_scene_on_a_pipe_that_never_closes_is_refused_at_once() {
    let d = Dir::new("hostile-reads-stdin");
    let mut child = Command::new(env!("CARGO_BIN_EXE_soltex"))
        .args(["check", "/dev/stdin"])
        .current_dir(&d.path)
        .env("NO_COLOR", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn soltex");
    // The writer end stays open (held here) with half a scene written (a broken pipe means
    // soltex has already refused and exited).
    let mut stdin = child.stdin.take().expect("stdin");
    let _ = stdin.write_all(b"begin\n");
    let out = wait_bounded(child, 20);
    drop(stdin);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/dev/stdin") && stderr.contains("FIFO (named pipe), not a regular file"),
        "{stderr}"
    );
}

#[test]
fn a_fifo_scene_with_a_writer_waiting_is_not_read() {
    let d = Dir::new("hostile-reads-fifo");
    let fifo = d.join("scene.stx");
    let st = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(st.success());
    // A writer that would feed an endless scene if soltex ever opened the FIFO.
    let writer = Command::new("sh")
        .arg("-c")
        .arg("yes '{ x }' > scene.stx")
        .current_dir(&d.path)
        .spawn()
        .expect("spawn writer");
    let child = Command::new(env!("CARGO_BIN_EXE_soltex"))
        .args(["check", "scene.stx"])
        .current_dir(&d.path)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn soltex");
    let out = wait_bounded(child, 20);
    // The writer's shell is still blocked opening the FIFO (nobody opened it for reading).
    let mut writer = writer;
    assert!(
        writer.try_wait().expect("try_wait").is_none(),
        "the FIFO was opened for reading"
    );
    let _ = writer.kill();
    let _ = writer.wait();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("FIFO"), "{stderr}");
}

#[test]
fn batch_params_and_pick_take_allow_read() {
    let d = Dir::new("hostile-reads-allow");
    d.write("outside/tri.obj", TRI);
    d.write("scenes/a.stx", &scene_loading("../outside/tri.obj"));
    // Without --allow-read the batch fails on the scene, naming the rule.
    let r = d
        .soltex(&["batch", "scenes", "-o", "out", "--size", "32x24", "-q"])
        .run();
    assert_ne!(r.code, 0, "{}", r.stderr);
    assert!(
        r.stderr.contains("outside the folders this scene may read")
            && r.stderr.contains("--allow-read"),
        "{}",
        r.stderr
    );
    assert!(!d.join("out/a.png").exists());
    // With it, the scene renders.
    d.soltex(&[
        "batch",
        "scenes",
        "-o",
        "out",
        "--size",
        "32x24",
        "-q",
        "--allow-read",
        "outside",
    ])
    .ok();
    assert!(d.join("out/a.png").is_file());
    // pick and params accept it too (pick must load the model to see it).
    let r = d
        .soltex(&["pick", "scenes/a.stx", "16", "12", "--size", "32x24"])
        .run();
    assert_eq!(r.code, 2, "{}", r.stderr);
    let r = d
        .soltex(&[
            "pick",
            "scenes/a.stx",
            "16",
            "12",
            "--size",
            "32x24",
            "--allow-read",
            "outside",
        ])
        .ok();
    assert!(!r.stdout.trim().is_empty(), "pick printed nothing");
    d.soltex(&["params", "scenes/a.stx", "--allow-read", "outside"])
        .ok();
}

/// `batch --contact-sheet-only` reads each scene's caption: a FIFO planted among the scenes is
/// refused at once (named in the batch's failures), it never blocks the sheet.
#[test]
fn a_fifo_scene_does_not_block_the_contact_sheet() {
    let d = Dir::new("hostile-reads-sheet-fifo");
    d.write(
        "in/a.stx",
        "{ A }\nbegin\n  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);\n  image;\nend.\n",
    );
    d.soltex(&["batch", "in", "-o", "out", "--size", "16x12", "-q"])
        .ok();
    // b's output is on disk, so its caption (the scene's first comment) is what gets read.
    std::fs::copy(d.join("out/a.png"), d.join("out/b.png")).expect("copy");
    let fifo = d.join("in/b.stx");
    let status = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(status.success());
    let child = Command::new(env!("CARGO_BIN_EXE_soltex"))
        .args(["batch", "in", "-o", "out", "--contact-sheet-only", "-q"])
        .current_dir(&d.path)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn soltex");
    let out = wait_bounded(child, 20);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("b.stx"), "{stderr}");
}
