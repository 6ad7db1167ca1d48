//! The `soltex` command line: parses arguments, drives the pipeline stages (script → raster →
//! image) and turns every failure into a message and an exit code. This crate is glue only: it
//! owns no rendering or language logic.
//!
//! Exit codes: 0 success (also when standard output is closed by its reader), 1 I/O (a file
//! that cannot be read or written, an output that exists and is not a regular file, a full
//! standard output), 2 scene error (syntax, types, a runtime fault in the script; also clap's
//! usage errors, before the scene runs), 3 render error (a fault in a texture function, a
//! render too large for `--max-memory`, a NaN reaching a pixel, `--timeout` passed), 128 + n
//! on signal n (130 SIGINT, 143 SIGTERM, 129 SIGHUP; see [`stop`]). A degenerate camera is a
//! scene error, reported at its `perscam`/`parcam` line. Memory the script itself cannot get
//! is a scene error at the statement that asked for it.
//!
//! Limits: each run (each scene of a batch) gets one `Budget` — `--max-memory` (default
//! [`default_max_memory`]) and `--timeout` — shared by its script and its renders.

mod cli;
mod farm;
mod host;
mod stitch;
mod stop;
mod work;

use clap::Parser;
use cli::{Cli, Command};
use soltex_script::{Budget, ErrorKind, Failure, Options, Program};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;
use stop::{Stop, note, print};

/// The default `--max-memory`: half the physical memory, and never more than half the
/// address-space limit (`RLIMIT_AS`) when one is set — a run under `ulimit -v` or
/// `prlimit --as` then fails with a located message instead of an allocator abort (the other
/// half covers the program, the interpreter's stack and what is not charged). 4 GiB when
/// neither can be read.
pub fn default_max_memory() -> u64 {
    // SAFETY: sysconf and getrlimit only read process/system values into locals.
    let (pages, page) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    let physical = if pages > 0 && page > 0 {
        (pages as u64).saturating_mul(page as u64)
    } else {
        8 << 30
    };
    let mut limit = physical / 2;
    let mut rl = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `rl` is a valid, writable rlimit.
    if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut rl) } == 0
        && rl.rlim_cur != libc::RLIM_INFINITY
    {
        limit = limit.min(rl.rlim_cur / 2);
    }
    limit
}

/// The run's budget from `--max-memory` (MiB) and `--timeout` (seconds).
pub fn budget(max_memory_mib: Option<u64>, timeout: Option<f64>) -> Arc<Budget> {
    let bytes = max_memory_mib.map_or_else(default_max_memory, |m| m.saturating_mul(1 << 20));
    Arc::new(Budget::new(bytes).with_timeout(timeout.map(Duration::from_secs_f64)))
}

/// Entry point of the `soltex` binary.
pub fn main() -> ExitCode {
    stop::install_signal_handlers();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) | Err(Stop::BrokenPipe) => ExitCode::SUCCESS,
        Err(Stop::Failed(f)) => {
            let text = f.rendered.trim_end();
            if !text.is_empty() {
                note(text);
            }
            ExitCode::from(exit_code(f.kind))
        }
    }
}

/// An output-file problem found before any work, as a failure of class I/O (exit 1).
fn output_failure(e: soltex_image::ImageError) -> Failure {
    Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: {e}"),
    }
}

fn exit_code(kind: ErrorKind) -> u8 {
    match kind {
        ErrorKind::Io => 1,
        ErrorKind::Scene => 2,
        ErrorKind::Render => 3,
    }
}

