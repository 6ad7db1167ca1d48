//! The interface through which the renderer calls the scene's texture functions, and what a
//! fault in them is. Implemented by the script stage (`soltex_script::InterpretedTextures`, the
//! reference interpreter) and by `shade` (`soltex_shade::CompiledTextures`, batched); the
//! caller picks one and hands it to the renderer, which sees only this trait. Knows nothing
//! about how the functions are evaluated.

use glam::Vec3;
use soltex_syntax::Diagnostic;
use std::fmt;

/// A runtime fault inside a texture function (division by zero, NaN, a loop past the per-call
/// limit, the deadline): the located diagnostic as data — its message, the span in the scene's
/// sources (file id and bytes), labels for the calls that led there and notes. It is rendered
/// once, where it is reported (the script stage, with the run's sources), by
/// `soltex_syntax::diag`'s renderer; nothing carries it as text.
#[derive(Clone, Debug, PartialEq)]
pub struct TexFault(Box<Diagnostic>);

impl TexFault {
    pub fn new(diagnostic: Diagnostic) -> TexFault {
        TexFault(Box::new(diagnostic))
    }

    pub fn diagnostic(&self) -> &Diagnostic {
        &self.0
    }

    pub fn into_diagnostic(self) -> Diagnostic {
        *self.0
    }

    pub fn message(&self) -> &str {
        &self.0.message
    }
}

/// The message alone (no location: that needs the sources, see [`TexFault`]).
impl fmt::Display for TexFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0.message)
    }
}

impl std::error::Error for TexFault {}

/// One fragment's inputs and outputs of `MODIFCOUL` (report § ): the procedure may change
/// `color`, `w`, `n`, `tmin`, `tmax`, `m` and `trans`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ModCoulIo {
    /// Normalised texture coordinate t (SPEC §7.1); object coordinates without `init_text`.
    pub old_coord: Vec3,
    /// World position.
    pub coord: Vec3,
    /// Unperturbed normal.
    pub normal: Vec3,
    pub color: Vec3,
    pub w: f32,
    pub n: f32,
    pub tmin: f32,
    pub tmax: f32,
    pub m: f32,
    pub trans: bool,
}

/// The texture functions of one scene, frozen at `image`. `figure` is an index into
/// `Scene::figures`. Every method works on a batch (a span of fragments) at once.
pub trait TextureFns: Send + Sync {
    /// Whether `figure` has a height function (its own from `init_text2`, or the global `BUMP`).
    fn has_bump(&self, figure: usize) -> bool;
    fn has_modcoul(&self) -> bool;
    /// Whether `MODIFCOUL` may change (or fault on) the fragments of `figure`; `false` lets the
    /// renderer skip the call. A back end that specialises per figure knows when the code
    /// left for a figure is empty.
    fn modcoul_acts_on(&self, _figure: usize) -> bool {
        self.has_modcoul()
    }
    fn has_fog(&self) -> bool;
    /// Height at each normalised texture coordinate `t[i]` for `figure`.
    fn bump(&self, figure: usize, t: &[Vec3], out: &mut [f32]) -> Result<(), TexFault>;
    /// `bump` in structure-of-arrays form: the height at `(x[i], y[i], z[i])` into `out[i]`,
    /// for `i < out.len()` (every slice at least that long). The renderer's bump pass calls
    /// this one; the default goes through [`TextureFns::bump`], a batched back end reads the
    /// columns as they are.
    fn bump_soa(
        &self,
        figure: usize,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        out: &mut [f32],
    ) -> Result<(), TexFault> {
        let n = out.len();
        let t: Vec<Vec3> = (0..n).map(|i| Vec3::new(x[i], y[i], z[i])).collect();
        self.bump(figure, &t, out)
    }
    /// `MODIFCOUL` on each fragment of `figure`.
    fn modifcoul(&self, figure: usize, io: &mut [ModCoulIo]) -> Result<(), TexFault>;
    /// `FOG(point, eye, colour)` on each lit fragment; `colors` is changed in place.
    fn fog(&self, eye: Vec3, points: &[Vec3], colors: &mut [Vec3]) -> Result<(), TexFault>;
    /// Bytes one rendering thread's evaluation holds while it runs (register files, local
    /// arrays, batch buffers): the renderer charges this per worker to the run's budget with
    /// its estimate. The compiled code (soltex-shade) reports its register file, code and tables;
    /// the interpreter's frames are charged by the interpreter itself, hence 0 by default.
    fn working_set_bytes(&self) -> u64 {
        0
    }
}

impl fmt::Debug for dyn TextureFns {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("TextureFns")
    }
}
