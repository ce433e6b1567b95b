//! Service servers that answer rmw_cyclonedds and rmw_fastrtps clients at the same time.
//!
//! The two rmws put the request id in different places: rmw_cyclonedds prefixes the payload
//! with a 16-byte header (client id + sequence number) that the reply must echo; rmw_fastrtps
//! (and ros2-client's `Enhanced` mapping) keeps the payload bare and identifies the request by
//! its DDS sample identity, which the reply carries as `related_sample_identity`. ros2-client's
//! servers are built for one mapping; this one decides per request, so `ros2 param get` and
//! `ros2 service call` work whichever rmw the user runs.

use std::marker::PhantomData;

use interfaces::{RosMessage, RosService, cdr};
use ros2_client::Context;
use rustdds::no_key::{self, DataWriter, DeserializedCacheChange, SimpleDataReader};
use rustdds::rpc::SampleIdentity;
use rustdds::{
    GUID, RepresentationIdentifier, SequenceNumber, Timestamp, TopicKind, WriteOptionsBuilder,
    bytes::Bytes,
};

use crate::RuntimeError;
use crate::qos::QosClass;

/// The vendor id Eclipse Cyclone DDS puts in the first two bytes of its GUID prefixes.
const VENDOR_CYCLONE: [u8; 2] = [0x01, 0x10];
const CYCLONE_HEADER_LEN: usize = 16;

/// A CDR body as received or to be sent (without the 4-byte encapsulation header).
#[derive(Debug, Clone)]
pub struct RawPayload {
    pub bytes: Bytes,
    pub little_endian: bool,
}

pub struct RawAdapter;

impl no_key::DeserializerAdapter<RawPayload> for RawAdapter {
    type Error = RuntimeError;
    type Decoded = RawPayload;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }
    fn transform_decoded(decoded: RawPayload) -> RawPayload {
        decoded
    }
}

#[derive(Clone)]
pub struct RawDecoder;

impl<'de> no_key::Decode<'de, RawPayload> for RawDecoder {
    type Error = RuntimeError;
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawPayload, RuntimeError> {
        Ok(RawPayload {
            bytes: Bytes::copy_from_slice(input),
            little_endian: encoding == RepresentationIdentifier::CDR_LE,
        })
    }
}

impl no_key::DefaultDecoder<RawPayload> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl no_key::SerializerAdapter<RawPayload> for RawAdapter {
    type Error = RuntimeError;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &RawPayload) -> Result<Bytes, RuntimeError> {
        Ok(value.bytes.clone())
    }
}

/// Which rmw style a request came in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RequestMapping {
    /// rmw_cyclonedds: the reply payload starts with this header, copied back.
    Cyclone([u8; CYCLONE_HEADER_LEN]),
    /// rmw_fastrtps / ros2-client `Enhanced`: the bare body; the reply's
    /// related_sample_identity carries the request's identity.
    Enhanced,
}

/// Identifies a request so that its reply reaches the right client.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestId {
    pub mapping: RequestMapping,
    /// Sent back as the reply's related_sample_identity (harmless for Cyclone clients).
    pub identity: SampleIdentity,
}

/// The identity a reply must name, as rmw_fastrtps servers compute it: rmw_fastrtps clients
/// put their reply reader's GUID in related_sample_identity and leave the sequence number
/// unknown; other clients are named by the request's own sample identity.
pub fn request_identity(
    writer: GUID,
    sequence_number: SequenceNumber,
    related: Option<SampleIdentity>,
) -> SampleIdentity {
    match related {
        Some(r) if r.writer_guid != GUID::GUID_UNKNOWN => SampleIdentity {
            writer_guid: r.writer_guid,
            sequence_number: if r.sequence_number == SequenceNumber::UNKNOWN {
                sequence_number
            } else {
                r.sequence_number
            },
        },
        _ => SampleIdentity {
            writer_guid: writer,
            sequence_number,
        },
    }
}

