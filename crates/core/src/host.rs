//! The script's [`Host`]s: what `image` does under each command (render and write, only count,
//! or pick), and the `batch` command that runs many scenes. Glue between the script, raster
//! and image stages; owns no rendering logic.

use crate::cli::{AovArg, BatchArgs, Compression, Display, RenderArgs, ViewArgs};
use indicatif::{ProgressBar, ProgressStyle};
use soltex_image::{DisplayMode, OutputOptions, PngCompression};
use soltex_raster::{Aov, RenderOptions};
use soltex_scene::Scene;
use soltex_script::{ErrorKind, Failure, Host, HostError, Options, Program};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `check`: runs the script; `image` only validates and counts.
#[derive(Default)]
pub struct CheckHost;

impl Host for CheckHost {
    fn image(&mut self, _scene: Scene, _frame: u32) -> Result<(), HostError> {
        Ok(())
    }
}

/// Applies `--size` and `--aa` to a scene built by the script.
fn apply_view(scene: &mut Scene, view: &ViewArgs) {
    if let Some((w, h)) = view.size {
        scene.settings.width = w;
        scene.settings.height = h;
    }
    if let Some(aa) = view.aa {
        scene.settings.antialias = aa;
    }
}

fn render_error(e: impl std::fmt::Display) -> HostError {
    HostError {
        kind: ErrorKind::Render,
        message: e.to_string(),
    }
}

/// `render`: each `image` renders the scene and writes the next frame.
pub struct RenderHost {
    out: PathBuf,
    view: ViewArgs,
    output: OutputOptions,
    aovs: Vec<Aov>,
    threads: usize,
    max_memory: u64,
    progress: bool,
    verbose: bool,
    interpret: bool,
    /// Seconds spent in `image` (compile, render, write): the rest of a run is the script.
    pub image_seconds: f64,
    /// Files written, in order (for batch's contact sheet).
    pub written: Vec<PathBuf>,
}

impl RenderHost {
    pub fn new(args: &RenderArgs) -> RenderHost {
        let o = &args.output_opts;
        RenderHost {
            out: args.output.clone(),
            view: args.view.clone(),
            output: OutputOptions {
                display: match o.display {
                    Display::Srgb => DisplayMode::Srgb,
                    Display::Raw => DisplayMode::Raw,
                },
                depth: o.depth,
                dither: 0,
                compression: match o.png_compression {
                    Compression::Fast => PngCompression::Fast,
                    Compression::Best => PngCompression::Best,
                },
            },
            aovs: o
                .aov
                .iter()
                .map(|a| match a {
                    AovArg::Depth => Aov::Depth,
                    AovArg::Normal => Aov::Normal,
                    AovArg::Position => Aov::Position,
                    AovArg::Texcoord => Aov::TexCoord,
                })
                .collect(),
            threads: args.threads,
            max_memory: o.max_memory.saturating_mul(1 << 20),
            progress: !args.quiet && std::io::stderr().is_terminal(),
            verbose: args.verbose,
            interpret: args.interpret,
            image_seconds: 0.0,
            written: Vec::new(),
        }
    }
}

