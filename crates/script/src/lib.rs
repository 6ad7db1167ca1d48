//! The scene language's middle: load a scene and its `uses` modules, check them into one
//! resolved, typed program, and run it to build [`soltex_scene::Scene`]s.
//!
//! The central type is [`Program`]: the checked program ([`hir::Hir`] — every name resolved to
//! a frame slot, a global or a built-in id, every expression typed and spanned) plus the
//! [`SourceMap`] of every file it came from. [`Program::run`] interprets the script once, top to
//! bottom (SPEC §5); each `image` snapshots the scene built so far into a plain-data `Scene`
//! and freezes the texture functions over the globals of that moment into a plain-data
//! [`TextureProgram`], and hands both to the caller's [`Host`] as an [`Image`]. The caller
//! picks how the texture functions run: [`InterpretedTextures`] (the reference) or
//! `soltex_shade::compile`.
//! Before that it asks [`Host::frame`] — told the frame's settings and the SHA-256 of every
//! file `load` has read so far ([`FileDigest`]) — whether to build the scene, skip it (the
//! script goes on, nothing is copied) or stop the run: a render farm's worker builds only its
//! own frames.
//!
//! Stages inside: [`modules`] (file loading, `uses` search order and cycles) → [`check`]
//! (names, types, `extern` lines, texture-function rules) → [`interp`] (statements, limits)
//! with [`world`] (scene-building built-ins). [`builtins`] is the one table of built-ins.
//!
//! The interpreter runs on a thread of its own with a large stack (so that the recursion
//! limit, [`SCRIPT_DEPTH_LIMIT`] nested calls, is reached long before the native stack is);
//! the host is only ever called on the caller's thread.
//!
//! Language decisions where the report or SPEC leave room (each documented where it lives):
//! - `color` has fields r, g, b; h, l, s are accepted as aliases of them (the report's variant
//!   record overlays HLS on RGB) — [`types`]. Inside `with` on a colour, as in Pascal, its
//!   fields hide locals of the same name; when one of the aliases h, l, s hides a local, the
//!   checker warns (once per `with` and name): the report's MCUBE relies on the field `b`
//!   hiding a local `b`, but a local sum `s` turning into the blue channel is a surprise.
//! - Figures are handles: `F2 := F1` aliases one figure, `copy(F)` makes a new one; a drawn
//!   figure is snapshotted at `image`, not at `draw` — [`world`].
//! - Texture functions (BUMP, MODIFCOUL, FOG, `init_text2` functions and all they call) may not
//!   assign globals (also through `var` arguments or `with`), nor call scene, `random` or
//!   output built-ins — [`check`].
//! - Nested routines are not supported (a clear error); `extern` lines are checked for arity
//!   only (their parameter types may name the report's deleted TYPE declarations).
//! - Recursion: [`SCRIPT_DEPTH_LIMIT`] nested calls in the script,
//!   [`textures::TEXTURE_DEPTH_LIMIT`] inside one texture evaluation.
//! - Resources: one [`Budget`] per run ([`Options::budget`]) holds the memory limit and the
//!   deadline for the script, its figures, its images and the renderer; calls count as loop
//!   iterations; a run makes at most [`Options::max_frames`] images
//!   ([`DEFAULT_MAX_FRAMES`]).
//!
//! This crate knows nothing about rasterising or image files.

pub mod builtins;
pub mod check;
pub mod hir;
pub mod interp;
pub mod modules;
pub mod textures;
pub mod types;
pub mod value;
pub mod world;

#[cfg(test)]
mod budget_tests;
#[cfg(test)]
mod frame_tests;
#[cfg(test)]
mod tests;

use crate::check::ParamDef;
use crate::hir::Hir;
use crate::interp::{FigBump, Globals, Interp, Limits, RtError};
pub use crate::textures::{FigureBinding, InterpretedTextures, TextureProgram};
use crate::types::Type;
use crate::value::Value;
use soltex_sandbox::{MAX_SOURCE_BYTES, ReadError, Sandbox};
pub use soltex_scene::Budget;
use soltex_scene::{Scene, Settings};
use soltex_syntax::{Diagnostic, SourceMap, Span};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc;

