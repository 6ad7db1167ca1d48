//! The script's [`Host`]s: what `image` does under each command (render and write, only count,
//! or pick), and the `batch` command that runs many scenes. Glue between the script, raster
//! and image stages; owns no rendering logic.

use crate::cli::{AovArg, BatchArgs, Compression, Display, FormatArg, RenderArgs, ViewArgs};
use crate::farm::Begin;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use soltex_image::{DisplayMode, OutputOptions, PngCompression};
use soltex_raster::{Aov, RenderError, RenderOptions};
use soltex_scene::{Budget, Scene, TextureFns};
use soltex_script::{
    ErrorKind, Failure, FrameInfo, Host, HostError, Image, InterpretedTextures, Program, Take,
    TextureProgram,
};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::stop::note;

/// How long a render runs before its progress bar appears on a terminal.
const PROGRESS_DELAY: std::time::Duration = std::time::Duration::from_millis(500);

/// A line the script prints (`writeln`), each of its lines with its control and bidi
/// characters escaped: a scene cannot send the terminal escape sequences. (A rendered
/// warning is printed as it is: the renderer escaped its user text, and its colours stay.)
fn scene_line(text: &str) {
    scene_lines(text, &mut |line| note(line));
}

/// [`scene_line`]'s escaped lines, handed to `out` instead of printed.
fn scene_lines(text: &str, out: &mut dyn FnMut(String)) {
    for line in text.split('\n') {
        // Tabs stay (a rendered warning quotes source lines with their tabs).
        let shown: Vec<_> = line.split('\t').map(soltex_syntax::diag::escape).collect();
        out(shown.join("\t"));
    }
}

/// `check`: runs the script; `image` only validates and counts.
#[derive(Default)]
pub struct CheckHost;

