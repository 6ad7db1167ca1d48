//! One piece of work `soltex serve` does for the page: run the scene with the page's `--set`
//! values, take the frame it asked for, switch off the passes it unticked, and render it —
//! for the page (8-bit sRGB RGBA, or an AOV shown as colours), as a PNG/EXR file to save, or
//! as `pick`'s answer for one pixel. Every run gets its own [`Budget`] (the `--max-memory` and
//! `--timeout` of the command line), which is also how a render the page no longer wants is
//! abandoned ([`Budget::cancel`]). Owns no rendering logic: the script, raster and image
//! crates do the work, as for `soltex render`.

use crate::cli::ScriptArgs;
use soltex_image::{DisplayMode, OutputOptions, PngCompression};
use soltex_raster::{Aov, Frame, RenderOptions};
use soltex_scene::{Budget, Scene};
use soltex_script::{ErrorKind, Failure, Host, HostError, Image, Program, TextureProgram};
use std::sync::Arc;

/// What the page asked for (the query of `/api/render`, `/api/save`, `/api/pick`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Request {
    /// `NAME=VALUE` pairs, as `--set` takes them (after the command line's own).
    pub sets: Vec<String>,
    /// 1-based frame of the scene.
    pub frame: u32,
    /// Half the size at antialias 1: the quick image shown while a slider is dragged.
    pub preview: bool,
    /// Show this AOV instead of the colours.
    pub aov: Option<Aov>,
    /// Passes the page switched off (each only ever turns a scene's own flag off).
    pub no_texture: bool,
    pub no_modcoul: bool,
    pub no_transparency: bool,
    pub no_fog: bool,
}

/// A rendered image for the page.
pub struct Picture {
    pub width: u32,
    pub height: u32,
    /// Row-major 8-bit RGBA from the top-left pixel, alpha always 255.
    pub rgba: Vec<u8>,
    /// Frames the scene makes.
    pub frames: u32,
    /// Warnings and `writeln` lines of the run, in order.
    pub log: Vec<String>,
}

/// Why a job gave no result.
pub enum JobError {
    /// The scene failed (syntax, types, script, texture fault, budget): the message exactly as
    /// the command line prints it.
    Failed(Failure),
    /// A newer request cancelled this one.
    Cancelled,
}

impl From<Failure> for JobError {
    fn from(f: Failure) -> JobError {
        JobError::Failed(f)
    }
}

fn scene_failure(message: String) -> JobError {
    JobError::Failed(Failure {
        kind: ErrorKind::Scene,
        rendered: message,
    })
}

/// Collects frame `want` of a run (with the page's changes applied) and counts the frames.
struct Take<'a> {
    want: u32,
    req: &'a Request,
    scene: Option<(Scene, Option<Arc<TextureProgram>>)>,
    frames: u32,
    log: Vec<String>,
}

impl Host for Take<'_> {
    fn image(&mut self, image: Image, frame: u32) -> Result<(), HostError> {
        self.frames = frame;
        if frame == self.want {
            let Image {
                mut scene,
                textures,
            } = image;
            let r = self.req;
            let f = &mut scene.flags;
            f.texture &= !r.no_texture;
            f.modcoul &= !r.no_modcoul;
            f.transparency &= !r.no_transparency;
            f.fog &= !r.no_fog;
            if r.preview {
                let s = &mut scene.settings;
                s.width = s.width.div_ceil(2).max(1);
                s.height = s.height.div_ceil(2).max(1);
                s.antialias = 1;
            }
            self.scene = Some((scene, textures));
        }
        Ok(())
    }
    fn writeln(&mut self, line: &str) {
        if self.log.len() < 200 {
            self.log.push(line.to_string());
        }
    }
}

/// The command line's script options with the page's `--set` values after its own (a later
/// `--set` of a name wins).
fn options(
    args: &ScriptArgs,
    sets: &[String],
    budget: &Arc<Budget>,
) -> Result<soltex_script::Options, Failure> {
    let mut args = args.clone();
    args.sets.extend(sets.iter().cloned());
    let mut opts = crate::script_options(&args)?;
    opts.budget = budget.clone();
    Ok(opts)
}

/// A fresh budget for one job, as `--max-memory` and `--timeout` give it.
pub fn new_budget(args: &ScriptArgs) -> Arc<Budget> {
    crate::budget(args.limits.max_memory, args.limits.timeout)
}

/// A frame ready to render: its scene, its texture program, the scene's frame count and its log.
type Staged = (Scene, Option<Arc<TextureProgram>>, u32, Vec<String>);

/// Runs the scene and returns the scene of the frame asked for, with the frame count and log.
fn scene_of(args: &ScriptArgs, req: &Request, budget: &Arc<Budget>) -> Result<Staged, JobError> {
    let opts = options(args, &req.sets, budget)?;
    let program = Program::load(&args.scene, &opts)?;
    let mut host = Take {
        want: req.frame.max(1),
        req,
        scene: None,
        frames: 0,
        log: program.warnings().to_vec(),
    };
    let result = program.run(&opts, &mut host);
    if budget.is_cancelled() {
        return Err(JobError::Cancelled);
    }
    result?;
    match host.scene {
        Some((scene, textures)) => Ok((scene, textures, host.frames, host.log)),
        None if host.frames == 0 => Err(JobError::Failed(crate::no_image(&program))),
        None => Err(scene_failure(format!(
            "error: frame {} does not exist: the scene makes {} frame{}",
            req.frame,
            host.frames,
            crate::plural(host.frames)
        ))),
    }
}

fn render_failure(e: impl std::fmt::Display) -> JobError {
    JobError::Failed(Failure {
        kind: ErrorKind::Render,
        rendered: format!("error: {e}"),
    })
}

