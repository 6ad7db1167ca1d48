//! The multithreaded scanline core and its passes: `Scene` in, [`Frame`] out.
//!
//! # Design
//! A frame is made in three steps.
//!
//! 1. **Setup, once** (`setup`): every triangle of every figure becomes a surface
//!    (world-space plane, barycentric solve, vertex normals) listed in (figure, triangle)
//!    order, so a surface's index *is* its tie-break key. Each is clipped in camera space
//!    against a near plane (10⁻³ of the eye–interest distance), projected, turned into three
//!    edge equations (two-sided: nothing is culled) and binned into bands of 16 rows (of the
//!    region rendered; [`RenderOptions::band_rows`] changes the height): groups of 16
//!    consecutive triangles by the projection of their box, large triangles one by one; each
//!    band projects its groups' triangles again and keeps the pieces that reach it.
//!    Triangles with NaN/infinite vertices or no area are skipped.
//! 2. **Bands, in parallel**: `threads` workers of the pool (`soltex_scene::pool`) claim bands
//!    from an atomic counter.
//!    A band is worked in tiles of at most `setup::TILE_COLS` (256) columns, left to right,
//!    so a worker's depth samples and fragment lists stay cache-sized however wide the image.
//!    Each tile is sampled (`band`): n×n stratified samples per pixel decide which surfaces
//!    own which samples (ties broken by (depth, figure, triangle)); each visible surface of a
//!    pixel becomes one *fragment* with a coverage mask, and its attributes — world point,
//!    normal, dP/dx, dP/dy — are computed once at the centroid of its samples. Shading then
//!    runs once per fragment, in passes over the whole tile (`passes`, `texture`):
//!    material → texture (bump, `MODIFCOUL`) → lighting → fog → composite and resolve.
//!    `BUMP` and `MODIFCOUL` are called once per figure per tile with all of that figure's
//!    fragments (4 bump points each), `FOG` once per tile; `init_text2` tables are filled
//!    before the bands, in parallel z-slices.
//!    Surfaces that may be transparent (a `settransp` figure while `settransparency` is on,
//!    or every figure when `MODIFCOUL` may switch transparency per fragment) keep all their
//!    samples in front of the nearest opaque one, and such pixels are composited per sample
//!    in exact per-sample depth order (Kay–Greenberg transmittance, SPEC §7.4).
//! 3. **Output**: each band writes only its own rows of the [`Frame`] (the frame buffer is
//!    split into disjoint band chunks up front; no `unsafe`).
//!
//! # Regions
//! [`RenderOptions::region`] renders one [`Region`] (a half-open pixel rectangle) of the
//! full frame: the camera and every projection still use the full frame, the region only
//! clips the raster loop (bands span the region's rows and only its columns are sampled),
//! and the [`Frame`]'s buffers hold the region alone ([`Frame::origin`], [`Frame::full`]).
//! Memory is bounded by the region's size plus the scene's geometry ([`estimate_memory`]).
//!
//! **Determinism:** a pixel is a pure function of (scene, absolute x, y, settings). Nothing
//! is stepped from a band's, a span's or the region's start (attributes are evaluated at
//! absolute raster points, bump footprints come from the analytic derivatives dP/dx, dP/dy,
//! texture functions work lane by lane so a fragment's result does not depend on the batch
//! it is in, `init_text2` tables are built over the whole texture box), and no state passes
//! from band to band. So the output is bit-identical, sample for sample and AOV for AOV,
//! whatever the thread count, the band height ([`RenderOptions::band_rows`]) or the region:
//! a region rendered alone equals the same region cropped from the whole frame (tested over
//! the project's photos). Draw order matters only for exact depth ties between figures
//! (coplanar faces), which the lower figure index wins.
//!
//! Errors never panic: a degenerate camera, an image too large, a texture-function fault or
//! a NaN reaching a pixel each come back as a [`RenderError`]. When several bands fail, the
//! error of the topmost band is reported.
//!
//! **Budget:** the run's [`Budget`] ([`RenderOptions::budget`]) is the one place the memory
//! limit lives. A render charges its [`estimate_memory`] (frame, AOVs, setup tables, per-worker
//! band buffers, texture tables) before allocating any of it, through `memory::admit`, the
//! one function that checks a render against the limit, called by `render` alone (callers do
//! not pre-check: a frame too large is refused by its render, before anything of it is
//! allocated), and each worker charges its
//! fragment lists' growth beyond its share of that estimate as they grow (`band::Growth`);
//! everything is given back when the render returns. The budget's deadline is looked at
//! before each band (and by the texture functions per fragment).

