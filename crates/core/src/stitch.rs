//! `soltex stitch SCENE -o OUT --tiles N|CxR [--frames SPEC] [--skip-existing]
//! [--remove-tiles]`: assembles each frame's tiles (written by `render --tiles`) into the
//! frame file, with exactly the bytes `render` writes for the whole frame. Without `--tiles`
//! (a job rendered whole) it only checks that every frame is there with the job's
//! fingerprint, so a farm's stitch step can always run.
//!
//! Each frame's fingerprint is the job's (the scene's sources and the pixel flags) with the
//! models loaded before it, so the script runs once, building no scene, up to the last frame
//! asked for (all of them without `--frames`). Every frame's tiles are checked first, from their metadata alone: a missing or
//! unreadable tile, a foreign fingerprint, another frame number, disagreeing full sizes, or a
//! pixel covered zero or two times fail the whole command (exit 1) with the list of what is
//! wrong, before anything is written. Frames are then assembled row by row, PNG and EXR alike:
//! only the tiles crossing the current row are open, each holding one decoded row (PNG) or
//! one decompressed block of 16 rows (EXR). The encoded output streams into the file through
//! [`soltex_image::atomic::write_atomic_with`] (PNG: drained after every row; EXR: one batch
//! of compressed blocks at a time, the offset table written last), so neither the frame nor
//! its file is ever held whole; a failure half-way (a tile that does not decode) leaves no
//! output and no temporary, like every other write.
//!
//! `-o - --format F --from OUT` assembles the tiles of `OUT`'s one frame (or the one
//! `--frames` names) into memory and hands the encoded file back for standard output: the one
//! case where the encoded frame is held whole (EXR's offset table needs a seekable output).

use crate::cli::StitchArgs;
use crate::farm::{self, aov_layer};
use crate::preflight::Target;
use crate::work;
use soltex_image::atomic::WriteSeek;
use soltex_image::tile::{ExrRowReader, Meta, PngRowReader, PngRowWriter, Rect};
use soltex_image::{Format, PngCompression};
use soltex_raster::{Frame, Layer};
use soltex_script::{ErrorKind, Failure, Options, Program};
use std::path::PathBuf;

/// The pixels of tile `path` do not decode (a truncated or damaged file whose metadata read).
fn tile_fail(path: &std::path::Path) -> impl Fn(soltex_image::ImageError) -> Failure + '_ {
    move |e| {
        let why = match e {
            soltex_image::ImageError::BadFrame(m) => m,
            e => e.to_string(),
        };
        io(format!(
            "error: cannot read the pixels of {}: {why}",
            path.display()
        ))
    }
}

/// The output file `path` could not be written.
fn write_fail(path: &std::path::Path) -> impl Fn(std::io::Error) -> Failure + '_ {
    move |e| io(format!("error: cannot write {}: {e}", path.display()))
}

fn io(message: String) -> Failure {
    Failure {
        kind: ErrorKind::Io,
        rendered: message,
    }
}

/// One frame's tiles, checked.
struct FramePlan {
    frame: u32,
    fingerprint: String,
    out: PathBuf,
    full: (u32, u32),
    tiles: Vec<(PathBuf, Rect)>,
}

