//! [`InterpretedTextures`]: the scene's texture functions (BUMP, MODIFCOUL, FOG and the
//! `init_text2` height functions) evaluated by the reference interpreter over the globals
//! frozen at `image` (SPEC §5). It is the [`TextureFns`] the renderer gets from the script
//! stage, and what crate shade finds (through `as_any`) to compile from.
//!
//! Thread-safe without locks: the program and the frozen globals are shared read-only
//! (`Arc`), and every batch call builds its own interpreter with its own value stack. Each
//! fragment gets a fresh iteration budget (`texture_iteration_limit`, loop iterations and
//! calls together); the run's [`Budget`] is shared (its deadline is looked at before each
//! fragment, a timeout is located at the function). Faults become
//! [`TexFault`]s holding the rendered, located diagnostic. Knows nothing about rasterising.

use crate::hir::{Hir, RoutineId};
use crate::interp::{FigBump, Globals, Interp, Limits, NoWorld, RtError};
use crate::value::{RoutineVal, Value};
use glam::{DVec3, Vec3};
use soltex_scene::{Budget, ModCoulIo, TexFault, TextureFns};
use soltex_syntax::SourceMap;
use std::sync::Arc;

/// Nested calls allowed inside one texture evaluation. Texture functions run on the
/// renderer's threads (ordinary stacks), so this is kept modest; each interpreted call level
/// costs a few kilobytes of native stack.
pub const TEXTURE_DEPTH_LIMIT: u32 = 64;

/// The note of a timeout in a texture function (looked at once per fragment).
const RUNNING: &str = "this texture function was running when the time ran out";

/// One drawn figure as the texture functions see it.
#[derive(Clone, Debug)]
pub struct FigureTex {
    /// `putnamefig`'s name (as given, trailing blanks kept).
    pub name: String,
    /// Its height function: the `init_text2` function, or the global BUMP.
    pub bump: Option<FigBump>,
}

/// The texture functions of one `image`, interpreted.
pub struct InterpretedTextures {
    pub(crate) hir: Arc<Hir>,
    pub(crate) globals: Arc<Vec<Value>>,
    pub(crate) figures: Vec<FigureTex>,
    pub(crate) bumps: Vec<Option<FigBump>>,
    pub(crate) sources: Arc<SourceMap>,
    pub(crate) color: bool,
    pub(crate) iteration_limit: u64,
    pub(crate) budget: Arc<Budget>,
}

impl InterpretedTextures {
    pub(crate) fn new(
        hir: Arc<Hir>,
        globals: Vec<Value>,
        figures: Vec<FigureTex>,
        sources: Arc<SourceMap>,
        color: bool,
        iteration_limit: u64,
        budget: Arc<Budget>,
    ) -> InterpretedTextures {
        let bumps = figures.iter().map(|f| f.bump.clone()).collect();
        InterpretedTextures {
            hir,
            globals: Arc::new(globals),
            figures,
            bumps,
            sources,
            color,
            iteration_limit,
            budget,
        }
    }

    /// The checked program the functions come from.
    pub fn program(&self) -> &Hir {
        &self.hir
    }

    /// The globals as they stood at `image`, indexed like [`Hir::globals`].
    pub fn globals(&self) -> &[Value] {
        &self.globals
    }

    /// Per figure of the scene: its name and height function.
    pub fn figures(&self) -> &[FigureTex] {
        &self.figures
    }

    pub fn sources(&self) -> &SourceMap {
        &self.sources
    }

    /// The run's budget (memory and deadline), for a compiled replacement to share.
    pub fn budget(&self) -> &Arc<Budget> {
        &self.budget
    }

    fn fault(&self, e: RtError) -> TexFault {
        TexFault(soltex_syntax::diag::render(
            &self.sources,
            &e.into_diagnostic(),
            self.color,
        ))
    }

