//! The resource budget where the corpus cannot reach: `batch` with a per-scene `--timeout`
//! (the endless scene is reported, the others are rendered, exit 3), and the default
//! `--max-memory` following the address-space limit of the process (`prlimit --as`). Drives
//! the real binary; knows nothing about the crates' internals.

mod util;

use util::Dir;

const ENDLESS: &str =
    "var x: integer;\nbegin\n  while true do\n    x := (x + 1) mod 7;\n  image;\nend.\n";
const GOOD: &str = "var f: fig;\nbegin\n  f := sphere(10, 12, 8);\n  draw f;\n  image;\nend.\n";

#[test]
fn batch_reports_a_scene_past_its_timeout_and_goes_on() {
    let d = Dir::new("hostile-budget-batch");
    d.write("scenes/a-endless.stx", ENDLESS);
    d.write("scenes/b-good.stx", GOOD);
    let r = d
        .soltex(&[
            "batch",
            "scenes",
            "-o",
            "out",
            "--size",
            "32x24",
            "--timeout",
            "2",
            "-q",
        ])
        .fails_with(3);
    assert!(r.stderr.contains("1 of 2 scenes failed"), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("a-endless.stx:3:3: error: the time limit of 2 s (--timeout) was passed"),
        "{}",
        r.stderr
    );
    assert!(d.join("out/b-good.png").exists(), "{:?}", d.files());
    assert!(!d.join("out/a-endless.png").exists());
}

#[test]
fn render_exits_3_past_its_timeout_and_writes_nothing() {
    let d = Dir::new("hostile-budget-render");
    d.write("s.stx", ENDLESS);
    let t0 = std::time::Instant::now();
    let r = d
        .soltex(&["render", "s.stx", "-o", "s.png", "--timeout", "1"])
        .fails_with(3);
    assert!(t0.elapsed().as_secs() < 30, "took {:?}", t0.elapsed());
    assert!(
        r.stderr.contains("s.stx:3:3: error: the time limit of 1 s"),
        "{}",
        r.stderr
    );
    assert!(!d.join("s.png").exists());
}

/// Under `prlimit --as=3GiB` the default budget is half of it, named in the message.
#[test]
fn the_default_budget_is_half_the_address_space_limit() {
    if std::process::Command::new("prlimit")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("prlimit is not installed: skipped");
        return;
    }
    let d = Dir::new("hostile-budget-rlimit");
    d.write(
        "s.stx",
        "var a: array[1..1048576] of array[1..1048576] of real;\nbegin\n  image;\nend.\n",
    );
    let out = std::process::Command::new("prlimit")
        .arg(format!("--as={}", 3u64 << 30))
        .arg(env!("CARGO_BIN_EXE_soltex"))
        .args(["check", "s.stx"])
        .current_dir(&d.path)
        .output()
        .expect("run prlimit");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("of the 1.5 GiB allowed (--max-memory)"),
        "{stderr}"
    );
}
