//! The detector node's logic as a [`Component`]: colour, aligned depth (each with its
//! image_transport copy), camera_info and TF in; detections, the annotated debug image and
//! markers out. `main.rs` only wires it to DDS; tests and bag replays run it in-process.

use std::time::{Duration, Instant};

use anyhow::Context as _;
use camera::{Intrinsics, Pixels, decode_image};
use interfaces::sensor_msgs::msg::Image;
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::msg::StrawberryDetectionArray;
use interfaces::visualization_msgs::msg::MarkerArray;
use node_runtime::component::Every;
use node_runtime::{Component, Context, NodeParams, Output, Ports, QosClass};
use serde::{Deserialize, Serialize};
use vision::yolo::DecodeConfig;

use crate::camera_streams::{self, CameraInput, CameraStreams, CameraTopics, Capture};
use crate::sync::{Event, FrameHistory, Pairing, Synchronizer};
use crate::{Detection, Detector, Frame, output};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// ONNX model (ultralytics YOLO-seg export, 3- or 4-channel).
    pub model: String,
    pub confidence: f64,
    pub iou: f64,
    pub max_detections: i64,
    pub color_topic: String,
    pub depth_topic: String,
    pub camera_info_topic: String,
    /// Largest stamp difference between a colour frame and its depth.
    pub sync_tolerance_ms: f64,
    /// How long (in stamps) a colour frame waits for its depth.
    pub max_wait_ms: f64,
    /// When a colour frame's depth was lost (best-effort images on a lossy network), the
    /// nearest depth frame within this may stand in for it...
    pub sync_window_ms: f64,
    /// ...if the camera moved less than this between the two stamps (TF in fixed_frame; a
    /// point 0.3 m in front of the camera).
    pub max_camera_motion_m: f64,
    /// A frame that does not move with the camera, for the stand-in check.
    pub fixed_frame: String,
    /// Also take `<color_topic>/compressed` and `<depth_topic>/compressedDepth` (image_transport)
    /// for the captures whose raw frame was lost: one JPEG is one datagram where a raw frame
    /// is ~15, so on a lossy network most captures still arrive.
    pub compressed_fallback: bool,
    /// Pair colour with depth even for RGB models, for 3D centroids.
    pub use_depth: bool,
    pub publish_debug_image: bool,
    pub publish_markers: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            model: "models/detector/strawberry_rgbd.onnx".into(),
            confidence: 0.5,
            iou: 0.7,
            max_detections: 100,
            color_topic: "/camera/camera/color/image_raw".into(),
            depth_topic: "/camera/camera/aligned_depth_to_color/image_raw".into(),
            camera_info_topic: "/camera/camera/color/camera_info".into(),
            sync_tolerance_ms: 5.0,
            max_wait_ms: 300.0,
            sync_window_ms: 500.0,
            max_camera_motion_m: 0.002,
            fixed_frame: "base_link".into(),
            compressed_fallback: true,
            use_depth: true,
            publish_debug_image: true,
            publish_markers: true,
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.confidence) || !(0.0..=1.0).contains(&self.iou) {
            return Err("confidence and iou must lie in [0, 1]".into());
        }
        if self.max_detections < 1 {
            return Err("max_detections must be at least 1".into());
        }
        if self.sync_tolerance_ms < 0.0 || self.max_wait_ms <= 0.0 {
            return Err("sync_tolerance_ms must be >= 0 and max_wait_ms > 0".into());
        }
        if self.sync_window_ms < self.sync_tolerance_ms {
            return Err("sync_window_ms must be >= sync_tolerance_ms".into());
        }
        if !(self.max_camera_motion_m >= 0.0 && self.max_camera_motion_m.is_finite()) {
            return Err("max_camera_motion_m must be a finite number >= 0".into());
        }
        Ok(())
    }
    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            (
                "model",
                "ONNX file: an ultralytics YOLO-seg export with 3 (RGB) or 4 (B, G, R, depth clipped at 30 cm) input channels",
            ),
            ("confidence", "minimum class score of a published detection"),
            ("iou", "NMS overlap threshold"),
            (
                "sync_tolerance_ms",
                "largest colour/depth stamp difference of a pair",
            ),
            (
                "use_depth",
                "pair depth with RGB models too, for 3D centroids",
            ),
            (
                "sync_window_ms",
                "a lost depth frame may be stood in for by the nearest within this, if the camera was still (TF)",
            ),
            (
                "max_camera_motion_m",
                "largest camera motion between a colour frame and a stand-in depth frame",
            ),
        ]
    }
    fn read_only() -> &'static [&'static str] {
        &[
            "model",
            "color_topic",
            "depth_topic",
            "camera_info_topic",
            "use_depth",
            "compressed_fallback",
        ]
    }
}

