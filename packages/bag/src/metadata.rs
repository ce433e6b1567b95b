//! `metadata.yaml` (`rosbag2_bagfile_information`, version 9 as Jazzy writes it).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::BagError;
use crate::qos::{Qos, profiles_from_value};

/// The metadata version Jazzy writes.
pub const METADATA_VERSION: u32 = 9;
pub const METADATA_FILE: &str = "metadata.yaml";

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Nanoseconds {
    pub nanoseconds: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SinceEpoch {
    pub nanoseconds_since_epoch: u64,
}

/// One topic as metadata.yaml and the MCAP channel describe it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicInfo {
    pub name: String,
    /// `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Always `cdr` for bags this crate writes.
    pub serialization_format: String,
    #[serde(deserialize_with = "de_profiles", default)]
    pub offered_qos_profiles: Vec<Qos>,
    /// `RIHS01_<sha256>`, or empty when the publisher did not send one (rustdds does not).
    #[serde(default)]
    pub type_description_hash: String,
}

impl TopicInfo {
    pub fn new(name: &str, type_name: &str, offered_qos_profiles: Vec<Qos>) -> Self {
        TopicInfo {
            name: name.to_owned(),
            type_name: type_name.to_owned(),
            serialization_format: "cdr".to_owned(),
            offered_qos_profiles,
            type_description_hash: String::new(),
        }
    }
}

fn de_profiles<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<Qos>, D::Error> {
    let v = serde_yaml::Value::deserialize(d)?;
    profiles_from_value(&v).map_err(serde::de::Error::custom)
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicWithCount {
    pub topic_metadata: TopicInfo,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileInfo {
    pub path: String,
    pub starting_time: SinceEpoch,
    pub duration: Nanoseconds,
    pub message_count: u64,
}

/// The body of `rosbag2_bagfile_information`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Nanoseconds,
    pub starting_time: SinceEpoch,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: String,
    #[serde(default)]
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub files: Vec<FileInfo>,
    #[serde(default)]
    pub custom_data: Option<std::collections::BTreeMap<String, String>>,
    #[serde(default)]
    pub ros_distro: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagMetadata,
}

impl BagMetadata {
    /// Metadata of one MCAP file with the given per-topic counts and time range.
    pub fn single_file(
        file_name: &str,
        topics: Vec<TopicWithCount>,
        start_ns: u64,
        end_ns: u64,
    ) -> Self {
        let count = topics.iter().map(|t| t.message_count).sum();
        let duration = Nanoseconds {
            nanoseconds: end_ns.saturating_sub(start_ns),
        };
        let starting_time = SinceEpoch {
            nanoseconds_since_epoch: start_ns,
        };
        BagMetadata {
            version: METADATA_VERSION,
            storage_identifier: "mcap".to_owned(),
            duration: duration.clone(),
            starting_time: starting_time.clone(),
            message_count: count,
            topics_with_message_count: topics,
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![file_name.to_owned()],
            files: vec![FileInfo {
                path: file_name.to_owned(),
                starting_time,
                duration,
                message_count: count,
            }],
            custom_data: None,
            ros_distro: "jazzy".to_owned(),
        }
    }

    /// The YAML of the body alone (what goes in the MCAP `rosbag2` metadata record).
    pub fn to_body_yaml(&self) -> Result<String, BagError> {
        serde_yaml::to_string(self).map_err(|source| BagError::Yaml {
            what: "bag metadata".into(),
            source,
        })
    }

    pub fn to_file_yaml(&self) -> Result<String, BagError> {
        serde_yaml::to_string(&MetadataFile {
            rosbag2_bagfile_information: self.clone(),
        })
        .map_err(|source| BagError::Yaml {
            what: METADATA_FILE.into(),
            source,
        })
    }

    pub fn from_file_yaml(text: &str) -> Result<Self, BagError> {
        let file: MetadataFile = serde_yaml::from_str(text).map_err(|source| BagError::Yaml {
            what: METADATA_FILE.into(),
            source,
        })?;
        let m = file.rosbag2_bagfile_information;
        if m.version > METADATA_VERSION {
            return Err(BagError::MetadataVersion {
                file: METADATA_FILE,
                version: m.version,
                supported: METADATA_VERSION,
            });
        }
        Ok(m)
    }

    pub fn read(dir: &Path) -> Result<Self, BagError> {
        let path = dir.join(METADATA_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| BagError::io(&path, e))?;
        Self::from_file_yaml(&text)
    }

    /// Written through a temporary file so a reader never sees half of it.
    pub fn write(&self, dir: &Path) -> Result<(), BagError> {
        let path = dir.join(METADATA_FILE);
        let tmp = dir.join(format!("{METADATA_FILE}.tmp"));
        std::fs::write(&tmp, self.to_file_yaml()?).map_err(|e| BagError::io(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| BagError::io(&path, e))
    }

    pub fn topic(&self, name: &str) -> Option<&TopicWithCount> {
        self.topics_with_message_count
            .iter()
            .find(|t| t.topic_metadata.name == name)
    }
}
