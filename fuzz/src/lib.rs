//! The fuzz harness: what each fuzz target does with its input bytes, and which invariants it
//! checks beyond "does not panic". Shared by the fuzz targets (`fuzz_targets/`) and by the
//! root replay test `tests/fuzz_corpus.rs`, which includes this file as a module so that CI
//! replays the corpus through exactly this code without libFuzzer.
//!
//! Invariants (a broken one is returned as `Err` and the fuzz target turns it into a crash):
//! - nothing panics (the interpreter thread's panic is also caught by the script crate and
//!   reported as "internal error": that counts as a panic here);
//! - every scene error (`ErrorKind::Scene`) names a `file:line:col`;
//! - every texture fault, interpreted or compiled, names a `file:line:col`.
//! - (target `diagnostics`) every rendered report is escaped and bounded ([`check_bounded`]).
//!
//! Limits are small (iterations per script and per texture call) so that the fuzzer is not
//! stuck in endless loops the language already bounds. Knows nothing about rasterising.
//!
//! Target 3 (`model_loaders`) feeds the bytes to the model parsers as an `.obj` and as a
//! glTF (`.glb`/`.gltf` are told apart by content, so one name covers both), through an empty
//! sandbox: a model that names an external buffer must be refused, never read. Invariants:
//! no panic, every error names the model.
//!
//! Feature `shade` (the fuzz crate's default) also compiles the texture functions with crate
//! shade and runs the compiled kernels; the root replay test has no such feature, so there
//! the texture path stops at the interpreter.

#![allow(unexpected_cfgs)]

use glam::Vec3;
use soltex_scene::{ModCoulIo, TextureFns};
use soltex_script::{Collect, ErrorKind, Failure, Options, Program};
use std::path::PathBuf;

/// Scene name given to `load_source` (messages then read `fuzz.stx:L:C`).
pub const NAME: &str = "fuzz.stx";

/// What comes before the fuzzed `BUMP` body in the texture target.
pub const TEXTURE_PREFIX: &str = "param fact: real := 1 'relief';\n\
param rep: real := 2 'repetitions';\n\
function bump(x, y, z: real): real;\n";

/// What comes after it: one figure with a texture space, every texture flag on, one image.
pub const TEXTURE_SUFFIX: &str = "\n\
var fuzz_f: fig;\n\
begin\n\
  fuzz_f := sphere(40, 8, 6);\n\
  putnamefig(fuzz_f, 'VASE');\n\
  init_text(fuzz_f, -40, 40, -40, 40, -40, 40);\n\
  settexture(true);\n\
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);\n\
  draw fuzz_f;\n\
  image;\n\
end.\n";

/// The project's `shaders-cpu/` (for `uses`), found from whichever crate includes this file.
fn shaders_dir() -> Option<PathBuf> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    [here.join("shaders-cpu"), here.join("../shaders-cpu")]
        .into_iter()
        .find(|p| p.is_dir())
}

/// Options with small loop limits.
pub fn options() -> Options {
    Options {
        shaders_dir: shaders_dir(),
        script_iteration_limit: 20_000,
        texture_iteration_limit: 1_000,
        ..Options::default()
    }
}

pub use soltex_syntax::diag::is_located;

fn check_failure(f: &Failure) -> Result<(), String> {
    if f.rendered.contains("panicked") || f.rendered.contains("internal error") {
        return Err(format!("internal error:\n{}", f.rendered));
    }
    if f.kind == ErrorKind::Scene && !is_located(&f.rendered) {
        return Err(format!(
            "scene error without file:line:col:\n{}",
            f.rendered
        ));
    }
    Ok(())
}

/// Target 1: the bytes as a whole scene file, checked and run.
pub fn parse_check_run(data: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(data);
    let opts = options();
    let program = match Program::load_source(NAME, &text, &opts) {
        Ok(p) => p,
        Err(f) => return check_failure(&f),
    };
    let _ = program.params();
    // Every image and every line dropped (target 1).
    match program.run(&opts, &mut Collect::new(0)) {
        Ok(_) => Ok(()),
        Err(f) => check_failure(&f),
    }
}

