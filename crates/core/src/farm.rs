//! The render-farm side of `render` (issue #13): which units (frame × tile) this process
//! renders (`--frames`, `--tiles`/`--tile`/`--region`, `--shard`), skipping those already on
//! disk with this job's fingerprint (`--skip-existing`), OpenJD progress lines, rendering a
//! frame's regions, writing each unit with its metadata, and the `frames` command. The
//! arithmetic lives in `work.rs`; the `image` host that calls this is in `host.rs`.

use crate::cli::{AovArg, Display, FarmArgs, FramesArgs, OutputArgs, ProgressFormat, ViewArgs};
use crate::work::{self, FrameSpec, PixelSettings, Tiles};
use soltex_image::tile::{Meta, Rect};
use soltex_image::{Format, OutputOptions};
use soltex_raster::{Frame, Region, RenderError, RenderOptions};
use soltex_scene::Scene;
use soltex_script::{ErrorKind, Failure, Host, HostError, Options, Program};
use std::collections::BTreeMap;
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

/// What this process renders, decided before the scene runs (and checked per frame).
pub struct Plan {
    pub out: PathBuf,
    pub fingerprint: String,
    pub tiles: Option<Tiles>,
    /// The parts of every frame (`None` = the parts are listed per frame in `selected`).
    every: Vec<Part>,
    /// When frames or shards select: frame → its parts (frames absent here are skipped).
    selected: Option<BTreeMap<u32, Vec<Part>>>,
    pub skip_existing: bool,
    openjd: bool,
    /// Units this process is to handle (known when the frames were counted first).
    total: Option<usize>,
    /// The scene's frame count, when it was counted first.
    pub frame_count: Option<u32>,
    done: usize,
}

/// The fingerprint of a job (see `work.rs`).
pub fn job_fingerprint(
    program: &Program,
    sets: &[String],
    view: &ViewArgs,
    o: &OutputArgs,
    interpret: bool,
) -> String {
    let px = PixelSettings {
        size: view.size,
        aa: view.aa,
        display: match o.display {
            Display::Srgb => "srgb".into(),
            Display::Raw => "raw".into(),
        },
        depth: o.depth,
        aovs: o.aov.iter().map(|a| format!("{a:?}")).collect(),
        interpret,
        half: o.half,
    };
    work::fingerprint(program.sources(), sets, &px)
}

fn usage(message: String) -> Failure {
    Failure {
        kind: ErrorKind::Scene,
        rendered: message,
    }
}

/// A host that only counts `image`s and keeps the script's `writeln` quiet.
#[derive(Default)]
struct Count;

impl Host for Count {
    fn image(&mut self, _scene: Scene, _frame: u32) -> Result<(), HostError> {
        Ok(())
    }
    fn writeln(&mut self, _line: &str) {}
}

