//! Repair of a recording that stopped without finishing its files (SIGKILL, power loss):
//! every record up to the first incomplete one is kept (a chunk only when it is whole and
//! its CRC matches), the MCAP file is rewritten with a summary and footer, and metadata.yaml
//! is rebuilt from the channels. The damaged original is kept beside it as `*.mcap.damaged`.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::BagError;
use crate::metadata::{BagMetadata, FileInfo, Nanoseconds, SinceEpoch, TopicInfo, TopicWithCount};
use crate::qos::profiles_from_yaml;
use crate::reader::BagReader;
use crate::writer::{BagWriter, WriterOptions};

/// What repair did to one MCAP file.
#[derive(Debug, Clone)]
pub struct FileRepair {
    pub file: String,
    /// The file had its summary and footer: left as it was.
    pub was_complete: bool,
    pub messages: u64,
    /// Messages in the file before repair that could not be recovered are unknown (a torn
    /// chunk's count is not stored anywhere); this says why reading stopped.
    pub stopped_at: Option<String>,
    /// The damaged original, kept.
    pub backup: Option<String>,
}

#[derive(Debug, Clone)]
pub struct RepairReport {
    pub files: Vec<FileRepair>,
    pub metadata_rebuilt: bool,
    pub metadata: BagMetadata,
}

impl RepairReport {
    /// Whether the bag was already whole (nothing was changed).
    pub fn nothing_to_do(&self) -> bool {
        !self.metadata_rebuilt && self.files.iter().all(|f| f.was_complete)
    }
}

fn mcap_files(dir: &Path) -> Result<Vec<String>, BagError> {
    if let Ok(m) = BagMetadata::read(dir) {
        let names: Vec<String> = m
            .relative_file_paths
            .iter()
            .filter_map(|p| {
                Path::new(p)
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
            })
            .collect();
        if !names.is_empty() && names.iter().all(|n| dir.join(n).is_file()) {
            return Ok(names);
        }
    }
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| BagError::io(dir, e))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str().map(str::to_owned))
        .filter(|n| n.ends_with(".mcap"))
        .collect();
    // rosbag2 names splits <name>_<index>.mcap: order by the index.
    names.sort_by_key(|n| {
        let stem = n.trim_end_matches(".mcap");
        let idx = stem
            .rsplit('_')
            .next()
            .and_then(|i| i.parse::<u64>().ok())
            .unwrap_or(u64::MAX);
        (idx, n.clone())
    });
    Ok(names)
}

/// Repairs the bag directory `dir` in place. A bag that is already whole is left alone.
pub fn repair(dir: &Path) -> Result<RepairReport, BagError> {
    if !dir.is_dir() {
        return Err(BagError::NotABag(
            dir.display().to_string(),
            "not a directory".into(),
        ));
    }
    let names = mcap_files(dir)?;
    if names.is_empty() {
        return Err(BagError::Unrecoverable(
            dir.display().to_string(),
            "no .mcap file in it".into(),
        ));
    }
    let mut files = Vec::new();
    let mut per_file = Vec::new();
    for name in &names {
        let path = dir.join(name);
        match BagReader::open(&path) {
            Ok(reader) => {
                let meta = reader.metadata().clone();
                files.push(FileRepair {
                    file: name.clone(),
                    was_complete: true,
                    messages: meta.message_count,
                    stopped_at: None,
                    backup: None,
                });
                per_file.push(meta);
            }
            Err(BagError::Unfinished(_)) | Err(BagError::Corrupt(..)) => {
                let (report, meta) = recover_file(dir, name)?;
                files.push(report);
                per_file.push(meta);
            }
            Err(e) => return Err(e),
        }
    }
    let merged = merge(&names, &per_file);
    let existing = BagMetadata::read(dir).ok();
    let all_complete = files.iter().all(|f| f.was_complete);
    let metadata_rebuilt =
        !(all_complete && existing.as_ref().is_some_and(|m| consistent(m, &merged)));
    let metadata = if metadata_rebuilt {
        merged.write(dir)?;
        merged
    } else {
        existing.expect("checked above")
    };
    Ok(RepairReport {
        files,
        metadata_rebuilt,
        metadata,
    })
}

/// metadata.yaml agrees with the files (topics, counts).
fn consistent(a: &BagMetadata, b: &BagMetadata) -> bool {
    a.message_count == b.message_count
        && a.relative_file_paths == b.relative_file_paths
        && a.topics_with_message_count.len() == b.topics_with_message_count.len()
        && a.topics_with_message_count.iter().all(|t| {
            b.topic(&t.topic_metadata.name).is_some_and(|u| {
                u.message_count == t.message_count && u.topic_metadata == t.topic_metadata
            })
        })
}