impl Host for RenderHost {
    fn image(&mut self, mut scene: Scene, frame: u32) -> Result<(), HostError> {
        apply_view(&mut scene, &self.view);
        let needed = soltex_raster::estimate_memory(&scene);
        if needed > self.max_memory {
            return Err(render_error(format!(
                "error: rendering {}×{} at antialias {} needs about {} MiB, more than --max-memory {} MiB",
                scene.settings.width,
                scene.settings.height,
                scene.settings.antialias,
                needed >> 20,
                self.max_memory >> 20
            )));
        }
        let t_compile = Instant::now();
        if !self.interpret {
            compile_textures(&mut scene, self.verbose);
        }
        if self.verbose {
            eprintln!(
                "frame {frame}: compile {:.3} s",
                t_compile.elapsed().as_secs_f64()
            );
        }
        let path = soltex_image::frame_path(&self.out, frame);
        let bar = self.progress.then(|| {
            let bar = ProgressBar::new(1);
            bar.set_style(
                ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} bands, eta {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.set_message(path.display().to_string());
            bar
        });
        let report = |done: usize, total: usize| {
            if let Some(bar) = &bar {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            }
        };
        let t0 = Instant::now();
        let times = soltex_raster::StageTimes::default();
        let opts = RenderOptions {
            threads: self.threads,
            aovs: self.aovs.clone(),
            progress: Some(&report),
            stage_times: self.verbose.then_some(&times),
        };
        let result = soltex_raster::render(&scene, &opts);
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let picture = result.map_err(render_error)?;
        let t1 = Instant::now();
        let output = OutputOptions {
            dither: scene.settings.dither,
            ..self.output
        };
        soltex_image::write_frame(&path, &picture, &output).map_err(|e| HostError {
            kind: ErrorKind::Io,
            message: format!("error: {e}"),
        })?;
        if self.verbose {
            let stages: Vec<String> = times
                .seconds()
                .iter()
                .map(|(name, s)| format!("{name} {s:.3} s"))
                .collect();
            eprintln!(
                "frame {frame}: passes (CPU time over the workers): {}",
                stages.join(", ")
            );
            eprintln!(
                "frame {frame}: render {:.3} s, write {:.3} s → {}",
                (t1 - t0).as_secs_f64(),
                t1.elapsed().as_secs_f64(),
                path.display()
            );
        }
        self.image_seconds += t_compile.elapsed().as_secs_f64();
        self.written.push(path);
        Ok(())
    }
}

/// Replaces the script's interpreted texture functions by `shade`'s compiled, batched ones.
/// A function the compiler does not support keeps the interpreter (same results, slower).
fn compile_textures(scene: &mut Scene, verbose: bool) {
    let Some(textures) = &scene.textures else {
        return;
    };
    match soltex_shade::compile(textures.as_ref()) {
        Ok(compiled) => scene.textures = Some(std::sync::Arc::new(compiled)),
        Err(e) => {
            if verbose {
                eprintln!("texture functions stay interpreted: {e}");
            }
        }
    }
}

/// `pick`: the first `image` answers the query; later ones are ignored.
pub struct PickHost {
    view: ViewArgs,
    x: u32,
    y: u32,
    pub result: Option<String>,
}

impl PickHost {
    pub fn new(view: ViewArgs, x: u32, y: u32) -> PickHost {
        PickHost {
            view,
            x,
            y,
            result: None,
        }
    }
}

impl Host for PickHost {
    fn image(&mut self, mut scene: Scene, _frame: u32) -> Result<(), HostError> {
        if self.result.is_some() {
            return Ok(());
        }
        apply_view(&mut scene, &self.view);
        let (w, h) = (scene.settings.width, scene.settings.height);
        if self.x >= w || self.y >= h {
            return Err(render_error(format!(
                "error: pixel ({}, {}) is outside the {w}×{h} image",
                self.x, self.y
            )));
        }
        let hit = soltex_raster::pick(&scene, self.x, self.y).map_err(render_error)?;
        self.result = Some(match hit {
            None => format!("pixel ({}, {}): background", self.x, self.y),
            Some(p) => {
                let fig = &scene.figures[p.figure];
                let name = if fig.name.is_empty() {
                    "(unnamed)".to_string()
                } else {
                    format!("'{}'", fig.name)
                };
                format!(
                    "pixel ({}, {}): figure {} {name}, face {}, point <<{}, {}, {}>>",
                    self.x,
                    self.y,
                    p.figure + 1,
                    p.face,
                    p.point.x,
                    p.point.y,
                    p.point.z
                )
            }
        });
        Ok(())
    }
}

/// The caption of a scene: its first comment's first line (`{ Photo 20: "Orange" }`).
fn caption(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let text = text.trim_start_matches('\u{feff}').trim_start();
    let body = if let Some(rest) = text.strip_prefix('{') {
        rest.split('}').next().unwrap_or("")
    } else if let Some(rest) = text.strip_prefix("(*") {
        rest.split("*)").next().unwrap_or("")
    } else if let Some(rest) = text.strip_prefix("//") {
        rest.lines().next().unwrap_or("")
    } else {
        ""
    };
    let line = body
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("");
    if line.is_empty() {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    } else {
        line.to_string()
    }
}

/// `batch DIR -o OUTDIR`: renders every `*.stx` of DIR, continuing past failures, then writes
/// `OUTDIR/contact-sheet.png`.
pub fn batch(args: &BatchArgs) -> Result<(), Failure> {
    let io = |message: String| Failure {
        kind: ErrorKind::Io,
        rendered: message,
    };
    let entries = std::fs::read_dir(&args.dir).map_err(|e| {
        io(format!(
            "error: cannot read folder {}: {e}",
            args.dir.display()
        ))
    })?;
    let mut scenes: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("stx")))
        .collect();
    scenes.sort();
    if scenes.is_empty() {
        return Err(io(format!(
            "error: no .stx scenes in {}",
            args.dir.display()
        )));
    }
    std::fs::create_dir_all(&args.output).map_err(|e| {
        io(format!(
            "error: cannot create folder {}: {e}",
            args.output.display()
        ))
    })?;

    let total = scenes.len();
    let bar = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = ProgressBar::new(total as u64);
        bar.set_style(
            ProgressStyle::with_template("[{bar:40}] {pos}/{len} scenes, eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar
    });
    let say = |line: String| match &bar {
        Some(bar) => bar.println(line),
        None => eprintln!("{line}"),
    };
    let jobs = args.jobs.max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<(usize, Result<Vec<PathBuf>, String>)>> = Default::default();
    std::thread::scope(|s| {
        for _ in 0..jobs.min(total) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= total {
                        break;
                    }
                    let scene = &scenes[i];
                    let t0 = Instant::now();
                    let outcome = render_one(scene, args, (args.jobs > 1).then_some(1));
                    let line = match &outcome {
                        Ok(_) => format!(
                            "ok    {} ({:.1} s)",
                            scene.display(),
                            t0.elapsed().as_secs_f64()
                        ),
                        Err(_) => format!("FAIL  {}", scene.display()),
                    };
                    say(line);
                    if let Some(bar) = &bar {
                        bar.inc(1);
                    }
                    if let Ok(mut r) = results.lock() {
                        r.push((i, outcome));
                    }
                }
            });
        }
    });
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|(i, _)| *i);

    let mut tiles = Vec::new();
    let mut failures = Vec::new();
    for (i, outcome) in &results {
        match outcome {
            Ok(paths) => {
                if let Some(first) = paths.first() {
                    match image::open(first) {
                        Ok(img) => tiles.push((caption(&scenes[*i]), img.to_rgba8())),
                        Err(e) => failures.push((
                            scenes[*i].clone(),
                            format!("cannot read back {}: {e}", first.display()),
                        )),
                    }
                }
            }
            Err(message) => failures.push((scenes[*i].clone(), message.clone())),
        }
    }
    if !tiles.is_empty() {
        let sheet = soltex_image::contact_sheet(&tiles, 5, 256);
        let path = args.output.join("contact-sheet.png");
        let tmp = args.output.join(".contact-sheet.png.tmp");
        sheet
            .save_with_format(&tmp, image::ImageFormat::Png)
            .and_then(|()| std::fs::rename(&tmp, &path).map_err(image::ImageError::IoError))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                io(format!("error: cannot write {}: {e}", path.display()))
            })?;
        eprintln!("contact sheet: {}", path.display());
    }
    if failures.is_empty() {
        eprintln!("{total} scenes rendered");
        Ok(())
    } else {
        let mut text = format!("{} of {total} scenes failed:\n", failures.len());
        for (path, message) in &failures {
            text.push_str(&format!("--- {}\n{}\n", path.display(), message.trim_end()));
        }
        Err(Failure {
            kind: ErrorKind::Render,
            rendered: text,
        })
    }
}

