//! The command-line surface: clap definitions of every subcommand and flag (SPEC §8). Knows
//! nothing about what the commands do.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "soltex",
    version,
    about = "Solid-texturing scanline renderer (Brossard, Camarero & Thalmann, 1985)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scene and render each `image` to a PNG or OpenEXR file.
    Render(RenderArgs),
    /// Parse, type-check and run the scene script without rendering.
    Check(ScriptArgs),
    /// List the scene's params with their types, defaults and prompts.
    Params(ScriptArgs),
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
    },
    /// Render every scene of a folder and a labelled contact sheet.
    Batch(BatchArgs),
}

/// What every command that runs a scene takes.
#[derive(Args, Debug, Clone)]
pub struct ScriptArgs {
    /// The scene file (.stx).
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

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    #[command(flatten)]
    pub script: ScriptArgs,
    /// Output file: .png or .exr. Later frames are numbered OUT-0002.png, …
    #[arg(short, long, value_name = "OUT", value_parser = parse_output)]
    pub output: PathBuf,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub output_opts: OutputArgs,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Suppress the progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print the time of each stage.
    #[arg(short, long)]
    pub verbose: bool,
    /// Run texture functions in the reference interpreter instead of compiled batched code.
    #[arg(long)]
    pub interpret: bool,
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
    /// Extra EXR layers, comma separated: depth,normal,position,texcoord.
    #[arg(long, value_delimiter = ',', value_enum)]
    pub aov: Vec<AovArg>,
    /// Refuse renders estimated to need more than this many MiB.
    #[arg(long, value_name = "MIB", default_value_t = 8192)]
    pub max_memory: u64,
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
    /// Scenes rendered at once.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Another folder in which `uses` looks for modules (repeatable).
    #[arg(long = "lib", value_name = "DIR")]
    pub libs: Vec<PathBuf>,
    /// Let the scenes read files below DIR too (repeatable); see `render --help`.
    #[arg(long = "allow-read", value_name = "DIR", value_parser = parse_dir)]
    pub allow_read: Vec<PathBuf>,
    /// Suppress the progress bar.
    #[arg(short, long)]
    pub quiet: bool,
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

/// The output's format comes from its extension: refused before the scene runs.
fn parse_output(s: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    match soltex_image::Format::from_path(&p) {
        Ok(_) => Ok(p),
        Err(_) => Err(format!("`{s}` must end in .png or .exr")),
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
