//! Bad input to the detector node, in-process: a model without class names (or with other
//! classes) fails the start with a message naming what is missing; colour frames of another
//! size than the model's (1280×720, 424×240) are letterboxed and detected, not refused; depth
//! with holes (zeros, as the D435 delivers it) is taken as it is.

use std::path::{Path, PathBuf};

use camera::Intrinsics;
use detector::node::{DetectorNode, Params};
use interfaces::sensor_msgs::msg::Image;
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::msg::StrawberryDetectionArray;
use node_runtime::harness::{Harness, TopicMessage, read_bag};

const COLOUR: &str = "/camera/camera/color/image_raw";
const DEPTH: &str = "/camera/camera/aligned_depth_to_color/image_raw";
const INFO: &str = "/camera/camera/color/camera_info";

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn deployed() -> PathBuf {
    repo().join("models/detector/strawberry_rgbd.onnx")
}

fn params(model: &Path) -> Params {
    Params {
        model: model.display().to_string(),
        ..Params::default()
    }
}

// --- a model's metadata, rewritten: ModelProto's top-level fields are varints or
// length-delimited; metadata_props is field 14, each a StringStringEntryProto {1: key, 2: value}.

fn varint(bytes: &[u8], at: &mut usize) -> u64 {
    let (mut v, mut shift) = (0u64, 0);
    loop {
        let b = bytes[*at];
        *at += 1;
        v |= ((b & 0x7f) as u64) << shift;
        if b & 0x80 == 0 {
            return v;
        }
        shift += 7;
    }
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn put_field(out: &mut Vec<u8>, field: u64, body: &[u8]) {
    put_varint(out, field << 3 | 2);
    put_varint(out, body.len() as u64);
    out.extend_from_slice(body);
}

/// The model with its metadata replaced by `names` (none when `None`).
fn with_names(model: &[u8], names: Option<&str>) -> Vec<u8> {
    let mut out = Vec::with_capacity(model.len());
    let mut at = 0;
    while at < model.len() {
        let start = at;
        let tag = varint(model, &mut at);
        match tag & 7 {
            0 => {
                varint(model, &mut at);
            }
            2 => {
                let len = varint(model, &mut at) as usize;
                at += len;
            }
            other => panic!("unexpected wire type {other} in ModelProto"),
        }
        if tag >> 3 != 14 {
            out.extend_from_slice(&model[start..at]);
        }
    }
    if let Some(names) = names {
        let mut entry = Vec::new();
        put_field(&mut entry, 1, b"names");
        put_field(&mut entry, 2, names.as_bytes());
        put_field(&mut out, 14, &entry);
    }
    out
}

#[test]
fn a_model_without_class_names_or_with_other_classes_fails_the_start() {
    let model = std::fs::read(deployed()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The rewriter keeps the model: with the same names it loads as the original.
    let same = dir.path().join("same.onnx");
    std::fs::write(
        &same,
        with_names(&model, Some("{0: 'ripe', 1: 'unripe', 2: 'affected'}")),
    )
    .unwrap();
    DetectorNode::new(params(&same)).expect("the rewritten model loads");

    let unnamed = dir.path().join("unnamed.onnx");
    std::fs::write(&unnamed, with_names(&model, None)).unwrap();
    let err = format!("{:#}", DetectorNode::new(params(&unnamed)).err().unwrap());
    assert!(
        err.contains("unnamed.onnx") && err.contains("no class names"),
        "{err}"
    );

    let swapped = dir.path().join("swapped.onnx");
    std::fs::write(
        &swapped,
        with_names(&model, Some("{0: 'unripe', 1: 'ripe', 2: 'affected'}")),
    )
    .unwrap();
    let err = format!("{:#}", DetectorNode::new(params(&swapped)).err().unwrap());
    assert!(
        err.contains("swapped.onnx") && err.contains("[\"unripe\", \"ripe\", \"affected\"]"),
        "{err}"
    );
}

/// The first colour and depth frame of bags/ripe_near (3 ripe berries) and the intrinsics.
fn first_frame() -> (Image, Image, Intrinsics) {
    let bag = read_bag(&repo().join("bags/ripe_near")).unwrap();
    let take = |topic: &str| -> &TopicMessage { bag.iter().find(|m| m.topic == topic).unwrap() };
    let colour: Image = interfaces::cdr::from_bytes(&take(COLOUR).cdr).unwrap();
    let depth: Image = interfaces::cdr::from_bytes(&take(DEPTH).cdr).unwrap();
    let info = interfaces::cdr::from_bytes(&take(INFO).cdr).unwrap();
    (colour, depth, Intrinsics::from_camera_info(&info).unwrap())
}

/// The frame scaled by `scale` and padded (grey colour, no depth) to `width`×`height`, with
/// its intrinsics: another camera mode of the same scene.
fn resized(
    (colour, depth, k): &(Image, Image, Intrinsics),
    scale: f64,
    (width, height): (u32, u32),
) -> (Image, Image, Intrinsics) {
    let rgb = image::RgbImage::from_raw(colour.width, colour.height, colour.data.clone()).unwrap();
    let (sw, sh) = (
        (colour.width as f64 * scale) as u32,
        (colour.height as f64 * scale) as u32,
    );
    let scaled = image::imageops::resize(&rgb, sw, sh, image::imageops::FilterType::Triangle);
    let (left, top) = ((width - sw) / 2, (height - sh) / 2);
    let mut out = image::RgbImage::from_pixel(width, height, image::Rgb([128, 128, 128]));
    image::imageops::overlay(&mut out, &scaled, left as i64, top as i64);
    let mm: Vec<u16> = depth
        .data
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect();
    let mut depth_m = vec![0.0f32; (width * height) as usize];
    for y in 0..sh {
        for x in 0..sw {
            let sx = ((x as f64 / scale) as u32).min(depth.width - 1);
            let sy = ((y as f64 / scale) as u32).min(depth.height - 1);
            let v = mm[(sy * depth.width + sx) as usize];
            depth_m[((y + top) * width + x + left) as usize] = v as f32 / 1000.0;
        }
    }
    let header = colour.header.clone();
    let k = Intrinsics {
        width,
        height,
        fx: k.fx * scale,
        fy: k.fy * scale,
        cx: k.cx * scale + left as f64,
        cy: k.cy * scale + top as f64,
    };
    (
        camera::rgb8_image(header.clone(), width, height, out.into_raw()).unwrap(),
        camera::depth_16uc1_mm(header, width, height, &depth_m, 0.0, 65.0).unwrap(),
        k,
    )
}

/// Detections of one frame through the component.
fn detect(colour: &Image, depth: &Image, k: &Intrinsics) -> StrawberryDetectionArray {
    let mut h = Harness::new(DetectorNode::new(params(&deployed())).unwrap(), 0);
    let info = k.camera_info(Header {
        stamp: colour.header.stamp.clone(),
        frame_id: colour.header.frame_id.clone(),
    });
    h.feed_message(INFO, 1, &info);
    h.feed_message(DEPTH, 2, depth);
    h.feed_message(COLOUR, 3, colour);
    let out = h.take_outputs();
    let m = out
        .iter()
        .find(|m| m.topic == "/strawberry/detections")
        .expect("detections published");
    interfaces::cdr::from_bytes(&m.cdr).unwrap()
}

#[test]
fn frames_of_other_sizes_are_letterboxed_and_detected() {
    let frame = first_frame();
    let at_vga = detect(&frame.0, &frame.1, &frame.2);
    assert_eq!(at_vga.detections.len(), 3);
    for (scale, size) in [(1.5, (1280, 720)), (0.5, (424, 240))] {
        let (c, d, k) = resized(&frame, scale, size);
        let found = detect(&c, &d, &k);
        assert_eq!(
            (found.image_width, found.image_height),
            size,
            "the detections say the image's size"
        );
        assert_eq!(
            found.detections.len(),
            3,
            "{size:?}: {:?}",
            found.detections.iter().map(|d| d.score).collect::<Vec<_>>()
        );
        for det in &found.detections {
            let b = &det.bbox;
            assert!(b.x_offset + b.width <= size.0 && b.y_offset + b.height <= size.1);
            // The same berries: centroids within 2 cm of the VGA frame's.
            let nearest = at_vga
                .detections
                .iter()
                .map(|v| {
                    let (p, q) = (&v.centroid, &det.centroid);
                    ((p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)).sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.02, "{size:?}: centroid {nearest:.3} m away");
        }
    }
}

#[test]
fn depth_with_holes_is_taken_as_the_d435_gives_it() {
    let (colour, depth, k) = first_frame();
    let at_vga = detect(&colour, &depth, &k);
    // Zero (no return) over the left half of the frame and every third row.
    let mut holed = depth.clone();
    for y in 0..holed.height as usize {
        for x in 0..holed.width as usize {
            if x < holed.width as usize / 2 || y % 3 == 0 {
                let i = (y * holed.width as usize + x) * 2;
                holed.data[i] = 0;
                holed.data[i + 1] = 0;
            }
        }
    }
    let found = detect(&colour, &holed, &k);
    assert!(
        !found.detections.is_empty() && found.detections.len() <= at_vga.detections.len() + 1,
        "{} detections with holes, {} without",
        found.detections.len(),
        at_vga.detections.len()
    );
}
