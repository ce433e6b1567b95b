//! `detector`: the strawberry instance-segmentation node, or, as `detector detect`, a command
//! that runs the model on image files and prints JSON.
//!
//! Node: subscribes the D435 colour image, aligned depth and colour camera_info (RealSense
//! wrapper names), pairs them by stamp, and publishes `/strawberry/detections`
//! (strawberry_interfaces/msg/StrawberryDetectionArray), `/strawberry/debug_image` and
//! `/strawberry/markers`. Bad frames are logged, counted and skipped; the node keeps running.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use camera::{Intrinsics, Pixels, decode_image};
use clap::Parser;
use detector::sync::{Event, FrameHistory, Pairing, Synchronizer};
use detector::{Detection, Detector, Frame, output};
use interfaces::sensor_msgs::msg::{CameraInfo, Image};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::msg::StrawberryDetectionArray;
use interfaces::tf2_msgs::msg::TFMessage;
use interfaces::visualization_msgs::msg::MarkerArray;
use node_runtime::image_transport::ImageStream;
use node_runtime::{Node, NodeParams, QosClass};
use serde::{Deserialize, Serialize};
use vision::yolo::DecodeConfig;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// ONNX model (ultralytics YOLO-seg export, 3- or 4-channel).
    model: String,
    confidence: f64,
    iou: f64,
    max_detections: i64,
    color_topic: String,
    depth_topic: String,
    camera_info_topic: String,
    /// Largest stamp difference between a colour frame and its depth.
    sync_tolerance_ms: f64,
    /// How long (in stamps) a colour frame waits for its depth.
    max_wait_ms: f64,
    /// When a colour frame's depth was lost (best-effort images on a lossy network), the
    /// nearest depth frame within this may stand in for it...
    sync_window_ms: f64,
    /// ...if the camera moved less than this between the two stamps (TF in fixed_frame; a
    /// point 0.3 m in front of the camera).
    max_camera_motion_m: f64,
    /// A frame that does not move with the camera, for the stand-in check.
    fixed_frame: String,
    /// Also take `<color_topic>/compressed` and `<depth_topic>/compressedDepth` (image_transport)
    /// for the captures whose raw frame was lost: one JPEG is one datagram where a raw frame
    /// is ~15, so on a lossy network most captures still arrive.
    compressed_fallback: bool,
    /// Pair colour with depth even for RGB models, for 3D centroids.
    use_depth: bool,
    publish_debug_image: bool,
    publish_markers: bool,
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

#[derive(Parser, Debug)]
#[command(
    name = "detector detect",
    about = "Run the detector on image files; one JSON line per image"
)]
struct DetectCli {
    #[arg(long, default_value = "models/detector/strawberry_rgbd.onnx")]
    model: PathBuf,
    /// 16-bit depth PNGs in millimetres, one per image, same order (needed by RGB-D models).
    #[arg(long, num_args = 1..)]
    depth: Vec<PathBuf>,
    /// camera_info YAML (camera_calibration_parsers layout) for 3D centroids.
    #[arg(long)]
    camera_info: Option<PathBuf>,
    #[arg(long, default_value_t = 0.5)]
    confidence: f32,
    /// Also write the annotated image next to each input as <name>.detections.png.
    #[arg(long)]
    annotate: bool,
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("detect") {
        return detect_command(DetectCli::parse_from(
            std::iter::once("detector detect".to_string()).chain(args[2..].iter().cloned()),
        ));
    }
    run_node()
}

#[derive(Deserialize)]
struct CalibrationYaml {
    image_width: u32,
    image_height: u32,
    camera_matrix: Matrix,
}
#[derive(Deserialize)]
struct Matrix {
    data: Vec<f64>,
}

