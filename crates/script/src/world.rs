//! The scene being built by a run: the figure arena, the picture (figures drawn), the eye,
//! lights, image settings and texture flags, and the scene-building built-ins of SPEC §4/§6
//! that change them. At `image` it snapshots everything into a plain-data [`Scene`].
//! Knows nothing about statements or expressions (the interpreter calls in through
//! [`World`]) nor about how the scene is rendered (it hands the Scene to a callback).
//!
//! Decisions worth knowing:
//! - Figures are handles into the arena; `F2 := F1` aliases (both denote one figure), `copy`
//!   makes an independent one. Figures are never freed during a run.
//! - `draw` records handles; the figure is snapshotted at `image` (so a change between `draw`
//!   and `image` shows — the report forbids such changes; either reading is defensible).
//!   Drawing one figure twice before one `image` draws it once.
//! - `rotate(F, origin, angle, axis)` turns by `angle` degrees about the line through `origin`
//!   along `axis`, with glam's `Affine3A::from_axis_angle` convention: a positive angle follows
//!   the right-hand rule about the axis in the coordinates' own terms, so 90° about +z takes
//!   +x to +y and 90° about +y takes +z to +x.
//! - `translate`, `rotate`, `scale` move the mesh and compose the inverse into the figure's
//!   `init_from_world`, so an initialised texture space moves with the figure.
//! - A figure's colour defaults to white; `putcolor` takes Tektronix HLS.
//! - Memory: every figure's mesh is charged to the run's [`Budget`] before it is made (a
//!   generator's size is checked from its counts first), copied or merged, and held until the
//!   run ends; an `image`'s snapshot of the drawn figures is charged while it renders. `merge`
//!   enforces the generators' triangle limit. A run makes at most `max_frames` images.
//! - Numbers: the scene's reals are f64, the figures' coordinates f32. Directions (rotation
//!   axes, the up vector, light directions) are normalised in f64 before they are narrowed, so
//!   `<<1e30, 0, 0>>` is simply +x; a coordinate, factor or distance that does not fit f32 (or
//!   whose square does not, for the eye's distance) is a located error naming it.

use crate::ErrorKind;
use crate::builtins::B;
use crate::interp::{Rt, RtError, World};
use crate::value::{FigId, Value};
use glam::{Affine3A, DVec3, Vec2, Vec3};
use soltex_mesh::{Mesh, MeshError};
use soltex_sandbox::Sandbox;
use soltex_scene::Budget;
use soltex_scene::{
    Camera, Figure, Footprint, Light, Projection, Refl, Scene, Settings, TextureFlags,
    TextureSpace, Transp,
};
use soltex_syntax::Span;
use std::path::PathBuf;

/// One figure of the arena.
#[derive(Clone, Debug)]
pub struct FigData {
    pub name: String,
    pub mesh: Mesh,
    pub color: Vec3,
    pub refl: Vec<Refl>,
    pub transp: Option<Transp>,
    pub texture: Option<TextureSpace>,
    /// `init_text2`'s height function (a routine id).
    pub table_fn: Option<u32>,
}

impl FigData {
    fn new(mesh: Mesh) -> FigData {
        let faces = mesh.face_count as usize;
        FigData {
            name: String::new(),
            mesh,
            color: Vec3::ONE,
            refl: vec![Refl::default(); faces],
            transp: None,
            texture: None,
            table_fn: None,
        }
    }
}

/// A figure as it is passed to the renderer, with what texture evaluation needs to know.
pub struct Snapshot {
    pub scene: Scene,
    /// The image's frame number (1, 2, … by the `image`s executed, skipped ones included).
    pub frame: u32,
    /// Per figure of `scene.figures`: its `init_text2` function, if any.
    pub table_fns: Vec<Option<u32>>,
}

/// What `image` calls: the snapshot, the globals at that moment, the `image` call's span.
pub type OnImage<'h> = &'h mut dyn FnMut(Snapshot, &[Value], Span) -> Rt<()>;