/// Images a run may make unless `--max-frames` says otherwise.
pub const DEFAULT_MAX_FRAMES: u32 = 100_000;

/// Nested calls allowed in the scene script.
pub const SCRIPT_DEPTH_LIMIT: u32 = 10_000;
/// Native stacks to try for the interpreter thread (reserved, touched only as deep as the script
/// goes), largest first, each with the recursion limit it safely holds (a call level takes a
/// few kilobytes; the margin covers deeply nested expressions).
const STACKS: [(usize, u32); 3] = [
    (1 << 30, SCRIPT_DEPTH_LIMIT),
    (1 << 28, 2_500),
    (1 << 26, 600),
];

/// How a run is configured (the command line's options that concern the script).
#[derive(Clone, Debug)]
pub struct Options {
    /// `--set NAME=VALUE`.
    pub sets: Vec<(String, String)>,
    /// `--lib DIR`, searched for `uses` after the including file's directory.
    pub lib_dirs: Vec<PathBuf>,
    /// The project's `shaders-cpu/`, searched last.
    pub shaders_dir: Option<PathBuf>,
    /// Modules built into the binary, by the name a `uses` gives (`chapter5.stx`) and their
    /// text: found when no file of that name is (see [`modules`]).
    pub embedded: &'static [(&'static str, &'static str)],
    /// `--allow-read DIR`: more folders the scene may read below (beside its own folder, the
    /// `--lib` folders and `shaders_dir`), see [`soltex_sandbox`].
    pub allow_read: Vec<PathBuf>,
    /// ANSI colour in diagnostics.
    pub color: bool,
    /// Loop iterations and calls allowed in the whole script.
    pub script_iteration_limit: u64,
    /// Loop iterations and calls allowed per texture-function call.
    pub texture_iteration_limit: u64,
    /// Images the run may make (`--max-frames`).
    pub max_frames: u32,
    /// The run's memory and time (`--max-memory`, `--timeout`), shared with the host that
    /// renders its images. Clones of these options share it.
    pub budget: Arc<Budget>,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            sets: Vec::new(),
            lib_dirs: Vec::new(),
            shaders_dir: None,
            embedded: &[],
            allow_read: Vec::new(),
            color: false,
            script_iteration_limit: 100_000_000,
            texture_iteration_limit: 10_000,
            max_frames: DEFAULT_MAX_FRAMES,
            budget: Arc::new(Budget::unlimited()),
        }
    }
}

/// What kind of failure, deciding the exit status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// A file could not be read or written (exit 1).
    Io,
    /// Anything wrong in the scene's text or its run (exit 2).
    Scene,
    /// The renderer failed (exit 3).
    Render,
}

/// A failure with every diagnostic already rendered.
#[derive(Clone, Debug)]
pub struct Failure {
    pub kind: ErrorKind,
    pub rendered: String,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.rendered.trim_end())
    }
}

impl std::error::Error for Failure {}

/// What a host reports when it cannot take an image.
#[derive(Clone, Debug)]
pub struct HostError {
    pub kind: ErrorKind,
    /// The message (an `error: ` in front is dropped), located by the run at the `image`
    /// call; unused when `located` is set.
    pub message: String,
    /// A fault that has its own location in the scene (a texture function's, from the
    /// renderer): reported as it is, with the `image` call as a note.
    pub located: Option<Box<Diagnostic>>,
}

impl HostError {
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> HostError {
        HostError {
            kind,
            message: message.into(),
            located: None,
        }
    }

    /// A fault located in the scene's sources (a texture function's).
    pub fn located(kind: ErrorKind, diagnostic: Diagnostic) -> HostError {
        HostError {
            kind,
            message: diagnostic.message.clone(),
            located: Some(Box::new(diagnostic)),
        }
    }
}

/// What one `image` hands over: the scene as drawn and, when the scene has texture functions,
/// their frozen program (which the host turns into an evaluator for the renderer).
#[derive(Clone, Debug)]
pub struct Image {
    pub scene: Scene,
    pub textures: Option<Arc<TextureProgram>>,
}

