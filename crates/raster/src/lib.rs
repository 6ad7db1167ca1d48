//! The multithreaded scanline core and its passes: `Scene` in, [`Frame`] out.
//!
//! # Design
//! A frame is made in three steps.
//!
//! 1. **Setup, once** (`setup`): every triangle of every figure becomes a surface
//!    (world-space plane, barycentric solve, vertex normals) listed in (figure, triangle)
//!    order, so a surface's index *is* its tie-break key. Each is clipped in camera space
//!    against a near plane (10⁻³ of the eye–interest distance), projected, turned into three
//!    edge equations (two-sided: nothing is culled) and binned into bands of 16 rows.
//!    Triangles with NaN/infinite vertices or no area are skipped.
//! 2. **Bands, in parallel**: a pool of `threads` workers claims bands from an atomic counter.
//!    Each band is sampled (`band`): n×n stratified samples per pixel decide which surfaces
//!    own which samples (ties broken by (depth, figure, triangle)); each visible surface of a
//!    pixel becomes one *fragment* with a coverage mask, and its attributes — world point,
//!    normal, dP/dx, dP/dy — are computed once at the centroid of its samples. Shading then
//!    runs once per fragment, in passes over the whole band (`passes`, `texture`):
//!    material → texture (bump, `MODIFCOUL`) → lighting → fog → composite and resolve.
//!    `BUMP` and `MODIFCOUL` are called once per figure per band with all of that figure's
//!    fragments (4 bump points each), `FOG` once per band; `init_text2` tables are filled
//!    before the bands, in parallel z-slices.
//!    Surfaces that may be transparent (a `settransp` figure while `settransparency` is on,
//!    or every figure when `MODIFCOUL` may switch transparency per fragment) keep all their
//!    samples in front of the nearest opaque one, and such pixels are composited per sample
//!    in exact per-sample depth order (Kay–Greenberg transmittance, SPEC §7.4).
//! 3. **Output**: each band writes only its own rows of the [`Frame`] (the frame buffer is
//!    split into disjoint band chunks up front; no `unsafe`).
//!
//! **Determinism:** no result depends on which thread rendered a band; the output is
//! bit-identical for any thread count. Draw order matters only for exact depth ties between
//! figures (coplanar faces), which the lower figure index wins.
//!
//! Errors never panic: a degenerate camera, an image too large, a texture-function fault or
//! a NaN reaching a pixel each come back as a [`RenderError`]. When several bands fail, the
//! error of the topmost band is reported.
//!
//! **Budget:** the run's [`Budget`] ([`RenderOptions::budget`]) is the one place the memory
//! limit lives. A render charges its [`estimate_memory`] (frame, AOVs, setup tables, per-worker
//! band buffers, texture tables) before allocating any of it, and each worker charges its
//! fragment lists' growth beyond its share of that estimate as they grow (`band::Growth`);
//! everything is given back when the render returns. The budget's deadline is looked at
//! before each band (and by the texture functions per fragment).

// `!(a <= b)` is deliberate throughout: it is true for NaN, which must take the safe branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod frame;
pub use frame::{Frame, Layer};

mod band;
mod bump;
mod passes;
mod pick;
mod setup;
mod texture;
pub mod view;

pub use pick::{Pick, pick};

use soltex_scene::{Budget, OverBudget, Scene, TexFault, TimedOut};
use std::fmt;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// An extra per-pixel layer the caller wants in the [`Frame`] (see [`Layer`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Aov {
    /// Distance along the line of sight of the nearest surface (infinity on the background).
    Depth,
    /// The shading normal of the nearest surface, world space (0 on the background).
    Normal,
    /// The world point of the nearest surface (0 on the background).
    Position,
    /// t of the nearest surface (SPEC §7.1); 0 for a figure without a texture space and on
    /// the background.
    TexCoord,
}

impl Aov {
    fn layer(self, pixels: usize) -> Layer {
        let (name, channels): (&'static str, &'static [&'static str]) = match self {
            Aov::Depth => ("depth", &["Z"]),
            Aov::Normal => ("normal", &["X", "Y", "Z"]),
            Aov::Position => ("position", &["X", "Y", "Z"]),
            Aov::TexCoord => ("texcoord", &["X", "Y", "Z"]),
        };
        Layer {
            name,
            channels,
            data: vec![0.0; pixels * channels.len()],
        }
    }
}

/// How to render.
#[derive(Clone, Default)]
pub struct RenderOptions<'a> {
    /// Worker threads; 0 = all cores.
    pub threads: usize,
    pub aovs: Vec<Aov>,
    /// Called after each band with (bands done, total bands), from any worker thread.
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
    /// When given, the time of each stage is added to it (`soltex render -v`).
    pub stage_times: Option<&'a StageTimes>,
    /// The run's memory and time; `None`: [`HARD_MEMORY_LIMIT`] and no deadline.
    pub budget: Option<&'a Budget>,
}

