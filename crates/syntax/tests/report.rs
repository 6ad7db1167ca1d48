//! The report's programs (Appendices A and B, after the edits of SPEC §9) parse with no
//! diagnostic, and their trees match the snapshots in `tests/snapshots/` (rewritten when
//! `SOLTEX_BLESS=1` or when missing). Knows nothing about checking or running them.

use soltex_syntax::ast::{HeaderKind, Item, RoutineBody};
use soltex_syntax::{FileId, SourceMap, diag, dump, parse};
use std::path::PathBuf;

fn dir(sub: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(sub)
}

/// Parses a data file, fails with rendered diagnostics if any, checks the snapshot.
fn port(name: &str) -> soltex_syntax::ast::File {
    let path = dir("data").join(format!("{name}.stx"));
    let text = std::fs::read_to_string(&path).expect("data file");
    let mut map = SourceMap::new();
    let id = map.add(format!("{name}.stx"), text);
    let (file, diags) = parse(id, &map.get(id).text);
    if !diags.is_empty() {
        let shown: String = diags.iter().map(|d| diag::render(&map, d, false)).collect();
        panic!("{name}.stx has {} diagnostics:\n{shown}", diags.len());
    }
    let got = dump::file(&file);
    let snap = dir("snapshots").join(format!("{name}.sexpr"));
    let bless = std::env::var_os("SOLTEX_BLESS").is_some_and(|v| v == "1");
    match std::fs::read_to_string(&snap) {
        Ok(want) if !bless => assert_eq!(
            got,
            want,
            "{name}: tree differs from {} (SOLTEX_BLESS=1 rewrites it)",
            snap.display()
        ),
        _ => std::fs::write(&snap, &got).expect("write snapshot"),
    }
    file
}

fn routine_names(f: &soltex_syntax::ast::File) -> Vec<(String, bool)> {
    f.items
        .iter()
        .filter_map(|i| match i {
            Item::Routine(r) => Some((r.name.key.clone(), matches!(r.body, RoutineBody::Extern))),
            _ => None,
        })
        .collect()
}

#[test]
fn orange() {
    let f = port("orange");
    assert_eq!(f.header.as_ref().map(|h| h.kind), Some(HeaderKind::Program));
    let main = f.main.as_ref().expect("main block");
    assert_eq!(main.stmts.len(), 17);
    let rs = routine_names(&f);
    assert_eq!(rs.iter().filter(|(_, ext)| *ext).count(), 13);
    assert!(rs.contains(&("bump".into(), false)));
}

#[test]
fn mcube() {
    let f = port("mcube");
    assert_eq!(f.header.as_ref().map(|h| h.kind), Some(HeaderKind::Module));
    assert!(f.main.is_none());
    assert_eq!(routine_names(&f), vec![("modifcoul".into(), false)]);
}

#[test]
fn mzact() {
    let f = port("mzact");
    assert!(f.main.is_none());
    assert_eq!(routine_names(&f), vec![("modifcoul".into(), false)]);
}

#[test]
fn scene() {
    let f = port("scene");
    assert!(matches!(&f.items[0], Item::Uses { path, .. } if path == "debut_tex.stx"));
    let params = f
        .items
        .iter()
        .filter(|i| matches!(i, Item::Param(_)))
        .count();
    assert_eq!(params, 7);
    assert!(f.main.is_some());
}

#[test]
fn debut_tex() {
    let f = port("debut_tex");
    let rs = routine_names(&f);
    let names: Vec<&str> = rs.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        vec![
            "clearmonitor",
            "hasard",
            "bump",
            "debut_pie",
            "modifcoul",
            "fog"
        ]
    );
    let params = f
        .items
        .iter()
        .filter(|i| matches!(i, Item::Param(_)))
        .count();
    assert_eq!(params, 15);
}

/// The fresh scene of SPEC §10 (flat declarations, then a main block).
#[test]
fn spec_vase() {
    let f = port("vase");
    assert!(f.header.is_none());
    assert!(matches!(&f.items[0], Item::Uses { path, .. } if path == "fog.stx"));
    assert_eq!(f.main.as_ref().map(|b| b.stmts.len()), Some(20));
}

/// Every port is pure ASCII apart from the report's French accents, and parses the same with
/// CRLF line ends and a BOM (SourceFile strips the BOM).
#[test]
fn crlf_and_bom_give_the_same_tree() {
    for name in ["orange", "scene", "debut_tex"] {
        let text = std::fs::read_to_string(dir("data").join(format!("{name}.stx"))).expect("data");
        let crlf = format!("\u{feff}{}", text.replace('\n', "\r\n"));
        let mut map = SourceMap::new();
        let id = map.add(name, crlf);
        let (f, d) = parse(id, &map.get(id).text);
        assert!(d.is_empty(), "{name}: {d:?}");
        let (g, _) = parse(FileId(0), &text);
        assert_eq!(dump::file(&f), dump::file(&g));
    }
}
