//! The `soltex` command line: parses arguments, drives the pipeline stages (script → raster →
//! image) and turns every failure into a message and an exit code. This crate is glue only: it
//! owns no rendering or language logic.
//!
//! Exit codes: 0 success (also when standard output is closed by its reader), 1 I/O (a file
//! that cannot be read or written, an output that exists and is not a regular file, a full
//! standard output), 2 scene error (syntax, types, a runtime fault in the script; also usage
//! errors, before the scene runs: clap's, an output folder that is missing or not writable,
//! a flag that does not fit the output format, `pick` outside the image; see
//! [`preflight`]), 3 render error (a fault in a texture function, a
//! render too large for `--max-memory`, a NaN reaching a pixel, `--timeout` passed), 128 + n
//! on signal n (130 SIGINT, 143 SIGTERM, 129 SIGHUP; see [`stop`]). A degenerate camera is a
//! scene error, reported at its `perscam`/`parcam` line. Memory the script itself cannot get
//! is a scene error at the statement that asked for it.
//!
//! Colour: `--color auto|always|never` (auto: when standard error is a terminal and
//! `NO_COLOR` is unset, as `anstream` decides) is set once, process-wide, for clap's messages
//! and for every diagnostic ([`soltex_syntax::diag::set_color`]).
//!
//! Standard input and output: a scene named `-` is read from standard input (check, params,
//! render, pick; `uses` and `load` then resolve from the current folder); `render -o -
//! --format png|exr` writes the one image to standard output once the run succeeded.
//!
//! Limits: each run (each scene of a batch) gets one `Budget` — `--max-memory` (default
//! [`default_max_memory`]) and `--timeout` — shared by its script and its renders.

mod cli;
mod embedded;
mod farm;
mod host;
mod preflight;
mod serve;
mod stitch;
mod stop;
mod work;

