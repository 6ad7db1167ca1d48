//! Fuzz target: bytes → scene text → parse, check (`Program::load_source`) → `run` with a host
//! whose `image` does nothing. Any panic, hang or stack overflow is a bug. The logic lives in
//! the harness (`src/lib.rs`), shared with the replay test `tests/fuzz_corpus.rs`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = soltex_fuzz::parse_check_run(data) {
        panic!("{e}");
    }
});