/// Texture coordinates the functions are evaluated at: corners, centre and a spread, eleven of
/// them so that a batch of eight and a partial tail are both exercised.
fn points() -> Vec<Vec3> {
    let mut v = vec![
        Vec3::ZERO,
        Vec3::ONE,
        Vec3::splat(0.5),
        Vec3::new(1.0, 0.0, 0.25),
    ];
    for i in 0..7 {
        let f = i as f32 / 7.0;
        v.push(Vec3::new(f, (f * 3.0).fract(), 1.0 - f));
    }
    v
}

/// Calls every texture function of `t` on the sample points; a fault must be located (in
/// `sources`, the program's). Returns each call's fault (to compare interpreter and compiled
/// code).
fn exercise(
    t: &dyn TextureFns,
    figures: usize,
    sources: &soltex_syntax::SourceMap,
    what: &str,
) -> Result<Vec<Option<soltex_scene::TexFault>>, String> {
    let pts = points();
    let mut faults = Vec::new();
    let mut located = |r: Result<(), soltex_scene::TexFault>, which: &str| match r {
        Err(e) => {
            let shown = soltex_syntax::diag::render(sources, e.diagnostic(), false);
            if !is_located(&shown) {
                return Err(format!(
                    "{what} {which} fault without file:line:col:\n{shown}"
                ));
            }
            faults.push(Some(e));
            Ok(())
        }
        Ok(()) => {
            faults.push(None);
            Ok(())
        }
    };
    for fig in 0..figures {
        if t.has_bump(fig) {
            let mut out = vec![0.0f32; pts.len()];
            located(t.bump(fig, &pts, &mut out), "bump")?;
        }
        if t.has_modcoul() {
            let mut io: Vec<ModCoulIo> = pts
                .iter()
                .map(|&p| ModCoulIo {
                    old_coord: p,
                    coord: p * 80.0 - Vec3::splat(40.0),
                    normal: Vec3::Y,
                    color: Vec3::new(0.8, 0.5, 0.2),
                    w: 0.5,
                    n: 30.0,
                    tmin: 0.1,
                    tmax: 0.9,
                    m: 2.0,
                    trans: false,
                })
                .collect();
            located(t.modifcoul(fig, &mut io), "modifcoul")?;
        }
    }
    if t.has_fog() {
        let mut colors = vec![Vec3::splat(0.5); pts.len()];
        let world: Vec<Vec3> = pts.iter().map(|&p| p * 100.0).collect();
        located(
            t.fog(Vec3::new(0.0, 0.0, -300.0), &world, &mut colors),
            "fog",
        )?;
    }
    Ok(faults)
}

/// Target 2: the bytes as the rest of a `BUMP` function (locals, body, more routines) inside a
/// fixed scene; the texture functions of the captured scene are then evaluated.
pub fn texture_compiler(data: &[u8]) -> Result<(), String> {
    let body = String::from_utf8_lossy(data);
    let text = format!("{TEXTURE_PREFIX}{body}{TEXTURE_SUFFIX}");
    let opts = options();
    let program = match Program::load_source(NAME, &text, &opts) {
        Ok(p) => p,
        Err(f) => return check_failure(&f),
    };
    // The first few scenes (target 2).
    let mut host = Collect::new(2);
    if let Err(f) = program.run(&opts, &mut host) {
        check_failure(&f)?;
    }
    for (i, scene) in host.scenes.iter().enumerate() {
        let Some(t) = host.interpreted(i, &opts.budget) else {
            continue;
        };
        let sources = &t.program().sources;
        let _interpreted = exercise(&t, scene.figures.len(), sources, "interpreted")?;
        // The compiled code (run as the renderer runs it, with the interpreter as reference)
        // faults exactly where the interpreter does, with the same message.
        #[cfg(feature = "shade")]
        if let Ok(c) = soltex_shade::compile_with_reference(&t) {
            let compiled = exercise(&c, scene.figures.len(), sources, "compiled")?;
            if compiled != _interpreted {
                return Err(format!(
                    "faults differ:\ninterpreted {_interpreted:#?}\ncompiled {compiled:#?}"
                ));
            }
        }
    }
    Ok(())
}

