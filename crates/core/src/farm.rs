//! The render-farm side of `render` (issue #13): which units (frame × tile) this process
//! renders (`--frames`, `--tiles`/`--tile`/`--region`, `--shard`), skipping those already on
//! disk with this job's fingerprint (`--skip-existing`), OpenJD progress lines, rendering a
//! frame's regions, writing each unit with its metadata, and the `frames` command. The
//! arithmetic lives in `work.rs`; the `image` host that calls this is in `host.rs`.

use crate::cli::{AovArg, Display, FarmArgs, FramesArgs, JobArgs, ProgressFormat};
use crate::work::{self, FrameSpec, PixelSettings, Tiles};
use soltex_image::tile::{Meta, Rect};
use soltex_image::{Format, OutputOptions};
use soltex_raster::{Frame, Region, RenderError, RenderOptions};
use soltex_scene::{Scene, TextureFns};
use soltex_script::{
    ErrorKind, Failure, FrameInfo, Host, HostError, Image, Options, Program, Take,
};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One piece of a frame a process may render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The whole frame, to the frame's own file.
    Full,
    /// Tile k of the grid.
    Tile(u32),
    /// A `--region`.
    Region(Rect),
}

/// A unit ready to render: where it goes and which pixels it holds.
pub struct Unit {
    pub path: PathBuf,
    pub rect: Rect,
}

/// The frames a process was given and its share of their units: units are numbered
/// frame-major over `frames` × the plan's parts, and this process does `range` of them.
struct Selection {
    /// Ascending frame numbers (`--frames`, or every frame when counted first).
    frames: Vec<u32>,
    range: std::ops::Range<usize>,
}

/// What [`Plan::begin_frame`] decides at an `image`.
pub enum Begin {
    /// Build the scene and render these units.
    Render(Vec<Unit>),
    /// Nothing of this frame is to render (not selected, or all up to date).
    Skip,
    /// This process needs no later frame: end the script.
    Stop,
}

/// What this process renders. Decided from the flags before the scene runs whenever it can
/// (`--frames` names the frames), so the script runs once and stops after the last frame the
/// process needs; only `--shard` or `--progress` without `--frames` count the frames first,
/// in a run that builds no scene (see `farm/README.md`, "How often the script runs").
pub struct Plan {
    pub out: PathBuf,
    /// The job's fingerprint (`work::fingerprint`); a frame's adds the models read before it.
    pub fingerprint: String,
    /// The fingerprint of the frame being rendered.
    frame_fingerprint: String,
    pub tiles: Option<Tiles>,
    /// The parts of every selected frame.
    every: Vec<Part>,
    /// `None`: every frame, all its parts.
    selection: Option<Selection>,
    spec: Option<FrameSpec>,
    shard: Option<work::Shard>,
    pub skip_existing: bool,
    openjd: bool,
    /// The scene's frame count, when it was counted first.
    pub frame_count: Option<u32>,
    done: usize,
    /// Whether the run was ended by this plan after its last frame.
    pub stopped: bool,
}

/// The fingerprint of a job (see `work.rs`): the one place its inputs are listed.
pub fn job_fingerprint(program: &Program, job: &JobArgs) -> String {
    let o = &job.output_opts;
    let px = PixelSettings {
        size: job.view.size,
        aa: job.view.aa,
        display: match o.display {
            Display::Srgb => "srgb".into(),
            Display::Raw => "raw".into(),
        },
        depth: o.depth,
        aovs: o.aov.iter().map(|a| format!("{a:?}")).collect(),
        interpret: job.interpret,
        half: o.half,
    };
    work::fingerprint(program.sources(), &job.script.sets, &px)
}

fn usage(message: String) -> Failure {
    Failure {
        kind: ErrorKind::Scene,
        rendered: message,
    }
}

/// A host that builds no scene: it records each frame's fingerprint (the job's and the
/// models loaded so far) and stops after frame `last`, if given.
struct Fingerprints<'a> {
    job: &'a str,
    last: Option<u32>,
    frames: Vec<String>,
}

