//! Regions, bands and threads change no bit: for photos of `scenes/photos/` (the orange's
//! tabulated bump, the room's fog with transparency turned on, MODIFCOUL scenes),
//! rendered at small odd sizes with antialiasing 1 and 3, the whole frame equals — comparing
//! the f32 bits of every channel of every pixel and of every AOV — the assembly of its tiles
//! for 3×2 and 5×7 grids, of N horizontal bands (N = 1, 2, 7, 16), renders with bands of
//! 1, 2, 7 and 16 rows, with 1 and 2 threads, and with the tiles rendered in reversed order.
//! Scenes are built as the CLI builds them: the script run by `soltex_script`, its texture
//! functions compiled by `soltex_shade` (one case also with the reference interpreter).
//! (Dithering is the image writer's: `tests/regions_png.rs` at the root checks it on a
//! dithered photo.)

use soltex_raster::{Aov, Frame, Region, RenderError, RenderOptions};
use soltex_scene::{Scene, TextureFns};
use std::path::{Path, PathBuf};

/// A photo's scene and the evaluator of its texture functions, as `soltex render` hands them
/// to the renderer.
struct Photo {
    scene: Scene,
    textures: Option<Box<dyn TextureFns>>,
}

impl std::ops::Deref for Photo {
    type Target = Scene;
    fn deref(&self) -> &Scene {
        &self.scene
    }
}

impl std::ops::DerefMut for Photo {
    fn deref_mut(&mut self) -> &mut Scene {
        &mut self.scene
    }
}

fn render(p: &Photo, o: &RenderOptions) -> Result<Frame, RenderError> {
    soltex_raster::render(&p.scene, p.textures.as_deref(), o)
}

const ALL_AOVS: [Aov; 4] = [Aov::Depth, Aov::Normal, Aov::Position, Aov::TexCoord];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The first image of a photo scene at `w × h`, antialiasing `aa`, its texture functions
/// compiled (as `soltex render` does) unless `interpret`.
fn photo(stem: &str, w: u32, h: u32, aa: u32, interpret: bool) -> Photo {
    let root = repo();
    let opts = soltex_script::Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..soltex_script::Options::default()
    };
    let path = root.join(format!("scenes/photos/{stem}.stx"));
    let program =
        soltex_script::Program::load(&path, &opts).unwrap_or_else(|e| panic!("{stem} loads: {e}"));
    let mut host = soltex_script::Collect::new(1);
    program
        .run(&opts, &mut host)
        .unwrap_or_else(|e| panic!("{stem} runs: {e}"));
    let textures = host
        .interpreted(0, &opts.budget)
        .map(|t| -> Box<dyn TextureFns> {
            if interpret {
                Box::new(t)
            } else {
                Box::new(soltex_shade::compile(t.program()).expect("textures compile"))
            }
        });
    let mut scene = host.scenes.pop().expect("the scene calls image");
    scene.settings.width = w;
    scene.settings.height = h;
    scene.settings.antialias = aa;
    Photo { scene, textures }
}

fn opts(threads: usize, region: Option<Region>, band_rows: Option<u32>) -> RenderOptions<'static> {
    RenderOptions {
        threads,
        aovs: ALL_AOVS.to_vec(),
        region,
        band_rows,
        ..RenderOptions::default()
    }
}

/// Asserts `a` and `b` hold the same bits everywhere (colour and every AOV), naming the first
/// pixel that differs in absolute coordinates.
fn assert_same_bits(what: &str, a: &Frame, b: &Frame) {
    assert_eq!(
        (a.width, a.height, a.origin, a.full),
        (b.width, b.height, b.origin, b.full),
        "{what}: shape"
    );
    let at = |i: usize| {
        (
            a.origin.0 + i as u32 % a.width,
            a.origin.1 + i as u32 / a.width,
        )
    };
    for (i, (p, q)) in a.rgba.iter().zip(&b.rgba).enumerate() {
        let (pb, qb) = (p.map(f32::to_bits), q.map(f32::to_bits));
        assert!(pb == qb, "{what}: pixel {:?}: {p:?} ≠ {q:?}", at(i));
    }
    assert_eq!(a.rgba.len(), b.rgba.len(), "{what}: pixel count");
    assert_eq!(a.layers.len(), b.layers.len(), "{what}: layers");
    for (la, lb) in a.layers.iter().zip(&b.layers) {
        assert_eq!(la.name, lb.name);
        assert_eq!(la.data.len(), lb.data.len(), "{what}: {} size", la.name);
        let c = la.channels.len();
        for (i, (x, y)) in la.data.iter().zip(&lb.data).enumerate() {
            assert!(
                x.to_bits() == y.to_bits(),
                "{what}: {} of pixel {:?}: {x} ≠ {y}",
                la.name,
                at(i / c)
            );
        }
    }
}

