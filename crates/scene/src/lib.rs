//! The plain-data [`Scene`]: what the scene script built by the time it reached `image`, and
//! the only thing the renderer sees of it.
//!
//! A `Scene` is a snapshot: the figures drawn (with their colours, reflection and transparency
//! parameters and texture spaces), the eye, the lights, the background and the image settings.
//! It holds no references into the interpreter. Colours are linear RGB; positions are world
//! coordinates (left-handed, y up, SPEC §6). This crate knows nothing about how the scene was
//! written or how it will be drawn.

use glam::{Affine3A, Vec2, Vec3};
pub use soltex_mesh::Mesh;

pub mod budget;
pub mod color;
pub mod pool;
mod textures;
pub use budget::{Budget, Charge, OverBudget, TimedOut};
pub use textures::{ModCoulIo, TexFault, TextureFns};

/// Highlight parameters of one face (`setrefl`): the specular weight W and exponent n.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refl {
    pub w: f32,
    pub n: f32,
}

impl Default for Refl {
    /// A figure never given `setrefl` is matte with a soft highlight: W = 0, n = 10. MIRA's
    /// figures were matte by default; n only matters once W > 0.
    fn default() -> Refl {
        Refl { w: 0.0, n: 10.0 }
    }
}

/// Kay–Greenberg transparency parameters (`settransp`, SPEC §7.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transp {
    pub tmin: f32,
    pub tmax: f32,
    pub m: f32,
}

/// A texture space recorded by `init_text` (SPEC §7.1): a box in the figure's coordinates at
/// that moment, and the map from the figure's current coordinates back to them.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureSpace {
    pub min: Vec3,
    /// Box extent per axis; a zero extent has already been replaced by 1.
    pub extent: Vec3,
    /// Maps a point of the figure as it is now back to where it was at `init_text`
    /// (the report's inverse transformations, §I).
    pub init_from_world: Affine3A,
    /// `init_text2`'s table size (`Some(n)`: an n³ table), else direct evaluation.
    pub table_size: Option<u32>,
}

/// One figure as drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// `putnamefig`'s name, blank-trimmed ('' when never named).
    pub name: String,
    /// World-space geometry (every `translate`/`rotate`/`scale` already applied).
    pub mesh: Mesh,
    /// Linear RGB colour.
    pub color: Vec3,
    /// Per face, index `face - 1`.
    pub refl: Vec<Refl>,
    pub transp: Option<Transp>,
    pub texture: Option<TextureSpace>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// `perscam`: full vertical field of view in degrees.
    Perspective { fov_y_deg: f32 },
    /// `parcam`.
    Parallel,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub interest: Vec3,
    pub up: Vec3,
    pub projection: Projection,
    /// `window(lo, hi)`: the rectangle shown on the interest plane, world units.
    pub window: Option<(Vec2, Vec2)>,
    /// `viewport(lo, hi)` as fractions of `inqmaxviewport` (0..1 on each axis).
    pub viewport: Option<(Vec2, Vec2)>,
}

impl Default for Camera {
    fn default() -> Camera {
        Camera {
            eye: Vec3::new(0.0, 0.0, -300.0),
            interest: Vec3::ZERO,
            up: Vec3::Y,
            projection: Projection::Perspective { fov_y_deg: 28.0 },
            window: None,
            viewport: None,
        }
    }
}

/// A directional light (`point(n, colour, direction)`): light travels along `direction`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub number: i32,
    pub color: Vec3,
    pub direction: Vec3,
}

/// How the bump step is sized (SPEC §7.2, `bumpfootprint`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Footprint {
    #[default]
    Pixel,
    Figure,
}

/// Which texture spaces are on (`settexture`, `setmodcoul`, `settransparency`, `setfog`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct TextureFlags {
    pub texture: bool,
    pub modcoul: bool,
    pub transparency: bool,
    pub fog: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    pub width: u32,
    pub height: u32,
    /// n×n samples per pixel, 1..=8.
    pub antialias: u32,
    /// `afftype(d)`: 0 none, d ≥ 1 ordered dithering to d levels per channel.
    pub dither: u32,
    pub footprint: Footprint,
}

impl Default for Settings {
    /// The AED767 of the report: 767 × 575, no antialiasing, no dithering.
    fn default() -> Settings {
        Settings {
            width: 767,
            height: 575,
            antialias: 1,
            dither: 0,
            footprint: Footprint::Pixel,
        }
    }
}

/// Everything drawn, as it stood at `image`: plain data, no behaviour. The texture functions
/// are not part of it: the script hands them over beside it, as their own frozen program, and
/// the renderer is given an evaluator of them (`soltex_raster::render`'s `textures`).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Scene {
    pub figures: Vec<Figure>,
    pub camera: Camera,
    pub lights: Vec<Light>,
    /// `diffuse(colour)`: ambient light.
    pub ambient: Vec3,
    /// `bckcolor`, linear RGB.
    pub background: Vec3,
    pub settings: Settings,
    pub flags: TextureFlags,
}