/// Stitches the frames `args` selects into `target` (checked by `preflight::check_stitch`);
/// gives the encoded frame for [`Target::Stdout`], `None` when the frames went to files.
pub fn stitch(
    args: &StitchArgs,
    target: Target,
    opts: &Options,
) -> Result<Option<Vec<u8>>, Failure> {
    // Where the tiles (or the untiled frames) are: the render's -o.
    let from = args.from.as_ref().unwrap_or(&args.output);
    let program = Program::load(&args.job.script.scene, opts)?;
    let job = farm::job_fingerprint(&program, &args.job);
    // Each frame's fingerprint (the models loaded before it): the script runs, building no
    // scene, up to the last frame asked for.
    let prints =
        farm::frame_fingerprints(&program, opts, &job, args.frames.as_ref().map(|s| s.last()))?;
    let count = prints.len() as u32;
    let frames = match &args.frames {
        Some(spec) => {
            farm::check_spec(spec, count)?;
            spec.frames(count)
        }
        None => (1..=count).collect(),
    };
    if let (Target::Stdout(_), true) = (target, frames.len() != 1) {
        return Err(crate::preflight::usage(format!(
            "error: `-o -` streams one frame and this job has {}: choose one with --frames K",
            frames.len()
        )));
    }
    let mut problems = Vec::new();
    let mut plans = Vec::new();
    for &frame in &frames {
        let fingerprint = &prints[frame as usize - 1];
        let out = work::frame_file(&args.output, frame);
        let tiled = work::frame_file(from, frame);
        let Some(grid) = args.tiles else {
            // Untiled job: the frames themselves must be there.
            if !farm::frame_is_current(&out, frame, fingerprint) {
                problems.push(format!(
                    "{}: missing, or rendered for another job",
                    out.display()
                ));
            }
            continue;
        };
        let n = grid.count();
        if args.skip_existing && farm::frame_is_current(&out, frame, fingerprint) {
            continue;
        }
        let mut tiles = Vec::new();
        let mut full: Option<(u32, u32)> = None;
        for k in 1..=n {
            let path = work::tile_file(&tiled, k, n);
            if !path.exists() {
                problems.push(format!("{}: missing", path.display()));
                continue;
            }
            let Some(meta) = soltex_image::tile::read_meta(&path) else {
                problems.push(format!(
                    "{}: not a soltex tile (no readable soltex metadata)",
                    path.display()
                ));
                continue;
            };
            if meta.fingerprint != *fingerprint {
                problems.push(format!(
                    "{}: rendered for another job (fingerprint {} instead of {}): another \
                     scene text, --set or pixel flag",
                    path.display(),
                    short(&meta.fingerprint),
                    short(fingerprint)
                ));
                continue;
            }
            if meta.frame != frame {
                problems.push(format!(
                    "{}: holds frame {} instead of {frame}",
                    path.display(),
                    meta.frame
                ));
                continue;
            }
            match full {
                None => full = Some(meta.full),
                Some(f) if f != meta.full => {
                    problems.push(format!(
                        "{}: full size {}x{} disagrees with {}x{} of the other tiles",
                        path.display(),
                        meta.full.0,
                        meta.full.1,
                        f.0,
                        f.1
                    ));
                    continue;
                }
                Some(_) => {}
            }
            tiles.push((path, meta));
        }
        let Some(full) = full else { continue };
        problems.extend(coverage_problems(frame, full, &tiles));
        plans.push(FramePlan {
            frame,
            fingerprint: fingerprint.clone(),
            out,
            full,
            tiles: tiles.into_iter().map(|(p, m)| (p, m.region)).collect(),
        });
    }
    if !problems.is_empty() {
        let mut text = format!(
            "error: cannot stitch {}: {} problem{} (nothing was written)\n",
            from.display(),
            problems.len(),
            if problems.len() == 1 { "" } else { "s" }
        );
        for p in &problems {
            text.push_str(&format!("  {p}\n"));
        }
        return Err(io(text));
    }
    let format = match target {
        Target::Files(f) | Target::Stdout(f) => f,
    };
    for plan in &plans {
        let meta = Meta {
            full: plan.full,
            region: Rect::full(plan.full.0, plan.full.1),
            frame: plan.frame,
            fingerprint: plan.fingerprint.clone(),
        };
        if let Target::Stdout(_) = target {
            let mut file = std::io::Cursor::new(Vec::new());
            match format {
                Format::Png => stitch_png(plan, &meta, args, &mut file)?,
                Format::Exr => stitch_exr(plan, &meta, args, &mut file)?,
            }
            return Ok(Some(file.into_inner()));
        }
        // A failure of the assembly itself (not of the writer) is kept as it is.
        let mut failure: Option<Failure> = None;
        let written = soltex_image::atomic::write_atomic_with(&plan.out, |w| {
            let done = match format {
                Format::Png => stitch_png(plan, &meta, args, w),
                Format::Exr => stitch_exr(plan, &meta, args, w),
            };
            done.map_err(|f| {
                let message = f.rendered.clone();
                failure = Some(f);
                soltex_image::ImageError::BadFrame(message)
            })
        });
        if let Some(f) = failure {
            return Err(f);
        }
        written.map_err(|e| io(format!("error: {e}")))?;
        if args.remove_tiles {
            for (path, _) in &plan.tiles {
                std::fs::remove_file(path)
                    .map_err(|e| io(format!("error: cannot remove {}: {e}", path.display())))?;
            }
        }
        eprintln!("{}", plan.out.display());
    }
    Ok(None)
}

