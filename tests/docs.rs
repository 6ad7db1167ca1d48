//! Every example in `docs/*.md` is run: each fenced block whose info string starts with `stx`
//! is a complete scene that `soltex check` must accept, and the reference names every built-in.
//! Knows nothing about what the examples do.
//!
//! Info strings (after the fence's backticks): `stx` — checked; `stx render` — also rendered
//! at 32×24; `stx file=NAME.stx` — a module written as NAME.stx beside the doc's examples and
//! not run alone: a later example of the same page must name it (`uses 'NAME.stx'`).

mod util;

use std::path::{Path, PathBuf};
use util::Dir;

/// One fenced `stx` block of a page.
struct Example {
    /// 1-based line of the opening fence.
    line: usize,
    render: bool,
    file: Option<String>,
    code: String,
}

/// The `stx` blocks of `text`, in order; panics on an `stx` info string it does not know.
fn examples(page: &Path, text: &str) -> Vec<Example> {
    let mut out = Vec::new();
    let mut lines = text.lines().enumerate();
    while let Some((i, line)) = lines.next() {
        let Some(info) = line.trim_start().strip_prefix("```") else {
            continue;
        };
        let mut words = info.split_whitespace();
        let is_stx = words.next() == Some("stx");
        let mut code = String::new();
        let mut closed = false;
        for (_, l) in lines.by_ref() {
            if l.trim_start().starts_with("```") {
                closed = true;
                break;
            }
            code.push_str(l);
            code.push('\n');
        }
        assert!(closed, "{}:{}: unclosed code block", page.display(), i + 1);
        if !is_stx {
            continue;
        }
        let mut ex = Example {
            line: i + 1,
            render: false,
            file: None,
            code,
        };
        for w in words {
            match w.split_once('=') {
                None if w == "render" => ex.render = true,
                Some(("file", name)) if name.ends_with(".stx") && !name.contains('/') => {
                    ex.file = Some(name.to_string())
                }
                _ => panic!(
                    "{}:{}: unknown word `{w}` after ```stx (known: render, file=NAME.stx)",
                    page.display(),
                    i + 1
                ),
            }
        }
        out.push(ex);
    }
    out
}

fn pages() -> Vec<PathBuf> {
    let dir = util::root().join("docs");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("docs/")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_stx_example_in_docs_runs() {
    let pages = pages();
    assert!(
        pages.iter().any(|p| p.ends_with("language.md")),
        "docs/language.md is missing"
    );
    let mut failures = Vec::new();
    let mut run = 0;
    for page in &pages {
        let text = std::fs::read_to_string(page).expect("read page");
        let examples = examples(page, &text);
        let stem = page.file_stem().unwrap().to_string_lossy().into_owned();
        let dir = Dir::new(&format!("docs-{stem}"));
        let at = |ex: &Example| format!("docs/{stem}.md:{}", ex.line);
        for (k, ex) in examples.iter().enumerate() {
            if let Some(name) = &ex.file {
                dir.write(name, &ex.code);
                let quoted = format!("'{name}'");
                if !examples[k + 1..].iter().any(|e| e.code.contains(&quoted)) {
                    failures.push(format!(
                        "{}: module {name} is used by no later example",
                        at(ex)
                    ));
                }
                continue;
            }
            let name = format!("example-{}.stx", ex.line);
            dir.write(&name, &ex.code);
            run += 1;
            let r = dir.soltex(&["check", &name]).run();
            if r.code != 0 {
                failures.push(format!("{}: soltex check failed:\n{}", at(ex), r.stderr));
                continue;
            }
            if ex.render {
                let png = format!("example-{}.png", ex.line);
                let r = dir
                    .soltex(&["render", &name, "-o", &png, "--size", "32x24"])
                    .run();
                if r.code != 0 || !dir.join(&png).is_file() {
                    failures.push(format!("{}: soltex render failed:\n{}", at(ex), r.stderr));
                }
            }
        }
    }
    assert!(run >= 10, "only {run} examples found in docs/");
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_language_reference_names_every_builtin() {
    let text = std::fs::read_to_string(util::root().join("docs/language.md")).expect("read");
    let missing: Vec<&str> = soltex_script::builtins::BUILTINS
        .iter()
        .map(|b| b.name)
        .filter(|n| !text.contains(&format!("`{n}(")) && !text.contains(&format!("`{n}`")))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/language.md does not document: {}",
        missing.join(", ")
    );
}

#[test]
fn examples_are_read_with_their_lines_and_words() {
    // The extraction itself: fences, words and lines as the runner reads them.
    let page = Path::new("p.md");
    let ex = examples(
        page,
        "text\n```sh\nnot stx\n```\n```stx render\nbegin image end.\n```\n\n```stx file=m.stx\nmodule m; end.\n```\n",
    );
    assert_eq!(ex.len(), 2);
    assert_eq!(
        (ex[0].line, ex[0].render, ex[0].file.as_deref()),
        (5, true, None)
    );
    assert_eq!(ex[0].code, "begin image end.\n");
    assert_eq!((ex[1].line, ex[1].file.as_deref()), (9, Some("m.stx")));
    let bad = std::panic::catch_unwind(|| examples(page, "```stx rendr\nx\n```\n"));
    assert!(bad.is_err(), "an unknown word must not be skipped silently");
    // And a broken example fails `check` with its location, as the runner reports it.
    let dir = Dir::new("docs-broken");
    dir.write("bad.stx", "begin\n  x := 1\nend.\n");
    let r = dir.soltex(&["check", "bad.stx"]).fails_with(2);
    assert!(r.stderr.contains("bad.stx:2:3"), "{}", r.stderr);
}

#[test]
fn every_docs_page_is_linked_from_the_readme() {
    let readme = std::fs::read_to_string(util::root().join("README.md")).expect("README.md");
    for page in pages() {
        let name = page.file_name().unwrap().to_string_lossy();
        assert!(
            readme.contains(&format!("(docs/{name})")),
            "README.md does not link docs/{name}"
        );
    }
}
