//! Render-farm work units (issue #13): the frame-spec grammar of `--frames`, tile grids
//! (`--tiles`, `--tile`, `--region`), shards (`--shard K/N`), output naming (`#` runs, tile
//! names) and the job fingerprint that `--skip-existing` and `stitch` compare. Pure
//! arithmetic and text; the hosts in `host.rs` and `stitch.rs` use it.
//!
//! - **Frames** are numbered 1, 2, … by the `image;` statements a run executes.
//!   `--frames` takes OpenJD's range grammar: `7`, `1-100`, `1-100:5` (also `1-100x5`),
//!   `1,5,10-20`; the frames are kept sorted and unique.
//! - **Tiles.** `--tiles N` is N horizontal bands, `--tiles CxR` a grid of C columns and R
//!   rows. Tile k of n (1-based, row-major) covers rows `[⌊(r)H/R⌋, ⌊(r+1)H/R⌋)` and columns
//!   `[⌊(c)W/C⌋, ⌊(c+1)W/C⌋)` with `r = (k−1) div C`, `c = (k−1) mod C`.
//! - **Shards.** The selected units (frames × tiles, frame-major) split into N contiguous
//!   parts: part k holds units `[⌊(k−1)T/N⌋, ⌊kT/N⌋)`.
//! - **Names.** In `-o`, the last run of `#` in the file name is replaced by the frame number,
//!   zero-padded to the run's length (Blender's rule); without `#`,
//!   [`soltex_image::frame_path`] numbers frames as before. A tile of frame file `STEM.EXT` is
//!   `STEM.tile-K-of-N.EXT`; a `--region` render is `STEM.region-X0-Y0-X1-Y1.EXT`.
//! - **Fingerprint.** SHA-256 over the binary version, the text of every source file the
//!   scene loaded (in load order, not their paths, so a job can move between machines), the
//!   `--set` values and every flag that changes pixels (size, aa, display, depth, aov,
//!   interpret). Compression, threads and memory limits do not change pixels and are left out.
//!   A **frame's** fingerprint adds the SHA-256 of every file the script's `load` read before
//!   that frame's `image` (models and glTF buffers, in order); a frame before any `load` has
//!   the job's. Those files are only known by running the script, so `stitch` and
//!   `frames --missing` run it (without building any scene) to learn each frame's.

use soltex_image::tile::Rect;
use std::fmt;
use std::path::{Path, PathBuf};

/// A parsed `--frames` list: sorted, non-empty, unique frame numbers ≥ 1, kept as ranges.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameSpec {
    /// `(start, end, step)`, inclusive, as written.
    items: Vec<(u32, u32, u32)>,
}

impl FrameSpec {
    /// Parses OpenJD's range-list grammar (`7`, `1-100`, `1-100:5`, `1-100x5`, `1,5,10-20`).
    pub fn parse(s: &str) -> Result<FrameSpec, String> {
        let s = s.trim();
        if s.is_empty() {
            return Err("the frame list is empty; write e.g. `1-48`, `7` or `1,5,10-20`".into());
        }
        let mut items = Vec::new();
        for part in s.split(',') {
            let part = part.trim();
            if part.is_empty() {
                return Err(format!("`{s}` has an empty item between commas"));
            }
            let (range, step) = match part.split_once([':', 'x']) {
                Some((r, st)) => (r, Some(st)),
                None => (part, None),
            };
            let num = |t: &str| -> Result<u32, String> {
                let t = t.trim();
                match t.parse::<u32>() {
                    Ok(0) => Err(format!("frame numbers start at 1, got `{part}`")),
                    Ok(n) => Ok(n),
                    Err(_) => Err(format!(
                        "`{part}` is not a frame range: expected N, A-B, A-B:STEP or A-BxSTEP \
                         with whole numbers ≥ 1"
                    )),
                }
            };
            let (a, b) = match range.split_once('-') {
                Some((a, b)) => (num(a)?, num(b)?),
                None => {
                    let n = num(range)?;
                    (n, n)
                }
            };
            if a > b {
                return Err(format!(
                    "`{part}` runs backwards: the first frame must not exceed the last"
                ));
            }
            let step = match step {
                None => 1,
                Some(st) => {
                    if !range.contains('-') {
                        return Err(format!("`{part}` has a step but no range (write A-B:STEP)"));
                    }
                    if st.trim() == "0" {
                        return Err(format!("`{part}` has a step of 0; the step must be ≥ 1"));
                    }
                    num(st)?
                }
            };
            items.push((a, b, step));
        }
        Ok(FrameSpec { items })
    }

