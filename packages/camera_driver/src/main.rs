//! `camera_driver`: an emulated RealSense D435 on ROS 2, with realsense-ros 4.x's topics,
//! frames, QoS and stream-profile parameters, replaying an image folder or a rosbag2 MCAP
//! recording (see the crate docs in lib.rs and packages/camera_driver/README.md).
//!
//! Frames are read, checked, converted and compressed on a worker thread, ahead of time, into
//! a small queue (and kept in memory up to `cache_mb`, so a looping source is decoded once);
//! the main thread only paces, stamps and publishes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use camera::CompressedDepthOptions;
use camera_driver::bag::{BagSource, BagTopics};
use camera_driver::folder::FolderSource;
use camera_driver::messages::{FrameMessages, Options, static_transforms};
use camera_driver::pacing::Pacer;
use camera_driver::profile::Profile;
use camera_driver::{DriverError, FrameError, Source, Streams, calibration, check_frame};
use interfaces::sensor_msgs::msg::{CameraInfo, CompressedImage, Image, PointCloud2};
use interfaces::tf2_msgs::msg::TFMessage;
use node_runtime::{Node, NodeParams, Publisher, QosClass};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RgbCamera {
    color_profile: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct DepthModule {
    depth_profile: String,
}

impl Default for RgbCamera {
    fn default() -> Self {
        RgbCamera {
            color_profile: "640x480x30".into(),
        }
    }
}

impl Default for DepthModule {
    fn default() -> Self {
        DepthModule {
            depth_profile: "640x480x30".into(),
        }
    }
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Enable {
    enable: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct BagParams {
    color_topic: String,
    depth_topic: String,
    camera_info_topic: String,
    /// Seconds: colour and depth messages this close in stamp are one frame.
    sync_tolerance: f64,
}

impl Default for BagParams {
    fn default() -> Self {
        let t = BagTopics::default();
        BagParams {
            color_topic: t.color,
            depth_topic: t.depth,
            camera_info_topic: t.camera_info,
            sync_tolerance: t.sync_tolerance_s,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// realsense-ros launch arguments: topics go under /<camera_namespace>/<camera_name>/,
    /// frames are <camera_name>_link, <camera_name>_color_optical_frame, ...
    camera_name: String,
    camera_namespace: String,
    /// An image folder or a rosbag2 directory / .mcap file.
    source: String,
    /// Intrinsics YAML overriding the folder's camera_info.yaml or the bag's camera_info.
    intrinsics: String,
    /// Source seconds per wall second; 0 = as fast as possible.
    rate_factor: f64,
    #[serde(rename = "loop")]
    looping: bool,
    enable_color: bool,
    enable_depth: bool,
    rgb_camera: RgbCamera,
    depth_module: DepthModule,
    align_depth: Enable,
    pointcloud: Enable,
    publish_tf: bool,
    publish_compressed: bool,
    jpeg_quality: i64,
    png_level: i64,
    /// Prepared frames kept in memory for later laps, MB (0: decode every lap again).
    cache_mb: i64,
    bag: BagParams,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            camera_name: "camera".into(),
            camera_namespace: "camera".into(),
            source: String::new(),
            intrinsics: String::new(),
            rate_factor: 1.0,
            looping: true,
            enable_color: true,
            enable_depth: true,
            rgb_camera: RgbCamera::default(),
            depth_module: DepthModule::default(),
            // Our pipeline reads aligned depth (DESIGN.md); the wrapper's default is false.
            align_depth: Enable { enable: true },
            pointcloud: Enable { enable: false },
            publish_tf: true,
            publish_compressed: true,
            jpeg_quality: i64::from(camera::DEFAULT_JPEG_QUALITY),
            png_level: i64::from(CompressedDepthOptions::default().png_level),
            cache_mb: 512,
            bag: BagParams::default(),
        }
    }
}

impl Params {
    fn profiles(&self) -> Result<(Profile, Profile), String> {
        let color = Profile::parse("rgb_camera.color_profile", &self.rgb_camera.color_profile)
            .map_err(|e| e.to_string())?;
        let depth = Profile::parse(
            "depth_module.depth_profile",
            &self.depth_module.depth_profile,
        )
        .map_err(|e| e.to_string())?;
        Ok((color, depth))
    }

    /// The profile frames are checked against and paced by.
    fn profile(&self) -> Profile {
        let (color, depth) = self.profiles().expect("validated");
        if self.enable_color { color } else { depth }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        let (color, depth) = self.profiles()?;
        if !self.enable_color && !self.enable_depth {
            return Err("enable_color and enable_depth are both false: nothing to publish".into());
        }
        // The sources hold depth registered to colour: one size, one rate.
        if self.enable_color && self.enable_depth && color != depth {
            return Err(format!(
                "depth_module.depth_profile {depth} must equal rgb_camera.color_profile {color}: \
                 the recorded depth is registered to colour, frame by frame"
            ));
        }
        if !(self.rate_factor >= 0.0 && self.rate_factor.is_finite()) {
            return Err(format!(
                "rate_factor must be >= 0, got {}",
                self.rate_factor
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(format!(
                "jpeg_quality must be 1..=100, got {}",
                self.jpeg_quality
            ));
        }
        if !(1..=9).contains(&self.png_level) {
            return Err(format!("png_level must be 1..=9, got {}", self.png_level));
        }
        if self.cache_mb < 0 {
            return Err(format!("cache_mb must be >= 0, got {}", self.cache_mb));
        }
        if self.bag.sync_tolerance.is_nan() || self.bag.sync_tolerance <= 0.0 {
            return Err(format!(
                "bag.sync_tolerance must be > 0 s, got {}",
                self.bag.sync_tolerance
            ));
        }
        for (name, v) in [
            ("camera_name", &self.camera_name),
            ("camera_namespace", &self.camera_namespace),
        ] {
            if v.is_empty() || !v.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!(
                    "{name} must be a non-empty ROS name token, got {v:?}"
                ));
            }
        }
        Ok(())
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            (
                "source",
                "image folder (color/, depth/, camera_info.yaml) or rosbag2 MCAP directory / file",
            ),
            (
                "intrinsics",
                "camera_calibration_parsers YAML overriding the source's calibration",
            ),
            (
                "rate_factor",
                "source seconds per wall second; 0 = as fast as possible",
            ),
            ("loop", "start again at the end of the source"),
            (
                "rgb_camera.color_profile",
                "WIDTHxHEIGHTxFPS; frames of another size are skipped",
            ),
            (
                "depth_module.depth_profile",
                "WIDTHxHEIGHTxFPS; equals the colour profile (registered depth)",
            ),
            (
                "align_depth.enable",
                "depth on aligned_depth_to_color/ (true) or depth/image_rect_raw",
            ),
            (
                "pointcloud.enable",
                "publish depth/color/points (sensor_msgs/PointCloud2)",
            ),
            (
                "cache_mb",
                "memory for prepared frames reused on later laps; 0 = none",
            ),
        ]
    }

    /// Everything but `rate_factor` shapes the source, the profile and the publishers made
    /// at start. (A group name covers its members: `rgb_camera.color_profile`, `bag.*`.)
    fn read_only() -> &'static [&'static str] {
        &[
            "camera_name",
            "camera_namespace",
            "source",
            "intrinsics",
            "looping",
            "enable_color",
            "enable_depth",
            "rgb_camera",
            "depth_module",
            "align_depth",
            "pointcloud",
            "publish_tf",
            "publish_compressed",
            "jpeg_quality",
            "png_level",
            "cache_mb",
            "bag",
        ]
    }
}

fn is_bag(path: &Path) -> bool {
    if path.is_file() {
        return path.extension().and_then(|e| e.to_str()) == Some("mcap");
    }
    path.join("metadata.yaml").is_file()
        || std::fs::read_dir(path)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .any(|e| e.path().extension().and_then(|x| x.to_str()) == Some("mcap"))
            })
            .unwrap_or(false)
}