/// The frame assembled from `regions` rendered one by one in the order given, each with
/// its own thread count and band height from the lists (cycled).
fn assembled(
    scene: &Photo,
    regions: &[Region],
    threads: &[usize],
    band_rows: &[Option<u32>],
) -> Frame {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let mut frame: Option<Frame> = None;
    for (i, &r) in regions.iter().enumerate() {
        let o = opts(
            threads[i % threads.len()],
            Some(r),
            band_rows[i % band_rows.len()],
        );
        let part = render(scene, &o).unwrap_or_else(|e| panic!("region {r}: {e}"));
        assert_eq!(part.region(), r);
        assert_eq!(part.full, (w, h));
        assert_eq!(
            part.rgba.len() as u64,
            r.pixels(),
            "buffers sized by the region"
        );
        let whole = frame.get_or_insert_with(|| {
            // Every pixel poisoned: a pixel no region wrote shows up as a NaN mismatch.
            let mut f = Frame::filled(w, h, glam::Vec3::splat(f32::NAN));
            f.layers = part
                .layers
                .iter()
                .map(|l| soltex_raster::Layer {
                    data: vec![f32::NAN; (w * h) as usize * l.channels.len()],
                    ..l.clone()
                })
                .collect();
            f
        });
        assert!(whole.paste(&part), "region {r} pastes");
    }
    frame.expect("at least one region")
}

/// Every check of the module doc on one scene, against the whole frame rendered with one
/// thread and the default bands.
fn check_scene(name: &str, scene: &Photo) {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let reference = render(scene, &opts(1, None, None)).expect("the whole frame renders");
    // Not a blank picture: the comparisons below are about figures, not the background.
    let covered = reference.rgba.iter().filter(|p| p[3] > 0.0).count();
    assert!(
        covered * 10 > reference.rgba.len(),
        "{name}: only {covered} covered pixels"
    );
    let what = |s: &str| format!("{name} {w}×{h} aa {}: {s}", scene.settings.antialias);

    for rows in [1, 2, 7, 16] {
        for threads in [1, 2] {
            let f = render(scene, &opts(threads, None, Some(rows))).unwrap();
            assert_same_bits(
                &what(&format!("bands of {rows} rows, {threads} threads")),
                &reference,
                &f,
            );
        }
    }
    // A region that is the whole frame is the whole frame.
    let f = render(scene, &opts(2, Some(Region::full(w, h)), None)).unwrap();
    assert_same_bits(&what("region = whole frame"), &reference, &f);

    for (cols, rows) in [(3, 2), (5, 7), (1, 1), (1, 2), (1, 7), (1, 16)] {
        let tiles = Region::tiles(w, h, cols, rows).unwrap();
        let f = assembled(scene, &tiles, &[1, 2], &[None, Some(7), Some(1), Some(2)]);
        assert_same_bits(&what(&format!("{cols}×{rows} tiles")), &reference, &f);
    }
    // Tiles in reversed order, other thread counts and band heights per tile.
    let mut tiles = Region::tiles(w, h, 5, 7).unwrap();
    tiles.reverse();
    let f = assembled(scene, &tiles, &[2, 1, 2], &[Some(16), Some(2), None]);
    assert_same_bits(&what("5×7 tiles in reversed order"), &reference, &f);
    // Odd regions: one pixel, one column, one row, a rectangle straddling band edges.
    for r in [
        Region::new(w / 2, h / 2, w / 2 + 1, h / 2 + 1),
        Region::new(w - 1, 0, w, h),
        Region::new(0, h - 1, w, h),
        Region::new(13, 15, 50.min(w), 33.min(h)),
    ] {
        let f = render(scene, &opts(2, Some(r), Some(3))).unwrap();
        assert_same_bits(
            &what(&format!("region {r}")),
            &reference.crop(r).unwrap(),
            &f,
        );
    }
}