impl Host for Fingerprints<'_> {
    fn frame(&mut self, info: &FrameInfo) -> Take {
        if self.last.is_some_and(|l| info.frame > l) {
            return Take::Stop;
        }
        self.frames
            .push(work::frame_fingerprint(self.job, info.models));
        Take::Skip
    }
    fn image(&mut self, _image: Image, _frame: u32) -> Result<(), HostError> {
        Ok(())
    }
    fn writeln(&mut self, _line: &str) {}
}

/// Runs the script without building any scene: the fingerprint of each of its frames
/// (index 0 = frame 1), up to frame `last` when given (the script stops there).
pub fn frame_fingerprints(
    program: &Program,
    opts: &Options,
    job: &str,
    last: Option<u32>,
) -> Result<Vec<String>, Failure> {
    let mut host = Fingerprints {
        job,
        last,
        frames: Vec::new(),
    };
    program.run(opts, &mut host)?;
    Ok(host.frames)
}

/// Checks a frame spec against the scene's frame count.
pub fn check_spec(spec: &FrameSpec, count: u32) -> Result<(), Failure> {
    if spec.last() > count {
        return Err(usage(format!(
            "error: --frames asks for frame {}, but the scene renders {count} frame{} \
             (its `image;` statements run {count} time{})",
            spec.last(),
            if count == 1 { "" } else { "s" },
            if count == 1 { "" } else { "s" },
        )));
    }
    Ok(())
}

impl Plan {
    /// The plan of `render` with these flags, before the scene is loaded (its fingerprint is
    /// set once it is, then [`Plan::count_if_needed`]).
    pub fn new(out: &Path, farm: &FarmArgs, max_frames: u32) -> Result<Plan, Failure> {
        let every: Vec<Part> = match (farm.tiles, farm.tile, farm.region) {
            (_, _, Some(r)) => vec![Part::Region(r)],
            (Some(t), Some(k), _) => {
                if k > t.count() {
                    return Err(usage(format!(
                        "error: --tile {k} is past the last tile of --tiles {t} ({} tiles)",
                        t.count()
                    )));
                }
                vec![Part::Tile(k)]
            }
            (Some(t), None, _) => (1..=t.count()).map(Part::Tile).collect(),
            (None, _, _) => vec![Part::Full],
        };
        let mut plan = Plan {
            out: out.to_path_buf(),
            fingerprint: String::new(),
            frame_fingerprint: String::new(),
            tiles: farm.tiles,
            every,
            selection: None,
            spec: farm.frames.clone(),
            shard: farm.shard,
            skip_existing: farm.skip_existing,
            openjd: farm.progress == Some(ProgressFormat::Openjd),
            frame_count: None,
            done: 0,
            stopped: false,
        };
        if let Some(spec) = &farm.frames {
            // Known without running the script; a frame past the scene's last is found when
            // the script ends (frames past --max-frames cannot exist at all).
            if spec.last() > max_frames {
                return Err(usage(format!(
                    "error: --frames asks for frame {}, but a run makes at most {max_frames} \
                     images (--max-frames)",
                    spec.last()
                )));
            }
            plan.select(spec.frames(spec.last()));
        }
        Ok(plan)
    }

    /// Counts the frames first (a run of the script that builds no scene) when the flags
    /// need the total and `--frames` did not give it: `--shard` (its share depends on the
    /// total) or `--progress` (a percentage).
    pub fn count_if_needed(&mut self, program: &Program, opts: &Options) -> Result<(), Failure> {
        if self.selection.is_some() || (self.shard.is_none() && !self.openjd) {
            return Ok(());
        }
        let count = frame_fingerprints(program, opts, &self.fingerprint, None)?.len() as u32;
        self.frame_count = Some(count);
        self.select((1..=count).collect());
        Ok(())
    }

    fn select(&mut self, frames: Vec<u32>) {
        let total = frames.len() * self.every.len();
        let range = match self.shard {
            Some(s) => s.range(total),
            None => 0..total,
        };
        self.selection = Some(Selection { frames, range });
    }

