//! The command-line surface: clap definitions of every subcommand and flag (README, "Usage";
//! `soltex man` and `soltex completions` are generated from them). Knows nothing about what
//! the commands do.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "soltex",
    version,
    about = "Solid-texturing scanline renderer (Brossard, Camarero & Thalmann, 1985)"
)]
pub struct Cli {
    /// Colour in messages: auto (on a terminal, unless NO_COLOR is set), always or never.
    #[arg(long, global = true, value_enum, value_name = "WHEN", default_value_t = ColorWhen::Auto)]
    pub color: ColorWhen,
    #[command(subcommand)]
    pub command: Command,
}

/// `--color WHEN`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorWhen {
    Auto,
    Always,
    Never,
}

/// `--format` of an output: what `-o -` streams, and what `batch` writes.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatArg {
    Png,
    Exr,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scene and render each `image` to a PNG or OpenEXR file.
    Render(RenderArgs),
    /// Parse, type-check and run the scene script without rendering.
    Check(ScriptArgs),
    /// List the scene's params with their types, values (after --set) and prompts.
    Params {
        #[command(flatten)]
        script: ScriptArgs,
        /// Print a JSON array of {name, type, default, value, prompt} instead.
        #[arg(long)]
        json: bool,
    },
    /// Print the value of an expression over the built-ins, e.g. 'hasard(0.1, 0.2, 0.3)'.
    Eval {
        /// The expression.
        expr: String,
    },
    /// Name the figure, face and world point under pixel (X, Y) of the scene's first image.
    Pick {
        #[command(flatten)]
        script: ScriptArgs,
        /// Pixel column, 0 at the left.
        x: u32,
        /// Pixel row, 0 at the top.
        y: u32,
        #[command(flatten)]
        view: ViewArgs,
        /// Print a JSON object {x, y, hit} (hit: null, or {figure, name, face, point}).
        #[arg(long)]
        json: bool,
    },
    /// Render every scene of a folder and a labelled contact sheet.
    Batch(BatchArgs),
    /// Assemble the tiles written by `render --tiles` into whole frames.
    Stitch(StitchArgs),
    /// Print the scene's frames: the range, the count, chunks, or those missing on disk.
    Frames(FramesArgs),
    /// Print a completion script for SHELL (e.g. `soltex completions bash > ~/.local/share/bash-completion/completions/soltex`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the manual page (roff), e.g. `soltex man | man -l -`; `soltex man render` for a
    /// command's own page.
    Man {
        /// A command whose page to print instead.
        command: Option<String>,
    },
    /// Serve a live page: the frame, a control per param, re-rendered on every change and save.
    Serve(ServeArgs),
}

/// `soltex serve` (see `serve/mod.rs`).
#[derive(Args, Debug, Clone)]
pub struct ServeArgs {
    #[command(flatten)]
    pub script: ScriptArgs,
    /// Port to listen on (0: any free port; the URL printed says which).
    #[arg(long, default_value_t = 8767)]
    pub port: u16,
    /// Address to listen on. Anything but a loopback address lets other machines in (a
    /// warning says so); the token in the URL is still required.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Open the page in the desktop's browser (xdg-open).
    #[arg(long)]
    pub open: bool,
}

