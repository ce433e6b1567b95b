//! Sim state to ROS messages.

use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::Point;
use interfaces::sensor_msgs::msg::{
    CameraInfo, CompressedImage, Image, JointState, LaserScan, Range, RegionOfInterest,
};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::msg::{
    BerryGroundTruth, GroundTruthArray, SpectrometerReading,
};
use interfaces::tf2_msgs::msg::TFMessage;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3 as V3};
use rand::rngs::StdRng;
use robot_description::ARM_JOINTS;
use sim::Sim;
use sim::render::Frame;
use spectrometer::{Reading, SpectrometerGeometry};

use transforms::transform_stamped;

use crate::params::Params;

/// The sim's world frame, where odometry starts at the base's placement: `odom` drifts from
/// the world only as the base's wheel odometry does (/sim/ground_truth is the world's).
pub const WORLD_FRAME: &str = "odom";
pub const COLOR_FRAME: &str = "camera_color_optical_frame";
use camera::{D435_DEPTH_MAX_M as DEPTH_MAX_M, D435_DEPTH_MIN_M as DEPTH_MIN_M};

pub fn stamp(t: f64) -> Time {
    node_runtime::clock::from_nanos((t * 1e9).round() as i64)
}

fn header(stamp: &Time, frame: &str) -> Header {
    Header {
        stamp: stamp.clone(),
        frame_id: frame.to_owned(),
    }
}

use robot_description::pose_from_urdf as urdf_origin;

/// Every fixed joint of the URDF (robot_state_publisher's `/tf_static`).
pub fn static_transforms(sim: &Sim, t: f64) -> TFMessage {
    let stamp = stamp(t);
    let transforms = sim
        .description
        .urdf()
        .joints
        .iter()
        .filter(|j| matches!(j.joint_type, urdf_rs::JointType::Fixed))
        .map(|j| {
            transform_stamped(
                &stamp,
                &j.parent.link,
                &j.child.link,
                &urdf_origin(&j.origin),
            )
        })
        .collect();
    TFMessage { transforms }
}

/// The moving joints at the arm's current positions, and the base in the world.
pub fn transforms(sim: &Sim, odometry: &Isometry3<f64>, stamp: &Time) -> TFMessage {
    let q = sim.arm_positions();
    let mut transforms = vec![transform_stamped(
        stamp,
        WORLD_FRAME,
        "base_footprint",
        odometry,
    )];
    for joint in &sim.description.urdf().joints {
        let Some(i) = ARM_JOINTS.iter().position(|n| *n == joint.name) else {
            continue;
        };
        let a = &joint.axis.xyz;
        let axis = Unit::new_normalize(V3::new(a[0], a[1], a[2]));
        let motion = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, q[i]),
        );
        transforms.push(transform_stamped(
            stamp,
            &joint.parent.link,
            &joint.child.link,
            &(urdf_origin(&joint.origin) * motion),
        ));
    }
    TFMessage { transforms }
}

pub fn joint_state(sim: &Sim, stamp: &Time) -> JointState {
    JointState {
        header: header(stamp, ""),
        name: ARM_JOINTS.iter().map(|s| (*s).to_owned()).collect(),
        position: sim.arm_positions().to_vec(),
        velocity: sim.arm_velocities().to_vec(),
        effort: vec![],
    }
}

