//! `detector`: the strawberry instance-segmentation node, or, as `detector detect`, a command
//! that runs the model on image files and prints JSON.
//!
//! Node: subscribes the D435 colour image, aligned depth and colour camera_info (RealSense
//! wrapper names), pairs them by stamp, and publishes `/strawberry/detections`
//! (strawberry_interfaces/msg/StrawberryDetectionArray), `/strawberry/debug_image` and
//! `/strawberry/markers`. Bad frames are logged, counted and skipped; the node keeps running.

use std::path::PathBuf;

use anyhow::Context;
use camera::Intrinsics;
use clap::Parser;
use detector::node::{DetectorNode, Params};
use detector::{Detector, Frame, output};
use node_runtime::{Executor, Node};
use serde::Deserialize;
use vision::yolo::DecodeConfig;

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

fn run_node() -> anyhow::Result<()> {
    let node = Node::<Params>::init("detector").context("starting the detector node")?;
    let component = DetectorNode::new(node.params().get())?;
    Executor::new(node, component)?.spin()?;
    Ok(())
}