/// What every command that runs a scene takes.
#[derive(Args, Debug, Clone)]
pub struct ScriptArgs {
    /// The scene file (.stx), or `-` to read it from standard input (its `uses` and `load`
    /// then look in the current folder).
    pub scene: PathBuf,
    /// Override a param: NAME=VALUE (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Another folder in which `uses` looks for modules (repeatable).
    #[arg(long = "lib", value_name = "DIR")]
    pub libs: Vec<PathBuf>,
    /// Let the scene read files below DIR too (repeatable). By default it may read only
    /// regular files below its own folder, the --lib folders and the built-in modules.
    #[arg(long = "allow-read", value_name = "DIR", value_parser = parse_dir)]
    pub allow_read: Vec<PathBuf>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

/// The run's resource limits (SECURITY.md, "Limits").
#[derive(Args, Debug, Clone)]
pub struct LimitArgs {
    /// Memory the run may hold at once, in MiB: the script's variables, figures and images
    /// and the renderer's buffers. Default: half the physical memory, and at most half the
    /// address-space limit (ulimit -v) when one is set.
    #[arg(long, value_name = "MIB", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_memory: Option<u64>,
    /// Seconds the run may take (script and renders); passing it is a render error (exit 3).
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    pub timeout: Option<f64>,
    /// Images the scene may make.
    #[arg(long, value_name = "N", default_value_t = soltex_script::DEFAULT_MAX_FRAMES)]
    pub max_frames: u32,
}

impl Default for LimitArgs {
    fn default() -> LimitArgs {
        LimitArgs {
            max_memory: None,
            timeout: None,
            max_frames: soltex_script::DEFAULT_MAX_FRAMES,
        }
    }
}

/// Overrides of the scene's own image settings.
#[derive(Args, Debug, Clone, Default)]
pub struct ViewArgs {
    /// Image size, overriding the scene's `resolution`.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Antialiasing (N×N samples per pixel, 1..=8), overriding the scene's `antialias`.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=8))]
    pub aa: Option<u32>,
}

/// What makes a job's pixels, shared by `render`, `stitch` and `frames` (whose fingerprints
/// must agree): the scene with its params, the view and output flags, `--interpret`.
#[derive(Args, Debug, Clone)]
pub struct JobArgs {
    #[command(flatten)]
    pub script: ScriptArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub output_opts: OutputArgs,
    /// Run texture functions in the reference interpreter instead of compiled batched code
    /// (part of the fingerprint: give stitch and frames the render's).
    #[arg(long)]
    pub interpret: bool,
}

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// Output file: .png or .exr. Later frames are numbered OUT-0002.png, …; a run of `#` in
    /// the file name becomes the zero-padded frame number instead (frame-####.png). `-`
    /// writes the one image to standard output, in the --format given.
    #[arg(short, long, value_name = "OUT", value_parser = parse_output_or_stdout)]
    pub output: PathBuf,
    /// The output's format: required with `-o -`; otherwise it must agree with the extension.
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Suppress the progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print the time of each stage.
    #[arg(short, long)]
    pub verbose: bool,
    #[command(flatten)]
    pub farm: FarmArgs,
}

/// Render-farm work selection (issue #13; see `work.rs`).
#[derive(Args, Debug, Clone, Default)]
pub struct FarmArgs {
    /// Frames to rasterise, by index of the `image;` executed: 7, 1-100, 1-100:5, 1,5,10-20.
    /// The script still runs through the frames it skips.
    #[arg(long, value_name = "SPEC", value_parser = crate::work::FrameSpec::parse)]
    pub frames: Option<crate::work::FrameSpec>,
    /// Split each frame into N horizontal bands or a CxR grid of tiles, each its own file
    /// STEM.tile-K-of-N.EXT (all tiles, or only --tile K).
    #[arg(long, value_name = "N|CxR", value_parser = crate::work::Tiles::parse)]
    pub tiles: Option<crate::work::Tiles>,
    /// Render only tile K (1-based, row-major) of --tiles.
    #[arg(long, value_name = "K", requires = "tiles", value_parser = clap::value_parser!(u32).range(1..))]
    pub tile: Option<u32>,
    /// Render only this half-open pixel rectangle of the full frame, to STEM.region-X0-Y0-X1-Y1.EXT.
    #[arg(long, value_name = "X0,Y0,X1,Y1", conflicts_with = "tiles", value_parser = crate::work::parse_region)]
    pub region: Option<soltex_image::tile::Rect>,
    /// Do part K of N of the selected work units (frames × tiles, frame-major).
    #[arg(long, value_name = "K/N", value_parser = crate::work::Shard::parse)]
    pub shard: Option<crate::work::Shard>,
    /// Skip a unit whose file exists and carries this job's fingerprint.
    #[arg(long)]
    pub skip_existing: bool,
    /// Machine-readable progress on stdout: `openjd` prints openjd_progress/openjd_status lines.
    #[arg(long, value_enum, value_name = "FORMAT")]
    pub progress: Option<ProgressFormat>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgressFormat {
    Openjd,
}

/// `soltex stitch`.
#[derive(Args, Debug, Clone)]
pub struct StitchArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// The frames' output name, as given to `render -o` (the tiles lie beside it). `-`
    /// writes the one frame to standard output, in the --format given (tiles named by --from).
    #[arg(short, long, value_name = "OUT", value_parser = parse_output_or_stdout)]
    pub output: PathBuf,
    /// The output's format: required with `-o -`; otherwise it must agree with the extension.
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// The name the tiles were rendered with (`render -o`), when it is not -o's: required
    /// with `-o -`. The tiles and the output have one format.
    #[arg(long, value_name = "OUT", value_parser = parse_output)]
    pub from: Option<PathBuf>,
    /// Frames to stitch (default: every frame of the scene).
    #[arg(long, value_name = "SPEC", value_parser = crate::work::FrameSpec::parse)]
    pub frames: Option<crate::work::FrameSpec>,
    /// The tile grid the tiles were rendered with. Without it there is nothing to assemble:
    /// stitch only checks that every frame is on disk with this job's fingerprint.
    #[arg(long, value_name = "N|CxR", value_parser = crate::work::Tiles::parse)]
    pub tiles: Option<crate::work::Tiles>,
    /// Leave a frame alone whose file exists with this job's fingerprint.
    #[arg(long)]
    pub skip_existing: bool,
    /// Delete each frame's tiles once the frame is written.
    #[arg(long)]
    pub remove_tiles: bool,
}

