//! `bag play`: publish a bag's messages with the QoS they were recorded with, at the
//! recorded pace (times a rate factor), optionally publishing the bag time on `/clock`.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use bag::{BagReader, ReadFilter, TopicWithCount};
use interfaces::builtin_interfaces::msg::Time;
use interfaces::rosgraph_msgs::msg::Clock;
use node_runtime::raw::{RawPublisher, RawQos};
use node_runtime::{NoParams, Node, QosClass};

#[derive(clap::Args, Debug)]
pub struct PlayArgs {
    /// The bag directory (or one .mcap file).
    bag: PathBuf,
    /// Playback speed factor (2.0 = twice as fast).
    #[arg(short, long, default_value_t = 1.0)]
    rate: f64,
    /// Start again from the beginning at the end, until SIGINT.
    #[arg(short, long = "loop")]
    looping: bool,
    /// Publish the bag's time on /clock (rosgraph_msgs/msg/Clock) at HZ (default 40).
    #[arg(long, num_args = 0..=1, default_missing_value = "40", value_name = "HZ")]
    clock: Option<f64>,
    /// Publish topic FROM as TO (FROM:=TO); repeatable.
    #[arg(long = "remap", short = 'm', value_name = "FROM:=TO")]
    remaps: Vec<String>,
    /// Skip the first S seconds of the bag.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    start_offset: f64,
    /// Play only these topics.
    #[arg(long, num_args = 1..)]
    topics: Vec<String>,
    /// Wait S seconds after creating the publishers (for discovery) before playing.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    delay: f64,
}

/// The QoS to offer: what the recorded publishers offered (reliable / transient local only
/// when all of them were), keep-last of at least 10.
pub(crate) fn playback_qos(topic: &TopicWithCount) -> RawQos {
    let offered = &topic.topic_metadata.offered_qos_profiles;
    if offered.is_empty() {
        return RawQos::new(true, false, Some(10));
    }
    let depth = offered
        .iter()
        .map(|q| q.depth as usize)
        .max()
        .unwrap_or(0)
        .max(10);
    let mut qos = RawQos::new(
        offered.iter().all(|q| q.is_reliable()),
        offered.iter().all(|q| q.is_transient_local()),
        Some(depth),
    );
    let finite = |t: &bag::QosTime| {
        (!t.is_infinite() && t.as_nanos() > 0).then(|| Duration::from_nanos(t.as_nanos() as u64))
    };
    qos.deadline = finite(&offered[0].deadline);
    qos.lifespan = finite(&offered[0].lifespan);
    qos
}

fn parse_remaps(remaps: &[String]) -> anyhow::Result<HashMap<String, String>> {
    let mut out = HashMap::new();
    for r in remaps {
        let Some((from, to)) = r.split_once(":=") else {
            bail!("--remap '{r}' is not FROM:=TO");
        };
        if !from.starts_with('/') || !to.starts_with('/') || to.len() < 2 {
            bail!("--remap '{r}': both names must be absolute topic names");
        }
        out.insert(from.to_owned(), to.to_owned());
    }
    Ok(out)
}