/// The SHA-256 of a file the run's `load` calls read (a model or a glTF buffer).
pub type FileDigest = [u8; 32];

/// The SHA-256 of `bytes`.
pub fn file_digest(bytes: &[u8]) -> FileDigest {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).into()
}

/// What a host learns at an `image` before its scene is built (see [`Host::frame`]).
#[derive(Clone, Copy, Debug)]
pub struct FrameInfo<'a> {
    /// The frame number (1, 2, … by the `image`s executed).
    pub frame: u32,
    /// The image settings of that moment (size, antialiasing, dithering).
    pub settings: Settings,
    /// The digests of every file `load` read so far in this run, in the order read: with
    /// the sources' texts, what the frame's pixels depend on.
    pub models: &'a [FileDigest],
}

/// A host's answer at an `image` (see [`Host::frame`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Take {
    /// Build the scene and hand it to [`Host::image`].
    Scene,
    /// Go on without building it: the script runs through the frame (so later frames are
    /// the same), but nothing is snapshotted and `image` is not called.
    Skip,
    /// End the run here, successfully: the host needs no later frame.
    Stop,
}

/// The caller's side of a run: takes each image and each printed line.
pub trait Host {
    /// Called at every `image` before its scene is built; the default takes every frame.
    fn frame(&mut self, info: &FrameInfo) -> Take {
        let _ = info;
        Take::Scene
    }
    /// Frame numbers start at 1.
    fn image(&mut self, image: Image, frame: u32) -> Result<(), HostError>;
    fn writeln(&mut self, line: &str) {
        eprintln!("{line}")
    }
    /// A rendered warning: soltex's own text (user text in it is escaped already), which may
    /// carry the renderer's colours. By default printed as a line.
    fn warning(&mut self, text: &str) {
        self.writeln(text)
    }
}

/// A host that keeps the first `limit` images a script makes and prints nothing: for the
/// tests, benchmarks and fuzz harness that look at the scenes themselves.
#[derive(Debug)]
pub struct Collect {
    pub scenes: Vec<Scene>,
    /// Beside each of `scenes`: its texture functions.
    pub programs: Vec<Option<Arc<TextureProgram>>>,
    pub limit: usize,
}

impl Collect {
    pub fn new(limit: usize) -> Collect {
        Collect {
            scenes: Vec::new(),
            programs: Vec::new(),
            limit,
        }
    }

    /// The texture functions of image `i`, interpreted over `budget`.
    pub fn interpreted(&self, i: usize, budget: &Arc<Budget>) -> Option<InterpretedTextures> {
        let p = self.programs.get(i)?.clone()?;
        Some(InterpretedTextures::new(p, budget.clone()))
    }
}

impl Host for Collect {
    fn image(&mut self, image: Image, _frame: u32) -> Result<(), HostError> {
        if self.scenes.len() < self.limit {
            self.scenes.push(image.scene);
            self.programs.push(image.textures);
        }
        Ok(())
    }
    fn writeln(&mut self, _line: &str) {}
}

/// A `param` as `soltex params` lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamInfo {
    pub name: String,
    pub ty: String,
    pub default: String,
    pub prompt: String,
    /// The declaration's `range LO..HI`, if any.
    pub range: Option<(f64, f64)>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSummary {
    pub frames: u32,
}

/// A parsed, resolved and checked scene with its modules.
pub struct Program {
    sources: Arc<SourceMap>,
    hir: Arc<Hir>,
    params: Vec<ParamDef>,
    base_dir: PathBuf,
    sandbox: Sandbox,
    warnings: Vec<String>,
}

/// "This file is not UTF-8", located at its first bad byte in the lossy text (added to
/// `sources` under `name`).
fn not_utf8(sources: &mut SourceMap, name: &str, e: std::string::FromUtf8Error) -> Diagnostic {
    let at = e.utf8_error().valid_up_to();
    let lossy = String::from_utf8_lossy(e.as_bytes()).into_owned();
    let id = sources.add(name, lossy);
    // In the lossy text the bad byte became U+FFFD, three bytes long.
    let span = Span::new(id, at, at + '\u{fffd}'.len_utf8());
    Diagnostic::error("this file is not UTF-8 text", span)
        .with_primary_text("the first byte that is not UTF-8")
        .with_note("scene files are UTF-8 (a BOM and CRLF line ends are accepted)")
}

