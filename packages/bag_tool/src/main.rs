//! `bag`: record, play, inspect and repair rosbag2 MCAP bags (what `ros2 bag` does, with no
//! ROS installation).
//!
//! ```text
//! bag record -o DIR [TOPIC...|--all]          SIGINT finishes the bag
//! bag play DIR [--rate F] [--loop] [--clock [HZ]] [--remap FROM:=TO]... [--start-offset S] [--topics T...]
//! bag info DIR
//! bag repair DIR
//! ```
//! ROS arguments go after `--ros-args` (`-r __node:=name`, `--log-level`); `ROS_DOMAIN_ID`
//! selects the domain.

mod info;
mod play;
mod record;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "bag",
    version,
    about = "rosbag2 (MCAP) record / play / info / repair"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Record topics (their types and QoS from DDS discovery) until SIGINT.
    Record(record::RecordArgs),
    /// Publish a bag's messages with their recorded QoS and timing.
    Play(play::PlayArgs),
    /// Print what a bag holds.
    Info {
        /// The bag directory (or one .mcap file).
        bag: PathBuf,
    },
    /// Rebuild a bag whose recorder was killed: keep every finished chunk, write the
    /// MCAP summary and metadata.yaml.
    Repair {
        /// The bag directory.
        bag: PathBuf,
    },
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    // The bag command line is what lies outside `--ros-args ... [--]`.
    let (_, own) = match node_runtime::RosArgs::parse(argv.iter().skip(1).cloned()) {
        Ok(split) => split,
        Err(e) => {
            eprintln!("bag: {e}");
            return ExitCode::from(2);
        }
    };
    let cli = match Cli::try_parse_from(std::iter::once(argv[0].clone()).chain(own)) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let ros_argv: Vec<String> = argv.into_iter().skip(1).collect();
    let result = match cli.command {
        Command::Record(args) => record::run(args, ros_argv),
        Command::Play(args) => play::run(args, ros_argv),
        Command::Info { bag } => info::run(&bag),
        Command::Repair { bag } => info::repair(&bag),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bag: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// bag QoS profiles from DDS discovery (history is not discovered: rosbag2 writes
/// `unknown`, depth 0, as rmw reports it).
pub(crate) fn bag_qos(q: &node_runtime::raw::RawQos) -> bag::Qos {
    use bag::{Durability, History, Liveliness, QosTime, Reliability};
    let t = |d: Option<std::time::Duration>| {
        d.map_or(QosTime::INFINITE, |d| QosTime::from_nanos(d.as_nanos()))
    };
    bag::Qos {
        history: History::Unknown,
        depth: 0,
        reliability: if q.reliable {
            Reliability::Reliable
        } else {
            Reliability::BestEffort
        },
        durability: if q.transient_local {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        },
        deadline: t(q.deadline),
        lifespan: t(q.lifespan),
        liveliness: match q.liveliness {
            node_runtime::raw::LivelinessKind::Automatic => Liveliness::Automatic,
            node_runtime::raw::LivelinessKind::ManualByParticipant => Liveliness::ManualByNode,
            node_runtime::raw::LivelinessKind::ManualByTopic => Liveliness::ManualByTopic,
        },
        liveliness_lease_duration: t(q.liveliness_lease),
        avoid_ros_namespace_conventions: false,
    }
}
