//! Type-erased topics: publish and take serialized CDR as it is on the wire, with any DDS
//! type name, and the publishers that DDS discovery knows about (topic, type, offered QoS).
//! What a recorder and a player need: the bytes never pass through a Rust type.
//!
//! The endpoints live on the node's participant (below ros2-client, which builds typed
//! endpoints only), so DDS matching works with every rmw; `ros2 node info` does not list
//! them under the node.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use ros2_client::Context;
use rustdds::no_key::{DataWriter, SimpleDataReader};
use rustdds::policy;
use rustdds::{
    QosPolicies, QosPolicyBuilder, RTPSEntity, Timestamp, TopicKind, WriteOptionsBuilder,
    bytes::Bytes,
};

use crate::RuntimeError;
use crate::service::{RawAdapter, RawPayload};

/// Liveliness kinds as DDS has them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LivelinessKind {
    Automatic,
    ManualByParticipant,
    ManualByTopic,
}

/// The QoS of a raw endpoint; `None` durations are infinite.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawQos {
    pub reliable: bool,
    pub transient_local: bool,
    /// Keep-last depth; `None` is keep-all.
    pub depth: Option<usize>,
    pub deadline: Option<Duration>,
    pub lifespan: Option<Duration>,
    pub liveliness: LivelinessKind,
    pub liveliness_lease: Option<Duration>,
}

impl RawQos {
    pub fn new(reliable: bool, transient_local: bool, depth: Option<usize>) -> Self {
        RawQos {
            reliable,
            transient_local,
            depth,
            deadline: None,
            lifespan: None,
            liveliness: LivelinessKind::Automatic,
            liveliness_lease: None,
        }
    }

    pub fn policies(&self) -> QosPolicies {
        let dur = |d: Option<Duration>| match d {
            Some(d) => rustdds::Duration::from_std(d),
            None => rustdds::Duration::INFINITE,
        };
        let lease_duration = dur(self.liveliness_lease);
        QosPolicyBuilder::new()
            .reliability(if self.reliable {
                policy::Reliability::Reliable {
                    max_blocking_time: rustdds::Duration::from_millis(100),
                }
            } else {
                policy::Reliability::BestEffort
            })
            .durability(if self.transient_local {
                policy::Durability::TransientLocal
            } else {
                policy::Durability::Volatile
            })
            .history(match self.depth {
                Some(depth) => policy::History::KeepLast {
                    depth: depth.clamp(1, i32::MAX as usize) as i32,
                },
                None => policy::History::KeepAll,
            })
            .deadline(policy::Deadline(dur(self.deadline)))
            .lifespan(policy::Lifespan {
                duration: dur(self.lifespan),
            })
            .liveliness(match self.liveliness {
                LivelinessKind::Automatic => policy::Liveliness::Automatic { lease_duration },
                LivelinessKind::ManualByParticipant => {
                    policy::Liveliness::ManualByParticipant { lease_duration }
                }
                LivelinessKind::ManualByTopic => {
                    policy::Liveliness::ManualByTopic { lease_duration }
                }
            })
            .build()
    }
}

/// A remote publisher as discovery describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiscoveredPublisher {
    /// The ROS topic name (`/a/b` for the DDS topic `rt/a/b`).
    pub topic: String,
    /// The DDS type name (`pkg::msg::dds_::Type_`).
    pub dds_type: String,
    /// What it offers; history is not part of discovery (`depth` is `None`).
    pub qos: RawQos,
    /// The writer's GUID, for telling publishers apart.
    pub guid: [u8; 16],
}

fn from_dds_duration(d: rustdds::Duration) -> Option<Duration> {
    (d != rustdds::Duration::INFINITE && d.to_nanoseconds() >= 0).then(|| d.to_std())
}