/// Runs the script without rendering to count its frames.
pub fn count_frames(program: &Program, opts: &Options) -> Result<u32, Failure> {
    Ok(program.run(opts, &mut Count)?.frames)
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
    /// The plan of `render` with these flags. Counts the frames first (one run of the script
    /// without rendering) when `--frames`, `--shard` or `--progress` need the total.
    pub fn new(
        program: &Program,
        opts: &Options,
        out: &Path,
        farm: &FarmArgs,
        fingerprint: String,
    ) -> Result<Plan, Failure> {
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
        let openjd = farm.progress == Some(ProgressFormat::Openjd);
        let mut plan = Plan {
            out: out.to_path_buf(),
            fingerprint,
            tiles: farm.tiles,
            every,
            selected: None,
            skip_existing: farm.skip_existing,
            openjd,
            total: None,
            frame_count: None,
            done: 0,
        };
        if farm.frames.is_some() || farm.shard.is_some() || openjd {
            let count = count_frames(program, opts)?;
            plan.frame_count = Some(count);
            let frames: Vec<u32> = match &farm.frames {
                Some(spec) => {
                    check_spec(spec, count)?;
                    spec.frames(count)
                }
                None => (1..=count).collect(),
            };
            let units: Vec<(u32, Part)> = frames
                .iter()
                .flat_map(|&f| plan.every.iter().map(move |&p| (f, p)))
                .collect();
            let mine = match farm.shard {
                Some(s) => &units[s.range(units.len())],
                None => &units[..],
            };
            let mut map: BTreeMap<u32, Vec<Part>> = BTreeMap::new();
            for &(f, p) in mine {
                map.entry(f).or_default().push(p);
            }
            plan.total = Some(mine.len());
            plan.selected = Some(map);
        }
        Ok(plan)
    }

    /// Whether this process has nothing to render (an empty shard).
    pub fn is_empty(&self) -> bool {
        self.total == Some(0)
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
            let pct = match self.total {
                Some(t) if t > 0 => 100.0 * self.done as f64 / t as f64,
                _ => 100.0,
            };
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "openjd_progress: {pct:.1}");
            let _ = out.flush();
        }
    }

    /// The units of frame `frame` (a `width`×`height` picture) still to render; skipped ones
    /// are counted done. Errors are usage errors (a grid or region that does not fit).
    pub fn units(&mut self, frame: u32, width: u32, height: u32) -> Result<Vec<Unit>, HostError> {
        let parts = match &self.selected {
            None => self.every.clone(),
            Some(map) => match map.get(&frame) {
                None => return Ok(Vec::new()),
                Some(p) => p.clone(),
            },
        };
        let file = work::frame_file(&self.out, frame);
        let mut units = Vec::new();
        for part in parts {
            let (path, rect) = match part {
                Part::Full => (file.clone(), Rect::full(width, height)),
                Part::Tile(k) => {
                    let t = self.tiles.unwrap_or(Tiles { cols: 1, rows: 1 });
                    t.check_fits(width, height).map_err(|message| HostError {
                        kind: ErrorKind::Scene,
                        message,
                    })?;
                    (
                        work::tile_file(&file, k, t.count()),
                        t.region(width, height, k),
                    )
                }
                Part::Region(r) => {
                    if r.x1 > width || r.y1 > height {
                        return Err(HostError {
                            kind: ErrorKind::Scene,
                            message: format!(
                                "error: --region {r} is outside the {width}×{height} frame {frame}"
                            ),
                        });
                    }
                    (work::region_file(&file, r), r)
                }
            };
            let meta = self.meta(frame, width, height, rect);
            // A tile is also done when its frame was already stitched (tiles maybe removed).
            let stitched = part != Part::Full && frame_is_current(&file, frame, &self.fingerprint);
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

    pub fn meta(&self, frame: u32, width: u32, height: u32, rect: Rect) -> Meta {
        Meta {
            full: (width, height),
            region: rect,
            frame,
            fingerprint: self.fingerprint.clone(),
        }
    }
}

/// Renders the pixels of each of `rects` of `scene`.
///
/// The raster region of a unit's pixel rectangle.
pub fn region(r: Rect) -> Region {
    Region::new(r.x0, r.y0, r.x1, r.y1)
}

/// Renders each rectangle of the frame on its own (`RenderOptions::region`): a tile costs its
/// own pixels only, and its pixels are bit-identical to the same pixels of the whole frame.
pub fn render_regions(
    scene: &Scene,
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

/// Whether the frame file at `path` is up to date: it exists and carries `fingerprint` for
/// frame `frame`, whole.
pub fn frame_is_current(path: &Path, frame: u32, fingerprint: &str) -> bool {
    soltex_image::tile::read_meta(path).is_some_and(|m| {
        m.fingerprint == fingerprint
            && m.frame == frame
            && m.region == Rect::full(m.full.0, m.full.1)
    })
}

/// `soltex frames SCENE [--count | --chunk C | --missing -o OUT]`.
pub fn frames_command(args: &FramesArgs, opts: &Options) -> Result<(), Failure> {
    let program = Program::load(&args.script.scene, opts)?;
    let count = count_frames(&program, opts)?;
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
        let fp = job_fingerprint(
            &program,
            &args.script.sets,
            &args.view,
            &args.output_opts,
            args.interpret,
        );
        let missing: Vec<u32> = frames
            .iter()
            .copied()
            .filter(|&f| !frame_is_current(&work::frame_file(out, f), f, &fp))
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
