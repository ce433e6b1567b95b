//! The camera driver's logic as a [`Component`]: no inputs; the frames of the source, paced
//! on the component's clock, out on realsense-ros's topics, and `/tf_static` once. A worker
//! thread reads, checks, converts and compresses frames ahead of time into a small queue (and
//! keeps them in memory up to `cache_mb`, so a looping source is decoded once); each tick
//! publishes the frame that is due and says when the next one will be.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::time::Duration;

use camera::CompressedDepthOptions;
use interfaces::sensor_msgs::msg::{CameraInfo, CompressedImage, Image, PointCloud2};
use interfaces::tf2_msgs::msg::TFMessage;
use node_runtime::component::Every;
use node_runtime::{Component, Context, NodeParams, Output, Ports, QosClass};
use serde::{Deserialize, Serialize};

use crate::bag::{BagSource, BagTopics};
use crate::folder::FolderSource;
use crate::messages::{FrameMessages, Options, static_transforms};
use crate::pacing::Pacer;
use crate::profile::Profile;
use crate::{DriverError, FrameError, Source, Streams, calibration, check_frame};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RgbCamera {
    pub color_profile: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthModule {
    pub depth_profile: String,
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
pub struct Enable {
    pub enable: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BagParams {
    pub color_topic: String,
    pub depth_topic: String,
    pub camera_info_topic: String,
    /// Seconds: colour and depth messages this close in stamp are one frame.
    pub sync_tolerance: f64,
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
pub struct Params {
    /// realsense-ros launch arguments: topics go under /<camera_namespace>/<camera_name>/,
    /// frames are <camera_name>_link, <camera_name>_color_optical_frame, ...
    pub camera_name: String,
    pub camera_namespace: String,
    /// An image folder or a rosbag2 directory / .mcap file.
    pub source: String,
    /// Intrinsics YAML overriding the folder's camera_info.yaml or the bag's camera_info.
    pub intrinsics: String,
    /// Source seconds per wall second; 0 = as fast as possible.
    pub rate_factor: f64,
    #[serde(rename = "loop")]
    pub looping: bool,
    pub enable_color: bool,
    pub enable_depth: bool,
    pub rgb_camera: RgbCamera,
    pub depth_module: DepthModule,
    pub align_depth: Enable,
    pub pointcloud: Enable,
    pub publish_tf: bool,
    pub publish_compressed: bool,
    pub jpeg_quality: i64,
    pub png_level: i64,
    /// Prepared frames kept in memory for later laps, MB (0: decode every lap again).
    pub cache_mb: i64,
    pub bag: BagParams,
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
    pub fn profile(&self) -> Profile {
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

pub fn open_source(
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

/// An image stream's raw, camera_info and (optional) compressed outputs.
type Stream = (
    Output<Image>,
    Output<CameraInfo>,
    Option<Output<CompressedImage>>,
);

/// The camera driver takes no input.
pub enum Input {}

/// How long a tick waits at most (the parameter services and the report run meanwhile).
const MAX_WAIT: Duration = Duration::from_millis(10);

pub struct CameraDriverNode {
    params: Params,
    profile: Profile,
    ports: Ports<Input>,
    color: Option<Stream>,
    depth: Option<Stream>,
    points: Option<Output<PointCloud2>>,
    tf_static: Option<Output<TFMessage>>,
    tf_sent: bool,
    frames: Receiver<Event>,
    pacer: Pacer,
    /// A rate_factor set, applied at the next tick (pacing needs the time).
    new_rate: Option<f64>,
    /// The next frame and when it is due (s since the first tick).
    pending: Option<(Arc<FrameMessages>, f64)>,
    start_ns: Option<i64>,
    next_wait: Duration,
    finished: bool,
    published: u64,
    skipped: BTreeMap<&'static str, u64>,
    report: Every,
    published_at_report: u64,
}

impl CameraDriverNode {
    /// Opens the source and starts the frame worker.
    pub fn new(params: Params) -> Result<Self, DriverError> {
        params.validate().map_err(DriverError::Params)?;
        let profile = params.profile();
        let streams = Streams {
            color: params.enable_color,
            depth: params.enable_depth,
        };
        let source = open_source(&params, streams, profile.fps)?;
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
        let mut ports = Ports::default();
        let base = format!("/{}/{}", params.camera_namespace, params.camera_name);
        let compressed = params.publish_compressed;
        let mut stream = |dir: &str, image: &str, copy: &str| -> Stream {
            (
                ports.output(&format!("{base}/{dir}/{image}"), QosClass::SensorData),
                ports.output(&format!("{base}/{dir}/camera_info"), QosClass::Reliable),
                compressed.then(|| {
                    ports.output(
                        &format!("{base}/{dir}/{image}/{copy}"),
                        QosClass::SensorData,
                    )
                }),
            )
        };
        let color = params
            .enable_color
            .then(|| stream("color", "image_raw", "compressed"));
        let depth = params.enable_depth.then(|| {
            if params.align_depth.enable {
                stream("aligned_depth_to_color", "image_raw", "compressedDepth")
            } else {
                stream("depth", "image_rect_raw", "compressedDepth")
            }
        });
        let points = (params.enable_depth && params.pointcloud.enable)
            .then(|| ports.output(&format!("{base}/depth/color/points"), QosClass::SensorData));
        let tf_static = params
            .publish_tf
            .then(|| ports.output("/tf_static", QosClass::Latched));
        let (tx, frames): (SyncSender<Event>, Receiver<Event>) = sync_channel(3);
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
            .map_err(DriverError::Worker)?;
        Ok(CameraDriverNode {
            pacer: Pacer::new(params.rate_factor),
            params,
            profile,
            ports,
            color,
            depth,
            points,
            tf_static,
            tf_sent: false,
            frames,
            new_rate: None,
            pending: None,
            start_ns: None,
            next_wait: Duration::ZERO,
            finished: false,
            published: 0,
            skipped: BTreeMap::new(),
            report: Every::new(Duration::from_secs(10)),
            published_at_report: 0,
        })
    }

    pub fn published(&self) -> u64 {
        self.published
    }

    /// Frames skipped so far, by reason.
    pub fn skipped(&self) -> &BTreeMap<&'static str, u64> {
        &self.skipped
    }

    fn publish(&self, m: &FrameMessages, ctx: &mut Context<'_>) {
        if let (Some((image, info, compressed)), Some(msg)) = (self.color, &m.color) {
            ctx.publish(info, m.info.clone());
            if let (Some(p), Some(c)) = (compressed, &m.color_compressed) {
                ctx.publish(p, c.clone());
            }
            ctx.publish(image, msg.clone());
        }
        if let (Some((image, info, compressed)), Some(msg)) = (self.depth, &m.depth) {
            ctx.publish(info, m.info.clone());
            if let (Some(p), Some(c)) = (compressed, &m.depth_compressed) {
                ctx.publish(p, c.clone());
            }
            ctx.publish(image, msg.clone());
        }
        if let (Some(p), Some(points)) = (self.points, &m.points) {
            ctx.publish(p, points.clone());
        }
    }

    /// The worker's next frame with its due time, counting skipped frames on the way; false
    /// at the end of the source (or when it has nothing to publish: the node stops).
    fn next_frame(&mut self, now: f64, ctx: &mut Context<'_>) -> bool {
        loop {
            // The worker prepares frames ahead: this waits only when it falls behind.
            let event = match self.frames.recv() {
                Ok(e) => e,
                Err(_) => {
                    ctx.stop_node("the frame worker stopped");
                    return false;
                }
            };
            match event {
                Event::Frame {
                    messages,
                    time,
                    new_lap,
                } => {
                    let due = self.pacer.due(time, now, self.profile.period(), new_lap);
                    self.pending = Some((messages, due));
                    return true;
                }
                Event::Skipped { index, lap, error } => {
                    *self.skipped.entry(error.kind()).or_default() += 1;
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
                    let e = DriverError::NothingToPublish { frames, reasons };
                    ctx.stop_node(format!("camera_driver has nothing to publish: {e}"));
                    return false;
                }
                Event::End => {
                    tracing::info!(
                        "end of the source (loop is false): {} frames published, skipped: {:?}",
                        self.published,
                        self.skipped
                    );
                    return false;
                }
            }
        }
    }
}

impl Component for CameraDriverNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, _ctx: &mut Context<'_>) {
        match input {}
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(self.next_wait)
    }

    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        let start = *self.start_ns.get_or_insert(ctx.now_ns());
        let now = (ctx.now_ns() - start) as f64 * 1e-9;
        if let (Some(out), false) = (self.tf_static, self.tf_sent) {
            let stamp = ctx.now();
            let frames = static_transforms(
                &self.params.camera_name,
                &stamp,
                self.params.align_depth.enable,
            );
            ctx.publish(out, frames);
            self.tf_sent = true;
        }
        if let Some(seconds) = self.report.due(ctx.now_ns()) {
            let rate = (self.published - self.published_at_report) as f64 / seconds;
            tracing::info!(
                "{} frames published ({rate:.1} Hz over the last {seconds:.0} s), skipped: {:?}, schedule restarts: {}",
                self.published,
                self.skipped,
                self.pacer.restarts
            );
            self.published_at_report = self.published;
        }
        if let Some(rate) = self.new_rate.take() {
            tracing::info!("rate_factor {} -> {rate}", self.pacer.rate_factor());
            self.pacer.set_rate_factor(rate, now);
        }
        self.next_wait = MAX_WAIT;
        if self.finished {
            // /tf_static stays latched and the parameter services answer until shutdown.
            return;
        }
        if self.pending.is_none() && !self.next_frame(now, ctx) {
            self.finished = true;
            return;
        }
        let Some((messages, due)) = self.pending.take() else {
            return;
        };
        if now < due {
            self.next_wait = Duration::from_secs_f64(due - now).min(MAX_WAIT);
            self.pending = Some((messages, due));
            return;
        }
        let mut messages = Arc::unwrap_or_clone(messages);
        messages.stamp(&ctx.now());
        self.publish(&messages, ctx);
        self.published += 1;
        // The next frame may be due at once (rate_factor 0): tick again straight away.
        self.next_wait = Duration::ZERO;
    }

    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        if params.rate_factor != self.params.rate_factor {
            self.new_rate = Some(params.rate_factor);
        }
        self.params = params.clone();
        Ok(())
    }

    fn on_shutdown(&mut self, _ctx: &mut Context<'_>) {
        tracing::info!(
            "shutting down: {} frames published, skipped: {:?}",
            self.published,
            self.skipped
        );
    }
}
