//! The texture pass over a band's fragments: the normal perturbation of Chapter II (SPEC
//! §7.2, through `bump`) and `MODIFCOUL` (SPEC §7.4). Calls the scene's texture functions only
//! through `TextureFns`, in batches. Knows nothing about rasterisation, lighting or
//! compositing.

use crate::RenderError;
use crate::band::Frag;
use crate::bump;
use crate::setup::Surfs;
use crate::tables::{Prep, bumps};
use soltex_scene::{ModCoulIo, Scene, TextureFns};

// `passes` reads texture coordinates from here.
pub use crate::texspace::tex_coord;

/// Per-worker scratch of the texture pass.
#[derive(Default)]
pub struct Scratch {
    order: Vec<u32>,
    /// 0, 1, 2, …: the run of a band of one figure.
    identity: Vec<u32>,
    /// Per figure: where its fragments start in `order` (and the fill cursor).
    start: Vec<u32>,
    next: Vec<u32>,
    bump: bump::Scratch,
    io: Vec<ModCoulIo>,
}

/// Whether [`texture_pass`] does anything in a frame of `scene`: texture functions, and the
/// texture or the `MODIFCOUL` switch on. It is the only reader of the fragments' dP/dx and
/// dP/dy, which the rasteriser leaves out otherwise (`band::Raster::derivatives`).
pub fn runs(scene: &Scene, textures: Option<&dyn TextureFns>) -> bool {
    let f = &scene.flags;
    textures.is_some_and(|t| f.texture || (f.modcoul && t.has_modcoul()))
}

/// The texture pass: bump (when `settexture` is on and the figure has a texture space and a
/// height function), then `MODIFCOUL` (when `setmodcoul` is on and the scene defines one).
/// Fragments are grouped by figure and each texture function is called once per figure per
/// band, with every fragment of that figure in the band.
pub fn texture_pass(
    scene: &Scene,
    textures: Option<&dyn TextureFns>,
    surfs: &Surfs<'_>,
    prep: &Prep,
    frags: &mut [Frag],
    sc: &mut Scratch,
) -> Result<(), RenderError> {
    let Some(tex) = textures else {
        return Ok(());
    };
    if !runs(scene, textures) || frags.is_empty() {
        return Ok(());
    }
    let modcoul = scene.flags.modcoul && tex.has_modcoul();
    let cx = FigCtx {
        scene,
        textures,
        tex,
        modcoul,
        surfs,
        prep,
    };
    // One figure in the band (the usual case: a single object, or bands that one figure
    // covers): its run is every fragment in band order, what the grouping below would give,
    // without the counting sort's two more passes over the 176-byte fragments (callgrind,
    // photo 20 at aa 4: the grouping was 10.7 M instructions).
    let first = frags[0].fig;
    if frags.iter().all(|f| f.fig == first) {
        // `identity` holds 0, 1, 2, … (kept between bands, grown when a band is longer).
        let n = frags.len();
        if sc.identity.len() < n {
            sc.identity = (0..n as u32).collect();
        }
        let run = &sc.identity[..n];
        return cx.figure(first as usize, run, frags, &mut sc.bump, &mut sc.io);
    }
    // The fragments grouped by figure, in band order within a figure: a counting sort
    // (figures are few; a comparison sort reading `fig` through the index cost 4 % of a
    // frame with several figures).
    let nfig = frags.iter().map(|f| f.fig as usize + 1).max().unwrap_or(0);
    sc.start.clear();
    sc.start.resize(nfig + 1, 0);
    for f in frags.iter() {
        sc.start[f.fig as usize + 1] += 1;
    }
    for k in 1..=nfig {
        sc.start[k] += sc.start[k - 1];
    }
    sc.order.clear();
    sc.order.resize(frags.len(), 0);
    sc.next.clear();
    sc.next.extend_from_slice(&sc.start[..nfig]);
    for (i, f) in frags.iter().enumerate() {
        let slot = &mut sc.next[f.fig as usize];
        sc.order[*slot as usize] = i as u32;
        *slot += 1;
    }
    for fig in 0..nfig {
        let run = &sc.order[sc.start[fig] as usize..sc.start[fig + 1] as usize];
        if !run.is_empty() {
            cx.figure(fig, run, frags, &mut sc.bump, &mut sc.io)?;
        }
    }
    Ok(())
}

/// What the texture pass of one band reads, whichever figure it treats.
struct FigCtx<'a> {
    scene: &'a Scene,
    textures: Option<&'a dyn TextureFns>,
    tex: &'a dyn TextureFns,
    /// `MODIFCOUL` is on and the scene defines one.
    modcoul: bool,
    surfs: &'a Surfs<'a>,
    prep: &'a Prep,
}

impl FigCtx<'_> {
    /// Bump, then `MODIFCOUL`, on the fragments `run` of figure `fig` (not empty).
    fn figure(
        &self,
        fig: usize,
        run: &[u32],
        frags: &mut [Frag],
        bump_sc: &mut bump::Scratch,
        io: &mut Vec<ModCoulIo>,
    ) -> Result<(), RenderError> {
        let scene = self.scene;
        if let Some((ts, tex)) = bumps(scene, self.textures, fig) {
            let cx = bump::Ctx {
                scene,
                surfs: self.surfs,
                prep: self.prep,
                fig,
                ts,
                tex,
            };
            bump::bump_run(&cx, run, frags, bump_sc)?;
        }
        if self.modcoul && self.tex.modcoul_acts_on(fig) {
            modcoul_run(scene, self.tex, fig, run, frags, io)?;
        }
        Ok(())
    }
}

/// `MODIFCOUL` on one figure's fragments (SPEC §7.4): it may change colour, W, n and the
/// transparency parameters of each fragment. Inputs: `old_coord` = t (object coordinates —
/// the figure's world coordinates as drawn — when it has no texture space), `coord` = the
/// world point, `normal` = the unperturbed normal (facing the eye), the figure's colour, the
/// face's W and n, the figure's `settransp` values (0, 0, 0 when it has none: a fragment
/// that MODIFCOUL makes transparent without setting them is opaque, T = 0) and
/// `trans = figure has settransp`. The returned `trans` only counts while
/// `settransparency(true)`.
fn modcoul_run(
    scene: &Scene,
    tex: &dyn TextureFns,
    fig: usize,
    run: &[u32],
    frags: &mut [Frag],
    io: &mut Vec<ModCoulIo>,
) -> Result<(), RenderError> {
    io.clear();
    let has_transp = scene.figures.get(fig).is_some_and(|f| f.transp.is_some());
    io.extend(run.iter().map(|&i| {
        let f = &frags[i as usize];
        ModCoulIo {
            old_coord: f.t,
            coord: f.p,
            normal: f.n,
            color: f.color,
            w: f.w,
            n: f.nexp,
            tmin: f.tmin,
            tmax: f.tmax,
            m: f.m,
            trans: has_transp,
        }
    }));
    tex.modifcoul(fig, io).map_err(RenderError::Texture)?;
    let on = scene.flags.transparency;
    for (r, &i) in io.iter().zip(run) {
        let f = &mut frags[i as usize];
        f.color = r.color;
        f.w = r.w;
        f.nexp = r.n;
        f.tmin = r.tmin;
        f.tmax = r.tmax;
        f.m = r.m;
        f.trans = on && r.trans;
    }
    Ok(())
}