fn run(cli: Cli) -> Result<(), Stop> {
    match cli.command {
        Command::Check(args) => {
            let opts = script_options(&args)?;
            let program = Program::load(&args.scene, &opts)?;
            let mut host = host::CheckHost;
            let summary = program.run(&opts, &mut host)?;
            note(format_args!(
                "{}: ok ({} image{})",
                args.scene.display(),
                summary.frames,
                plural(summary.frames)
            ));
            Ok(())
        }
        Command::Params(args) => {
            let opts = script_options(&args)?;
            let program = Program::load(&args.scene, &opts)?;
            let params = program.params();
            if params.is_empty() {
                print(format_args!("{} has no params", args.scene.display()))?;
            }
            for p in params {
                print(format_args!(
                    "{} : {} := {}    {}",
                    p.name, p.ty, p.default, p.prompt
                ))?;
            }
            Ok(())
        }
        Command::Eval { expr } => {
            let opts = Options::default();
            let value = soltex_script::eval_expr(&expr, &opts)?;
            print(value)?;
            Ok(())
        }
        Command::Render(args) => {
            // An output that exists and is not a regular file is refused before any work: the
            // first unit's name and every entry of the folder named like a later unit of this
            // process (each is checked again before it is rendered, and by the writer).
            let opts = script_options(&args.job.script)?;
            let mut plan = farm::Plan::new(&args.output, &args.farm, opts.max_frames)?;
            plan.check_outputs().map_err(output_failure)?;
            let t0 = std::time::Instant::now();
            let program = Program::load(&args.job.script.scene, &opts)?;
            plan.fingerprint = farm::job_fingerprint(&program, &args.job);
            plan.count_if_needed(&program, &opts)?;
            if plan.frame_count == Some(0) {
                return Err(no_image(&program).into());
            }
            if plan.is_empty() {
                plan.status("nothing to do: this shard holds no work");
                return Ok(());
            }
            let mut host = host::RenderHost::new(&args, opts.budget.clone(), plan);
            if args.verbose {
                note(format_args!(
                    "parse+check: {:.3} s",
                    t0.elapsed().as_secs_f64()
                ));
            }
            let t1 = std::time::Instant::now();
            let summary = program.run(&opts, &mut host)?;
            if args.verbose {
                let script = t1.elapsed().as_secs_f64() - host.image_seconds;
                note(format_args!("script: {script:.3} s (without its images)"));
            }
            if summary.frames == 0 {
                return Err(no_image(&program).into());
            }
            host.plan.check_end(summary.frames)?;
            host.plan.status("done");
            Ok(())
        }
        Command::Pick { script, x, y, view } => {
            let opts = script_options(&script)?;
            let program = Program::load(&script.scene, &opts)?;
            let mut host = host::PickHost::new(view, x, y);
            program.run(&opts, &mut host)?;
            match host.result {
                None => Err(no_image(&program).into()),
                Some(line) => print(line),
            }
        }
        Command::Batch(args) => host::batch(&args).map_err(Stop::from),
        Command::Stitch(args) => {
            let opts = script_options(&args.job.script)?;
            stitch::stitch(&args, &opts).map_err(Stop::from)
        }
        Command::Frames(args) => {
            let opts = script_options(&args.job.script)?;
            farm::frames_command(&args, &opts).map_err(Stop::from)
        }
    }
}

/// "Nothing to render", located at the end of the scene's text (where an `image;` is missing).
fn no_image(program: &Program) -> Failure {
    let sources = program.sources();
    let main = soltex_syntax::FileId(0);
    let text = &sources.get(main).text;
    let end = text.trim_end().len();
    let start = text[..end].char_indices().next_back().map_or(0, |(i, _)| i);
    let d = soltex_syntax::Diagnostic::error(
        "the scene never calls `image`, so there is nothing to render",
        soltex_syntax::Span::new(main, start, end),
    )
    .with_primary_text("the script ends here")
    .with_note("`draw` the figures, then `image;` renders them");
    Failure {
        kind: ErrorKind::Scene,
        rendered: soltex_syntax::diag::render(sources, &d, false),
    }
}

fn plural(n: u32) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// Options for the script stage from `--set`, `--lib`, `--allow-read` and the limits.
fn script_options(args: &cli::ScriptArgs) -> Result<Options, Failure> {
    let limits = &args.limits;
    let mut pairs = Vec::new();
    for s in &args.sets {
        let Some((name, value)) = s.split_once('=') else {
            return Err(Failure {
                kind: ErrorKind::Scene,
                rendered: format!("error: --set expects NAME=VALUE, got `{s}`"),
            });
        };
        pairs.push((name.trim().to_string(), value.trim().to_string()));
    }
    Ok(Options {
        sets: pairs,
        lib_dirs: args.libs.clone(),
        shaders_dir: shaders_dir(),
        allow_read: args.allow_read.clone(),
        color: false,
        max_frames: limits.max_frames,
        budget: budget(limits.max_memory, limits.timeout),
        ..Options::default()
    })
}

/// The project's `shaders-cpu/`: `$SOLTEX_SHADERS`, else the nearest `shaders-cpu` above the
/// executable (a cargo build), else the one beside the sources this binary was built from.
pub fn shaders_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("SOLTEX_SHADERS") {
        return Some(PathBuf::from(dir));
    }
    if let Ok(exe) = std::env::current_exe() {
        for dir in exe.ancestors().skip(1) {
            let candidate = dir.join("shaders-cpu");
            if candidate.is_dir() {
                return Some(candidate);
            }
        }
    }
    let built = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shaders-cpu");
    built.is_dir().then_some(built)
}
