//! What a render needs in memory ([`estimate_memory`]) and [`admit`], the one place a render
//! is checked against the run's memory limit. Knows nothing about how the bytes are used.

use crate::{Aov, Region, RenderError, RenderOptions, band, setup, tables};
use soltex_scene::{Budget, Charge, Scene, TextureFns, pool};

/// The budget of a render given none (a sanity bound; the CLI passes the run's budget, sized
/// by `--max-memory`).
pub const HARD_MEMORY_LIMIT: u64 = 1 << 40;

/// Approximate bytes a render of `region` of `scene` (`None` = the whole frame) will need,
/// without AOVs, one worker per core, bands of the default height: the frame's RGBA (16 bytes
/// a pixel), the setup tables (per triangle), per-worker band buffers (the depth samples at
/// the scene's antialiasing and 1.25 fragments per pixel, as wide as the region) with the
/// texture functions' working set ([`soltex_scene::TextureFns::working_set_bytes`]) and the
/// bump tables. Within 1.25× of the measured peak (`tests/memory.rs`); for exactly the
/// options of a render, [`estimate_render_memory`]. A region that is not inside the image
/// counts as its part inside it.
pub fn estimate_memory(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    region: Option<Region>,
) -> u64 {
    estimate(
        scene,
        textures,
        region,
        setup::BAND_ROWS,
        pool::threads(0),
        &[],
    )
}

/// The bytes [`render`] charges to the budget for `scene` with `textures` and `opts` (its region, band
/// height, thread count and AOVs): what [`estimate_memory`] counts, for exactly these options.
pub fn estimate_render_memory(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    opts: &RenderOptions,
) -> u64 {
    estimate(
        scene,
        textures,
        opts.region,
        opts.band_rows.unwrap_or(setup::BAND_ROWS).max(1),
        pool::threads(opts.threads),
        &opts.aovs,
    )
}

/// The region's size as [`estimate`] counts it (its part inside the image).
fn region_size(scene: &Scene, region: Option<Region>) -> (u64, u64) {
    let s = &scene.settings;
    let r = region.unwrap_or(Region::full(s.width, s.height));
    (
        r.x1.min(s.width).saturating_sub(r.x0) as u64,
        r.y1.min(s.height).saturating_sub(r.y0) as u64,
    )
}

fn estimate(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    region: Option<Region>,
    band_rows: u32,
    threads: usize,
    aovs: &[Aov],
) -> u64 {
    let (w, h) = region_size(scene, region);
    let pixels = w.saturating_mul(h);
    // The frame's RGBA (f32 × 4) and each AOV layer's channels (f32 each).
    let channels: u64 = aovs.iter().map(|a| a.channels() as u64).sum();
    let frame = pixels.saturating_mul(16 + 4 * channels);
    let tris: u64 = scene.figures.iter().map(|f| f.mesh.tris.len() as u64).sum();
    // Per group of `setup::GROUP` triangles: about two band-bin entries (a group index each),
    // twice over while the per-thread bins are appended to the first part's (one part with
    // one thread). Nothing else: surfaces are read from the scene's meshes by index and each
    // band projects its own pieces again (per worker). The 4M-triangle sphere at 1280×1024
    // aa 4 (benches/llvmpipe.md, session 8) adds 52.2 MB at one thread and 83.8 MB at two to
    // the process's peak; this estimate says 57.7 and 94.4.
    let groups = tris.div_ceil(setup::GROUP as u64);
    let setup_bytes = groups.saturating_mul(if threads > 1 { 16 } else { 8 });
    // The texture functions' working set, per worker (the compiled code's registers).
    let texture_ws = textures.map_or(0, |t| t.working_set_bytes());
    let per_worker = per_worker_bytes(scene, region, band_rows).saturating_add(texture_ws);
    let nbands = h.div_ceil(band_rows.max(1) as u64).max(1);
    let workers = (threads.max(1) as u64).min(nbands);
    let tables: u64 = scene
        .figures
        .iter()
        .filter_map(|f| f.texture.as_ref()?.table_size)
        .map(|n| (n.min(tables::MAX_TABLE) as u64).pow(3) * 4)
        .sum();
    frame
        .saturating_add(setup_bytes)
        .saturating_add(per_worker.saturating_mul(workers))
        .saturating_add(tables)
}

/// A worker's band buffers as [`estimate_memory`] counts them: the depth buffer per sample,
/// [`band::FRAGS_PER_PIXEL`] fragments per pixel (deeper pixels are charged as their lists
/// grow, `band::Growth`) and the band's projected pieces: six times a band's share of the
/// triangles, at most one per triangle (a generated sphere's busiest band, by its poles,
/// holds five times the average: measured, benches/llvmpipe.md, session 8).
pub(crate) fn per_worker_bytes(scene: &Scene, region: Option<Region>, band_rows: u32) -> u64 {
    let (w, h) = region_size(scene, region);
    let aa = scene.settings.antialias.clamp(1, 8) as u64;
    let rows = band_rows.clamp(1, h.max(1) as u32) as u64;
    let band_pixels = w.min(setup::TILE_COLS as u64) * rows;
    let tris: u64 = scene.figures.iter().map(|f| f.mesh.tris.len() as u64).sum();
    let nbands = h.div_ceil(rows).max(1);
    let pieces = (tris.saturating_mul(6) / nbands).min(tris)
        * (std::mem::size_of::<setup::ScreenTri>() as u64 + 4);
    band_pixels
        .saturating_mul(aa * aa * 8 + band::FRAGS_PER_PIXEL * band::FRAG_BYTES / 4 + 4)
        .saturating_add(pieces)
}

/// The one memory check of a render: charges [`estimate_render_memory`] of `scene` with
/// `textures` and `opts` to `budget`, or refuses with [`RenderError::TooLarge`] ("rendering
/// 767×575 at antialias 1 needs …"). [`render`](crate::render) is its one caller and holds
/// the charge while it works: nothing of the frame is allocated before it.
pub(crate) fn admit<'b>(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    opts: &RenderOptions,
    budget: &'b Budget,
) -> Result<Charge<'b>, RenderError> {
    let needed = estimate_render_memory(scene, textures, opts);
    let st = &scene.settings;
    budget.charge(needed).map_err(|e| RenderError::TooLarge {
        what: match opts.region {
            Some(r) => format!(
                "rendering the region {r} of {}×{} at antialias {}",
                st.width, st.height, st.antialias
            ),
            None => format!(
                "rendering {}×{} at antialias {}",
                st.width, st.height, st.antialias
            ),
        },
        needed_bytes: needed,
        in_use: e.in_use,
        limit: e.limit,
    })
}
