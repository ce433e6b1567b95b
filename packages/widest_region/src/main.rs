//! `widest_region`: subscribes the detector's `/strawberry/detections`, the colour image and
//! aligned depth it was computed on (matched by stamp), camera_info and TF; publishes
//! `/strawberry/widest_regions` (strawberry_interfaces/msg/WidestRegionArray: pixel, camera-
//! frame point and `base_link` point per berry, or the reason it has none) and markers.

use std::time::{Duration, Instant};

use anyhow::Context;
use camera::{Intrinsics, Pixels, decode_image};
use detector::sync::{FrameHistory, Pairing};
use interfaces::geometry_msgs::msg::{Point, Pose, Quaternion, Vector3};
use interfaces::sensor_msgs::msg::{CameraInfo, Image};
use interfaces::std_msgs::msg::{ColorRGBA, Header};
use interfaces::strawberry_interfaces::msg::{
    StrawberryDetectionArray, WidestRegion, WidestRegionArray,
};
use interfaces::tf2_msgs::msg::TFMessage;
use interfaces::visualization_msgs::msg::{Marker, MarkerArray};
use node_runtime::image_transport::ImageStream;
use node_runtime::{Node, NodeParams, QosClass};
use serde::{Deserialize, Serialize};
use servoing::{Tracker, TrackerConfig};
use transforms::TfBuffer;
use widest_region::{Method, Regressor, lift, widest_pixels};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// `contour_max` (thesis §4.4.1) or `regressor` (§4.4.2).
    method: Method,
    /// ONNX regressor (used when method = regressor).
    model: String,
    /// Frame of `point_base`.
    target_frame: String,
    detections_topic: String,
    color_topic: String,
    depth_topic: String,
    camera_info_topic: String,
    /// Largest stamp difference between detections and the images of the same capture.
    sync_tolerance_ms: f64,
    /// When the colour or depth frame of the detections' capture was lost (best-effort
    /// images on a lossy network), the nearest frame within this may stand in for it...
    sync_window_ms: f64,
    /// ...if the camera moved less than this between the two stamps (TF, in target_frame;
    /// a point 0.3 m in front of the camera), so a stand-in never misplaces a berry.
    max_camera_motion_m: f64,
    /// Also take `<color_topic>/compressed` and `<depth_topic>/compressedDepth` for the
    /// captures whose raw frame was lost (a JPEG is one datagram, a raw frame ~15).
    compressed_fallback: bool,
    publish_markers: bool,
    /// Track ids in `target_frame` (which must not move with the camera): largest jump of a
    /// berry between sightings (m) and how long an unseen track lives (s).
    track_gate: f64,
    track_timeout: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            method: Method::Regressor,
            model: "models/widest_region/widest_region.onnx".into(),
            target_frame: "base_link".into(),
            detections_topic: "/strawberry/detections".into(),
            color_topic: "/camera/camera/color/image_raw".into(),
            depth_topic: "/camera/camera/aligned_depth_to_color/image_raw".into(),
            camera_info_topic: "/camera/camera/color/camera_info".into(),
            sync_tolerance_ms: 5.0,
            sync_window_ms: 500.0,
            max_camera_motion_m: 0.002,
            compressed_fallback: true,
            publish_markers: true,
            track_gate: TrackerConfig::default().gate,
            track_timeout: TrackerConfig::default().timeout,
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        if !(self.sync_tolerance_ms >= 0.0 && self.sync_window_ms >= self.sync_tolerance_ms) {
            return Err(
                "sync_tolerance_ms must be >= 0 and sync_window_ms >= sync_tolerance_ms".into(),
            );
        }
        if !(self.max_camera_motion_m >= 0.0 && self.max_camera_motion_m.is_finite()) {
            return Err("max_camera_motion_m must be a finite number >= 0".into());
        }
        self.tracker_config()
            .validate()
            .map_err(|e| e.to_string())?;
        Ok(())
    }
    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            (
                "method",
                "contour_max (mask contour) or regressor (learned, on the expanded-box crop)",
            ),
            (
                "model",
                "ONNX regressor: crop [N,3,224,224] RGB 0-1 -> widest [N,2] normalised",
            ),
            (
                "target_frame",
                "frame of point_base, looked up in TF at the image stamp",
            ),
            (
                "sync_window_ms",
                "a lost colour or depth frame may be stood in for by the nearest within this, if the camera was still",
            ),
            (
                "max_camera_motion_m",
                "largest camera motion (TF) between the detections' stamp and a stand-in frame's",
            ),
        ]
    }
    fn read_only() -> &'static [&'static str] {
        &[
            "model",
            "detections_topic",
            "color_topic",
            "depth_topic",
            "camera_info_topic",
            "compressed_fallback",
        ]
    }
}

