//! OpenEXR encoding of a frame: 32-bit float linear RGBA plus each AOV layer as extra channels,
//! ZIP-compressed (ZIP16 scanline blocks). Knows nothing about files or the display transform.
//!
//! All channels live in one single-part image, the layers under the conventional dotted
//! channel names (`depth.Z`, `normal.X`, `normal.Y`, `normal.Z`, `position.X`, …) that
//! Nuke, Blender and OpenEXR's own tools group into layers. Colour stays linear and alpha is
//! the coverage (0 on the background), as the frame holds them.

use crate::{ImageError, validate_frame};
use exr::prelude::*;
use soltex_raster::Frame;
use std::io::Cursor;

/// Encodes `frame` as OpenEXR bytes (see the module doc for the channel layout).
pub fn encode_exr(frame: &Frame) -> std::result::Result<Vec<u8>, ImageError> {
    validate_frame(frame)?;
    let size = (frame.width as usize, frame.height as usize);
    let mut channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for (c, name) in ["R", "G", "B", "A"].into_iter().enumerate() {
        let samples = frame.rgba.iter().map(|p| p[c]).collect();
        channels.push(AnyChannel::new(name, FlatSamples::F32(samples)));
    }
    for layer in &frame.layers {
        let stride = layer.channels.len();
        for (c, channel) in layer.channels.iter().enumerate() {
            let name = format!("{}.{}", layer.name, channel);
            let text = Text::new_or_none(name.as_str()).ok_or_else(|| {
                ImageError::BadFrame(format!("`{name}` is not a valid EXR channel name"))
            })?;
            let samples = layer.data.iter().skip(c).step_by(stride).copied().collect();
            channels.push(AnyChannel::new(text, FlatSamples::F32(samples)));
        }
    }
    let mut seen = std::collections::HashSet::new();
    if let Some(dup) = channels.iter().find(|c| !seen.insert(c.name.to_string())) {
        return Err(ImageError::BadFrame(format!(
            "channel `{}` appears twice",
            dup.name
        )));
    }
    let attributes = LayerAttributes {
        software_name: Text::new_or_none("soltex"),
        ..LayerAttributes::default()
    };
    let layer = Layer::new(
        size,
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels),
    );
    let mut bytes = Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| ImageError::Encode {
            format: "EXR",
            message: e.to_string(),
        })?;
    Ok(bytes.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use soltex_raster::Layer as FrameLayer;

    fn frame_with_layers() -> Frame {
        let (w, h) = (7u32, 5u32);
        let n = (w * h) as usize;
        let mut f = Frame::filled(w, h, glam::Vec3::new(0.5, 0.5, 1.0));
        for (i, p) in f.rgba.iter_mut().enumerate().skip(3).step_by(4) {
            *p = [i as f32 * 0.1, 2.5, -0.25, 1.0];
        }
        f.layers.push(FrameLayer {
            name: "depth",
            channels: &["Z"],
            data: (0..n).map(|i| 100.0 + i as f32).collect(),
        });
        f.layers.push(FrameLayer {
            name: "normal",
            channels: &["X", "Y", "Z"],
            data: (0..n * 3).map(|i| i as f32 * -0.5).collect(),
        });
        f
    }

    fn read_back(bytes: &[u8]) -> exr::image::FlatImage {
        read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .all_layers()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .unwrap()
    }

    fn channel(img: &exr::image::FlatImage, name: &str) -> Vec<f32> {
        let ch = img.layer_data[0]
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap_or_else(|| panic!("no channel {name}"));
        match &ch.sample_data {
            FlatSamples::F32(v) => v.clone(),
            other => panic!("{name} is not f32: {other:?}"),
        }
    }

    #[test]
    fn exr_round_trip_with_layers_and_zip() {
        let f = frame_with_layers();
        let bytes = encode_exr(&f).unwrap();
        let img = read_back(&bytes);
        assert_eq!(img.layer_data.len(), 1);
        let layer = &img.layer_data[0];
        assert_eq!(layer.size, Vec2(7, 5));
        assert_eq!(layer.encoding.compression, Compression::ZIP16);
        let names: Vec<String> = layer
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        for want in [
            "R", "G", "B", "A", "depth.Z", "normal.X", "normal.Y", "normal.Z",
        ] {
            assert!(
                names.iter().any(|n| n == want),
                "{want} missing from {names:?}"
            );
        }
        for (c, name) in ["R", "G", "B", "A"].into_iter().enumerate() {
            let got = channel(&img, name);
            let want: Vec<f32> = f.rgba.iter().map(|p| p[c]).collect();
            assert_eq!(got, want, "{name}");
        }
        assert_eq!(channel(&img, "depth.Z"), f.layers[0].data);
        let nz: Vec<f32> = f.layers[1]
            .data
            .iter()
            .skip(2)
            .step_by(3)
            .copied()
            .collect();
        assert_eq!(channel(&img, "normal.Z"), nz);
        // Background pixel stays the linear colour with coverage 0.
        assert_eq!(channel(&img, "B")[0], 1.0);
        assert_eq!(channel(&img, "A")[0], 0.0);
        assert_eq!(bytes, encode_exr(&f).unwrap(), "deterministic bytes");
    }

    #[test]
    fn exr_rejects_bad_layers() {
        let mut f = frame_with_layers();
        f.layers[1].data.pop();
        assert!(matches!(encode_exr(&f), Err(ImageError::BadFrame(_))));
        let mut f = frame_with_layers();
        let dup = f.layers[0].clone();
        f.layers.push(dup);
        assert!(matches!(encode_exr(&f), Err(ImageError::BadFrame(_))));
    }
}