impl Host for CheckHost {
    fn image(&mut self, _image: Image, _frame: u32) -> Result<(), HostError> {
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        scene_line(line);
    }
    fn warning(&mut self, text: &str) {
        note(text);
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
    HostError::new(ErrorKind::Render, e.to_string())
}

/// A render failure as the script reports it: a texture function's fault keeps its own
/// location in the scene (data, rendered once by the script), anything else is located at
/// the `image` call.
fn render_failure(e: RenderError) -> HostError {
    match e {
        RenderError::Texture(fault) => {
            HostError::located(ErrorKind::Render, fault.into_diagnostic())
        }
        e => render_error(e),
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
    /// `-o -`: the format of the one image written to standard output.
    stdout: Option<soltex_image::Format>,
    /// When set, the lines the run would print on standard error (the scene's `writeln`,
    /// warnings, `-v`'s times) are kept here instead, in order: `batch` prints a scene's
    /// lines together, in scene order, when scenes render at once.
    pub log: Option<Vec<String>>,
    /// `-o -`: the encoded image, written by the command once the whole run succeeded.
    pub streamed: Option<Vec<u8>>,
    /// Whether an image was encoded for standard output.
    pub streamed_any: bool,
    /// The units of the coming `image`, decided at its `frame` (or why they cannot be).
    pending: Result<Vec<crate::farm::Unit>, HostError>,
}

impl RenderHost {
    pub fn new(args: &RenderArgs, budget: Arc<Budget>, plan: crate::farm::Plan) -> RenderHost {
        let o = &args.job.output_opts;
        RenderHost {
            view: args.job.view.clone(),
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
            interpret: args.job.interpret,
            image_seconds: 0.0,
            written: Vec::new(),
            thumbnail_width: None,
            thumbnail: None,
            plan,
            stdout: None,
            log: None,
            streamed: None,
            streamed_any: false,
            pending: Ok(Vec::new()),
        }
    }

    /// `-o -`: the image goes to standard output (as [`RenderHost::streamed`]) in `format`,
    /// and a second one is a usage error, found before it renders.
    pub fn stream_to_stdout(&mut self, format: soltex_image::Format) {
        self.stdout = Some(format);
    }
}

impl Host for RenderHost {
    /// Decides from the frame's size, before its scene is built, which of its units render:
    /// a frame with none (not this process's, or up to date) is skipped without a snapshot.
    fn frame(&mut self, info: &FrameInfo) -> Take {
        let (w, h) = self
            .view
            .size
            .unwrap_or((info.settings.width, info.settings.height));
        match self.plan.begin_frame(info.frame, info.models, w, h) {
            Ok(Begin::Render(units)) => {
                self.pending = Ok(units);
                Take::Scene
            }
            Ok(Begin::Skip) => Take::Skip,
            Ok(Begin::Stop) => Take::Stop,
            // Reported by `image`, located at the script's `image`.
            Err(e) => {
                self.pending = Err(e);
                Take::Scene
            }
        }
    }

    fn image(&mut self, image: Image, frame: u32) -> Result<(), HostError> {
        let Image {
            mut scene,
            textures: program,
        } = image;
        apply_view(&mut scene, &self.view);
        let units = std::mem::replace(&mut self.pending, Ok(Vec::new()))?;
        if units.is_empty() {
            return Ok(());
        }
        if self.stdout.is_some() && (self.streamed_any || units.len() > 1) {
            return Err(HostError::new(
                ErrorKind::Scene,
                format!(
                    "error: `-o -` writes one image to standard output, and the scene makes \
                     more (frame {frame} is its second): choose one with --frames N"
                ),
            ));
        }
        // Refused before rendering: an output that exists and is not a regular file.
        for unit in units.iter().filter(|_| self.stdout.is_none()) {
            soltex_image::check_output(&unit.path)
                .map_err(|e| HostError::new(ErrorKind::Io, format!("error: {e}")))?;
        }
        let t_compile = Instant::now();
        let textures = program.map(|p| self.textures(p));
        if self.verbose {
            self.note(format_args!(
                "frame {frame}: compile {:.3} s",
                t_compile.elapsed().as_secs_f64()
            ));
        }
        let path = units[0].path.clone();
        self.plan
            .status(&format!("frame {frame}: rendering {}", path.display()));
        // The bar is drawn only once the render has taken PROGRESS_DELAY: a frame done sooner
        // leaves the terminal with its summary line alone, not a bar flashed and cleared.
        let bar = self.progress.then(|| {
            let bar = ProgressBar::with_draw_target(Some(1), ProgressDrawTarget::hidden());
            bar.set_style(
                ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} bands, eta {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.set_message(path.display().to_string());
            bar
        });
        let started = Instant::now();
        let shown = AtomicBool::new(false);
        let report = |done: usize, total: usize| {
            if let Some(bar) = &bar {
                if !shown.load(Ordering::Relaxed)
                    && started.elapsed() >= PROGRESS_DELAY
                    && !shown.swap(true, Ordering::Relaxed)
                {
                    bar.set_draw_target(ProgressDrawTarget::stderr());
                }
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            }
        };
        let t0 = Instant::now();
        let times = soltex_raster::StageTimes::default();
        let schedule = soltex_raster::Schedule::default();
        let opts = RenderOptions {
            threads: self.threads,
            aovs: self.aovs.clone(),
            progress: Some(&report),
            stage_times: self.verbose.then_some(&times),
            schedule: self.verbose.then_some(&schedule),
            budget: Some(&self.budget),
            ..RenderOptions::default()
        };
        let rects: Vec<_> = units.iter().map(|u| u.rect).collect();
        let result = crate::farm::render_regions(&scene, textures.as_deref(), &opts, &rects);
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let pictures = result.map_err(render_failure)?;
        let t1 = Instant::now();
        let output = OutputOptions {
            dither: scene.settings.dither,
            ..self.output
        };
        let (w, h) = (scene.settings.width, scene.settings.height);
        let io = |e: soltex_image::ImageError| HostError::new(ErrorKind::Io, format!("error: {e}"));
        // A batched scene's first frame gives its contact-sheet tile, from the 8-bit picture
        // its PNG was written from where there is one (each pixel converted once).
        let tile_width = match (self.thumbnail_width, &self.thumbnail, pictures.as_slice()) {
            (Some(width), None, [_]) => Some(width),
            _ => None,
        };
        let mut rgba8 = None;
        for (unit, picture) in units.iter().zip(&pictures) {
            let meta = self.plan.meta(frame, w, h, unit.rect);
            match self.stdout {
                Some(format) => {
                    // Encoded in memory (no temporary file), written once the run is over.
                    let bytes = match format {
                        soltex_image::Format::Png => {
                            soltex_image::tile::encode_png_meta(picture, &output, &meta)
                        }
                        soltex_image::Format::Exr => {
                            soltex_image::tile::encode_exr_meta(picture, &output, &meta)
                        }
                    };
                    self.streamed = Some(bytes.map_err(io)?);
                    self.streamed_any = true;
                }
                None if tile_width.is_some() => {
                    rgba8 = crate::farm::write_unit_rgba8(&unit.path, picture, &output, &meta)
                        .map_err(io)?;
                }
                None => crate::farm::write_unit(&unit.path, picture, &output, &meta).map_err(io)?,
            }
            self.plan.unit_done();
        }
        if let (Some(width), [picture]) = (tile_width, pictures.as_slice()) {
            self.thumbnail = Some(match &rgba8 {
                Some(rgba8) => soltex_image::thumbnail_of(rgba8, width),
                None => soltex_image::thumbnail(picture, &output, width),
            });
        }
        if self.verbose {
            let stages: Vec<String> = times
                .seconds()
                .iter()
                .map(|(name, s)| format!("{name} {s:.3} s"))
                .collect();
            self.note(format_args!(
                "frame {frame}: passes ({}): {}",
                soltex_raster::StageTimes::LABEL,
                stages.join(", ")
            ));
            // The schedule of the (last) unit's render: how well its bands shared the
            // workers, in thread CPU time (benches/llvmpipe.md, session 9, scaling).
            self.note(format_args!(
                "frame {frame}: schedule (thread CPU time): {}",
                schedule.summary()
            ));
            self.note(format_args!(
                "frame {frame}: render {:.3} s, write {:.3} s → {}",
                (t1 - t0).as_secs_f64(),
                t1.elapsed().as_secs_f64(),
                path.display()
            ));
        }
        self.image_seconds += t_compile.elapsed().as_secs_f64();
        if self.stdout.is_none() {
            self.written.extend(units.into_iter().map(|u| u.path));
        }
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        match &mut self.log {
            Some(log) => scene_lines(line, &mut |l| log.push(l)),
            None => scene_line(line),
        }
    }
    fn warning(&mut self, text: &str) {
        self.note(text);
    }
}

impl RenderHost {
    fn textures(&mut self, program: std::sync::Arc<TextureProgram>) -> Box<dyn TextureFns> {
        let (textures, why) = evaluator_and_why(program, &self.budget, self.interpret);
        if let (Some(e), true) = (why, self.verbose) {
            self.note(format_args!("texture functions stay interpreted: {e}"));
        }
        textures
    }

    /// A line on standard error, or in [`RenderHost::log`] when it is kept.
    fn note(&mut self, line: impl std::fmt::Display) {
        match &mut self.log {
            Some(log) => log.push(line.to_string()),
            None => note(line),
        }
    }
}

/// The evaluator of an image's texture functions: `shade`'s compiled, batched code, with the
/// interpreter as its reference for faults; the interpreter alone under `--interpret`, or when
/// the compiler refuses a function (same results, slower; `verbose` says so).
pub(crate) fn evaluator(
    program: std::sync::Arc<TextureProgram>,
    budget: &Arc<Budget>,
    interpret: bool,
    verbose: bool,
) -> Box<dyn TextureFns> {
    let (textures, why) = evaluator_and_why(program, budget, interpret);
    if let (Some(e), true) = (why, verbose) {
        note(format_args!("texture functions stay interpreted: {e}"));
    }
    textures
}

/// [`evaluator`], with the compiler's refusal (when it refused) for the caller to report.
fn evaluator_and_why(
    program: std::sync::Arc<TextureProgram>,
    budget: &Arc<Budget>,
    interpret: bool,
) -> (Box<dyn TextureFns>, Option<soltex_shade::ShadeError>) {
    let interpreted = InterpretedTextures::new(program, budget.clone());
    if interpret {
        return (Box::new(interpreted), None);
    }
    match soltex_shade::compile_with_reference(&interpreted) {
        Ok(compiled) => (Box::new(compiled), None),
        Err(e) => (Box::new(interpreted), Some(e)),
    }
}

/// `pick`: the first `image` answers the query; later ones are ignored.
pub struct PickHost {
    view: ViewArgs,
    x: u32,
    y: u32,
    pub result: Option<Picked>,
}

/// What `pick` found under a pixel.
pub struct Picked {
    pub x: u32,
    pub y: u32,
    /// `None`: the background.
    pub hit: Option<PickedFigure>,
}

/// The figure under a picked pixel.
pub struct PickedFigure {
    /// 1-based, in the order the figures were drawn.
    pub figure: usize,
    /// Empty when the figure has no name.
    pub name: String,
    pub face: usize,
    pub point: [f32; 3],
}

impl std::fmt::Display for Picked {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "pixel ({}, {}): ", self.x, self.y)?;
        let Some(h) = &self.hit else {
            return write!(f, "background");
        };
        let name = if h.name.is_empty() {
            "(unnamed)".to_string()
        } else {
            format!("'{}'", h.name)
        };
        let [px, py, pz] = h.point;
        write!(
            f,
            "figure {} {name}, face {}, point <<{px}, {py}, {pz}>>",
            h.figure, h.face
        )
    }
}

impl Picked {
    /// `{"x", "y", "hit"}`: `hit` is null (background) or `{"figure", "name", "face",
    /// "point"}`, the point's coordinates with the digits the text form shows.
    pub fn json(&self) -> serde_json::Value {
        // The shortest decimal that reads back as the f32, not the f32 widened to f64.
        let num = |v: f32| {
            format!("{v}")
                .parse::<f64>()
                .ok()
                .and_then(serde_json::Number::from_f64)
                .map_or(serde_json::Value::Null, serde_json::Value::Number)
        };
        let hit = self.hit.as_ref().map(|h| {
            serde_json::json!({
                "figure": h.figure,
                "name": (!h.name.is_empty()).then_some(&h.name),
                "face": h.face,
                "point": h.point.map(num),
            })
        });
        serde_json::json!({ "x": self.x, "y": self.y, "hit": hit })
    }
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
    fn image(&mut self, image: Image, _frame: u32) -> Result<(), HostError> {
        let mut scene = image.scene;
        if self.result.is_some() {
            return Ok(());
        }
        apply_view(&mut scene, &self.view);
        let (w, h) = (scene.settings.width, scene.settings.height);
        if self.x >= w || self.y >= h {
            // A usage error (exit 2): the pixel asked for is not in the image.
            return Err(HostError::new(
                ErrorKind::Scene,
                format!(
                    "error: pixel ({}, {}) is outside the {w}×{h} image (x and y count from 0)",
                    self.x, self.y
                ),
            ));
        }
        let hit = soltex_raster::pick(&scene, self.x, self.y).map_err(render_error)?;
        self.result = Some(Picked {
            x: self.x,
            y: self.y,
            hit: hit.map(|p| PickedFigure {
                figure: p.figure + 1,
                name: scene.figures[p.figure].name.clone(),
                face: p.face as usize,
                point: p.point.to_array(),
            }),
        });
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        scene_line(line);
    }
    fn warning(&mut self, text: &str) {
        note(text);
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
    if !args.aov.is_empty() && args.format != FormatArg::Exr {
        return Err(crate::preflight::usage(
            "error: --aov needs EXR outputs: PNG has no room for extra layers\n  \
             = note: add --format exr",
        ));
    }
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
    // Every --set name must be some scene's param (checked before anything renders).
    check_batch_sets(&scenes, args)?;
    let created = !args.output.exists();
    std::fs::create_dir_all(&args.output).map_err(|e| {
        io(format!(
            "error: cannot create folder {}: {e}",
            args.output.display()
        ))
    })?;
    if let Err(e) = crate::preflight::check_writable_dir(&args.output, "-o") {
        if created {
            let _ = std::fs::remove_dir(&args.output);
        }
        return Err(e);
    }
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
    let (jobs, threads) = batch_workers(args.jobs, args.threads, total);
    // Scenes rendering at once keep what they print (host::RenderHost::log) and hand it here
    // with their `ok`/`FAIL` line; it is printed in scene order, as one scene at a time would.
    let in_order = Mutex::new((0usize, BTreeMap::<usize, Vec<String>>::new()));
    // Scenes claimed by `jobs` workers; the outcomes come back in scene order.
    let results = soltex_scene::pool::map(total, jobs, |i| {
        let scene = &scenes[i];
        let t0 = Instant::now();
        let (outcome, mut lines) = if args.contact_sheet_only {
            (existing_output(scene, args), Vec::new())
        } else {
            render_one(
                scene,
                args,
                tail_threads(i, total, jobs, threads, args.threads),
                jobs,
            )
        };
        lines.push(match &outcome {
            Ok(_) => format!(
                "ok    {} ({:.1} s)",
                scene.display(),
                t0.elapsed().as_secs_f64()
            ),
            Err(_) => format!("FAIL  {}", scene.display()),
        });
        let mut guard = in_order.lock().unwrap_or_else(|p| p.into_inner());
        let (next, ready) = &mut *guard;
        ready.insert(i, lines);
        while let Some(lines) = ready.remove(next) {
            lines.into_iter().for_each(&say);
            if let Some(bar) = &bar {
                bar.inc(1);
            }
            *next += 1;
        }
        outcome
    });
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }

