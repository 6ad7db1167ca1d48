//! Tests of the whole script stage on real scene text: checking, interpreting, building
//! scenes, `--set`, modules and the interpreted texture functions.
//!
//! The shared helpers (a recording [`Host`], `run`, `err`, files in a temporary folder) live
//! here; the tests, by subject: [`lang`] (statements, expressions, limits, messages), [`scene`]
//! (building scenes, modules, params), [`texfns`] (texture functions checked and
//! interpreted), [`ports`] (the report's programs) and [`no_panic`] (generated programs).

mod lang;
mod no_panic;
mod ports;
mod scene;
mod texfns;

use crate::*;
use soltex_scene::{ModCoulIo, TexFault, TextureFns};

#[derive(Default)]
struct Mock {
    scenes: Vec<Scene>,
    programs: Vec<Option<Arc<TextureProgram>>>,
    frames: Vec<u32>,
    lines: Vec<String>,
}

impl Mock {
    /// Image `i`'s texture functions, interpreted.
    fn tex(&self, i: usize) -> Option<InterpretedTextures> {
        let p = self.programs.get(i)?.clone()?;
        Some(InterpretedTextures::new(p, Arc::new(Budget::unlimited())))
    }

    /// The name of the routine bound as figure `fig`'s height function in image `i`.
    fn bump_name(&self, i: usize, fig: usize) -> Option<String> {
        let p = self.programs.get(i)?.as_ref()?;
        let b = p.figures.get(fig)?.bump.as_ref()?;
        Some(p.hir.routines[b.routine as usize].name.clone())
    }

    /// A fault of image 0's texture functions as it is shown.
    fn shown(&self, e: &TexFault) -> String {
        let p = self.programs[0].as_ref().unwrap();
        soltex_syntax::diag::render(&p.sources, e.diagnostic(), false)
    }
}

impl Host for Mock {
    fn image(&mut self, image: Image, frame: u32) -> Result<(), HostError> {
        self.scenes.push(image.scene);
        self.programs.push(image.textures);
        self.frames.push(frame);
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        self.lines.push(line.to_string());
    }
}

fn run_with(src: &str, opts: &Options) -> Result<Mock, Failure> {
    let p = Program::load_source("test.stx", src, opts)?;
    let mut m = Mock::default();
    p.run(opts, &mut m)?;
    Ok(m)
}

fn run(src: &str) -> Mock {
    match run_with(src, &Options::default()) {
        Ok(m) => m,
        Err(f) => panic!("unexpected failure:\n{}", f.rendered),
    }
}

fn out(src: &str) -> Vec<String> {
    run(src).lines
}

fn fails(src: &str) -> Failure {
    match run_with(src, &Options::default()) {
        Ok(m) => panic!("expected a failure, got output {:?}", m.lines),
        Err(f) => f,
    }
}

fn err(src: &str) -> String {
    fails(src).rendered
}

/// A fresh directory under the target dir for file-based tests.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("soltex-script-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

fn run_file(path: &Path, opts: &Options) -> Result<Mock, Failure> {
    let p = Program::load(path, opts)?;
    let mut m = Mock::default();
    p.run(opts, &mut m)?;
    Ok(m)
}
