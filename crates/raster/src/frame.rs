//! The rendered picture: linear RGBA plus the optional per-pixel layers (AOVs). This is the
//! raster stage's output and the image stage's only input. Knows nothing about file formats.

use glam::Vec3;

/// One extra per-pixel layer (an AOV): `depth` (1 channel: distance along the line of sight),
/// `normal` (3: the shading normal, world space), `position` (3: world point), `texcoord`
/// (3: normalised texture coordinate t, 0 where a figure has no texture space).
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// Layer name as written to EXR (`depth`, `normal`, `position`, `texcoord`).
    pub name: &'static str,
    /// Channel names, e.g. `["Z"]` or `["X", "Y", "Z"]`.
    pub channels: &'static [&'static str],
    /// Interleaved, row-major from the top row: `channels.len()` values per pixel.
    pub data: Vec<f32>,
}

/// A finished frame. `rgba` is linear (SPEC §6), row-major from the top-left pixel; alpha is
/// the coverage of figures (0 on the background).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    pub layers: Vec<Layer>,
}

impl Frame {
    /// A frame filled with one colour (alpha 0), no layers.
    pub fn filled(width: u32, height: u32, background: Vec3) -> Frame {
        let px = [background.x, background.y, background.z, 0.0];
        Frame {
            width,
            height,
            rgba: vec![px; width as usize * height as usize],
            layers: Vec::new(),
        }
    }
}