fn short(fp: &str) -> &str {
    &fp[..fp.len().min(12)]
}

/// Pixels of `full` covered zero or two times by the tiles' regions (and regions outside it).
fn coverage_problems(frame: u32, full: (u32, u32), tiles: &[(PathBuf, Meta)]) -> Vec<String> {
    let mut out = Vec::new();
    let inside: Vec<&(PathBuf, Meta)> = tiles
        .iter()
        .filter(|(p, m)| {
            let r = m.region;
            let ok = r.x0 < r.x1 && r.y0 < r.y1 && r.x1 <= full.0 && r.y1 <= full.1;
            if !ok {
                out.push(format!(
                    "{}: region {r} is not inside the {}x{} frame",
                    p.display(),
                    full.0,
                    full.1
                ));
            }
            ok
        })
        .collect();
    let mut area: u64 = 0;
    let mut overlap = false;
    for (i, (pa, a)) in inside.iter().enumerate() {
        let ra = a.region;
        area += u64::from(ra.width()) * u64::from(ra.height());
        for (pb, b) in &inside[i + 1..] {
            let rb = b.region;
            if ra.x0 < rb.x1 && rb.x0 < ra.x1 && ra.y0 < rb.y1 && rb.y0 < ra.y1 {
                overlap = true;
                out.push(format!(
                    "{} (region {ra}) and {} (region {rb}) overlap: their common pixels are \
                     covered twice",
                    pa.display(),
                    pb.display()
                ));
            }
        }
    }
    let want = u64::from(full.0) * u64::from(full.1);
    if !overlap && out.is_empty() && area != want {
        out.push(format!(
            "frame {frame}: {} of its {want} pixels are covered by no tile",
            want.saturating_sub(area)
        ));
    }
    out
}

fn compression(args: &StitchArgs) -> PngCompression {
    match args.job.output_opts.png_compression {
        crate::cli::Compression::Fast => PngCompression::Fast,
        crate::cli::Compression::Best => PngCompression::Best,
    }
}

/// Row-streamed PNG assembly into `out`: at each row only the tiles crossing it are open, and
/// the bytes encoded so far are drained into `out`.
fn stitch_png(
    plan: &FramePlan,
    meta: &Meta,
    args: &StitchArgs,
    out: &mut dyn WriteSeek,
) -> Result<(), Failure> {
    let (w, h) = plan.full;
    let depth = args.job.output_opts.depth;
    let fail = |e: soltex_image::ImageError| io(format!("error: {e}"));
    let opts = soltex_image::OutputOptions {
        display: match args.job.output_opts.display {
            crate::cli::Display::Srgb => soltex_image::DisplayMode::Srgb,
            crate::cli::Display::Raw => soltex_image::DisplayMode::Raw,
        },
        depth,
        compression: compression(args),
        ..soltex_image::OutputOptions::default()
    };
    let mut writer = PngRowWriter::new(w, h, &opts, Some(meta)).map_err(fail)?;
    let bpp = writer.pixel_bytes();
    let mut tiles: Vec<&(PathBuf, Rect)> = plan.tiles.iter().collect();
    tiles.sort_by_key(|(_, r)| (r.y0, r.x0));
    let mut open: Vec<(
        Rect,
        PngRowReader<std::io::BufReader<std::fs::File>>,
        PathBuf,
    )> = Vec::new();
    let mut next = 0;
    let mut row = vec![0u8; w as usize * bpp];
    for y in 0..h {
        open.retain(|(r, _, _)| r.y1 > y);
        while next < tiles.len() && tiles[next].1.y0 == y {
            let (path, r) = tiles[next];
            let file = soltex_image::tile::open_regular(path)
                .map_err(|e| io(format!("error: cannot read {}: {e}", path.display())))?;
            let reader = PngRowReader::new(std::io::BufReader::new(file), path).map_err(fail)?;
            if reader.depth != depth
                || reader.pixel_bytes != bpp
                || reader.width != r.width()
                || reader.height != r.height()
            {
                let kind = |bytes: usize, d: u8| {
                    if bytes * 8 == 3 * usize::from(d) {
                        "RGB"
                    } else {
                        "RGBA"
                    }
                };
                return Err(io(format!(
                    "error: {} is {}x{} {} at {} bits, but its region {r} at --depth {depth} \
                     needs {}x{} {}",
                    path.display(),
                    reader.width,
                    reader.height,
                    kind(reader.pixel_bytes, reader.depth),
                    reader.depth,
                    r.width(),
                    r.height(),
                    kind(bpp, depth)
                )));
            }
            open.push((*r, reader, path.clone()));
            next += 1;
        }
        for (r, reader, path) in &mut open {
            let data = reader
                .next_row()
                .map_err(tile_fail(path))?
                .ok_or_else(|| io(format!("error: {} ends early", path.display())))?;
            row[r.x0 as usize * bpp..r.x1 as usize * bpp].copy_from_slice(data);
        }
        writer.write_row_bytes(&row).map_err(fail)?;
        writer.drain_into(out).map_err(write_fail(&plan.out))?;
    }
    let tail = writer.finish().map_err(fail)?;
    out.write_all(&tail).map_err(write_fail(&plan.out))
}