impl Params {
    /// The decoder's thresholds (live: applied when set).
    fn decode_config(&self) -> DecodeConfig {
        DecodeConfig {
            confidence: self.confidence as f32,
            iou: self.iou as f32,
            max_detections: self.max_detections as usize,
        }
    }

    fn tolerances_ns(&self) -> (i64, i64) {
        (
            (self.sync_tolerance_ms * 1e6) as i64,
            (self.max_wait_ms * 1e6) as i64,
        )
    }
}

/// The detector takes only the camera's inputs.
pub type Input = CameraInput;

/// Counts of what went wrong, logged every few seconds so a bad stream does not flood the log.
#[derive(Debug, Default, Clone)]
pub struct Faults {
    pub stood_in: u64,
    pub unpaired: u64,
    pub no_info: u64,
    pub failed: u64,
    pub dropped: u64,
}

/// Depth frames kept to stand in for a lost one (half a second at 30 Hz).
const DEPTH_FRAMES_KEPT: usize = 16;
const REPORT_PERIOD: Duration = Duration::from_secs(10);
/// How often copies whose raw frame never came are looked at when no input comes.
const TICK: Duration = Duration::from_millis(50);

pub struct DetectorNode {
    detector: Detector,
    params: Params,
    ports: Ports<Input>,
    detections_out: Output<StrawberryDetectionArray>,
    debug_out: Output<Image>,
    markers_out: Output<MarkerArray>,
    camera: CameraStreams,
    /// Depth frames already paired or given up stay here, to stand in for a lost one.
    recent_depths: FrameHistory<Image>,
    sync: Synchronizer<Image, Image>,
    events: Vec<Event<Image, Image>>,
    wait_for_depth: bool,
    faults: Faults,
    processed: u64,
    published: u64,
    /// Wall time spent in the model since the last report (a figure for the log only).
    busy: Duration,
    report: Every,
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

/// The classes the node publishes, in StrawberryDetection's class-id order.
pub const CLASSES: [&str; 3] = ["ripe", "unripe", "affected"];

/// The model must name its classes, and name them as StrawberryDetection numbers them: the
/// node publishes the model's class index as the message's class id.
fn check_classes(path: &str, detector: &Detector) -> anyhow::Result<()> {
    if !detector.has_class_names() {
        anyhow::bail!(
            "model {path} has no class names in its metadata (the 'names' entry an ultralytics export writes); the node needs them to publish {CLASSES:?} as class ids 0, 1, 2"
        );
    }
    if detector.names() != CLASSES {
        anyhow::bail!(
            "model {path} has the classes {:?}; the node publishes the class index as StrawberryDetection's class id, which is {CLASSES:?} in this order",
            detector.names()
        );
    }
    Ok(())
}

impl DetectorNode {
    /// Loads the model named by `params.model` (validated parameters).
    pub fn new(params: Params) -> anyhow::Result<Self> {
        params.validate().map_err(anyhow::Error::msg)?;
        let detector = Detector::load(&params.model, params.decode_config())
            .with_context(|| format!("loading the model (parameter model = {})", params.model))?;
        check_classes(&params.model, &detector)?;
        tracing::info!(
            "model {} ({} channels, {}x{} input, classes {:?})",
            params.model,
            detector.channels(),
            detector.input_size(),
            detector.input_size(),
            detector.names()
        );
        let mut ports = Ports::default();
        camera_streams::declare(
            &mut ports,
            &CameraTopics {
                colour: &params.color_topic,
                depth: &params.depth_topic,
                camera_info: &params.camera_info_topic,
                compressed_fallback: params.compressed_fallback,
            },
            |input| input,
        );
        let detections_out = ports.output("/strawberry/detections", QosClass::Reliable);
        let debug_out = ports.output("/strawberry/debug_image", QosClass::SensorData);
        let markers_out = ports.output("/strawberry/markers", QosClass::Reliable);
        let wait_for_depth = detector.needs_depth() || params.use_depth;
        let (tolerance, max_wait) = params.tolerances_ns();
        Ok(DetectorNode {
            detector,
            ports,
            detections_out,
            debug_out,
            markers_out,
            camera: CameraStreams::default(),
            recent_depths: FrameHistory::new(DEPTH_FRAMES_KEPT),
            sync: Synchronizer::new(tolerance, max_wait, wait_for_depth),
            events: Vec::new(),
            wait_for_depth,
            faults: Faults::default(),
            processed: 0,
            published: 0,
            busy: Duration::ZERO,
            report: Every::new(REPORT_PERIOD),
            params,
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    /// Detection arrays published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    fn push_depth(&mut self, img: Image) {
        if self.wait_for_depth {
            self.recent_depths.push(stamp_ns(&img.header), img.clone());
        }
        self.events
            .extend(self.sync.push_depth(stamp_ns(&img.header), img));
    }

    fn push_colour(&mut self, img: Image) {
        self.events
            .extend(self.sync.push_color(stamp_ns(&img.header), img));
    }

    fn push(&mut self, frame: Capture) {
        match frame {
            Capture::Depth(img) => self.push_depth(img),
            Capture::Colour(img) => self.push_colour(img),
        }
    }

    fn detect_and_publish(&mut self, event: Event<Image, Image>, ctx: &mut Context<'_>) {
        let started = Instant::now();
        let (color, depth) = match event {
            Event::Paired(c, d) => (c, Some(d)),
            Event::Alone(c) if self.wait_for_depth => {
                let stand_in = self.stand_in_depth(&c);
                if stand_in.is_some() {
                    self.faults.stood_in += 1;
                }
                (c, stand_in)
            }
            Event::Alone(c) => (c, None),
        };
        match process(
            &mut self.detector,
            &color,
            depth.as_ref(),
            self.camera.intrinsics.as_ref(),
            &mut self.faults,
        ) {
            Ok(Some(detections)) => {
                let header = color.header.clone();
                let msg = output::detection_array(
                    &header,
                    color.width,
                    color.height,
                    &self.detector.model_name(),
                    &detections,
                );
                ctx.publish(self.detections_out, msg);
                if self.params.publish_markers {
                    ctx.publish(self.markers_out, output::markers(&header, &detections));
                }
                if self.params.publish_debug_image
                    && let Ok(decoded) = decode_image(&color)
                    && let Pixels::Rgb8(rgb) = decoded.pixels
                    && let Some(img) = image::RgbImage::from_raw(color.width, color.height, rgb)
                {
                    let annotated = output::annotate(&img, &detections);
                    ctx.publish(self.debug_out, output::rgb_message(&header, &annotated));
                }
                self.processed += 1;
                self.published += 1;
            }
            Ok(None) => {}
            Err(e) => {
                self.faults.failed += 1;
                tracing::warn!("frame skipped: {e:#}");
            }
        }
        self.busy += started.elapsed();
    }

    /// The nearest recent depth frame that may stand in for `color`'s lost one: within the
    /// window, from a camera that moved less than `max_camera_motion_m` in between (TF).
    fn stand_in_depth(&self, color: &Image) -> Option<Image> {
        let stamp = stamp_ns(&color.header);
        let pairing = Pairing {
            tolerance_ns: self.params.tolerances_ns().0,
            window_ns: (self.params.sync_window_ms * 1e6) as i64,
        };
        let still = crate::sync::camera_still(
            &self.camera.tf,
            &self.params.fixed_frame,
            &color.header.frame_id,
            stamp,
            self.params.max_camera_motion_m,
        );
        pairing
            .candidates(stamp, self.recent_depths.iter(), still)
            .first()
            .map(|(_, d)| (*d).clone())
    }
}

impl Component for DetectorNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        if let Some(frame) = self.camera.take(input, ctx.since_origin()) {
            self.push(frame);
        }
    }