fn to_time(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

pub fn run(args: PlayArgs, ros_argv: Vec<String>) -> anyhow::Result<()> {
    if !(args.rate > 0.0 && args.rate.is_finite()) {
        bail!("--rate must be a positive number, got {}", args.rate);
    }
    if let Some(hz) = args.clock
        && !(hz > 0.0 && hz.is_finite())
    {
        bail!("--clock rate must be a positive number of Hz, got {hz}");
    }
    if args.start_offset.is_nan() || args.start_offset < 0.0 {
        bail!("--start-offset must be >= 0");
    }
    if args.delay.is_nan() || args.delay < 0.0 {
        bail!("--delay must be >= 0");
    }
    let remaps = parse_remaps(&args.remaps)?;
    let reader = BagReader::open(&args.bag)
        .with_context(|| format!("cannot play {}", args.bag.display()))?;
    let topics: Vec<TopicWithCount> = if args.topics.is_empty() {
        reader.topics().to_vec()
    } else {
        let mut v = Vec::new();
        for t in &args.topics {
            match reader.metadata().topic(t) {
                Some(t) => v.push(t.clone()),
                None => {
                    let known: Vec<&str> = reader
                        .topics()
                        .iter()
                        .map(|t| t.topic_metadata.name.as_str())
                        .collect();
                    bail!("unknown topic '{t}' (the bag has: {})", known.join(", "));
                }
            }
        }
        v
    };
    for from in remaps.keys() {
        if reader.metadata().topic(from).is_none() {
            bail!("--remap {from}: the bag has no such topic");
        }
    }
    let mut node = Node::<NoParams>::from_args("rosbag2_player", ros_argv)?;
    let mut publishers = HashMap::new();
    for t in &topics {
        let name = &t.topic_metadata.name;
        let ty = &t.topic_metadata.type_name;
        let dds_type = bag::dds_type_name(ty)
            .with_context(|| format!("{name}: '{ty}' is not a ROS type name"))?;
        let out = remaps.get(name).cloned().unwrap_or_else(|| name.clone());
        let qos = playback_qos(t);
        let p = RawPublisher::new(node.context(), &out, &dds_type, &qos)?.block_when_full(true);
        eprintln!(
            "bag: {name}{} [{ty}] ({}, {})",
            if out != *name {
                format!(" -> {out}")
            } else {
                String::new()
            },
            if qos.reliable {
                "reliable"
            } else {
                "best effort"
            },
            if qos.transient_local {
                "transient local"
            } else {
                "volatile"
            }
        );
        publishers.insert(name.clone(), (p, 0u64));
    }
    let clock = match args.clock {
        Some(hz) => Some((
            node.publisher::<Clock>("/clock", QosClass::Clock)?,
            Duration::from_secs_f64(1.0 / hz),
        )),
        None => None,
    };
    let filter = ReadFilter {
        topics: Some(
            topics
                .iter()
                .map(|t| t.topic_metadata.name.clone())
                .collect(),
        ),
        start: None,
        end: None,
    };
    let bag_start = reader.metadata().starting_time.nanoseconds_since_epoch;
    let start = bag_start + (args.start_offset * 1e9) as u64;
    let filter = ReadFilter {
        start: Some(start),
        ..filter
    };
    if args.delay > 0.0 {
        sleep_while_ok(&node, Duration::from_secs_f64(args.delay));
    }
    let mut errors = 0u64;
    let mut clock_count = 0u64;
    'outer: loop {
        let t0 = Instant::now();
        let mut next_clock = t0;
        let bag_time =
            |now: Instant| start + (now.duration_since(t0).as_secs_f64() * args.rate * 1e9) as u64;
        for msg in reader.messages(&filter)? {
            let msg = msg?;
            let due = t0
                + Duration::from_secs_f64(
                    msg.log_time.saturating_sub(start) as f64 / 1e9 / args.rate,
                );
            loop {
                if !node.ok() {
                    break 'outer;
                }
                let now = Instant::now();
                if let Some((clock_pub, period)) = &clock
                    && now >= next_clock
                {
                    let t = bag_time(now).min(msg.log_time);
                    if clock_pub.publish(Clock { clock: to_time(t) }).is_ok() {
                        clock_count += 1;
                    }
                    next_clock += *period;
                }
                if now >= due {
                    break;
                }
                let mut wait = due - now;
                if clock.is_some() {
                    wait = wait.min(next_clock.saturating_duration_since(now));
                }
                std::thread::sleep(wait.min(Duration::from_millis(20)));
            }
            if let Some((p, n)) = publishers.get_mut(&*msg.topic) {
                match p.publish(&msg.data) {
                    Ok(()) => *n += 1,
                    Err(e) => {
                        errors += 1;
                        if errors <= 10 {
                            eprintln!("bag: error: {}: {e}", msg.topic);
                        }
                    }
                }
            }
        }
        if !args.looping || !node.ok() {
            break;
        }
    }
    // Give reliable readers a moment to get the last samples before the writers go.
    sleep_while_ok(&node, Duration::from_millis(300));
    let total: u64 = publishers.values().map(|(_, n)| n).sum();
    eprintln!("bag: published {total} messages");
    let mut names: Vec<_> = publishers.iter().collect();
    names.sort_by(|a, b| a.0.cmp(b.0));
    for (name, (p, n)) in names {
        eprintln!("bag:   {n:>8}  {}", p.topic());
        let _ = name;
    }
    if clock.is_some() {
        eprintln!("bag:   {clock_count:>8}  /clock");
    }
    if errors > 0 {
        bail!("{errors} messages could not be published");
    }
    Ok(())
}

fn sleep_while_ok(node: &Node<NoParams>, d: Duration) {
    let end = Instant::now() + d;
    while node.ok() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10));
    }
}