/// Time spent in each stage of a render, in nanoseconds, summed over the workers (so the
/// parallel stages add up to more than the wall time).
#[derive(Debug, Default)]
pub struct StageTimes {
    /// Texture tables, triangle setup and binning (before the bands).
    pub setup: std::sync::atomic::AtomicU64,
    /// Coverage samples and fragment lists.
    pub rasterise: std::sync::atomic::AtomicU64,
    /// Materials and the texture pass (bump, MODIFCOUL).
    pub texture: std::sync::atomic::AtomicU64,
    pub lighting: std::sync::atomic::AtomicU64,
    pub fog: std::sync::atomic::AtomicU64,
    /// Transparency composite and resolve to pixels.
    pub resolve: std::sync::atomic::AtomicU64,
}

impl StageTimes {
    /// `(name, seconds)` per stage, in pipeline order.
    pub fn seconds(&self) -> [(&'static str, f64); 6] {
        let s = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed) as f64 * 1e-9;
        [
            ("setup", s(&self.setup)),
            ("rasterise", s(&self.rasterise)),
            ("texture", s(&self.texture)),
            ("lighting", s(&self.lighting)),
            ("fog", s(&self.fog)),
            ("resolve", s(&self.resolve)),
        ]
    }
}

/// Adds the time since `*t` to `slot` and restarts `*t` (when timing is on).
fn lap(
    times: Option<&StageTimes>,
    slot: fn(&StageTimes) -> &std::sync::atomic::AtomicU64,
    t: &mut std::time::Instant,
) {
    if let Some(times) = times {
        let now = std::time::Instant::now();
        slot(times).fetch_add((now - *t).as_nanos() as u64, Ordering::Relaxed);
        *t = now;
    }
}

/// Why a render failed.
#[derive(Clone, Debug, PartialEq)]
pub enum RenderError {
    /// The render's estimate does not fit in the budget.
    TooLarge {
        /// "rendering 767×575 at antialias 1".
        what: String,
        needed_bytes: u64,
        in_use: u64,
        limit: u64,
    },
    /// A band's fragment lists grew past the budget (says which band).
    OutOfMemory(String),
    /// The budget's deadline passed during the render.
    Timeout(TimedOut),
    /// A texture function failed; the message is already located in the scene file.
    Texture(TexFault),
    /// A camera or image setting that defines no picture (eye = interest, up parallel to the
    /// line of sight, empty window or viewport, empty image, …).
    Degenerate(String),
    /// A NaN or infinite colour reached a pixel (says which pixel and figure), or a height
    /// function returned one (says which figure and t). Texture functions that detect their
    /// own NaN report it as [`RenderError::Texture`] with the scene location instead.
    NaN(String),
    /// A setting outside its range (e.g. `antialias` outside 1..=8).
    BadSetting(String),
    /// `pick` was asked for a pixel outside the image.
    PixelOutside {
        x: u32,
        y: u32,
        width: u32,
        height: u32,
    },
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::TooLarge {
                what,
                needed_bytes,
                in_use,
                limit,
            } => write!(
                f,
                "{what} {}",
                OverBudget {
                    requested: *needed_bytes,
                    in_use: *in_use,
                    limit: *limit
                }
            ),
            RenderError::OutOfMemory(m) => write!(f, "{m}"),
            RenderError::Timeout(t) => write!(f, "{t}"),
            RenderError::Texture(t) => write!(f, "{t}"),
            RenderError::Degenerate(m) => write!(f, "degenerate view: {m}"),
            RenderError::NaN(m) => write!(f, "{m}"),
            RenderError::BadSetting(m) => write!(f, "{m}"),
            RenderError::PixelOutside {
                x,
                y,
                width,
                height,
            } => {
                write!(f, "pixel ({x}, {y}) is outside the {width}×{height} image")
            }
        }
    }
}

impl std::error::Error for RenderError {}