fn fail(kind: ErrorKind, sources: &SourceMap, diags: &[Diagnostic], color: bool) -> Failure {
    Failure {
        kind,
        rendered: soltex_syntax::diag::render_all(sources, diags, color),
    }
}

impl Program {
    /// Reads, parses, resolves `uses` and checks a scene file.
    ///
    /// The scene may be anywhere, but it must be a regular file of at most
    /// [`MAX_SOURCE_BYTES`] (checked before it is opened: a FIFO or a device is refused, not
    /// read); every other file it reads goes through the sandbox of [`Program::sandbox`].
    pub fn load(path: &Path, opts: &Options) -> Result<Program, Failure> {
        let bytes = soltex_sandbox::read_regular(path, MAX_SOURCE_BYTES).map_err(|e| {
            let mut rendered = format!("error: cannot read {}: {}", path.display(), e.reason());
            if let ReadError::Refused { .. } = e {
                rendered.push_str(&format!(
                    "\n  = note: a scene file must be a regular file of at most {} MiB",
                    MAX_SOURCE_BYTES >> 20
                ));
            }
            Failure {
                kind: ErrorKind::Io,
                rendered,
            }
        })?;
        let text = match String::from_utf8(bytes) {
            Ok(text) => text,
            Err(e) => {
                let mut sources = SourceMap::new();
                let d = not_utf8(&mut sources, &path.display().to_string(), e);
                return Err(fail(ErrorKind::Scene, &sources, &[d], opts.color));
            }
        };
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let dir = if dir.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            dir
        };
        Program::from_text(&path.display().to_string(), &text, &dir, Some(path), opts)
    }

    /// Checks a scene given as text (tests); `uses` and `load` are relative to the current
    /// directory.
    pub fn load_source(name: &str, text: &str, opts: &Options) -> Result<Program, Failure> {
        Program::from_text(name, text, Path::new("."), None, opts)
    }

    fn from_text(
        name: &str,
        text: &str,
        dir: &Path,
        path: Option<&Path>,
        opts: &Options,
    ) -> Result<Program, Failure> {
        if text.trim_start_matches('\u{feff}').trim().is_empty() {
            let mut sources = SourceMap::new();
            let id = sources.add(name, text);
            let d = Diagnostic::error("the scene is empty", Span::new(id, 0, 0))
                .with_note("a scene declares figures and calls `image` to render them");
            return Err(fail(ErrorKind::Scene, &sources, &[d], opts.color));
        }
        let mut roots = vec![dir.to_path_buf()];
        roots.extend(opts.lib_dirs.iter().cloned());
        roots.extend(opts.shaders_dir.iter().cloned());
        roots.extend(opts.allow_read.iter().cloned());
        let sandbox = Sandbox::new(roots);
        let loaded = modules::load_tree(name, text, dir, path, opts, &sandbox);
        let mut diags = loaded.diags;
        if diags
            .iter()
            .any(|d| d.severity == soltex_syntax::Severity::Error)
        {
            return Err(fail(loaded.kind, &loaded.sources, &diags, opts.color));
        }
        let files: Vec<&soltex_syntax::ast::File> = loaded.files.iter().collect();
        let (checked, check_diags) = check::check(&files);
        diags.extend(check_diags);
        let is_error = |d: &Diagnostic| d.severity == soltex_syntax::Severity::Error;
        if diags.iter().any(is_error) {
            let errors: Vec<Diagnostic> = diags.into_iter().filter(is_error).collect();
            return Err(fail(ErrorKind::Scene, &loaded.sources, &errors, opts.color));
        }
        // Bounded like errors: the first few, then one "… and N more warnings".
        let warnings = soltex_syntax::diag::render_each(&loaded.sources, &diags, opts.color);
        Ok(Program {
            sources: Arc::new(loaded.sources),
            hir: Arc::new(checked.hir),
            params: checked.params,
            base_dir: dir.to_path_buf(),
            sandbox,
            warnings,
        })
    }

    /// What the scene may read (`uses` and `load`): below its folder, the `--lib` folders, the
    /// built-in module folder and each `--allow-read` folder.
    pub fn sandbox(&self) -> &Sandbox {
        &self.sandbox
    }

    /// Rendered warnings of loading and checking (`run` also prints them through the host).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The checked program (for crate shade and tools).
    pub fn hir(&self) -> &Hir {
        &self.hir
    }

    pub fn sources(&self) -> &SourceMap {
        &self.sources
    }

    /// The scene's params, in declaration order.
    pub fn params(&self) -> Vec<ParamInfo> {
        self.params
            .iter()
            .map(|p| ParamInfo {
                name: p.name.clone(),
                ty: p.ty.to_string(),
                default: show_value(&p.default),
                prompt: p.prompt.clone(),
                range: p.range,
            })
            .collect()
    }

    /// The value of each param (as [`Program::params`] lists them) once `opts.sets` is
    /// applied, shown as `params` shows a default; the `--set` errors `run` would give.
    pub fn param_values(&self, opts: &Options) -> Result<Vec<String>, Failure> {
        let globals = self.initial_globals(opts)?;
        Ok(self
            .params
            .iter()
            .map(|p| show_value(&globals[p.global as usize]))
            .collect())
    }

    /// The bytes of the globals (the frozen copy each image's texture functions hold is as
    /// large), or a located failure when they cannot fit in the budget at all.
    fn globals_bytes(&self, opts: &Options) -> Result<u64, Failure> {
        let mut total = 0u64;
        for g in &self.hir.globals {
            let b = interp::type_bytes(&g.ty);
            if let Err(e) = opts.budget.check(total.saturating_add(b)) {
                let e = interp::over_budget(&format!("the variable `{}`", g.name), e, g.span);
                return Err(fail(
                    ErrorKind::Scene,
                    &self.sources,
                    &[e.into_diagnostic()],
                    opts.color,
                ));
            }
            total = total.saturating_add(b);
        }
        Ok(total)
    }

    /// The globals' initial values with `--set` applied.
    fn initial_globals(&self, opts: &Options) -> Result<Vec<Value>, Failure> {
        self.globals_bytes(opts)?;
        let mut globals: Vec<Value> = self
            .hir
            .globals
            .iter()
            .map(|g| Value::default_of(&g.ty))
            .collect();
        for p in &self.params {
            globals[p.global as usize] = p.default.clone();
        }
        let mut errors = Vec::new();
        for (name, text) in &opts.sets {
            let key = name.trim().to_lowercase();
            let Some(p) = self.params.iter().find(|p| p.name.to_lowercase() == key) else {
                let list = if self.params.is_empty() {
                    "this scene has no params".to_string()
                } else {
                    format!(
                        "its params are: {}",
                        self.params
                            .iter()
                            .map(|p| format!("{} ({})", p.name, p.ty))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                };
                let hint = nearest_name(name.trim(), self.params.iter().map(|p| p.name.as_str()))
                    .map(|n| format!("did you mean `{n}`? "))
                    .unwrap_or_default();
                errors.push(format!(
                    "error: --set {name}: the scene has no param `{name}`; {hint}{list}"
                ));
                continue;
            };
            match parse_param(&p.ty, text) {
                Ok(v) => globals[p.global as usize] = v,
                Err(why) => {
                    // Located at the param's declaration, which says what it takes.
                    let d = Diagnostic::error(format!("--set {name}={text}: {why}"), p.span)
                        .with_primary_text(format!("param `{}` is {}", p.name, p.ty));
                    errors.push(soltex_syntax::diag::render(&self.sources, &d, opts.color));
                }
            }
        }
        if errors.is_empty() {
            Ok(globals)
        } else {
            Err(Failure {
                kind: ErrorKind::Scene,
                rendered: errors.join("\n").trim_end().to_string(),
            })
        }
    }

    /// Runs the script, handing each `image` to the host.
    pub fn run(&self, opts: &Options, host: &mut dyn Host) -> Result<RunSummary, Failure> {
        // Reports --set errors before anything runs (the worker recomputes them).
        self.initial_globals(opts)?;
        for w in &self.warnings {
            host.warning(w.trim_end());
        }
        let (tx, rx) = mpsc::channel::<Msg>();
        let result = std::thread::scope(|s| {
            // The largest stack the system grants, with a recursion limit to match.
            let mut worker = None;
            let mut why = String::new();
            for (bytes, depth) in STACKS {
                let tx = tx.clone();
                let spawned = std::thread::Builder::new()
                    .name("soltex-script".into())
                    .stack_size(bytes)
                    .spawn_scoped(s, move || self.interpret(opts, depth, tx));
                match spawned {
                    Ok(w) => {
                        worker = Some(w);
                        break;
                    }
                    Err(e) => why = e.to_string(),
                }
            }
            drop(tx);
            let Some(worker) = worker else {
                return Err(Failure {
                    kind: ErrorKind::Io,
                    rendered: format!("error: cannot start the interpreter: {why}"),
                });
            };
            let mut models = Vec::new();
            for msg in rx {
                match msg {
                    Msg::Line(l) => host.writeln(&l),
                    Msg::Frame(frame, settings, read, reply) => {
                        models.extend(read);
                        let info = FrameInfo {
                            frame,
                            settings,
                            models: &models,
                        };
                        let _ = reply.send(host.frame(&info));
                    }
                    Msg::Image(image, frame, reply) => {
                        let _ = reply.send(host.image(*image, frame));
                    }
                }
            }
            match worker.join() {
                Ok(r) => r,
                Err(_) => Err(Failure {
                    kind: ErrorKind::Scene,
                    rendered: "error: internal error: the interpreter panicked".into(),
                }),
            }
        })?;
        Ok(result)
    }

    fn interpret(
        &self,
        opts: &Options,
        depth: u32,
        tx: mpsc::Sender<Msg>,
    ) -> Result<RunSummary, Failure> {
        let globals_bytes = self.globals_bytes(opts)?;
        let _globals_charge = opts.budget.charge(globals_bytes).map_err(|e| Failure {
            kind: ErrorKind::Scene,
            rendered: format!("error: out of memory: the script's variables {e}"),
        })?;
        let mut globals = self.initial_globals(opts)?;
        let globals = &mut globals;
        let line_tx = tx.clone();
        let mut out = move |l: &str| {
            let _ = line_tx.send(Msg::Line(l.to_string()));
        };
        // The host's Take::Stop ends the run through an error that is not one.
        let stopped = std::cell::Cell::new(false);
        let frame_tx = tx.clone();
        let mut sent = 0usize;
        let mut on_frame = |frame: u32,
                            settings: &Settings,
                            models: &[FileDigest],
                            span: Span|
         -> Result<bool, Box<RtError>> {
            let read = models[sent..].to_vec();
            sent = models.len();
            let (rtx, rrx) = mpsc::channel();
            let gone = || RtError::new("internal error: the host went away", span);
            frame_tx
                .send(Msg::Frame(frame, *settings, read, rtx))
                .map_err(|_| gone())?;
            match rrx.recv().map_err(|_| gone())? {
                Take::Scene => Ok(true),
                Take::Skip => Ok(false),
                Take::Stop => {
                    stopped.set(true);
                    Err(RtError::new("stopped by the host", span))
                }
            }
        };
        let mut on_image =
            |snap: world::Snapshot, g: &[Value], span: Span| -> Result<(), Box<RtError>> {
                let frames = snap.frame;
                // The texture functions hold a frozen copy of the globals for the image.
                let _frozen = if self.has_textures(&snap) {
                    Some(opts.budget.charge(globals_bytes).map_err(|e| {
                        interp::over_budget(
                            "this image (its copy of the variables for the texture functions)",
                            e,
                            span,
                        )
                    })?)
                } else {
                    None
                };
                let image = self.finish_image(snap, g, opts);
                let (rtx, rrx) = mpsc::channel();
                if tx.send(Msg::Image(Box::new(image), frames, rtx)).is_err() {
                    return Err(RtError::new("internal error: the host went away", span));
                }
                match rrx.recv() {
                    Ok(Ok(())) => Ok(()),
                    Ok(Err(he)) => {
                        let msg = he
                            .message
                            .strip_prefix("error: ")
                            .unwrap_or(&he.message)
                            .to_string();
                        let mut e = RtError::new(msg, span);
                        e.kind = he.kind;
                        // A texture fault has its own location: kept whole, and the `image`
                        // call becomes a note.
                        if let Some(d) = he.located {
                            e.located = Some(d);
                            e = e.note(format!(
                                "while rendering the `image` at {}",
                                self.sources.locate(span)
                            ));
                        }
                        Err(e)
                    }
                    Err(_) => Err(RtError::new("internal error: the host went away", span)),
                }
            };
        let mut world = world::SceneWorld::new(
            self.base_dir.clone(),
            self.sandbox.clone(),
            &mut out,
            &mut on_image,
        );
        world.budget = &opts.budget;
        world.max_frames = opts.max_frames;
        world.on_frame = Some(&mut on_frame);
        let bumps: Vec<Option<FigBump>> = Vec::new();
        let mut it = Interp::new(
            &self.hir.routines,
            Globals::Owned(globals),
            &mut world,
            &bumps,
            Limits {
                iterations: opts.script_iteration_limit,
                depth,
                call_cost: interp::SCRIPT_CALL_COST,
            },
            &opts.budget,
        );
        let r = it.run_main(&self.hir.main);
        drop(it);
        let frames = world.frames;
        if stopped.get() {
            return Ok(RunSummary { frames });
        }
        match r {
            Ok(()) => Ok(RunSummary { frames }),
            Err(e) => {
                let kind = e.kind;
                Err(fail(
                    kind,
                    &self.sources,
                    &[e.into_diagnostic()],
                    opts.color,
                ))
            }
        }
    }

    /// Whether an image of `snap` gets texture functions.
    fn has_textures(&self, snap: &world::Snapshot) -> bool {
        let hir = &self.hir;
        hir.bump.is_some()
            || hir.modifcoul.is_some()
            || hir.fog.is_some()
            || snap.table_fns.iter().any(Option::is_some)
    }

    /// The image of `snap`: its scene and, when it has texture functions, their program
    /// frozen over `globals`, each figure bound to its height function.
    fn finish_image(&self, snap: world::Snapshot, globals: &[Value], opts: &Options) -> Image {
        let any = self.has_textures(&snap);
        let scene = snap.scene;
        let hir = &self.hir;
        let textures = any.then(|| {
            let figures = scene
                .figures
                .iter()
                .zip(&snap.table_fns)
                .map(|(f, t)| {
                    let bump = match (t, hir.bump) {
                        (Some(rid), _) => Some(FigBump {
                            routine: *rid,
                            name: None,
                        }),
                        (None, Some(b)) => {
                            let takes_name = hir
                                .routines
                                .get(b as usize)
                                .is_some_and(|r| r.sig.params.len() == 4);
                            Some(FigBump {
                                routine: b,
                                name: takes_name.then(|| f.name.as_str().into()),
                            })
                        }
                        (None, None) => None,
                    };
                    FigureBinding {
                        name: f.name.clone(),
                        bump,
                    }
                })
                .collect();
            Arc::new(TextureProgram {
                hir: self.hir.clone(),
                globals: globals.into(),
                figures,
                sources: self.sources.clone(),
                iteration_limit: opts.texture_iteration_limit,
            })
        });
        Image { scene, textures }
    }
}

