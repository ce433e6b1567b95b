//! A frame to what realsense-ros 4.x publishes for it, and its static frames.
//!
//! Our sources hold depth already registered to colour (the sim renders it so; a bag records
//! `aligned_depth_to_color`), so every image, the depth and the point cloud are in
//! `<camera>_color_optical_frame`. With `align_depth.enable` the depth goes out as
//! `aligned_depth_to_color/image_raw`, as the wrapper names it; without, as
//! `depth/image_rect_raw`, still stamped with the colour optical frame because that is where
//! its pixels are (the wrapper's would be in the depth optical frame).

use camera::{CompressedDepthOptions, Intrinsics, check_layout};
use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::{Quaternion, Transform, TransformStamped, Vector3};
use interfaces::sensor_msgs::msg::{CameraInfo, CompressedImage, Image, PointCloud2, PointField};
use interfaces::std_msgs::msg::Header;
use interfaces::tf2_msgs::msg::TFMessage;

use crate::{Frame, FrameError};

/// The colour imager sits 15 mm to the left (+y) of the depth origin, `camera_link`
/// (D435 datasheet; the same nominal extrinsics as urdf/strawberry_robot.urdf).
pub const D435_COLOR_OFFSET_Y_M: f64 = 0.015;

/// `setRPY(-pi/2, 0, -pi/2)`: body frame (x forward, z up) to optical frame (z forward, y down).
pub const OPTICAL_ROTATION: [f64; 4] = [-0.5, 0.5, -0.5, 0.5];

/// What to build for each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Frame prefix, realsense-ros's `camera_name` (`camera` gives `camera_link`, ...).
    pub camera_name: String,
    pub color: bool,
    pub depth: bool,
    pub pointcloud: bool,
    /// image_transport `/compressed` and `/compressedDepth`.
    pub compressed: bool,
    pub jpeg_quality: u8,
    pub depth_compression: CompressedDepthOptions,
}

impl Options {
    pub fn color_optical_frame(&self) -> String {
        format!("{}_color_optical_frame", self.camera_name)
    }
}

/// Everything published for one frame; stamps are set at publication ([`FrameMessages::stamp`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMessages {
    pub color: Option<Image>,
    pub color_compressed: Option<CompressedImage>,
    pub depth: Option<Image>,
    pub depth_compressed: Option<CompressedImage>,
    /// `camera_info` of colour and of the depth registered to it (the same calibration).
    pub info: CameraInfo,
    pub points: Option<PointCloud2>,
}

/// A `16UC1` image from millimetres.
pub fn depth_image(
    header: Header,
    width: u32,
    height: u32,
    mm: &[u16],
) -> Result<Image, FrameError> {
    let mut data = Vec::with_capacity(mm.len() * 2);
    for d in mm {
        data.extend_from_slice(&d.to_le_bytes());
    }
    let image = Image {
        header,
        height,
        width,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: width.saturating_mul(2),
        data,
    };
    check_layout(&image)?;
    Ok(image)
}

/// Unordered `PointCloud2` of every pixel with depth (the wrapper's default
/// `pointcloud.ordered_pc: false`): `x y z` float32, plus `rgb` (float32 holding 0x00RRGGBB,
/// PCL's packing) when there is colour. Points in the optical frame of `info`.
pub fn point_cloud(
    header: Header,
    info: &CameraInfo,
    rgb: &[u8],
    depth_mm: &[u16],
) -> Result<PointCloud2, FrameError> {
    let k = Intrinsics::from_camera_info(info)
        .ok_or_else(|| FrameError::BadCameraInfo("degenerate K".into()))?;
    let with_rgb = !rgb.is_empty();
    let field = |name: &str, offset: u32| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    let mut fields = vec![field("x", 0), field("y", 4), field("z", 8)];
    if with_rgb {
        fields.push(field("rgb", 12));
    }
    let point_step: u32 = if with_rgb { 16 } else { 12 };
    let w = k.width as usize;
    let valid = depth_mm.iter().filter(|d| **d != 0).count();
    let mut data = Vec::with_capacity(valid * point_step as usize);
    for (i, &mm) in depth_mm.iter().enumerate() {
        if mm == 0 {
            continue;
        }
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        let p = k.deproject(u, v, f64::from(mm) * 1e-3);
        for c in p {
            data.extend_from_slice(&(c as f32).to_le_bytes());
        }
        if with_rgb {
            let packed = (u32::from(rgb[3 * i]) << 16)
                | (u32::from(rgb[3 * i + 1]) << 8)
                | u32::from(rgb[3 * i + 2]);
            data.extend_from_slice(&f32::from_bits(packed).to_le_bytes());
        }
    }
    Ok(PointCloud2 {
        header,
        height: 1,
        width: valid as u32,
        fields,
        is_bigendian: false,
        point_step,
        row_step: point_step * valid as u32,
        data,
        is_dense: true,
    })
}