fn open_source(
    params: &Params,
    streams: Streams,
    fps: f64,
) -> Result<Box<dyn Source>, DriverError> {
    if params.source.is_empty() {
        return Err(DriverError::NoSource);
    }
    let path = PathBuf::from(&params.source);
    if !path.exists() {
        return Err(DriverError::MissingSource(path));
    }
    let intrinsics = (!params.intrinsics.is_empty()).then(|| PathBuf::from(&params.intrinsics));
    if is_bag(&path) {
        let info: Option<CameraInfo> = intrinsics.as_deref().map(calibration::load).transpose()?;
        let topics = BagTopics {
            color: params.bag.color_topic.clone(),
            depth: params.bag.depth_topic.clone(),
            camera_info: params.bag.camera_info_topic.clone(),
            sync_tolerance_s: params.bag.sync_tolerance,
        };
        Ok(Box::new(BagSource::open(&path, topics, streams, info)?))
    } else {
        Ok(Box::new(FolderSource::open(
            &path,
            intrinsics.as_deref(),
            streams,
            fps,
        )?))
    }
}

/// What the worker hands the publisher.
enum Event {
    Frame {
        messages: Arc<FrameMessages>,
        time: f64,
        new_lap: bool,
    },
    Skipped {
        index: usize,
        lap: u64,
        error: FrameError,
    },
    /// The first lap had no good frame.
    NothingToPublish(BTreeMap<&'static str, usize>),
    /// The end of a source that does not loop.
    End,
}

struct Worker {
    source: Box<dyn Source>,
    options: Options,
    profile: Profile,
    looping: bool,
    cache_bytes: usize,
}

fn size_of(m: &FrameMessages) -> usize {
    m.color.as_ref().map_or(0, |x| x.data.len())
        + m.depth.as_ref().map_or(0, |x| x.data.len())
        + m.color_compressed.as_ref().map_or(0, |x| x.data.len())
        + m.depth_compressed.as_ref().map_or(0, |x| x.data.len())
        + m.points.as_ref().map_or(0, |x| x.data.len())
}

impl Worker {
    fn run(mut self, tx: SyncSender<Event>) {
        let n = self.source.len();
        let mut bad = vec![false; n];
        let mut cache: Vec<Option<(Arc<FrameMessages>, f64)>> = vec![None; n];
        let mut cached = 0usize;
        let mut reasons: BTreeMap<&'static str, usize> = BTreeMap::new();
        for lap in 0u64.. {
            let mut first = true;
            let mut good = 0usize;
            for i in 0..n {
                if bad[i] {
                    continue;
                }
                let prepared = match &cache[i] {
                    Some(c) => Ok(c.clone()),
                    None => self.source.load(i).and_then(|frame| {
                        check_frame(&frame, &self.profile)?;
                        let time = frame.time;
                        Ok((Arc::new(FrameMessages::build(frame, &self.options)?), time))
                    }),
                };
                let event = match prepared {
                    Ok((messages, time)) => {
                        good += 1;
                        if cache[i].is_none() && cached + size_of(&messages) <= self.cache_bytes {
                            cached += size_of(&messages);
                            cache[i] = Some((messages.clone(), time));
                        }
                        let e = Event::Frame {
                            messages,
                            time,
                            new_lap: first && lap > 0,
                        };
                        first = false;
                        e
                    }
                    Err(error) => {
                        bad[i] = true;
                        *reasons.entry(error.kind()).or_default() += 1;
                        Event::Skipped {
                            index: i,
                            lap,
                            error,
                        }
                    }
                };
                if tx.send(event).is_err() {
                    return;
                }
            }
            if good == 0 {
                let _ = tx.send(Event::NothingToPublish(reasons));
                return;
            }
            if !self.looping {
                let _ = tx.send(Event::End);
                return;
            }
        }
    }
}

/// An image stream's raw, camera_info and (optional) compressed publishers.
type Stream = (
    Publisher<Image>,
    Publisher<CameraInfo>,
    Option<Publisher<CompressedImage>>,
);

struct Publishers {
    color: Option<Stream>,
    depth: Option<Stream>,
    points: Option<Publisher<PointCloud2>>,
}

fn publish<T: serde::Serialize + std::fmt::Debug>(p: &Publisher<T>, msg: T, what: &str) {
    if let Err(e) = p.publish(msg) {
        tracing::warn!("{what} not published: {e:?}");
    }
}

impl Publishers {
    fn new(node: &mut Node<Params>, params: &Params) -> anyhow::Result<Publishers> {
        let base = format!("/{}/{}", params.camera_namespace, params.camera_name);
        let compressed = params.publish_compressed;
        let color = if params.enable_color {
            Some((
                node.publisher(&format!("{base}/color/image_raw"), QosClass::SensorData)?,
                node.publisher(&format!("{base}/color/camera_info"), QosClass::Reliable)?,
                compressed
                    .then(|| {
                        node.publisher(
                            &format!("{base}/color/image_raw/compressed"),
                            QosClass::SensorData,
                        )
                    })
                    .transpose()?,
            ))
        } else {
            None
        };
        let depth = if params.enable_depth {
            let (dir, image) = if params.align_depth.enable {
                ("aligned_depth_to_color", "image_raw")
            } else {
                ("depth", "image_rect_raw")
            };
            Some((
                node.publisher(&format!("{base}/{dir}/{image}"), QosClass::SensorData)?,
                node.publisher(&format!("{base}/{dir}/camera_info"), QosClass::Reliable)?,
                compressed
                    .then(|| {
                        node.publisher(
                            &format!("{base}/{dir}/{image}/compressedDepth"),
                            QosClass::SensorData,
                        )
                    })
                    .transpose()?,
            ))
        } else {
            None
        };
        let points = (params.enable_depth && params.pointcloud.enable)
            .then(|| node.publisher(&format!("{base}/depth/color/points"), QosClass::SensorData))
            .transpose()?;
        Ok(Publishers {
            color,
            depth,
            points,
        })
    }

