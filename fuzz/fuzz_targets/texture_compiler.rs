//! Fuzz target: bytes → the body of a `BUMP` inside a fixed scene → run the script, then
//! evaluate the captured scene's texture functions on a few points, interpreted and (feature
//! `shade`) compiled by crate shade. The logic lives in the harness (`src/lib.rs`), shared
//! with the replay test `tests/fuzz_corpus.rs`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = soltex_fuzz::texture_compiler(data) {
        panic!("{e}");
    }
});