// `!(a <= b)` is deliberate throughout: it is true for NaN, which must take the safe branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod frame;
pub use frame::{Frame, Layer};
pub mod region;
pub use region::{Region, RegionError};

mod error;
pub use error::RenderError;
mod memory;
pub use memory::{HARD_MEMORY_LIMIT, estimate_memory, estimate_render_memory};

mod attrs;
mod band;
mod bump;
mod lanes256;
mod passes;
mod pick;
pub mod schedule;
pub use schedule::Schedule;
mod setup;
mod tables;
mod texspace;
mod texture;
pub mod view;

pub use pick::{Pick, pick};

use soltex_scene::{Budget, Scene, TextureFns, pool};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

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
    /// Channels of its layer.
    fn channels(self) -> usize {
        match self {
            Aov::Depth => 1,
            Aov::Normal | Aov::Position | Aov::TexCoord => 3,
        }
    }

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
    /// Render only this rectangle of the full frame (`None` = the whole frame). It must be
    /// non-empty and inside the image ([`Region::check`]), else [`RenderError::Region`].
    /// The result's pixels are bit-identical to the same pixels of the whole frame.
    pub region: Option<Region>,
    /// Rows per band (`None` = 16; 0 counts as 1). The result does not depend on it (tested
    /// with 1, 2, 7, 16); it only trades per-band overhead against per-worker memory and load
    /// balance. Bands start at the region's first row.
    pub band_rows: Option<u32>,
    /// The run's memory and time; `None`: [`HARD_MEMORY_LIMIT`] and no deadline.
    pub budget: Option<&'a Budget>,
    /// When given, the render records its schedule there: per band its worker, CPU time and
    /// work, the serial stages ([`Schedule`], for the scaling analysis; changes no pixel).
    pub schedule: Option<&'a Schedule>,
}