    /// Whether frame `f` is selected.
    pub fn contains(&self, f: u32) -> bool {
        self.items
            .iter()
            .any(|&(a, b, st)| f >= a && f <= b && (f - a).is_multiple_of(st))
    }

    /// The largest selected frame.
    pub fn last(&self) -> u32 {
        self.items
            .iter()
            .map(|&(a, b, st)| a + (b - a) / st * st)
            .max()
            .unwrap_or(0)
    }

    /// The selected frames among `1..=count`, ascending.
    pub fn frames(&self, count: u32) -> Vec<u32> {
        (1..=count).filter(|&f| self.contains(f)).collect()
    }
}

/// Formats ascending frame numbers as a compact range list (`1-48`, `1,3,5-9`).
pub fn format_ranges(frames: &[u32]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let mut j = i;
        while j + 1 < frames.len() && frames[j + 1] == frames[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            frames[i].to_string()
        } else {
            format!("{}-{}", frames[i], frames[j])
        });
        i = j + 1;
    }
    out.join(",")
}

/// A tile grid: `cols` × `rows` tiles (`--tiles N` is 1 × N).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tiles {
    pub cols: u32,
    pub rows: u32,
}

impl Tiles {
    /// Parses `N` (N horizontal bands) or `CxR`.
    pub fn parse(s: &str) -> Result<Tiles, String> {
        let n = |t: &str| -> Result<u32, String> {
            match t.trim().parse::<u32>() {
                Ok(n) if (1..=4096).contains(&n) => Ok(n),
                _ => Err(format!(
                    "`{s}` is not a tile count: expected N or CxR with whole numbers in 1..=4096"
                )),
            }
        };
        match s.split_once(['x', 'X']) {
            Some((c, r)) => Ok(Tiles {
                cols: n(c)?,
                rows: n(r)?,
            }),
            None => Ok(Tiles {
                cols: 1,
                rows: n(s)?,
            }),
        }
    }

    pub fn count(&self) -> u32 {
        self.cols * self.rows
    }

    /// The pixels of tile `k` (1-based, row-major) of a `width`×`height` frame.
    pub fn region(&self, width: u32, height: u32, k: u32) -> Rect {
        let (c, r) = ((k - 1) % self.cols, (k - 1) / self.cols);
        let cut =
            |i: u32, size: u32, n: u32| (u64::from(i) * u64::from(size) / u64::from(n)) as u32;
        Rect {
            x0: cut(c, width, self.cols),
            x1: cut(c + 1, width, self.cols),
            y0: cut(r, height, self.rows),
            y1: cut(r + 1, height, self.rows),
        }
    }

    /// Refuses a grid with more columns or rows than the frame has pixels (an empty tile).
    pub fn check_fits(&self, width: u32, height: u32) -> Result<(), String> {
        if self.cols > width || self.rows > height {
            return Err(format!(
                "error: --tiles {}x{} does not fit a {width}×{height} frame: a tile would be \
                 empty",
                self.cols, self.rows
            ));
        }
        Ok(())
    }
}

impl fmt::Display for Tiles {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.cols == 1 {
            write!(f, "{}", self.rows)
        } else {
            write!(f, "{}x{}", self.cols, self.rows)
        }
    }
}

/// Parses `--region X0,Y0,X1,Y1` (half-open; checked against the frame later).
pub fn parse_region(s: &str) -> Result<Rect, String> {
    let v: Vec<&str> = s.split(',').collect();
    let bad = || format!("`{s}` is not a region: expected X0,Y0,X1,Y1 (pixels, X1 > X0, Y1 > Y0)");
    if v.len() != 4 {
        return Err(bad());
    }
    let mut n = [0u32; 4];
    for (slot, t) in n.iter_mut().zip(&v) {
        *slot = t.trim().parse().map_err(|_| bad())?;
    }
    let r = Rect {
        x0: n[0],
        y0: n[1],
        x1: n[2],
        y1: n[3],
    };
    if r.x1 <= r.x0 || r.y1 <= r.y0 {
        return Err(bad());
    }
    Ok(r)
}