    /// The parts of frame `f` this process renders.
    fn parts_of(&self, f: u32) -> &[Part] {
        let Some(sel) = &self.selection else {
            return &self.every;
        };
        let Ok(j) = sel.frames.binary_search(&f) else {
            return &[];
        };
        let p = self.every.len();
        let lo = sel.range.start.clamp(j * p, (j + 1) * p) - j * p;
        let hi = sel.range.end.clamp(j * p, (j + 1) * p) - j * p;
        &self.every[lo..hi]
    }

    /// The last frame with a unit of this process, when the selection is known.
    fn last_frame(&self) -> Option<u32> {
        let sel = self.selection.as_ref()?;
        if sel.range.is_empty() {
            return Some(0);
        }
        Some(sel.frames[(sel.range.end - 1) / self.every.len()])
    }

    /// Units this process is to handle, when known.
    fn total(&self) -> Option<usize> {
        self.selection.as_ref().map(|s| s.range.len())
    }

    /// Whether this process has nothing to render (an empty shard).
    pub fn is_empty(&self) -> bool {
        self.total() == Some(0)
    }

    /// The file of part `part` of frame `frame`.
    fn part_path(&self, frame: u32, part: Part) -> PathBuf {
        let file = work::frame_file(&self.out, frame);
        match part {
            Part::Full => file,
            Part::Tile(k) => {
                let n = self.tiles.map_or(1, |t| t.count());
                work::tile_file(&file, k, n)
            }
            Part::Region(r) => work::region_file(&file, r),
        }
    }

