//! Fuzz target: bytes → a model file, parsed as OBJ and as glTF (`soltex_mesh::load::parse_model`)
//! through a sandbox that allows nothing (external buffers are refused, never read). Any panic
//! or error that does not name the model is a bug. The logic lives in the harness
//! (`src/lib.rs`), shared with the replay test `tests/fuzz_corpus.rs`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(e) = soltex_fuzz::model_loaders(data) {
        panic!("{e}");
    }
});
