//! What `render` and `batch` check about their outputs before the scene runs (issue #16):
//! the output folder exists and this process may write into it, the flags fit the format
//! (`--aov` needs EXR; `--depth`, `--display`, `--png-compression` are PNG's), and `-o -`
//! (standard output) comes with a `--format` and with nothing that needs file names. Each
//! of these is a usage error, exit 2; an output that exists and is not a regular file stays
//! an I/O error (exit 1, `soltex_image::check_frame_outputs`). Owns no writing.

use crate::cli::{FormatArg, OutputArgs, RenderArgs};
use soltex_image::Format;
use soltex_script::{ErrorKind, Failure};
use std::io::IsTerminal;
use std::path::Path;

/// Where `render` writes its frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// Files named from `-o` (and frame numbers).
    Files(Format),
    /// The one image, to standard output (`-o -`).
    Stdout(Format),
}

/// A usage error: exit 2, before anything runs; it ends as clap's usage errors end.
pub fn usage(message: impl Into<String>) -> Failure {
    Failure {
        kind: ErrorKind::Scene,
        rendered: format!("{}\n\nFor more information, try '--help'.", message.into()),
    }
}

fn format_of(f: FormatArg) -> Format {
    match f {
        FormatArg::Png => Format::Png,
        FormatArg::Exr => Format::Exr,
    }
}

fn format_name(f: Format) -> &'static str {
    match f {
        Format::Png => "PNG",
        Format::Exr => "EXR",
    }
}

/// Whether `dir` exists as a folder this process may create files in, as a usage error
/// naming it otherwise. `what` names the flag it came from (`-o`).
pub fn check_writable_dir(dir: &Path, what: &str) -> Result<(), Failure> {
    let shown = dir.display();
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(usage(format!(
                "error: cannot write into `{shown}` ({what}): it is not a folder"
            )));
        }
        Err(_) => {
            return Err(usage(format!(
                "error: cannot write into `{shown}` ({what}): no such folder\n  \
                 = note: soltex does not create it: `mkdir -p {shown}` first"
            )));
        }
    }
    // The effective ids decide, as they will when the file is created (and a read-only
    // file system answers EROFS).
    let access = rustix::fs::Access::WRITE_OK | rustix::fs::Access::EXEC_OK;
    match rustix::fs::accessat(rustix::fs::CWD, dir, access, rustix::fs::AtFlags::EACCESS) {
        Ok(()) => Ok(()),
        Err(e) => Err(usage(format!(
            "error: cannot write into `{shown}` ({what}): {}",
            std::io::Error::from(e)
        ))),
    }
}

/// The flags of `args` that only PNG (or only EXR) uses, against `format`. `given` tells
/// whether a flag was on the command line (not its default).
pub fn check_format_flags(
    format: Format,
    o: &OutputArgs,
    given: &dyn Fn(&str) -> bool,
) -> Result<(), Failure> {
    match format {
        Format::Png if !o.aov.is_empty() => Err(usage(
            "error: --aov needs an EXR output: PNG has no room for extra layers\n  \
             = note: write to a .exr file (or --format exr)",
        )),
        Format::Exr => {
            let png_only: Vec<&str> = [
                ("depth", "--depth"),
                ("display", "--display"),
                ("png_compression", "--png-compression"),
            ]
            .into_iter()
            .filter(|(id, _)| given(id))
            .map(|(_, flag)| flag)
            .collect();
            if png_only.is_empty() {
                Ok(())
            } else {
                let verb = if png_only.len() == 1 {
                    "applies"
                } else {
                    "apply"
                };
                Err(usage(format!(
                    "error: {} only {verb} to PNG output, and this output is EXR\n  \
                     = note: EXR keeps the linear 32-bit float values as rendered",
                    png_only.join(", ")
                )))
            }
        }
        Format::Png => {
            let exr_only: Vec<&str> =
                [("half", "--half"), ("exr_compression", "--exr-compression")]
                    .into_iter()
                    .filter(|(id, _)| given(id))
                    .map(|(_, flag)| flag)
                    .collect();
            if exr_only.is_empty() {
                Ok(())
            } else {
                let verb = if exr_only.len() == 1 {
                    "applies"
                } else {
                    "apply"
                };
                Err(usage(format!(
                    "error: {} only {verb} to EXR output, and this output is PNG\n  \
                     = note: write to a .exr file (or --format exr)",
                    exr_only.join(", ")
                )))
            }
        }
    }
}

/// Everything `render` checks about its output before the scene runs (module doc).
pub fn check_render(args: &RenderArgs, given: &dyn Fn(&str) -> bool) -> Result<Target, Failure> {
    if args.output.as_os_str() == "-" {
        let Some(format) = args.format else {
            return Err(usage(
                "error: `-o -` writes the image to standard output and needs its format: \
                 add --format png or --format exr",
            ));
        };
        let farm = &args.farm;
        let named: Vec<&str> = [
            (farm.tiles.is_some(), "--tiles"),
            (farm.region.is_some(), "--region"),
            (farm.shard.is_some(), "--shard"),
            (farm.skip_existing, "--skip-existing"),
            (farm.progress.is_some(), "--progress"),
        ]
        .into_iter()
        .filter_map(|(on, flag)| on.then_some(flag))
        .collect();
        if !named.is_empty() {
            return Err(usage(format!(
                "error: `-o -` streams one whole image to standard output; {} need output \
                 files",
                named.join(", ")
            )));
        }
        if std::io::stdout().is_terminal() {
            return Err(usage(format!(
                "error: `-o -` would write {} bytes to a terminal: redirect standard output \
                 (`> image.{}`) or pipe it",
                format_name(format_of(format)),
                format_name(format_of(format)).to_lowercase()
            )));
        }
        let format = format_of(format);
        check_format_flags(format, &args.job.output_opts, given)?;
        return Ok(Target::Stdout(format));
    }
    let format = match Format::from_path(&args.output) {
        Ok(f) => f,
        Err(e) => return Err(usage(format!("error: {e}"))),
    };
    if let Some(f) = args.format
        && format_of(f) != format
    {
        return Err(usage(format!(
            "error: --format {} disagrees with the output `{}`, a {} file",
            format_name(format_of(f)).to_lowercase(),
            args.output.display(),
            format_name(format)
        )));
    }
    check_writable_dir(&soltex_image::atomic::parent_dir(&args.output), "-o")?;
    check_format_flags(format, &args.job.output_opts, given)?;
    // An output that exists and is not a regular file is refused before any work (exit 1):
    // the first frame's name and every later frame's that exists (each is checked again
    // before it is rendered, and by the writer).
    soltex_image::check_frame_outputs(&args.output).map_err(|e| Failure {
        kind: ErrorKind::Io,
        rendered: format!("error: {e}"),
    })?;
    Ok(Target::Files(format))
}
