//! Reading a bag: metadata, topics, and messages in log-time order through the MCAP index.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::BagError;
use crate::metadata::{BagMetadata, METADATA_FILE, TopicInfo, TopicWithCount};
use crate::qos::profiles_from_yaml;

/// One message as stored: topic, type, times (ns since the epoch) and the CDR bytes with
/// their encapsulation header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    pub topic: Arc<str>,
    pub type_name: Arc<str>,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Which messages to read.
#[derive(Debug, Clone, Default)]
pub struct ReadFilter {
    /// Only these topics (all when `None`).
    pub topics: Option<Vec<String>>,
    /// Only messages logged at or after this time (ns since the epoch).
    pub start: Option<u64>,
    /// Only messages logged before this time.
    pub end: Option<u64>,
}

struct McapFile {
    path: PathBuf,
    summary: mcap::Summary,
}

pub struct BagReader {
    dir: PathBuf,
    metadata: BagMetadata,
    files: Vec<McapFile>,
}

fn read_summary(path: &Path) -> Result<mcap::Summary, BagError> {
    let mut file = File::open(path).map_err(|e| BagError::io(path, e))?;
    let size = file.metadata().map_err(|e| BagError::io(path, e))?.len();
    let mut magic = [0u8; 8];
    if size < 8 || file.read_exact(&mut magic).is_err() || magic[..] != *mcap::MAGIC {
        return Err(BagError::NotABag(
            path.display().to_string(),
            "not an MCAP file (bad magic)".into(),
        ));
    }
    file.seek(SeekFrom::Start(0))
        .map_err(|e| BagError::io(path, e))?;
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| match e {
            mcap::McapError::BadMagic | mcap::McapError::UnexpectedEof => {
                BagError::Unfinished(path.display().to_string())
            }
            e => BagError::Corrupt(path.display().to_string(), e.to_string()),
        })?;
        match event {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file
                    .read(reader.insert(n))
                    .map_err(|e| BagError::io(path, e))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| BagError::io(path, e))?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader
        .finish()
        .ok_or_else(|| BagError::Unfinished(path.display().to_string()))
}

/// Topics of one MCAP summary, as metadata.yaml would list them.
pub(crate) fn topics_of(summary: &mcap::Summary) -> Result<Vec<TopicWithCount>, BagError> {
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    let counts = summary
        .stats
        .as_ref()
        .map(|s| s.channel_message_counts.clone())
        .unwrap_or_default();
    channels
        .into_iter()
        .map(|c| {
            Ok(TopicWithCount {
                topic_metadata: topic_info_of(c)?,
                message_count: counts.get(&c.id).copied().unwrap_or(0),
            })
        })
        .collect()
}

pub(crate) fn topic_info_of(c: &mcap::Channel<'_>) -> Result<TopicInfo, BagError> {
    let qos = c
        .metadata
        .get("offered_qos_profiles")
        .map(|t| profiles_from_yaml(t))
        .transpose()?
        .unwrap_or_default();
    Ok(TopicInfo {
        name: c.topic.clone(),
        type_name: c
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        serialization_format: c.message_encoding.clone(),
        offered_qos_profiles: qos,
        type_description_hash: c
            .metadata
            .get("topic_type_hash")
            .cloned()
            .unwrap_or_default(),
    })
}

