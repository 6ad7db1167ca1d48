//! Tidy check (rust-analyzer's): every Rust file of this crate opens with a `//!` module doc
//! saying what it owns. Knows nothing about the code itself.

use std::path::Path;

fn visit(dir: &Path, bad: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            visit(&p, bad);
        } else if p.extension().is_some_and(|x| x == "rs") {
            let text = std::fs::read_to_string(&p).unwrap_or_default();
            if !text.starts_with("//!") {
                bad.push(p.display().to_string());
            }
        }
    }
}

#[test]
fn every_file_has_a_module_doc() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut bad = Vec::new();
    visit(&root.join("src"), &mut bad);
    visit(&root.join("tests"), &mut bad);
    assert!(bad.is_empty(), "files without a //! module doc: {bad:?}");
}