/// Runs one scene of a batch, writing `OUTDIR/<stem>.png`.
fn render_one(
    scene: &Path,
    args: &BatchArgs,
    threads: Option<usize>,
) -> Result<Vec<PathBuf>, String> {
    let opts = Options {
        lib_dirs: args.libs.clone(),
        shaders_dir: crate::shaders_dir(),
        allow_read: args.allow_read.clone(),
        ..Options::default()
    };
    let program = Program::load(scene, &opts).map_err(|f| f.rendered)?;
    let stem = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let render_args = RenderArgs {
        script: crate::cli::ScriptArgs {
            scene: scene.to_path_buf(),
            sets: Vec::new(),
            libs: args.libs.clone(),
            allow_read: args.allow_read.clone(),
        },
        output: args.output.join(format!("{stem}.png")),
        view: args.view.clone(),
        output_opts: crate::cli::OutputArgs {
            display: Display::Srgb,
            depth: 8,
            png_compression: Compression::Fast,
            aov: Vec::new(),
            max_memory: 8192,
        },
        threads: threads.unwrap_or(0),
        quiet: true,
        verbose: false,
        interpret: false,
    };
    let mut host = RenderHost::new(&render_args);
    let summary = program.run(&opts, &mut host).map_err(|f| f.rendered)?;
    if summary.frames == 0 {
        return Err(format!(
            "{}: error: the scene never calls `image`",
            scene.display()
        ));
    }
    Ok(host.written)
}
