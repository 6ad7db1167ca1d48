//! What `render`, `stitch`, `frames` and `batch` check about their outputs before the scene
//! runs (issue #16):
//! the output folder exists and this process may write into it, the flags fit the format
//! (`--aov` needs EXR; `--depth`, `--display`, `--png-compression` are PNG's), and `-o -`
//! (standard output) comes with a `--format` and with nothing that needs file names. Each
//! of these is a usage error, exit 2; an output that exists and is not a regular file stays
//! an I/O error (exit 1, `soltex_image::check_frame_outputs`). `frames` writes nothing: its
//! `-o` must name an existing folder (a read-only one is fine) and its flags must fit the
//! format, or the fingerprints it compares could match no render. Owns no writing.

use crate::cli::{BatchArgs, FormatArg, FramesArgs, OutputArgs, RenderArgs, StitchArgs};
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
        refuse_file_flags(
            "image",
            &[
                (farm.tiles.is_some(), "--tiles"),
                (farm.region.is_some(), "--region"),
                (farm.shard.is_some(), "--shard"),
                (farm.skip_existing, "--skip-existing"),
                (farm.progress.is_some(), "--progress"),
            ],
        )?;
        let format = format_of(format);
        refuse_terminal(format)?;
        check_format_flags(format, &args.job.output_opts, given)?;
        return Ok(Target::Stdout(format));
    }
    let format = match Format::from_path(&args.output) {
        Ok(f) => f,
        Err(e) => return Err(usage(format!("error: {e}"))),
    };
    check_agrees(args.format, &args.output, format)?;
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

/// The flags of `flags` that were given.
fn flags_on<'a>(flags: &[(bool, &'a str)]) -> Vec<&'a str> {
    flags
        .iter()
        .filter_map(|&(on, flag)| on.then_some(flag))
        .collect()
}

/// `-o -` (one whole `what` to standard output) refused with any of `flags` given: they need
/// output files.
fn refuse_file_flags(what: &str, flags: &[(bool, &str)]) -> Result<(), Failure> {
    let named = flags_on(flags);
    if named.is_empty() {
        return Ok(());
    }
    Err(usage(format!(
        "error: `-o -` streams one whole {what} to standard output; {} need output files",
        named.join(", ")
    )))
}

/// `-o -` refused on a terminal: the bytes would garble it.
fn refuse_terminal(format: Format) -> Result<(), Failure> {
    if std::io::stdout().is_terminal() {
        return Err(usage(format!(
            "error: `-o -` would write {} bytes to a terminal: redirect standard output \
             (`> image.{}`) or pipe it",
            format_name(format),
            format_name(format).to_lowercase()
        )));
    }
    Ok(())
}

/// `--format` given with an output file must agree with its extension.
fn check_agrees(
    format: Option<FormatArg>,
    output: &Path,
    of_output: Format,
) -> Result<(), Failure> {
    match format {
        Some(f) if format_of(f) != of_output => Err(usage(format!(
            "error: --format {} disagrees with the output `{}`, a {} file",
            format_name(format_of(f)).to_lowercase(),
            output.display(),
            format_name(of_output)
        ))),
        _ => Ok(()),
    }
}

/// Everything `stitch` checks about its output before the scene runs: as `render` (the
/// folder, the flags against the format, `-o -` with a `--format`), and the tiles' name
/// (`--from`, required with `-o -`) in the output's format.
pub fn check_stitch(args: &StitchArgs, given: &dyn Fn(&str) -> bool) -> Result<Target, Failure> {
    let target = if args.output.as_os_str() == "-" {
        let Some(format) = args.format else {
            return Err(usage(
                "error: `-o -` writes the frame to standard output and needs its format: \
                 add --format png or --format exr",
            ));
        };
        if args.from.is_none() {
            return Err(usage(
                "error: `-o -` gives no name to find the tiles by: add --from OUT, the -o the \
                 tiles were rendered with",
            ));
        }
        if args.tiles.is_none() {
            return Err(usage(
                "error: `-o -` streams a frame assembled from tiles, and needs --tiles",
            ));
        }
        refuse_file_flags(
            "frame",
            &[
                (args.skip_existing, "--skip-existing"),
                (args.remove_tiles, "--remove-tiles"),
            ],
        )?;
        refuse_terminal(format_of(format))?;
        Target::Stdout(format_of(format))
    } else {
        let format = Format::from_path(&args.output).map_err(|e| usage(format!("error: {e}")))?;
        check_agrees(args.format, &args.output, format)?;
        // Untiled, stitch only checks the frames at -o: a --from elsewhere would be ignored.
        if let (None, Some(from)) = (args.tiles, &args.from)
            && *from != args.output
        {
            return Err(usage(format!(
                "error: --from `{}` names tiles to assemble, and without --tiles there are \
                 none: an untiled job's frames are its -o, which stitch only checks (add \
                 --tiles N, or drop --from)",
                from.display()
            )));
        }
        check_writable_dir(&soltex_image::atomic::parent_dir(&args.output), "-o")?;
        Target::Files(format)
    };
    let format = match target {
        Target::Files(f) | Target::Stdout(f) => f,
    };
    if let Some(from) = &args.from {
        let tiles = Format::from_path(from).map_err(|e| usage(format!("error: {e}")))?;
        if tiles != format {
            return Err(usage(format!(
                "error: the tiles of `{}` are {} and the output is {}: stitch writes the \
                 tiles' format",
                from.display(),
                format_name(tiles),
                format_name(format)
            )));
        }
        let dir = soltex_image::atomic::parent_dir(from);
        if !dir.is_dir() {
            return Err(usage(format!(
                "error: no tiles can be in `{}` (--from): no such folder",
                dir.display()
            )));
        }
    }
    check_format_flags(format, &args.job.output_opts, given)?;
    if let Target::Files(_) = target {
        soltex_image::check_frame_outputs(&args.output).map_err(|e| Failure {
            kind: ErrorKind::Io,
            rendered: format!("error: {e}"),
        })?;
    }
    Ok(target)
}

/// What `frames` checks about its `-o` before the scene runs (module doc).
pub fn check_frames(args: &FramesArgs, given: &dyn Fn(&str) -> bool) -> Result<(), Failure> {
    let Some(output) = &args.output else {
        return Ok(());
    };
    let format = Format::from_path(output).map_err(|e| usage(format!("error: {e}")))?;
    let dir = soltex_image::atomic::parent_dir(output);
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(usage(format!(
                "error: no frames can be in `{}` (-o): it is not a folder",
                dir.display()
            )));
        }
        Err(_) => {
            return Err(usage(format!(
                "error: no frames can be in `{}` (-o): no such folder",
                dir.display()
            )));
        }
    }
    check_format_flags(format, &args.job.output_opts, given)
}

/// What `batch` checks about its flags before any scene runs: `--aov` and `--half` are EXR's.
pub fn check_batch(args: &BatchArgs) -> Result<(), Failure> {
    if args.format == FormatArg::Png {
        let exr_only = flags_on(&[(!args.aov.is_empty(), "--aov"), (args.half, "--half")]);
        if !exr_only.is_empty() {
            return Err(usage(format!(
                "error: {} need{} EXR outputs: PNG has neither extra layers nor 16-bit floats\n  \
                 = note: add --format exr",
                exr_only.join(", "),
                if exr_only.len() == 1 { "s" } else { "" }
            )));
        }
    }
    Ok(())
}
