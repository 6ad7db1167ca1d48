//! Loading a scene and the modules it `uses` (SPEC §3): each `uses 'file.stx'` is looked up
//! relative to the including file, then in each `--lib` directory, then in the project's
//! `shaders-cpu/`, then among the modules built into the binary ([`Options::embedded`],
//! shown as `<built-in>/NAME`: files on disk take precedence); a module is loaded once
//! however often it is named; a cycle is a located error naming the chain. Every file goes into one [`SourceMap`] so all diagnostics render
//! alike. The result lists files modules-first (a module before any file that uses it).
//! Every module is read through the scene's [`Sandbox`] (regular files below the scene's
//! folder, the `--lib` folders, the built-in module folder and `--allow-read` folders, at most
//! [`MAX_SOURCE_BYTES`]): the first candidate of the search that exists is the module, and if
//! the sandbox refuses it that is a located error at the `uses` (naming the path and the
//! rule), never a fall-through to the next folder. //! A module whose first non-blank line does not lex or parse is not scene text (a binary, a
//! README): it is one error at the `uses` naming the file, quoting none of its content.
//! Knows nothing about names or types.

use crate::{ErrorKind, Options};
use soltex_sandbox::{MAX_SOURCE_BYTES, ReadError, Sandbox};
use soltex_syntax::ast;
use soltex_syntax::{Diagnostic, FileId, SourceMap, Span};
use std::path::{Path, PathBuf};

pub struct Loaded {
    pub sources: SourceMap,
    /// Modules first, the scene last.
    pub files: Vec<ast::File>,
    pub diags: Vec<Diagnostic>,
    /// The kind of the failure when `diags` has errors (a module that exists but cannot be
    /// read is `Io`).
    pub kind: ErrorKind,
}

struct Loader<'a> {
    opts: &'a Options,
    sandbox: &'a Sandbox,
    sources: SourceMap,
    files: Vec<ast::File>,
    diags: Vec<Diagnostic>,
    kind: ErrorKind,
    /// Canonical paths of files loaded or being loaded.
    done: Vec<PathBuf>,
    /// The chain of files being loaded (canonical path, display name).
    stack: Vec<(PathBuf, String)>,
}

/// The folder name modules built into the binary are shown under (`<built-in>/chapter5.stx`).
pub const BUILT_IN: &str = "<built-in>";

/// Most modules one scene may pull in (a guard against pathological trees).
const MAX_MODULES: usize = 1000;

pub fn load_tree(
    name: &str,
    text: &str,
    dir: &Path,
    path: Option<&Path>,
    opts: &Options,
    sandbox: &Sandbox,
) -> Loaded {
    let mut l = Loader {
        opts,
        sandbox,
        sources: SourceMap::new(),
        files: Vec::new(),
        diags: Vec::new(),
        kind: ErrorKind::Scene,
        done: Vec::new(),
        stack: Vec::new(),
    };
    let canon = path
        .and_then(|p| p.canonicalize().ok())
        .unwrap_or_else(|| PathBuf::from(format!("<{name}>")));
    l.file(name, text, dir, canon, None);
    Loaded {
        sources: l.sources,
        files: l.files,
        diags: l.diags,
        kind: l.kind,
    }
}

/// Whether a file's diagnostics include an error on its first line that is not blank: the
/// sign of a file that is not scene text at all, whose lines are then never quoted.
fn fails_on_its_first_line(text: &str, diags: &[Diagnostic]) -> bool {
    let start = text.len() - text.trim_start().len();
    let end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    diags.iter().any(|d| {
        d.severity == soltex_syntax::Severity::Error
            && d.primary_span()
                .is_some_and(|s| (s.start as usize) < end.max(1))
    })
}

/// `p` without its `.` components (`./files/a.stx` → `files/a.stx`), for messages.
fn tidy(p: &Path) -> PathBuf {
    let t: PathBuf = p
        .components()
        .filter(|c| !matches!(c, std::path::Component::CurDir))
        .collect();
    if t.as_os_str().is_empty() {
        p.to_path_buf()
    } else {
        t
    }
}