/// Row-streamed EXR assembly into `out`: at each row only the tiles crossing it are open, each
/// holding one decompressed block.
fn stitch_exr(
    plan: &FramePlan,
    meta: &Meta,
    args: &StitchArgs,
    out: &mut dyn WriteSeek,
) -> Result<(), Failure> {
    let fail = |e: soltex_image::ImageError| io(format!("error: {e}"));
    // The channels the render wrote: colour and the --aov layers, in EXR (sorted) order.
    let mut probe = Frame::filled(1, 1, glam::Vec3::ZERO);
    for &a in &args.job.output_opts.aov {
        let (name, channels) = aov_layer(a);
        probe.layers.push(Layer {
            name,
            channels,
            data: vec![0.0; channels.len()],
        });
    }
    let names = soltex_image::tile::exr_channel_names(&probe);
    let opts = soltex_image::OutputOptions {
        half: args.job.output_opts.half,
        exr_compression: args.job.output_opts.exr_compression.into(),
        ..soltex_image::OutputOptions::default()
    };
    let half: Vec<bool> = names
        .iter()
        .map(|n| soltex_image::tile::exr_channel_half(n, &opts))
        .collect();
    let mut tiles: Vec<&(PathBuf, Rect)> = plan.tiles.iter().collect();
    tiles.sort_by_key(|(_, r)| (r.y0, r.x0));
    let mut open: Vec<(Rect, ExrRowReader, Vec<Vec<f32>>, &PathBuf)> = Vec::new();
    let mut next = 0;
    let mut failure: Option<Failure> = None;
    let written = soltex_image::tile::encode_exr_rows_to(out, meta, &names, &opts, |y, rows| {
        let mut step = || -> Result<(), Failure> {
            open.retain(|(r, _, _, _)| r.y1 > y);
            while next < tiles.len() && tiles[next].1.y0 == y {
                let (path, r) = tiles[next];
                let reader = ExrRowReader::open(path).map_err(fail)?;
                if reader.names != names
                    || reader.half != half
                    || reader.width != r.width()
                    || reader.height != r.height()
                {
                    return Err(io(format!(
                        "error: {} is {}x{} with channels {}, but its region {r} with these \
                         --aov flags needs {}x{} with {}",
                        path.display(),
                        reader.width,
                        reader.height,
                        reader.names.join(","),
                        r.width(),
                        r.height(),
                        names.join(",")
                    )));
                }
                let bufs = vec![Vec::new(); names.len()];
                open.push((*r, reader, bufs, path));
                next += 1;
            }
            for (r, reader, bufs, path) in &mut open {
                reader.next_row(bufs).map_err(tile_fail(path))?;
                for (out, src) in rows.iter_mut().zip(bufs.iter()) {
                    out[r.x0 as usize..r.x1 as usize].copy_from_slice(src);
                }
            }
            Ok(())
        };
        step().map_err(|f| {
            let message = f.rendered.clone();
            failure = Some(f);
            soltex_image::ImageError::BadFrame(message)
        })
    });
    if let Some(f) = failure {
        return Err(f);
    }
    written.map_err(fail)
}