/// `soltex frames`.
#[derive(Args, Debug, Clone)]
#[command(group = clap::ArgGroup::new("what").args(["count", "chunk", "missing"]))]
pub struct FramesArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// Print the number of frames.
    #[arg(long)]
    pub count: bool,
    /// Print the frames in chunks of C, one range per line.
    #[arg(long, value_name = "C", value_parser = clap::value_parser!(u32).range(1..))]
    pub chunk: Option<u32>,
    /// Print the frames whose file (named by -o) is missing or has another fingerprint.
    #[arg(long, requires = "output")]
    pub missing: bool,
    /// The frames' output name, as given to `render -o`.
    #[arg(short, long, value_name = "OUT", value_parser = parse_output)]
    pub output: Option<PathBuf>,
    /// Only these frames.
    #[arg(long, value_name = "SPEC", value_parser = crate::work::FrameSpec::parse)]
    pub frames: Option<crate::work::FrameSpec>,
}

#[derive(Args, Debug, Clone)]
pub struct OutputArgs {
    /// PNG transfer: sRGB (default) or the raw linear values, as the report's display showed them.
    #[arg(long, value_enum, default_value_t = Display::Srgb)]
    pub display: Display,
    /// PNG bit depth.
    #[arg(long, default_value_t = 8, value_parser = parse_depth)]
    pub depth: u8,
    /// PNG deflate effort: fast (default; files about 30 % larger) or best (smallest files,
    /// slower to write). The pixels are the same.
    #[arg(long, value_enum, default_value_t = Compression::Fast)]
    pub png_compression: Compression,
    /// EXR colour and alpha as 16-bit floats (half the size; AOV layers stay 32-bit).
    #[arg(long)]
    pub half: bool,
    /// EXR compression, lossless in every choice: zip (default), piz, rle or none.
    #[arg(long, value_enum, default_value_t = ExrCompressionArg::Zip)]
    pub exr_compression: ExrCompressionArg,
    /// Extra EXR layers, comma separated: depth,normal,position,texcoord.
    #[arg(long, value_delimiter = ',', value_enum)]
    pub aov: Vec<AovArg>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExrCompressionArg {
    Zip,
    Piz,
    Rle,
    None,
}

impl From<ExrCompressionArg> for soltex_image::ExrCompression {
    fn from(c: ExrCompressionArg) -> Self {
        match c {
            ExrCompressionArg::Zip => soltex_image::ExrCompression::Zip,
            ExrCompressionArg::Piz => soltex_image::ExrCompression::Piz,
            ExrCompressionArg::Rle => soltex_image::ExrCompression::Rle,
            ExrCompressionArg::None => soltex_image::ExrCompression::None,
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct BatchArgs {
    /// Folder of scenes (*.stx, not recursive).
    pub dir: PathBuf,
    /// Output folder (created if missing).
    #[arg(short, long, value_name = "OUTDIR")]
    pub output: PathBuf,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Override a param: NAME=VALUE (repeatable), in each scene that declares it. A name no
    /// scene declares is an error.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Worker threads per scene (0 = one per core; default: 1 when scenes render at once,
    /// else 0).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the time of each stage of each scene.
    #[arg(short, long)]
    pub verbose: bool,
    /// The scenes' output format: png (default) or exr (which can carry --aov layers).
    #[arg(long, value_enum, default_value_t = FormatArg::Png)]
    pub format: FormatArg,
    /// Extra EXR layers, comma separated: depth,normal,position,texcoord (needs --format exr).
    #[arg(long, value_delimiter = ',', value_enum)]
    pub aov: Vec<AovArg>,
    /// EXR colour and alpha as 16-bit floats (needs --format exr; AOV layers stay 32-bit).
    #[arg(long)]
    pub half: bool,
    /// Scenes rendered at once (default: one per core, each on one thread; 1 when --threads
    /// is given). Each scene has its own --max-memory (without it, its share of the default).
    /// The outputs are the same whatever the count, and the messages come in scene order.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Another folder in which `uses` looks for modules (repeatable).
    #[arg(long = "lib", value_name = "DIR")]
    pub libs: Vec<PathBuf>,
    /// Let the scenes read files below DIR too (repeatable); see `render --help`.
    #[arg(long = "allow-read", value_name = "DIR", value_parser = parse_dir)]
    pub allow_read: Vec<PathBuf>,
    /// Suppress the progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Memory each scene may hold at once, in MiB (default as for `render`).
    #[arg(long, value_name = "MIB", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_memory: Option<u64>,
    /// Seconds each scene may take; a scene that passes it is reported and the batch goes on.
    #[arg(long, value_name = "SECONDS", default_value_t = 600.0, value_parser = parse_seconds)]
    pub timeout: f64,
    /// Render only part K of N of the scenes (sorted by name).
    #[arg(long, value_name = "K/N", value_parser = crate::work::Shard::parse)]
    pub shard: Option<crate::work::Shard>,
    /// Skip a scene whose first output exists with this job's fingerprint.
    #[arg(long)]
    pub skip_existing: bool,
    /// Do not write the contact sheet.
    #[arg(long, conflicts_with = "contact_sheet_only")]
    pub no_contact_sheet: bool,
    /// Render nothing: make the contact sheet from the outputs already in OUTDIR.
    #[arg(long)]
    pub contact_sheet_only: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Display {
    Srgb,
    Raw,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    Fast,
    Best,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum AovArg {
    Depth,
    Normal,
    Position,
    Texcoord,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, e.g. 767x575, got `{s}`"))?;
    let parse = |v: &str| -> Result<u32, String> {
        let v = v.trim();
        let n: u32 = match v.parse() {
            Ok(n) => n,
            // All digits, just too many of them.
            Err(_) if !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()) => u32::MAX,
            Err(_) => return Err(format!("`{v}` is not a whole number of pixels")),
        };
        if (1..=16384).contains(&n) {
            Ok(n)
        } else {
            Err(format!("{v} is out of range 1..=16384"))
        }
    };
    Ok((parse(w)?, parse(h)?))
}

/// [`parse_output`], or `-` (standard output).
fn parse_output_or_stdout(s: &str) -> Result<PathBuf, String> {
    if s == "-" {
        Ok(PathBuf::from(s))
    } else {
        parse_output(s)
    }
}

/// The output's format comes from its extension: refused before the scene runs.
fn parse_output(s: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    match soltex_image::Format::from_path(&p) {
        Ok(_) => Ok(p),
        Err(_) => Err(format!("`{s}` must end in .png or .exr")),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(t) if t > 0.0 && t <= 1e9 => Ok(t),
        _ => Err(format!(
            "expected a number of seconds above 0 (at most 1e9), got `{s}`"
        )),
    }
}

/// `--allow-read DIR`: an existing folder (refused before the scene runs otherwise).
fn parse_dir(s: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    match std::fs::metadata(&p) {
        Ok(m) if m.is_dir() => Ok(p),
        Ok(_) => Err(format!("`{s}` is not a folder")),
        Err(e) => Err(format!("`{s}`: {e}")),
    }
}

fn parse_depth(s: &str) -> Result<u8, String> {
    match s {
        "8" => Ok(8),
        "16" => Ok(16),
        _ => Err(format!("PNG depth must be 8 or 16, got `{s}`")),
    }
}
