//! rosbag2 bags in MCAP, as `ros2 bag record` (Jazzy, storage `mcap`) writes them, so that
//! `ros2 bag play`, Foxglove and the Python `rosbags` / `mcap-ros2-support` readers open them:
//!
//! - a directory with `metadata.yaml` (`rosbag2_bagfile_information`, version 9) and
//!   `<dir name>_0.mcap`;
//! - MCAP header profile `ros2`, zstd chunks, one schema per type (encoding `ros2msg`, the
//!   definition text with its dependencies), one channel per topic (message encoding `cdr`,
//!   metadata `offered_qos_profiles` and `topic_type_hash`), the `rosbag2` metadata record.
//!
//! [`BagWriter`] writes, [`BagReader`] iterates messages in log-time order, [`repair`] turns
//! a recording killed mid-write (no summary, no footer, a torn last chunk, no metadata.yaml)
//! into a valid bag holding every finished chunk. Pure: no DDS here.

pub mod metadata;
pub mod qos;
mod reader;
mod repair;
mod writer;

pub use metadata::{BagMetadata, METADATA_FILE, TopicInfo, TopicWithCount};
pub use qos::{Durability, History, Liveliness, Qos, QosTime, Reliability};
pub use reader::{BagMessage, BagReader, ReadFilter};
pub use repair::{RepairReport, repair};
pub use writer::{BagWriter, TopicId, WriterOptions};

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// YAML that did not parse or serialize; `what` names the document.
    #[error("YAML: {what}: {source}")]
    Yaml {
        what: String,
        #[source]
        source: serde_yaml::Error,
    },
    /// metadata.yaml of a version this reader does not know.
    #[error("{file}: version {version} is newer than {supported}")]
    MetadataVersion {
        file: &'static str,
        version: u32,
        supported: u32,
    },
    #[error(
        "no message definition for type '{0}' (not one of the stack's interfaces and none was given)"
    )]
    UnknownType(String),
    #[error("topic '{topic}' is already in the bag with type '{existing}', not '{requested}'")]
    TypeConflict {
        topic: String,
        existing: String,
        requested: String,
    },
    #[error("bag directory {0} already exists")]
    Exists(String),
    #[error("{0} is not a bag: {1}")]
    NotABag(String, String),
    #[error(
        "{0} was not finished (no MCAP summary: the recorder was killed?); run `bag repair` on the bag directory"
    )]
    Unfinished(String),
    #[error("corrupt bag {0}: {1}")]
    Corrupt(String, String),
    #[error("unknown topic '{0}' (the bag has: {1})")]
    UnknownTopic(String, String),
    #[error("nothing recoverable in {0}: {1}")]
    Unrecoverable(String, String),
}

impl BagError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        BagError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// `pkg::msg::dds_::Type_` (what DDS discovery carries) to `pkg/msg/Type`.
pub fn ros_type_name(dds_type: &str) -> Option<String> {
    let parts: Vec<&str> = dds_type.split("::").collect();
    match parts.as_slice() {
        [pkg, kind, "dds_", name] if !pkg.is_empty() && !kind.is_empty() => {
            let name = name.strip_suffix('_')?;
            (!name.is_empty()).then(|| format!("{pkg}/{kind}/{name}"))
        }
        _ => None,
    }
}

/// `pkg/msg/Type` to `pkg::msg::dds_::Type_`.
pub fn dds_type_name(ros_type: &str) -> Option<String> {
    let parts: Vec<&str> = ros_type.split('/').collect();
    match parts.as_slice() {
        [pkg, kind, name] if !pkg.is_empty() && !kind.is_empty() && !name.is_empty() => {
            Some(format!("{pkg}::{kind}::dds_::{name}_"))
        }
        _ => None,
    }
}

/// The `ros2msg` schema text for a type the stack knows (from `interfaces`).
pub fn known_definition(ros_type: &str) -> Option<&'static str> {
    interfaces::type_info(ros_type).map(|t| t.definition)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names() {
        assert_eq!(
            ros_type_name("sensor_msgs::msg::dds_::Image_").as_deref(),
            Some("sensor_msgs/msg/Image")
        );
        assert_eq!(ros_type_name("sensor_msgs::msg::Image"), None);
        assert_eq!(ros_type_name("garbage"), None);
        assert_eq!(
            dds_type_name("rosgraph_msgs/msg/Clock").as_deref(),
            Some("rosgraph_msgs::msg::dds_::Clock_")
        );
        assert_eq!(dds_type_name("Clock"), None);
        assert!(known_definition("sensor_msgs/msg/Image").is_some());
        assert!(known_definition("nope/msg/Nope").is_none());
    }
}