/// What `image` calls first, before any snapshot: the frame number, the image settings and
/// the digests of the files `load` has read so far. `Ok(false)` skips the frame (the script
/// goes on; nothing is copied), an error ends the run (also a host's request to stop).
pub type OnFrame<'h> = &'h mut dyn FnMut(u32, &Settings, &[crate::FileDigest], Span) -> Rt<bool>;

/// The state the scene-building built-ins change.
pub struct SceneWorld<'h> {
    pub figs: Vec<FigData>,
    pub drawn: Vec<FigId>,
    pub camera: Camera,
    pub lights: Vec<Light>,
    pub ambient: Vec3,
    pub background: Vec3,
    pub settings: Settings,
    pub flags: TextureFlags,
    /// Where `load('x.obj')` looks (the scene file's directory).
    pub base_dir: PathBuf,
    /// What `load` may read (the model and every file it references).
    pub sandbox: Sandbox,
    /// Called for `writeln` lines.
    pub out: &'h mut dyn FnMut(&str),
    /// Called at `image` with the snapshot; returns the host's verdict.
    pub on_image: OnImage<'h>,
    /// Called at `image` before the snapshot, when set: whether the host wants the frame.
    pub on_frame: Option<OnFrame<'h>>,
    /// SHA-256 of every file `load` read (models and glTF buffers), in order.
    pub models: Vec<crate::FileDigest>,
    pub frames: u32,
    /// Images allowed in the run.
    pub max_frames: u32,
    /// The run's budget; the figures' meshes are charged to it.
    pub budget: &'h Budget,
    /// Bytes charged for the figures (released when the run ends).
    charged: u64,
}

/// The budget of a world given none.
static UNLIMITED: Budget = Budget::new(1 << 40);

/// Bytes a mesh holds, with its figure's per-face highlights.
pub fn mesh_bytes(m: &Mesh) -> u64 {
    let v = std::mem::size_of::<Vec3>() as u64;
    (m.positions.len() as u64 + m.normals.len() as u64) * v
        + m.tris.len() as u64 * std::mem::size_of::<soltex_mesh::Tri>() as u64
        + u64::from(m.face_count) * std::mem::size_of::<Refl>() as u64
}

/// What a generated mesh of `tris` triangles will hold, about (vertices ≤ triangles + 2 for
/// the generators' closed shapes, normals beside them, a face per triangle at most).
fn generated_bytes(tris: u64) -> u64 {
    tris.saturating_mul(2 * 2 * 12 + 16 + 8)
}

/// The farthest the eye may be from the interest point (its square stays well inside f32).
const MAX_EYE_DISTANCE: f64 = 1e18;

/// Largest f32 coordinate.
const F32_MAX: f64 = f32::MAX as f64;

/// Unit vector along `v` computed in f64 (scaled by its largest component first, so neither
/// the square of `<<1e200, 0, 0>>` nor of `<<1e-200, 0, 0>>` leaves f64), or `None` for zero.
pub fn unit_f64(v: DVec3) -> Option<Vec3> {
    let m = v.abs().max_element();
    if m.is_nan() || m <= 0.0 || m.is_infinite() {
        return None;
    }
    let u = (v / m).normalize();
    u.is_finite().then(|| u.as_vec3())
}

/// A direction as f32: the vector itself when its square is an ordinary f32 (so ordinary
/// scenes keep their exact bits), else its unit vector from [`unit_f64`]; `None` for zero.
pub fn direction(v: DVec3) -> Option<Vec3> {
    let v32 = v.as_vec3();
    let l2 = v32.length_squared();
    if v32.is_finite() && l2.is_finite() && l2 >= f32::MIN_POSITIVE {
        Some(v32)
    } else {
        unit_f64(v)
    }
}

/// A generator's size (radius, height, side) as f32, or a located error naming it when it
/// does not fit (beyond f32, or a non-zero value that f32 would round to 0); the generator
/// judges the rest (zero, negative).
fn size(v: &Value, what: &str, span: Span) -> Rt<f32> {
    let x = v.as_real();
    if x.abs() > F32_MAX {
        return Err(RtError::new(
            format!("{what} {x:e} is beyond the range of coordinates (about 3.4e38)"),
            span,
        ));
    }
    if x != 0.0 && (x as f32) == 0.0 {
        return Err(RtError::new(
            format!(
                "{what} {x:e} is too small for single-precision coordinates (it would become 0)"
            ),
            span,
        ));
    }
    Ok(x as f32)
}

