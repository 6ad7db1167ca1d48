//! The bad-input corpus (`tests/bad/`): every case is a scene `NN-name.stx` (its model and
//! module files live in `tests/bad/files/`) and a sibling `NN-name.expected` holding the exit
//! code on the first line and the exact stderr after it. Each case runs the real binary in a
//! copy of the folder, with the scene given by relative name, so snapshots hold no machine
//! paths. Knows nothing about the crates' internals.
//!
//! The command is `soltex check NAME`, or what the scene's first line asks for:
//! `{ render }` means `render NAME -o out.png --size 32x24`; `{ render ARGS… }` and
//! `{ check ARGS… }` give the arguments after NAME in full. A case that is itself a directory
//! (`NN-name.stx/`) is given as the scene as it is.
//!
//! Asserted for every case: the exit code and the stderr snapshot; no "panicked"; a failed run
//! leaves no file behind; every scene error (exit 2) names a `file:line:col`.
//! `SOLTEX_BLESS=1` rewrites the snapshots. Cases named `NN-name.xfail.stx` are known to fail
//! (their `.expected` is the behaviour wanted, written by hand): they are listed, not run.

mod util;

use soltex_syntax::diag::is_located;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use util::{Dir, root};

fn corpus() -> PathBuf {
    root().join("tests").join("bad")
}

/// Every file under `dir`, as paths relative to it (dot files included).
fn files_under(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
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

#[test]
fn bad_inputs() {
    let src = corpus();
    let mut cases: Vec<String> = std::fs::read_dir(&src)
        .expect("tests/bad")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".stx"))
        .collect();
    cases.sort();
    assert!(
        cases.len() >= 30,
        "the corpus has only {} cases",
        cases.len()
    );
    let bless = std::env::var_os("SOLTEX_BLESS").is_some_and(|v| v == "1");

    let d = Dir::new("bad-inputs");
    copy_tree(&src, &d.path);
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
        let args = arguments(&d.join(name), name);
        let before = files_under(&d.path);
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut cmd = d.soltex(&argv);
        cmd.cmd.env("SOLTEX_SHADERS", root().join("shaders-cpu"));
        let r = cmd.run();
        let stderr = r
            .stderr
            .replace(&work_text, ".")
            .replace(&repo_text, "<repo>");
        let mut problems = Vec::new();
        if stderr.contains("panicked") {
            problems.push("soltex panicked".to_string());
        }
        let left: Vec<PathBuf> = files_under(&d.path).difference(&before).cloned().collect();
        for p in &left {
            let _ = std::fs::remove_file(d.path.join(p));
        }
        if r.code != 0 && !left.is_empty() {
            problems.push(format!("a failed run left files behind: {left:?}"));
        }
        // Exit 2 is also a command-line usage error (clap's), which has no location.
        let usage = stderr.contains("For more information, try '--help'.");
        if r.code == 2 && !usage && !is_located(&stderr) {
            problems.push("a scene error (exit 2) without file:line:col".to_string());
        }
        let actual = format!("{}\n{}", r.code, stderr);
        if bless {
            std::fs::write(&expected_path, &actual).expect("write snapshot");
        } else {
            match std::fs::read_to_string(&expected_path) {
                Ok(want) if want == actual => {}
                Ok(want) => problems.push(format!("snapshot differs\n--- expected\n{want}\n--- actual\n{actual}")),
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
        eprintln!("XFAIL (known failing, not run): tests/bad/{x}");
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
}