    /// Refuses, before the scene runs, an output of this process that exists and is not a
    /// regular file: the first unit's name (which also checks its folder and extension), and
    /// every entry of the output folder that is not a regular file and is named like one of
    /// this process's units (later ones are checked again before they render, and by the
    /// writer).
    pub fn check_outputs(&self) -> Result<(), soltex_image::ImageError> {
        let first = match &self.selection {
            Some(sel) => sel
                .frames
                .iter()
                .copied()
                .find(|&f| !self.parts_of(f).is_empty()),
            None => Some(1),
        };
        let Some(first) = first else {
            return Ok(());
        };
        let first_parts = self.parts_of(first);
        soltex_image::check_output(&self.part_path(first, first_parts[0]))?;
        let dir = soltex_image::atomic::parent_dir(&self.out);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            return Ok(());
        };
        let mut bad: Vec<(u32, PathBuf)> = Vec::new();
        for e in entries.flatten() {
            if e.file_type().is_ok_and(|t| t.is_file()) {
                continue;
            }
            let name = e.file_name();
            let Some(name) = name.to_str() else { continue };
            // Every number in the name is a candidate frame.
            for digits in name.split(|c: char| !c.is_ascii_digit()) {
                let Ok(f @ 1..) = digits.parse::<u32>() else {
                    continue;
                };
                if let Some(&part) = self.parts_of(f).iter().find(|&&p| {
                    self.part_path(f, p).file_name().and_then(|n| n.to_str()) == Some(name)
                }) {
                    bad.push((f, self.part_path(f, part)));
                }
            }
        }
        bad.sort();
        for (frame, path) in bad {
            soltex_image::atomic::check_target(&path).map_err(|e| {
                soltex_image::ImageError::LaterFrame {
                    frame,
                    base: self.out.clone(),
                    error: Box::new(e),
                }
            })?;
        }
        Ok(())
    }

    /// After a run that was not stopped by the plan: a `--frames` past the scene's last frame
    /// is a usage error (the frames before it are rendered).
    pub fn check_end(&self, frames: u32) -> Result<(), Failure> {
        match &self.spec {
            Some(spec) if !self.stopped => check_spec(spec, frames),
            _ => Ok(()),
        }
    }

    pub fn status(&self, message: &str) {
        if self.openjd {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "openjd_status: {message}");
            let _ = out.flush();
        }
    }

    /// Counts one unit done (rendered or skipped) and prints the progress.
    pub fn unit_done(&mut self) {
        self.done += 1;
        if self.openjd {
            let pct = match self.total() {
                Some(t) if t > 0 => 100.0 * self.done as f64 / t as f64,
                _ => 100.0,
            };
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "openjd_progress: {pct:.1}");
            let _ = out.flush();
        }
    }

    /// At frame `frame`'s `image`, before its scene is built: the frame's fingerprint from the
    /// files `load` read so far, and its units still to render (a `width`×`height` picture);
    /// skipped ones are counted done. Errors are usage errors (a grid or region that does
    /// not fit).
    pub fn begin_frame(
        &mut self,
        frame: u32,
        models: &[soltex_script::FileDigest],
        width: u32,
        height: u32,
    ) -> Result<Begin, HostError> {
        if self.last_frame().is_some_and(|l| frame > l) {
            self.stopped = true;
            return Ok(Begin::Stop);
        }
        self.frame_fingerprint = work::frame_fingerprint(&self.fingerprint, models);
        let units = self.units(frame, width, height)?;
        Ok(if units.is_empty() {
            Begin::Skip
        } else {
            Begin::Render(units)
        })
    }

    fn units(&mut self, frame: u32, width: u32, height: u32) -> Result<Vec<Unit>, HostError> {
        let parts = self.parts_of(frame).to_vec();
        let file = work::frame_file(&self.out, frame);
        let mut units = Vec::new();
        for part in parts {
            let rect = match part {
                Part::Full => Rect::full(width, height),
                Part::Tile(k) => {
                    let t = self.tiles.unwrap_or(Tiles { cols: 1, rows: 1 });
                    t.check_fits(width, height)
                        .map_err(|message| HostError::new(ErrorKind::Scene, message))?;
                    t.region(width, height, k)
                }
                Part::Region(r) => {
                    if r.x1 > width || r.y1 > height {
                        return Err(HostError::new(
                            ErrorKind::Scene,
                            format!(
                                "error: --region {r} is outside the {width}×{height} frame {frame}"
                            ),
                        ));
                    }
                    r
                }
            };
            let path = self.part_path(frame, part);
            let meta = self.meta(frame, width, height, rect);
            // A tile is also done when its frame was already stitched (tiles maybe removed).
            let stitched =
                part != Part::Full && frame_is_current(&file, frame, &self.frame_fingerprint);
            if self.skip_existing
                && (stitched || soltex_image::tile::read_meta(&path).as_ref() == Some(&meta))
            {
                self.status(&format!("frame {frame}: {} is up to date", path.display()));
                self.unit_done();
                continue;
            }
            units.push(Unit { path, rect });
        }
        Ok(units)
    }

    /// The metadata of a unit of the frame being rendered.
    pub fn meta(&self, frame: u32, width: u32, height: u32, rect: Rect) -> Meta {
        Meta {
            full: (width, height),
            region: rect,
            frame,
            fingerprint: self.frame_fingerprint.clone(),
        }
    }
}

/// The raster region of a unit's pixel rectangle.
pub fn region(r: Rect) -> Region {
    Region::new(r.x0, r.y0, r.x1, r.y1)
}

/// Renders each rectangle of the frame on its own (`RenderOptions::region`): a tile costs its
/// own pixels only, and its pixels are bit-identical to the same pixels of the whole frame.
pub fn render_regions(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    opts: &RenderOptions,
    rects: &[Rect],
) -> Result<Vec<Frame>, RenderError> {
    let (w, h) = (scene.settings.width, scene.settings.height);
    rects
        .iter()
        .map(|&r| {
            let region = (r != Rect::full(w, h)).then(|| region(r));
            soltex_raster::render(
                scene,
                textures,
                &RenderOptions {
                    region,
                    ..opts.clone()
                },
            )
        })
        .collect()
}