/// A point or offset that must fit f32 coordinates.
fn point(v: &Value, what: &str, span: Span) -> Rt<Vec3> {
    let d = v.as_vec();
    if let Some(c) = d.to_array().into_iter().find(|c| c.abs() > F32_MAX) {
        return Err(RtError::new(
            format!(
                "{what} has a coordinate {c:e}, beyond the range of coordinates (about 3.4e38)"
            ),
            span,
        ));
    }
    Ok(d.as_vec3())
}

/// The most figures a run may create (a runaway loop of `sphere(...)` otherwise eats memory).
const MAX_FIGURES: usize = 1 << 20;

fn vec3(v: &Value) -> Vec3 {
    v.as_vec().as_vec3()
}

fn f(v: &Value) -> f32 {
    v.as_real() as f32
}

fn mesh_err(e: MeshError, span: Span) -> Box<RtError> {
    let kind = if matches!(e, MeshError::Io { .. }) {
        ErrorKind::Io
    } else {
        ErrorKind::Scene
    };
    let mut err = RtError::new(e.to_string(), span);
    err.kind = kind;
    err
}

fn count(v: &Value, what: &str, span: Span) -> Rt<u32> {
    let n = v.as_int();
    u32::try_from(n).map_err(|_| {
        RtError::new(
            format!("{what} must be a non-negative integer, not {n}"),
            span,
        )
    })
}

