//! Criterion benchmarks of the picture writers (soltex-image) against the render they follow:
//! photo 35 (the report's room) rendered as `soltex render` renders it, then encoded as PNG
//! (767×575, the default options) and as OpenEXR (1280×1024, colour only and with the four
//! AOV layers, each compression, 32- and 16-bit colour). Encoding only: no file is written.
//! The ratios the issues ask for (EXR write ÷ render) compare groups of this same run.
//! Results: `benches/README.md`.

use criterion::{Criterion, criterion_group};
use soltex_image::{ExrCompression, OutputOptions};
use soltex_raster::{Aov, RenderOptions, render};
use std::hint::black_box;
use std::time::Duration;

/// Photo 35 as the CLI builds it: the script run, its texture functions compiled by shade.
fn photo35(
    width: u32,
    height: u32,
) -> (
    soltex_scene::Scene,
    Option<Box<dyn soltex_scene::TextureFns>>,
) {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let text = std::fs::read_to_string(root.join("scenes/photos/photo35.stx")).unwrap();
    let opts = soltex_script::Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..soltex_script::Options::default()
    };
    let program =
        soltex_script::Program::load_source("photo35.stx", &text, &opts).expect("scene loads");
    let mut host = soltex_script::Collect::new(1);
    program.run(&opts, &mut host).expect("scene runs");
    let textures =
        host.interpreted(0, &opts.budget)
            .map(|t| -> Box<dyn soltex_scene::TextureFns> {
                Box::new(soltex_shade::compile(t.program()).expect("textures compile"))
            });
    let mut scene = host.scenes.pop().expect("scene calls image");
    scene.settings.width = width;
    scene.settings.height = height;
    scene.settings.antialias = 4;
    (scene, textures)
}

const AOVS: [Aov; 4] = [Aov::Depth, Aov::Normal, Aov::Position, Aov::TexCoord];

fn writers(c: &mut Criterion) {
    let (small, small_tex) = photo35(767, 575);
    let frame = render(&small, small_tex.as_deref(), &RenderOptions::default()).unwrap();
    let png = OutputOptions::default();
    c.bench_function("png/photo35 767x575", |b| {
        b.iter(|| soltex_image::encode_png(black_box(&frame), &png).unwrap())
    });

    let (big, big_tex) = photo35(1280, 1024);
    let with_aovs = RenderOptions {
        aovs: AOVS.to_vec(),
        ..RenderOptions::default()
    };
    c.bench_function("render/photo35 1280x1024 aa4", |b| {
        b.iter(|| {
            render(
                black_box(&big),
                big_tex.as_deref(),
                &RenderOptions::default(),
            )
            .unwrap()
        })
    });
    c.bench_function("render/photo35 1280x1024 aa4 4 aovs", |b| {
        b.iter(|| render(black_box(&big), big_tex.as_deref(), &with_aovs).unwrap())
    });
    let rgba = render(&big, big_tex.as_deref(), &RenderOptions::default()).unwrap();
    let aovs = render(&big, big_tex.as_deref(), &with_aovs).unwrap();
    for (name, compression, half) in [
        ("zip", ExrCompression::Zip, false),
        ("zip half", ExrCompression::Zip, true),
        ("piz", ExrCompression::Piz, false),
        ("rle", ExrCompression::Rle, false),
        ("none", ExrCompression::None, false),
    ] {
        let opts = OutputOptions {
            exr_compression: compression,
            half,
            ..OutputOptions::default()
        };
        let size = soltex_image::encode_exr(&rgba, &opts).unwrap().len();
        let size4 = soltex_image::encode_exr(&aovs, &opts).unwrap().len();
        println!("exr {name}: {size} bytes (rgba), {size4} bytes (4 aovs)");
        c.bench_function(&format!("exr/photo35 1280x1024 {name}"), |b| {
            b.iter(|| soltex_image::encode_exr(black_box(&rgba), &opts).unwrap())
        });
        c.bench_function(&format!("exr/photo35 1280x1024 4 aovs {name}"), |b| {
            b.iter(|| soltex_image::encode_exr(black_box(&aovs), &opts).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    targets = writers
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
