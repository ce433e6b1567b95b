//! What both servo test binaries play: the camera's view of one berry, and its widest region.

use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::{Point, PointStamped};
use interfaces::sensor_msgs::msg::{CameraInfo, Image};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::msg::WidestRegion;

/// A valid ripe berry's widest region at `p` (base_link), as widest_region publishes it.
pub fn widest_region(track_id: i32, p: [f64; 3], stamp: &Time) -> WidestRegion {
    WidestRegion {
        track_id,
        class_id: 0,
        valid: true,
        point_base: PointStamped {
            header: Header {
                stamp: stamp.clone(),
                frame_id: "base_link".into(),
            },
            point: Point {
                x: p[0],
                y: p[1],
                z: p[2],
            },
        },
        ..Default::default()
    }
}

/// A small colour image (the model's 96 px view fits in it): a red disc (the berry) on green,
/// its centre `shift_px` right of (160, 150); and its camera_info.
pub fn berry_view(stamp: Time, shift_px: f64) -> (Image, CameraInfo) {
    let (w, h) = (320u32, 240u32);
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f64 - 160.0 - shift_px, y as f64 - 150.0);
            let berry = dx * dx + dy * dy < 60.0 * 60.0;
            data.extend(if berry {
                [200u8, 30, 40]
            } else {
                [40u8, 120, 50]
            });
        }
    }
    let header = Header {
        stamp,
        frame_id: "camera_color_optical_frame".into(),
    };
    let image = Image {
        header: header.clone(),
        height: h,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: w * 3,
        data,
    };
    let info = CameraInfo {
        header,
        width: w,
        height: h,
        k: [300.0, 0.0, 160.0, 0.0, 300.0, 120.0, 0.0, 0.0, 1.0],
        ..Default::default()
    };
    (image, info)
}