    fn with_interp<T>(
        &self,
        f: impl FnOnce(&mut Interp<'_>) -> Result<T, Box<RtError>>,
    ) -> Result<T, TexFault> {
        let mut world = NoWorld;
        let mut it = Interp::new(
            &self.hir.routines,
            Globals::Frozen(&self.globals),
            &mut world,
            &self.bumps,
            Limits {
                iterations: self.iteration_limit,
                depth: TEXTURE_DEPTH_LIMIT,
                call_cost: 1,
            },
            &self.budget,
        );
        it.clock_in_tick = false;
        f(&mut it).map_err(|e| self.fault(*e))
    }

    fn span_of(&self, id: RoutineId) -> soltex_syntax::Span {
        self.hir
            .routines
            .get(id as usize)
            .map(|r| r.span)
            .unwrap_or_default()
    }
}

fn dv(v: Vec3) -> Value {
    Value::Vector(v.as_dvec3())
}

impl TextureFns for InterpretedTextures {
    fn has_bump(&self, figure: usize) -> bool {
        self.bumps.get(figure).is_some_and(|b| b.is_some())
    }

    fn has_modcoul(&self) -> bool {
        self.hir.modifcoul.is_some()
    }

    fn has_fog(&self) -> bool {
        self.hir.fog.is_some()
    }

    fn bump(&self, figure: usize, t: &[Vec3], out: &mut [f32]) -> Result<(), TexFault> {
        if !self.has_bump(figure) {
            out.iter_mut().for_each(|o| *o = 0.0);
            return Ok(());
        }
        let span = self.bumps[figure]
            .as_ref()
            .map(|b| self.span_of(b.routine))
            .unwrap_or_default();
        self.with_interp(|it| {
            for (p, o) in t.iter().zip(out.iter_mut()) {
                it.iterations = 0;
                it.check_time_in(span, RUNNING)?;
                let v =
                    it.figure_bump(figure as u32, [p.x as f64, p.y as f64, p.z as f64], span)?;
                *o = v.as_real() as f32;
            }
            Ok(())
        })
    }

    fn modifcoul(&self, figure: usize, io: &mut [ModCoulIo]) -> Result<(), TexFault> {
        let Some(id) = self.hir.modifcoul else {
            return Ok(());
        };
        let name: std::sync::Arc<str> = self
            .figures
            .get(figure)
            .map_or("", |f| f.name.as_str())
            .into();
        let span = self.span_of(id);
        self.with_interp(|it| {
            for x in io.iter_mut() {
                it.iterations = 0;
                it.check_time_in(span, RUNNING)?;
                let vals = vec![
                    dv(x.old_coord),
                    dv(x.coord),
                    dv(x.normal),
                    Value::Routine(RoutineVal::FigureBump(figure as u32)),
                    Value::Str(name.clone()),
                    Value::RecCoul {
                        coul: x.color.as_dvec3(),
                        w: x.w as f64,
                        n: x.n as f64,
                    },
                    Value::Real(x.tmin as f64),
                    Value::Real(x.tmax as f64),
                    Value::Real(x.m as f64),
                    Value::Bool(x.trans),
                ];
                let (_, back) = it.call_values(id, vals, span)?;
                if let Some(Value::RecCoul { coul, w, n }) = back.get(5) {
                    x.color = coul.as_vec3();
                    x.w = *w as f32;
                    x.n = *n as f32;
                }
                x.tmin = back.get(6).map_or(x.tmin, |v| v.as_real() as f32);
                x.tmax = back.get(7).map_or(x.tmax, |v| v.as_real() as f32);
                x.m = back.get(8).map_or(x.m, |v| v.as_real() as f32);
                x.trans = back.get(9).map_or(x.trans, |v| v.as_bool());
            }
            Ok(())
        })
    }

    fn fog(&self, eye: Vec3, points: &[Vec3], colors: &mut [Vec3]) -> Result<(), TexFault> {
        let Some(id) = self.hir.fog else {
            return Ok(());
        };
        let span = self.span_of(id);
        self.with_interp(|it| {
            for (p, c) in points.iter().zip(colors.iter_mut()) {
                it.iterations = 0;
                it.check_time_in(span, RUNNING)?;
                let vals = vec![dv(*p), dv(eye), Value::Color(c.as_dvec3())];
                let (_, back) = it.call_values(id, vals, span)?;
                let cc = back.get(2).map_or(DVec3::ZERO, |v| v.as_vec());
                *c = cc.as_vec3();
            }
            Ok(())
        })
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}