/// Decide the mapping of one request and where its body starts.
pub fn classify_request(payload: &[u8], identity: SampleIdentity) -> (RequestId, usize) {
    let guid = identity.writer_guid.to_bytes();
    let from_cyclone = guid[0..2] == VENDOR_CYCLONE;
    // ros2-client's own `Cyclone` clients start the header with their GUID's second half.
    let ros2_client_cyclone = payload.len() >= CYCLONE_HEADER_LEN && payload[0..8] == guid[8..16];
    if (from_cyclone || ros2_client_cyclone) && payload.len() >= CYCLONE_HEADER_LEN {
        let mut header = [0; CYCLONE_HEADER_LEN];
        header.copy_from_slice(&payload[..CYCLONE_HEADER_LEN]);
        let id = RequestId {
            mapping: RequestMapping::Cyclone(header),
            identity,
        };
        return (id, CYCLONE_HEADER_LEN);
    }
    let id = RequestId {
        mapping: RequestMapping::Enhanced,
        identity,
    };
    (id, 0)
}

/// A request payload taken whole, header and all. CDR has no "rest of the buffer", so it
/// reads octets until the input ends.
#[derive(Debug, Clone)]
pub struct RawRequest(pub Vec<u8>);

impl<'de> serde::Deserialize<'de> for RawRequest {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Octets;
        impl<'de> serde::de::Visitor<'de> for Octets {
            type Value = RawRequest;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("octets")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<RawRequest, A::Error> {
                let mut bytes = Vec::new();
                // The end of input is the only way out: it surfaces as an error.
                while let Ok(Some(b)) = seq.next_element::<u8>() {
                    bytes.push(b);
                }
                Ok(RawRequest(bytes))
            }
        }
        deserializer.deserialize_tuple(usize::MAX, Octets)
    }
}

impl serde::Serialize for RawRequest {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = serializer.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

impl ros2_client::Message for RawRequest {}

/// Reply payloads are raw octets too (written without a length prefix).
pub type RawReply = RawRequest;

enum Endpoints {
    /// Made through the ros2-client node, so `ros_discovery_info` (what `ros2 node info`
    /// reads) lists them under the node. Used in its `Enhanced` mapping with raw payloads:
    /// the mapping decision is ours.
    Node(ros2_client::Server<RawRequest, RawReply>),
    /// Made on the participant: the services inside actions, whose `action`-namespace DDS type
    /// names ros2-client only builds for its own action servers.
    Participant {
        reader: SimpleDataReader<RawPayload, RawAdapter>,
        writer: DataWriter<RawPayload, RawAdapter>,
    },
}

/// A request/reply pair of DDS endpoints on `rq/<name>Request` / `rr/<name>Reply`.
pub struct DualServer<Req, Resp> {
    name: String,
    endpoints: Endpoints,
    rejected: u64,
    _types: PhantomData<fn(Req) -> Resp>,
}

/// The server of a service type `S`.
pub type ServiceServer<S> = DualServer<<S as RosService>::Request, <S as RosService>::Response>;

fn split_type_name(service_type: &str) -> (&str, &str, &str) {
    let mut parts = service_type.split('/');
    (
        parts.next().unwrap_or_default(),
        parts.next().unwrap_or_default(),
        parts.next().unwrap_or_default(),
    )
}

fn dds_type(service_type: &str, suffix: &str) -> String {
    // `pkg/srv/Name` -> `pkg::srv::dds_::Name_Request_`
    let (pkg, ns, name) = split_type_name(service_type);
    format!("{pkg}::{ns}::dds_::{name}_{suffix}_")
}

impl<Req: RosMessage, Resp: RosMessage> DualServer<Req, Resp> {
    /// A server of service type `S` on `name` (fully resolved: `/node/get_parameters`),
    /// listed under `node` in the ROS graph.
    pub fn new<S: RosService<Request = Req, Response = Resp>>(
        node: &mut ros2_client::Node,
        name: &str,
    ) -> Result<Self, RuntimeError> {
        let (pkg, _, type_name) = split_type_name(S::TYPE_NAME);
        let ros_name = ros2_client::Name::parse(name)
            .map_err(|e| RuntimeError::Name(format!("{name}: {e:?}")))?;
        let qos = QosClass::Services.profile();
        let server = node
            .create_server::<RawRequest, RawReply>(
                ros2_client::ServiceMapping::Enhanced,
                &ros_name,
                &ros2_client::ServiceTypeName::new(pkg, type_name),
                qos.clone(),
                qos,
            )
            .map_err(|e| crate::dds_call(format!("service {name}"), e))?;
        Ok(Self::from_endpoints(name, Endpoints::Node(server)))
    }