/// Renders `scene` with `aovs` under `budget` (`render` refuses it first when its estimate
/// does not fit).
fn raster(
    scene: &Scene,
    program: Option<&Arc<TextureProgram>>,
    aovs: Vec<Aov>,
    budget: &Arc<Budget>,
) -> Result<Frame, JobError> {
    let textures = program.map(|p| crate::host::evaluator(p.clone(), budget, false, false));
    let opts = RenderOptions {
        aovs,
        budget: Some(budget),
        ..RenderOptions::default()
    };
    let frame = soltex_raster::render(scene, textures.as_deref(), &opts);
    if budget.is_cancelled() {
        return Err(JobError::Cancelled);
    }
    frame.map_err(|e| match e {
        // A texture fault's message is already located in the scene.
        soltex_raster::RenderError::Texture(t) => JobError::Failed(Failure {
            kind: ErrorKind::Render,
            rendered: match program {
                Some(p) => soltex_syntax::diag::render(&p.sources, t.diagnostic(), false),
                None => t.to_string(),
            },
        }),
        e => render_failure(e),
    })
}

fn output_options(scene: &Scene) -> OutputOptions {
    OutputOptions {
        display: DisplayMode::Srgb,
        depth: 8,
        dither: scene.settings.dither,
        compression: PngCompression::Fast,
        ..OutputOptions::default()
    }
}

/// The picture for the page.
pub fn picture(
    args: &ScriptArgs,
    req: &Request,
    budget: &Arc<Budget>,
) -> Result<Picture, JobError> {
    let (scene, program, frames, log) = scene_of(args, req, budget)?;
    let frame = raster(
        &scene,
        program.as_ref(),
        req.aov.into_iter().collect(),
        budget,
    )?;
    let rgba = match req.aov {
        None => {
            let mut px = soltex_image::to_rgba8(&frame, &output_options(&scene));
            for p in px.chunks_exact_mut(4) {
                p[3] = 255;
            }
            px
        }
        Some(_) => aov_colours(&frame),
    };
    Ok(Picture {
        width: frame.width,
        height: frame.height,
        rgba,
        frames,
        log,
    })
}

/// The frame's one AOV layer as colours: depth from white (nearest) to dark grey (farthest),
/// black on the background; a normal as `0.5 + 0.5 n`; a texture coordinate t as RGB clamped
/// to 0..1.
fn aov_colours(frame: &Frame) -> Vec<u8> {
    let n = frame.width as usize * frame.height as usize;
    let mut out = vec![255u8; n * 4];
    let Some(layer) = frame.layers.first() else {
        return out;
    };
    let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    if layer.channels.len() == 1 {
        let finite = || layer.data.iter().copied().filter(|d| d.is_finite());
        let lo = finite().fold(f32::INFINITY, f32::min);
        let hi = finite().fold(f32::NEG_INFINITY, f32::max);
        let span = (hi - lo).max(f32::MIN_POSITIVE);
        for (i, d) in layer.data.iter().enumerate() {
            let g = if d.is_finite() {
                byte(1.0 - 0.8 * (d - lo) / span)
            } else {
                0
            };
            out[i * 4..i * 4 + 3].fill(g);
        }
    } else {
        let normal = layer.name == "normal";
        for (i, v) in layer.data.chunks_exact(3).enumerate() {
            for c in 0..3 {
                let x = if normal { 0.5 + 0.5 * v[c] } else { v[c] };
                out[i * 4 + c] = byte(x);
            }
        }
    }
    out
}

/// The frame as a file to save: PNG (sRGB, 8 bits, as `render` writes it by default) or
/// OpenEXR (linear, with the AOV shown, if any). Never a preview.
pub fn file(
    args: &ScriptArgs,
    req: &Request,
    exr: bool,
    budget: &Arc<Budget>,
) -> Result<Vec<u8>, JobError> {
    let req = Request {
        preview: false,
        ..req.clone()
    };
    let (scene, program, _, _) = scene_of(args, &req, budget)?;
    let aovs = if exr {
        req.aov.into_iter().collect()
    } else {
        Vec::new()
    };
    let frame = raster(&scene, program.as_ref(), aovs, budget)?;
    let bytes = if exr {
        soltex_image::encode_exr(&frame, &output_options(&scene))
    } else {
        soltex_image::encode_png(&frame, &output_options(&scene))
    };
    bytes.map_err(render_failure)
}

/// `pick`'s answer for pixel (x, y) of the full frame asked for.
pub fn pick(
    args: &ScriptArgs,
    req: &Request,
    x: u32,
    y: u32,
    budget: &Arc<Budget>,
) -> Result<String, JobError> {
    let opts = options(args, &req.sets, budget)?;
    let program = Program::load(&args.scene, &opts)?;
    let mut host = OneFrame {
        want: req.frame.max(1),
        inner: crate::host::PickHost::new(crate::cli::ViewArgs::default(), x, y),
    };
    program.run(&opts, &mut host)?;
    match host.inner.result {
        Some(line) => Ok(line.to_string()),
        None => Err(JobError::Failed(crate::no_image(&program))),
    }
}

/// Passes only frame `want` to `inner` (so `pick` answers for the frame the page shows).
struct OneFrame<H> {
    want: u32,
    inner: H,
}

impl<H: Host> Host for OneFrame<H> {
    fn image(&mut self, scene: Image, frame: u32) -> Result<(), HostError> {
        if frame == self.want {
            self.inner.image(scene, 1)
        } else {
            Ok(())
        }
    }
    fn writeln(&mut self, _line: &str) {}
}
