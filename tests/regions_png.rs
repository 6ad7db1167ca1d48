//! Regions through the image writer, on a real dithered scene: photo 35 with `afftype(4)`
//! (its `Diviseur` param), rendered region by region by `soltex_raster` and written by
//! `soltex_image`, gives PNGs whose pixels are exactly the same pixels of the whole frame's
//! PNG (8- and 16-bit), and the region renders pasted together give the whole frame's PNG
//! byte for byte. (The raster-level bit-identity over many scenes is
//! `crates/raster/tests/regions.rs`.) Also the files `soltex render` writes as a user checks
//! them, read back by decoders independent of the writer: PNG chunks (RGB, `sRGB` or linear
//! `gAMA`/`cHRM`) and `--half` / `--exr-compression` EXRs.

mod util;

use soltex_image::{OutputOptions, encode_png};
use soltex_raster::{Frame, Region, RenderError, RenderOptions};
use soltex_scene::Scene;
use soltex_shade::CompiledTextures;
use std::path::Path;

/// Photo 35's scene and its compiled texture functions.
fn dithered_room(w: u32, h: u32, aa: u32) -> (Scene, Option<CompiledTextures>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let opts = soltex_script::Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        sets: vec![("Diviseur".into(), "4".into())],
        ..soltex_script::Options::default()
    };
    let program =
        soltex_script::Program::load(&root.join("scenes/photos/photo35.stx"), &opts).unwrap();
    let mut host = soltex_script::Collect::new(1);
    program.run(&opts, &mut host).unwrap();
    let textures = host.programs[0]
        .as_ref()
        .map(|p| soltex_shade::compile(p).unwrap());
    let mut scene = host.scenes.pop().expect("photo35 calls image");
    scene.settings.width = w;
    scene.settings.height = h;
    scene.settings.antialias = aa;
    (scene, textures)
}

fn render(
    (scene, textures): &(Scene, Option<CompiledTextures>),
    o: &RenderOptions,
) -> Result<Frame, RenderError> {
    soltex_raster::render(scene, textures.as_ref().map(|t| t as _), o)
}

fn output(scene: &Scene, depth: u8) -> OutputOptions {
    OutputOptions {
        dither: scene.settings.dither,
        depth,
        ..OutputOptions::default()
    }
}

#[test]
fn dithered_regions_write_the_pixels_of_the_whole_frame() {
    let staged = dithered_room(97, 61, 2);
    let scene = &staged.0;
    assert_eq!(scene.settings.dither, 4, "Diviseur sets afftype");
    let whole = render(&staged, &RenderOptions::default()).unwrap();
    let mut pasted = Frame::filled(97, 61, glam::Vec3::splat(f32::NAN));
    for depth in [8, 16] {
        let opts = output(scene, depth);
        let full = image::load_from_memory(&encode_png(&whole, &opts).unwrap()).unwrap();
        let mut regions = Region::tiles(97, 61, 3, 2).unwrap();
        regions.extend(Region::tiles(97, 61, 5, 7).unwrap());
        regions.push(Region::new(11, 3, 60, 50));
        for r in regions {
            let part = render(
                &staged,
                &RenderOptions {
                    region: Some(r),
                    threads: 2,
                    ..RenderOptions::default()
                },
            )
            .unwrap();
            let img = image::load_from_memory(&encode_png(&part, &opts).unwrap()).unwrap();
            let want = full.crop_imm(r.x0, r.y0, r.width(), r.height());
            assert_eq!(img.to_rgba16(), want.to_rgba16(), "region {r}, {depth}-bit");
            if depth == 8 && r.width() < 97 && r.height() < 61 {
                assert!(pasted.paste(&part));
            }
        }
    }
    // The 5×7 tiles alone cover the frame: their paste is the whole frame, so its PNG is the
    // whole frame's, byte for byte.
    let opts = output(scene, 8);
    assert_eq!(
        encode_png(&pasted, &opts).unwrap(),
        encode_png(&whole, &opts).unwrap()
    );
}