    /// Keep up with the camera: of the frames completed in this batch only the newest is
    /// worth the model's time.
    fn on_step(&mut self, ctx: &mut Context<'_>) {
        for frame in self.camera.due(ctx.since_origin()) {
            self.push(frame);
        }
        if self.events.len() > 1 {
            self.faults.dropped += self.events.len() as u64 - 1;
        }
        if let Some(event) = self.events.pop() {
            self.events.clear();
            self.detect_and_publish(event, ctx);
        }
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(TICK)
    }

    /// Copies whose raw frame never came, then the periodic report.
    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        self.on_step(ctx);
        let Some(secs) = self.report.due(ctx.now_ns()) else {
            return;
        };
        let f = &self.faults;
        let ((colour_raw, colour_copies), (depth_raw, depth_copies)) = self.camera.delivered();
        tracing::info!(
            "{:.1} frames/s processed ({:.0} ms each; {} with a neighbouring depth frame standing in for a lost one; colour raw/compressed {}/{}, depth {}/{}); skipped: {} bad colour, {} bad depth, {} without depth, {} camera_info problems, {} failed, {} dropped to keep up",
            self.processed as f64 / secs,
            if self.processed > 0 {
                self.busy.as_secs_f64() * 1e3 / self.processed as f64
            } else {
                0.0
            },
            f.stood_in,
            colour_raw,
            colour_copies,
            depth_raw,
            depth_copies,
            self.camera.bad_colour,
            self.camera.bad_depth,
            f.unpaired,
            f.no_info + self.camera.bad_info,
            f.failed,
            f.dropped
        );
        self.processed = 0;
        self.busy = Duration::ZERO;
    }

