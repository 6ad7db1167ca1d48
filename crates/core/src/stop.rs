//! How `soltex` stops: on a signal, on a closed or full standard output, and with what exit
//! code. Glue between the OS and `soltex_image::atomic`'s registry of live temporaries.
//!
//! - **Signals.** SIGINT, SIGTERM and SIGHUP are caught by a thread (`signal-hook`), which
//!   removes every temporary file this process has not yet renamed
//!   ([`soltex_image::atomic::abandon`], after which no write publishes anything) and exits
//!   with 128 + the signal's number: 130, 143, 129, at once, even mid-render (the render is
//!   abandoned). A second signal while that runs ends the process by the default action.
//! - **Standard output.** Everything soltex prints for a user to read on stdout (`params`,
//!   `eval`, `pick`) goes through [`print`], images and generated text (`render -o -`,
//!   `completions`, `man`) through [`write_stdout`]; both check every write: a closed pipe
//!   (`soltex params s.stx | head -1`) stops the command quietly with exit 0, as ripgrep
//!   does; any other failure (`> /dev/full`) is an I/O error, exit 1. Never a panic.
//! - **Standard error.** Messages go through [`note`], which ignores write failures: there is
//!   nowhere left to report them, and `eprintln!` would panic.

use soltex_script::{ErrorKind, Failure};
use std::fmt::Display;
use std::io::Write;

/// Why a command ended early.
#[derive(Debug)]
pub enum Stop {
    /// A failure with its message and exit-code class.
    Failed(Failure),
    /// Standard output was closed by its reader: stop quietly, exit 0.
    BrokenPipe,
}

impl From<Failure> for Stop {
    fn from(f: Failure) -> Stop {
        Stop::Failed(f)
    }
}

/// Writes `line` and a newline to standard output and flushes it (see the module doc).
pub fn print(line: impl Display) -> Result<(), Stop> {
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(Stop::BrokenPipe),
        Err(e) => Err(Stop::Failed(Failure {
            kind: ErrorKind::Io,
            rendered: format!("error: cannot write to standard output: {e}"),
        })),
    }
}

/// Writes `bytes` (an image, a completion script) to standard output and flushes it, with
/// [`print`]'s handling of a closed pipe and of other failures.
pub fn write_stdout(bytes: &[u8]) -> Result<(), Stop> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(Stop::BrokenPipe),
        Err(e) => Err(Stop::Failed(Failure {
            kind: ErrorKind::Io,
            rendered: format!("error: cannot write to standard output: {e}"),
        })),
    }
}

/// Writes `line` and a newline to standard error, ignoring failure (see the module doc).
pub fn note(line: impl Display) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// The exit status of a process stopped by signal `signal`: 128 + its number.
pub fn signal_exit_code(signal: i32) -> i32 {
    128 + signal
}

/// Starts the thread that turns SIGINT, SIGTERM and SIGHUP into a clean exit (module doc).
/// Without it (on failure to register, or off Unix) the signals keep their default action,
/// which leaves no partial output either where the writer uses anonymous files.
pub fn install_signal_handlers() {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        use std::sync::Arc;
        use std::sync::atomic::{AtomicBool, Ordering};
        const SIGNALS: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];
        let stopping = Arc::new(AtomicBool::new(false));
        for sig in SIGNALS {
            // Registered first, so the second signal finds the flag set and is fatal.
            let _ = signal_hook::flag::register_conditional_default(sig, Arc::clone(&stopping));
        }
        let Ok(mut signals) = signal_hook::iterator::Signals::new(SIGNALS) else {
            return;
        };
        let flag = Arc::clone(&stopping);
        let spawned = std::thread::Builder::new()
            .name("soltex-signals".into())
            .spawn(move || {
                if let Some(sig) = signals.forever().next() {
                    stopping.store(true, Ordering::SeqCst);
                    soltex_image::atomic::abandon();
                    std::process::exit(signal_exit_code(sig));
                }
            });
        if spawned.is_err() {
            // Nobody would act on a caught signal: let the first one have its default action.
            flag.store(true, Ordering::SeqCst);
        }
    }
}
