//! `bag record`: subscribe to topics as discovery finds their publishers (type and QoS taken
//! from them, as rosbag2 does), hand every sample to a writer thread, finish on SIGINT.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use bag::{BagWriter, TopicInfo, WriterOptions};
use node_runtime::raw::{DiscoveredPublisher, RawQos, RawSubscription, discovered_publishers};
use node_runtime::{NoParams, Node};

#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    /// The bag directory to create (must not exist).
    #[arg(short, long)]
    output: PathBuf,
    /// Topics to record.
    topics: Vec<String>,
    /// Record every topic that has a publisher.
    #[arg(short, long, conflicts_with = "topics")]
    all: bool,
    /// Reader history depth per topic (samples waiting to be taken).
    #[arg(long, default_value_t = 500)]
    depth: usize,
    /// Seconds between discovery checks for new publishers.
    #[arg(long, default_value_t = 0.2)]
    discovery_period: f64,
    /// Stop by itself after this many seconds.
    #[arg(long)]
    max_duration: Option<f64>,
    /// Store chunks uncompressed.
    #[arg(long)]
    no_compression: bool,
}

enum ToWriter {
    Topic(TopicInfo),
    Message {
        topic: String,
        log_time: u64,
        publish_time: u64,
        data: Vec<u8>,
    },
    Flush,
}

struct Recorded {
    sub: RawSubscription,
}

/// The subscription QoS that matches every publisher seen (rosbag2's adaptive choice):
/// reliable only if all are, transient local only if all are.
fn subscription_qos(pubs: &[&DiscoveredPublisher], depth: usize) -> RawQos {
    RawQos::new(
        pubs.iter().all(|p| p.qos.reliable),
        pubs.iter().all(|p| p.qos.transient_local),
        Some(depth),
    )
}