fn detect_command(cli: DetectCli) -> anyhow::Result<()> {
    let mut detector = Detector::load(
        &cli.model,
        DecodeConfig {
            confidence: cli.confidence,
            ..Default::default()
        },
    )?;
    if detector.needs_depth() && cli.depth.len() != cli.images.len() {
        anyhow::bail!(
            "{} is an RGB-D model: give one --depth PNG per image ({} images, {} depth files)",
            cli.model.display(),
            cli.images.len(),
            cli.depth.len()
        );
    }
    let intrinsics = match &cli.camera_info {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let c: CalibrationYaml = serde_yaml::from_str(&text)
                .with_context(|| format!("parsing {} as camera_info YAML", path.display()))?;
            anyhow::ensure!(
                c.camera_matrix.data.len() == 9,
                "camera_matrix needs 9 values"
            );
            let k = &c.camera_matrix.data;
            Some(Intrinsics {
                width: c.image_width,
                height: c.image_height,
                fx: k[0],
                fy: k[4],
                cx: k[2],
                cy: k[5],
            })
        }
        None => None,
    };
    for (i, path) in cli.images.iter().enumerate() {
        let rgb = image::open(path)
            .with_context(|| format!("reading {}", path.display()))?
            .to_rgb8();
        let depth: Option<Vec<f32>> = match cli.depth.get(i) {
            Some(dpath) => {
                let d =
                    image::open(dpath).with_context(|| format!("reading {}", dpath.display()))?;
                let d = match d {
                    image::DynamicImage::ImageLuma16(d) => d,
                    other => anyhow::bail!(
                        "{}: depth must be a 16-bit single-channel PNG in millimetres, it is {:?}",
                        dpath.display(),
                        other.color()
                    ),
                };
                anyhow::ensure!(
                    d.dimensions() == rgb.dimensions(),
                    "{}: depth is {:?}, colour is {:?}",
                    dpath.display(),
                    d.dimensions(),
                    rgb.dimensions()
                );
                Some(
                    d.as_raw()
                        .iter()
                        .map(|&mm| {
                            if mm == 0 {
                                f32::NAN
                            } else {
                                mm as f32 / 1000.0
                            }
                        })
                        .collect(),
                )
            }
            None => None,
        };
        let frame = Frame {
            width: rgb.width(),
            height: rgb.height(),
            rgb: rgb.as_raw(),
            depth_m: depth.as_deref(),
        };
        let detections = detector.detect(&frame, intrinsics.as_ref())?;
        let json = serde_json::json!({
            "image": path.display().to_string(),
            "model": detector.model_name(),
            "detections": detections.iter().map(|d| serde_json::json!({
                "class_id": d.instance.class_id,
                "class_name": d.class_name,
                "score": d.instance.score,
                "bbox": d.instance.bbox,
                "mask_area": d.instance.mask.area(),
                "centroid": d.centroid,
            })).collect::<Vec<_>>(),
        });
        println!("{json}");
        if cli.annotate {
            let out = path.with_extension("detections.png");
            output::annotate(&rgb, &detections)
                .save(&out)
                .with_context(|| format!("writing {}", out.display()))?;
        }
    }
    Ok(())
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

/// Counts of what went wrong, logged every few seconds so a bad stream does not flood the log.
#[derive(Default)]
struct Faults {
    stood_in: u64,
    bad_color: u64,
    bad_depth: u64,
    unpaired: u64,
    no_info: u64,
    failed: u64,
    dropped: u64,
}

/// The decoder's thresholds from the parameters (live: applied when set).
fn decode_config(params: &Params) -> DecodeConfig {
    DecodeConfig {
        confidence: params.confidence as f32,
        iou: params.iou as f32,
        max_detections: params.max_detections as usize,
    }
}