/// Time spent in each stage of a render, in nanoseconds. `setup` is wall time (it runs on
/// the calling thread and, for the texture tables and projection, on short-lived helpers);
/// every other stage is the CPU time of the worker threads that ran it
/// (`CLOCK_THREAD_CPUTIME_ID`), summed over the workers — so waiting for a core on a loaded
/// machine is not counted, and the sum may exceed the wall time only by real parallelism.
#[derive(Debug, Default)]
pub struct StageTimes {
    /// Texture tables, triangle setup and binning (before the bands); wall time.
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
    /// What [`StageTimes::seconds`] measures, for a report's label.
    pub const LABEL: &'static str = "thread CPU time summed over the workers; setup wall time";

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

/// The calling thread's CPU time in nanoseconds (0 where the clock is unavailable).
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if r != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Adds this thread's CPU time since `*t` to `slot` and restarts `*t` (when timing is on).
fn lap(
    times: Option<&StageTimes>,
    slot: fn(&StageTimes) -> &std::sync::atomic::AtomicU64,
    t: &mut u64,
) {
    if let Some(times) = times {
        let now = thread_cpu_ns();
        slot(times).fetch_add(now.saturating_sub(*t), Ordering::Relaxed);
        *t = now;
    }
}

/// Renders `scene` into a [`Frame`]: the whole frame, or [`RenderOptions::region`] of it.
/// `textures` evaluates the scene's texture functions (`None`: it has none); the caller picks
/// the evaluator (the compiled code or the interpreter).
pub fn render(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    opts: &RenderOptions,
) -> Result<Frame, RenderError> {
    let st = &scene.settings;
    let (width, height) = (st.width, st.height);
    if let Some(s) = opts.schedule {
        *s.lock() = schedule::Log::default();
    }
    let mut stamp = Stamp::new(opts.schedule);
    if !(1..=8).contains(&st.antialias) {
        return Err(RenderError::BadSetting(format!(
            "antialias({}) is outside 1..8",
            st.antialias
        )));
    }
    let band_rows = opts.band_rows.unwrap_or(setup::BAND_ROWS).max(1);
    let own_budget;
    let budget = match opts.budget {
        Some(b) => b,
        None => {
            own_budget = Budget::new(HARD_MEMORY_LIMIT);
            &own_budget
        }
    };
    let _estimate = memory::admit(scene, textures, opts, budget)?;
    budget.check_time().map_err(RenderError::Timeout)?;
    // The view of the full frame, always: a region only clips the raster loop.
    let view = view::View::new(&scene.camera, width, height)?;
    let region = match opts.region {
        Some(r) => r.check(width, height).map_err(RenderError::Region)?,
        None => Region::full(width, height),
    };
    let n = st.antialias;
    let pixels = region.pixels() as usize;
    let admit_ns = stamp.lap();

    let t_setup = std::time::Instant::now();
    let prep = tables::prepare(scene, textures, &view, opts.threads)?;
    let tables_ns = stamp.lap();
    let threads = pool::threads(opts.threads);
    let setup = setup::build(scene, &view, region, band_rows, threads);
    let setup_ns = stamp.lap();
    if let Some(times) = opts.stage_times {
        let ns = t_setup.elapsed().as_nanos().min(u64::MAX as u128) as u64;
        times.setup.fetch_add(ns, Ordering::Relaxed);
    }
    let transparency_on = scene.flags.transparency;
    let modcoul_on = scene.flags.modcoul && textures.is_some_and(|t| t.has_modcoul());
    let layer_fig: Vec<bool> = scene
        .figures
        .iter()
        .map(|f| transparency_on && (modcoul_on || f.transp.is_some()))
        .collect();

    // Zeroed (lazily mapped) memory: `resolve` writes every pixel, the background included.
    let mut frame = Frame {
        width: region.width(),
        height: region.height(),
        rgba: vec![[0.0; 4]; pixels],
        layers: Vec::new(),
        origin: (region.x0, region.y0),
        full: (width, height),
    };
    frame.layers = opts.aovs.iter().map(|a| a.layer(pixels)).collect();
    huge_pages(&mut frame.rgba);
    frame
        .layers
        .iter_mut()
        .for_each(|l| huge_pages(&mut l.data));
    let nbands = setup.bins.len();
    let band_px = band_rows as usize * region.width() as usize;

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
            outs.push(Mutex::new(Some(passes::BandOut {
                x0: region.x0,
                width: region.width(),
                rgba,
                layers,
            })));
        }
    }

    let done = AtomicUsize::new(0);
    let ctx = Ctx {
        scene,
        textures,
        raster: band::Raster {
            setup: &setup,
            view: &view,
            layer_fig: &layer_fig,
            n,
            derivatives: texture::runs(scene, textures),
        },
        prep: &prep,
        times: opts.stage_times,
    };
    let allowance = memory::per_worker_bytes(scene, opts.region, band_rows);
    // The bands are claimed busiest first (by the surfaces binned in them, the setup's
    // measure of their work), so that the last ones claimed are short and a worker done
    // early does not wait long for another's last band: in a small frame of a few dozen
    // bands, one band of the middle is several per cent of the frame. The pool still
    // reports the topmost failing band's error, whatever the order and the thread count.
    let order = busiest_first(
        &(0..nbands)
            .map(|b| setup.band_surfaces(b))
            .collect::<Vec<_>>(),
    );
    let frame_ns = stamp.lap();
    let loop_start = std::time::Instant::now();
    let workers = AtomicUsize::new(0);
    let claims: Vec<usize> = if opts.schedule.is_some() {
        let mut c = vec![0; nbands];
        order.iter().enumerate().for_each(|(p, &b)| c[b] = p);
        c
    } else {
        Vec::new()
    };
    let r = pool::try_for_each_in(
        &order,
        threads,
        || {
            let mut w = Work::new(band::Growth {
                charge: budget.charge(0).ok(),
                allowance,
            });
            w.worker = workers.fetch_add(1, Ordering::Relaxed);
            w
        },
        |w, b| {
            let Some(mut out) = outs[b].lock().ok().and_then(|mut g| g.take()) else {
                return Ok(());
            };
            budget.check_time().map_err(RenderError::Timeout)?;
            let start = opts
                .schedule
                .map(|_| (thread_cpu_ns(), loop_start.elapsed(), w.fragments));
            ctx.band(b, w, &mut out)?;
            if let (Some(s), Some((cpu0, wall0, frags0))) = (opts.schedule, start) {
                let rect = setup.band_rect(b);
                let ns = |d: std::time::Duration| d.as_nanos().min(u64::MAX as u128) as u64;
                s.lock().bands.push(schedule::BandRecord {
                    band: b,
                    claim: claims[b],
                    worker: w.worker,
                    rows: (rect.y0, rect.y1),
                    surfaces: setup.band_surfaces(b),
                    entries: setup.bins[b].len(),
                    fragments: w.fragments - frags0,
                    cpu_ns: thread_cpu_ns().saturating_sub(cpu0),
                    start_ns: ns(wall0),
                    end_ns: ns(loop_start.elapsed()),
                });
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = opts.progress {
                p(d, nbands);
            }
            Ok(())
        },
    );
    let bands_wall = stamp.lap().1;
    r?;
    drop(outs);
    if let Some(s) = opts.schedule {
        let finish = stamp.lap();
        let mut log = s.lock();
        log.workers = workers.load(Ordering::Relaxed);
        log.serial = schedule::Serial {
            admit: admit_ns,
            tables: tables_ns,
            setup: setup_ns,
            frame: frame_ns,
            bands_wall,
            finish,
        };
    }
    Ok(frame)
}