    /// For the services inside actions (`pkg/action/Name_SendGoal`, ...).
    pub(crate) fn on_participant(
        context: &Context,
        name: &str,
        service_type: &str,
    ) -> Result<Self, RuntimeError> {
        let participant = context.domain_participant();
        let qos = QosClass::Services.policies();
        let dds = |e: rustdds::dds::CreateError| crate::dds_call(format!("service {name}"), e);
        let request_topic = participant
            .create_topic(
                format!("rq{name}Request"),
                dds_type(service_type, "Request"),
                &qos,
                TopicKind::NoKey,
            )
            .map_err(dds)?;
        let reply_topic = participant
            .create_topic(
                format!("rr{name}Reply"),
                dds_type(service_type, "Response"),
                &qos,
                TopicKind::NoKey,
            )
            .map_err(dds)?;
        let reader = participant
            .create_subscriber(&qos)
            .map_err(dds)?
            .create_simple_datareader_no_key::<RawPayload, RawAdapter>(&request_topic, None)
            .map_err(dds)?;
        let writer = participant
            .create_publisher(&qos)
            .map_err(dds)?
            .create_datawriter_no_key::<RawPayload, RawAdapter>(&reply_topic, None)
            .map_err(dds)?;
        Ok(Self::from_endpoints(
            name,
            Endpoints::Participant { reader, writer },
        ))
    }