/// PNG chunks of a real render, as a viewer reads them: the `png` crate's decoder (only its
/// reader; our writer is another code path) and the `image` crate for the pixels.
#[test]
fn rendered_pngs_are_rgb_and_say_how_to_show_them() {
    let d = util::Dir::new("png-chunks");
    let scene = util::repo("scenes/photos/photo20.stx");
    let info = |extra: &[&str], name: &str| {
        let out = d.join(name);
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(&["--size", "48x36", "-q"]);
        args.extend_from_slice(extra);
        d.soltex(&args).ok();
        let bytes = std::fs::read(&out).unwrap();
        let reader = png::Decoder::new(std::io::Cursor::new(bytes.clone()))
            .read_info()
            .unwrap();
        (reader.info().clone(), bytes)
    };
    let s = png::ScaledFloat::from_scaled;
    // BT.709 primaries and D65 white, as PNG stores them (× 100 000).
    let bt709 = png::SourceChromaticities {
        white: (s(31270), s(32900)),
        red: (s(64000), s(33000)),
        green: (s(30000), s(60000)),
        blue: (s(15000), s(6000)),
    };
    let (srgb, srgb_bytes) = info(&[], "srgb.png");
    assert_eq!(
        srgb.color_type,
        png::ColorType::Rgb,
        "opaque frames carry no alpha"
    );
    assert_eq!(srgb.bit_depth, png::BitDepth::Eight);
    assert_eq!(srgb.srgb, Some(png::SrgbRenderingIntent::Perceptual));
    assert_eq!(srgb.gama_chunk.map(|g| g.into_scaled()), Some(45455));
    assert_eq!(srgb.chrm_chunk, Some(bt709));
    let keys: Vec<&str> = srgb
        .uncompressed_latin1_text
        .iter()
        .map(|t| t.keyword.as_str())
        .collect();
    assert!(keys.contains(&"soltex:fingerprint"), "{keys:?}");
    let (raw, raw_bytes) = info(&["--display", "raw"], "raw.png");
    assert_eq!(raw.color_type, png::ColorType::Rgb);
    assert_eq!(raw.srgb, None, "linear values are not sRGB");
    assert_eq!(raw.gama_chunk.map(|g| g.into_scaled()), Some(100_000));
    assert_eq!(raw.chrm_chunk, Some(bt709));
    let (deep, _) = info(&["--depth", "16"], "deep.png");
    assert_eq!(
        (deep.color_type, deep.bit_depth),
        (png::ColorType::Rgb, png::BitDepth::Sixteen)
    );
    // The pixels: raw's are the linear values, sRGB's their transfer. Where the linear code is
    // at least 64 the transfer's slope is below 1, so the two roundings stay within 2 codes.
    let a = image::load_from_memory(&srgb_bytes).unwrap().to_rgb8();
    let b = image::load_from_memory(&raw_bytes).unwrap().to_rgb8();
    let oetf = |v: u8| (soltex_image::srgb_oetf(f64::from(v) / 255.0) * 255.0).round();
    let mut checked = 0;
    for (ps, pr) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            if pr[c] >= 64 {
                checked += 1;
                assert!(
                    (oetf(pr[c]) - f64::from(ps[c])).abs() <= 2.0,
                    "{ps:?} {pr:?}"
                );
            }
        }
    }
    assert!(checked > 500, "only {checked} samples compared");
}

/// `--half` and `--exr-compression` as a user checks them: the exr crate's reader finds 16-bit
/// colour holding the nearest half of each 32-bit value, 32-bit layers, and the same samples
/// in every compression.
#[test]
fn rendered_exrs_in_half_and_every_compression() {
    let d = util::Dir::new("exr-half");
    let scene = util::repo("scenes/photos/photo35.stx");
    let render = |extra: &[&str], name: &str| {
        let out = d.join(name);
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(&["--size", "40x30", "-q", "--aov", "depth"]);
        args.extend_from_slice(extra);
        d.soltex(&args).ok();
        out
    };
    let full = util::Exr::read(&render(&[], "full.exr"));
    let half_path = render(&["--half"], "half.exr");
    let meta = exr::meta::MetaData::read_from_file(&half_path, false).unwrap();
    for c in &meta.headers[0].channels.list {
        let want = if c.name.to_string() == "depth.Z" {
            exr::meta::attribute::SampleType::F32
        } else {
            exr::meta::attribute::SampleType::F16
        };
        assert_eq!(c.sample_type, want, "{}", c.name);
    }
    let half = util::Exr::read(&half_path);
    for (name, values) in &full.channels {
        let got = &half.channels.iter().find(|(n, _)| n == name).unwrap().1;
        for (g, v) in got.iter().zip(values) {
            let want = if name == "depth.Z" {
                *v
            } else {
                exr::prelude::f16::from_f32(*v).to_f32()
            };
            assert!(g.to_bits() == want.to_bits(), "{name}: {g} for {v}");
        }
    }
    for c in ["piz", "rle", "none"] {
        let other = util::Exr::read(&render(&["--exr-compression", c], &format!("{c}.exr")));
        assert_eq!(other.names(), full.names());
        for ((n, a), (_, b)) in other.channels.iter().zip(&full.channels) {
            let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{c}: channel {n} differs");
        }
    }
}
