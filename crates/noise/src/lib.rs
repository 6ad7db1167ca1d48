//! The texture-space noise functions of SPEC §4 and §7.3: the report's `Hasard` (a 32-entry
//! hash table read along three strides), Perlin's improved gradient noise (2002) with an
//! optional lattice period, and Perlin's 1985 sums `fbm` and `turbulence`.
//!
//! Everything here is a pure function of its arguments: no global state, no seeding at run
//! time, the same bits on every call and every thread. The scalar functions work in `f64`
//! (the script interpreter's number type); the `*_batch` functions take `f32` slices for the
//! compiled texture code and agree with the scalar ones to `f32` rounding.
//!
//! This crate knows nothing about texture boxes, figures or the scene language: callers hand
//! it the normalised coordinate (SPEC §7.1) or whatever point they like.

mod batch;
mod hasard;
pub mod lanes;
mod perlin;

pub use batch::{fbm_batch, hasard_batch, noise_batch, turbulence_batch};
pub use hasard::{HAS, has_y_index, has_z_index, hasard};
pub use perlin::{MAX_OCTAVES, PERM, fbm, noise, turbulence};