/// The caller's CPU and wall clocks between the stages of `render`, when a schedule is
/// recorded (else every lap is zero and no clock is read).
struct Stamp {
    on: bool,
    cpu: u64,
    wall: std::time::Instant,
}

impl Stamp {
    fn new(schedule: Option<&Schedule>) -> Stamp {
        let on = schedule.is_some();
        Stamp {
            on,
            cpu: if on { thread_cpu_ns() } else { 0 },
            wall: std::time::Instant::now(),
        }
    }

    /// (CPU ns, wall ns) since the last lap.
    fn lap(&mut self) -> (u64, u64) {
        if !self.on {
            return (0, 0);
        }
        let (cpu, wall) = (thread_cpu_ns(), std::time::Instant::now());
        let d = (
            cpu.saturating_sub(self.cpu),
            (wall - self.wall).as_nanos().min(u64::MAX as u128) as u64,
        );
        (self.cpu, self.wall) = (cpu, wall);
        d
    }
}

/// Asks the kernel to back the 2 MiB-aligned part of a large zeroed buffer (a frame's RGBA
/// or an AOV layer, not yet touched) with transparent huge pages where it allows them
/// (`MADV_HUGEPAGE`; Linux's default THP mode honours it): the bands then take one page
/// fault per 2 MiB of their rows, not one per 4 KiB. Only the kernel's way of mapping the
/// pages changes, never a byte of them. Measured on the 2-core VM (benches/llvmpipe.md,
/// session 9, scaling): writing a fresh 50 MB buffer costs 39–48 ms of CPU with 4 KiB pages
/// and 9–12 ms with huge ones, 201 MB 173–207 / 31–40 ms (a 2048×1536 frame's bands: −11 %
/// of their least CPU), but 805 MB 660–910 / 460–1240 ms: a first huge frame that large can
/// wait for the kernel to compact memory, so buffers over 256 MiB (and under 32 MiB, where
/// it does not matter) are left as they are, as on other systems and when the kernel refuses.
fn huge_pages<T>(buf: &mut [T]) {
    const HUGE: usize = 2 << 20;
    let bytes = std::mem::size_of_val(buf);
    if !(16 * HUGE..=128 * HUGE).contains(&bytes) {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        let at = buf.as_mut_ptr() as usize;
        let (start, end) = (at.next_multiple_of(HUGE), (at + bytes) / HUGE * HUGE);
        if start < end {
            // Safety: `[start, end)` lies inside `buf`'s allocation (its bounds rounded
            // inwards to 2 MiB), which we borrow mutably; MADV_HUGEPAGE only changes how the
            // kernel backs those pages and preserves their contents (zeros here). Its result
            // is ignored: a refusal leaves 4 KiB pages.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
}

/// Band indices by decreasing number of binned surfaces (`Setup::band_surfaces`), ties by index (deterministic; the
/// order only decides which worker draws which band, never a pixel).
fn busiest_first(surfaces: &[usize]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..surfaces.len()).collect();
    order.sort_by_key(|&b| (std::cmp::Reverse(surfaces[b]), b));
    order
}

/// What every band reads.
struct Ctx<'a> {
    scene: &'a Scene,
    textures: Option<&'a dyn TextureFns>,
    /// The setup, view, layer figures and samples per side the rasteriser and resolve read.
    raster: band::Raster<'a>,
    prep: &'a tables::Prep,
    times: Option<&'a StageTimes>,
}

