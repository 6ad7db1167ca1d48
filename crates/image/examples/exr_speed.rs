//! Timed example: a frame read back from an OpenEXR file (a render's colour and AOV layers)
//! encoded again by [`soltex_image::encode_exr`] in each compression, in memory. For instruction
//! counts run it under `valgrind --tool=callgrind` with ROUNDS = 1 and ROUNDS = 0 (the read
//! alone): the difference is one encode. Otherwise the rounds are interleaved over the
//! compressions and the minimum wall time of each is printed.
//!
//! ```text
//! soltex render scenes/photos/photo35.stx --size 1280x1024 --aa 4 \
//!     --aov depth,normal,position,texcoord --exr-compression none -o /tmp/p35.exr
//! cargo run --release -p soltex-image --example exr_speed -- /tmp/p35.exr [ROUNDS [MODES]]
//! ```
//!
//! MODES: comma-separated of `zip`, `zip-half`, `piz`, `rle`, `none` (default: all).

use exr::prelude::*;
use soltex_image::{ExrCompression, OutputOptions};
use soltex_raster::{Frame, Layer};
use std::time::Instant;

/// The frame an EXR holds: `R`, `G`, `B`, `A` and `layer.channel` layers, channels in the
/// file's order (the names leaked: a frame's layer names are `'static`).
fn read_frame(path: &str) -> Frame {
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .expect("an EXR file");
    let layer = img.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let samples = |name: &str| -> Vec<f32> {
        let ch = layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap_or_else(|| panic!("no channel {name}"));
        (0..ch.sample_data.len())
            .map(|i| ch.sample_data.value_by_flat_index(i).to_f32())
            .collect()
    };
    let [r, g, b, a] = ["R", "G", "B", "A"].map(samples);
    let rgba = (0..w * h).map(|i| [r[i], g[i], b[i], a[i]]).collect();
    let mut layers: Vec<Layer> = Vec::new();
    for ch in &layer.channel_data.list {
        let name = ch.name.to_string();
        let Some((l, c)) = name.split_once('.') else {
            continue;
        };
        let values = samples(&name);
        match layers.iter_mut().find(|x| x.name == l) {
            Some(x) => {
                let mut cs = x.channels.to_vec();
                cs.push(String::leak(c.to_string()));
                x.channels = Vec::leak(cs);
                let k = x.channels.len();
                let old = std::mem::take(&mut x.data);
                x.data = (0..w * h)
                    .flat_map(|i| {
                        let px = &old[i * (k - 1)..(i + 1) * (k - 1)];
                        px.iter().copied().chain([values[i]])
                    })
                    .collect();
            }
            None => layers.push(Layer {
                name: String::leak(l.to_string()),
                channels: Vec::leak(vec![&*String::leak(c.to_string())]),
                data: values,
            }),
        }
    }
    let mut f = Frame::filled(w as u32, h as u32, glam::Vec3::ZERO);
    f.rgba = rgba;
    f.layers = layers;
    f
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: exr_speed FILE.exr [ROUNDS [MODES]]");
    let rounds: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(5);
    let modes = args
        .get(3)
        .cloned()
        .unwrap_or_else(|| "zip,zip-half,piz,rle,none".to_string());
    let frame = read_frame(path);
    let channels = 4 + frame.layers.iter().map(|l| l.channels.len()).sum::<usize>();
    println!("{}×{}, {channels} channels", frame.width, frame.height);
    let modes: Vec<(String, OutputOptions)> = modes
        .split(',')
        .map(|m| {
            let (exr_compression, half) = match m {
                "zip" => (ExrCompression::Zip, false),
                "zip-half" => (ExrCompression::Zip, true),
                "piz" => (ExrCompression::Piz, false),
                "rle" => (ExrCompression::Rle, false),
                "none" => (ExrCompression::None, false),
                _ => panic!("unknown mode {m}"),
            };
            let opts = OutputOptions {
                exr_compression,
                half,
                ..OutputOptions::default()
            };
            (m.to_string(), opts)
        })
        .collect();
    let mut best = vec![f64::INFINITY; modes.len()];
    let mut bytes = vec![0; modes.len()];
    for _ in 0..rounds {
        for (i, (_, opts)) in modes.iter().enumerate() {
            let t = Instant::now();
            let out = soltex_image::encode_exr(&frame, opts).expect("encodes");
            best[i] = best[i].min(t.elapsed().as_secs_f64());
            bytes[i] = out.len();
        }
    }
    if rounds > 0 {
        for (i, (name, _)) in modes.iter().enumerate() {
            println!(
                "{name:>9}: {:7.1} ms (min of {rounds}), {} bytes",
                best[i] * 1e3,
                bytes[i]
            );
        }
    }
}