fn run_node() -> anyhow::Result<()> {
    let mut node = Node::<Params>::init("detector").context("starting the detector node")?;
    let mut params = node.params().get();
    let mut params_version = node.params().version();
    let mut detector = Detector::load(&params.model, decode_config(&params))
        .with_context(|| format!("loading the model (parameter model = {})", params.model))?;
    tracing::info!(
        "model {} ({} channels, {}x{} input, classes {:?})",
        params.model,
        detector.channels(),
        detector.input_size(),
        detector.input_size(),
        detector.names()
    );
    let (mut color_stream, mut depth_stream) = ImageStream::colour_and_depth(
        &mut node,
        &params.color_topic,
        &params.depth_topic,
        params.compressed_fallback,
    )?;
    let info_sub =
        node.subscription::<CameraInfo>(&params.camera_info_topic, QosClass::Reliable)?;
    let detections_pub =
        node.publisher::<StrawberryDetectionArray>("/strawberry/detections", QosClass::Reliable)?;
    let debug_pub = node.publisher::<Image>("/strawberry/debug_image", QosClass::SensorData)?;
    let markers_pub = node.publisher::<MarkerArray>("/strawberry/markers", QosClass::Reliable)?;
    let tf_sub = node.subscription::<TFMessage>("/tf", QosClass::Tf)?;
    let tf_static_sub = node.subscription::<TFMessage>("/tf_static", QosClass::Latched)?;
    let mut tf = transforms::TfBuffer::new(10.0, 0.2);
    // Depth frames already paired or given up stay here, to stand in for a lost one.
    let mut recent_depths: FrameHistory<Image> = FrameHistory::new(DEPTH_FRAMES_KEPT);

    let wait_for_depth = detector.needs_depth() || params.use_depth;
    let mut sync: Synchronizer<Image, Image> = Synchronizer::new(
        (params.sync_tolerance_ms * 1e6) as i64,
        (params.max_wait_ms * 1e6) as i64,
        wait_for_depth,
    );
    let mut intrinsics: Option<Intrinsics> = None;
    let mut faults = Faults::default();
    let mut last_report = Instant::now();
    let mut processed = 0u64;
    let mut busy = Duration::ZERO;
    while node.ok() {
        // Every parameter not declared read-only takes effect from the next frame.
        if node.params().version() != params_version {
            params_version = node.params().version();
            params = node.params().get();
            detector.config = decode_config(&params);
            sync.set_tolerances(
                (params.sync_tolerance_ms * 1e6) as i64,
                (params.max_wait_ms * 1e6) as i64,
            );
            tracing::info!(
                "parameters updated: confidence {}, iou {}, max_detections {}, debug image {}, markers {}",
                params.confidence,
                params.iou,
                params.max_detections,
                params.publish_debug_image,
                params.publish_markers
            );
        }
        let mut events = Vec::new();
        let mut idle = true;
        while let Ok(Some((m, _))) = tf_static_sub.take() {
            tf.insert_all(&m.transforms, true);
        }
        while let Ok(Some((m, _))) = tf_sub.take() {
            tf.insert_all(&m.transforms, false);
        }
        loop {
            match info_sub.take() {
                Ok(Some((info, _))) => {
                    idle = false;
                    match Intrinsics::from_camera_info(&info) {
                        Some(k) => intrinsics = Some(k),
                        None => {
                            faults.no_info += 1;
                            tracing::warn!(
                                "camera_info with an unusable K matrix or size; ignored"
                            );
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    faults.no_info += 1;
                    tracing::warn!("undecodable camera_info: {e:?}");
                }
            }
        }
        let depths = depth_stream.take(&mut faults.bad_depth);
        for img in depths {
            idle = false;
            if wait_for_depth {
                recent_depths.push(stamp_ns(&img.header), img.clone());
            }
            events.extend(sync.push_depth(stamp_ns(&img.header), img));
        }
        let colors = color_stream.take(&mut faults.bad_color);
        for img in colors {
            idle = false;
            events.extend(sync.push_color(stamp_ns(&img.header), img));
        }
        // Keep up with the camera: only the newest frame is worth the model's time.
        if events.len() > 1 {
            faults.dropped += events.len() as u64 - 1;
        }
        if let Some(event) = events.pop() {
            let started = Instant::now();
            let (color, depth) = match event {
                Event::Paired(c, d) => (c, Some(d)),
                Event::Alone(c) if wait_for_depth => {
                    let stand_in = stand_in_depth(&c, &recent_depths, &tf, &params);
                    if stand_in.is_some() {
                        faults.stood_in += 1;
                    }
                    (c, stand_in)
                }
                Event::Alone(c) => (c, None),
            };
            match process(
                &mut detector,
                &color,
                depth.as_ref(),
                intrinsics.as_ref(),
                &mut faults,
            ) {
                Ok(Some(detections)) => {
                    let header = color.header.clone();
                    let msg = output::detection_array(
                        &header,
                        color.width,
                        color.height,
                        &detector.model_name(),
                        &detections,
                    );
                    if let Err(e) = detections_pub.publish(msg) {
                        tracing::warn!("publishing detections: {e:?}");
                    }
                    if params.publish_markers {
                        let _ = markers_pub.publish(output::markers(&header, &detections));
                    }
                    if params.publish_debug_image
                        && let Ok(decoded) = decode_image(&color)
                        && let Pixels::Rgb8(rgb) = decoded.pixels
                        && let Some(img) = image::RgbImage::from_raw(color.width, color.height, rgb)
                    {
                        let annotated = output::annotate(&img, &detections);
                        let _ = debug_pub.publish(output::rgb_message(&header, &annotated));
                    }
                    processed += 1;
                }
                Ok(None) => {}
                Err(e) => {
                    faults.failed += 1;
                    tracing::warn!("frame skipped: {e:#}");
                }
            }
            busy += started.elapsed();
        }
        if last_report.elapsed() > Duration::from_secs(10) {
            let secs = last_report.elapsed().as_secs_f64();
            let (colour_raw, colour_copies) = color_stream.delivered();
            let (depth_raw, depth_copies) = depth_stream.delivered();
            tracing::info!(
                "{:.1} frames/s processed ({:.0} ms each; {} with a neighbouring depth frame standing in for a lost one; colour raw/compressed {}/{}, depth {}/{}); skipped: {} bad colour, {} bad depth, {} without depth, {} camera_info problems, {} failed, {} dropped to keep up",
                processed as f64 / secs,
                if processed > 0 {
                    busy.as_secs_f64() * 1e3 / processed as f64
                } else {
                    0.0
                },
                faults.stood_in,
                colour_raw,
                colour_copies,
                depth_raw,
                depth_copies,
                faults.bad_color,
                faults.bad_depth,
                faults.unpaired,
                faults.no_info,
                faults.failed,
                faults.dropped
            );
            processed = 0;
            busy = Duration::ZERO;
            last_report = Instant::now();
        }
        if idle {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    Ok(())
}

/// Depth frames kept to stand in for a lost one (half a second at 30 Hz).
const DEPTH_FRAMES_KEPT: usize = 16;

/// The nearest recent depth frame that may stand in for `color`'s lost one: within the
/// window, from a camera that moved less than `max_camera_motion_m` in between (TF).
fn stand_in_depth(
    color: &Image,
    recent: &FrameHistory<Image>,
    tf: &transforms::TfBuffer,
    params: &Params,
) -> Option<Image> {
    let stamp = stamp_ns(&color.header);
    let pairing = Pairing {
        tolerance_ns: (params.sync_tolerance_ms * 1e6) as i64,
        window_ns: (params.sync_window_ms * 1e6) as i64,
    };
    let still = detector::sync::camera_still(
        tf,
        &params.fixed_frame,
        &color.header.frame_id,
        stamp,
        params.max_camera_motion_m,
    );
    pairing
        .candidates(stamp, recent.iter(), still)
        .first()
        .map(|(_, d)| (*d).clone())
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