/// What a worker owns from band to band: its scratch, its fragment lists' budget charge and
/// its CPU clock.
struct Work<'b> {
    raster: band::Scratch,
    frags: band::BandFrags,
    tex: texture::Scratch,
    pts: Vec<glam::Vec3>,
    cols: Vec<glam::Vec3>,
    growth: band::Growth<'b>,
    /// This thread's CPU time at the last [`lap`] (when timing is on).
    clock: u64,
    /// Which worker this is (in the order they started) and the fragments it has made: for
    /// the [`Schedule`].
    worker: usize,
    fragments: u64,
}

impl<'b> Work<'b> {
    fn new(growth: band::Growth<'b>) -> Work<'b> {
        Work {
            raster: band::Scratch::default(),
            frags: band::BandFrags::default(),
            tex: texture::Scratch::default(),
            pts: Vec::new(),
            cols: Vec::new(),
            growth,
            clock: 0,
            worker: 0,
            fragments: 0,
        }
    }
}

impl Ctx<'_> {
    fn band(&self, b: usize, w: &mut Work, out: &mut passes::BandOut) -> Result<(), RenderError> {
        if self.times.is_some() {
            w.clock = thread_cpu_ns();
        }
        for tile in setup::tiles(self.raster.setup.band_rect(b)) {
            self.tile(b, tile, w, out)?;
            w.fragments += w.frags.frags.len() as u64;
        }
        Ok(())
    }

    /// One tile of band `b` (its rows, at most [`setup::TILE_COLS`] of its columns):
    /// fragments, then the shading passes, written into the band's rows.
    fn tile(
        &self,
        b: usize,
        tile: Region,
        w: &mut Work,
        out: &mut passes::BandOut,
    ) -> Result<(), RenderError> {
        let r = band::rasterise(
            &self.raster,
            b,
            tile,
            &mut w.raster,
            &mut w.frags,
            &mut w.growth,
        );
        if let Err(e) = r {
            let rect = self.raster.setup.band_rect(b);
            return Err(RenderError::OutOfMemory(format!(
                "out of memory in the fragment lists of rows {}–{} (a fragment per surface seen in each pixel): this band {e}",
                rect.y0,
                rect.y1 - 1
            )));
        }
        lap(self.times, |s| &s.rasterise, &mut w.clock);
        self.shade(w, out)
    }

    fn shade(&self, w: &mut Work, out: &mut passes::BandOut) -> Result<(), RenderError> {
        let frags = &mut w.frags;
        // The texture coordinate t: for the texture pass and the texcoord AOV only.
        let with_t = self.raster.derivatives || out.layers.iter().any(|(a, _)| *a == Aov::TexCoord);
        passes::material(
            self.scene,
            &mut frags.frags,
            self.scene.flags.transparency,
            with_t,
        );
        texture::texture_pass(
            self.scene,
            self.textures,
            &self.raster.setup.surfs,
            self.prep,
            &mut frags.frags,
            &mut w.tex,
        )?;
        lap(self.times, |s| &s.texture, &mut w.clock);
        passes::lighting(self.scene, self.raster.view, &mut frags.frags);
        lap(self.times, |s| &s.lighting, &mut w.clock);
        passes::fog(
            self.scene,
            self.textures,
            &mut frags.frags,
            &mut w.pts,
            &mut w.cols,
        )?;
        lap(self.times, |s| &s.fog, &mut w.clock);
        let r = passes::resolve(self.scene, &self.raster, frags, out);
        lap(self.times, |s| &s.resolve, &mut w.clock);
        r
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tex_tests;
