//! The script's [`Host`]s: what `image` does under each command (render and write, only count,
//! or pick), and the `batch` command that runs many scenes. Glue between the script, raster
//! and image stages; owns no rendering logic.

use crate::cli::{AovArg, BatchArgs, Compression, Display, RenderArgs, ViewArgs};
use indicatif::{ProgressBar, ProgressStyle};
use soltex_image::{DisplayMode, OutputOptions, PngCompression};
use soltex_raster::{Aov, RenderOptions};
use soltex_scene::{Budget, Scene};
use soltex_script::{ErrorKind, Failure, Host, HostError, Program};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::stop::note;

/// A line the script prints (`writeln`, or a rendered warning), each of its lines with its
/// control and bidi characters escaped: a scene cannot send the terminal escape sequences.
fn scene_line(text: &str) {
    for line in text.split('\n') {
        // Tabs stay (a rendered warning quotes source lines with their tabs).
        let shown: Vec<_> = line.split('\t').map(soltex_syntax::diag::escape).collect();
        note(shown.join("\t"));
    }
}

/// `check`: runs the script; `image` only validates and counts.
#[derive(Default)]
pub struct CheckHost;

impl Host for CheckHost {
    fn image(&mut self, _scene: Scene, _frame: u32) -> Result<(), HostError> {
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        scene_line(line);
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
    view: ViewArgs,
    output: OutputOptions,
    aovs: Vec<Aov>,
    threads: usize,
    /// The run's budget, shared with its script.
    budget: Arc<Budget>,
    progress: bool,
    verbose: bool,
    interpret: bool,
    /// Seconds spent in `image` (compile, render, write): the rest of a run is the script.
    pub image_seconds: f64,
    /// Files written, in order (for batch's contact sheet).
    pub written: Vec<PathBuf>,
    /// When set, the first frame is also kept as a contact-sheet tile this many pixels wide.
    pub thumbnail_width: Option<u32>,
    /// The first frame's tile (see `thumbnail_width`).
    pub thumbnail: Option<image::RgbaImage>,
    /// Which frames and tiles to render, and where (farm.rs).
    pub plan: crate::farm::Plan,
}

impl RenderHost {
    pub fn new(args: &RenderArgs, budget: Arc<Budget>, plan: crate::farm::Plan) -> RenderHost {
        let o = &args.output_opts;
        RenderHost {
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
                half: o.half,
                exr_compression: o.exr_compression.into(),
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
            budget,
            progress: !args.quiet && std::io::stderr().is_terminal(),
            verbose: args.verbose,
            interpret: args.interpret,
            image_seconds: 0.0,
            written: Vec::new(),
            thumbnail_width: None,
            thumbnail: None,
            plan,
        }
    }
}

impl Host for RenderHost {
    fn image(&mut self, mut scene: Scene, frame: u32) -> Result<(), HostError> {
        apply_view(&mut scene, &self.view);
        let units = self
            .plan
            .units(frame, scene.settings.width, scene.settings.height)?;
        if units.is_empty() {
            return Ok(());
        }
        // Refused before rendering: an output that exists and is not a regular file.
        for unit in &units {
            soltex_image::check_output(&unit.path).map_err(|e| HostError {
                kind: ErrorKind::Io,
                message: format!("error: {e}"),
            })?;
        }
        // Refused before compiling (the render checks again, charging it): each unit is
        // rendered on its own, so the largest one is what must fit.
        let needed = units
            .iter()
            .map(|u| soltex_raster::estimate_memory(&scene, Some(crate::farm::region(u.rect))))
            .max()
            .unwrap_or(0);
        if let Err(e) = self.budget.check(needed) {
            return Err(render_error(format!(
                "rendering {}×{} at antialias {} {e}",
                scene.settings.width, scene.settings.height, scene.settings.antialias,
            )));
        }
        let t_compile = Instant::now();
        if !self.interpret {
            compile_textures(&mut scene, self.verbose);
        }
        if self.verbose {
            note(format_args!(
                "frame {frame}: compile {:.3} s",
                t_compile.elapsed().as_secs_f64()
            ));
        }
        let path = units[0].path.clone();
        self.plan
            .status(&format!("frame {frame}: rendering {}", path.display()));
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
            budget: Some(&self.budget),
            ..RenderOptions::default()
        };
        let rects: Vec<_> = units.iter().map(|u| u.rect).collect();
        let result = crate::farm::render_regions(&scene, &opts, &rects);
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let pictures = result.map_err(render_error)?;
        let t1 = Instant::now();
        let output = OutputOptions {
            dither: scene.settings.dither,
            ..self.output
        };
        let (w, h) = (scene.settings.width, scene.settings.height);
        for (unit, picture) in units.iter().zip(&pictures) {
            let meta = self.plan.meta(frame, w, h, unit.rect);
            crate::farm::write_unit(&unit.path, picture, &output, &meta).map_err(|e| {
                HostError {
                    kind: ErrorKind::Io,
                    message: format!("error: {e}"),
                }
            })?;
            self.plan.unit_done();
        }
        if let (Some(width), None, [picture]) =
            (self.thumbnail_width, &self.thumbnail, pictures.as_slice())
        {
            self.thumbnail = Some(soltex_image::thumbnail(picture, &output, width));
        }
        if self.verbose {
            let stages: Vec<String> = times
                .seconds()
                .iter()
                .map(|(name, s)| format!("{name} {s:.3} s"))
                .collect();
            note(format_args!(
                "frame {frame}: passes (CPU time over the workers): {}",
                stages.join(", ")
            ));
            note(format_args!(
                "frame {frame}: render {:.3} s, write {:.3} s → {}",
                (t1 - t0).as_secs_f64(),
                t1.elapsed().as_secs_f64(),
                path.display()
            ));
        }
        self.image_seconds += t_compile.elapsed().as_secs_f64();
        self.written.extend(units.into_iter().map(|u| u.path));
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        scene_line(line);
    }
}