    fn publish(&self, m: &FrameMessages) {
        if let (Some((image, info, compressed)), Some(msg)) = (&self.color, &m.color) {
            publish(info, m.info.clone(), "colour camera_info");
            if let (Some(p), Some(c)) = (compressed, &m.color_compressed) {
                publish(p, c.clone(), "colour /compressed");
            }
            publish(image, msg.clone(), "colour image");
        }
        if let (Some((image, info, compressed)), Some(msg)) = (&self.depth, &m.depth) {
            publish(info, m.info.clone(), "depth camera_info");
            if let (Some(p), Some(c)) = (compressed, &m.depth_compressed) {
                publish(p, c.clone(), "depth /compressedDepth");
            }
            publish(image, msg.clone(), "depth image");
        }
        if let (Some(p), Some(points)) = (&self.points, &m.points) {
            publish(p, points.clone(), "point cloud");
        }
    }
}

fn main() -> anyhow::Result<()> {
    let mut node = Node::<Params>::init("camera_driver").context("starting camera_driver")?;
    let mut params = node.params().get();
    let profile = params.profile();
    let streams = Streams {
        color: params.enable_color,
        depth: params.enable_depth,
    };
    let source = open_source(&params, streams, profile.fps).context("opening the source")?;
    tracing::info!("{}; profile {profile}", source.describe());
    let options = Options {
        camera_name: params.camera_name.clone(),
        color: params.enable_color,
        depth: params.enable_depth,
        pointcloud: params.pointcloud.enable,
        compressed: params.publish_compressed,
        jpeg_quality: params.jpeg_quality as u8,
        depth_compression: CompressedDepthOptions {
            png_level: params.png_level as u8,
            ..CompressedDepthOptions::default()
        },
    };
    let publishers = Publishers::new(&mut node, &params)?;
    let tf_static: Option<Publisher<TFMessage>> = if params.publish_tf {
        let p = node.publisher("/tf_static", QosClass::Latched)?;
        publish(
            &p,
            static_transforms(&params.camera_name, &node.now(), params.align_depth.enable),
            "/tf_static",
        );
        Some(p)
    } else {
        None
    };

    let (tx, rx): (SyncSender<Event>, Receiver<Event>) = sync_channel(3);
    let worker = Worker {
        source,
        options,
        profile,
        looping: params.looping,
        cache_bytes: params.cache_mb as usize * 1024 * 1024,
    };
    std::thread::Builder::new()
        .name("frames".into())
        .spawn(move || worker.run(tx))
        .context("starting the frame worker")?;

    let start = Instant::now();
    let wall = |t: Instant| t.duration_since(start).as_secs_f64();
    let mut pacer = Pacer::new(params.rate_factor);
    let mut version = node.params().version();
    let (mut published, mut skipped) = (0u64, BTreeMap::<&'static str, u64>::new());
    let (mut last_report, mut published_at_report) = (Instant::now(), 0u64);
    let mut finished = false;
    while node.ok() {
        if node.params().version() != version {
            version = node.params().version();
            let latest = node.params().get();
            if latest.rate_factor != params.rate_factor {
                tracing::info!(
                    "rate_factor {} -> {}",
                    params.rate_factor,
                    latest.rate_factor
                );
                pacer.set_rate_factor(latest.rate_factor, wall(Instant::now()));
            }
            params = latest;
        }
        if last_report.elapsed() >= Duration::from_secs(10) {
            let rate =
                (published - published_at_report) as f64 / last_report.elapsed().as_secs_f64();
            tracing::info!(
                "{published} frames published ({rate:.1} Hz over the last {:.0} s), skipped: {skipped:?}, schedule restarts: {}",
                last_report.elapsed().as_secs_f64(),
                pacer.restarts
            );
            (last_report, published_at_report) = (Instant::now(), published);
        }
        if finished {
            // /tf_static stays latched and the parameter services answer until shutdown.
            std::thread::sleep(Duration::from_millis(50));
            continue;
        }
        let event = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(e) => e,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => anyhow::bail!("the frame worker stopped"),
        };
        match event {
            Event::Frame {
                messages,
                time,
                new_lap,
            } => {
                let due = pacer.due(time, wall(Instant::now()), profile.period(), new_lap);
                while node.ok() {
                    let left = due - wall(Instant::now());
                    if left <= 0.0 {
                        break;
                    }
                    std::thread::sleep(Duration::from_secs_f64(left.min(0.02)));
                }
                let mut messages = Arc::unwrap_or_clone(messages);
                messages.stamp(&node.now());
                publishers.publish(&messages);
                published += 1;
            }
            Event::Skipped { index, lap, error } => {
                *skipped.entry(error.kind()).or_default() += 1;
                // Bad frames are found on the first lap and not read again.
                tracing::warn!("frame {index} skipped (lap {lap}): {error}");
            }
            Event::NothingToPublish(reasons) => {
                let frames = reasons.values().sum();
                let reasons = reasons
                    .iter()
                    .map(|(k, n)| format!("{n} {k}"))
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(DriverError::NothingToPublish { frames, reasons })
                    .context("camera_driver has nothing to publish");
            }
            Event::End => {
                tracing::info!(
                    "end of the source (loop is false): {published} frames published, skipped: {skipped:?}"
                );
                finished = true;
            }
        }
    }
    drop(tf_static);
    tracing::info!("shutting down: {published} frames published, skipped: {skipped:?}");
    Ok(())
}