impl<'h> SceneWorld<'h> {
    pub fn new(
        base_dir: PathBuf,
        sandbox: Sandbox,
        out: &'h mut dyn FnMut(&str),
        on_image: OnImage<'h>,
    ) -> SceneWorld<'h> {
        let d = Scene::default();
        SceneWorld {
            figs: Vec::new(),
            drawn: Vec::new(),
            camera: d.camera,
            lights: d.lights,
            ambient: d.ambient,
            background: soltex_scene::color::hls_to_rgb(0.0, 0.0, 0.0),
            settings: d.settings,
            flags: d.flags,
            base_dir,
            sandbox,
            out,
            on_image,
            on_frame: None,
            models: Vec::new(),
            frames: 0,
            max_frames: crate::DEFAULT_MAX_FRAMES,
            budget: &UNLIMITED,
            charged: 0,
        }
    }

    /// Charges `bytes` for a figure (held until the run ends).
    fn charge(&mut self, bytes: u64, what: &str, span: Span) -> Rt<()> {
        self.budget
            .try_charge(bytes)
            .map_err(|e| crate::interp::over_budget(what, e, span))?;
        self.charged += bytes;
        Ok(())
    }

    /// Refuses a generator whose mesh of about `tris` triangles could not fit.
    fn precheck(&self, tris: u64, what: &str, span: Span) -> Rt<()> {
        self.budget
            .check(generated_bytes(tris.min(soltex_mesh::MAX_TRIANGLES)))
            .map_err(|e| crate::interp::over_budget(what, e, span))
    }

    fn room_for_figure(&self, span: Span) -> Rt<()> {
        if self.figs.len() >= MAX_FIGURES {
            return Err(RtError::new(
                format!("too many figures (at most {MAX_FIGURES})"),
                span,
            ));
        }
        Ok(())
    }

    fn new_fig(&mut self, mesh: Mesh, span: Span) -> Rt<Value> {
        self.room_for_figure(span)?;
        self.charge(mesh_bytes(&mesh), "this figure", span)?;
        self.figs.push(FigData::new(mesh));
        Ok(Value::Fig(Some(self.figs.len() as FigId - 1)))
    }

    fn fig_id(&self, v: &Value, span: Span) -> Rt<usize> {
        match v {
            Value::Fig(Some(id)) if (*id as usize) < self.figs.len() => Ok(*id as usize),
            _ => Err(
                RtError::new("this figure variable was never assigned a figure", span).note(
                    "assign it first, e.g. F := sphere(10, 32, 16) or F := load('model.obj')",
                ),
            ),
        }
    }

    fn fig(&mut self, v: &Value, span: Span) -> Rt<&mut FigData> {
        let id = self.fig_id(v, span)?;
        Ok(&mut self.figs[id])
    }

    /// Applies `world_new_from_world_old` to a figure, keeping its texture space attached.
    fn transform(&mut self, v: &Value, t: Affine3A, span: Span) -> Rt<()> {
        let fd = self.fig(v, span)?;
        if !t.is_finite() {
            return Err(RtError::new("this transformation is not finite", span));
        }
        // The figure's new extent must stay within f32 (a scale of 1e30 twice overflows).
        if let Some((lo, hi)) = fd.mesh.bounds() {
            let corners = (0..8).map(|i| {
                glam::Vec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                )
            });
            if corners
                .into_iter()
                .any(|c| !t.transform_point3(c).is_finite())
            {
                return Err(RtError::new(
                    "this transformation moves the figure beyond the range of coordinates (about 3.4e38)",
                    span,
                ));
            }
        }
        if let Some(ts) = &mut fd.texture {
            if t.matrix3.determinant().abs() < 1e-20 {
                return Err(RtError::new(
                    "this transformation flattens a figure that has a texture space (init_text): it cannot be undone",
                    span,
                ));
            }
            ts.init_from_world *= t.inverse();
        }
        fd.mesh.transform(&t);
        Ok(())
    }

    /// Bytes of the snapshot `image` makes (the drawn figures, once each).
    fn snapshot_bytes(&self) -> u64 {
        let mut seen = std::collections::HashSet::new();
        self.drawn
            .iter()
            .filter(|id| seen.insert(**id))
            .map(|&id| mesh_bytes(&self.figs[id as usize].mesh))
            .fold(0, u64::saturating_add)
    }

    fn snapshot(&self) -> Snapshot {
        let mut figures = Vec::new();
        let mut table_fns = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for &id in &self.drawn {
            if !seen.insert(id) {
                continue;
            }
            let fd = &self.figs[id as usize];
            figures.push(Figure {
                name: fd.name.trim_end().to_string(),
                mesh: fd.mesh.clone(),
                color: fd.color,
                refl: fd.refl.clone(),
                transp: fd.transp,
                texture: fd.texture.clone(),
            });
            table_fns.push(fd.table_fn);
        }
        Snapshot {
            frame: self.frames,
            scene: Scene {
                figures,
                camera: self.camera,
                lights: self.lights.clone(),
                ambient: self.ambient,
                background: self.background,
                settings: self.settings,
                flags: self.flags,
            },
            table_fns,
        }
    }

    fn viewport_max(&self) -> Vec2 {
        Vec2::new(self.settings.width as f32, self.settings.height as f32)
    }
}

impl Drop for SceneWorld<'_> {
    fn drop(&mut self) {
        self.budget.release(self.charged);
    }
}