/// The ROS topics' publishers discovery has seen on this node's domain, other than this
/// participant's own.
pub fn discovered_publishers(context: &Context) -> Vec<DiscoveredPublisher> {
    let participant = context.domain_participant();
    let own = participant.guid().prefix;
    participant
        .discovered_writers()
        .into_iter()
        .filter(|w| w.writer_proxy.remote_writer_guid.prefix != own)
        .filter_map(|w| {
            let d = &w.publication_topic_data;
            let topic = d.topic_name.strip_prefix("rt")?.to_owned();
            if !topic.starts_with('/') {
                return None;
            }
            let (liveliness, liveliness_lease) = match d.liveliness {
                Some(policy::Liveliness::ManualByParticipant { lease_duration }) => (
                    LivelinessKind::ManualByParticipant,
                    from_dds_duration(lease_duration),
                ),
                Some(policy::Liveliness::ManualByTopic { lease_duration }) => (
                    LivelinessKind::ManualByTopic,
                    from_dds_duration(lease_duration),
                ),
                Some(policy::Liveliness::Automatic { lease_duration }) => {
                    (LivelinessKind::Automatic, from_dds_duration(lease_duration))
                }
                None => (LivelinessKind::Automatic, None),
            };
            let qos = RawQos {
                // DDS defaults when a policy is absent: writers are reliable, volatile.
                reliable: !matches!(d.reliability, Some(policy::Reliability::BestEffort)),
                transient_local: matches!(
                    d.durability,
                    Some(
                        policy::Durability::TransientLocal
                            | policy::Durability::Transient
                            | policy::Durability::Persistent
                    )
                ),
                depth: None,
                deadline: d.deadline.and_then(|x| from_dds_duration(x.0)),
                lifespan: d.lifespan.and_then(|x| from_dds_duration(x.duration)),
                liveliness,
                liveliness_lease,
            };
            Some(DiscoveredPublisher {
                topic,
                dds_type: d.type_name.clone(),
                qos,
                guid: w.writer_proxy.remote_writer_guid.to_bytes(),
            })
        })
        .collect()
}

fn dds_topic(
    context: &Context,
    topic: &str,
    dds_type: &str,
    qos: &QosPolicies,
) -> Result<rustdds::Topic, RuntimeError> {
    if !topic.starts_with('/') {
        return Err(RuntimeError::Name(format!(
            "raw topic '{topic}' must be fully resolved (start with '/')"
        )));
    }
    context
        .domain_participant()
        .create_topic(
            format!("rt{topic}"),
            dds_type.to_owned(),
            qos,
            TopicKind::NoKey,
        )
        .map_err(|e| crate::dds_call(format!("topic {topic}"), e))
}

/// Publishes serialized messages (CDR with the 4-byte encapsulation header, as bags store
/// them) on a topic of any type.
pub struct RawPublisher {
    topic: String,
    writer: DataWriter<RawPayload, RawAdapter>,
    may_block: bool,
}

impl RawPublisher {
    /// `topic` is a fully resolved ROS name (`/camera/image_raw`).
    pub fn new(
        context: &Context,
        topic: &str,
        dds_type: &str,
        qos: &RawQos,
    ) -> Result<Self, RuntimeError> {
        let policies = qos.policies();
        let t = dds_topic(context, topic, dds_type, &policies)?;
        let writer = context
            .domain_participant()
            .create_publisher(&policies)
            .and_then(|p| p.create_datawriter_no_key::<RawPayload, RawAdapter>(&t, None))
            .map_err(|e| crate::dds_call(format!("publisher {topic}"), e))?;
        Ok(RawPublisher {
            topic: topic.to_owned(),
            writer,
            may_block: false,
        })
    }