fn features(scene: &Photo) -> (bool, bool, bool, bool, bool) {
    let tex = scene.textures.as_deref();
    let bump = scene.flags.texture
        && (0..scene.figures.len())
            .any(|f| scene.figures[f].texture.is_some() && tex.is_some_and(|t| t.has_bump(f)));
    let table = bump
        && scene
            .figures
            .iter()
            .any(|f| f.texture.as_ref().is_some_and(|t| t.table_size.is_some()));
    let fog = scene.flags.fog && tex.is_some_and(|t| t.has_fog());
    let transp = scene.flags.transparency && scene.figures.iter().any(|f| f.transp.is_some());
    let modcoul = scene.flags.modcoul && tex.is_some_and(|t| t.has_modcoul());
    (bump, table, fog, transp, modcoul)
}

#[test]
fn orange_with_its_tabulated_bump() {
    for aa in [1, 3] {
        let s = photo("photo20", 97, 61, aa, false);
        let (bump, table, ..) = features(&s);
        assert!(bump && table, "photo20 has changed");
        check_scene("photo20", &s);
    }
}

#[test]
fn room_with_fog_bump_modifcoul_and_transparency() {
    for aa in [1, 3] {
        let mut s = photo("photo35", 97, 61, aa, false);
        let (bump, _, fog, _, modcoul) = features(&s);
        assert!(bump && fog && modcoul, "photo35 has changed");
        // The photo has no transparency: make the table and the vase transparent, so that
        // (MODIFCOUL being on) every figure takes the per-sample composite path.
        s.flags.transparency = true;
        for f in &mut s.figures[..2] {
            f.transp = Some(soltex_scene::Transp {
                tmin: 0.2,
                tmax: 0.9,
                m: 2.0,
            });
        }
        assert!(features(&s).3);
        check_scene("photo35", &s);
    }
}

#[test]
fn modifcoul_scenes() {
    for (stem, aa) in [("photo21", 1), ("photo21", 3), ("photo09", 3)] {
        let s = photo(stem, 97, 61, aa, false);
        assert!(features(&s).4, "{stem} has MODIFCOUL");
        check_scene(stem, &s);
    }
}

#[test]
fn interpreted_textures_too() {
    // photo09 (MODIFCOUL, bump evaluated per fragment): the interpreter's batches too give
    // each fragment a result of its own, whatever batch it falls in.
    let s = photo("photo09", 41, 29, 2, true);
    assert!(features(&s).4);
    check_scene("photo09 interpreted", &s);
}

#[test]
fn bad_regions_are_errors() {
    let s = photo("photo20", 40, 30, 1, false);
    for r in [
        Region::new(0, 0, 41, 30),
        Region::new(5, 5, 5, 9),
        Region::new(39, 29, 40, 31),
    ] {
        match render(&s, &opts(1, Some(r), None)) {
            Err(soltex_raster::RenderError::Region(e)) => {
                assert!(e.to_string().contains(&r.to_string()), "{e}")
            }
            other => panic!("region {r}: {:?}", other.map(|f| f.region())),
        }
    }
}

/// Frames wider than a tile (`TILE_COLS` = 256 columns): a band is rasterised and shaded in
/// column tiles starting at the region's first column, so regions starting elsewhere cut the
/// same pixels into other tiles — and still give the same bits.
#[test]
fn wide_frames_cut_into_column_tiles() {
    for (stem, aa) in [("photo20", 3), ("photo35", 2)] {
        let s = photo(stem, 601, 40, aa, false);
        let (w, h) = (s.settings.width, s.settings.height);
        let reference = render(&s, &opts(1, None, None)).expect("the whole frame renders");
        let what = |r: &str| format!("{stem} {w}×{h} aa {aa}: {r}");
        let tiles = Region::tiles(w, h, 3, 1).unwrap();
        let f = assembled(&s, &tiles, &[2, 1], &[None, Some(5)]);
        assert_same_bits(&what("3×1 regions"), &reference, &f);
        for r in [
            Region::new(37, 0, w, h),
            Region::new(255, 3, 513, 29),
            Region::new(1, 0, 600, 1),
        ] {
            let f = render(&s, &opts(2, Some(r), None)).unwrap();
            assert_same_bits(
                &what(&format!("region {r}")),
                &reference.crop(r).unwrap(),
                &f,
            );
        }
    }
}
