//! Regions through the image writer, on a real dithered scene: photo 35 with `afftype(4)`
//! (its `Diviseur` param), rendered region by region by `soltex_raster` and written by
//! `soltex_image`, gives PNGs whose pixels are exactly the same pixels of the whole frame's
//! PNG (8- and 16-bit), and the region renders pasted together give the whole frame's PNG
//! byte for byte. (The raster-level bit-identity over many scenes is
//! `crates/raster/tests/regions.rs`.)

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
