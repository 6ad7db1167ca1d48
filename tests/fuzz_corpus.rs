//! Replays the fuzz corpora (`tests/fuzz-corpus/<target>/`) through the fuzz harness itself
//! (`fuzz/src/lib.rs`, included here as a module), so that CI covers what the fuzzer found
//! without libFuzzer. Each input must neither panic nor break the harness's invariants
//! (located scene errors and texture faults). Without the fuzz crate's `shade` feature the
//! texture target stops at the interpreter: the root package does not depend on crate shade.
//! Knows nothing about the crates' internals beyond the harness.

#[path = "../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod harness;

use std::path::PathBuf;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

fn replay(target: &str, run: fn(&[u8]) -> Result<(), String>) {
    let files = corpus(target);
    assert!(!files.is_empty(), "the {target} corpus is empty");
    let mut failures = Vec::new();
    for path in &files {
        let data = std::fs::read(path).expect("read corpus file");
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match std::panic::catch_unwind(|| run(&data)) {
            Ok(Ok(())) => {}
            Ok(Err(why)) => failures.push(format!("{target}/{name}: {why}")),
            Err(_) => failures.push(format!("{target}/{name}: panicked")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} {target} inputs failed:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n\n")
    );
}

#[test]
fn parse_check_run_corpus() {
    replay("parse_check_run", harness::parse_check_run);
}

#[test]
fn texture_compiler_corpus() {
    replay("texture_compiler", harness::texture_compiler);
}

#[test]
fn diagnostics_corpus() {
    replay("diagnostics", harness::diagnostics);
}

#[test]
fn model_loaders_corpus() {
    replay("model_loaders", harness::model_loaders);
}
