//! Golden-image tests: every scene of `scenes/photos/` (and so the ports of `scenes/report/`) rendered by the real
//! binary at a small size and compared with `tests/golden/<name>.png`.
//!
//! Metric (soltex-testkit): the largest 8-bit channel difference per pixel; a picture passes
//! when at most 0.5 % of its pixels differ by more than 2 codes (`Tolerance::RENDER`). The
//! threshold allows last-bit float differences between machines and rare flips of coverage
//! samples or texture branches on edges; anything a person could see fails it. A missing
//! reference, or `SOLTEX_BLESS=1`, writes the reference; a failure writes `-actual` and `-diff`
//! images under `target/golden-failures/`.

mod util;

use soltex_testkit::{Tolerance, assert_golden};
use util::{Dir, repo};

/// Renders `scene` at 160×120 and compares it with its golden image.
fn golden(folder: &str, stem: &str) {
    let d = Dir::new(&format!("golden-{stem}"));
    let scene = repo(&format!("{folder}/{stem}.stx"));
    let out = d.join("out.png");
    d.soltex(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--size",
        "160x120",
        "-q",
    ])
    .ok();
    let img = image::open(&out).expect("rendered PNG decodes").to_rgba8();
    assert_golden(
        &format!("{}-{stem}", folder.rsplit('/').next().unwrap_or(folder)),
        &img,
        Tolerance::RENDER,
    );
}

/// The ports in `scenes/report/` are the photo scenes (their golden tests cover both).
#[test]
fn report_ports_are_the_photo_scenes() {
    for (port, photo) in [
        ("orange", "photo20"),
        ("scene", "photo35"),
        ("die_mcube", "photo12"),
        ("vase_mzact", "photo10"),
    ] {
        let a = std::fs::read(repo(&format!("scenes/report/{port}.stx"))).unwrap();
        let b = std::fs::read(repo(&format!("scenes/photos/{photo}.stx"))).unwrap();
        assert!(
            a == b,
            "scenes/report/{port}.stx differs from scenes/photos/{photo}.stx"
        );
    }
}

macro_rules! photos {
    ($($name:ident),* $(,)?) => {
        $(#[test] fn $name() { golden("scenes/photos", stringify!($name)); })*
    };
}

photos!(
    photo01, photo02, photo03, photo04, photo05, photo06, photo07, photo08, photo09, photo10,
    photo11, photo12, photo13, photo14, photo15, photo16, photo17, photo18, photo19, photo20,
    photo21, photo22, photo23, photo24, photo25, photo26, photo27, photo28, photo29, photo30,
    photo31, photo32, photo33, photo34, photo35,
);

/// Every photo scene is listed above (a new scene without a golden test fails here).
#[test]
fn every_photo_has_a_golden_test() {
    let mut n = 0;
    for e in std::fs::read_dir(repo("scenes/photos")).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "stx") {
            n += 1;
        }
    }
    assert_eq!(n, 35, "scenes/photos should hold photo01..photo35");
}
