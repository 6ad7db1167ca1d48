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

use crate::ErrorKind;
use crate::builtins::B;
use crate::interp::{Rt, RtError, World};
use crate::value::{FigId, Value};
use glam::{Affine3A, DVec3, Vec2, Vec3};
use soltex_mesh::{Mesh, MeshError};
use soltex_sandbox::Sandbox;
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
    /// Per figure of `scene.figures`: its `init_text2` function, if any.
    pub table_fns: Vec<Option<u32>>,
}

/// What `image` calls: the snapshot, the globals at that moment, the `image` call's span.
pub type OnImage<'h> = &'h mut dyn FnMut(Snapshot, &[Value], Span) -> Rt<()>;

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
    pub frames: u32,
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
            frames: 0,
        }
    }

    fn new_fig(&mut self, mesh: Mesh, span: Span) -> Rt<Value> {
        if self.figs.len() >= MAX_FIGURES {
            return Err(RtError::new(
                format!("too many figures (at most {MAX_FIGURES})"),
                span,
            ));
        }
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
            scene: Scene {
                figures,
                camera: self.camera,
                lights: self.lights.clone(),
                ambient: self.ambient,
                background: self.background,
                settings: self.settings,
                flags: self.flags,
                textures: None,
            },
            table_fns,
        }
    }

    fn viewport_max(&self) -> Vec2 {
        Vec2::new(self.settings.width as f32, self.settings.height as f32)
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
                let m = soltex_mesh::r#gen::sphere(
                    f(&arg(0)),
                    count(&arg(1), "slices", span)?,
                    count(&arg(2), "stacks", span)?,
                )
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Cube => {
                let m = soltex_mesh::r#gen::cube(f(&arg(0))).map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Box => {
                let m = soltex_mesh::r#gen::cuboid(vec3(&arg(0)), vec3(&arg(1)))
                    .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Cylinder | B::Cone => {
                let s = count(&arg(2), "slices", span)?;
                let m = if id == B::Cylinder {
                    soltex_mesh::r#gen::cylinder(f(&arg(0)), f(&arg(1)), s)
                } else {
                    soltex_mesh::r#gen::cone(f(&arg(0)), f(&arg(1)), s)
                }
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Torus => {
                let m = soltex_mesh::r#gen::torus(
                    f(&arg(0)),
                    f(&arg(1)),
                    count(&arg(2), "n", span)?,
                    count(&arg(3), "m", span)?,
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
                let m = soltex_mesh::r#gen::lathe(&profile, count(&arg(1), "slices", span)?)
                    .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Grid => {
                let m = soltex_mesh::r#gen::grid(
                    vec3(&arg(0)),
                    vec3(&arg(1)),
                    vec3(&arg(2)),
                    count(&arg(3), "nu", span)?,
                    count(&arg(4), "nv", span)?,
                )
                .map_err(|e| mesh_err(e, span))?;
                self.new_fig(m, span)
            }
            B::Load => {
                let name = arg(0).as_str().trim_end().to_string();
                let path = self.base_dir.join(&name);
                let m = soltex_mesh::load::load_model(&path, &self.sandbox).map_err(|e| {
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
                let parts: Vec<&Mesh> = ids.iter().map(|&i| &self.figs[i].mesh).collect();
                let m = Mesh::merge(&parts);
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
                let copy = self.figs[id].clone();
                if self.figs.len() >= MAX_FIGURES {
                    return Err(RtError::new("too many figures", span));
                }
                self.figs.push(copy);
                Ok(Value::Fig(Some(self.figs.len() as FigId - 1)))
            }
            B::Translate => {
                self.transform(&arg(0), Affine3A::from_translation(vec3(&arg(1))), span)?;
                none
            }
            B::Rotate => {
                let origin = vec3(&arg(1));
                let axis = vec3(&arg(3));
                if axis.length_squared() == 0.0 {
                    return Err(RtError::new("rotate needs a non-zero axis", span));
                }
                let angle = (arg(2).as_real()).to_radians() as f32;
                let t = Affine3A::from_translation(origin)
                    * Affine3A::from_axis_angle(axis.normalize(), angle)
                    * Affine3A::from_translation(-origin);
                self.transform(&arg(0), t, span)?;
                none
            }
            B::Scale => {
                let s = match arg(1) {
                    Value::Vector(v) => v.as_vec3(),
                    v => Vec3::splat(f(&v)),
                };
                self.transform(&arg(0), Affine3A::from_scale(s), span)?;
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
                let eye = vec3(&arg(0));
                let interest = vec3(&arg(1));
                let up = vec3(&arg(2));
                if (eye - interest).length_squared() == 0.0 {
                    return Err(RtError::new(
                        "the eye and the interest point are the same point",
                        span,
                    ));
                }
                if up.length_squared() == 0.0 || up.cross(interest - eye).length_squared() == 0.0 {
                    return Err(RtError::new(
                        "the up vector is zero or along the line of sight",
                        span,
                    ));
                }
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
                let dir = vec3(&arg(2));
                if dir.length_squared() == 0.0 {
                    return Err(RtError::new("a light's direction must not be zero", span));
                }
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
                let (bump, table_size, table_fn) = if id == B::InitText2 {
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
                    (Some(String::new()), Some(size as u32), Some(rid))
                } else {
                    (None, None, None)
                };
                let fd = self.fig(&arg(0), span)?;
                fd.texture = Some(TextureSpace {
                    min,
                    extent,
                    init_from_world: Affine3A::IDENTITY,
                    bump,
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
                self.frames += 1;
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
