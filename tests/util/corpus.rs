//! A corpus of scenes run through the real binary, each beside a snapshot of what it must
//! print: the runner shared by `tests/bad/` (malformed input) and `tests/adversarial/`
//! (hostile input and environments). Knows nothing about what any case tests.
//!
//! A case is a scene `NAME.stx` (or a folder of that name) with a sibling `NAME.expected`
//! holding the exit code on the first line and the exact stderr after it (then, when the run
//! printed anything on stdout, a `--- stdout` line and stdout). The case's command line comes
//! from the scene's first line:
//! - `{ render }` → `render NAME -o out.png --size 32x24`;
//! - `{ render ARGS… }`, `{ check ARGS… }` → the command, NAME, then ARGS;
//! - `{ soltex ARGS… }` → ARGS exactly, with `@` standing for NAME;
//! - anything else → `check NAME`.
//!
//! An optional `NAME.setup` is a `sh` script run in the work folder just before the case (to
//! make what git cannot hold: FIFOs, symlinks, huge files). Every case runs in one copy of the
//! corpus folder, with the scene given by relative name and the built-in modules copied into
//! it as `shaders-cpu/` (`SOLTEX_SHADERS=shaders-cpu`), so snapshots hold no machine paths
//! (the work folder is shown as `.`, the repository as `<repo>`).
//!
//! Asserted for every case: the exit code and the snapshot; no "panicked"; a failed run
//! leaves no new file behind; every scene error (exit 2) names a `file:line:col` (unless it is
//! a command-line usage error). With [`Limits`], each run is bounded by `timeout` and an
//! address-space cap (`prlimit --as`): a hang or an allocator abort fails the case by name.
//! `SOLTEX_BLESS=1` rewrites the snapshots. Cases named `NAME.xfail.stx` are known to fail
//! (their `.expected`, written by hand, is the behaviour wanted): listed, not run.

use super::{Dir, root};
use soltex_syntax::diag::is_located;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Bounds on every run of a corpus.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Wall-clock seconds before the run is killed.
    pub seconds: u32,
    /// Address-space cap in bytes (`prlimit --as`).
    pub address_space: u64,
}

/// Every file under `dir`, as paths relative to it (dot files included; symlinks are listed,
/// not followed).
pub fn files_under(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
            if is_dir {
                stack.push(p.clone());
            }
            if let Ok(rel) = p.strip_prefix(dir) {
                out.insert(rel.to_path_buf());
            }
        }
    }
    out
}

fn copy_tree(from: &Path, to: &Path) {
    for rel in files_under(from) {
        let (src, dst) = (from.join(&rel), to.join(&rel));
        if src.is_dir() {
            std::fs::create_dir_all(&dst).expect("create dir");
        } else {
            if let Some(parent) = dst.parent() {
                std::fs::create_dir_all(parent).expect("create dir");
            }
            std::fs::copy(&src, &dst).expect("copy case file");
        }
    }
}

/// The command line of a case, from its first line.
fn arguments(case: &Path, name: &str) -> Vec<String> {
    let first = std::fs::read(case)
        .ok()
        .map(|b| {
            String::from_utf8_lossy(&b)
                .lines()
                .next()
                .unwrap_or("")
                .to_string()
        })
        .unwrap_or_default();
    let inner = first
        .trim()
        .strip_prefix('{')
        .and_then(|s| s.strip_suffix('}'))
        .map(str::trim);
    let words: Vec<String> = inner
        .unwrap_or("")
        .split_whitespace()
        .map(String::from)
        .collect();
    match words.first().map(String::as_str) {
        Some("soltex") => words[1..]
            .iter()
            .map(|w| {
                if w == "@" {
                    name.to_string()
                } else {
                    w.clone()
                }
            })
            .collect(),
        Some(cmd @ ("render" | "check")) => {
            let mut args = vec![cmd.to_string(), name.to_string()];
            if cmd == "render" && words.len() == 1 {
                args.extend(["-o", "out.png", "--size", "32x24"].map(String::from));
            }
            args.extend(words[1..].iter().cloned());
            args
        }
        _ => vec!["check".to_string(), name.to_string()],
    }
}