/// The reading, LRF_A as a LaserScan and LRF_B as a Range. The berry LRF_B lands on (if any)
/// gives the Brix the reading estimates, with noise that grows as accuracy falls.
pub fn spectrometer(
    sim: &Sim,
    reading: &Reading,
    stamp: &Time,
    rng: &mut StdRng,
) -> (SpectrometerReading, LaserScan, Range) {
    let geometry = SpectrometerGeometry::default();
    let target = sim.berry_under_beam(reading).map(|b| b.brix);
    let (brix, brix_std) = match target {
        Some(true_brix) => {
            let (v, s) = spectrometer::brix_reading(true_brix, reading.accuracy, rng);
            (v as f32, s as f32)
        }
        None => (f32::NAN, f32::NAN),
    };
    let msg = SpectrometerReading {
        header: header(stamp, "spectrometer_optical_frame"),
        accuracy: reading.accuracy as f32,
        sigma_a_cm: reading.sigma_a_cm as f32,
        mean_a_offset_cm: reading.mean_a_offset_cm as f32,
        range_b_offset_cm: reading.range_b_offset_cm as f32,
        centre_offset_cm: reading.centre_offset_cm as f32,
        penalty_cm: reading.penalty_cm as f32,
        target_distance: reading.target_distance as f32,
        lrf_a_mean: reading.lrf_a_mean as f32,
        lrf_a_std: reading.lrf_a_std as f32,
        lrf_a_centre: reading.lrf_a_centre as f32,
        lrf_a_min: reading.lrf_a_min as f32,
        lrf_a_max: reading.lrf_a_max as f32,
        lrf_a_beams: reading.lrf_a_beams,
        lrf_a_hits: reading.lrf_a_hits,
        lrf_b_range: reading.lrf_b_range as f32,
        lrf_b_hit: reading.lrf_b_hit,
        max_range: reading.max_range as f32,
        brix,
        brix_std,
    };
    // REP 117: no return reads +Inf on the range topics (Eq. 4-2 uses the maximum instead).
    let half = (geometry.strip_width / 2.0).atan2(geometry.target_distance) as f32;
    let n = reading.lrf_a_ranges.len().max(2);
    // Beams run from the strip's left (+y of lrf_a_link) to its right: angles go the other way.
    let ranges = reading
        .lrf_a_ranges
        .iter()
        .zip(&reading.lrf_a_hit)
        .rev()
        .map(|(r, hit)| if *hit { *r as f32 } else { f32::INFINITY })
        .collect();
    let scan = LaserScan {
        header: header(stamp, "lrf_a_link"),
        angle_min: -half,
        angle_max: half,
        angle_increment: 2.0 * half / (n - 1) as f32,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: 0.02,
        range_max: reading.max_range as f32,
        ranges,
        intensities: vec![],
    };
    let range = Range {
        header: header(stamp, "lrf_b_link"),
        radiation_type: Range::INFRARED,
        field_of_view: 0.005,
        min_range: 0.02,
        max_range: reading.max_range as f32,
        range: if reading.lrf_b_hit {
            reading.lrf_b_range as f32
        } else {
            f32::INFINITY
        },
        variance: 0.0,
    };
    (msg, scan, range)
}

/// The colour and depth images of one frame, for the image thread.
pub struct CameraJob {
    header: Header,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    /// Add the D435 noise of thesis Table 5.1.
    noise: bool,
    /// JPEG quality when the compressed topics are published.
    compressed: Option<u8>,
}

/// Ground truth and camera_info now (they need the sim); the images for [`images`] to add
/// noise to, build and encode.
pub fn camera_job(
    sim: &Sim,
    frame: Frame,
    stamp: &Time,
    intrinsics: &camera::Intrinsics,
    params: &Params,
) -> (GroundTruthArray, CameraInfo, CameraJob) {
    let h = header(stamp, COLOR_FRAME);
    let truth = ground_truth(sim, &frame, &h, intrinsics);
    let info = intrinsics.camera_info(h.clone());
    let job = CameraJob {
        header: h,
        width: frame.width as u32,
        height: frame.height as u32,
        rgb: frame.rgb,
        depth: frame.depth,
        noise: params.noise,
        compressed: params
            .publish_compressed
            .then_some(params.jpeg_quality as u8),
    };
    (truth, info, job)
}

/// One frame's images: raw colour and depth, and their image_transport copies when asked.
pub struct Images {
    pub color: Image,
    pub depth: Image,
    pub color_compressed: Option<CompressedImage>,
    pub depth_compressed: Option<CompressedImage>,
}

