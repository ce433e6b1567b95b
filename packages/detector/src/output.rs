//! Detections as ROS messages, the annotated debug image and RViz markers.

use image::{Rgb, RgbImage};
use interfaces::geometry_msgs::msg::{Point, Pose, Quaternion, Vector3};
use interfaces::sensor_msgs::msg::{Image, RegionOfInterest};
use interfaces::std_msgs::msg::{ColorRGBA, Header};
use interfaces::strawberry_interfaces::msg::{StrawberryDetection, StrawberryDetectionArray};
use interfaces::visualization_msgs::msg::{Marker, MarkerArray};

use crate::Detection;

/// Overlay colour per class index: ripe red, unripe green, affected brown, then a palette.
pub fn class_color(class_id: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 6] = [
        [230, 40, 40],
        [60, 200, 60],
        [150, 100, 40],
        [60, 120, 230],
        [230, 200, 40],
        [200, 60, 200],
    ];
    PALETTE[class_id % PALETTE.len()]
}

/// The box-local mono8 mask of a detection (255 inside), as StrawberryDetection.msg carries it.
pub fn mask_image(header: &Header, d: &Detection) -> Image {
    let m = &d.instance.mask;
    Image {
        header: header.clone(),
        height: m.height,
        width: m.width,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: m.width,
        data: m.data.iter().map(|&b| b * 255).collect(),
    }
}

pub fn detection_array(
    header: &Header,
    width: u32,
    height: u32,
    model_name: &str,
    detections: &[Detection],
) -> StrawberryDetectionArray {
    StrawberryDetectionArray {
        header: header.clone(),
        image_width: width,
        image_height: height,
        model_name: model_name.to_string(),
        detections: detections
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let m = &d.instance.mask;
                let c = d.centroid.unwrap_or([0.0; 3]);
                StrawberryDetection {
                    id: i as u32,
                    track_id: -1,
                    class_id: d.instance.class_id.min(u8::MAX as usize) as u8,
                    class_name: d.class_name.clone(),
                    score: d.instance.score,
                    bbox: RegionOfInterest {
                        x_offset: m.x0,
                        y_offset: m.y0,
                        width: m.width,
                        height: m.height,
                        do_rectify: false,
                    },
                    mask: mask_image(header, d),
                    mask_area: m.area(),
                    centroid: Point {
                        x: c[0],
                        y: c[1],
                        z: c[2],
                    },
                    centroid_valid: d.centroid.is_some(),
                }
            })
            .collect(),
    }
}

/// Detections decoded back from a message (for the widest-region node and the bag tests).
pub fn masks_of(msg: &StrawberryDetection) -> Option<vision::Mask> {
    vision::Mask::from_box(
        msg.bbox.x_offset,
        msg.bbox.y_offset,
        msg.mask.width,
        msg.mask.height,
        &msg.mask.data,
    )
}

/// The colour image with each mask tinted in its class colour and its box outlined.
pub fn annotate(rgb: &RgbImage, detections: &[Detection]) -> RgbImage {
    let mut out = rgb.clone();
    for d in detections {
        let c = class_color(d.instance.class_id);
        for (x, y) in d.instance.mask.pixels() {
            if x < out.width() && y < out.height() {
                let p = out.get_pixel_mut(x, y);
                for (v, tint) in p.0.iter_mut().zip(c) {
                    *v = ((*v as u16 + tint as u16) / 2) as u8;
                }
            }
        }
        let b = d.instance.bbox;
        let rect = imageproc::rect::Rect::at(b[0] as i32, b[1] as i32)
            .of_size((b[2] as u32).max(1), (b[3] as u32).max(1));
        imageproc::drawing::draw_hollow_rect_mut(&mut out, rect, Rgb(c));
        // A score bar above the box: its length is the confidence.
        let len = (b[2] * d.instance.score as f64).round() as i32;
        if len > 0 && b[1] >= 3.0 {
            let bar =
                imageproc::rect::Rect::at(b[0] as i32, b[1] as i32 - 3).of_size(len as u32, 2);
            imageproc::drawing::draw_filled_rect_mut(&mut out, bar, Rgb(c));
        }
    }
    out
}

pub fn rgb_message(header: &Header, image: &RgbImage) -> Image {
    Image {
        header: header.clone(),
        height: image.height(),
        width: image.width(),
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: image.width() * 3,
        data: image.as_raw().clone(),
    }
}

/// A sphere at each valid centroid and its class name above it, replacing the last set.
pub fn markers(header: &Header, detections: &[Detection]) -> MarkerArray {
    let mut markers = vec![Marker {
        header: header.clone(),
        ns: "strawberries".into(),
        action: Marker::DELETEALL,
        ..Default::default()
    }];
    for (i, d) in detections.iter().enumerate() {
        let Some(c) = d.centroid else { continue };
        let rgb = class_color(d.instance.class_id);
        let color = ColorRGBA {
            r: rgb[0] as f32 / 255.0,
            g: rgb[1] as f32 / 255.0,
            b: rgb[2] as f32 / 255.0,
            a: 0.8,
        };
        let pose = |dy: f64| Pose {
            position: Point {
                x: c[0],
                y: c[1] + dy,
                z: c[2],
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        };
        markers.push(Marker {
            header: header.clone(),
            ns: "strawberries".into(),
            id: 2 * i as i32,
            r#type: Marker::SPHERE,
            action: Marker::ADD,
            pose: pose(0.0),
            scale: Vector3 {
                x: 0.03,
                y: 0.03,
                z: 0.03,
            },
            color: color.clone(),
            ..Default::default()
        });
        markers.push(Marker {
            header: header.clone(),
            ns: "strawberries".into(),
            id: 2 * i as i32 + 1,
            r#type: Marker::TEXT_VIEW_FACING,
            action: Marker::ADD,
            // Optical frame: y points down, so "above" is -y.
            pose: pose(-0.03),
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.015,
            },
            color,
            text: format!("{} {:.2}", d.class_name, d.instance.score),
            ..Default::default()
        });
    }
    MarkerArray { markers }
}
