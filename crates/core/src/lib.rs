//! The `soltex` command line: parses arguments, drives the pipeline stages (script → raster →
//! image) and turns every failure into a message and an exit code. This crate is glue only: it
//! owns no rendering or language logic.
//!
//! Exit codes: 0 success, 1 I/O (a file that cannot be read or written), 2 scene error
//! (syntax, types, a runtime fault in the script; also clap's usage errors, before the scene
//! runs), 3 render error (a fault in a texture function, a render too large for
//! `--max-memory`, a NaN reaching a pixel). A degenerate camera is a scene error, reported at
//! its `perscam`/`parcam` line.

mod cli;
mod host;

use clap::Parser;
use cli::{Cli, Command};
use soltex_script::{ErrorKind, Failure, Options, Program};
use std::path::PathBuf;
use std::process::ExitCode;

/// Entry point of the `soltex` binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            let text = f.rendered.trim_end();
            if !text.is_empty() {
                eprintln!("{text}");
            }
            ExitCode::from(exit_code(f.kind))
        }
    }
}

fn exit_code(kind: ErrorKind) -> u8 {
    match kind {
        ErrorKind::Io => 1,
        ErrorKind::Scene => 2,
        ErrorKind::Render => 3,
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Check(args) => {
            let opts = script_options(&args)?;
            let program = Program::load(&args.scene, &opts)?;
            let mut host = host::CheckHost::default();
            let summary = program.run(&opts, &mut host)?;
            eprintln!(
                "{}: ok ({} image{})",
                args.scene.display(),
                summary.frames,
                plural(summary.frames)
            );
            Ok(())
        }
        Command::Params(args) => {
            let opts = script_options(&args)?;
            let program = Program::load(&args.scene, &opts)?;
            let params = program.params();
            if params.is_empty() {
                println!("{} has no params", args.scene.display());
            }
            for p in params {
                println!("{} : {} := {}    {}", p.name, p.ty, p.default, p.prompt);
            }
            Ok(())
        }
        Command::Eval { expr } => {
            let opts = Options::default();
            let value = soltex_script::eval_expr(&expr, &opts)?;
            println!("{value}");
            Ok(())
        }
        Command::Render(args) => {
            let opts = script_options(&args.script)?;
            let t0 = std::time::Instant::now();
            let program = Program::load(&args.script.scene, &opts)?;
            let mut host = host::RenderHost::new(&args);
            if args.verbose {
                eprintln!("parse+check: {:.3} s", t0.elapsed().as_secs_f64());
            }
            let t1 = std::time::Instant::now();
            let summary = program.run(&opts, &mut host)?;
            if args.verbose {
                let script = t1.elapsed().as_secs_f64() - host.image_seconds;
                eprintln!("script: {script:.3} s (without its images)");
            }
            if summary.frames == 0 {
                return Err(no_image(&program));
            }
            Ok(())
        }
        Command::Pick { script, x, y, view } => {
            let opts = script_options(&script)?;
            let program = Program::load(&script.scene, &opts)?;
            let mut host = host::PickHost::new(view, x, y);
            program.run(&opts, &mut host)?;
            match host.result {
                None => Err(no_image(&program)),
                Some(line) => {
                    println!("{line}");
                    Ok(())
                }
            }
        }
        Command::Batch(args) => host::batch(&args),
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

/// Options for the script stage from `--set`, `--lib` and `--allow-read`.
fn script_options(args: &cli::ScriptArgs) -> Result<Options, Failure> {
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
