//! Fuzz target: bytes → scene text → parse and check, and the diagnostic renderer on the same
//! text; every report must be bounded (line width, count) and hold no raw control or bidi
//! character. The logic lives in the harness (`src/lib.rs`, `diagnostics`), shared with the
//! replay test `tests/fuzz_corpus.rs`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = soltex_fuzz::diagnostics(data) {
        panic!("{e}");
    }
});