use clap::{CommandFactory, FromArgMatches, ValueEnum};
use cli::{Cli, ColorWhen, Command};
use soltex_script::{Budget, ErrorKind, Failure, Options, Program};
use std::io::{IsTerminal, Read};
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
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    // Clap's own messages (a usage error, --help) come before the parsed flag: they follow
    // the `--color` found on the command line.
    set_color(color_flag(&args));
    let parsed = Cli::command()
        .try_get_matches_from(&args)
        .and_then(|m| Cli::from_arg_matches(&m).map(|cli| (cli, m)));
    let (cli, matches) = match parsed {
        Ok(p) => p,
        Err(e) => {
            // Help and version exit 0, usage errors 2; printed as clap prints them.
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    set_color(cli.color);
    match run(cli, &matches) {
        Ok(()) | Err(Stop::BrokenPipe) => ExitCode::SUCCESS,
        Err(Stop::Failed(f)) => {
            let text = f.rendered.trim_end();
            if !text.is_empty() {
                note(soltex_syntax::diag::paint_unlocated(text));
            }
            ExitCode::from(exit_code(f.kind))
        }
    }
}

/// The process-wide colour choice: `anstream`'s global choice (which clap's messages follow)
/// and the diagnostics renderer's, from `--color` and, for `auto`, `NO_COLOR`,
/// `CLICOLOR_FORCE` and whether standard error is a terminal.
fn set_color(when: ColorWhen) {
    let choice = match when {
        ColorWhen::Auto => anstream::ColorChoice::Auto,
        ColorWhen::Always => anstream::ColorChoice::Always,
        ColorWhen::Never => anstream::ColorChoice::Never,
    };
    choice.write_global();
    let on = anstream::AutoStream::choice(&std::io::stderr()) != anstream::ColorChoice::Never;
    soltex_syntax::diag::set_color(on);
}

/// The last `--color WHEN` / `--color=WHEN` before `--` (auto when none, or when its value
/// is not one clap would accept: clap then reports it).
fn color_flag(args: &[std::ffi::OsString]) -> ColorWhen {
    let mut when = ColorWhen::Auto;
    let mut it = args.iter().skip(1).map(|a| a.to_str());
    while let Some(arg) = it.next() {
        let value = match arg {
            Some("--") => break,
            Some("--color") => it.next().flatten(),
            Some(a) => a.strip_prefix("--color="),
            None => None,
        };
        if let Some(w) = value.and_then(|v| ColorWhen::from_str(v, false).ok()) {
            when = w;
        }
    }
    when
}

/// Whether the flag `id` (a field name) of the subcommand was given on the command line.
fn given(matches: &clap::ArgMatches, id: &str) -> bool {
    matches.subcommand().and_then(|(_, m)| m.value_source(id))
        == Some(clap::parser::ValueSource::CommandLine)
}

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

fn run(cli: Cli, matches: &clap::ArgMatches) -> Result<(), Stop> {
    match cli.command {
        Command::Check(args) => {
            let opts = script_options(&args)?;
            let program = load(&args.scene, &opts)?;
            let mut host = host::CheckHost;
            let summary = program.run(&opts, &mut host)?;
            // What `render` refuses, `check` refuses.
            if summary.frames == 0 {
                return Err(no_image(&program).into());
            }
            let name = if args.scene.as_os_str() == "-" {
                "<stdin>".into()
            } else {
                args.scene.display().to_string()
            };
            note(format_args!(
                "{name}: ok ({} image{})",
                summary.frames,
                plural(summary.frames)
            ));
            Ok(())
        }
        Command::Params { script, json } => {
            let opts = script_options(&script)?;
            let program = load(&script.scene, &opts)?;
            let params = program.params();
            // --set applied (and checked) as `render` applies it.
            let values = program.param_values(&opts)?;
            if json {
                let list: Vec<serde_json::Value> = params
                    .iter()
                    .zip(&values)
                    .map(|(p, v)| {
                        serde_json::json!({
                            "name": p.name,
                            "type": p.ty,
                            "default": p.default,
                            "value": v,
                            "prompt": p.prompt,
                        })
                    })
                    .collect();
                return print(serde_json::Value::Array(list));
            }
            if params.is_empty() {
                print(format_args!("{} has no params", script.scene.display()))?;
            }
            for (p, v) in params.iter().zip(&values) {
                print(format_args!(
                    "{} : {} := {}    {}",
                    p.name, p.ty, v, p.prompt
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
            // The output is checked before any work (preflight.rs); an output that exists and
            // is not a regular file is refused too: the first unit's name and every entry of
            // the folder named like a later unit of this process (each is checked again before
            // it is rendered, and by the writer).
            let target = preflight::check_render(&args, &|id| given(matches, id))?;
            let opts = script_options(&args.job.script)?;
            let mut plan = farm::Plan::new(&args.output, &args.farm, opts.max_frames)?;
            if args.output.as_os_str() != "-" {
                plan.check_outputs().map_err(output_failure)?;
            }
            let t0 = std::time::Instant::now();
            let program = load(&args.job.script.scene, &opts)?;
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
            if let preflight::Target::Stdout(format) = target {
                host.stream_to_stdout(format);
            }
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
            if let Some(bytes) = host.streamed.take() {
                stop::write_stdout(&bytes)?;
            }
            host.plan.status("done");
            // One line on a terminal; nothing when piped or --quiet.
            if !args.quiet && std::io::stderr().is_terminal() {
                note(summary_line(&host, t0.elapsed()));
            }
            Ok(())
        }
        Command::Pick {
            script,
            x,
            y,
            view,
            json,
        } => {
            let opts = script_options(&script)?;
            let program = load(&script.scene, &opts)?;
            let mut host = host::PickHost::new(view, x, y);
            program.run(&opts, &mut host)?;
            match host.result {
                None => Err(no_image(&program).into()),
                Some(picked) if json => print(picked.json()),
                Some(picked) => print(picked),
            }
        }
        Command::Batch(args) => {
            preflight::check_batch(&args)?;
            host::batch(&args).map_err(Stop::from)
        }
        Command::Stitch(args) => {
            let target = preflight::check_stitch(&args, &|id| given(matches, id))?;
            let opts = script_options(&args.job.script)?;
            match stitch::stitch(&args, target, &opts)? {
                Some(bytes) => stop::write_stdout(&bytes),
                None => Ok(()),
            }
        }
        Command::Frames(args) => {
            preflight::check_frames(&args, &|id| given(matches, id))?;
            let opts = script_options(&args.job.script)?;
            farm::frames_command(&args, &opts).map_err(Stop::from)
        }
        Command::Completions { shell } => {
            let mut bytes = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "soltex", &mut bytes);
            stop::write_stdout(&bytes)
        }
        Command::Man { command } => {
            let mut cmd = Cli::command();
            cmd.build();
            let page = match &command {
                None => cmd,
                Some(name) => match cmd.find_subcommand(name) {
                    // `build` named it `soltex-render`, as git's pages are named.
                    Some(sub) => sub.clone(),
                    None => {
                        return Err(preflight::usage(format!(
                            "error: no command `{name}`; the commands are: {}",
                            cmd.get_subcommands()
                                .map(|c| c.get_name().to_string())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ))
                        .into());
                    }
                },
            };
            let mut bytes = Vec::new();
            clap_mangen::Man::new(page)
                .render(&mut bytes)
                .map_err(|e| Failure {
                    kind: ErrorKind::Io,
                    rendered: format!("error: cannot render the manual page: {e}"),
                })?;
            stop::write_stdout(&bytes)
        }
        Command::Serve(args) => serve::serve(&args),
    }
}

/// The line a successful render prints on a terminal: what it wrote and how long it took.
fn summary_line(host: &host::RenderHost, took: Duration) -> String {
    let n = host.written.len();
    let what = match host.written.as_slice() {
        [] if host.streamed_any => "1 image to standard output".to_string(),
        [] => "nothing (every unit was up to date)".to_string(),
        [one] => format!("1 file, {}", one.display()),
        [first, .., last] => format!("{n} files, {} … {}", first.display(), last.display()),
    };
    format!("wrote {what} in {:.1} s", took.as_secs_f64())
}

/// Reads and checks the scene `path`, or the scene on standard input when `path` is `-`
/// (named `<stdin>` in messages; its `uses` and `load` resolve from the current folder).
fn load(path: &std::path::Path, opts: &Options) -> Result<Program, Failure> {
    if path.as_os_str() != "-" {
        return Program::load(path, opts);
    }
    let limit = soltex_sandbox::MAX_SOURCE_BYTES;
    let mut bytes = Vec::new();
    let read = std::io::Read::take(std::io::stdin().lock(), limit + 1).read_to_end(&mut bytes);
    let io = |why: String| Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: cannot read the scene from standard input: {why}"),
    };
    read.map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > limit {
        return Err(io(format!("it is larger than {} MiB", limit >> 20)));
    }
    let text = String::from_utf8(bytes).map_err(|e| Failure {
        kind: ErrorKind::Scene,
        rendered: format!(
            "error: the scene on standard input is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })?;
    Program::load_source("<stdin>", &text, opts)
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
        embedded: embedded::MODULES,
        allow_read: args.allow_read.clone(),
        color: soltex_syntax::diag::color(),
        max_frames: limits.max_frames,
        budget: budget(limits.max_memory, limits.timeout),
        ..Options::default()
    })
}

/// The project's `shaders-cpu/` on disk: `$SOLTEX_SHADERS`, else the nearest `shaders-cpu`
/// above the executable (a cargo build). Without one, `uses` finds the copies built into the
/// binary ([`embedded::MODULES`]).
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
    None
}
