//! The widest_region node's logic as a [`Component`]: the detector's detections, the colour
//! image and aligned depth they were computed on (each with its image_transport copy),
//! camera_info and TF in; widest regions (pixel, camera-frame point and `base_link` point
//! per berry, or the reason it has none) and their markers out. `main.rs` only wires it to
//! DDS; tests and bag replays run it in-process.

use std::time::Duration;

use anyhow::Context as _;
use camera::{Intrinsics, Pixels, decode_image};
use detector::camera_streams::{self, CameraInput, CameraStreams, CameraTopics, Capture};
use detector::sync::{FrameHistory, Pairing};
use interfaces::geometry_msgs::msg::{Point, Pose, Quaternion, Vector3};
use interfaces::sensor_msgs::msg::Image;
use interfaces::std_msgs::msg::{ColorRGBA, Header};
use interfaces::strawberry_interfaces::msg::{
    StrawberryDetectionArray, WidestRegion, WidestRegionArray,
};
use interfaces::visualization_msgs::msg::{Marker, MarkerArray};
use node_runtime::component::Every;
use node_runtime::{Component, Context, NodeParams, Output, Ports, QosClass};
use serde::{Deserialize, Serialize};
use servoing::{Tracker, TrackerConfig};
use transforms::TfBuffer;

use crate::{Method, Regressor, lift, widest_pixels};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// `contour_max` (thesis §4.4.1) or `regressor` (§4.4.2).
    pub method: Method,
    /// ONNX regressor (used when method = regressor).
    pub model: String,
    /// Frame of `point_base`.
    pub target_frame: String,
    pub detections_topic: String,
    pub color_topic: String,
    pub depth_topic: String,
    pub camera_info_topic: String,
    /// Largest stamp difference between detections and the images of the same capture.
    pub sync_tolerance_ms: f64,
    /// When the colour or depth frame of the detections' capture was lost (best-effort
    /// images on a lossy network), the nearest frame within this may stand in for it...
    pub sync_window_ms: f64,
    /// ...if the camera moved less than this between the two stamps (TF, in target_frame;
    /// a point 0.3 m in front of the camera), so a stand-in never misplaces a berry.
    pub max_camera_motion_m: f64,
    /// Also take `<color_topic>/compressed` and `<depth_topic>/compressedDepth` for the
    /// captures whose raw frame was lost (a JPEG is one datagram, a raw frame ~15).
    pub compressed_fallback: bool,
    pub publish_markers: bool,
    /// Track ids in `target_frame` (which must not move with the camera): largest jump of a
    /// berry between sightings (m) and how long an unseen track lives (s).
    pub track_gate: f64,
    pub track_timeout: f64,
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

/// One input message.
pub enum Input {
    Camera(CameraInput),
    Detections(StrawberryDetectionArray),
}

const REPORT_PERIOD: Duration = Duration::from_secs(10);
/// How often copies whose raw frame never came are looked at when no input comes.
const TICK: Duration = Duration::from_millis(50);

pub struct WidestRegionNode {
    params: Params,
    regressor: Option<Regressor>,
    ports: Ports<Input>,
    regions_out: Output<WidestRegionArray>,
    markers_out: Output<MarkerArray>,
    colors: FrameHistory<Image>,
    depths: FrameHistory<Image>,
    camera: CameraStreams,
    tracker: Tracker,
    /// Detections waiting for this batch's images to be taken first.
    waiting: Vec<StrawberryDetectionArray>,
    published: u64,
    skipped: u64,
    stand_ins: u64,
    report: Every,
}

fn load_regressor(params: &Params) -> anyhow::Result<Option<Regressor>> {
    match params.method {
        Method::Regressor => Ok(Some(Regressor::load(&params.model).with_context(|| {
            format!("loading the regressor (parameter model = {})", params.model)
        })?)),
        Method::ContourMax => Ok(None),
    }
}

