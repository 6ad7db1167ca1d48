//! [`RenderError`], why a render failed, and its message. Knows nothing about where the
//! errors are found.

use crate::region::RegionError;
use soltex_scene::{OverBudget, TexFault, TimedOut};
use std::fmt;

/// Why a render failed.
#[derive(Clone, Debug, PartialEq)]
pub enum RenderError {
    /// The render's estimate does not fit in the budget.
    TooLarge {
        /// "rendering 767×575 at antialias 1".
        what: String,
        needed_bytes: u64,
        in_use: u64,
        limit: u64,
    },
    /// A band's fragment lists grew past the budget (says which band).
    OutOfMemory(String),
    /// The budget's deadline passed during the render.
    Timeout(TimedOut),
    /// A texture function failed; the message is already located in the scene file.
    Texture(TexFault),
    /// A camera or image setting that defines no picture (eye = interest, up parallel to the
    /// line of sight, empty window or viewport, empty image, …).
    Degenerate(String),
    /// A NaN or infinite colour reached a pixel (says which pixel and figure), or a height
    /// function returned one (says which figure and t). Texture functions that detect their
    /// own NaN report it as [`RenderError::Texture`] with the scene location instead.
    NaN(String),
    /// A setting outside its range (e.g. `antialias` outside 1..=8).
    BadSetting(String),
    /// [`RenderOptions::region`] is empty or not inside the image.
    Region(RegionError),
    /// `pick` was asked for a pixel outside the image.
    PixelOutside {
        x: u32,
        y: u32,
        width: u32,
        height: u32,
    },
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::TooLarge {
                what,
                needed_bytes,
                in_use,
                limit,
            } => write!(
                f,
                "{what} {}",
                OverBudget {
                    requested: *needed_bytes,
                    in_use: *in_use,
                    limit: *limit
                }
            ),
            RenderError::OutOfMemory(m) => write!(f, "{m}"),
            RenderError::Timeout(t) => write!(f, "{t}"),
            RenderError::Texture(t) => write!(f, "{t}"),
            RenderError::Degenerate(m) => write!(f, "degenerate view: {m}"),
            RenderError::NaN(m) => write!(f, "{m}"),
            RenderError::BadSetting(m) => write!(f, "{m}"),
            RenderError::Region(e) => write!(f, "{e}"),
            RenderError::PixelOutside {
                x,
                y,
                width,
                height,
            } => {
                write!(f, "pixel ({x}, {y}) is outside the {width}×{height} image")
            }
        }
    }
}

impl std::error::Error for RenderError {}
