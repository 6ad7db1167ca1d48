//! The render-farm command line (issue #13) through the real binary: `#` naming, `--frames`,
//! `--tiles`/`--tile`/`--region`, `--shard`, `--skip-existing`, `--progress openjd`,
//! `stitch`, `frames` and `batch --shard`; every split of a job must give the bytes of one
//! process rendering it whole.

mod util;

use std::collections::BTreeMap;
use std::path::Path;
use util::{Dir, repo};

#[test]
fn the_orange_turn_animation_has_48_frames() {
    let d = Dir::new("farm-orange");
    let scene = repo("scenes/anim/orange-turn.stx");
    let r = d.soltex(&["frames"]).arg(&scene).arg("--count").ok();
    assert_eq!(r.stdout, "48\n");
}

/// Six frames of a turning, striped sphere with a param (`hue`) and dithering optional.
const ANIM: &str = "
param hue: real := 150 'hue';
param dither: integer := 0 'afftype';
var f: fig; i: integer;
begin
  f := sphere(40, 24, 16);
  putcolor(f, hue, 0.5, 0.8);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  diffuse(<<0.2, 0.2, 0.2>>);
  bckcolor(0, 0.75, 1);
  afftype(dither);
  for i := 1 to 6 do begin
    clearmonitor;
    draw f;
    image;
    rotate(f, <<0, 0, 0>>, 25, <<0.3, 1, 0>>);
    translate(f, <<4, 0, 0>>);
  end;
end.
";

const SIZE: &str = "37x23";

fn anim(d: &Dir) {
    d.write("anim.stx", ANIM);
}

/// Every file under `dir` (recursively, relative names) with its bytes.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    fn walk(base: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    if dir.is_dir() {
        walk(dir, dir, &mut out);
    }
    out
}

fn render(d: &Dir, out: &str, extra: &[&str]) -> util::Run {
    let mut args = vec!["render", "anim.stx", "-o", out, "--size", SIZE, "-q"];
    args.extend_from_slice(extra);
    d.soltex(&args).run()
}