impl World for SceneWorld<'_> {
    fn output(&mut self, text: &str) {
        (self.out)(text);
    }

    fn draw(&mut self, figs: &[Value], span: Span) -> Rt<()> {
        for v in figs {
            let id = self.fig_id(v, span)?;
            self.drawn.push(id as FigId);
        }
        Ok(())
    }

    fn scene_builtin(
        &mut self,
        id: B,
        a: &mut [Value],
        span: Span,
        globals: &[Value],
    ) -> Rt<Value> {
        let none = Ok(Value::Real(0.0));
        let arg = |i: usize| a.get(i).cloned().unwrap_or(Value::Real(0.0));
        match id {
            B::Sphere => {
                let (ns, nt) = (
                    count(&arg(1), "slices", span)?,
                    count(&arg(2), "stacks", span)?,
                );
                self.precheck(2 * u64::from(ns) * u64::from(nt), "this sphere", span)?;
                let m = soltex_mesh::r#gen::sphere(size(&arg(0), "the radius", span)?, ns, nt)
                    .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Cube => {
                let m = soltex_mesh::r#gen::cube(size(&arg(0), "the side", span)?)
                    .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Box => {
                let m = soltex_mesh::r#gen::cuboid(
                    point(&arg(0), "the box's first corner", span)?,
                    point(&arg(1), "the box's second corner", span)?,
                )
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Cylinder | B::Cone => {
                let s = count(&arg(2), "slices", span)?;
                self.precheck(4 * u64::from(s), "this figure", span)?;
                let r = size(&arg(0), "the radius", span)?;
                let h = size(&arg(1), "the height", span)?;
                let m = if id == B::Cylinder {
                    soltex_mesh::r#gen::cylinder(r, h, s)
                } else {
                    soltex_mesh::r#gen::cone(r, h, s)
                }
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Torus => {
                let (n, m) = (count(&arg(2), "n", span)?, count(&arg(3), "m", span)?);
                self.precheck(2 * u64::from(n) * u64::from(m), "this torus", span)?;
                let m = soltex_mesh::r#gen::torus(
                    size(&arg(0), "the major radius", span)?,
                    size(&arg(1), "the minor radius", span)?,
                    n,
                    m,
                )
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Lathe => {
                let Value::Array(items) = arg(0) else {
                    return Err(RtError::new("lathe needs an array of vectors", span));
                };
                let profile: Vec<Vec2> = items
                    .iter()
                    .map(|v| {
                        let p = vec3(v);
                        Vec2::new(p.x, p.y)
                    })
                    .collect();
                let s = count(&arg(1), "slices", span)?;
                self.precheck(
                    2 * u64::from(s) * profile.len() as u64,
                    "this lathe figure",
                    span,
                )?;
                let m = soltex_mesh::r#gen::lathe(&profile, s).map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Grid => {
                let (nu, nv) = (count(&arg(3), "nu", span)?, count(&arg(4), "nv", span)?);
                self.precheck(2 * u64::from(nu) * u64::from(nv), "this grid", span)?;
                let m = soltex_mesh::r#gen::grid(
                    point(&arg(0), "the grid's origin", span)?,
                    point(&arg(1), "the grid's u edge", span)?,
                    point(&arg(2), "the grid's v edge", span)?,
                    nu,
                    nv,
                )
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Load => {
                let name = arg(0).as_str().trim_end().to_string();
                let path = self.base_dir.join(&name);
                let mut read = Vec::new();
                let m = soltex_mesh::load::load_model_traced(&path, &self.sandbox, &mut |b| {
                    read.push(crate::file_digest(b))
                });
                self.models.extend(read);
                let m = m.map_err(|e| {
                    let rule = match &e {
                        MeshError::Refused { why, .. } => Some(self.sandbox.rule(why)),
                        _ => None,
                    };
                    let err = mesh_err(e, span);
                    match rule {
                        Some(r) => err.note(r),
                        None => err,
                    }
                })?;
                self.new_fig(m, span)
            }
            B::Merge => {
                let mut ids = Vec::new();
                for v in a.iter() {
                    ids.push(self.fig_id(v, span)?);
                }
                let tris: u64 = ids
                    .iter()
                    .map(|&i| self.figs[i].mesh.tris.len() as u64)
                    .sum();
                if tris > soltex_mesh::MAX_TRIANGLES {
                    return Err(RtError::new(
                        format!(
                            "merge would have {tris} triangles, more than the limit of {}",
                            soltex_mesh::MAX_TRIANGLES
                        ),
                        span,
                    ));
                }
                self.room_for_figure(span)?;
                let bytes: u64 = ids.iter().map(|&i| mesh_bytes(&self.figs[i].mesh)).sum();
                // Charged before the merged mesh is made; `new_fig` charges it again, so
                // this advance is given back once it has.
                self.charge(bytes, "this merge", span)?;
                let parts: Vec<&Mesh> = ids.iter().map(|&i| &self.figs[i].mesh).collect();
                let m = Mesh::merge(&parts);
                self.charged -= bytes;
                self.budget.release(bytes);
                let first_color = self.figs[ids[0]].color;
                let first_name = self.figs[ids[0]].name.clone();
                let first_transp = self.figs[ids[0]].transp;
                // Faces keep the per-face highlight of the part they came from.
                let mut refl: Vec<Refl> = ids
                    .iter()
                    .flat_map(|&i| self.figs[i].refl.iter().copied())
                    .collect();
                let v = self.new_fig(m, span)?;
                let fd = self.figs.last_mut().expect("just pushed");
                refl.resize(fd.mesh.face_count as usize, Refl::default());
                fd.refl = refl;
                fd.color = first_color;
                fd.name = first_name;
                fd.transp = first_transp;
                Ok(v)
            }
            B::Copy => {
                let id = self.fig_id(&arg(0), span)?;
                self.room_for_figure(span)?;
                self.charge(mesh_bytes(&self.figs[id].mesh), "this copy", span)?;
                let copy = self.figs[id].clone();
                self.figs.push(copy);
                Ok(Value::Fig(Some(self.figs.len() as FigId - 1)))
            }
            B::Translate => {
                let by = point(&arg(1), "the translation", span)?;
                self.transform(&arg(0), Affine3A::from_translation(by), span)?;
                none
            }
            B::Rotate => {
                let origin = point(&arg(1), "the rotation's origin", span)?;
                let Some(axis) = direction(arg(3).as_vec()) else {
                    return Err(RtError::new("rotate needs a non-zero axis", span));
                };
                // A huge angle is reduced in f64 first: 1e40 degrees is a (well-defined)
                // turn, not an f32 infinity; ordinary angles keep their exact bits.
                let degrees = arg(2).as_real();
                let degrees = if degrees.abs() > 1e6 {
                    degrees.rem_euclid(360.0)
                } else {
                    degrees
                };
                let angle = degrees.to_radians() as f32;
                let t = Affine3A::from_translation(origin)
                    * Affine3A::from_axis_angle(axis.normalize(), angle)
                    * Affine3A::from_translation(-origin);
                self.transform(&arg(0), t, span)?;
                none
            }
            B::Scale => {
                let factors = match arg(1) {
                    Value::Vector(v) => v,
                    v => DVec3::splat(v.as_real()),
                };
                for c in factors.to_array() {
                    if c.abs() > F32_MAX {
                        return Err(RtError::new(
                            format!(
                                "the scale factor {c:e} is beyond the range of coordinates (about 3.4e38)"
                            ),
                            span,
                        ));
                    }
                    if c != 0.0 && (c as f32) == 0.0 {
                        return Err(RtError::new(
                            format!(
                                "the scale factor {c:e} is too small for single-precision coordinates (it would become 0)"
                            ),
                            span,
                        ));
                    }
                }
                self.transform(&arg(0), Affine3A::from_scale(factors.as_vec3()), span)?;
                none
            }
            B::PutColor => {
                let c = soltex_scene::color::hls_to_rgb(
                    arg(1).as_real(),
                    arg(2).as_real(),
                    arg(3).as_real(),
                );
                self.fig(&arg(0), span)?.color = c;
                none
            }
            B::PutRgb => {
                let c = Vec3::new(f(&arg(1)), f(&arg(2)), f(&arg(3)));
                self.fig(&arg(0), span)?.color = c;
                none
            }
            B::SetRefl => {
                let face = arg(1).as_int();
                let r = Refl {
                    w: f(&arg(2)),
                    n: f(&arg(3)),
                };
                let fd = self.fig(&arg(0), span)?;
                let faces = fd.refl.len() as i64;
                if face == 0 {
                    fd.refl.iter_mut().for_each(|x| *x = r);
                } else if face >= 1 && face <= faces {
                    fd.refl[face as usize - 1] = r;
                } else {
                    return Err(RtError::new(
                        format!(
                            "face {face} does not exist: this figure has faces 1..{faces} (0 means all)"
                        ),
                        span,
                    ));
                }
                none
            }
            B::SetTransp => {
                let t = Transp {
                    tmin: f(&arg(1)),
                    tmax: f(&arg(2)),
                    m: f(&arg(3)),
                };
                self.fig(&arg(0), span)?.transp = Some(t);
                none
            }
            B::PutNameFig => {
                let n = arg(1).as_str().to_string();
                self.fig(&arg(0), span)?.name = n;
                none
            }
            B::Extrema => {
                let id = self.fig_id(&arg(0), span)?;
                let e = self.figs[id].mesh.extrema();
                for (i, p) in e.iter().enumerate() {
                    if let Some(slot) = a.get_mut(i + 1) {
                        *slot = Value::Vector(p.as_dvec3());
                    }
                }
                none
            }
            B::NbPolygones => {
                let id = self.fig_id(&arg(0), span)?;
                Ok(Value::Int(self.figs[id].mesh.face_count as i64))
            }
            B::PersCam | B::ParCam => {
                let eye = point(&arg(0), "the eye", span)?;
                let interest = point(&arg(1), "the interest point", span)?;
                let sight = arg(1).as_vec() - arg(0).as_vec();
                let dist = sight.length();
                // The renderer works with squared distances in f32.
                if dist > MAX_EYE_DISTANCE {
                    return Err(RtError::new(
                        format!(
                            "the eye is {dist:e} from the interest point, too far: the renderer's single-precision arithmetic overflows on the square of a distance beyond about {MAX_EYE_DISTANCE:e}"
                        ),
                        span,
                    ));
                }
                if dist == 0.0 {
                    return Err(RtError::new(
                        "the eye and the interest point are the same point",
                        span,
                    ));
                }
                if (eye - interest).length_squared() == 0.0 {
                    return Err(RtError::new(
                        "the eye and the interest point are the same point in single precision (the renderer's)",
                        span,
                    ));
                }
                let Some(forward) = unit_f64(sight) else {
                    return Err(RtError::new(
                        "the eye and the interest point are the same point",
                        span,
                    ));
                };
                let up = match direction(arg(2).as_vec()) {
                    Some(u) if u.normalize().cross(forward).length() > 1e-6 => u,
                    _ => {
                        return Err(RtError::new(
                            "the up vector is zero or along the line of sight",
                            span,
                        ));
                    }
                };
                let projection = if id == B::PersCam {
                    let a = arg(3).as_real();
                    if !(a > 0.0 && a < 180.0) {
                        return Err(RtError::new(
                            format!("the view angle must be between 0 and 180 degrees, not {a}"),
                            span,
                        ));
                    }
                    Projection::Perspective {
                        fov_y_deg: a as f32,
                    }
                } else {
                    Projection::Parallel
                };
                self.camera.eye = eye;
                self.camera.interest = interest;
                self.camera.up = up;
                self.camera.projection = projection;
                none
            }
            B::Window => {
                let lo = vec3(&arg(0)).truncate();
                let hi = vec3(&arg(1)).truncate();
                if lo.x == hi.x || lo.y == hi.y {
                    return Err(RtError::new(
                        "the window is empty (its corners share an x or a y)",
                        span,
                    ));
                }
                self.camera.window = Some((lo, hi));
                none
            }
            B::Viewport => {
                let max = self.viewport_max();
                let lo = vec3(&arg(0)).truncate() / max;
                let hi = vec3(&arg(1)).truncate() / max;
                if lo.x == hi.x || lo.y == hi.y {
                    return Err(RtError::new(
                        "the viewport is empty (its corners share an x or a y)",
                        span,
                    ));
                }
                self.camera.viewport = Some((lo, hi));
                none
            }
            B::InqMaxViewport => {
                let m = self.viewport_max();
                Ok(Value::Vector(DVec3::new(m.x as f64, m.y as f64, 0.0)))
            }
            B::Point => {
                let number = arg(0).as_int();
                let number = i32::try_from(number)
                    .map_err(|_| RtError::new("light number out of range", span))?;
                let Some(dir) = direction(arg(2).as_vec()) else {
                    return Err(RtError::new("a light's direction must not be zero", span));
                };
                let l = Light {
                    number,
                    color: vec3(&arg(1)),
                    direction: dir,
                };
                match self.lights.iter_mut().find(|x| x.number == number) {
                    Some(x) => *x = l,
                    None => self.lights.push(l),
                }
                none
            }
            B::Diffuse => {
                self.ambient = vec3(&arg(0));
                none
            }
            B::BckColor => {
                self.background = soltex_scene::color::hls_to_rgb(
                    arg(0).as_real(),
                    arg(1).as_real(),
                    arg(2).as_real(),
                );
                none
            }
            B::Resolution => {
                let (w, h) = (arg(0).as_int(), arg(1).as_int());
                if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
                    return Err(RtError::new(
                        format!("resolution {w} × {h}: each side must be 1..16384"),
                        span,
                    ));
                }
                self.settings.width = w as u32;
                self.settings.height = h as u32;
                none
            }
            B::Antialias => {
                let n = arg(0).as_int();
                if !(1..=8).contains(&n) {
                    return Err(RtError::new(
                        format!("antialias takes 1..8 (n × n samples), not {n}"),
                        span,
                    ));
                }
                self.settings.antialias = n as u32;
                none
            }
            B::AffType => {
                let d = arg(0).as_int();
                if !(0..=256).contains(&d) {
                    return Err(RtError::new(
                        format!("afftype takes 0 (none) or 1..256 levels, not {d}"),
                        span,
                    ));
                }
                self.settings.dither = d as u32;
                none
            }
            // MIRA's shading mode: every figure here is Phong-shaded; accepted and ignored.
            B::Surface => none,
            B::SetTexture => {
                self.flags.texture = arg(0).as_bool();
                none
            }
            B::SetModCoul => {
                self.flags.modcoul = arg(0).as_bool();
                none
            }
            B::SetTransparency => {
                self.flags.transparency = arg(0).as_bool();
                none
            }
            B::SetFog => {
                self.flags.fog = arg(0).as_bool();
                none
            }
            B::InitText | B::InitText2 => {
                let min = Vec3::new(f(&arg(1)), f(&arg(3)), f(&arg(5)));
                let max = Vec3::new(f(&arg(2)), f(&arg(4)), f(&arg(6)));
                let mut extent = max - min;
                for i in 0..3 {
                    if extent[i] == 0.0 {
                        extent[i] = 1.0;
                    }
                }
                if !min.is_finite() || !extent.is_finite() {
                    return Err(RtError::new(
                        "the texture space's bounds are not finite",
                        span,
                    ));
                }
                let (table_size, table_fn) = if id == B::InitText2 {
                    let rid = match arg(7) {
                        Value::Routine(crate::value::RoutineVal::User(r)) => r,
                        _ => return Err(RtError::new("init_text2 needs a height function", span)),
                    };
                    let size = if a.len() > 8 { arg(8).as_int() } else { 64 };
                    if !(2..=256).contains(&size) {
                        return Err(RtError::new(
                            format!("the table size must be 2..256, not {size}"),
                            span,
                        ));
                    }
                    (Some(size as u32), Some(rid))
                } else {
                    (None, None)
                };
                let fd = self.fig(&arg(0), span)?;
                fd.texture = Some(TextureSpace {
                    min,
                    extent,
                    init_from_world: Affine3A::IDENTITY,
                    table_size,
                });
                fd.table_fn = table_fn;
                none
            }
            B::BumpFootprint => {
                let s = arg(0).as_str().trim_end().to_lowercase();
                self.settings.footprint = match s.as_str() {
                    "pixel" => Footprint::Pixel,
                    "figure" => Footprint::Figure,
                    _ => {
                        return Err(RtError::new(
                            format!("bumpfootprint takes 'pixel' or 'figure', not '{s}'"),
                            span,
                        ));
                    }
                };
                none
            }
            B::Image => {
                if self.frames >= self.max_frames {
                    return Err(RtError::new(
                        format!(
                            "this would be image number {}, but a run may make at most {} (--max-frames)",
                            u64::from(self.frames) + 1,
                            self.max_frames
                        ),
                        span,
                    )
                    .note("an `image` inside a loop that runs too long?"));
                }
                self.frames += 1;
                if let Some(on_frame) = &mut self.on_frame
                    && !on_frame(self.frames, &self.settings, &self.models, span)?
                {
                    return none;
                }
                let budget = self.budget;
                let _snap = budget.charge(self.snapshot_bytes()).map_err(|e| {
                    crate::interp::over_budget(
                        "this image (its copy of the drawn figures)",
                        e,
                        span,
                    )
                })?;
                let snap = self.snapshot();
                (self.on_image)(snap, globals, span)?;
                none
            }
            B::Clear => {
                self.drawn.clear();
                none
            }
            _ => Err(RtError::new("internal error: not a scene built-in", span)),
        }
    }
}