/// Runs every case of `tests/<folder>/` (at least `min_cases` of them) and fails listing
/// every case that differs from its snapshot.
pub fn run(folder: &str, min_cases: usize, limits: Option<Limits>) {
    let src = root().join("tests").join(folder);
    let mut cases: Vec<String> = std::fs::read_dir(&src)
        .unwrap_or_else(|e| panic!("tests/{folder}: {e}"))
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".stx"))
        .collect();
    cases.sort();
    assert!(
        cases.len() >= min_cases,
        "tests/{folder} has only {} cases",
        cases.len()
    );
    let bless = std::env::var_os("SOLTEX_BLESS").is_some_and(|v| v == "1");

    let d = Dir::new(folder);
    copy_tree(&src, &d.path);
    // The built-in modules, copied beside the cases and named relatively, so that no message
    // depends on where the repository is (a path cut to a bounded width keeps its prefix).
    copy_tree(&root().join("shaders-cpu"), &d.path.join("shaders-cpu"));
    let repo_text = root().display().to_string();
    let work_text = d.path.display().to_string();

    let mut failures = Vec::new();
    let mut xfails = Vec::new();
    for name in &cases {
        let stem = name.strip_suffix(".stx").unwrap_or(name);
        let expected_path = src.join(format!("{stem}.expected"));
        if stem.ends_with(".xfail") {
            if !expected_path.exists() {
                failures.push(format!(
                    "{name}: an xfail case needs a hand-written {stem}.expected"
                ));
            }
            xfails.push(name.clone());
            continue;
        }
        let setup = d.join(&format!("{stem}.setup"));
        if setup.exists() {
            let status = Command::new("sh")
                .arg(&setup)
                .current_dir(&d.path)
                .env("CASE", name)
                .status()
                .expect("run sh");
            if !status.success() {
                failures.push(format!("{name}: its setup script failed ({status})"));
                continue;
            }
        }
        let args = arguments(&d.join(name), name);
        let before = files_under(&d.path);
        let mut cmd = match limits {
            None => {
                let mut c = Command::new(env!("CARGO_BIN_EXE_soltex"));
                c.args(&args);
                c
            }
            Some(l) => {
                let mut c = Command::new("timeout");
                c.args(["-s", "KILL", &l.seconds.to_string(), "prlimit"])
                    .arg(format!("--as={}", l.address_space))
                    .arg("--")
                    .arg(env!("CARGO_BIN_EXE_soltex"))
                    .args(&args);
                c
            }
        };
        cmd.current_dir(&d.path)
            .env("NO_COLOR", "1")
            .env("SOLTEX_SHADERS", "shaders-cpu")
            .stdin(std::process::Stdio::null());
        let out = cmd.output().expect("run soltex");
        let code = out.status.code().unwrap_or(-1);
        let tidy = |bytes: &[u8]| {
            String::from_utf8_lossy(bytes)
                .replace(&work_text, ".")
                .replace(&repo_text, "<repo>")
        };
        let (stdout, stderr) = (tidy(&out.stdout), tidy(&out.stderr));
        let mut problems = Vec::new();
        if limits.is_some() && code == 137 {
            problems.push(format!(
                "killed: it ran past {} s (or was killed by a signal)",
                limits.map_or(0, |l| l.seconds)
            ));
        }
        if stderr.contains("panicked") || stderr.contains("memory allocation of") {
            problems.push("soltex panicked or aborted".to_string());
        }
        let left: Vec<PathBuf> = files_under(&d.path).difference(&before).cloned().collect();
        for p in &left {
            let _ = std::fs::remove_file(d.path.join(p));
        }
        if code != 0 && !left.is_empty() {
            problems.push(format!("a failed run left files behind: {left:?}"));
        }
        // Exit 2 is also a command-line usage error (clap's), which has no location.
        let usage = stderr.contains("For more information, try '--help'.")
            || stderr.contains("usage error");
        if code == 2 && !usage && !is_located(&stderr) {
            problems.push("a scene error (exit 2) without file:line:col".to_string());
        }
        let mut actual = format!("{code}\n{stderr}");
        if !stdout.is_empty() {
            actual.push_str("--- stdout\n");
            actual.push_str(&stdout);
        }
        if bless {
            std::fs::write(&expected_path, &actual).expect("write snapshot");
        } else {
            match std::fs::read_to_string(&expected_path) {
                Ok(want) if want == actual => {}
                Ok(want) => problems.push(format!(
                    "snapshot differs\n--- expected\n{want}\n--- actual\n{actual}"
                )),
                Err(_) => problems.push(format!(
                    "no snapshot {stem}.expected (run with SOLTEX_BLESS=1 to write it)\n--- actual\n{actual}"
                )),
            }
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{name} (soltex {}):\n  {}",
                args.join(" "),
                problems.join("\n  ")
            ));
        }
    }
    for x in &xfails {
        eprintln!("XFAIL (known failing, not run): tests/{folder}/{x}");
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
}
