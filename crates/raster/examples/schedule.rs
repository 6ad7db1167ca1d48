//! The 2-thread scaling analysis of issue 15, measurable on a loaded machine: renders a
//! scene's first image at each thread count given, alternated frame by frame, with the
//! render's [`Schedule`] recorded, and prints per run the serial stages, each worker's busy
//! and idle time, the bound of the schedule run, `(serial + Σ bands) / (serial + busiest
//! worker)` in thread CPU time, and that bound simulated for other claim orders from the
//! per-band costs; then the summary over the warm frames (all but the first): the median
//! bound at each thread count, the bound *predicted* for 2 workers from the 1-thread
//! per-band costs and serial time, the CPU inflation of the bands at 2 threads against 1
//! (what contention for caches and memory costs), and the wall-clock ratio of the
//! alternated renders (the machine's load shows there, not in the bounds).
//!
//! ```text
//! cargo run --release -p soltex-raster --example schedule -- SCENE.stx [--size WxH] [--aa N]
//!     [--threads 1,2] [--frames K] [--band-rows R] [--bands] [--set NAME=VALUE]...
//! ```

use soltex_raster::{RenderOptions, Schedule, render, schedule::simulate};
use std::path::{Path, PathBuf};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut scene_path = None;
    let (mut size, mut aa, mut frames, mut band_rows) = (None, None, 5usize, None);
    let mut threads = vec![1usize, 2];
    let mut sets = Vec::new();
    let mut show_bands = false;
    while let Some(a) = args.next() {
        let mut val = || {
            args.next()
                .unwrap_or_else(|| fail(&format!("{a} needs a value")))
        };
        match a.as_str() {
            "--size" => {
                let v = val();
                let (w, h) = v.split_once('x').unwrap_or_else(|| fail("--size WxH"));
                size = Some((num(w), num(h)));
            }
            "--aa" => aa = Some(num(&val())),
            "--frames" => frames = num::<usize>(&val()).max(1),
            "--band-rows" => band_rows = Some(num(&val())),
            "--threads" => threads = val().split(',').map(num).collect(),
            "--set" => {
                let v = val();
                let (k, x) = v
                    .split_once('=')
                    .unwrap_or_else(|| fail("--set NAME=VALUE"));
                sets.push((k.to_string(), x.to_string()));
            }
            "--bands" => show_bands = true,
            _ if scene_path.is_none() && !a.starts_with('-') => scene_path = Some(PathBuf::from(a)),
            _ => fail(&format!("unknown argument {a}")),
        }
    }
    let scene_path = scene_path.unwrap_or_else(|| fail("usage: schedule SCENE.stx [options]"));
    let (scene, textures) = load(&scene_path, sets, size, aa);
    println!(
        "{}: {}×{} aa {}, {} triangles",
        scene_path.display(),
        scene.settings.width,
        scene.settings.height,
        scene.settings.antialias,
        scene
            .figures
            .iter()
            .map(|f| f.mesh.tris.len())
            .sum::<usize>()
    );
    // Per thread count, per warm frame: (bound run, Σ band CPU, serial CPU, wall, per-band
    // costs by band index, claim order, the last worker's first band (wall ns from the
    // loop's start), the set-up's wall ns).
    type Run = (f64, u64, u64, f64, Vec<u64>, Vec<usize>, u64, u64);
    let mut runs: Vec<Vec<Run>> = vec![Vec::new(); threads.len()];
    for f in 0..frames {
        for (ti, &t) in threads.iter().enumerate() {
            let sched = Schedule::default();
            let opts = RenderOptions {
                threads: t,
                band_rows,
                schedule: Some(&sched),
                ..RenderOptions::default()
            };
            let t0 = std::time::Instant::now();
            let frame = render(&scene, textures.as_deref(), &opts)
                .unwrap_or_else(|e| fail(&format!("render: {e}")));
            let wall = t0.elapsed().as_secs_f64();
            std::hint::black_box(&frame);
            println!(
                "--- frame {f}, {t} thread(s): render wall {:.3} ms",
                wall * 1e3
            );
            print!("{}", sched.report(show_bands, 2));
            if f > 0 || frames == 1 {
                let bands = sched.bands();
                let mut cost = vec![0; bands.len()];
                for b in &bands {
                    cost[b.band] = b.cpu_ns;
                }
                let order = bands.iter().map(|b| b.band).collect();
                runs[ti].push((
                    sched.bound(),
                    bands.iter().map(|b| b.cpu_ns).sum(),
                    sched.serial().cpu_ns(),
                    wall,
                    cost,
                    order,
                    sched.per_worker().iter().map(|w| w.3).max().unwrap_or(0),
                    sched.serial().setup.1,
                ));
            }
        }
    }
    println!("=== summary over {} warm frame(s)", runs[0].len());
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (ti, &t) in threads.iter().enumerate() {
        let r = &runs[ti];
        println!(
            "{t} thread(s): bound run median {:.3}; bands CPU median {:.3} ms; serial CPU median {:.3} ms; set-up wall median {:.3} ms; last worker's start median {:.3} ms; wall min {:.3} ms",
            median(r.iter().map(|x| x.0).collect()),
            median(r.iter().map(|x| x.1 as f64 * 1e-6).collect()),
            median(r.iter().map(|x| x.2 as f64 * 1e-6).collect()),
            median(r.iter().map(|x| x.7 as f64 * 1e-6).collect()),
            median(r.iter().map(|x| x.6 as f64 * 1e-6).collect()),
            r.iter().map(|x| x.3).fold(f64::INFINITY, f64::min) * 1e3
        );
    }
    let (Some(one), Some(two)) = (
        threads.iter().position(|&t| t == 1),
        threads.iter().position(|&t| t == 2),
    ) else {
        return;
    };
    // Predicted from the 1-thread runs: each band's least CPU over the warm frames (the
    // load only ever adds to a thread's CPU time, through caches shared with other jobs),
    // claimed by 2 workers in the order the render used (the same at any thread count), the
    // least serial time all serial.
    let r1 = &runs[one];
    let nb = r1[0].4.len();
    let cost: Vec<u64> = (0..nb)
        .map(|b| r1.iter().map(|x| x.4[b]).min().unwrap_or(0))
        .collect();
    let serial = r1.iter().map(|x| x.2).min().unwrap_or(0);
    let sum: u64 = cost.iter().sum();
    let bound_of = |order: &[usize]| {
        let costs: Vec<u64> = order.iter().map(|&b| cost[b]).collect();
        (serial + sum) as f64 / (serial + simulate(&costs, 2)).max(1) as f64
    };
    let mut lpt: Vec<usize> = (0..nb).collect();
    lpt.sort_by_key(|&b| (std::cmp::Reverse(cost[b]), b));
    println!(
        "predicted 2-worker bound from the 1-thread least costs ({nb} bands, Σ {:.3} ms, largest {:.3} ms, serial {:.3} ms): claim order {:.3}, band index {:.3}, LPT {:.3}; no tail (Amdahl only) {:.3}",
        sum as f64 * 1e-6,
        cost.iter().max().copied().unwrap_or(0) as f64 * 1e-6,
        serial as f64 * 1e-6,
        bound_of(&r1[0].5),
        bound_of(&(0..nb).collect::<Vec<_>>()),
        bound_of(&lpt),
        (serial + sum) as f64 / (serial as f64 + sum as f64 / 2.0).max(1.0)
    );
    // Contention: each band's least CPU at 2 threads against its least at 1 (the same work).
    let least2: u64 = (0..nb)
        .map(|b| runs[two].iter().map(|x| x.4[b]).min().unwrap_or(0))
        .sum();
    println!(
        "bands' least CPU, 2 threads / 1 thread: {:.3} (Σ {:.3} / {:.3} ms): the bound at 2 threads with it, {:.3}",
        least2 as f64 / sum.max(1) as f64,
        least2 as f64 * 1e-6,
        sum as f64 * 1e-6,
        bound_of(&r1[0].5) * sum as f64 / least2.max(1) as f64
    );
    let cpu1 = median(runs[one].iter().map(|x| x.1 as f64).collect());
    let cpu2 = median(runs[two].iter().map(|x| x.1 as f64).collect());
    let ratios: Vec<f64> = runs[one]
        .iter()
        .zip(&runs[two])
        .map(|(a, b)| a.3 / b.3)
        .collect();
    println!(
        "bands CPU 2 threads / 1 thread (medians): {:.3}; the 2-thread runs' own bound (median) / that inflation: {:.3}",
        cpu2 / cpu1,
        median(runs[two].iter().map(|x| x.0).collect()) / (cpu2 / cpu1)
    );
    println!(
        "wall 1 thread / 2 threads, frame by frame (alternated): {} (median {:.3})",
        ratios
            .iter()
            .map(|r| format!("{r:.2}"))
            .collect::<Vec<_>>()
            .join(" "),
        median(ratios.clone())
    );
}

