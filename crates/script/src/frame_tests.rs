//! Tests of [`Host::frame`]: a host that skips frames gets only the scenes it asked for, with
//! their true frame numbers and the same contents as in a full run; `Take::Stop` ends the run
//! successfully there; every file `load` read is reported, in order, before the frames after it.

use crate::*;

/// Takes the frames in `want`, stops at `stop`; records what it was told.
struct Picky {
    want: Vec<u32>,
    stop: Option<u32>,
    asked: Vec<(u32, u32, usize)>,
    got: Vec<(u32, Scene)>,
    lines: Vec<String>,
}

impl Picky {
    fn new(want: &[u32], stop: Option<u32>) -> Picky {
        Picky {
            want: want.to_vec(),
            stop,
            asked: Vec::new(),
            got: Vec::new(),
            lines: Vec::new(),
        }
    }
}

impl Host for Picky {
    fn frame(&mut self, info: &FrameInfo) -> Take {
        self.asked
            .push((info.frame, info.settings.width, info.models.len()));
        if self.stop == Some(info.frame) {
            Take::Stop
        } else if self.want.contains(&info.frame) {
            Take::Scene
        } else {
            Take::Skip
        }
    }
    fn image(&mut self, image: Image, frame: u32) -> Result<(), HostError> {
        self.got.push((frame, image.scene));
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        self.lines.push(line.to_string());
    }
}

/// Five frames of a moving sphere at a growing resolution; a model is loaded before frame 3.
fn scene_dir(test: &str) -> std::path::PathBuf {
    let dir =
        std::env::temp_dir().join(format!("soltex-frame-tests-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("tri.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    std::fs::write(
        dir.join("s.stx"),
        "var f, t: fig; i: integer;
begin
  f := sphere(10, 8, 6);
  for i := 1 to 5 do begin
    resolution(10 * i, 10);
    if i = 3 then t := load('tri.obj');
    clearmonitor;
    draw f;
    image;
    writeln('after ', i);
    translate(f, <<1, 0, 0>>);
  end;
end.",
    )
    .unwrap();
    dir
}

fn run(test: &str, host: &mut Picky) -> RunSummary {
    let dir = scene_dir(test);
    let opts = Options::default();
    let p = Program::load(&dir.join("s.stx"), &opts).unwrap();
    p.run(&opts, host).unwrap()
}

#[test]
fn skipped_frames_build_no_scene_and_the_rest_are_unchanged() {
    let mut all = Picky::new(&[1, 2, 3, 4, 5], None);
    assert_eq!(run("skip-all", &mut all).frames, 5);
    let mut some = Picky::new(&[2, 5], None);
    assert_eq!(run("skip-some", &mut some).frames, 5);
    let frames: Vec<u32> = some.got.iter().map(|(f, _)| *f).collect();
    assert_eq!(frames, [2, 5]);
    for (f, scene) in &some.got {
        let whole = &all.got[*f as usize - 1].1;
        assert_eq!(scene.settings, whole.settings);
        assert_eq!(
            scene.figures[0].mesh.positions,
            whole.figures[0].mesh.positions
        );
    }
    // Every frame was asked about, with its own settings, and the model counted from frame 3.
    let widths: Vec<(u32, u32, usize)> =
        (1..=5).map(|i| (i, 10 * i, usize::from(i >= 3))).collect();
    assert_eq!(some.asked, widths);
    assert_eq!(some.lines.len(), 5, "the script ran through every frame");
}

#[test]
fn stop_ends_the_run_there_successfully() {
    let mut h = Picky::new(&[1, 2], Some(3));
    let summary = run("stop", &mut h);
    assert_eq!(summary.frames, 3);
    assert_eq!(h.got.len(), 2);
    assert_eq!(
        h.lines,
        ["after 1", "after 2"],
        "nothing after frame 3's image runs"
    );
}

#[test]
fn every_file_load_reads_is_digested() {
    let dir = scene_dir("digest");
    let bytes = std::fs::read(dir.join("tri.obj")).unwrap();
    // The digest is of the file's bytes (checked by a host that keeps them).
    struct Keep(Vec<FileDigest>);
    impl Host for Keep {
        fn frame(&mut self, info: &FrameInfo) -> Take {
            self.0 = info.models.to_vec();
            Take::Skip
        }
        fn image(&mut self, _: Image, _: u32) -> Result<(), HostError> {
            Ok(())
        }
        fn writeln(&mut self, _: &str) {}
    }
    let opts = Options::default();
    let p = Program::load(&dir.join("s.stx"), &opts).unwrap();
    let mut k = Keep(Vec::new());
    p.run(&opts, &mut k).unwrap();
    assert_eq!(k.0, [file_digest(&bytes)]);
    assert_ne!(file_digest(&bytes), file_digest(b"v 0 0 0\n"));
}