/// Replaces the script's interpreted texture functions by `shade`'s compiled, batched ones.
/// A function the compiler does not support keeps the interpreter (same results, slower).
fn compile_textures(scene: &mut Scene, verbose: bool) {
    let Some(textures) = &scene.textures else {
        return;
    };
    match soltex_shade::compile_shared(textures.clone()) {
        Ok(compiled) => scene.textures = Some(std::sync::Arc::new(compiled)),
        Err(e) => {
            if verbose {
                note(format_args!("texture functions stay interpreted: {e}"));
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
    fn writeln(&mut self, line: &str) {
        scene_line(line);
    }
}

/// The caption of a scene: its first comment's first line (`{ Photo 20: "Orange" }`), else
/// its file stem. `text` is the source the scene was loaded from (never read a second time).
fn caption(path: &Path, text: &str) -> String {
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

/// The name of the contact sheet in a batch's output folder.
const CONTACT_SHEET: &str = "contact-sheet.png";

/// Width of a contact-sheet tile.
const TILE_WIDTH: u32 = 256;

/// Why two scenes of a batch cannot both be rendered into one folder, if they cannot: their
/// first frames would have names equal up to case (one file on a case-insensitive file
/// system, and a surprise on any other), or one's name is a later frame of the other's
/// (`a.stx` writes `a-0002.png` for its second `image`; `a-0002.stx` writes `a-0002.png`),
/// or one would write over the contact sheet.
fn collisions(scenes: &[PathBuf]) -> Vec<String> {
    let stem = |p: &Path| {
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let sheet_stem = CONTACT_SHEET.trim_end_matches(".png");
    let mut problems = Vec::new();
    for (i, a) in scenes.iter().enumerate() {
        let sa = stem(a);
        let la = sa.to_lowercase();
        if la == sheet_stem {
            problems.push(format!(
                "`{}` would write `{sa}.png`, the name of the contact sheet",
                a.display()
            ));
        }
        for b in &scenes[i + 1..] {
            let sb = stem(b);
            let lb = sb.to_lowercase();
            if la == lb {
                problems.push(format!(
                    "`{}` and `{}` would both write `{sa}.png` (names that differ only in \
                     case are one file on many file systems)",
                    a.display(),
                    b.display()
                ));
                continue;
            }
            for (x, lx, y, ly) in [(a, &la, b, &lb), (b, &lb, a, &la)] {
                if let Some(n) = later_frame_of(lx, ly) {
                    problems.push(format!(
                        "`{}` would write `{}.png`, the name of frame {n} of `{}`",
                        x.display(),
                        stem(x),
                        y.display()
                    ));
                }
            }
        }
    }
    problems
}

/// `Some(n)` when `name` is the stem of frame n ≥ 2 of a render whose first frame is `base`
/// (`base-0002`, … as `soltex_image::frame_path` numbers them).
fn later_frame_of(name: &str, base: &str) -> Option<u32> {
    let digits = name.strip_prefix(base)?.strip_prefix('-')?;
    let n: u32 = digits.parse().ok()?;
    (n >= 2 && digits.bytes().all(|b| b.is_ascii_digit()) && format!("{n:04}") == digits)
        .then_some(n)
}

/// `batch DIR -o OUTDIR`: renders every `*.stx` of DIR, continuing past failures, then writes
/// `OUTDIR/contact-sheet.png` through the atomic writer from tiles kept in memory. Before
/// anything renders it refuses scenes whose outputs would collide and outputs that exist and
/// are not regular files. A failed scene's message is the one `render` gives for it.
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
    let clashes = collisions(&scenes);
    if !clashes.is_empty() {
        return Err(io(format!(
            "error: the scenes' outputs in `{}` would collide, nothing was rendered:\n{}",
            args.output.display(),
            clashes
                .iter()
                .map(|c| format!("  {c}"))
                .collect::<Vec<_>>()
                .join("\n")
        )));
    }
    let created = !args.output.exists();
    std::fs::create_dir_all(&args.output).map_err(|e| {
        io(format!(
            "error: cannot create folder {}: {e}",
            args.output.display()
        ))
    })?;
    let outputs = scenes
        .iter()
        .map(|s| output_of(s, args))
        .chain([args.output.join(CONTACT_SHEET)]);
    let refused: Vec<String> = outputs
        .filter_map(|p| soltex_image::check_output(&p).err())
        .map(|e| format!("error: {e}"))
        .collect();
    if !refused.is_empty() {
        return Err(io(refused.join("\n")));
    }

    // --shard K/N: this process renders its part of the sorted scenes (farm.rs's rule).
    if let Some(shard) = args.shard
        && !args.contact_sheet_only
    {
        scenes = scenes[shard.range(scenes.len())].to_vec();
        if scenes.is_empty() {
            eprintln!("shard {}/{}: no scenes to render", shard.k, shard.n);
            return Ok(());
        }
    }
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
        None => note(line),
    };
    let jobs = args.jobs.max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<(usize, SceneOutcome)>> = Default::default();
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
                    let outcome = if args.contact_sheet_only {
                        existing_output(scene, args)
                    } else {
                        render_one(scene, args, (args.jobs > 1).then_some(1))
                    };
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
    for (i, outcome) in results {
        match outcome {
            Ok(Some(tile)) => tiles.push(tile),
            Ok(None) => {}
            Err(message) => failures.push((scenes[i].clone(), message)),
        }
    }
    if !tiles.is_empty() && !args.no_contact_sheet {
        let sheet = soltex_image::contact_sheet(&tiles, 5, TILE_WIDTH);
        let path = args.output.join(CONTACT_SHEET);
        soltex_image::write_png_image(&path, &sheet).map_err(|e| io(format!("error: {e}")))?;
        note(format_args!("contact sheet: {}", path.display()));
    }
    if failures.is_empty() {
        note(format_args!("{total} scenes rendered"));
        Ok(())
    } else {
        if created && tiles.is_empty() {
            // Nothing was written: the folder made for it goes too (`remove_dir` removes
            // only an empty one).
            let _ = std::fs::remove_dir(&args.output);
        }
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

/// What one scene of a batch gave: its caption and first frame's contact-sheet tile, or its
/// message.
type SceneOutcome = Result<Option<(String, image::RgbaImage)>, String>;

/// `OUTDIR/<stem>.png`, the first frame of a batched scene.
fn output_of(scene: &Path, args: &BatchArgs) -> PathBuf {
    let stem = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    args.output.join(format!("{stem}.png"))
}

/// Runs one scene of a batch, writing `OUTDIR/<stem>.png` (and numbered later frames). Its
/// options and its messages are those of `render` for the same scene. Gives its caption and
/// first frame's contact-sheet tile.
fn render_one(scene: &Path, args: &BatchArgs, threads: Option<usize>) -> SceneOutcome {
    let limits = crate::cli::LimitArgs {
        max_memory: args.max_memory,
        timeout: Some(args.timeout),
        ..crate::cli::LimitArgs::default()
    };
    let script = crate::cli::ScriptArgs {
        scene: scene.to_path_buf(),
        sets: Vec::new(),
        libs: args.libs.clone(),
        allow_read: args.allow_read.clone(),
        limits,
    };
    let opts = crate::script_options(&script).map_err(|f| f.rendered)?;
    let program = Program::load(scene, &opts).map_err(|f| f.rendered)?;
    let render_args = RenderArgs {
        script: script.clone(),
        output: output_of(scene, args),
        view: args.view.clone(),
        output_opts: crate::cli::OutputArgs {
            display: Display::Srgb,
            depth: 8,
            png_compression: Compression::Fast,
            half: false,
            exr_compression: crate::cli::ExrCompressionArg::Zip,
            aov: Vec::new(),
        },
        threads: threads.unwrap_or(0),
        quiet: true,
        verbose: false,
        interpret: false,
        farm: crate::cli::FarmArgs::default(),
    };
    let fingerprint = crate::farm::job_fingerprint(
        &program,
        &[],
        &render_args.view,
        &render_args.output_opts,
        false,
    );
    let farm = crate::cli::FarmArgs {
        skip_existing: args.skip_existing,
        ..Default::default()
    };
    let plan = crate::farm::Plan::new(&program, &opts, &render_args.output, &farm, fingerprint)
        .map_err(|f| f.rendered)?;
    let mut host = RenderHost::new(&render_args, opts.budget.clone(), plan);
    host.thumbnail_width = Some(TILE_WIDTH);
    let summary = program.run(&opts, &mut host).map_err(|f| f.rendered)?;
    if summary.frames == 0 {
        return Err(crate::no_image(&program).rendered);
    }
    let text = &program.sources().get(soltex_syntax::FileId(0)).text;
    let tile = match host.thumbnail {
        Some(tile) => tile,
        // Every frame was up to date (--skip-existing): the sheet shows the file on disk.
        None => read_tile(&render_args.output)?,
    };
    Ok(Some((caption(scene, text), tile)))
}

/// The contact-sheet tile of a frame already on disk.
fn read_tile(path: &Path) -> Result<image::RgbaImage, String> {
    image::open(path)
        .map(|img| img.to_rgba8())
        .map_err(|e| format!("error: cannot read {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paths(names: &[&str]) -> Vec<PathBuf> {
        names.iter().map(|n| Path::new("in").join(n)).collect()
    }

    #[test]
    fn colliding_outputs_are_found() {
        assert!(collisions(&paths(&["a.stx", "b.stx", "a-2.stx", "a-00002.stx"])).is_empty());
        let c = collisions(&paths(&["a.stx", "a.STX"]));
        assert_eq!(c.len(), 1, "{c:?}");
        assert!(c[0].contains("`in/a.stx` and `in/a.STX`"), "{c:?}");
        // Unicode case folding, not only ASCII.
        assert_eq!(collisions(&paths(&["Été.stx", "été.stx"])).len(), 1);
        let c = collisions(&paths(&["A-0002.stx", "a.stx"]));
        assert_eq!(c.len(), 1, "{c:?}");
        assert!(c[0].contains("frame 2 of `in/a.stx`"), "{c:?}");
        let c = collisions(&paths(&["Contact-Sheet.stx"]));
        assert!(c[0].contains("contact sheet"), "{c:?}");
        assert_eq!(later_frame_of("a-0002", "a"), Some(2));
        assert_eq!(later_frame_of("a-12345", "a"), Some(12345));
        assert_eq!(later_frame_of("a-0001", "a"), None);
        assert_eq!(later_frame_of("a-+002", "a"), None);
        assert_eq!(later_frame_of("ab-0002", "a"), None);
    }
}

/// `batch --contact-sheet-only`: the tile of `scene`'s first output already in OUTDIR.
fn existing_output(scene: &Path, args: &BatchArgs) -> SceneOutcome {
    let path = output_of(scene, args);
    if !path.is_file() {
        return Err(format!(
            "error: {} is not rendered yet: no {}",
            scene.display(),
            path.display()
        ));
    }
    // Read as `render` reads a scene: a regular file of bounded size (a FIFO planted in the
    // folder must not block the sheet).
    let bytes = soltex_sandbox::read_regular(scene, soltex_sandbox::MAX_SOURCE_BYTES)
        .map_err(|e| format!("error: {e}"))?;
    let text = String::from_utf8_lossy(&bytes);
    Ok(Some((caption(scene, &text), read_tile(&path)?)))
}
