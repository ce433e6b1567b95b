//! Writing a bag: the rosbag2 directory, one MCAP file with zstd chunks, and metadata.yaml
//! when the bag is finished.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::metadata::{BagMetadata, TopicInfo, TopicWithCount};
use crate::qos::profiles_to_yaml;
use crate::{BagError, known_definition};

/// `pkg/kind/Type` references (in field types and `MSG:` headers) written as `pkg/Type`,
/// the only form `ros2msg` parsers accept (rosidl's, hence mcap-ros2-support and Foxglove);
/// the generated definitions of action wrapper types name their parts with three parts.
pub(crate) fn ros2msg_schema(text: &str) -> String {
    fn two_part(t: &str) -> Option<String> {
        let (name, suffix) = match t.find('[') {
            Some(i) => t.split_at(i),
            None => (t, ""),
        };
        let parts: Vec<&str> = name.split('/').collect();
        (parts.len() == 3 && parts.iter().all(|p| !p.is_empty()))
            .then(|| format!("{}/{}{suffix}", parts[0], parts[2]))
    }
    let mut out = String::with_capacity(text.len());
    for (i, line) in text.split('\n').enumerate() {
        if i > 0 {
            out.push('\n');
        }
        if let Some(name) = line.strip_prefix("MSG: ") {
            match two_part(name.trim()) {
                Some(n) => {
                    out.push_str("MSG: ");
                    out.push_str(&n);
                }
                None => out.push_str(line),
            }
            continue;
        }
        let trimmed = line.trim_start();
        let first = trimmed.split_whitespace().next().unwrap_or("");
        match (first.starts_with('#'), two_part(first)) {
            (false, Some(n)) => {
                out.push_str(&line[..line.len() - trimmed.len()]);
                out.push_str(&n);
                out.push_str(&trimmed[first.len()..]);
            }
            _ => out.push_str(line),
        }
    }
    out
}

#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// zstd chunks (rosbag2's `--compression-mode` none; the storage compresses chunks).
    pub compress: bool,
    /// zstd level; 1 keeps up with two 640x480 streams at 30 Hz on one core.
    pub compression_level: u32,
    /// Target uncompressed chunk size in bytes.
    pub chunk_size: u64,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            compress: true,
            compression_level: 1,
            chunk_size: 4 * 1024 * 1024,
        }
    }
}

/// A topic added to a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

struct TopicState {
    info: TopicInfo,
    channel: u16,
    count: u64,
}

pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicState>,
    by_name: HashMap<String, TopicId>,
    schemas: HashMap<String, u16>,
    bounds: Option<(u64, u64)>,
    sequence: u32,
    /// Off for repair, which writes one metadata.yaml for all files.
    pub(crate) write_yaml: bool,
}

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist, as with `ros2 bag record -o`)
    /// and `<dir name>_0.mcap` in it.
    pub fn create(dir: &Path, options: &WriterOptions) -> Result<Self, BagError> {
        if dir.exists() {
            return Err(BagError::Exists(dir.display().to_string()));
        }
        let name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty())
            .ok_or_else(|| {
                BagError::NotABag(dir.display().to_string(), "no directory name".into())
            })?
            .to_owned();
        std::fs::create_dir_all(dir).map_err(|e| BagError::io(dir, e))?;
        let file_name = format!("{name}_0.mcap");
        Self::create_file(dir, &file_name, options)
    }

    /// Writes `file_name` inside an existing directory (used by repair).
    pub(crate) fn create_file(
        dir: &Path,
        file_name: &str,
        options: &WriterOptions,
    ) -> Result<Self, BagError> {
        let path = dir.join(file_name);
        let file = File::create(&path).map_err(|e| BagError::io(&path, e))?;
        let compression = options.compress.then_some(mcap::Compression::Zstd);
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("strawberry bag ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_level(options.compression_level)
            // One thread: the recorder has its own threads and the machine has 2 cores.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            .create(BufWriter::with_capacity(1 << 20, file))?;
        Ok(BagWriter {
            dir: dir.to_owned(),
            file_name: file_name.to_owned(),
            mcap: Some(mcap),
            topics: Vec::new(),
            by_name: HashMap::new(),
            schemas: HashMap::new(),
            bounds: None,
            sequence: 0,
            write_yaml: true,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn path(&self) -> PathBuf {
        self.dir.join(&self.file_name)
    }

    fn mcap(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.mcap.as_mut().expect("writer used after finish")
    }

    /// Adds a topic. The schema text is `definition`, else the stack's own definition of
    /// the type; a type with neither is refused ([`BagError::UnknownType`]). Adding a topic
    /// again with the same type returns the same id.
    pub fn add_topic(
        &mut self,
        info: TopicInfo,
        definition: Option<&str>,
    ) -> Result<TopicId, BagError> {
        if let Some(&id) = self.by_name.get(&info.name) {
            let existing = &self.topics[id.0].info.type_name;
            if *existing != info.type_name {
                return Err(BagError::TypeConflict {
                    topic: info.name,
                    existing: existing.clone(),
                    requested: info.type_name,
                });
            }
            return Ok(id);
        }
        let schema = match self.schemas.get(&info.type_name) {
            Some(&id) => id,
            None => {
                let text = definition
                    .or_else(|| known_definition(&info.type_name))
                    .ok_or_else(|| BagError::UnknownType(info.type_name.clone()))?;
                let type_name = info.type_name.clone();
                let text = ros2msg_schema(text);
                let id = self
                    .mcap()
                    .add_schema(&type_name, "ros2msg", text.as_bytes())?;
                self.schemas.insert(type_name, id);
                id
            }
        };
        let mut metadata = BTreeMap::new();
        metadata.insert(
            "offered_qos_profiles".to_owned(),
            profiles_to_yaml(&info.offered_qos_profiles)?,
        );
        metadata.insert(
            "topic_type_hash".to_owned(),
            info.type_description_hash.clone(),
        );
        let channel = self.mcap().add_channel(
            schema,
            &info.name.clone(),
            &info.serialization_format.clone(),
            &metadata,
        )?;
        let id = TopicId(self.topics.len());
        self.by_name.insert(info.name.clone(), id);
        self.topics.push(TopicState {
            info,
            channel,
            count: 0,
        });
        Ok(id)
    }

    pub fn topic_id(&self, name: &str) -> Option<TopicId> {
        self.by_name.get(name).copied()
    }

    /// Writes one serialized message (CDR with its 4-byte encapsulation header).
    /// `log_time` is the receive time, `publish_time` the send time, both ns since the epoch.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let state = self
            .topics
            .get_mut(topic.0)
            .ok_or_else(|| BagError::UnknownTopic(format!("#{}", topic.0), String::new()))?;
        state.count += 1;
        let channel = state.channel;
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        self.mcap().write_to_known_channel(&header, data)?;
        Ok(())
    }

    /// Closes the current chunk and pushes it to disk, so that a recorder killed later
    /// loses nothing before this point (`bag repair` recovers finished chunks).
    pub fn flush(&mut self) -> Result<(), BagError> {
        // Finishes the chunk and empties the BufWriter into the kernel, which keeps it
        // through a SIGKILL of this process.
        self.mcap().flush()?;
        Ok(())
    }

    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    pub fn counts(&self) -> Vec<(String, u64)> {
        self.topics
            .iter()
            .map(|t| (t.info.name.clone(), t.count))
            .collect()
    }

    fn metadata(&self) -> BagMetadata {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let topics = self
            .topics
            .iter()
            .map(|t| TopicWithCount {
                topic_metadata: t.info.clone(),
                message_count: t.count,
            })
            .collect();
        BagMetadata::single_file(&self.file_name, topics, start, end)
    }

    /// Writes the `rosbag2` metadata record, the MCAP summary and footer, then
    /// metadata.yaml. Returns the metadata.
    pub fn finish(mut self) -> Result<BagMetadata, BagError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<BagMetadata, BagError> {
        let metadata = self.metadata();
        let Some(mut mcap) = self.mcap.take() else {
            return Ok(metadata);
        };
        let mut record = BTreeMap::new();
        record.insert("serialized_metadata".to_owned(), metadata.to_body_yaml()?);
        record.insert("ros_distro".to_owned(), metadata.ros_distro.clone());
        mcap.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".to_owned(),
            metadata: record,
        })?;
        mcap.finish()?;
        let path = self.path();
        let mut inner = mcap.into_inner();
        inner.flush().map_err(|e| BagError::io(&path, e))?;
        let file = inner
            .into_inner()
            .map_err(|e| BagError::io(&path, e.into_error()))?;
        file.sync_all().map_err(|e| BagError::io(&path, e))?;
        if self.write_yaml {
            metadata.write(&self.dir)?;
        }
        Ok(metadata)
    }
}

impl Drop for BagWriter {
    /// A writer dropped without [`BagWriter::finish`] (an error path, a panic) still leaves
    /// a complete bag.
    fn drop(&mut self) {
        if self.mcap.is_some() {
            let _ = self.finish_inner();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ros2msg_schema;

    #[test]
    fn three_part_names_become_two_part() {
        let text = "unique_identifier_msgs/UUID goal_id\ncontrol_msgs/action/F_Feedback feedback\n  pkg/msg/T[] list # pkg/msg/T\n# a/b/c comment\n\n====\nMSG: control_msgs/action/F_Feedback\nint32 x";
        let want = "unique_identifier_msgs/UUID goal_id\ncontrol_msgs/F_Feedback feedback\n  pkg/T[] list # pkg/msg/T\n# a/b/c comment\n\n====\nMSG: control_msgs/F_Feedback\nint32 x";
        assert_eq!(ros2msg_schema(text), want);
    }
}