/// `--shard K/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || format!("`{s}` is not a shard: expected K/N with 1 ≤ K ≤ N");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }

    /// The indices of this shard's units among `total`, contiguous and balanced.
    pub fn range(&self, total: usize) -> std::ops::Range<usize> {
        let cut = |i: usize| (i as u128 * total as u128 / self.n as u128) as usize;
        cut(self.k - 1)..cut(self.k)
    }
}

/// The file of frame `frame` for `-o out`: the last run of `#` in the file name becomes the
/// zero-padded number; without `#`, [`soltex_image::frame_path`].
pub fn frame_file(out: &Path, frame: u32) -> PathBuf {
    let Some(name) = out.file_name().and_then(|n| n.to_str()) else {
        return soltex_image::frame_path(out, frame);
    };
    let Some(end) = name.rfind('#') else {
        return soltex_image::frame_path(out, frame);
    };
    let start = name[..end].rfind(|c| c != '#').map_or(0, |i| i + 1);
    let width = end + 1 - start;
    let named = format!("{}{:0width$}{}", &name[..start], frame, &name[end + 1..]);
    out.with_file_name(named)
}

/// `STEM.EXT` → `STEM.<tag>.EXT` (no extension: `NAME.<tag>`).
fn with_tag(frame_file: &Path, tag: &str) -> PathBuf {
    let stem = frame_file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match frame_file.extension() {
        Some(ext) => format!("{stem}.{tag}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{tag}"),
    };
    frame_file.with_file_name(name)
}

/// The file of tile `k` of `n` of a frame written to `frame_file`: `STEM.tile-K-of-N.EXT`.
pub fn tile_file(frame_file: &Path, k: u32, n: u32) -> PathBuf {
    with_tag(frame_file, &format!("tile-{k}-of-{n}"))
}

/// The file of a `--region` render: `STEM.region-X0-Y0-X1-Y1.EXT`.
pub fn region_file(frame_file: &Path, r: Rect) -> PathBuf {
    with_tag(
        frame_file,
        &format!("region-{}-{}-{}-{}", r.x0, r.y0, r.x1, r.y1),
    )
}

/// What changes pixels, for the fingerprint.
#[derive(Clone, Debug, Default)]
pub struct PixelSettings {
    pub size: Option<(u32, u32)>,
    pub aa: Option<u32>,
    pub display: String,
    pub depth: u8,
    pub aovs: Vec<String>,
    pub interpret: bool,
    /// `--half` (EXR colour as 16-bit floats).
    pub half: bool,
}