fn merge(names: &[String], parts: &[BagMetadata]) -> BagMetadata {
    let mut topics: Vec<TopicWithCount> = Vec::new();
    for p in parts {
        for t in &p.topics_with_message_count {
            match topics
                .iter_mut()
                .find(|u| u.topic_metadata.name == t.topic_metadata.name)
            {
                Some(u) => u.message_count += t.message_count,
                None => topics.push(t.clone()),
            }
        }
    }
    let nonempty: Vec<&BagMetadata> = parts.iter().filter(|p| p.message_count > 0).collect();
    let start = nonempty
        .iter()
        .map(|p| p.starting_time.nanoseconds_since_epoch)
        .min()
        .unwrap_or(0);
    let end = nonempty
        .iter()
        .map(|p| p.starting_time.nanoseconds_since_epoch + p.duration.nanoseconds)
        .max()
        .unwrap_or(0);
    let mut m = BagMetadata::single_file(&names[0], topics, start, end);
    m.relative_file_paths = names.to_vec();
    m.files = names
        .iter()
        .zip(parts)
        .map(|(n, p)| FileInfo {
            path: n.clone(),
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: p.starting_time.nanoseconds_since_epoch,
            },
            duration: Nanoseconds {
                nanoseconds: p.duration.nanoseconds,
            },
            message_count: p.message_count,
        })
        .collect();
    m
}

fn recover_file(dir: &Path, name: &str) -> Result<(FileRepair, BagMetadata), BagError> {
    let path = dir.join(name);
    let backup_name = format!("{name}.damaged");
    let backup: PathBuf = dir.join(&backup_name);
    if backup.exists() {
        return Err(BagError::Unrecoverable(
            path.display().to_string(),
            format!("{backup_name} exists from an earlier repair; move it away first"),
        ));
    }
    let size = std::fs::metadata(&path)
        .map_err(|e| BagError::io(&path, e))?
        .len();
    let mut input = File::open(&path).map_err(|e| BagError::io(&path, e))?;
    let mut magic = [0u8; 8];
    if input.read_exact(&mut magic).is_err() || magic[..] != *mcap::MAGIC {
        return Err(BagError::Unrecoverable(
            path.display().to_string(),
            "does not start with the MCAP magic".into(),
        ));
    }
    drop(input);
    std::fs::rename(&path, &backup).map_err(|e| BagError::io(&path, e))?;
    let mut input = File::open(&backup).map_err(|e| BagError::io(&backup, e))?;

    let mut writer = BagWriter::create_file(dir, name, &WriterOptions::default())?;
    writer.write_yaml = false;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            // A record cannot be longer than the file: caps what a torn length asks for.
            .with_record_length_limit(size as usize),
    );
    let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
    let mut channels = HashMap::new();
    let mut messages = 0u64;
    let mut stopped_at = None;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(e) => {
                stopped_at = Some(e.to_string());
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let read = input
                    .read(reader.insert(n))
                    .map_err(|e| BagError::io(&backup, e))?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => {
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        stopped_at = Some(e.to_string());
                        break;
                    }
                };
                match record {
                    Record::Schema { header, data } => {
                        schemas.insert(
                            header.id,
                            (header.name, String::from_utf8_lossy(&data).into_owned()),
                        );
                    }
                    Record::Channel(c) => {
                        if channels.contains_key(&c.id) {
                            continue;
                        }
                        let (type_name, text) =
                            schemas.get(&c.schema_id).cloned().unwrap_or_default();
                        let qos = c
                            .metadata
                            .get("offered_qos_profiles")
                            .map(|t| profiles_from_yaml(t))
                            .transpose()?
                            .unwrap_or_default();
                        let info = TopicInfo {
                            name: c.topic.clone(),
                            type_name,
                            serialization_format: c.message_encoding.clone(),
                            offered_qos_profiles: qos,
                            type_description_hash: c
                                .metadata
                                .get("topic_type_hash")
                                .cloned()
                                .unwrap_or_default(),
                        };
                        let id = writer.add_topic(info, Some(&text))?;
                        channels.insert(c.id, id);
                    }
                    Record::Message { header, data } => {
                        if let Some(&id) = channels.get(&header.channel_id) {
                            writer.write(id, header.log_time, header.publish_time, &data)?;
                            messages += 1;
                        }
                    }
                    Record::Footer(_) => break,
                    _ => {}
                }
            }
        }
    }
    let metadata = writer.finish()?;
    // The rewritten file must read back whole.
    let check = BagReader::open(&dir.join(name))?;
    if check.metadata().message_count != messages {
        return Err(BagError::Corrupt(
            name.to_owned(),
            format!(
                "repaired file holds {} messages, {messages} were written",
                check.metadata().message_count
            ),
        ));
    }
    Ok((
        FileRepair {
            file: name.to_owned(),
            was_complete: false,
            messages,
            stopped_at,
            backup: Some(backup_name),
        },
        metadata,
    ))
}
