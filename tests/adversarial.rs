//! The adversarial corpus (`tests/adversarial/`): scenes, models and environments as a hostile
//! user would write them — paths out of the sandbox, FIFOs and devices, planted symlinks,
//! exponential recursion, endless allocation, huge identifiers — each beside the exact message
//! it must give. The case format is the shared runner's (`tests/util/corpus.rs`); here every
//! run is bounded by a timeout and an address-space cap, so a hang or an allocator abort fails
//! its case by name. Case numbers are grouped by class: 1xx reads (the sandbox), 2xx
//! diagnostics and source limits, 3xx writes, 4xx the resource budget. Knows nothing about the
//! crates' internals.

mod util;

use util::corpus::Limits;

/// Per case: well past what any case needs on a busy 2-core machine, far below a hang.
const LIMITS: Limits = Limits {
    seconds: 60,
    address_space: 4 << 30,
};

#[test]
fn adversarial_inputs() {
    util::corpus::run("adversarial", 60, Some(LIMITS));
}
