//! The multithreaded scanline core and its passes. (being written)
pub mod frame;
pub use frame::{Frame, Layer};