fn num<T: std::str::FromStr>(s: &str) -> T {
    s.parse()
        .unwrap_or_else(|_| fail(&format!("{s:?} is not a number")))
}

fn fail(msg: &str) -> ! {
    eprintln!("schedule: {msg}");
    std::process::exit(2)
}

/// The scene's first image, with its texture functions compiled (as `soltex render` does).
fn load(
    path: &Path,
    sets: Vec<(String, String)>,
    size: Option<(u32, u32)>,
    aa: Option<u32>,
) -> (
    soltex_scene::Scene,
    Option<Box<dyn soltex_scene::TextureFns>>,
) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = soltex_script::Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        sets,
        ..soltex_script::Options::default()
    };
    let program = soltex_script::Program::load(path, &opts)
        .unwrap_or_else(|e| fail(&format!("{} does not load: {e:?}", path.display())));
    let mut host = soltex_script::Collect::new(1);
    program
        .run(&opts, &mut host)
        .unwrap_or_else(|e| fail(&format!("{} does not run: {e:?}", path.display())));
    let textures =
        host.interpreted(0, &opts.budget)
            .map(|t| -> Box<dyn soltex_scene::TextureFns> {
                match soltex_shade::compile(t.program()) {
                    Ok(c) => Box::new(c),
                    Err(_) => Box::new(t),
                }
            });
    let mut scene = host
        .scenes
        .pop()
        .unwrap_or_else(|| fail("the scene makes no image"));
    if let Some((w, h)) = size {
        (scene.settings.width, scene.settings.height) = (w, h);
    }
    if let Some(aa) = aa {
        scene.settings.antialias = aa;
    }
    (scene, textures)
}