    fn from_endpoints(name: &str, endpoints: Endpoints) -> Self {
        DualServer {
            name: name.to_owned(),
            endpoints,
            rejected: 0,
            _types: PhantomData,
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Requests that could not be decoded so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// One raw request with the identity its reply must name.
    fn take_raw(&self) -> Result<Option<(Vec<u8>, SampleIdentity)>, String> {
        match &self.endpoints {
            Endpoints::Node(server) => match server.receive_request() {
                Ok(Some((id, raw))) => Ok(Some((raw.0, SampleIdentity::from(id)))),
                Ok(None) => Ok(None),
                Err(e) => Err(format!("{e:?}")),
            },
            Endpoints::Participant { reader, .. } => {
                let change: DeserializedCacheChange<RawPayload> = match reader.try_take_one() {
                    Ok(Some(change)) => change,
                    Ok(None) => return Ok(None),
                    Err(e) => return Err(e.to_string()),
                };
                if !change.sample.little_endian {
                    return Err("big-endian CDR requests are not supported".into());
                }
                let identity = request_identity(
                    change.writer_guid,
                    change.sequence_number,
                    change.write_options.related_sample_identity(),
                );
                Ok(Some((change.sample.bytes.to_vec(), identity)))
            }
        }
    }

    /// The next request, if one is waiting. Undecodable requests are logged, counted and
    /// skipped: a bad client never stops the server.
    pub fn try_recv(&mut self) -> Option<(RequestId, Req)> {
        loop {
            let (payload, identity) = match self.take_raw() {
                Ok(Some(raw)) => raw,
                Ok(None) => return None,
                Err(e) => {
                    self.rejected += 1;
                    tracing::warn!(service = %self.name, "dropped a request: {e}");
                    continue;
                }
            };
            let (id, offset) = classify_request(&payload, identity);
            match decode_body::<Req>(&payload[offset..], true) {
                Ok(request) => return Some((id, request)),
                Err(e) => {
                    self.rejected += 1;
                    tracing::warn!(service = %self.name, "dropped an undecodable request: {e}");
                }
            }
        }
    }

    pub fn reply(&self, id: &RequestId, response: &Resp) -> Result<(), RuntimeError> {
        let mut bytes = match &id.mapping {
            RequestMapping::Cyclone(header) => header.to_vec(),
            RequestMapping::Enhanced => Vec::new(),
        };
        bytes.extend(cdr::to_body(response).map_err(|e| crate::dds_call("encoding a reply", e))?);
        let what = || format!("reply on {}", self.name);
        match &self.endpoints {
            Endpoints::Node(server) => server
                .send_response(id.identity.into(), RawRequest(bytes))
                .map_err(|e| crate::dds_call(what(), e)),
            Endpoints::Participant { writer, .. } => {
                let options = WriteOptionsBuilder::new()
                    .source_timestamp(Timestamp::now())
                    .related_sample_identity(id.identity);
                writer
                    .write_with_options(
                        RawPayload {
                            bytes: Bytes::from(bytes),
                            little_endian: true,
                        },
                        options.build(),
                    )
                    .map(|_| ())
                    .map_err(|e| crate::dds_call(what(), e))
            }
        }
    }
}

/// A CDR body (after the encapsulation header) of either byte order.
pub fn decode_body<T: RosMessage>(body: &[u8], little_endian: bool) -> Result<T, RuntimeError> {
    let mut framed = Vec::with_capacity(body.len() + 4);
    framed.extend(if little_endian {
        cdr::HEADER_LE
    } else {
        [0, 0, 0, 0]
    });
    framed.extend_from_slice(body);
    cdr::from_bytes(&framed).map_err(|source| RuntimeError::Cdr {
        what: T::TYPE_NAME.into(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guid(vendor: [u8; 2]) -> GUID {
        let mut b = [7u8; 16];
        b[0..2].copy_from_slice(&vendor);
        GUID::from_bytes(b)
    }

    fn identity(g: GUID, seq: i64) -> SampleIdentity {
        SampleIdentity {
            writer_guid: g,
            sequence_number: SequenceNumber::from(seq),
        }
    }

    #[test]
    fn cyclone_requests_keep_their_header() {
        let mut payload = vec![9u8; 16];
        payload.extend([1, 2, 3, 4]);
        let (id, offset) = classify_request(&payload, identity(guid(VENDOR_CYCLONE), 5));
        assert_eq!(offset, 16);
        assert_eq!(id.mapping, RequestMapping::Cyclone([9; 16]));
    }

    #[test]
    fn ros2_client_cyclone_requests_are_recognised_by_their_guid() {
        let writer = guid([1, 0x12]);
        let mut payload = writer.to_bytes()[8..16].to_vec();
        payload.extend([0; 12]);
        let (id, offset) = classify_request(&payload, identity(writer, 1));
        assert_eq!(offset, 16);
        assert!(matches!(id.mapping, RequestMapping::Cyclone(_)));
    }

    #[test]
    fn fastdds_requests_answer_to_their_reply_reader() {
        let reader = guid([1, 0x0f]);
        let related = SampleIdentity {
            writer_guid: reader,
            sequence_number: SequenceNumber::UNKNOWN,
        };
        let who = request_identity(guid([1, 0x0f]), SequenceNumber::from(3), Some(related));
        assert_eq!(who, identity(reader, 3));
        let (id, offset) = classify_request(&[0; 8], who);
        assert_eq!((id.mapping, offset), (RequestMapping::Enhanced, 0));
    }

    #[test]
    fn requests_without_related_identity_use_their_own() {
        let writer = guid([1, 0x12]);
        assert_eq!(
            request_identity(writer, SequenceNumber::from(1), None),
            identity(writer, 1)
        );
    }

    #[test]
    fn raw_payloads_pass_through_cdr_untouched() {
        let bytes: Vec<u8> = (0..23).collect();
        let encoded = cdr::to_body(&RawRequest(bytes.clone())).unwrap();
        assert_eq!(encoded, bytes);
        let (decoded, _) =
            cdr_encoding::from_bytes::<RawRequest, byteorder::LittleEndian>(&bytes).unwrap();
        assert_eq!(decoded.0, bytes);
    }

    #[test]
    fn dds_type_names() {
        assert_eq!(
            dds_type("rcl_interfaces/srv/GetParameters", "Request"),
            "rcl_interfaces::srv::dds_::GetParameters_Request_"
        );
    }
}
