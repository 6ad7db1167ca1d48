//! The texture-space noise functions of SPEC §4 and §7.3: the report's `Hasard` (a 32-entry
//! hash table read along three strides), Perlin's improved gradient noise (2002) with an
//! optional lattice period, and Perlin's 1985 sums `fbm` and `turbulence`.
//!
//! Everything here is a pure function of its arguments: no global state, no seeding at run
//! time, the same bits on every call and every thread. The functions work in `f64` (the script
//! interpreter's number type); their eight-lane `f32` kernels for compiled texture code are
//! `soltex_shade::simd`'s, tested against these. [`lanes`] holds the `f32x8` rounding shared by
//! the SIMD code and the one AVX2 policy ([`lanes::Isa`]).
//!
//! This crate knows nothing about texture boxes, figures or the scene language: callers hand
//! it the normalised coordinate (SPEC §7.1) or whatever point they like.

mod hasard;
pub mod lanes;
mod perlin;

pub use hasard::{HAS, has_y_index, has_z_index, hasard};
pub use perlin::{MAX_OCTAVES, PERM, fbm, noise, turbulence};