enum Msg {
    Line(String),
    Image(Box<Image>, u32, mpsc::Sender<Result<(), HostError>>),
    /// Before an image's scene is built: frame, settings, the digests `load` added since the
    /// last one.
    Frame(u32, Settings, Vec<FileDigest>, mpsc::Sender<Take>),
}

/// A value as `params` and `eval` print it (strings quoted in `params`).
fn show_value(v: &Value) -> String {
    match v {
        Value::Str(s) => format!("'{}'", s.replace('\'', "''")),
        v => v.to_string(),
    }
}

/// Parses a `--set` value for a param of type `ty`.
fn parse_param(ty: &Type, text: &str) -> Result<Value, String> {
    let t = text.trim();
    match ty {
        Type::Int => t
            .parse::<i64>()
            .map(Value::Int)
            .map_err(|_| format!("`{t}` is not an integer")),
        Type::Real => match t.parse::<f64>() {
            Ok(r) if r.is_finite() => Ok(Value::Real(r)),
            _ => Err(format!("`{t}` is not a number")),
        },
        Type::Bool => match t.to_lowercase().as_str() {
            "true" | "1" | "yes" => Ok(Value::Bool(true)),
            "false" | "0" | "no" => Ok(Value::Bool(false)),
            _ => Err(format!("`{t}` is not a boolean (true or false)")),
        },
        Type::Str => {
            let s = text
                .strip_prefix('\'')
                .and_then(|s| s.strip_suffix('\''))
                .unwrap_or(text);
            Ok(Value::Str(s.into()))
        }
        Type::Vector => {
            let inner = t
                .strip_prefix("<<")
                .and_then(|s| s.strip_suffix(">>"))
                .unwrap_or(t);
            let parts: Result<Vec<f64>, _> =
                inner.split(',').map(|p| p.trim().parse::<f64>()).collect();
            match parts {
                Ok(p) if (p.len() == 2 || p.len() == 3) && p.iter().all(|x| x.is_finite()) => {
                    Ok(Value::Vector(glam::DVec3::new(
                        p[0],
                        p[1],
                        p.get(2).copied().unwrap_or(0.0),
                    )))
                }
                _ => Err(format!("`{t}` is not a vector (write x,y,z or <<x,y,z>>)")),
            }
        }
        _ => Err("this param's type cannot be set from the command line".into()),
    }
}