impl Loader<'_> {
    /// Parses one file and follows its `uses`. `via` is the `uses` that pulled a module in
    /// (`None` for the scene).
    fn file(&mut self, name: &str, text: &str, dir: &Path, canon: PathBuf, via: Option<Span>) {
        let id: FileId = self.sources.add(name, text);
        let source = self.sources.get(id).text.as_str();
        let (tree, diags) = soltex_syntax::parse(id, source);
        if let Some(at) = via
            && fails_on_its_first_line(source, &diags)
        {
            // Not scene text (a binary, a README, a model): one error at the `uses`, and
            // nothing of the file's content quoted.
            self.diags.push(
                Diagnostic::error(format!("{name} is not a soltex module"), at)
                    .with_primary_text("used here")
                    .with_note(
                        "its first line does not read as scene-language text; \
                         a module starts like `module NAME;`",
                    ),
            );
            self.done.push(canon);
            return;
        }
        self.diags.extend(diags);
        self.done.push(canon.clone());
        self.stack.push((canon, name.to_string()));
        for item in &tree.items {
            if let ast::Item::Uses { path, span } = item {
                self.uses(path, *span, dir);
            }
        }
        self.stack.pop();
        self.files.push(tree);
    }

    fn uses(&mut self, rel: &str, span: Span, dir: &Path) {
        let mut tried: Vec<PathBuf> = vec![dir.join(rel)];
        tried.extend(self.opts.lib_dirs.iter().map(|d| d.join(rel)));
        if let Some(s) = &self.opts.shaders_dir {
            tried.push(s.join(rel));
        }
        // The first candidate that exists (`metadata` follows symlinks but opens nothing).
        let Some(found) = tried
            .iter()
            .find(|p| std::fs::metadata(p).is_ok())
            .map(|p| tidy(p))
        else {
            // Not on disk: a module built into the binary ([`Options::embedded`]), if any.
            if let Some((n, text)) = self.opts.embedded.iter().find(|(n, _)| *n == rel) {
                let name = format!("{BUILT_IN}/{n}");
                let canon = PathBuf::from(&name);
                if self.enter(&canon, &name, span) {
                    self.file(&name, text, Path::new(BUILT_IN), canon, Some(span));
                }
                return;
            }
            // Outside the sandbox wherever it was looked for: refused, not "not found", so
            // that a scene cannot probe which files exist outside it.
            let refusals: Vec<ReadError> = tried
                .iter()
                .filter_map(|p| match self.sandbox.check(p) {
                    Err(e @ ReadError::Refused { .. }) => Some(e),
                    _ => None,
                })
                .collect();
            if refusals.len() == tried.len()
                && let Some(e) = refusals.into_iter().next()
            {
                return self.read_failure(&tidy(e.path()), e, span);
            }
            let list: Vec<String> = tried.iter().map(|p| p.display().to_string()).collect();
            self.diags.push(
                Diagnostic::error(format!("module '{rel}' not found"), span)
                    .with_note(format!("looked in: {}", list.join(", ")))
                    .with_note("add a directory with --lib DIR"),
            );
            return;
        };
        let checked = match self.sandbox.check(&found) {
            Ok(c) => c,
            Err(e) => return self.read_failure(&found, e, span),
        };
        let canon = checked.canonical.clone();
        if !self.enter(&canon, &found.display().to_string(), span) {
            return;
        }
        let bytes = match soltex_sandbox::read_checked(&checked, MAX_SOURCE_BYTES) {
            Ok(b) => b,
            Err(e) => return self.read_failure(&found, e, span),
        };
        let name = found.display().to_string();
        let text = match String::from_utf8(bytes) {
            Ok(t) => t,
            Err(_) => {
                // Not text at all: like a file that fails on its first line, one error at the
                // `uses`, nothing of the file quoted.
                self.diags.push(
                    Diagnostic::error(format!("{name} is not a soltex module"), span)
                        .with_primary_text("used here")
                        .with_note("it is not UTF-8 text; a module starts like `module NAME;`"),
                );
                return;
            }
        };
        let sub_dir = found
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        self.file(&name, &text, &sub_dir, canon, Some(span));
    }

    /// Whether the module `canon` (shown as `name`) is to be loaded now: not when it closes a
    /// cycle (an error), is loaded already, or is one too many (an error).
    fn enter(&mut self, canon: &Path, name: &str, span: Span) -> bool {
        if let Some(pos) = self.stack.iter().position(|(p, _)| p == canon) {
            let mut chain: Vec<String> = self.stack[pos..].iter().map(|(_, n)| n.clone()).collect();
            chain.push(name.to_string());
            self.diags.push(
                Diagnostic::error(format!("`uses` cycle: {}", chain.join(" → ")), span)
                    .with_primary_text("this closes the cycle"),
            );
            return false;
        }
        if self.done.iter().any(|d| d == canon) {
            return false;
        }
        if self.done.len() >= MAX_MODULES {
            self.diags.push(Diagnostic::error(
                format!("more than {MAX_MODULES} modules"),
                span,
            ));
            return false;
        }
        true
    }

    /// A module the sandbox refused (a scene error naming the rule) or could not read (I/O).
    fn read_failure(&mut self, found: &Path, e: ReadError, span: Span) {
        let d = match &e {
            ReadError::Refused { why, .. } => Diagnostic::error(
                format!("cannot read module '{}': {why}", found.display()),
                span,
            )
            .with_primary_text("refused by the read sandbox")
            .with_note(self.sandbox.rule(why)),
            ReadError::Io { message, .. } => {
                self.kind = ErrorKind::Io;
                Diagnostic::error(
                    format!("cannot read module {}: {message}", found.display()),
                    span,
                )
            }
        };
        self.diags.push(d);
    }
}

#[cfg(test)]
mod tests {
    use super::fails_on_its_first_line;

    fn first_line_fails(text: &str) -> bool {
        let (_, diags) = soltex_syntax::parse(soltex_syntax::FileId(0), text);
        fails_on_its_first_line(text, &diags)
    }

    #[test]
    fn files_that_are_not_scene_text_fail_on_their_first_line() {
        assert!(first_line_fails("\x7fELF\x02\x01\x01\0\0\0"));
        assert!(first_line_fails("# soltex\n\nA renderer.\n"));
        assert!(first_line_fails("\n\n  soltex reads a scene file.\nmore\n"));
        assert!(first_line_fails(
            "-----BEGIN OPENSSH PRIVATE KEY-----\nb3BlbnNzaC1rZXk=\n"
        ));
        // A module with a mistake further down is a module: its errors are quoted as usual.
        assert!(!first_line_fails(
            "module m;\nprocedure p;\nbegin x := := 1 end;\nend.\n"
        ));
        assert!(!first_line_fails("{ a comment }\n@\n"));
        assert!(!first_line_fails(""));
    }
}