    /// Best-effort samples wait for room in the send socket instead of being dropped when
    /// it is full (rustdds drops them by default, as DDS allows). Reliable writers always
    /// wait. A player wants this: what it drops itself is lost for every reader.
    pub fn block_when_full(mut self, may_block: bool) -> Self {
        self.may_block = may_block;
        self
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Sends one message. Payloads that are not little-endian CDR are refused (what every
    /// rmw writes on the hosts we run on).
    pub fn publish(&self, cdr: &[u8]) -> Result<(), RuntimeError> {
        let body = little_endian_body(cdr)?;
        let options = WriteOptionsBuilder::new()
            .source_timestamp(Timestamp::now())
            .best_effort_may_block(self.may_block)
            .build();
        self.writer
            .write_with_options(
                RawPayload {
                    bytes: Bytes::copy_from_slice(body),
                    little_endian: true,
                },
                options,
            )
            .map(|_| ())
            .map_err(|e| crate::dds_call(format!("publish on {}", self.topic), e))
    }
}

/// The body after a `CDR_LE` encapsulation header.
pub fn little_endian_body(cdr: &[u8]) -> Result<&[u8], RuntimeError> {
    match cdr {
        [0x00, 0x01, _, _, body @ ..] => Ok(body),
        [0x00, 0x00, _, _, ..] => Err(RuntimeError::Decode(
            "big-endian CDR payloads cannot be republished".into(),
        )),
        [a, b, _, _, ..] => Err(RuntimeError::Decode(format!(
            "not a CDR payload (encapsulation {a:02x}{b:02x})"
        ))),
        _ => Err(RuntimeError::Decode(format!(
            "payload of {} bytes has no encapsulation header",
            cdr.len()
        ))),
    }
}

/// One message as it arrived.
#[derive(Debug, Clone)]
pub struct RawSample {
    /// CDR with its 4-byte encapsulation header.
    pub data: Vec<u8>,
    /// When it was taken, ns since the Unix epoch.
    pub received_ns: u64,
    /// The publisher's source timestamp, ns since the Unix epoch.
    pub source_ns: Option<u64>,
}

/// Takes serialized messages from a topic of any type.
pub struct RawSubscription {
    topic: String,
    reader: SimpleDataReader<RawPayload, RawAdapter>,
}

fn timestamp_ns(t: Timestamp) -> u64 {
    let ticks = t.to_ticks();
    (ticks >> 32) * 1_000_000_000 + (((ticks & 0xffff_ffff) * 1_000_000_000) >> 32)
}

pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

impl RawSubscription {
    pub fn new(
        context: &Context,
        topic: &str,
        dds_type: &str,
        qos: &RawQos,
    ) -> Result<Self, RuntimeError> {
        let policies = qos.policies();
        let t = dds_topic(context, topic, dds_type, &policies)?;
        let reader = context
            .domain_participant()
            .create_subscriber(&policies)
            .and_then(|s| s.create_simple_datareader_no_key::<RawPayload, RawAdapter>(&t, None))
            .map_err(|e| crate::dds_call(format!("subscription {topic}"), e))?;
        Ok(RawSubscription {
            topic: topic.to_owned(),
            reader,
        })
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The next message, if one is waiting.
    pub fn take(&self) -> Result<Option<RawSample>, RuntimeError> {
        self.reader.drain_read_notifications();
        let change = self
            .reader
            .try_take_one()
            .map_err(|e| crate::dds_call(format!("take on {}", self.topic), e))?;
        Ok(change.map(|c| {
            let received_ns = now_ns();
            let source_ns = c.write_options.source_timestamp().map(timestamp_ns);
            let mut data = Vec::with_capacity(c.sample.bytes.len() + 4);
            data.extend_from_slice(&[0x00, if c.sample.little_endian { 0x01 } else { 0x00 }, 0, 0]);
            data.extend_from_slice(&c.sample.bytes);
            RawSample {
                data,
                received_ns,
                source_ns,
            }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bodies_and_times() {
        assert_eq!(little_endian_body(&[0, 1, 0, 0, 7, 8]).unwrap(), &[7, 8]);
        assert!(little_endian_body(&[0, 0, 0, 0, 7]).is_err());
        assert!(little_endian_body(&[9, 9, 0, 0]).is_err());
        assert!(little_endian_body(&[0, 1]).is_err());
        assert_eq!(
            timestamp_ns(Timestamp::from_ticks((3 << 32) | (1 << 31))),
            3_500_000_000
        );
        let q = RawQos::new(true, true, Some(7)).policies();
        assert!(q.is_reliable());
        assert!(!q.is_volatile());
        assert_eq!(q.history(), Some(policy::History::KeepLast { depth: 7 }));
    }
}
