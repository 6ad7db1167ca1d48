//! The bad-input corpus (`tests/bad/`): malformed scenes, each beside the exact message it
//! must give. Every case is a scene `NN-name.stx` (its model and module files live in
//! `tests/bad/files/`) and a sibling `NN-name.expected`; the case format and what is asserted
//! of every case are those of the shared runner, `tests/util/corpus.rs`. Knows nothing about
//! the crates' internals.

mod util;

#[test]
fn bad_inputs() {
    util::corpus::run("bad", 30, None);
}
