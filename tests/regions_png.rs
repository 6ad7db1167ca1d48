//! Regions through the image writer, on a real dithered scene: photo 35 with `afftype(4)`
//! (its `Diviseur` param), rendered region by region by `soltex_raster` and written by
//! `soltex_image`, gives PNGs whose pixels are exactly the same pixels of the whole frame's
//! PNG (8- and 16-bit), and the region renders pasted together give the whole frame's PNG
//! byte for byte. (The raster-level bit-identity over many scenes is
//! `crates/raster/tests/regions.rs`.)

use soltex_image::{OutputOptions, encode_png};
use soltex_raster::{Frame, Region, RenderOptions, render};
use soltex_scene::Scene;
use std::path::Path;
use std::sync::Arc;

fn dithered_room(w: u32, h: u32, aa: u32) -> Scene {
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
    let mut scene = host.scenes.pop().expect("photo35 calls image");
    if let Some(t) = &scene.textures {
        scene.textures = Some(Arc::new(soltex_shade::compile(t.as_ref()).unwrap()));
    }
    scene.settings.width = w;
    scene.settings.height = h;
    scene.settings.antialias = aa;
    scene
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
    let scene = dithered_room(97, 61, 2);
    assert_eq!(scene.settings.dither, 4, "Diviseur sets afftype");
    let whole = render(&scene, &RenderOptions::default()).unwrap();
    let mut pasted = Frame::filled(97, 61, glam::Vec3::splat(f32::NAN));
    for depth in [8, 16] {
        let opts = output(&scene, depth);
        let full = image::load_from_memory(&encode_png(&whole, &opts).unwrap()).unwrap();
        let mut regions = Region::tiles(97, 61, 3, 2).unwrap();
        regions.extend(Region::tiles(97, 61, 5, 7).unwrap());
        regions.push(Region::new(11, 3, 60, 50));
        for r in regions {
            let part = render(
                &scene,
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
    let opts = output(&scene, 8);
    assert_eq!(
        encode_png(&pasted, &opts).unwrap(),
        encode_png(&whole, &opts).unwrap()
    );
}