pub fn run(args: RecordArgs, ros_argv: Vec<String>) -> anyhow::Result<()> {
    if args.topics.is_empty() && !args.all {
        bail!("name the topics to record, or --all");
    }
    for t in &args.topics {
        if !t.starts_with('/') {
            bail!("topic '{t}' must be an absolute name (start with '/')");
        }
    }
    if args.discovery_period.is_nan() || args.discovery_period <= 0.0 {
        bail!("--discovery-period must be > 0");
    }
    if args.depth == 0 {
        bail!("--depth must be > 0");
    }
    let options = WriterOptions {
        compress: !args.no_compression,
        ..Default::default()
    };
    // Create the bag first: a bad output path fails before any DDS.
    let writer = BagWriter::create(&args.output, &options)
        .with_context(|| format!("cannot record to {}", args.output.display()))?;
    let node = Node::<NoParams>::from_args("rosbag2_recorder", ros_argv)?;
    let wanted: Option<HashSet<String>> =
        (!args.all).then(|| args.topics.iter().cloned().collect());

    let (tx, rx) = mpsc::channel::<ToWriter>();
    let writer_thread = std::thread::Builder::new()
        .name("bag-writer".into())
        .spawn(move || write_loop(writer, rx))?;

    eprintln!(
        "bag: recording to {} ({})",
        args.output.display(),
        if args.all {
            "all topics".to_owned()
        } else {
            args.topics.join(" ")
        }
    );
    let started = Instant::now();
    let mut recorded: BTreeMap<String, Recorded> = BTreeMap::new();
    let mut refused: HashSet<String> = HashSet::new();
    let mut last_discovery = Instant::now() - Duration::from_secs(3600);
    let mut last_flush = Instant::now();
    let discovery_period = Duration::from_secs_f64(args.discovery_period);
    let mut writer_gone = false;
    loop {
        let stopping = !node.ok()
            || args
                .max_duration
                .is_some_and(|d| started.elapsed().as_secs_f64() >= d);
        if !stopping && last_discovery.elapsed() >= discovery_period {
            last_discovery = Instant::now();
            discover(
                &node,
                wanted.as_ref(),
                args.depth,
                &mut recorded,
                &mut refused,
                &tx,
            );
        }
        let mut busy = false;
        for (topic, r) in recorded.iter_mut() {
            // Bounded so that one busy topic cannot starve the others.
            for _ in 0..64 {
                match r.sub.take() {
                    Ok(Some(sample)) => {
                        busy = true;
                        let msg = ToWriter::Message {
                            topic: topic.clone(),
                            log_time: sample.received_ns,
                            publish_time: sample.source_ns.unwrap_or(sample.received_ns),
                            data: sample.data,
                        };
                        if tx.send(msg).is_err() {
                            writer_gone = true;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        tracing::warn!("{topic}: {e}");
                        break;
                    }
                }
            }
        }
        if writer_gone {
            break;
        }
        if last_flush.elapsed() >= Duration::from_secs(1) {
            last_flush = Instant::now();
            let _ = tx.send(ToWriter::Flush);
        }
        if stopping && !busy {
            break;
        }
        if !busy {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    drop(tx);
    let result = writer_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    let meta = result?;
    eprintln!(
        "bag: wrote {} messages on {} topics to {} ({:.1} s)",
        meta.message_count,
        meta.topics_with_message_count.len(),
        args.output.display(),
        started.elapsed().as_secs_f64()
    );
    for t in &meta.topics_with_message_count {
        eprintln!("bag:   {:>8}  {}", t.message_count, t.topic_metadata.name);
    }
    if let Some(w) = &wanted {
        for t in w {
            if !recorded.contains_key(t) {
                eprintln!("bag: warning: no publisher of {t} was seen; nothing recorded for it");
            }
        }
    }
    Ok(())
}

fn discover(
    node: &Node<NoParams>,
    wanted: Option<&HashSet<String>>,
    depth: usize,
    recorded: &mut BTreeMap<String, Recorded>,
    refused: &mut HashSet<String>,
    tx: &mpsc::Sender<ToWriter>,
) {
    let pubs = discovered_publishers(node.context());
    let mut by_topic: HashMap<&str, Vec<&DiscoveredPublisher>> = HashMap::new();
    for p in &pubs {
        by_topic.entry(p.topic.as_str()).or_default().push(p);
    }
    for (topic, ps) in by_topic {
        if recorded.contains_key(topic) || refused.contains(topic) {
            continue;
        }
        if wanted.is_some_and(|w| !w.contains(topic)) {
            continue;
        }
        let dds_type = ps[0].dds_type.clone();
        let Some(type_name) = bag::ros_type_name(&dds_type) else {
            eprintln!(
                "bag: error: {topic}: DDS type '{dds_type}' is not a ROS type name; not recorded"
            );
            refused.insert(topic.to_owned());
            continue;
        };
        if bag::known_definition(&type_name).is_none() {
            eprintln!(
                "bag: error: {topic}: no message definition for {type_name} (not one of the stack's interfaces); not recorded"
            );
            refused.insert(topic.to_owned());
            continue;
        }
        let same_type: Vec<&DiscoveredPublisher> = ps
            .iter()
            .copied()
            .filter(|p| p.dds_type == dds_type)
            .collect();
        let qos = subscription_qos(&same_type, depth);
        let sub = match RawSubscription::new(node.context(), topic, &dds_type, &qos) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("bag: error: {topic}: {e}");
                refused.insert(topic.to_owned());
                continue;
            }
        };
        let offered = same_type.iter().map(|p| crate::bag_qos(&p.qos)).collect();
        let info = TopicInfo::new(topic, &type_name, offered);
        eprintln!(
            "bag: subscribed to {topic} [{type_name}] ({}, {})",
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
        let _ = tx.send(ToWriter::Topic(info));
        recorded.insert(topic.to_owned(), Recorded { sub });
    }
}

fn write_loop(
    mut writer: BagWriter,
    rx: mpsc::Receiver<ToWriter>,
) -> anyhow::Result<bag::BagMetadata> {
    let mut ids = HashMap::new();
    let mut failed: Option<anyhow::Error> = None;
    for m in rx {
        let r: Result<(), bag::BagError> = match m {
            ToWriter::Topic(info) => {
                let name = info.name.clone();
                writer.add_topic(info, None).map(|id| {
                    ids.insert(name, id);
                })
            }
            ToWriter::Message {
                topic,
                log_time,
                publish_time,
                data,
            } => match ids.get(&topic) {
                Some(&id) => writer.write(id, log_time, publish_time, &data),
                None => Ok(()),
            },
            ToWriter::Flush => writer.flush(),
        };
        if let Err(e) = r {
            // Keep the bag valid: stop writing, finish what is there.
            failed = Some(e.into());
            break;
        }
    }
    let meta = writer.finish()?;
    match failed {
        Some(e) => Err(e.context("writing the bag failed (what was written before is kept)")),
        None => Ok(meta),
    }
}