impl Params {
    fn pairing(&self) -> Pairing {
        Pairing {
            tolerance_ns: (self.sync_tolerance_ms * 1e6) as i64,
            window_ns: (self.sync_window_ms * 1e6) as i64,
        }
    }

    fn tracker_config(&self) -> TrackerConfig {
        TrackerConfig {
            gate: self.track_gate,
            timeout: self.track_timeout,
        }
    }
}

/// Track ids for the valid regions (their `point_base`), -1 for the rest.
fn assign_tracks(tracker: &mut Tracker, msg: &mut WidestRegionArray) {
    let positions: Vec<Option<[f64; 3]>> = msg
        .regions
        .iter()
        .map(|r| {
            r.valid.then_some([
                r.point_base.point.x,
                r.point_base.point.y,
                r.point_base.point.z,
            ])
        })
        .collect();
    let t = stamp_ns(&msg.header) as f64 * 1e-9;
    for (r, id) in msg.regions.iter_mut().zip(tracker.update(t, &positions)) {
        r.track_id = id;
    }
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

/// Frames kept per stream so detections (which arrive later) find the images they came from:
/// a second at 30 Hz.
const FRAMES_KEPT: usize = 30;

fn main() -> anyhow::Result<()> {
    let mut node =
        Node::<Params>::init("widest_region").context("starting the widest_region node")?;
    let params = node.params().get();
    let mut regressor = match params.method {
        Method::Regressor => Some(Regressor::load(&params.model).with_context(|| {
            format!("loading the regressor (parameter model = {})", params.model)
        })?),
        Method::ContourMax => None,
    };
    let detections_sub = node
        .subscription::<StrawberryDetectionArray>(&params.detections_topic, QosClass::Reliable)?;
    let (mut color_stream, mut depth_stream) = ImageStream::colour_and_depth(
        &mut node,
        &params.color_topic,
        &params.depth_topic,
        params.compressed_fallback,
    )?;
    let info_sub =
        node.subscription::<CameraInfo>(&params.camera_info_topic, QosClass::Reliable)?;
    let tf_sub = node.subscription::<TFMessage>("/tf", QosClass::Tf)?;
    let tf_static_sub = node.subscription::<TFMessage>("/tf_static", QosClass::Latched)?;
    let regions_pub =
        node.publisher::<WidestRegionArray>("/strawberry/widest_regions", QosClass::Reliable)?;
    let markers_pub =
        node.publisher::<MarkerArray>("/strawberry/widest_regions/markers", QosClass::Reliable)?;

    let mut colors: FrameHistory<Image> = FrameHistory::new(FRAMES_KEPT);
    let mut depths: FrameHistory<Image> = FrameHistory::new(FRAMES_KEPT);
    let mut intrinsics: Option<Intrinsics> = None;
    let mut tf = TfBuffer::new(10.0, 0.2);
    let mut tracker_config = params.tracker_config();
    let mut tracker = Tracker::new(tracker_config.clone()).context("tracker parameters")?;
    let mut last_report = Instant::now();
    let (mut published, mut skipped, mut stand_ins) = (0u64, 0u64, 0u64);
    while node.ok() {
        let mut idle = true;
        let params = node.params().get();
        let method = params.method;
        if method == Method::Regressor && regressor.is_none() {
            match Regressor::load(&params.model) {
                Ok(r) => regressor = Some(r),
                Err(e) => tracing::warn!("method regressor: {e}; using contour_max until it loads"),
            }
        }
        while let Ok(Some((m, _))) = tf_static_sub.take() {
            tf.insert_all(&m.transforms, true);
            idle = false;
        }
        while let Ok(Some((m, _))) = tf_sub.take() {
            tf.insert_all(&m.transforms, false);
            idle = false;
        }
        loop {
            match info_sub.take() {
                Ok(Some((info, _))) => {
                    intrinsics = Intrinsics::from_camera_info(&info);
                    if intrinsics.is_none() {
                        tracing::warn!("camera_info with an unusable K or size; ignored");
                    }
                }
                Ok(None) => break,
                Err(e) => tracing::warn!("undecodable camera_info: {e:?}"),
            }
        }
        let new_colors = color_stream.take(&mut skipped);
        let new_depths = depth_stream.take(&mut skipped);
        for img in new_colors {
            colors.push(stamp_ns(&img.header), img);
        }
        for img in new_depths {
            depths.push(stamp_ns(&img.header), img);
        }
        loop {
            let detections = match detections_sub.take() {
                Ok(Some((d, _))) => d,
                Ok(None) => break,
                Err(e) => {
                    skipped += 1;
                    tracing::warn!("undecodable detections message: {e:?}");
                    continue;
                }
            };
            idle = false;
            let pairing = params.pairing();
            let stamp = stamp_ns(&detections.header);
            let camera_frame = detections.header.frame_id.clone();
            let still = detector::sync::camera_still(
                &tf,
                &params.target_frame,
                &camera_frame,
                stamp,
                params.max_camera_motion_m,
            );
            let color_candidates: Vec<&Image> = pairing
                .candidates(stamp, colors.iter(), still)
                .into_iter()
                .map(|(_, i)| i)
                .collect();
            let depth_candidates: Vec<&Image> = pairing
                .candidates(stamp, depths.iter(), still)
                .into_iter()
                .map(|(_, i)| i)
                .collect();
            let effective = if method == Method::Regressor && regressor.is_some() {
                Method::Regressor
            } else {
                Method::ContourMax
            };
            let (mut msg, stood_in) = regions(
                &detections,
                effective,
                regressor.as_mut(),
                &color_candidates,
                &depth_candidates,
                intrinsics.as_ref(),
                &tf,
                &params,
            );
            stand_ins += stood_in as u64;
            let wanted = params.tracker_config();
            if tracker_config != wanted {
                tracker_config = wanted;
                tracker = Tracker::new(tracker_config.clone()).expect("validated parameters");
            }
            assign_tracks(&mut tracker, &mut msg);
            if params.publish_markers {
                let _ = markers_pub.publish(markers(&msg));
            }
            if let Err(e) = regions_pub.publish(msg) {
                tracing::warn!("publishing widest regions: {e:?}");
            }
            published += 1;
        }
        if last_report.elapsed() > Duration::from_secs(10) {
            tracing::info!(
                "{published} widest-region sets published ({stand_ins} with a neighbouring frame standing in for a lost one; colour raw/compressed {:?}, depth {:?}), {skipped} inputs skipped",
                color_stream.delivered(),
                depth_stream.delivered()
            );
            last_report = Instant::now();
        }
        if idle {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    Ok(())
}

/// The first candidate (best first) that decodes to what `usable` wants; the warnings of
/// those that did not.
fn first_usable<T>(
    candidates: &[&Image],
    mut usable: impl FnMut(&Image) -> Result<T, String>,
) -> (Option<(usize, T)>, Vec<String>) {
    let mut problems = Vec::new();
    for (i, img) in candidates.iter().enumerate() {
        match usable(img) {
            Ok(t) => return (Some((i, t)), problems),
            Err(e) => problems.push(e),
        }
    }
    (None, problems)
}

/// The regions of one detections message; also whether a neighbouring frame stood in for a
/// lost colour or depth frame.
#[allow(clippy::too_many_arguments)]
fn regions(
    detections: &StrawberryDetectionArray,
    method: Method,
    regressor: Option<&mut Regressor>,
    colors: &[&Image],
    depths: &[&Image],
    intrinsics: Option<&Intrinsics>,
    tf: &TfBuffer,
    params: &Params,
) -> (WidestRegionArray, bool) {
    let target_frame = params.target_frame.as_str();
    let header = detections.header.clone();
    let stamp = stamp_ns(&header);
    let berries: Vec<(vision::Mask, [f64; 4])> = detections
        .detections
        .iter()
        .map(|d| {
            let mask = detector::output::masks_of(d).unwrap_or_else(vision::Mask::empty);
            let b = &d.bbox;
            (
                mask,
                [
                    b.x_offset as f64,
                    b.y_offset as f64,
                    b.width as f64,
                    b.height as f64,
                ],
            )
        })
        .collect();
    let same_capture =
        |img: &Image| (stamp_ns(&img.header) - stamp).abs() <= params.pairing().tolerance_ns;
    let mut stood_in = false;
    let (rgb, colour_problems) = first_usable(colors, |c| {
        let decoded = decode_image(c).map_err(|e| format!("colour image: {e}"))?;
        let rgb = match decoded.pixels {
            Pixels::Rgb8(rgb) => image::RgbImage::from_raw(decoded.width, decoded.height, rgb),
            Pixels::Mono8(m) => image::RgbImage::from_raw(
                decoded.width,
                decoded.height,
                m.iter().flat_map(|&v| [v, v, v]).collect(),
            ),
            Pixels::DepthM(_) => None,
        };
        rgb.ok_or_else(|| format!("colour topic carries {}", c.encoding))
    });
    for problem in &colour_problems {
        tracing::warn!("{problem}");
    }
    if let Some((i, _)) = &rgb {
        stood_in |= !same_capture(colors[*i]);
    }
    let rgb = rgb.map(|(_, img)| img);
    // Without the colour frame the regressor cannot run; ContourMax still can.
    let method = if method == Method::Regressor && rgb.is_none() {
        tracing::warn!(
            "no usable colour frame within {} ms of the detections' stamp with the camera still; using contour_max for this set",
            params.sync_window_ms
        );
        Method::ContourMax
    } else {
        method
    };
    let pixels = match widest_pixels(method, regressor, rgb.as_ref(), &berries) {
        Ok(p) => p,
        Err(e) => {
            tracing::warn!("widest region: {e}");
            vec![None; berries.len()]
        }
    };
    let (depth, depth_problems) = first_usable(depths, |d| {
        let decoded = decode_image(d).map_err(|e| format!("depth image: {e}"))?;
        match decoded.pixels {
            Pixels::DepthM(m) => Ok(m),
            _ => Err(format!(
                "depth encoding {} is not 16UC1 or 32FC1",
                d.encoding
            )),
        }
    });
    let depth_m: Result<Vec<f32>, String> = match depth {
        Some((i, m)) => {
            stood_in |= !same_capture(depths[i]);
            Ok(m)
        }
        None if depth_problems.is_empty() => Err(format!(
            "depth: no depth frame within {} ms of the detections' stamp with the camera still (lost or late)",
            params.sync_window_ms
        )),
        None => Err(depth_problems.join("; ")),
    };
    let camera_to_target = tf
        .lookup(target_frame, &header.frame_id, stamp_ns(&header))
        .map_err(|e| e.to_string());
    let regions = detections
        .detections
        .iter()
        .zip(&pixels)
        .zip(&berries)
        .map(|((d, pixel), (mask, _))| {
            let mut r = WidestRegion {
                berry_id: d.id,
                track_id: d.track_id,
                class_id: d.class_id,
                method: match method {
                    Method::ContourMax => WidestRegion::METHOD_CONTOUR_MAX,
                    Method::Regressor => WidestRegion::METHOD_REGRESSOR,
                },
                ..Default::default()
            };
            r.point_base.header = Header {
                stamp: header.stamp.clone(),
                frame_id: target_frame.to_string(),
            };
            let Some(uv) = pixel else {
                r.invalid_reason = "empty mask".into();
                return r;
            };
            (r.u, r.v) = (uv[0] as f32, uv[1] as f32);
            let k = match intrinsics {
                Some(k) => k,
                None => {
                    r.invalid_reason = "no camera_info received".into();
                    return r;
                }
            };
            let depth = match &depth_m {
                Ok(m) => m,
                Err(e) => {
                    r.invalid_reason = e.clone();
                    return r;
                }
            };
            let p = match lift(*uv, depth, k, Some(mask)) {
                Ok(p) => p,
                Err(e) => {
                    r.invalid_reason = e.into();
                    return r;
                }
            };
            r.point_camera = Point {
                x: p[0],
                y: p[1],
                z: p[2],
            };
            match &camera_to_target {
                Ok(t) => {
                    let q = t * nalgebra::Point3::new(p[0], p[1], p[2]);
                    r.point_base.point = Point {
                        x: q.x,
                        y: q.y,
                        z: q.z,
                    };
                    r.valid = true;
                }
                Err(e) => r.invalid_reason = format!("TF: {e}"),
            }
            r
        })
        .collect();
    (WidestRegionArray { header, regions }, stood_in)
}

fn markers(msg: &WidestRegionArray) -> MarkerArray {
    let mut markers = vec![Marker {
        header: msg.header.clone(),
        ns: "widest_regions".into(),
        action: Marker::DELETEALL,
        ..Default::default()
    }];
    for (i, r) in msg.regions.iter().enumerate().filter(|(_, r)| r.valid) {
        markers.push(Marker {
            header: r.point_base.header.clone(),
            ns: "widest_regions".into(),
            id: i as i32,
            r#type: Marker::SPHERE,
            action: Marker::ADD,
            pose: Pose {
                position: r.point_base.point.clone(),
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
            scale: Vector3 {
                x: 0.01,
                y: 0.01,
                z: 0.01,
            },
            color: ColorRGBA {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            },
            ..Default::default()
        });
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(sec: i32, points: &[Option<[f64; 3]>]) -> WidestRegionArray {
        WidestRegionArray {
            header: Header {
                stamp: interfaces::builtin_interfaces::msg::Time { sec, nanosec: 0 },
                frame_id: "camera_color_optical_frame".into(),
            },
            regions: points
                .iter()
                .map(|p| {
                    let mut r = WidestRegion {
                        track_id: -1,
                        ..Default::default()
                    };
                    if let Some(p) = p {
                        r.valid = true;
                        r.point_base.point = Point {
                            x: p[0],
                            y: p[1],
                            z: p[2],
                        };
                    }
                    r
                })
                .collect(),
        }
    }

    #[test]
    fn valid_regions_keep_their_track_ids_across_sets() {
        let mut tracker = Tracker::new(TrackerConfig::default()).unwrap();
        let mut first = set(1, &[Some([0.6, 0.0, 0.9]), Some([0.6, 0.05, 0.9]), None]);
        assign_tracks(&mut tracker, &mut first);
        let ids: Vec<i32> = first.regions.iter().map(|r| r.track_id).collect();
        assert_eq!(ids, vec![0, 1, -1]);
        // The camera moved: the berries come in another order, a few mm from before.
        let mut second = set(2, &[Some([0.605, 0.05, 0.9]), Some([0.6, 0.002, 0.9])]);
        assign_tracks(&mut tracker, &mut second);
        let ids: Vec<i32> = second.regions.iter().map(|r| r.track_id).collect();
        assert_eq!(ids, vec![1, 0]);
    }
}
