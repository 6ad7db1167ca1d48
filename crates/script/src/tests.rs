//! Tests of the whole script stage on real scene text: checking, interpreting, building
//! scenes, `--set`, modules and the interpreted texture functions.

use crate::*;
use soltex_scene::ModCoulIo;

#[derive(Default)]
struct Mock {
    scenes: Vec<Scene>,
    frames: Vec<u32>,
    lines: Vec<String>,
}

impl Host for Mock {
    fn image(&mut self, scene: Scene, frame: u32) -> Result<(), HostError> {
        self.scenes.push(scene);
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

#[test]
fn writeln_and_arithmetic() {
    assert_eq!(
        out("writeln(1 + 2 * 3, ' ', 7 div 2, ' ', 7 mod 3, ' ', 1 / 4);"),
        vec!["7 3 1 0.25"]
    );
    assert_eq!(out("writeln(<<1, 2>> + <<0, 0, 3>>);"), vec!["<<1, 2, 3>>"]);
    assert_eq!(out("write('a'); write('b'); writeln('c');"), vec!["abc"]);
}