impl FrameMessages {
    /// Build (and compress) everything for `frame`. Pure CPU work, done ahead of publication.
    pub fn build(frame: Frame, options: &Options) -> Result<FrameMessages, FrameError> {
        let header = Header {
            stamp: Time::default(),
            frame_id: options.color_optical_frame(),
        };
        let mut info = frame.info.clone();
        info.header = header.clone();
        let (w, h) = (frame.width, frame.height);
        let color = if options.color && !frame.rgb.is_empty() {
            Some(camera::rgb8_image(header.clone(), w, h, frame.rgb.clone())?)
        } else {
            None
        };
        let depth = if options.depth && !frame.depth_mm.is_empty() {
            Some(depth_image(header.clone(), w, h, &frame.depth_mm)?)
        } else {
            None
        };
        let (mut color_compressed, mut depth_compressed) = (None, None);
        if options.compressed {
            // JPEG and PNG side by side: together they are most of a frame's preparation time.
            let (jpeg, png) = std::thread::scope(|scope| {
                let jpeg = scope.spawn(|| {
                    color
                        .as_ref()
                        .map(|c| camera::compressed_jpeg(c, options.jpeg_quality))
                        .transpose()
                });
                let png = depth
                    .as_ref()
                    .map(|d| camera::compressed_depth_png_with(d, &options.depth_compression))
                    .transpose();
                (jpeg.join(), png)
            });
            color_compressed =
                jpeg.map_err(|_| FrameError::Image(camera::ImageError::EncoderPanicked("JPEG")))??;
            depth_compressed = png?;
        }
        let points = if options.pointcloud && depth.is_some() {
            Some(point_cloud(header, &info, &frame.rgb, &frame.depth_mm)?)
        } else {
            None
        };
        Ok(FrameMessages {
            color,
            color_compressed,
            depth,
            depth_compressed,
            info,
            points,
        })
    }

    /// Give every message of the frame the same stamp (colour and depth of one frame match).
    pub fn stamp(&mut self, stamp: &Time) {
        self.info.header.stamp = stamp.clone();
        let headers = [
            self.color.as_mut().map(|m| &mut m.header),
            self.color_compressed.as_mut().map(|m| &mut m.header),
            self.depth.as_mut().map(|m| &mut m.header),
            self.depth_compressed.as_mut().map(|m| &mut m.header),
            self.points.as_mut().map(|m| &mut m.header),
        ];
        for h in headers.into_iter().flatten() {
            h.stamp = stamp.clone();
        }
    }
}

fn transform(
    stamp: &Time,
    parent: String,
    child: String,
    t: [f64; 3],
    q: [f64; 4],
) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp: stamp.clone(),
            frame_id: parent,
        },
        child_frame_id: child,
        transform: Transform {
            translation: Vector3 {
                x: t[0],
                y: t[1],
                z: t[2],
            },
            rotation: Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        },
    }
}

/// `/tf_static` as realsense-ros 4.x publishes it for a D435 with colour and depth:
/// `<cam>_link -> <cam>_depth_frame -> <cam>_depth_optical_frame`,
/// `<cam>_link -> <cam>_color_frame -> <cam>_color_optical_frame`, and with `align_depth`
/// `<cam>_link -> <cam>_aligned_depth_to_color_frame -> <cam>_color_optical_frame`.
pub fn static_transforms(camera_name: &str, stamp: &Time, align_depth: bool) -> TFMessage {
    let f = |s: &str| format!("{camera_name}_{s}");
    let zero = [0.0; 3];
    let none = [0.0, 0.0, 0.0, 1.0];
    let color = [0.0, D435_COLOR_OFFSET_Y_M, 0.0];
    let mut transforms = vec![
        transform(stamp, f("link"), f("depth_frame"), zero, none),
        transform(
            stamp,
            f("depth_frame"),
            f("depth_optical_frame"),
            zero,
            OPTICAL_ROTATION,
        ),
        transform(stamp, f("link"), f("color_frame"), color, none),
        transform(
            stamp,
            f("color_frame"),
            f("color_optical_frame"),
            zero,
            OPTICAL_ROTATION,
        ),
    ];
    if align_depth {
        transforms.push(transform(
            stamp,
            f("link"),
            f("aligned_depth_to_color_frame"),
            color,
            none,
        ));
        transforms.push(transform(
            stamp,
            f("aligned_depth_to_color_frame"),
            f("color_optical_frame"),
            zero,
            OPTICAL_ROTATION,
        ));
    }
    TFMessage { transforms }
}