/// The one of `names` nearest to `key` ignoring case (optimal string alignment distance, at
/// most a third of `key`'s length and at least 1; ties: the alphabetically first), for "did
/// you mean" in `--set` messages. Bounded: names longer than 64 characters are skipped.
pub fn nearest_name<'n>(key: &str, names: impl IntoIterator<Item = &'n str>) -> Option<&'n str> {
    const MAX: usize = 64;
    let key = key.to_lowercase();
    let len = key.chars().count();
    if len > MAX {
        return None;
    }
    let limit = (len / 3).max(1);
    names
        .into_iter()
        .filter(|n| n.len() <= 4 * MAX && n.chars().count() <= MAX)
        .filter_map(|n| {
            let d = strsim::osa_distance(&key, &n.to_lowercase());
            (d <= limit).then_some((d, n))
        })
        .min_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(b.1)))
        .map(|(_, n)| n)
}

/// Evaluates an expression over the built-ins (`soltex eval`): `0.4375`, `<<1, 2, 3>>`.
pub fn eval_expr(text: &str, opts: &Options) -> Result<String, Failure> {
    let mut sources = SourceMap::new();
    let file = sources.add("<expr>", text);
    let (e, diags) = soltex_syntax::parser::parse_expr(file, sources.get(file).text.as_str());
    if !diags.is_empty() {
        return Err(fail(ErrorKind::Scene, &sources, &diags, opts.color));
    }
    let (x, diags) = check::check_expr(&e);
    if !diags.is_empty() {
        return Err(fail(ErrorKind::Scene, &sources, &diags, opts.color));
    }
    if matches!(x.ty, Type::Void) {
        let d = Diagnostic::error("this is a procedure call: it has no value to print", x.span);
        return Err(fail(ErrorKind::Scene, &sources, &[d], opts.color));
    }
    let mut globals = Vec::new();
    let mut world = interp::NoWorld;
    let mut it = Interp::new(
        &[],
        Globals::Owned(&mut globals),
        &mut world,
        &[],
        Limits {
            iterations: opts.script_iteration_limit,
            depth: 64,
            call_cost: interp::SCRIPT_CALL_COST,
        },
        &opts.budget,
    );
    match it.eval(&x, 0) {
        Ok(v) => Ok(v.to_string()),
        Err(e) => Err(fail(e.kind, &sources, &[e.into_diagnostic()], opts.color)),
    }
}
