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

/// Calls every texture function of `t` on the sample points; a fault must be located.
fn exercise(t: &dyn TextureFns, figures: usize, what: &str) -> Result<(), String> {
    let pts = points();
    let located = |r: Result<(), soltex_scene::TexFault>, which: &str| match r {
        Err(e) if !is_located(&e.0) => {
            Err(format!("{what} {which} fault without file:line:col:\n{e}"))
        }
        _ => Ok(()),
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
    Ok(())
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
    for scene in &host.scenes {
        let Some(t) = &scene.textures else { continue };
        exercise(t.as_ref(), scene.figures.len(), "interpreted")?;
        #[cfg(feature = "shade")]
        if let Ok(c) = soltex_shade::compile(t.as_ref()) {
            exercise(&c, scene.figures.len(), "compiled")?;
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