/// Encodes `picture` with its metadata in the format of `path` and writes it atomically.
pub fn write_unit(
    path: &Path,
    picture: &Frame,
    opts: &OutputOptions,
    meta: &Meta,
) -> Result<(), soltex_image::ImageError> {
    let format = Format::from_path(path)?;
    soltex_image::atomic::check_directory(path)?;
    let bytes = match format {
        Format::Png => soltex_image::tile::encode_png_meta(picture, opts, meta)?,
        Format::Exr => soltex_image::tile::encode_exr_meta(picture, opts, meta)?,
    };
    soltex_image::atomic::write_atomic(path, &bytes)
}

/// [`write_unit`], also giving the picture's 8-bit RGBA conversion (`to_rgba_image`'s) where
/// the PNG writer made it anyway: an 8-bit PNG whose region starts at the frame's origin
/// (the dither's key is the same). `None` otherwise (an EXR, a 16-bit PNG): the caller
/// converts it itself if it needs it.
pub fn write_unit_rgba8(
    path: &Path,
    picture: &Frame,
    opts: &OutputOptions,
    meta: &Meta,
) -> Result<Option<image::RgbaImage>, soltex_image::ImageError> {
    if Format::from_path(path)? != Format::Png || picture.origin != (meta.region.x0, meta.region.y0)
    {
        return write_unit(path, picture, opts, meta).map(|()| None);
    }
    soltex_image::atomic::check_directory(path)?;
    let (bytes, rgba) = soltex_image::tile::encode_png_meta_rgba8(picture, opts, meta)?;
    soltex_image::atomic::write_atomic(path, &bytes)?;
    Ok(rgba)
}

/// Whether the frame file at `path` is up to date: it exists and carries `fingerprint` for
/// frame `frame`, whole.
pub fn frame_is_current(path: &Path, frame: u32, fingerprint: &str) -> bool {
    soltex_image::tile::read_meta(path).is_some_and(|m| {
        m.fingerprint == fingerprint
            && m.frame == frame
            && m.region == Rect::full(m.full.0, m.full.1)
    })
}

/// `soltex frames SCENE [--count | --chunk C | --missing -o OUT]`. Runs the script once
/// without building any scene (up to the last frame of `--frames`): for the count, and for
/// each frame's fingerprint (the models it loaded).
pub fn frames_command(args: &FramesArgs, opts: &Options) -> Result<(), Failure> {
    let program = Program::load(&args.job.script.scene, opts)?;
    let job = job_fingerprint(&program, &args.job);
    let prints = frame_fingerprints(
        &program,
        opts,
        &job,
        args.frames.as_ref().map(FrameSpec::last),
    )?;
    let count = prints.len() as u32;
    let frames = match &args.frames {
        Some(spec) => {
            check_spec(spec, count)?;
            spec.frames(count)
        }
        None => (1..=count).collect(),
    };
    let mut lines = Vec::new();
    if args.count {
        lines.push(frames.len().to_string());
    } else if let Some(c) = args.chunk {
        for chunk in frames.chunks(c as usize) {
            lines.push(work::format_ranges(chunk));
        }
    } else if args.missing {
        let out = args.output.as_deref().unwrap_or(Path::new(""));
        let missing: Vec<u32> = frames
            .iter()
            .copied()
            .filter(|&f| !frame_is_current(&work::frame_file(out, f), f, &prints[f as usize - 1]))
            .collect();
        if !missing.is_empty() {
            lines.push(work::format_ranges(&missing));
        }
    } else {
        lines.push(work::format_ranges(&frames));
    }
    let mut out = std::io::stdout().lock();
    for l in lines {
        writeln!(out, "{l}").map_err(|e| Failure {
            kind: ErrorKind::Io,
            rendered: format!("error: cannot write to stdout: {e}"),
        })?;
    }
    Ok(())
}

/// The layer names and channels of an AOV, as the raster core names them.
pub fn aov_layer(a: AovArg) -> (&'static str, &'static [&'static str]) {
    match a {
        AovArg::Depth => ("depth", &["Z"]),
        AovArg::Normal => ("normal", &["X", "Y", "Z"]),
        AovArg::Position => ("position", &["X", "Y", "Z"]),
        AovArg::Texcoord => ("texcoord", &["X", "Y", "Z"]),
    }
}
