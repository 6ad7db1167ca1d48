//! Frame-level criterion benchmarks (being written).
fn main() {}
