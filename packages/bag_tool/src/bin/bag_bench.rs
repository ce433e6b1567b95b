//! The no-loss bench (`cargo xtask bench bag --seconds 60`): this process publishes what the
//! stack publishes while the camera streams (2 x 30 Hz 640x480: rgb8 colour and 16UC1 depth,
//! best effort like the camera driver; both camera_infos, joint states at 50 Hz, /tf at 50 Hz,
//! /tf_static, detections and spectrometer readings at 10 Hz, /clock at 100 Hz), a separate
//! `bag record` process records them, and the published and recorded counts per topic are
//! printed. They must be equal: the bench exits non-zero when they are not.
//!
//! `bag_bench [--seconds S] [--out DIR] [--keep] [--typed]`
//!
//! By default the streams go out through raw writers that wait for room in the send socket;
//! `--typed` uses ros2-client's typed publishers as the nodes do, whose best-effort samples
//! rustdds drops when the socket is full (DDS allows it): /clock right after a frame suffers.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use bag::{BagReader, ReadFilter};
use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::TransformStamped;
use interfaces::rosgraph_msgs::msg::Clock;
use interfaces::sensor_msgs::msg::{CameraInfo, Image, JointState};
use interfaces::strawberry_interfaces::msg::{SpectrometerReading, StrawberryDetectionArray};
use interfaces::tf2_msgs::msg::TFMessage;
use interfaces::{RosMessage, Sample};
use node_runtime::raw::{RawPublisher, RawQos};
use node_runtime::{NoParams, Node, Publisher, QosClass};
use ros2_client::qos::{Durability, History, Reliability};

const COLOR: &str = "/camera/camera/color/image_raw";
const DEPTH: &str = "/camera/camera/aligned_depth_to_color/image_raw";
const COLOR_INFO: &str = "/camera/camera/color/camera_info";
const DEPTH_INFO: &str = "/camera/camera/aligned_depth_to_color/camera_info";

/// How a stream is published: ros2-client's typed publisher (what the nodes use), or
/// serialized and handed to a raw writer that waits for socket room instead of dropping
/// best-effort samples (`--typed` picks the first).
enum Out<T: RosMessage> {
    Typed(Publisher<T>),
    Raw(RawPublisher),
}

struct Stream<T: RosMessage> {
    topic: &'static str,
    hz: f64,
    publisher: Out<T>,
    make: Box<dyn FnMut(u64, Time) -> T>,
    next: Instant,
    sent: u64,
    failed: u64,
}

trait Tick {
    fn tick(&mut self, now: Instant, stamp: Time) -> bool;
    fn topic(&self) -> &'static str;
    fn counts(&self) -> (u64, u64);
    fn start(&mut self, at: Instant);
}

impl<T: RosMessage> Tick for Stream<T> {
    fn tick(&mut self, now: Instant, stamp: Time) -> bool {
        if self.hz <= 0.0 || now < self.next {
            return false;
        }
        self.next += Duration::from_secs_f64(1.0 / self.hz);
        let msg = (self.make)(self.sent, stamp);
        let ok = match &self.publisher {
            Out::Typed(p) => p.publish(msg).is_ok(),
            Out::Raw(p) => interfaces::cdr::to_vec(&msg)
                .ok()
                .is_some_and(|b| p.publish(&b).is_ok()),
        };
        if ok {
            self.sent += 1;
        } else {
            self.failed += 1;
        }
        true
    }
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn counts(&self) -> (u64, u64) {
        (self.sent, self.failed)
    }
    fn start(&mut self, at: Instant) {
        self.next = at;
    }
}

fn stream<T: RosMessage>(
    node: &mut Node<NoParams>,
    typed: bool,
    topic: &'static str,
    qos: QosClass,
    hz: f64,
    make: impl FnMut(u64, Time) -> T + 'static,
) -> anyhow::Result<Box<dyn Tick>> {
    let publisher = if typed {
        Out::Typed(node.publisher::<T>(topic, qos)?)
    } else {
        let p = qos.profile();
        let raw = RawQos::new(
            matches!(p.reliability, Reliability::Reliable { .. }),
            matches!(p.durability, Durability::TransientLocal),
            match p.history {
                History::KeepLast { depth } => Some(depth),
                History::KeepAll => None,
            },
        );
        Out::Raw(
            RawPublisher::new(node.context(), topic, T::DDS_TYPE_NAME, &raw)?.block_when_full(true),
        )
    };
    Ok(Box::new(Stream {
        topic,
        hz,
        publisher,
        make: Box::new(make),
        next: Instant::now(),
        sent: 0,
        failed: 0,
    }))
}

