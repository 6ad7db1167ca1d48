//! The `soltex` binary: everything lives in the `soltex-core` library.

fn main() -> std::process::ExitCode {
    soltex_core::main()
}