    /// Every parameter not declared read-only takes effect from the next frame.
    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        self.detector.config = params.decode_config();
        let (tolerance, max_wait) = params.tolerances_ns();
        self.sync.set_tolerances(tolerance, max_wait);
        self.params = params.clone();
        tracing::info!(
            "parameters updated: confidence {}, iou {}, max_detections {}, debug image {}, markers {}",
            params.confidence,
            params.iou,
            params.max_detections,
            params.publish_debug_image,
            params.publish_markers
        );
        Ok(())
    }
}

/// Runs the model on one frame; `Ok(None)` when the frame was rightly skipped (and counted).
fn process(
    detector: &mut Detector,
    color: &Image,
    depth: Option<&Image>,
    intrinsics: Option<&Intrinsics>,
    faults: &mut Faults,
) -> anyhow::Result<Option<Vec<Detection>>> {
    let decoded = decode_image(color).context("colour image")?;
    let rgb = match decoded.pixels {
        Pixels::Rgb8(rgb) => rgb,
        Pixels::Mono8(m) => m.iter().flat_map(|&v| [v, v, v]).collect(),
        Pixels::DepthM(_) => anyhow::bail!(
            "colour topic carries a depth encoding ({}); expected rgb8, bgr8 or mono8",
            color.encoding
        ),
    };
    let depth_m = match depth {
        Some(d) => {
            let decoded = decode_image(d).context("depth image")?;
            let Pixels::DepthM(m) = decoded.pixels else {
                anyhow::bail!(
                    "depth topic carries {}; expected 16UC1 (mm) or 32FC1 (m)",
                    d.encoding
                );
            };
            if (decoded.width, decoded.height) != (color.width, color.height) {
                anyhow::bail!(
                    "depth is {}x{}, colour {}x{}: depth must be aligned to colour",
                    decoded.width,
                    decoded.height,
                    color.width,
                    color.height
                );
            }
            Some(m)
        }
        None => None,
    };
    if detector.needs_depth() && depth_m.is_none() {
        faults.unpaired += 1;
        return Ok(None);
    }
    let intrinsics = intrinsics.filter(|k| (k.width, k.height) == (color.width, color.height));
    if intrinsics.is_none() && depth_m.is_some() {
        faults.no_info += 1;
    }
    let frame = Frame {
        width: color.width,
        height: color.height,
        rgb: &rgb,
        depth_m: depth_m.as_deref(),
    };
    Ok(Some(detector.detect(&frame, intrinsics)?))
}
