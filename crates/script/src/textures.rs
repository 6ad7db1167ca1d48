//! The texture functions of one `image` as the script stage hands them over, and their
//! reference evaluator.
//!
//! [`TextureProgram`] is plain data: the checked program ([`Hir`]), the globals frozen at
//! `image` (SPEC §5), one [`FigureBinding`] per figure of the scene (its name and its height
//! function — the `init_text2` function or the global BUMP) and the sources the spans point
//! into. It is the one place the figure → height-function binding lives. Whoever renders
//! picks an evaluator for it: [`InterpretedTextures`] here (the reference, `--interpret`, and
//! whatever the compiler refuses) or `soltex_shade::compile` (batched SIMD code).
//!
//! [`InterpretedTextures`] is thread-safe without locks: the program is shared read-only
//! (`Arc`), and every batch call builds its own interpreter with its own value stack. Each
//! fragment gets a fresh iteration budget ([`TextureProgram::iteration_limit`], loop
//! iterations and calls together); the run's [`Budget`] is shared (its deadline is looked at
//! before each fragment, a timeout is located at the function). A fault is a [`TexFault`]
//! holding the located diagnostic as data. Knows nothing about rasterising.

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
#[derive(Clone, Debug, PartialEq)]
pub struct FigureBinding {
    /// `putnamefig`'s name, as the scene has it (MODIFCOUL's `nom`).
    pub name: String,
    /// Its height function: the `init_text2` function, or the global BUMP (with the figure's
    /// name when BUMP takes one); `None` when it has neither.
    pub bump: Option<FigBump>,
}

/// The texture functions (`BUMP`, `MODIFCOUL`, `FOG`, the `init_text2` functions) of one
/// `image`, frozen: what every evaluator is built from. Plain data.
#[derive(Clone, Debug)]
pub struct TextureProgram {
    /// The checked program the functions are routines of (`hir.bump`, `hir.modifcoul`,
    /// `hir.fog`).
    pub hir: Arc<Hir>,
    /// The globals as they stood at `image`, indexed like [`Hir::globals`].
    pub globals: Arc<[Value]>,
    /// Per figure of the scene (same index as `Scene::figures`).
    pub figures: Vec<FigureBinding>,
    /// The files every span of `hir` points into.
    pub sources: Arc<SourceMap>,
    /// Loop iterations and calls allowed per texture-function call (`Options::texture_iteration_limit`).
    pub iteration_limit: u64,
}

impl TextureProgram {
    /// Routine `id`'s declaration span (where a fault with no better place is located).
    pub fn span_of(&self, id: RoutineId) -> soltex_syntax::Span {
        self.hir
            .routines
            .get(id as usize)
            .map(|r| r.span)
            .unwrap_or_default()
    }
}

/// The texture functions of one `image`, interpreted: the reference evaluator of a
/// [`TextureProgram`].
#[derive(Clone, Debug)]
pub struct InterpretedTextures {
    program: Arc<TextureProgram>,
    /// `program.figures[i].bump`, as the interpreter indexes them (`RoutineVal::FigureBump`).
    bumps: Vec<Option<FigBump>>,
    budget: Arc<Budget>,
}

impl InterpretedTextures {
    /// The evaluator of `program`, charging time to the run's `budget` (its deadline).
    pub fn new(program: Arc<TextureProgram>, budget: Arc<Budget>) -> InterpretedTextures {
        let bumps = program.figures.iter().map(|f| f.bump.clone()).collect();
        InterpretedTextures {
            program,
            bumps,
            budget,
        }
    }

    /// The program it evaluates.
    pub fn program(&self) -> &Arc<TextureProgram> {
        &self.program
    }

    /// The run's budget (memory and deadline).
    pub fn budget(&self) -> &Arc<Budget> {
        &self.budget
    }

    fn with_interp<T>(
        &self,
        f: impl FnOnce(&mut Interp<'_>) -> Result<T, Box<RtError>>,
    ) -> Result<T, TexFault> {
        let mut world = NoWorld;
        let mut it = Interp::new(
            &self.program.hir.routines,
            Globals::Frozen(&self.program.globals),
            &mut world,
            &self.bumps,
            Limits {
                iterations: self.program.iteration_limit,
                depth: TEXTURE_DEPTH_LIMIT,
                call_cost: 1,
            },
            &self.budget,
        );
        it.clock_in_tick = false;
        f(&mut it).map_err(|e| TexFault::new(e.into_diagnostic()))
    }

    fn span_of(&self, id: RoutineId) -> soltex_syntax::Span {
        self.program.span_of(id)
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
        self.program.hir.modifcoul.is_some()
    }

    fn has_fog(&self) -> bool {
        self.program.hir.fog.is_some()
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
        let Some(id) = self.program.hir.modifcoul else {
            return Ok(());
        };
        let name: std::sync::Arc<str> = self
            .program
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
        let Some(id) = self.program.hir.fog else {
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
}