/// Target 3: the bytes as a model file, parsed as OBJ and as glTF with nothing readable.
pub fn model_loaders(data: &[u8]) -> Result<(), String> {
    use soltex_mesh::load::{Format, parse_model};
    let nothing = soltex_sandbox::Sandbox::new(Vec::<PathBuf>::new());
    for (name, format) in [("fuzz.obj", Format::Obj), ("fuzz.glb", Format::Gltf)] {
        let path = std::path::Path::new(name);
        match parse_model(path, format, data, &nothing) {
            Ok(mesh) => {
                if let Err(e) = mesh.validate() {
                    return Err(format!("{name}: a loaded mesh fails validation: {e}"));
                }
            }
            Err(e) => {
                let msg = e.to_string();
                if !msg.contains(name) {
                    return Err(format!(
                        "{name}: an error that does not name the model: {msg}"
                    ));
                }
                if msg.contains("failed on this file") {
                    return Err(format!("{name}: the glTF reader panicked: {msg}"));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_run() {
        assert_eq!(parse_check_run(b"begin writeln(1 / 0); end."), Ok(()));
        assert_eq!(texture_compiler(b"begin bump := 1 / (x - x); end;"), Ok(()));
        assert_eq!(
            texture_compiler(b"begin bump := sin(x * fact); end;"),
            Ok(())
        );
    }
}

/// The kept corpus replayed with crate shade in the loop (`cd fuzz && cargo test`); the root
/// test `tests/fuzz_corpus.rs` replays it without shade.
#[cfg(all(test, feature = "shade"))]
mod replay_with_shade {
    fn replay(target: &str, run: fn(&[u8]) -> Result<(), String>) {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fuzz-corpus")
            .join(target);
        let mut failures = Vec::new();
        for e in std::fs::read_dir(&dir).expect("corpus folder").flatten() {
            let data = std::fs::read(e.path()).expect("corpus file");
            if let Err(why) = run(&data) {
                failures.push(format!("{}: {why}", e.path().display()));
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    }

    #[test]
    fn texture_compiler_corpus() {
        replay("texture_compiler", super::texture_compiler);
    }

    #[test]
    fn parse_check_run_corpus() {
        replay("parse_check_run", super::parse_check_run);
    }
}

// ----- target `diagnostics` ---------------------------------------------------------------

use soltex_syntax::diag::{MAX_MESSAGE, MAX_SHOWN, MAX_WORD, needs_escape};

/// Longest line a rendered report may have, in characters: a header with its location and
/// message, or a caret line with its label (the source-line window is far shorter).
pub const DIAG_LINE_LIMIT: usize = MAX_MESSAGE + 2 * MAX_WORD + 300;
/// Most lines one rendered diagnostic may have (header, four per label, notes).
pub const DIAG_LINES_EACH: usize = 24;

/// The invariants of a rendered report: no raw control or bidi character (a newline ends a
/// line, a tab is kept only in quoted source lines), every line at most [`DIAG_LINE_LIMIT`]
/// characters, at most [`MAX_SHOWN`] headers and a size bounded by that count.
pub fn check_bounded(what: &str, text: &str) -> Result<(), String> {
    let shown = || {
        text.chars()
            .take(2000)
            .collect::<String>()
            .escape_debug()
            .to_string()
    };
    if let Some(c) = text
        .chars()
        .find(|&c| needs_escape(c) && c != '\n' && c != '\t')
    {
        return Err(format!(
            "{what}: raw U+{:04X} in the report:\n{}",
            c as u32,
            shown()
        ));
    }
    if let Some(l) = text.lines().find(|l| l.chars().count() > DIAG_LINE_LIMIT) {
        return Err(format!(
            "{what}: a line of {} characters (limit {DIAG_LINE_LIMIT}):\n{}",
            l.chars().count(),
            shown()
        ));
    }
    // A diagnostic's first line starts with the scene's name (or "error:" when unlocated);
    // every other line of a report starts with a blank, a gutter or the `…` summary.
    let headers = text
        .lines()
        .filter(|l| {
            l.starts_with(&format!("{NAME}:"))
                || l.starts_with("error:")
                || l.starts_with("warning:")
        })
        .count();
    if headers > MAX_SHOWN {
        return Err(format!(
            "{what}: {headers} diagnostics shown (cap {MAX_SHOWN})"
        ));
    }
    let lines = text.lines().count();
    if lines > (MAX_SHOWN + 1) * DIAG_LINES_EACH {
        return Err(format!("{what}: {lines} lines"));
    }
    Ok(())
}

/// Target 3: the bytes as a scene, loaded and checked (no run); every rendered report must be
/// bounded and escaped ([`check_bounded`]). Then the renderer itself on the same text, with a
/// diagnostic whose span, message, label and note are cut from the input (user text as a
/// message may hold anything).
pub fn diagnostics(data: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(data);
    let opts = options();
    match Program::load_source(NAME, &text, &opts) {
        Ok(p) => {
            for w in p.warnings() {
                check_bounded("warning", w)?;
            }
            check_bounded("warnings", &p.warnings().concat())?;
        }
        Err(f) => {
            check_failure(&f)?;
            check_bounded("load", &f.rendered)?;
        }
    }
    let mut map = soltex_syntax::SourceMap::new();
    let id = map.add(NAME, text.as_ref());
    let src = map.get(id).text.clone();
    let (_, diags) = soltex_syntax::parse(id, &src);
    check_bounded(
        "parse",
        &soltex_syntax::diag::render_all(&map, &diags, false),
    )?;
    // A diagnostic made of the input: span from the first bytes, texts from the rest.
    let b = |i: usize| data.get(i).copied().unwrap_or(0) as usize;
    let len = src.len().max(1);
    let start = (b(0) << 8 | b(1)) * len / 65536;
    let end = start + (b(2) << 8 | b(3)) * len / 65536;
    let piece = |from: usize| {
        let from = (from % len).min(src.len());
        let from = (0..=from)
            .rev()
            .find(|&i| src.is_char_boundary(i))
            .unwrap_or(0);
        let to = (from + 5000).min(src.len());
        let to = (to..=src.len())
            .find(|&i| src.is_char_boundary(i))
            .unwrap_or(src.len());
        &src[from..to]
    };
    let d = soltex_syntax::Diagnostic::error(
        piece(b(4) * 31),
        soltex_syntax::Span::new(id, start, end),
    )
    .with_primary_text(piece(b(5) * 57))
    .with_label(
        soltex_syntax::Span::new(id, end, end + b(6)),
        piece(b(7) * 13),
    )
    .with_note(piece(b(8) * 7));
    check_bounded("render", &soltex_syntax::diag::render(&map, &d, false))?;
    check_bounded(
        "render_all",
        &soltex_syntax::diag::render_all(&map, &vec![d; b(9) % 64], false),
    )
}

#[cfg(test)]
mod diagnostics_tests {
    use super::*;

    #[test]
    fn hostile_seeds_are_bounded() {
        for seed in [
            "begin \u{202e}x := 1\u{1b}[2J; end.".to_string(),
            format!("begin {} := 1 end.", "a".repeat(100_000)),
            "x := := 1;\n".repeat(5000),
            "(".repeat(10_000),
            format!("uses '{}';", "\u{2066}".repeat(10_000)),
        ] {
            assert_eq!(diagnostics(seed.as_bytes()), Ok(()));
        }
    }

    #[test]
    fn the_checks_can_fail() {
        assert!(check_bounded("t", "a\u{202e}b").is_err());
        assert!(check_bounded("t", "a\u{1b}b").is_err());
        assert!(check_bounded("t", &"x".repeat(DIAG_LINE_LIMIT + 1)).is_err());
        let many = format!("{NAME}:1:1: error: m\n").repeat(MAX_SHOWN + 1);
        assert!(check_bounded("t", &many).is_err());
        assert!(check_bounded("t", &"  | x: error: y\n".repeat(MAX_SHOWN + 1)).is_ok());
        assert!(check_bounded("t", "f:1:1: error: m\n  |\n1 | \tx\n  | \t^\n").is_ok());
    }
}