    let mut tiles = Vec::new();
    let mut failures = Vec::new();
    for (i, outcome) in results.into_iter().enumerate() {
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
        // The exit code is the first failed scene's (by name): 2 for a scene error, 3 for a
        // render error, 1 for I/O.
        let kind = failures[0].1.kind;
        if created && tiles.is_empty() {
            // Nothing was written: the folder made for it goes too (`remove_dir` removes
            // only an empty one).
            let _ = std::fs::remove_dir(&args.output);
        }
        let mut text = format!("{} of {total} scenes failed:\n", failures.len());
        for (path, failure) in &failures {
            text.push_str(&format!(
                "--- {}\n{}\n",
                path.display(),
                failure.rendered.trim_end()
            ));
        }
        Err(Failure {
            kind,
            rendered: text,
        })
    }
}

/// How many scenes of a batch render at once, and on how many threads each: `--jobs` and
/// `--threads` as given; by default one scene per core on one thread each (a frame's serial
/// parts — the script, compiling its texture functions, the setup, encoding and writing — and
/// the end of its bands then never leave a core idle, and one thread per frame is the least
/// work per frame; the last scenes take every core, see [`tail_threads`]), or all cores for
/// one scene with `--threads` alone. Never more scenes at once than there are scenes.
fn batch_workers(jobs: Option<usize>, threads: Option<usize>, scenes: usize) -> (usize, usize) {
    let jobs = match (jobs, threads) {
        (Some(j), _) => j.max(1),
        (None, Some(_)) => 1,
        (None, None) => soltex_scene::pool::threads(0),
    }
    .clamp(1, scenes.max(1));
    (jobs, threads.unwrap_or(if jobs > 1 { 1 } else { 0 }))
}

/// The threads of scene `i` of `total` when `jobs` render at once on `threads` each: the last
/// `jobs` scenes (claimed when at most `jobs - 1` others remain) render on `jobs` threads
/// unless `--threads` was given (`given`), so that a core whose worker finds no scene left
/// helps with the bands of the last ones instead of waiting for them (the scenes are claimed
/// in order; the output does not depend on the thread count).
fn tail_threads(
    i: usize,
    total: usize,
    jobs: usize,
    threads: usize,
    given: Option<usize>,
) -> usize {
    if given.is_none() && jobs > 1 && i + jobs >= total {
        jobs
    } else {
        threads
    }
}

/// What one scene of a batch gave: its caption and first frame's contact-sheet tile, or its
/// failure (message and exit-code class).
type SceneOutcome = Result<Option<(String, image::RgbaImage)>, Failure>;

/// A failure of a batched scene that is only a message: I/O class.
fn io_failure(rendered: String) -> Failure {
    Failure {
        kind: ErrorKind::Io,
        rendered,
    }
}

/// `OUTDIR/<stem>.png` (or `.exr`), the first frame of a batched scene.
fn output_of(scene: &Path, args: &BatchArgs) -> PathBuf {
    let stem = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let ext = match args.format {
        FormatArg::Png => "png",
        FormatArg::Exr => "exr",
    };
    args.output.join(format!("{stem}.{ext}"))
}

/// The script options of one batched scene, with no `--set`, when `jobs` scenes render at
/// once: without `--max-memory` each gets its share of the default, so that the batch as a
/// whole holds no more than one run may (SECURITY.md); `--max-memory` is each scene's.
fn batch_script_args(scene: &Path, args: &BatchArgs, jobs: usize) -> crate::cli::ScriptArgs {
    let max_memory = args
        .max_memory
        .or_else(|| (jobs > 1).then(|| ((crate::default_max_memory() / jobs as u64) >> 20).max(1)));
    crate::cli::ScriptArgs {
        scene: scene.to_path_buf(),
        sets: Vec::new(),
        libs: args.libs.clone(),
        allow_read: args.allow_read.clone(),
        limits: crate::cli::LimitArgs {
            max_memory,
            timeout: Some(args.timeout),
            ..crate::cli::LimitArgs::default()
        },
    }
}

/// `batch --set NAME=VALUE` applies to the scenes that declare NAME (as `render` matches it,
/// ignoring case); a NAME that no scene which loads declares is a usage error, with the
/// nearest param any of them declares. Loads (parses and checks) each scene once for it.
fn check_batch_sets(scenes: &[PathBuf], args: &BatchArgs) -> Result<(), Failure> {
    if args.sets.is_empty() || args.contact_sheet_only {
        return Ok(());
    }
    let mut declared: Vec<String> = Vec::new();
    for scene in scenes {
        let script = batch_script_args(scene, args, 1);
        let Ok(opts) = crate::script_options(&script) else {
            continue;
        };
        if let Ok(program) = Program::load(scene, &opts) {
            declared.extend(program.params().into_iter().map(|p| p.name));
        }
    }
    declared.sort();
    declared.dedup();
    for set in &args.sets {
        let Some((name, _)) = set.split_once('=') else {
            return Err(crate::preflight::usage(format!(
                "error: --set expects NAME=VALUE, got `{set}`"
            )));
        };
        let name = name.trim();
        if declared.iter().any(|d| d.eq_ignore_ascii_case(name)) {
            continue;
        }
        let hint = soltex_script::nearest_name(name, declared.iter().map(String::as_str))
            .map(|n| format!("; did you mean `{n}`?"))
            .unwrap_or_default();
        return Err(crate::preflight::usage(format!(
            "error: --set {name}: no scene in `{}` has a param `{name}`{hint}",
            args.dir.display()
        )));
    }
    Ok(())
}

/// Runs one scene of a batch, writing `OUTDIR/<stem>.png` (and numbered later frames). Its
/// options and its messages are those of `render` for the same scene. Gives its caption and
/// first frame's contact-sheet tile, and, when other scenes render at once (`jobs` > 1), the
/// lines it would have printed (else they are printed as they come and none is given).
fn render_one(
    scene: &Path,
    args: &BatchArgs,
    threads: usize,
    jobs: usize,
) -> (SceneOutcome, Vec<String>) {
    let mut log = (jobs > 1).then(Vec::new);
    let outcome = render_one_logged(scene, args, threads, jobs, &mut log);
    (outcome, log.unwrap_or_default())
}

fn render_one_logged(
    scene: &Path,
    args: &BatchArgs,
    threads: usize,
    jobs: usize,
    log: &mut Option<Vec<String>>,
) -> SceneOutcome {
    let mut script = batch_script_args(scene, args, jobs);
    let program = Program::load(scene, &crate::script_options(&script)?)?;
    // The --set values this scene has a param for (check_batch_sets saw to the rest).
    let params = program.params();
    script.sets = args
        .sets
        .iter()
        .filter(|s| {
            s.split_once('=')
                .is_some_and(|(n, _)| params.iter().any(|p| p.name.eq_ignore_ascii_case(n.trim())))
        })
        .cloned()
        .collect();
    let opts = crate::script_options(&script)?;
    let render_args = RenderArgs {
        job: crate::cli::JobArgs {
            script: script.clone(),
            view: args.view.clone(),
            output_opts: crate::cli::OutputArgs {
                display: Display::Srgb,
                depth: 8,
                png_compression: Compression::Fast,
                half: args.half,
                exr_compression: crate::cli::ExrCompressionArg::Zip,
                aov: args.aov.clone(),
            },
            interpret: false,
        },
        output: output_of(scene, args),
        format: Some(args.format),
        threads,
        quiet: true,
        verbose: args.verbose,
        farm: crate::cli::FarmArgs {
            skip_existing: args.skip_existing,
            ..Default::default()
        },
    };
    let mut plan = crate::farm::Plan::new(&render_args.output, &render_args.farm, opts.max_frames)?;
    plan.fingerprint = crate::farm::job_fingerprint(&program, &render_args.job);
    let mut host = RenderHost::new(&render_args, opts.budget.clone(), plan);
    host.thumbnail_width = Some(TILE_WIDTH);
    host.log = log.take();
    let run = program.run(&opts, &mut host);
    *log = host.log.take();
    let summary = run?;
    if summary.frames == 0 {
        return Err(crate::no_image(&program));
    }
    let text = &program.sources().get(soltex_syntax::FileId(0)).text;
    let tile = match host.thumbnail {
        Some(tile) => tile,
        // Every frame was up to date (--skip-existing): the sheet shows the file on disk.
        None => read_tile(&render_args.output)?,
    };
    Ok(Some((caption(scene, text), tile)))
}

/// The contact-sheet tile of a frame already on disk (a PNG, or an EXR shown as sRGB).
fn read_tile(path: &Path) -> Result<image::RgbaImage, Failure> {
    let cannot = |e: &dyn std::fmt::Display| {
        io_failure(format!("error: cannot read {}: {e}", path.display()))
    };
    if soltex_image::Format::from_path(path).ok() == Some(soltex_image::Format::Exr) {
        let mut reader = soltex_image::tile::ExrRowReader::open(path).map_err(|e| cannot(&e))?;
        let (w, h) = (reader.width, reader.height);
        let at = |name: &str| reader.names.iter().position(|n| n == name);
        let (Some(r), Some(g), Some(b), Some(a)) = (at("R"), at("G"), at("B"), at("A")) else {
            return Err(cannot(&"no R, G, B and A channels"));
        };
        let mut rows = vec![vec![0f32; w as usize]; reader.names.len()];
        let mut frame = soltex_raster::Frame::filled(w, h, glam::Vec3::ZERO);
        for line in frame.rgba.chunks_mut(w as usize) {
            reader.next_row(&mut rows).map_err(|e| cannot(&e))?;
            for (x, px) in line.iter_mut().enumerate() {
                *px = [rows[r][x], rows[g][x], rows[b][x], rows[a][x]];
            }
        }
        return Ok(soltex_image::thumbnail(
            &frame,
            &OutputOptions::default(),
            TILE_WIDTH,
        ));
    }
    image::open(path)
        .map(|img| img.to_rgba8())
        .map_err(|e| cannot(&e))
}

/// `batch --contact-sheet-only`: the tile of `scene`'s first output already in OUTDIR.
fn existing_output(scene: &Path, args: &BatchArgs) -> SceneOutcome {
    let path = output_of(scene, args);
    if !path.is_file() {
        return Err(io_failure(format!(
            "error: {} is not rendered yet: no {}",
            scene.display(),
            path.display()
        )));
    }
    // Read as `render` reads a scene: a regular file of bounded size (a FIFO planted in the
    // folder must not block the sheet).
    let bytes = soltex_sandbox::read_regular(scene, soltex_sandbox::MAX_SOURCE_BYTES)
        .map_err(|e| io_failure(format!("error: {e}")))?;
    let text = String::from_utf8_lossy(&bytes);
    Ok(Some((caption(scene, &text), read_tile(&path)?)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paths(names: &[&str]) -> Vec<PathBuf> {
        names.iter().map(|n| Path::new("in").join(n)).collect()
    }

    #[test]
    fn only_the_last_scenes_of_a_batch_take_every_core() {
        // 35 scenes, 2 at once on 1 thread each: the last two on 2.
        let t: Vec<usize> = (0..35).map(|i| tail_threads(i, 35, 2, 1, None)).collect();
        assert_eq!(&t[..33], &[1; 33][..]);
        assert_eq!(&t[33..], &[2, 2]);
        // --threads given, or one scene at a time: as asked.
        assert!((0..35).all(|i| tail_threads(i, 35, 2, 1, Some(1)) == 1));
        assert!((0..35).all(|i| tail_threads(i, 35, 1, 0, None) == 0));
        // Fewer scenes than workers: all of them.
        assert_eq!(tail_threads(0, 1, 2, 1, None), 2);
    }

    #[test]
    fn batch_workers_default_to_a_scene_per_core_on_one_thread_each() {
        let cores = soltex_scene::pool::threads(0);
        let one_each = if cores > 1 { 1 } else { 0 };
        assert_eq!(batch_workers(None, None, 35), (cores, one_each));
        // --threads alone: one scene at a time, as before.
        assert_eq!(batch_workers(None, Some(2), 35), (1, 2));
        // Never more scenes at once than scenes; --jobs 0 counts as 1.
        assert_eq!(batch_workers(Some(3), None, 2), (2, 1));
        assert_eq!(batch_workers(Some(0), None, 5), (1, 0));
        assert_eq!(batch_workers(Some(2), Some(2), 5), (2, 2));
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
