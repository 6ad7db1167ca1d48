//! The memory estimate is honest: [`soltex_raster::estimate_render_memory`] is within 1.25× of
//! the peak resident memory a render actually adds, measured by the kernel, at three sizes
//! (and with AOVs at one of them).
//!
//! Each measurement runs in a child process — this test binary re-executed with
//! `SOLTEX_MEM_CHILD` set, running only `child` — so no other test's allocations share the
//! heap. The child reads its own `VmRSS` from `/proc/self/status` after building the scene
//! (the baseline), renders, and prints the kernel's high-water mark `VmHWM` and the estimate;
//! the render's peak is `VmHWM − baseline`.

use soltex_raster::{Aov, RenderOptions, estimate_render_memory, render};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Photo 20 (the orange, its tabulated bump on) at `w × h`, antialiasing `aa`.
fn orange(
    w: u32,
    h: u32,
    aa: u32,
) -> (
    soltex_scene::Scene,
    Option<Box<dyn soltex_scene::TextureFns>>,
) {
    let root = repo();
    let opts = soltex_script::Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..soltex_script::Options::default()
    };
    let program = soltex_script::Program::load(&root.join("scenes/photos/photo20.stx"), &opts)
        .expect("photo20 loads");
    let mut host = soltex_script::Collect::new(1);
    program.run(&opts, &mut host).expect("photo20 runs");
    let textures =
        host.interpreted(0, &opts.budget)
            .map(|t| -> Box<dyn soltex_scene::TextureFns> {
                Box::new(soltex_shade::compile(t.program()).expect("textures compile"))
            });
    let mut scene = host.scenes.pop().expect("photo20 calls image");
    scene.settings.width = w;
    scene.settings.height = h;
    scene.settings.antialias = aa;
    (scene, textures)
}

/// A `/proc/self/status` field in bytes.
fn status_bytes(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let line = s
        .lines()
        .find(|l| l.starts_with(field))
        .unwrap_or_else(|| panic!("{field} in /proc/self/status"));
    let kib: u64 = line
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .expect("a number of kB");
    kib * 1024
}

/// Runs in the child only: renders the case of `SOLTEX_MEM_CHILD` ("W H AA THREADS AOVS").
#[test]
fn child() {
    let Ok(case) = std::env::var("SOLTEX_MEM_CHILD") else {
        return;
    };
    let v: Vec<u32> = case.split(' ').map(|x| x.parse().unwrap()).collect();
    let (scene, textures) = orange(v[0], v[1], v[2]);
    let opts = RenderOptions {
        threads: v[3] as usize,
        aovs: if v[4] == 1 {
            vec![Aov::Depth, Aov::Normal, Aov::Position, Aov::TexCoord]
        } else {
            Vec::new()
        },
        ..RenderOptions::default()
    };
    let estimate = estimate_render_memory(&scene, textures.as_deref(), &opts);
    let base = status_bytes("VmRSS:");
    let frame = render(&scene, textures.as_deref(), &opts).expect("renders");
    std::hint::black_box(&frame);
    let peak = status_bytes("VmHWM:");
    println!("MEASURED base={base} peak={peak} estimate={estimate}");
}

/// `(render's peak bytes, estimate)` of one case, in a fresh child process.
fn measure(w: u32, h: u32, aa: u32, threads: u32, aovs: bool) -> (u64, u64) {
    let exe = std::env::current_exe().expect("the test binary");
    let out = Command::new(exe)
        .args(["--exact", "child", "--nocapture", "--test-threads", "1"])
        .env(
            "SOLTEX_MEM_CHILD",
            format!("{w} {h} {aa} {threads} {}", aovs as u32),
        )
        .output()
        .expect("the child runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "child failed: {text}");
    let line = text
        .lines()
        .find_map(|l| Some(&l[l.find("MEASURED ")? + 9..]))
        .unwrap_or_else(|| panic!("no measurement in: {text}"));
    let get = |k: &str| -> u64 {
        line.split(' ')
            .find_map(|kv| kv.strip_prefix(k))
            .and_then(|v| v.parse().ok())
            .unwrap()
    };
    let (base, peak, estimate) = (get("base="), get("peak="), get("estimate="));
    (peak.saturating_sub(base), estimate)
}

#[test]
fn estimate_is_within_a_quarter_of_the_measured_peak() {
    if std::env::var("SOLTEX_MEM_CHILD").is_ok() {
        return;
    }
    let cases = [
        (1024, 768, 4, 2, false),
        (2048, 1536, 2, 2, false),
        (3072, 2304, 1, 2, false),
        (2048, 1536, 2, 2, true),
    ];
    let mut report = String::new();
    let mut ok = true;
    for (w, h, aa, threads, aovs) in cases {
        let (peak, estimate) = measure(w, h, aa, threads, aovs);
        let ratio = estimate as f64 / peak.max(1) as f64;
        report += &format!(
            "{w}×{h} aa {aa}, {threads} threads, AOVs {aovs}: peak {:.1} MiB, estimate {:.1} MiB, estimate/peak {ratio:.3}\n",
            peak as f64 / 1048576.0,
            estimate as f64 / 1048576.0
        );
        ok &= (0.8..=1.25).contains(&ratio);
    }
    eprint!("{report}");
    assert!(ok, "the estimate is off by more than 1.25×:\n{report}");
}
