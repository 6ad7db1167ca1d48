//! Tidy checks over the source tree (rust-analyzer's habit): every `.rs` file opens with a
//! `//!` module doc saying what it owns, and no library source file (`crates/*/src`) is longer
//! than [`MAX_LINES`]. Knows nothing about what the code does.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if path.is_dir() {
            if name != "target" && !name.starts_with('.') && !name.starts_with("target-") {
                rust_files(&path, out);
            }
        } else if name.ends_with(".rs") {
            out.push(path);
        }
    }
}

#[test]
fn every_rust_file_starts_with_a_module_doc() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["crates", "tests", "benches", "fuzz"] {
        rust_files(&root.join(dir), &mut files);
    }
    assert!(
        files.len() > 10,
        "found only {} .rs files: is the walk broken?",
        files.len()
    );
    let missing: Vec<String> = files
        .iter()
        .filter(|p| {
            let text = std::fs::read_to_string(p).unwrap_or_default();
            !text.trim_start_matches('\u{feff}').starts_with("//!")
        })
        .map(|p| p.strip_prefix(root).unwrap_or(p).display().to_string())
        .collect();
    assert!(
        missing.is_empty(),
        "these files do not open with a `//!` doc:\n{}",
        missing.join("\n")
    );
}

/// The most lines a file under `crates/*/src` may have: past it, split it along its seams.
const MAX_LINES: usize = 1200;

/// Files still over [`MAX_LINES`] whose split belongs to another change in flight; each entry
/// goes when that change lands (an entry that is no longer over the limit fails the test).
const OVER_LIMIT_FOR_NOW: &[&str] = &[];

#[test]
fn no_library_source_file_is_longer_than_the_limit() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    let crates = std::fs::read_dir(root.join("crates")).expect("crates/");
    for entry in crates.flatten() {
        rust_files(&entry.path().join("src"), &mut files);
    }
    assert!(files.len() > 10, "found only {} .rs files", files.len());
    let mut long = Vec::new();
    for p in &files {
        let rel = p.strip_prefix(root).unwrap_or(p);
        let rel = rel.to_string_lossy().replace('\\', "/");
        let lines = std::fs::read_to_string(p)
            .unwrap_or_default()
            .lines()
            .count();
        let allowed = OVER_LIMIT_FOR_NOW.contains(&rel.as_str());
        if lines > MAX_LINES && !allowed {
            long.push(format!("{rel}: {lines} lines"));
        }
        if allowed && lines <= MAX_LINES {
            long.push(format!(
                "{rel}: {lines} lines, now within the limit: drop it from OVER_LIMIT_FOR_NOW"
            ));
        }
    }
    assert!(
        long.is_empty(),
        "files in crates/*/src over {MAX_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_licenses_the_manifest_names_are_in_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    assert!(
        manifest.contains(r#"license = "MIT OR Apache-2.0""#),
        "Cargo.toml's workspace license changed: update LICENSE-* and this test"
    );
    let mit = std::fs::read_to_string(root.join("LICENSE-MIT")).expect("LICENSE-MIT");
    assert!(mit.starts_with("Copyright (c)") && mit.contains("Permission is hereby granted"));
    let apache = std::fs::read_to_string(root.join("LICENSE-APACHE")).expect("LICENSE-APACHE");
    assert!(apache.contains("Apache License") && apache.contains("Version 2.0, January 2004"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(readme.contains("LICENSE-MIT") && readme.contains("LICENSE-APACHE"));
}