/// The budget of a render given none (a sanity bound; the CLI passes the run's budget, sized
/// by `--max-memory`).
pub const HARD_MEMORY_LIMIT: u64 = 1 << 40;

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Approximate bytes a render of `scene` will need: the frame with every AOV, the setup
/// tables, per-worker band buffers (one per core, at the scene's antialiasing) with the
/// texture functions' working set ([`soltex_scene::TextureFns::working_set_bytes`]) and the
/// bump tables. Grows with the image size, the antialiasing and the scene.
pub fn estimate_memory(scene: &Scene) -> u64 {
    let s = &scene.settings;
    let (w, h) = (s.width as u64, s.height as u64);
    let pixels = w.saturating_mul(h);
    let frame = pixels.saturating_mul(16 + 40);
    let tris: u64 = scene.figures.iter().map(|f| f.mesh.tris.len() as u64).sum();
    let setup_bytes = tris.saturating_mul(std::mem::size_of::<setup::Surf>() as u64 + 24 + 2 * 120);
    // The texture functions' working set, per worker (the compiled code's registers).
    let texture_ws = scene.textures.as_ref().map_or(0, |t| t.working_set_bytes());
    let per_worker = per_worker_bytes(scene).saturating_add(texture_ws);
    let tables: u64 = scene
        .figures
        .iter()
        .filter_map(|f| f.texture.as_ref()?.table_size)
        .map(|n| (n.min(texture::MAX_TABLE) as u64).pow(3) * 4)
        .sum();
    frame
        .saturating_add(setup_bytes)
        .saturating_add(per_worker.saturating_mul(cores() as u64))
        .saturating_add(tables)
}

/// A worker's band buffers as [`estimate_memory`] counts them: the depth buffer per sample
/// and about two fragments per pixel.
fn per_worker_bytes(scene: &Scene) -> u64 {
    let s = &scene.settings;
    let aa = s.antialias.clamp(1, 8) as u64;
    let band_pixels = (s.width as u64).saturating_mul(setup::BAND_ROWS as u64);
    band_pixels.saturating_mul(aa * aa * 8 + 2 * band::FRAG_BYTES + 24)
}

/// Renders `scene` into a [`Frame`].
pub fn render(scene: &Scene, opts: &RenderOptions) -> Result<Frame, RenderError> {
    let st = &scene.settings;
    let (width, height) = (st.width, st.height);
    if !(1..=8).contains(&st.antialias) {
        return Err(RenderError::BadSetting(format!(
            "antialias({}) is outside 1..8",
            st.antialias
        )));
    }
    let own_budget;
    let budget = match opts.budget {
        Some(b) => b,
        None => {
            own_budget = Budget::new(HARD_MEMORY_LIMIT);
            &own_budget
        }
    };
    let needed = estimate_memory(scene);
    let _estimate = budget.charge(needed).map_err(|e| RenderError::TooLarge {
        what: format!(
            "rendering {}×{} at antialias {}",
            width, height, st.antialias
        ),
        needed_bytes: needed,
        in_use: e.in_use,
        limit: e.limit,
    })?;
    budget.check_time().map_err(RenderError::Timeout)?;
    let view = view::View::new(&scene.camera, width, height)?;
    let n = st.antialias;
    let pixels = width as usize * height as usize;

    let mut t_setup = std::time::Instant::now();
    let prep = texture::prepare(scene, &view, opts.threads)?;
    let threads = if opts.threads == 0 {
        cores()
    } else {
        opts.threads
    };
    let setup = setup::build(scene, &view, height, threads);
    lap(opts.stage_times, |s| &s.setup, &mut t_setup);
    let transparency_on = scene.flags.transparency;
    let modcoul_on =
        scene.flags.modcoul && scene.textures.as_ref().is_some_and(|t| t.has_modcoul());
    let layer_fig: Vec<bool> = scene
        .figures
        .iter()
        .map(|f| transparency_on && (modcoul_on || f.transp.is_some()))
        .collect();

    // Zeroed (lazily mapped) memory: `resolve` writes every pixel, the background included.
    let mut frame = Frame {
        width,
        height,
        rgba: vec![[0.0; 4]; pixels],
        layers: Vec::new(),
    };
    frame.layers = opts.aovs.iter().map(|a| a.layer(pixels)).collect();
    let nbands = setup.bins.len();
    let band_px = setup::BAND_ROWS as usize * width as usize;

    // Split the frame into disjoint band chunks: each band writes only its own rows.
    let mut outs: Vec<Mutex<Option<passes::BandOut>>> = Vec::with_capacity(nbands);
    {
        let mut layer_chunks: Vec<_> = frame
            .layers
            .iter_mut()
            .zip(&opts.aovs)
            .map(|(l, a)| (*a, l.data.chunks_mut(band_px * l.channels.len())))
            .collect();
        for rgba in frame.rgba.chunks_mut(band_px) {
            let layers = layer_chunks
                .iter_mut()
                .filter_map(|(a, it)| Some((*a, it.next()?)))
                .collect();
            outs.push(Mutex::new(Some(passes::BandOut { rgba, layers })));
        }
    }

    let threads = if opts.threads == 0 {
        cores()
    } else {
        opts.threads
    }
    .clamp(1, nbands.max(1));
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let errors: Mutex<Vec<(usize, RenderError)>> = Mutex::new(Vec::new());
    let ctx = Ctx {
        scene,
        view: &view,
        setup: &setup,
        layer_fig: &layer_fig,
        prep: &prep,
        n,
        width,
        height,
        times: opts.stage_times,
    };
    let allowance = per_worker_bytes(scene);
    let worker = || {
        let mut scratch = Work::default();
        let mut growth = band::Growth {
            charge: budget.charge(0).ok(),
            allowance,
        };
        loop {
            // Check for failure before claiming: a claimed band is always rendered, so the
            // topmost failing band is always found.
            if failed.load(Ordering::Relaxed) {
                break;
            }
            let b = next.fetch_add(1, Ordering::Relaxed);
            if b >= nbands {
                break;
            }
            let out = outs[b].lock().ok().and_then(|mut g| g.take());
            let Some(mut out) = out else { continue };
            let r = budget
                .check_time()
                .map_err(RenderError::Timeout)
                .and_then(|()| ctx.band(b, &mut scratch, &mut out, &mut growth));
            if let Err(e) = r {
                failed.store(true, Ordering::Relaxed);
                if let Ok(mut v) = errors.lock() {
                    v.push((b, e));
                }
                break;
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = opts.progress {
                p(d, nbands);
            }
        }
    };
    if threads == 1 {
        worker();
    } else {
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(worker);
            }
        });
    }
    drop(outs);
    let mut errors = errors.into_inner().unwrap_or_default();
    errors.sort_by_key(|e| e.0);
    if let Some((_, e)) = errors.into_iter().next() {
        return Err(e);
    }
    Ok(frame)
}