/// The job fingerprint: SHA-256 (hex) of the version, the sources' texts, the `--set` pairs
/// and the pixel settings (see the module doc).
pub fn fingerprint(
    sources: &soltex_syntax::SourceMap,
    sets: &[String],
    px: &PixelSettings,
) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    let mut field = |tag: &str, bytes: &[u8]| {
        h.update(tag.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    field("soltex-fingerprint", b"1");
    field("version", env!("CARGO_PKG_VERSION").as_bytes());
    for f in sources.files() {
        field("source", f.text.as_bytes());
    }
    for s in sets {
        let (k, v) = s.split_once('=').unwrap_or((s, ""));
        field("set", format!("{}={}", k.trim(), v.trim()).as_bytes());
    }
    field("size", format!("{:?}", px.size).as_bytes());
    field("aa", format!("{:?}", px.aa).as_bytes());
    field("display", px.display.as_bytes());
    field("depth", &[px.depth]);
    field("aov", px.aovs.join(",").as_bytes());
    field("interpret", &[u8::from(px.interpret)]);
    if px.half {
        // Only when set, so fingerprints of jobs without it are unchanged.
        field("half", &[1]);
    }
    let digest = h.finalize();
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// The fingerprint of a frame: the job's, and the digests of the files `load` read before the
/// frame's `image`, in order (none: the job's own).
pub fn frame_fingerprint(job: &str, models: &[soltex_script::FileDigest]) -> String {
    use sha2::{Digest, Sha256};
    if models.is_empty() {
        return job.to_string();
    }
    let mut h = Sha256::new();
    h.update(b"soltex-frame-fingerprint\0");
    h.update(job.as_bytes());
    for m in models {
        h.update(m);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_spec_grammar() {
        let f = |s: &str| FrameSpec::parse(s).unwrap().frames(200);
        assert_eq!(f("7"), vec![7]);
        assert_eq!(f("1-5"), vec![1, 2, 3, 4, 5]);
        assert_eq!(f("1-20:5"), vec![1, 6, 11, 16]);
        assert_eq!(f("1-20x5"), vec![1, 6, 11, 16]);
        assert_eq!(f("1,5,10-12"), vec![1, 5, 10, 11, 12]);
        assert_eq!(f(" 3 , 1-2 ,2"), vec![1, 2, 3]);
        assert_eq!(f("190-1000"), (190..=200).collect::<Vec<_>>());
        assert_eq!(FrameSpec::parse("1-20:5").unwrap().last(), 16);
        assert_eq!(FrameSpec::parse("1,5,10-12").unwrap().last(), 12);
        assert_eq!(
            FrameSpec::parse("4000000000").unwrap().last(),
            4_000_000_000
        );
    }

    #[test]
    fn frame_spec_errors() {
        for (bad, says) in [
            ("", "empty"),
            ("0", "start at 1"),
            ("0-5", "start at 1"),
            ("5-1", "backwards"),
            ("1,,2", "empty item"),
            ("1-", "not a frame range"),
            ("-3", "not a frame range"),
            ("a-b", "not a frame range"),
            ("1-10:0", "step of 0"),
            ("5:2", "step but no range"),
            ("1.5", "not a frame range"),
            ("99999999999", "not a frame range"),
        ] {
            let e = FrameSpec::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
    }

    #[test]
    fn ranges_format() {
        assert_eq!(format_ranges(&[1, 2, 3, 5, 7, 8]), "1-3,5,7-8");
        assert_eq!(format_ranges(&[4]), "4");
        assert_eq!(format_ranges(&[]), "");
    }

    #[test]
    fn tiles_partition_the_frame() {
        assert_eq!(Tiles::parse("4").unwrap(), Tiles { cols: 1, rows: 4 });
        assert_eq!(Tiles::parse("3x2").unwrap(), Tiles { cols: 3, rows: 2 });
        for bad in ["0", "x2", "3x0", "-1", "5000", "2x2x2"] {
            assert!(Tiles::parse(bad).is_err(), "{bad}");
        }
        for (w, h) in [(97, 61), (8, 8), (1, 1), (767, 575)] {
            for t in [
                Tiles { cols: 1, rows: 1 },
                Tiles { cols: 3, rows: 2 },
                Tiles { cols: 1, rows: 7 },
            ] {
                if t.check_fits(w, h).is_err() {
                    continue;
                }
                let mut cover = vec![0u8; (w * h) as usize];
                for k in 1..=t.count() {
                    let r = t.region(w, h, k);
                    assert!(r.x1 > r.x0 && r.y1 > r.y0);
                    for y in r.y0..r.y1 {
                        for x in r.x0..r.x1 {
                            cover[(y * w + x) as usize] += 1;
                        }
                    }
                }
                assert!(cover.iter().all(|&c| c == 1), "{w}x{h} {t}");
            }
        }
        let t = Tiles { cols: 1, rows: 3 };
        assert_eq!(
            t.region(10, 10, 1),
            Rect {
                x0: 0,
                y0: 0,
                x1: 10,
                y1: 3
            }
        );
        assert_eq!(
            t.region(10, 10, 3),
            Rect {
                x0: 0,
                y0: 6,
                x1: 10,
                y1: 10
            }
        );
        assert!(Tiles { cols: 1, rows: 5 }.check_fits(4, 4).is_err());
    }

    #[test]
    fn shards_cover_every_unit_once() {
        for total in [0usize, 1, 5, 48, 97] {
            for n in 1..=9 {
                let mut seen = vec![0; total];
                let mut next = 0;
                for k in 1..=n {
                    let r = Shard { k, n }.range(total);
                    assert_eq!(r.start, next);
                    next = r.end;
                    assert!(r.len() <= total.div_ceil(n));
                    for i in r {
                        seen[i] += 1;
                    }
                }
                assert_eq!(next, total);
                assert!(seen.iter().all(|&c| c == 1));
            }
        }
        assert!(Shard::parse("0/3").is_err());
        assert!(Shard::parse("4/3").is_err());
        assert!(Shard::parse("3").is_err());
        assert_eq!(Shard::parse("2/3").unwrap(), Shard { k: 2, n: 3 });
    }

    #[test]
    fn hash_naming() {
        let p = |s: &str, f| frame_file(Path::new(s), f).to_string_lossy().into_owned();
        assert_eq!(p("out/frame-####.png", 7), "out/frame-0007.png");
        assert_eq!(p("out/frame-####.png", 1), "out/frame-0001.png");
        assert_eq!(p("out/f-##.png", 123), "out/f-123.png");
        assert_eq!(p("a#b-###.exr", 5), "a#b-005.exr");
        assert_eq!(p("#.png", 3), "3.png");
        assert_eq!(p("ab##/x.png", 2), "ab##/x-0002.png");
        assert_eq!(p("out.png", 1), "out.png");
        assert_eq!(p("out.png", 2), "out-0002.png");
        let t = tile_file(Path::new("o/frame-0007.png"), 2, 6);
        assert_eq!(t, PathBuf::from("o/frame-0007.tile-2-of-6.png"));
        let r = region_file(
            Path::new("o/x.exr"),
            Rect {
                x0: 1,
                y0: 2,
                x1: 3,
                y1: 4,
            },
        );
        assert_eq!(r, PathBuf::from("o/x.region-1-2-3-4.exr"));
    }

    #[test]
    fn regions_parse() {
        assert_eq!(
            parse_region("0,1,10,11").unwrap(),
            Rect {
                x0: 0,
                y0: 1,
                x1: 10,
                y1: 11
            }
        );
        for bad in ["0,0,0,1", "1,2,3", "a,b,c,d", "5,5,4,6"] {
            assert!(parse_region(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn fingerprint_sees_sources_sets_and_settings() {
        let mut a = soltex_syntax::SourceMap::new();
        a.add("a.stx", "image;");
        let mut b = soltex_syntax::SourceMap::new();
        b.add("elsewhere/a.stx", "image;");
        let px = PixelSettings::default();
        let fa = fingerprint(&a, &[], &px);
        assert_eq!(fa.len(), 64);
        assert_eq!(fa, fingerprint(&b, &[], &px), "paths do not matter");
        let mut c = soltex_syntax::SourceMap::new();
        c.add("a.stx", "image; ");
        assert_ne!(fa, fingerprint(&c, &[], &px));
        assert_ne!(fa, fingerprint(&a, &["r=2".into()], &px));
        assert_eq!(
            fingerprint(&a, &["r = 2".into()], &px),
            fingerprint(&a, &["r=2".into()], &px)
        );
        let px2 = PixelSettings {
            depth: 16,
            ..px.clone()
        };
        assert_ne!(fa, fingerprint(&a, &[], &px2));
        let px3 = PixelSettings {
            size: Some((10, 10)),
            ..px
        };
        assert_ne!(fa, fingerprint(&a, &[], &px3));
        // A frame before any `load` has the job's; each file read changes it, order too.
        assert_eq!(frame_fingerprint(&fa, &[]), fa);
        let (m1, m2) = ([1u8; 32], [2u8; 32]);
        let f1 = frame_fingerprint(&fa, &[m1]);
        assert_eq!(f1.len(), 64);
        assert_ne!(f1, fa);
        assert_ne!(f1, frame_fingerprint(&fa, &[m2]));
        assert_ne!(
            frame_fingerprint(&fa, &[m1, m2]),
            frame_fingerprint(&fa, &[m2, m1])
        );
        assert_ne!(f1, frame_fingerprint(&fb_of(&fa), &[m1]));
    }

    /// Another job's fingerprint.
    fn fb_of(fa: &str) -> String {
        fa.chars().rev().collect()
    }
}