/// A frame with structure and seeded noise, so zstd sees camera-like data, not zeros.
fn pixels(len: usize, frame: u64) -> Vec<u8> {
    let mut x = 0x9e37_79b9_7f4a_7c15u64 ^ frame.wrapping_mul(0x2545_f491_4f6c_dd1d);
    (0..len)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((i / 7) as u64 + frame + (x & 0x03)) as u8
        })
        .collect()
}

fn header(stamp: Time, frame: &str) -> interfaces::std_msgs::msg::Header {
    interfaces::std_msgs::msg::Header {
        stamp,
        frame_id: frame.to_owned(),
    }
}

fn main() -> anyhow::Result<()> {
    let mut seconds = 60.0f64;
    let mut out: Option<PathBuf> = None;
    let mut keep = false;
    let mut typed = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seconds" => seconds = args.next().context("--seconds needs a value")?.parse()?,
            "--out" => out = Some(args.next().context("--out needs a value")?.into()),
            "--keep" => keep = true,
            "--typed" => typed = true,
            other => {
                bail!(
                    "unknown argument {other} (bag_bench [--seconds S] [--out DIR] [--keep] [--typed])"
                )
            }
        }
    }
    let exe = std::env::current_exe()?;
    let bag_bin = exe.with_file_name("bag");
    if !bag_bin.is_file() {
        bail!(
            "{} not found (cargo build --release -p bag_tool)",
            bag_bin.display()
        );
    }
    let out = out
        .unwrap_or_else(|| std::env::temp_dir().join(format!("bag_bench_{}", std::process::id())));
    let domain = std::env::var("ROS_DOMAIN_ID").unwrap_or_else(|_| "77".into());
    let topics = [
        COLOR,
        DEPTH,
        COLOR_INFO,
        DEPTH_INFO,
        "/joint_states",
        "/tf",
        "/tf_static",
        "/strawberry/detections",
        "/spectrometer/reading",
        "/clock",
    ];

    // The node first, so its writers exist when the recorder looks.
    let domain_id: u16 = domain
        .parse()
        .map_err(|_| anyhow::anyhow!("ROS_DOMAIN_ID must be a number, got '{domain}'"))?;
    let mut node = Node::<NoParams>::in_domain("bag_bench", Vec::<String>::new(), domain_id)?;
    let info = |frame: &str, stamp: Time| CameraInfo {
        header: header(stamp, frame),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        ..Default::default()
    };
    let mut streams: Vec<Box<dyn Tick>> = vec![
        stream(
            &mut node,
            typed,
            COLOR,
            QosClass::SensorData,
            30.0,
            |i, stamp| Image {
                header: header(stamp, "camera_color_optical_frame"),
                height: 480,
                width: 640,
                encoding: "rgb8".into(),
                is_bigendian: 0,
                step: 640 * 3,
                data: pixels(640 * 480 * 3, i),
            },
        )?,
        stream(
            &mut node,
            typed,
            DEPTH,
            QosClass::SensorData,
            30.0,
            |i, stamp| Image {
                header: header(stamp, "camera_color_optical_frame"),
                height: 480,
                width: 640,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: 640 * 2,
                data: pixels(640 * 480 * 2, i + 1000),
            },
        )?,
        stream(
            &mut node,
            typed,
            COLOR_INFO,
            QosClass::Reliable,
            30.0,
            move |_, s| info("camera_color_optical_frame", s),
        )?,
        stream(
            &mut node,
            typed,
            DEPTH_INFO,
            QosClass::Reliable,
            30.0,
            move |_, s| info("camera_color_optical_frame", s),
        )?,
        stream(
            &mut node,
            typed,
            "/joint_states",
            QosClass::Reliable,
            50.0,
            |i, stamp| JointState {
                header: header(stamp, ""),
                name: (1..=5).map(|j| format!("j{j}")).collect(),
                position: (0..5).map(|j| (i as f64 * 0.01 + j as f64).sin()).collect(),
                velocity: vec![0.0; 5],
                effort: vec![],
            },
        )?,
        stream(&mut node, typed, "/tf", QosClass::Tf, 50.0, |i, stamp| {
            TFMessage {
                transforms: (0..3)
                    .map(|k| {
                        let mut t = TransformStamped::sample((i + k) as u32);
                        t.header = header(stamp.clone(), "base_link");
                        t
                    })
                    .collect(),
            }
        })?,
        stream(
            &mut node,
            typed,
            "/strawberry/detections",
            QosClass::Reliable,
            10.0,
            |i, stamp| {
                let mut d = StrawberryDetectionArray::sample(i as u32);
                d.header = header(stamp, "camera_color_optical_frame");
                d
            },
        )?,
        stream(
            &mut node,
            typed,
            "/spectrometer/reading",
            QosClass::Reliable,
            10.0,
            |i, stamp| {
                let mut r = SpectrometerReading::sample(i as u32);
                r.header = header(stamp, "spectrometer");
                r
            },
        )?,
        stream(
            &mut node,
            typed,
            "/clock",
            QosClass::Clock,
            100.0,
            |_, stamp| Clock { clock: stamp },
        )?,
    ];
    let tf_static = node.publisher::<TFMessage>("/tf_static", QosClass::Latched)?;

    let log = Arc::new(Mutex::new(String::new()));
    let mut rec = Command::new(&bag_bin)
        .args(["record", "-o"])
        .arg(&out)
        .args(topics)
        .env("ROS_DOMAIN_ID", &domain)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {}", bag_bin.display()))?;
    let stderr = rec.stderr.take().expect("piped");
    let log_w = Arc::clone(&log);
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let mut l = log_w.lock().expect("log");
            l.push_str(&line);
            l.push('\n');
        }
    });
    // Wait for the recorder to subscribe to everything, then give matching a moment.
    let t0 = Instant::now();
    loop {
        let text = log.lock().expect("log").clone();
        let subscribed = topics
            .iter()
            .filter(|t| text.contains(&format!("subscribed to {t} ")))
            .count();
        // /tf_static has no sample yet but its writer is discovered like the others.
        if subscribed == topics.len() {
            break;
        }
        if t0.elapsed() > Duration::from_secs(30) || rec.try_wait()?.is_some() {
            let _ = rec.kill();
            bail!("the recorder did not subscribe to every topic:\n{text}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));

    eprintln!(
        "bag_bench: publishing for {seconds} s, recording to {}",
        out.display()
    );
    let start = Instant::now();
    for s in streams.iter_mut() {
        s.start(start);
    }
    let stamp_of = |t: Instant| {
        let d = t.duration_since(start);
        Time {
            sec: d.as_secs() as i32,
            nanosec: d.subsec_nanos(),
        }
    };
    let mut static_sent = 0u64;
    if tf_static
        .publish(TFMessage {
            transforms: vec![TransformStamped::sample(1)],
        })
        .is_ok()
    {
        static_sent += 1;
    }
    let end = start + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        let now = Instant::now();
        let mut any = false;
        for s in streams.iter_mut() {
            any |= s.tick(now, stamp_of(now));
        }
        if !any {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let wall = start.elapsed().as_secs_f64();
    // Let the last samples arrive (reliable repairs included), then stop the recorder.
    std::thread::sleep(Duration::from_secs(3));
    let pid = rec.id().to_string();
    Command::new("kill").args(["-INT", &pid]).status()?;
    let status = rec.wait()?;
    let _ = reader.join();
    if !status.success() {
        bail!(
            "the recorder exited with {status}:\n{}",
            log.lock().expect("log")
        );
    }

    let bag = BagReader::open(&out)?;
    let mut recorded = std::collections::BTreeMap::new();
    for m in bag.messages(&ReadFilter::default())? {
        *recorded.entry(m?.topic.to_string()).or_insert(0u64) += 1;
    }
    let size: u64 = bag
        .files()
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let (_, uncompressed, chunks) = bag.chunk_sizes();
    println!(
        "bag bench: {seconds:.0} s of publishing ({wall:.1} s wall), bag {:.1} MB on disk ({:.1} MB in {chunks} chunks uncompressed)",
        size as f64 / 1e6,
        uncompressed as f64 / 1e6
    );
    println!(
        "{:<45} {:>9} {:>9} {:>6} {:>7}",
        "topic", "published", "recorded", "lost", "Hz"
    );
    let mut lost_total = 0i64;
    let mut rows: Vec<(&str, u64, u64)> = streams
        .iter()
        .map(|s| {
            let (sent, failed) = s.counts();
            if failed > 0 {
                eprintln!("bag_bench: {} publish errors on {}", failed, s.topic());
            }
            (s.topic(), sent, 0)
        })
        .collect();
    rows.push(("/tf_static", static_sent, 0));
    for (topic, sent, rec) in rows.iter_mut() {
        *rec = recorded.get(*topic).copied().unwrap_or(0);
        let lost = *sent as i64 - *rec as i64;
        lost_total += lost.abs();
        println!(
            "{topic:<45} {sent:>9} {rec:>9} {lost:>6} {:>7.1}",
            *rec as f64 / wall
        );
    }
    if !keep {
        let _ = std::fs::remove_dir_all(&out);
    }
    if lost_total != 0 {
        bail!("published and recorded counts differ");
    }
    println!("bag bench: every published message was recorded");
    Ok(())
}