impl WidestRegionNode {
    /// Loads the regressor when `method` is `regressor` (validated parameters).
    pub fn new(params: Params) -> anyhow::Result<Self> {
        params.validate().map_err(anyhow::Error::msg)?;
        let regressor = load_regressor(&params)?;
        let tracker = Tracker::new(params.tracker_config()).context("tracker parameters")?;
        let mut ports = Ports::default();
        camera_streams::declare(
            &mut ports,
            &CameraTopics {
                colour: &params.color_topic,
                depth: &params.depth_topic,
                camera_info: &params.camera_info_topic,
                compressed_fallback: params.compressed_fallback,
            },
            Input::Camera,
        );
        ports.input(
            &params.detections_topic,
            QosClass::Reliable,
            Input::Detections,
        );
        let regions_out = ports.output("/strawberry/widest_regions", QosClass::Reliable);
        let markers_out = ports.output("/strawberry/widest_regions/markers", QosClass::Reliable);
        Ok(WidestRegionNode {
            params,
            regressor,
            ports,
            regions_out,
            markers_out,
            colors: FrameHistory::new(FRAMES_KEPT),
            depths: FrameHistory::new(FRAMES_KEPT),
            camera: CameraStreams::default(),
            tracker,
            waiting: Vec::new(),
            published: 0,
            skipped: 0,
            stand_ins: 0,
            report: Every::new(REPORT_PERIOD),
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Widest-region sets published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    fn keep(&mut self, capture: Capture) {
        match capture {
            Capture::Colour(img) => self.colors.push(stamp_ns(&img.header), img),
            Capture::Depth(img) => self.depths.push(stamp_ns(&img.header), img),
        }
    }

    fn publish_regions(&mut self, detections: &StrawberryDetectionArray, ctx: &mut Context<'_>) {
        let params = &self.params;
        let pairing = params.pairing();
        let stamp = stamp_ns(&detections.header);
        let still = detector::sync::camera_still(
            &self.camera.tf,
            &params.target_frame,
            &detections.header.frame_id,
            stamp,
            params.max_camera_motion_m,
        );
        let color_candidates: Vec<&Image> = pairing
            .candidates(stamp, self.colors.iter(), still)
            .into_iter()
            .map(|(_, i)| i)
            .collect();
        let depth_candidates: Vec<&Image> = pairing
            .candidates(stamp, self.depths.iter(), still)
            .into_iter()
            .map(|(_, i)| i)
            .collect();
        let method = match (&self.regressor, params.method) {
            (Some(_), Method::Regressor) => Method::Regressor,
            _ => Method::ContourMax,
        };
        let (mut msg, stood_in) = regions(
            detections,
            method,
            self.regressor.as_mut(),
            &color_candidates,
            &depth_candidates,
            self.camera.intrinsics.as_ref(),
            &self.camera.tf,
            params,
        );
        self.stand_ins += stood_in as u64;
        assign_tracks(&mut self.tracker, &mut msg);
        if self.params.publish_markers {
            ctx.publish(self.markers_out, markers(&msg));
        }
        ctx.publish(self.regions_out, msg);
        self.published += 1;
    }
}

impl Component for WidestRegionNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        match input {
            Input::Camera(c) => {
                if let Some(capture) = self.camera.take(c, ctx.since_origin()) {
                    self.keep(capture);
                }
            }
            Input::Detections(d) => self.waiting.push(d),
        }
    }

    /// The batch's images first, then every detection set in it (none is dropped: each is
    /// one frame's berries, and the servo may wait on any).
    fn on_step(&mut self, ctx: &mut Context<'_>) {
        for capture in self.camera.due(ctx.since_origin()) {
            self.keep(capture);
        }
        for detections in std::mem::take(&mut self.waiting) {
            self.publish_regions(&detections, ctx);
        }
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(TICK)
    }

    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        self.on_step(ctx);
        if self.report.due(ctx.now_ns()).is_some() {
            let (colour, depth) = self.camera.delivered();
            tracing::info!(
                "{} widest-region sets published ({} with a neighbouring frame standing in for a lost one; colour raw/compressed {}/{}, depth {}/{}), {} inputs skipped",
                self.published,
                self.stand_ins,
                colour.0,
                colour.1,
                depth.0,
                depth.1,
                self.skipped + self.camera.bad_colour + self.camera.bad_depth
            );
        }
    }

    /// Every parameter not declared read-only takes effect from the next detection set. A
    /// switch to `regressor` loads the model first and is refused if it does not load.
    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        if params.method == Method::Regressor && self.regressor.is_none() {
            self.regressor = load_regressor(params).map_err(|e| format!("{e:#}"))?;
        }
        let wanted = params.tracker_config();
        if wanted != self.params.tracker_config() {
            self.tracker = Tracker::new(wanted).map_err(|e| e.to_string())?;
        }
        self.params = params.clone();
        Ok(())
    }
}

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