/// Sensor noise (thesis Table 5.1), image messages, JPEG and PNG: the costly part of a frame
/// (1.2 million Gaussian draws alone), on its own thread so that physics and the next render
/// go on meanwhile. `rng` is this thread's: frames come in order, so the noise is seeded.
pub fn images(job: CameraJob, rng: &mut StdRng) -> Option<Images> {
    let CameraJob {
        header: h,
        width: w,
        height: hgt,
        mut rgb,
        mut depth,
        noise,
        compressed,
    } = job;
    // Out of range reads as no return before the noise, so noise cannot make a reading.
    for d in depth.iter_mut() {
        if !(DEPTH_MIN_M..=DEPTH_MAX_M).contains(d) {
            *d = f32::NAN;
        }
    }
    if noise {
        camera::add_color_noise(&mut rgb, camera::THESIS_COLOR_NOISE_STD, rng);
        camera::add_depth_noise(&mut depth, &camera::DepthNoise::thesis_d435(), rng);
    }
    let color = camera::rgb8_image(h.clone(), w, hgt, rgb)
        .map_err(|e| tracing::error!("colour image: {e}"))
        .ok()?;
    let depth = camera::depth_16uc1_mm(h, w, hgt, &depth, DEPTH_MIN_M, DEPTH_MAX_M)
        .map_err(|e| tracing::error!("depth image: {e}"))
        .ok()?;
    let (mut color_compressed, mut depth_compressed) = (None, None);
    if let Some(quality) = compressed {
        color_compressed = camera::compressed_jpeg(&color, quality)
            .map_err(|e| tracing::warn!("JPEG: {e}"))
            .ok();
        depth_compressed = camera::compressed_depth_png(&depth)
            .map_err(|e| tracing::warn!("PNG depth: {e}"))
            .ok();
    }
    Some(Images {
        color,
        depth,
        color_compressed,
        depth_compressed,
    })
}

/// Per berry visible in `frame`: class, mask, widest region and true Brix.
pub fn ground_truth(
    sim: &Sim,
    frame: &Frame,
    header: &Header,
    intrinsics: &camera::Intrinsics,
) -> GroundTruthArray {
    let berry_of = sim.berry_of_geom();
    let w = frame.width;
    // Bounding boxes first, then masks cut to them.
    let mut boxes: std::collections::BTreeMap<u32, (usize, usize, usize, usize, u32)> =
        Default::default();
    for (i, g) in frame.geom.iter().enumerate() {
        let Some(Some(berry)) = (*g >= 0).then(|| berry_of.get(*g as usize).copied().flatten())
        else {
            continue;
        };
        let (x, y) = (i % w, i / w);
        let b = boxes.entry(berry).or_insert((x, y, x, y, 0));
        b.0 = b.0.min(x);
        b.1 = b.1.min(y);
        b.2 = b.2.max(x);
        b.3 = b.3.max(y);
        b.4 += 1;
    }
    let camera = sim.frame_pose(COLOR_FRAME).ok();
    let berries = boxes
        .into_iter()
        .filter_map(|(id, (x0, y0, x1, y1, pixels))| {
            let berry = sim.world.berries.iter().find(|b| b.id == id)?;
            let (bw, bh) = (x1 - x0 + 1, y1 - y0 + 1);
            let mut mask = vec![0u8; bw * bh];
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let g = frame.geom[y * w + x];
                    if g >= 0 && berry_of.get(g as usize).copied().flatten() == Some(id) {
                        mask[(y - y0) * bw + (x - x0)] = 255;
                    }
                }
            }
            let eye = camera.map(|c| c.translation.vector).unwrap_or_default();
            let widest = berry.widest_region([eye.x, eye.y, eye.z]);
            let (u, v) = camera
                .and_then(|c| {
                    let p = c.inverse() * Point3::new(widest[0], widest[1], widest[2]);
                    intrinsics.project_unclipped([p.x, p.y, p.z])
                })
                .unwrap_or((-1.0, -1.0));
            let centre = berry.widest_centre();
            Some(BerryGroundTruth {
                berry_id: id,
                class_id: berry.class as u8,
                bbox: RegionOfInterest {
                    x_offset: x0 as u32,
                    y_offset: y0 as u32,
                    height: bh as u32,
                    width: bw as u32,
                    do_rectify: false,
                },
                mask: Image {
                    header: header.clone(),
                    height: bh as u32,
                    width: bw as u32,
                    encoding: "mono8".into(),
                    is_bigendian: 0,
                    step: bw as u32,
                    data: mask,
                },
                visible_pixels: pixels,
                widest_region: Point {
                    x: widest[0],
                    y: widest[1],
                    z: widest[2],
                },
                centre: Point {
                    x: centre[0],
                    y: centre[1],
                    z: centre[2],
                },
                widest_u: u as f32,
                widest_v: v as f32,
                brix: berry.brix as f32,
            })
        })
        .collect();
    GroundTruthArray {
        header: header.clone(),
        world_seed: sim.world.seed,
        berries,
    }
}