/// What every band reads.
struct Ctx<'a> {
    scene: &'a Scene,
    view: &'a view::View,
    setup: &'a setup::Setup,
    layer_fig: &'a [bool],
    prep: &'a texture::Prep,
    n: u32,
    width: u32,
    height: u32,
    times: Option<&'a StageTimes>,
}

/// Per-worker scratch.
#[derive(Default)]
struct Work {
    raster: band::Scratch,
    frags: band::BandFrags,
    tex: texture::Scratch,
    pts: Vec<glam::Vec3>,
    cols: Vec<glam::Vec3>,
}

impl Ctx<'_> {
    fn band(
        &self,
        b: usize,
        w: &mut Work,
        out: &mut passes::BandOut,
        growth: &mut band::Growth<'_>,
    ) -> Result<(), RenderError> {
        let mut t = std::time::Instant::now();
        let mut frags = std::mem::take(&mut w.frags);
        let r = band::rasterise(
            self.setup,
            self.view,
            self.layer_fig,
            self.width,
            self.height,
            self.n,
            b,
            &mut w.raster,
            &mut frags,
            growth,
        );
        if let Err(e) = r {
            let y0 = b as u32 * setup::BAND_ROWS;
            let y1 = (y0 + setup::BAND_ROWS).min(self.height);
            return Err(RenderError::OutOfMemory(format!(
                "out of memory in the fragment lists of rows {y0}–{} (a fragment per surface seen in each pixel): this band {e}",
                y1 - 1
            )));
        }
        lap(self.times, |s| &s.rasterise, &mut t);
        let r = self.shade(&mut frags, w, out, &mut t);
        w.frags = frags;
        r
    }

    fn shade(
        &self,
        frags: &mut band::BandFrags,
        w: &mut Work,
        out: &mut passes::BandOut,
        t: &mut std::time::Instant,
    ) -> Result<(), RenderError> {
        passes::material(self.scene, &mut frags.frags, self.scene.flags.transparency);
        texture::texture_pass(
            self.scene,
            &self.setup.surfs,
            self.prep,
            &mut frags.frags,
            &mut w.tex,
        )?;
        lap(self.times, |s| &s.texture, t);
        passes::lighting(self.scene, self.view, &mut frags.frags);
        lap(self.times, |s| &s.lighting, t);
        passes::fog(self.scene, &mut frags.frags, &mut w.pts, &mut w.cols)?;
        lap(self.times, |s| &s.fog, t);
        let r = passes::resolve(
            self.scene,
            self.view,
            self.setup,
            frags,
            self.layer_fig,
            self.width,
            self.n,
            out,
        );
        lap(self.times, |s| &s.resolve, t);
        r
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tex_tests;