impl BagReader {
    /// Opens a bag directory (with metadata.yaml), or a single `.mcap` file.
    pub fn open(path: &Path) -> Result<Self, BagError> {
        if !path.exists() {
            return Err(BagError::NotABag(
                path.display().to_string(),
                "no such file or directory".into(),
            ));
        }
        if path.is_file() {
            let summary = read_summary(path)?;
            let topics = topics_of(&summary)?;
            let (start, end) = summary
                .stats
                .as_ref()
                .map(|s| (s.message_start_time, s.message_end_time))
                .unwrap_or((0, 0));
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let metadata = BagMetadata::single_file(&name, topics, start, end);
            return Ok(BagReader {
                dir: path.parent().unwrap_or(Path::new(".")).to_owned(),
                metadata,
                files: vec![McapFile {
                    path: path.to_owned(),
                    summary,
                }],
            });
        }
        let meta_path = path.join(METADATA_FILE);
        if !meta_path.is_file() {
            return Err(BagError::NotABag(
                path.display().to_string(),
                format!(
                    "no {METADATA_FILE} (a recording that was killed? `bag repair {}` rebuilds it)",
                    path.display()
                ),
            ));
        }
        let metadata = BagMetadata::read(path)?;
        if metadata.storage_identifier != "mcap" {
            return Err(BagError::NotABag(
                path.display().to_string(),
                format!(
                    "storage '{}' is not supported (only mcap)",
                    metadata.storage_identifier
                ),
            ));
        }
        let mut files = Vec::new();
        for rel in &metadata.relative_file_paths {
            // rosbag2 stores names relative to the bag directory (older versions with it).
            let name = Path::new(rel).file_name().unwrap_or_default();
            let file = path.join(name);
            if !file.is_file() {
                return Err(BagError::NotABag(
                    path.display().to_string(),
                    format!("{} lists {rel}, which is missing", METADATA_FILE),
                ));
            }
            files.push(McapFile {
                summary: read_summary(&file)?,
                path: file,
            });
        }
        Ok(BagReader {
            dir: path.to_owned(),
            metadata,
            files,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn metadata(&self) -> &BagMetadata {
        &self.metadata
    }

    /// The topics with their message counts (from metadata.yaml).
    pub fn topics(&self) -> &[TopicWithCount] {
        &self.metadata.topics_with_message_count
    }

    pub fn files(&self) -> Vec<PathBuf> {
        self.files.iter().map(|f| f.path.clone()).collect()
    }

    /// Compressed and uncompressed byte counts of the chunks, and the chunk count.
    pub fn chunk_sizes(&self) -> (u64, u64, usize) {
        let mut c = 0;
        let mut u = 0;
        let mut n = 0;
        for f in &self.files {
            for ci in &f.summary.chunk_indexes {
                c += ci.compressed_size;
                u += ci.uncompressed_size;
                n += 1;
            }
        }
        (c, u, n)
    }

    /// The schema text stored for a type.
    pub fn definition(&self, type_name: &str) -> Option<String> {
        self.files.iter().find_map(|f| {
            f.summary
                .schemas
                .values()
                .find(|s| s.name == type_name)
                .map(|s| String::from_utf8_lossy(&s.data).into_owned())
        })
    }

    /// Messages in log-time order (files one after another, as rosbag2 splits them).
    pub fn messages(&self, filter: &ReadFilter) -> Result<Messages, BagError> {
        if let Some(topics) = &filter.topics {
            for t in topics {
                if self.metadata.topic(t).is_none() {
                    let known: Vec<&str> = self
                        .topics()
                        .iter()
                        .map(|t| t.topic_metadata.name.as_str())
                        .collect();
                    return Err(BagError::UnknownTopic(t.clone(), known.join(", ")));
                }
            }
        }
        Ok(Messages {
            pending: self
                .files
                .iter()
                .map(|f| (f.path.clone(), f.summary.clone()))
                .collect(),
            current: None,
            filter: filter.clone(),
            buffer: Vec::new(),
            done: false,
        })
    }
}

struct OpenFile {
    path: PathBuf,
    file: File,
    reader: IndexedReader,
    channels: HashMap<u16, (Arc<str>, Arc<str>)>,
}

/// Iterator over [`BagMessage`]s; a read error ends it after being yielded once.
pub struct Messages {
    pending: VecDeque<(PathBuf, mcap::Summary)>,
    current: Option<OpenFile>,
    filter: ReadFilter,
    buffer: Vec<u8>,
    done: bool,
}

impl Messages {
    fn open_next(&mut self) -> Result<bool, BagError> {
        let Some((path, summary)) = self.pending.pop_front() else {
            return Ok(false);
        };
        let file = File::open(&path).map_err(|e| BagError::io(&path, e))?;
        let mut options = IndexedReaderOptions::new();
        if let Some(topics) = &self.filter.topics {
            options = options.include_topics(topics.iter().cloned().collect::<BTreeSet<_>>());
        }
        if let Some(start) = self.filter.start {
            options = options.starting_at(start);
        }
        if let Some(end) = self.filter.end {
            options = options.ending_before(end);
        }
        let reader = IndexedReader::new_with_options(&summary, options)
            .map_err(|e| BagError::Corrupt(path.display().to_string(), e.to_string()))?;
        let channels = summary
            .channels
            .values()
            .map(|c| {
                let ty = c.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
                (c.id, (Arc::from(c.topic.as_str()), Arc::from(ty)))
            })
            .collect();
        self.current = Some(OpenFile {
            path,
            file,
            reader,
            channels,
        });
        Ok(true)
    }

    fn next_inner(&mut self) -> Result<Option<BagMessage>, BagError> {
        loop {
            if self.current.is_none() && !self.open_next()? {
                return Ok(None);
            }
            let cur = self.current.as_mut().expect("opened above");
            let corrupt = |e: mcap::McapError, p: &Path| {
                BagError::Corrupt(p.display().to_string(), e.to_string())
            };
            match cur.reader.next_event() {
                None => {
                    self.current = None;
                }
                Some(Err(e)) => return Err(corrupt(e, &cur.path)),
                Some(Ok(IndexedReadEvent::ReadChunkRequest { offset, length })) => {
                    self.buffer.resize(length, 0);
                    cur.file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| cur.file.read_exact(&mut self.buffer))
                        .map_err(|e| BagError::io(&cur.path, e))?;
                    cur.reader
                        .insert_chunk_record_data(offset, &self.buffer)
                        .map_err(|e| corrupt(e, &cur.path))?;
                }
                Some(Ok(IndexedReadEvent::Message { header, data })) => {
                    let (topic, type_name) = cur
                        .channels
                        .get(&header.channel_id)
                        .cloned()
                        .ok_or_else(|| {
                            BagError::Corrupt(
                                cur.path.display().to_string(),
                                format!("message on unknown channel {}", header.channel_id),
                            )
                        })?;
                    return Ok(Some(BagMessage {
                        topic,
                        type_name,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data: data.to_vec(),
                    }));
                }
            }
        }
    }
}

impl Iterator for Messages {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.next_inner() {
            Ok(Some(m)) => Some(Ok(m)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}