#[test]
fn hash_runs_name_frames_and_frames_past_the_end_are_usage_errors() {
    let d = Dir::new("farm-hash");
    anim(&d);
    std::fs::create_dir_all(d.join("out")).unwrap();
    let r = render(&d, "out/f-###.png", &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let names: Vec<String> = tree(&d.join("out")).into_keys().collect();
    assert_eq!(
        names,
        [
            "f-001.png",
            "f-002.png",
            "f-003.png",
            "f-004.png",
            "f-005.png",
            "f-006.png"
        ]
    );
    // Without `#`, today's naming.
    render(&d, "plain.png", &["--frames", "1-2"]);
    assert!(d.join("plain.png").is_file() && d.join("plain-0002.png").is_file());
    // Past the end: exit 2 (the folder exists: a missing one is exit 1). The script runs
    // once, so the frame past the end is found when it ends: the frames before it are
    // written, whole, with the bytes of the whole render.
    std::fs::create_dir_all(d.join("past")).unwrap();
    let r = d
        .soltex(&[
            "render",
            "anim.stx",
            "-o",
            "past/f-####.png",
            "--frames",
            "5-7",
            "--size",
            SIZE,
        ])
        .fails_with(2);
    assert!(
        r.stderr.contains("frame 7") && r.stderr.contains("6 frames"),
        "{}",
        r.stderr
    );
    let past = tree(&d.join("past"));
    assert_eq!(
        past.keys().collect::<Vec<_>>(),
        ["f-0005.png", "f-0006.png"]
    );
    let whole = tree(&d.join("out"));
    assert_eq!(past["f-0005.png"], whole["f-005.png"]);
    std::fs::remove_dir_all(d.join("past")).unwrap();
    std::fs::create_dir_all(d.join("past")).unwrap();
    d.soltex(&[
        "render",
        "anim.stx",
        "-o",
        "past/f-####.png",
        "--frames",
        "7",
    ])
    .fails_with(2);
    assert!(tree(&d.join("past")).is_empty());
    // A scene without `image` is a scene error, also when only sharded or counted.
    d.write("none.stx", "begin end.");
    for extra in [
        ["--shard", "1/2"],
        ["--progress", "openjd"],
        ["--frames", "1"],
    ] {
        let mut a = vec!["render", "none.stx", "-o", "past/n.png"];
        a.extend_from_slice(&extra);
        d.soltex(&a).fails_with(2);
    }
    // A bad spec is a usage error before anything runs.
    for bad in ["0", "3-1", "1,,2", "x"] {
        d.soltex(&["render", "anim.stx", "-o", "past/f.png", "--frames", bad])
            .fails_with(2);
    }
    assert!(tree(&d.join("past")).is_empty());
}

#[test]
fn frames_rendered_alone_equal_frames_rendered_in_sequence() {
    let d = Dir::new("farm-alone");
    anim(&d);
    for dir in ["seq", "alone", "step"] {
        std::fs::create_dir_all(d.join(dir)).unwrap();
    }
    assert_eq!(render(&d, "seq/f-####.png", &["--set", "dither=4"]).code, 0);
    for f in 1..=6 {
        let r = render(
            &d,
            "alone/f-####.png",
            &["--set", "dither=4", "--frames", &f.to_string()],
        );
        assert_eq!(r.code, 0, "{}", r.stderr);
    }
    let seq = tree(&d.join("seq"));
    assert_eq!(seq.len(), 6);
    assert_eq!(seq, tree(&d.join("alone")), "byte for byte");
    render(
        &d,
        "step/f-####.png",
        &["--set", "dither=4", "--frames", "2-6:2"],
    );
    let step = tree(&d.join("step"));
    assert_eq!(
        step.keys().collect::<Vec<_>>(),
        ["f-0002.png", "f-0004.png", "f-0006.png"]
    );
    for (k, v) in &step {
        assert_eq!(v, &seq[k], "{k}");
    }
    // The frames differ from each other (the test would be empty otherwise).
    assert_ne!(seq["f-0001.png"], seq["f-0002.png"]);
}

#[test]
fn shards_cover_every_unit_exactly_once() {
    let d = Dir::new("farm-shards");
    anim(&d);
    std::fs::create_dir_all(d.join("all")).unwrap();
    // 6 frames × 2 tiles = 12 units.
    assert_eq!(render(&d, "all/f-##.png", &["--tiles", "2"]).code, 0);
    let all = tree(&d.join("all"));
    assert_eq!(all.len(), 12);
    for n in 1..=7usize {
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        let mut sizes = Vec::new();
        for k in 1..=n {
            let sub = format!("n{n}-k{k}");
            std::fs::create_dir_all(d.join(&sub)).unwrap();
            let shard = format!("{k}/{n}");
            let r = render(
                &d,
                &format!("{sub}/f-##.png"),
                &["--tiles", "2", "--shard", &shard],
            );
            assert_eq!(r.code, 0, "{shard}: {}", r.stderr);
            let got = tree(&d.join(&sub));
            sizes.push(got.len());
            for (name, bytes) in got {
                assert_eq!(bytes, all[&name], "shard {shard}: {name}");
                *seen.entry(name).or_default() += 1;
            }
        }
        assert_eq!(seen.len(), 12, "N = {n}: {seen:?}");
        assert!(seen.values().all(|&c| c == 1), "N = {n}: {seen:?}");
        let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        assert!(hi - lo <= 1, "N = {n} unbalanced: {sizes:?}");
    }
    // More shards than units: the empty ones exit 0 and write nothing.
    std::fs::create_dir_all(d.join("empty")).unwrap();
    let r = render(
        &d,
        "empty/f-##.png",
        &["--tiles", "2", "--shard", "1/13", "--progress", "openjd"],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(tree(&d.join("empty")).is_empty());
    assert!(
        r.stdout.contains("openjd_status: nothing to do"),
        "{}",
        r.stdout
    );
    for bad in ["0/3", "4/3", "1", "a/b"] {
        d.soltex(&["render", "anim.stx", "-o", "empty/f.png", "--shard", bad])
            .fails_with(2);
    }
}

fn rendered_frames(stdout: &str) -> Vec<String> {
    stdout
        .lines()
        .filter(|l| l.starts_with("openjd_status: frame") && l.contains(": rendering"))
        .map(|l| l.split(':').nth(1).unwrap().trim().to_string())
        .collect()
}

#[test]
fn skip_existing_rerenders_exactly_what_is_missing_or_stale() {
    let d = Dir::new("farm-skip");
    anim(&d);
    std::fs::create_dir_all(d.join("o")).unwrap();
    let run = |extra: &[&str]| {
        let mut a = vec!["--skip-existing", "--progress", "openjd"];
        a.extend_from_slice(extra);
        let r = render(&d, "o/f-####.png", &a);
        assert_eq!(r.code, 0, "{}", r.stderr);
        r
    };
    let r = run(&[]);
    assert_eq!(rendered_frames(&r.stdout).len(), 6, "{}", r.stdout);
    assert!(r.stdout.contains("openjd_progress: 100.0"), "{}", r.stdout);
    let first = tree(&d.join("o"));
    // All there: nothing renders, exit 0.
    let r = run(&[]);
    assert!(rendered_frames(&r.stdout).is_empty(), "{}", r.stdout);
    assert_eq!(r.stdout.matches("is up to date").count(), 6);
    // One missing, one foreign file (no metadata): exactly those two.
    std::fs::remove_file(d.join("o/f-0003.png")).unwrap();
    std::fs::write(d.join("o/f-0005.png"), b"not a png").unwrap();
    let r = run(&[]);
    assert_eq!(rendered_frames(&r.stdout), ["frame 3", "frame 5"]);
    assert_eq!(tree(&d.join("o")), first);
    // A param changed with --set: every frame is stale.
    let r = run(&["--set", "hue=30"]);
    assert_eq!(rendered_frames(&r.stdout).len(), 6);
    // ... and back (the files now carry the other fingerprint).
    let r = run(&[]);
    assert_eq!(rendered_frames(&r.stdout).len(), 6);
    assert_eq!(tree(&d.join("o")), first);
    // The scene's own param default edited: stale again.
    d.write("anim.stx", &ANIM.replace(":= 150", ":= 151"));
    let r = run(&["--frames", "2"]);
    assert_eq!(rendered_frames(&r.stdout), ["frame 2"]);
    // A pixel flag (here --depth) is part of the fingerprint too.
    let r = run(&["--frames", "2", "--depth", "16"]);
    assert_eq!(rendered_frames(&r.stdout), ["frame 2"]);
    // Tiles: a tile is done when it exists, or when its frame is already stitched.
    std::fs::create_dir_all(d.join("t")).unwrap();
    let tiles = |extra: &[&str]| {
        let mut a = vec!["--skip-existing", "--progress", "openjd", "--tiles", "2"];
        a.extend_from_slice(extra);
        let r = render(&d, "t/f-#.png", &a);
        assert_eq!(r.code, 0, "{}", r.stderr);
        rendered_frames(&r.stdout).len()
    };
    assert_eq!(
        tiles(&["--frames", "1-2"]),
        2,
        "one render per frame, both tiles"
    );
    assert_eq!(tiles(&["--frames", "1-2"]), 0);
    std::fs::remove_file(d.join("t/f-2.tile-2-of-2.png")).unwrap();
    assert_eq!(tiles(&["--frames", "1-2", "--tile", "2"]), 1);
    d.soltex(&[
        "stitch",
        "anim.stx",
        "-o",
        "t/f-#.png",
        "--size",
        SIZE,
        "--tiles",
        "2",
        "--frames",
        "1",
        "--remove-tiles",
    ])
    .ok();
    assert!(!d.join("t/f-1.tile-1-of-2.png").exists());
    assert_eq!(
        tiles(&["--frames", "1"]),
        0,
        "frame 1 is stitched: its tiles are done"
    );
}

/// Renders `anim.stx` whole and tiled into `whole/` and `tiles/`, stitches, compares bytes.
fn stitch_equals_whole(name: &str, out: &str, extra: &[&str], grids: &[&str]) {
    stitch_equals_whole_at(name, SIZE, out, extra, grids)
}

fn stitch_equals_whole_at(name: &str, size: &str, out: &str, extra: &[&str], grids: &[&str]) {
    let d = Dir::new(name);
    anim(&d);
    let render = |d: &Dir, out: &str, extra: &[&str]| {
        let mut args = vec!["render", "anim.stx", "-o", out, "--size", size, "-q"];
        args.extend_from_slice(extra);
        d.soltex(&args).run()
    };
    std::fs::create_dir_all(d.join("whole")).unwrap();
    let whole_out = format!("whole/{out}");
    assert_eq!(render(&d, &whole_out, extra).code, 0);
    let whole = tree(&d.join("whole"));
    assert_eq!(whole.len(), 6);
    for grid in grids {
        let dir = format!("tiles-{grid}");
        std::fs::create_dir_all(d.join(&dir)).unwrap();
        let tiled_out = format!("{dir}/{out}");
        let mut a = vec!["--tiles", grid];
        a.extend_from_slice(extra);
        let r = render(&d, &tiled_out, &a);
        assert_eq!(r.code, 0, "{}", r.stderr);
        let mut args = vec![
            "stitch",
            "anim.stx",
            "-o",
            &tiled_out,
            "--size",
            size,
            "--tiles",
            grid,
            "--remove-tiles",
        ];
        args.extend_from_slice(extra);
        let r = d.soltex(&args).run();
        assert_eq!(r.code, 0, "{grid}: {}", r.stderr);
        assert_eq!(tree(&d.join(&dir)), whole, "grid {grid} {extra:?}");
    }
}

#[test]
fn stitched_png8_equals_the_whole_frame() {
    stitch_equals_whole(
        "farm-st8",
        "f-####.png",
        &["--set", "dither=3"],
        &["1", "4", "3x2"],
    );
}

#[test]
fn stitched_png16_equals_the_whole_frame() {
    stitch_equals_whole(
        "farm-st16",
        "f-####.png",
        &["--depth", "16", "--png-compression", "best"],
        &["2x3", "5"],
    );
}

#[test]
fn stitched_exr_with_aovs_equals_the_whole_frame() {
    stitch_equals_whole(
        "farm-exr",
        "f-####.exr",
        &["--aov", "depth,normal,texcoord"],
        &["3x2"],
    );
}

#[test]
fn stitched_half_exr_and_raw_png_equal_the_whole_frame() {
    // --half tiles (colour in 16 bits, the depth layer in 32) stitch to the --half whole frame
    // in every compression; --display raw tiles carry the linear gAMA/cHRM chunks as the whole.
    for c in ["zip", "piz", "rle"] {
        stitch_equals_whole(
            &format!("farm-half-{c}"),
            "f-####.exr",
            &["--half", "--aov", "depth", "--exr-compression", c],
            &["3x2"],
        );
    }
    stitch_equals_whole("farm-raw", "f-####.png", &["--display", "raw"], &["2"]);
}

#[test]
fn stitched_tall_exr_equals_the_whole_frame_across_blocks() {
    // 70 rows: tiles of 23-24 rows span EXR's 16-row blocks unevenly.
    stitch_equals_whole_at(
        "farm-exr-tall",
        "29x70",
        "f-####.exr",
        &["--aov", "position"],
        &["2x3", "7"],
    );
}

#[test]
fn stitch_refuses_missing_foreign_and_overlapping_tiles() {
    let d = Dir::new("farm-refuse");
    anim(&d);
    std::fs::create_dir_all(d.join("t")).unwrap();
    assert_eq!(
        render(&d, "t/f-#.png", &["--tiles", "2x2", "--frames", "1"]).code,
        0
    );
    let stitch = |extra: &[&str]| {
        let mut a = vec![
            "stitch",
            "anim.stx",
            "-o",
            "t/f-#.png",
            "--size",
            SIZE,
            "--tiles",
            "2x2",
            "--frames",
            "1",
        ];
        a.extend_from_slice(extra);
        d.soltex(&a)
    };
    let before = tree(&d.join("t"));
    assert_eq!(before.len(), 4);
    // Missing.
    let t3 = d.join("t/f-1.tile-3-of-4.png");
    std::fs::rename(&t3, d.join("t3.png")).unwrap();
    let r = stitch(&[]).fails_with(1);
    assert!(
        r.stderr.contains("f-1.tile-3-of-4.png: missing"),
        "{}",
        r.stderr
    );
    assert!(!d.join("t/f-1.png").exists());
    std::fs::rename(d.join("t3.png"), &t3).unwrap();
    // Foreign: a tile of another job (another --set) in its place.
    std::fs::create_dir_all(d.join("other")).unwrap();
    render(
        &d,
        "other/f-#.png",
        &["--tiles", "2x2", "--frames", "1", "--set", "hue=10"],
    );
    std::fs::copy(
        d.join("other/f-1.tile-2-of-4.png"),
        d.join("t/f-1.tile-2-of-4.png"),
    )
    .unwrap();
    let r = stitch(&[]).fails_with(1);
    assert!(
        r.stderr
            .contains("f-1.tile-2-of-4.png: rendered for another job"),
        "{}",
        r.stderr
    );
    assert!(!d.join("t/f-1.png").exists());
    // The same tiles stitch under that job's flags... but not with the others mixed in.
    let r = stitch(&["--set", "hue=10"]).fails_with(1);
    assert!(r.stderr.matches("another job").count() == 3, "{}", r.stderr);
    std::fs::write(
        d.join("t/f-1.tile-2-of-4.png"),
        &before["f-1.tile-2-of-4.png"],
    )
    .unwrap();
    // Overlapping: a region render that covers tile 1 and part of tile 2, as tile 1.
    std::fs::create_dir_all(d.join("reg")).unwrap();
    let r = render(
        &d,
        "reg/f-#.png",
        &["--region", "0,0,25,11", "--frames", "1"],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    std::fs::copy(
        d.join("reg/f-1.region-0-0-25-11.png"),
        d.join("t/f-1.tile-1-of-4.png"),
    )
    .unwrap();
    let r = stitch(&[]).fails_with(1);
    assert!(r.stderr.contains("overlap"), "{}", r.stderr);
    assert!(!d.join("t/f-1.png").exists());
    // A region that leaves pixels uncovered.
    render(
        &d,
        "reg/f-#.png",
        &["--region", "0,0,10,11", "--frames", "1"],
    );
    std::fs::copy(
        d.join("reg/f-1.region-0-0-10-11.png"),
        d.join("t/f-1.tile-1-of-4.png"),
    )
    .unwrap();
    let r = stitch(&[]).fails_with(1);
    assert!(r.stderr.contains("covered by no tile"), "{}", r.stderr);
    assert!(!d.join("t/f-1.png").exists());
    // Restored, it stitches (and keeps the tiles without --remove-tiles).
    std::fs::write(
        d.join("t/f-1.tile-1-of-4.png"),
        &before["f-1.tile-1-of-4.png"],
    )
    .unwrap();
    stitch(&[]).ok();
    assert!(d.join("t/f-1.png").is_file());
    assert_eq!(tree(&d.join("t")).len(), 5);
    // Without --tiles, stitch checks the frames of an untiled job.
    std::fs::create_dir_all(d.join("u")).unwrap();
    render(&d, "u/f-#.png", &["--frames", "1-5"]);
    let r = d
        .soltex(&["stitch", "anim.stx", "-o", "u/f-#.png", "--size", SIZE])
        .fails_with(1);
    assert!(r.stderr.contains("u/f-6.png: missing"), "{}", r.stderr);
    assert!(!r.stderr.contains("f-5.png"), "{}", r.stderr);
    render(&d, "u/f-#.png", &["--frames", "6"]);
    d.soltex(&["stitch", "anim.stx", "-o", "u/f-#.png", "--size", SIZE])
        .ok();
    // --tile past the grid, a region outside the frame: usage errors.
    d.soltex(&[
        "render", "anim.stx", "-o", "t/x.png", "--tiles", "2", "--tile", "3",
    ])
    .fails_with(2);
    d.soltex(&[
        "render", "anim.stx", "-o", "t/x.png", "--size", SIZE, "--region", "0,0,38,5",
    ])
    .fails_with(2);
    d.soltex(&[
        "render", "anim.stx", "-o", "t/x.png", "--size", SIZE, "--tiles", "1x24",
    ])
    .fails_with(2);
    assert!(!d.join("t/x.png").exists());
}

#[test]
fn frames_command_counts_chunks_and_finds_missing() {
    let d = Dir::new("farm-frames");
    anim(&d);
    let out = |args: &[&str]| {
        let mut a = vec!["frames", "anim.stx"];
        a.extend_from_slice(args);
        d.soltex(&a).ok().stdout
    };
    assert_eq!(out(&[]), "1-6\n");
    assert_eq!(out(&["--count"]), "6\n");
    assert_eq!(out(&["--chunk", "4"]), "1-4\n5-6\n");
    assert_eq!(out(&["--chunk", "2", "--frames", "1-6:2"]), "1,3\n5\n");
    std::fs::create_dir_all(d.join("o")).unwrap();
    assert_eq!(
        out(&["--missing", "-o", "o/f-##.png", "--size", SIZE]),
        "1-6\n"
    );
    render(&d, "o/f-##.png", &["--frames", "2-3,6"]);
    assert_eq!(
        out(&["--missing", "-o", "o/f-##.png", "--size", SIZE]),
        "1,4-5\n"
    );
    // Another size is another job.
    assert_eq!(
        out(&["--missing", "-o", "o/f-##.png", "--size", "20x20"]),
        "1-6\n"
    );
    render(&d, "o/f-##.png", &["--frames", "1,4-5"]);
    assert_eq!(out(&["--missing", "-o", "o/f-##.png", "--size", SIZE]), "");
    d.soltex(&["frames", "anim.stx", "--missing"]).fails_with(2);
    d.soltex(&["frames", "anim.stx", "--count", "--chunk", "2"])
        .fails_with(2);
    d.soltex(&["frames", "anim.stx", "--frames", "9"])
        .fails_with(2);
}

#[test]
fn batch_shards_and_contact_sheet_only() {
    let d = Dir::new("farm-batch");
    let scenes = d.join("scenes");
    std::fs::create_dir_all(&scenes).unwrap();
    for (i, hue) in [10, 60, 120, 200, 300].iter().enumerate() {
        let text = ANIM
            .replace(":= 150", &format!(":= {hue}"))
            .replace("for i := 1 to 6", "for i := 1 to 1");
        d.write(&format!("scenes/s{i}.stx"), &text);
    }
    let batch = |extra: &[&str]| {
        let mut a = vec!["batch", "scenes", "-o", "out", "--size", SIZE, "-q"];
        a.extend_from_slice(extra);
        d.soltex(&a).run()
    };
    for k in 1..=3 {
        let r = batch(&["--shard", &format!("{k}/3"), "--no-contact-sheet"]);
        assert_eq!(r.code, 0, "{}", r.stderr);
    }
    let out = tree(&d.join("out"));
    assert_eq!(
        out.keys().collect::<Vec<_>>(),
        ["s0.png", "s1.png", "s2.png", "s3.png", "s4.png"]
    );
    // --skip-existing leaves up-to-date outputs alone and re-renders an edited scene.
    let mtime = |n: &str| {
        std::fs::metadata(d.join("out").join(n))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before: Vec<_> = (0..5).map(|i| mtime(&format!("s{i}.png"))).collect();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let text = std::fs::read_to_string(d.join("scenes/s2.stx")).unwrap();
    d.write("scenes/s2.stx", &text.replace("0.5, 0.8", "0.4, 0.8"));
    let r = batch(&["--skip-existing", "--no-contact-sheet"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    for (i, b) in before.iter().enumerate() {
        let same = mtime(&format!("s{i}.png")) == *b;
        assert_eq!(same, i != 2, "s{i}.png");
    }
    d.write("scenes/s2.stx", &text);
    assert_eq!(batch(&["--shard", "2/3", "--no-contact-sheet"]).code, 0);
    let r = batch(&["--contact-sheet-only"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(d.join("out/contact-sheet.png").is_file());
    // The shards' frames are those of one batch.
    std::fs::create_dir_all(d.join("one")).unwrap();
    d.soltex(&["batch", "scenes", "-o", "one", "--size", SIZE, "-q"])
        .ok();
    let one = tree(&d.join("one"));
    for (k, v) in &out {
        if k != "contact-sheet.png" {
            assert_eq!(v, &one[k], "{k}");
        }
    }
}

/// A tile whose metadata reads but whose pixels do not decode fails the stitch after the
/// output has been started (the frame's first rows are already streamed into it): exit 1
/// naming the tile, no output file, no temporary, and a frame already there is left as it
/// was. PNG and EXR alike.
#[test]
fn a_tile_failing_mid_stitch_leaves_nothing_behind() {
    for ext in ["png", "exr"] {
        let d = Dir::new(&format!("farm-midway-{ext}"));
        anim(&d);
        std::fs::create_dir_all(d.join("t")).unwrap();
        let out = format!("t/f-#.{ext}");
        let tiles = ["--tiles", "2x2", "--frames", "1"];
        let r = render(&d, &out, &tiles);
        assert_eq!(r.code, 0, "{}", r.stderr);
        let stitch = || {
            let mut a = vec!["stitch", "anim.stx", "-o", &out, "--size", SIZE];
            a.extend_from_slice(&tiles);
            d.soltex(&a)
        };
        // Tile 3 (bottom left) starts half-way down: rows above it are written first.
        let t3 = d.join(&format!("t/f-1.tile-3-of-4.{ext}"));
        let good = std::fs::read(&t3).unwrap();
        let cut = if ext == "png" {
            // Keep the metadata and the first bytes of the pixel data.
            let idat = good.windows(4).position(|w| w == b"IDAT").unwrap();
            idat + 4 + 6
        } else {
            // Keep the header and offset table; lose the end of the pixel block.
            good.len() - 24
        };
        std::fs::write(&t3, &good[..cut]).unwrap();
        let before = tree(&d.join("t"));
        let r = stitch().fails_with(1);
        assert!(r.stderr.contains("f-1.tile-3-of-4"), "{ext}: {}", r.stderr);
        assert_eq!(
            tree(&d.join("t")),
            before,
            "{ext}: a stitch that failed half-way left a file"
        );
        // With a frame already there: it is kept as it was.
        std::fs::write(&t3, &good).unwrap();
        stitch().ok();
        let frame = d.join(&format!("t/f-1.{ext}"));
        let stitched = std::fs::read(&frame).unwrap();
        std::fs::write(&t3, &good[..cut]).unwrap();
        let before = tree(&d.join("t"));
        stitch().fails_with(1);
        assert_eq!(tree(&d.join("t")), before, "{ext}");
        assert_eq!(std::fs::read(&frame).unwrap(), stitched, "{ext}");
    }
}

/// A FIFO planted at a tile's name in a shared output folder: `stitch` and a resumed
/// `render --skip-existing` refuse it at once (exit 1) instead of waiting on it.
#[test]
fn a_fifo_at_a_tile_name_is_refused_not_waited_on() {
    let d = Dir::new("farm-fifo-tile");
    anim(&d);
    std::fs::create_dir_all(d.join("t")).unwrap();
    assert_eq!(
        render(&d, "t/f-#.png", &["--tiles", "2", "--frames", "1"]).code,
        0
    );
    let t2 = d.join("t/f-1.tile-2-of-2.png");
    std::fs::remove_file(&t2).unwrap();
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&t2)
            .status()
            .unwrap()
            .success()
    );
    let bounded = |args: &[&str]| {
        std::process::Command::new("timeout")
            .arg("20")
            .arg(env!("CARGO_BIN_EXE_soltex"))
            .args(args)
            .current_dir(&d.path)
            .env("NO_COLOR", "1")
            .env("SOLTEX_SHADERS", util::repo("shaders-cpu"))
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap()
    };
    let common = [
        "anim.stx",
        "-o",
        "t/f-#.png",
        "--size",
        SIZE,
        "--tiles",
        "2",
        "--frames",
        "1",
    ];
    let out = bounded(&[&["stitch"][..], &common].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("f-1.tile-2-of-2.png"), "{stderr}");
    assert!(!d.join("t/f-1.png").exists());
    let out = bounded(&[&["render"][..], &common, &["--skip-existing"]].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("f-1.tile-2-of-2.png"), "{stderr}");
}

/// Six frames; an OBJ is loaded before frame 3's `image`, a glTF with an external buffer
/// before frame 5's.
const MODELS: &str = "
var f, tri, quad: fig; i: integer;
begin
  f := sphere(30, 16, 12);
  perscam(<<0, 0, -300>>, <<0, 0, 0>>, <<0, 1, 0>>, 28);
  point(1, <<0.7, 0.7, 0.7>>, <<160, -320, 90>>);
  diffuse(<<0.2, 0.2, 0.2>>);
  for i := 1 to 6 do begin
    clearmonitor;
    draw f;
    if i = 3 then begin
      tri := load('tri.obj');
      scale(tri, <<40, 40, 40>>)
    end;
    if i = 5 then begin
      quad := load('quad.gltf');
      scale(quad, <<30, 30, 30>>)
    end;
    if i >= 3 then draw tri;
    if i >= 5 then draw quad;
    image;
    rotate(f, <<0, 0, 0>>, 25, <<0.3, 1, 0>>);
  end;
end.
";

const TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

/// The glTF quad's external buffer: positions (the last vertex at `top`), normals, indices.
fn quad_bin(top: f32) -> Vec<u8> {
    let mut b = Vec::new();
    for p in [
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
        [1.0, top, 0.0],
        [-1.0, 1.0, 0.0f32],
    ] {
        p.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
    }
    for _ in 0..4 {
        [0.0, 0.0, -1.0f32]
            .iter()
            .for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        b.extend_from_slice(&i.to_le_bytes());
    }
    b
}

const QUAD: &str = r#"{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
  "nodes": [{"mesh": 0}],
  "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "mode": 4}]}],
  "buffers": [{"byteLength": 108, "uri": "quad.bin"}],
  "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
    {"buffer": 0, "byteOffset": 48, "byteLength": 48},
    {"buffer": 0, "byteOffset": 96, "byteLength": 12}],
  "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1, -1, 0], "max": [1, 2, 0]},
    {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
    {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}]}"#;

#[test]
fn an_edited_model_makes_exactly_the_frames_that_loaded_it_stale() {
    let d = Dir::new("farm-models");
    d.write("models.stx", MODELS);
    d.write("tri.obj", TRI);
    d.write("quad.gltf", QUAD);
    d.write_bytes("quad.bin", &quad_bin(1.0));
    std::fs::create_dir_all(d.join("o")).unwrap();
    let run = |extra: &[&str]| {
        let mut a = vec![
            "render",
            "models.stx",
            "-o",
            "o/f-#.png",
            "--size",
            SIZE,
            "-q",
            "--skip-existing",
            "--progress",
            "openjd",
        ];
        a.extend_from_slice(extra);
        let r = d.soltex(&a).ok();
        rendered_frames(&r.stdout)
    };
    let missing = || {
        d.soltex(&[
            "frames",
            "models.stx",
            "--missing",
            "-o",
            "o/f-#.png",
            "--size",
            SIZE,
        ])
        .ok()
        .stdout
    };
    assert_eq!(run(&[]).len(), 6);
    let first = tree(&d.join("o"));
    assert_eq!(run(&[]), Vec::<String>::new());
    assert_eq!(missing(), "");
    // The same bytes written again: nothing is stale (contents, not times, count).
    d.write("tri.obj", TRI);
    assert_eq!(run(&[]), Vec::<String>::new());
    // The OBJ edited: the frames from the one that loaded it on.
    d.write("tri.obj", &TRI.replace("v 0 1 0", "v 0 1.5 0"));
    assert_eq!(missing(), "3-6\n");
    assert_eq!(
        run(&[]),
        ["frame 3", "frame 4", "frame 5", "frame 6"],
        "frames 1-2 never loaded it"
    );
    let edited = tree(&d.join("o"));
    assert_eq!(edited["f-1.png"], first["f-1.png"]);
    assert_ne!(edited["f-3.png"], first["f-3.png"], "the edit shows");
    // A glTF's external buffer is a file the model read too.
    d.write_bytes("quad.bin", &quad_bin(2.0));
    assert_eq!(missing(), "5-6\n");
    assert_eq!(run(&["--frames", "4-6"]), ["frame 5", "frame 6"]);
    // Back to the first files: the first fingerprints, the first bytes.
    d.write("tri.obj", TRI);
    d.write_bytes("quad.bin", &quad_bin(1.0));
    assert_eq!(run(&[]).len(), 4);
    assert_eq!(tree(&d.join("o")), first);

    // Tiles rendered before an edit are foreign to stitch after it, from the loading frame on.
    std::fs::create_dir_all(d.join("t")).unwrap();
    let tiled = |extra: &[&str]| {
        let mut a = vec!["render", "models.stx", "-o", "t/f-#.png", "--size", SIZE];
        a.extend_from_slice(&["-q", "--tiles", "2x2"]);
        a.extend_from_slice(extra);
        d.soltex(&a).ok();
    };
    tiled(&[]);
    d.write("tri.obj", &TRI.replace("v 0 1 0", "v 0 1.5 0"));
    let stitch = |frames: &str| {
        d.soltex(&[
            "stitch",
            "models.stx",
            "-o",
            "t/f-#.png",
            "--size",
            SIZE,
            "--tiles",
            "2x2",
            "--frames",
            frames,
        ])
    };
    let r = stitch("2-3").fails_with(1);
    assert!(
        r.stderr
            .contains("f-3.tile-1-of-4.png: rendered for another job"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("f-2.tile"), "{}", r.stderr);
    assert!(!d.join("t/f-2.png").exists(), "nothing written");
    stitch("1-2").ok();
    assert_eq!(
        std::fs::read(d.join("t/f-2.png")).unwrap(),
        first["f-2.png"]
    );
    // Re-rendering the stale tiles (--skip-existing keeps frames 1-2's) mends it.
    tiled(&["--skip-existing"]);
    stitch("1-6").ok();
    assert_eq!(
        std::fs::read(d.join("t/f-4.png")).unwrap(),
        edited["f-4.png"]
    );
}

#[test]
fn the_script_runs_once_and_stops_after_the_last_frame_it_needs() {
    let d = Dir::new("farm-once");
    // Frame 4's `image` is never reached: the script fails after frame 3.
    d.write(
        "fails.stx",
        &ANIM.replace(
            "image;",
            "image; writeln('after ', i); if i = 3 then i := 1 div 0;",
        ),
    );
    std::fs::create_dir_all(d.join("o")).unwrap();
    let render = |extra: &[&str]| {
        let mut a = vec![
            "render",
            "fails.stx",
            "-o",
            "o/f-#.png",
            "--size",
            SIZE,
            "-q",
        ];
        a.extend_from_slice(extra);
        d.soltex(&a)
    };
    // With --frames the process needs frames 1-2 only: it stops at frame 3's `image`, never
    // reaching the fault, and without a counting run over the whole script.
    let r = render(&["--frames", "2"]).ok();
    assert!(
        r.stderr.contains("after 1") && r.stderr.contains("after 2"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("after 3"), "{}", r.stderr);
    assert_eq!(
        tree(&d.join("o")).into_keys().collect::<Vec<_>>(),
        ["f-2.png"]
    );
    // A shard of frames 1-4 with --frames: part 1/2 is frames 1-2 (and stops).
    render(&["--frames", "1-4", "--shard", "1/2"]).ok();
    // Part 2/2 reaches the fault: a scene error.
    render(&["--frames", "1-4", "--shard", "2/2"]).fails_with(2);
    // Without --frames a shard must count the frames first: the count meets the fault.
    let r = render(&["--shard", "1/2"]).fails_with(2);
    assert!(
        !r.stderr.contains("after 1"),
        "the counting run prints nothing: {}",
        r.stderr
    );
}

#[test]
fn outputs_named_by_hash_runs_and_tiles_are_checked_before_anything_renders() {
    let d = Dir::new("farm-early");
    anim(&d);
    std::fs::create_dir_all(d.join("o/f-0005.png")).unwrap();
    // Frame 5's name (a `#` run) is a directory: refused before frame 1 is written.
    let r = render(&d, "o/f-####.png", &[]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(
        r.stderr.contains("f-0005.png") && r.stderr.contains("frame 5 of"),
        "{}",
        r.stderr
    );
    assert_eq!(tree(&d.join("o")), BTreeMap::new(), "nothing written");
    // Not this process's frame: no objection.
    assert_eq!(render(&d, "o/f-####.png", &["--frames", "1-4"]).code, 0);
    // A tile's name, for the tiles this process renders only.
    std::fs::create_dir_all(d.join("t/f-2.tile-2-of-4.png")).unwrap();
    let r = render(&d, "t/f-#.png", &["--tiles", "2x2"]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stderr.contains("f-2.tile-2-of-4.png"), "{}", r.stderr);
    assert!(tree(&d.join("t")).is_empty());
    assert_eq!(
        render(&d, "t/f-#.png", &["--tiles", "2x2", "--tile", "1"]).code,
        0
    );
    // The first unit's own name.
    std::fs::create_dir_all(d.join("u/f-3.png")).unwrap();
    let r = render(&d, "u/f-#.png", &["--frames", "3-4"]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(
        !r.stderr.contains("= note"),
        "the first unit is not a later frame: {}",
        r.stderr
    );
}
