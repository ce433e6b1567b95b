"""A small ROS 2 peer over Cyclone DDS (cyclonedds-python), behaving like the ROS 2 CLI on
rmw_cyclonedds_cpp (ROS 2 Jazzy): it speaks the DDS wire conventions of rmw_cyclonedds itself,
with no ROS installation.

    from rospeer import Peer
    import ros2_types as T
    with Peer(domain_id=42, node_name="peer") as p:
        p.topic_echo("/interop/image", T.Image, n=3)                     # ros2 topic echo --times 3
        p.topic_pub("/interop/chatter", T.String, T.String(data="hi"))    # ros2 topic pub --times 1 -w 1
        p.service_call("/interop/regenerate_world", T.RegenerateWorld_Request,
                       T.RegenerateWorld_Response, T.RegenerateWorld_Request(seed=1))
        p.action_send_goal("/interop/inspect", T.Inspect_Goal(track_ids=[5]))  # ... --feedback
        p.param_get("/interop_fixture", ["greeting"]); p.param_set("/interop_fixture", {"rate_hz": 5.0})
        p.node_list()                                                     # ros2 node list

Wire conventions (rmw_cyclonedds_cpp, Jazzy):
  * topic `/a/b` is DDS topic `rt/a/b`; type `pkg/msg/T` is DDS type `pkg::msg::dds_::T_`;
  * service `/s` is a request topic `rq/sRequest` and a reply topic `rr/sReply`, types
    `pkg::srv::dds_::S_Request_` / `_Response_`; each payload starts with a 16-byte header
    (uint64 client id = the request writer's instance handle, int64 sequence number) that the
    server copies into its reply; the client keeps the replies carrying its own id and number;
  * action `/a`: services `/a/_action/send_goal`, `/a/_action/get_result`,
    `/a/_action/cancel_goal`, topics `/a/_action/feedback` and `/a/_action/status`;
  * graph: every participant publishes `rmw_dds_common/msg/ParticipantEntitiesInfo` on the
    DDS topic `ros_discovery_info` -- no `rt/` prefix: rmw creates it with
    avoid_ros_namespace_conventions -- (reliable, transient local, keep last 1) naming its
    nodes and the gids (16-byte GUIDs in Jazzy) of their readers and writers.

Writers do not dispose their instance when deleted (autodispose false, as rmw_cyclonedds).

Discovery is configured like ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST on rmw_cyclonedds: the
loopback interface only, no multicast, unicast SPDP to 127.0.0.1 at the well-known ports of
participant indices 0..MaxAutoParticipantIndex (unless CYCLONEDDS_URI is set, or `config=`
is given). Nothing leaves the machine.
"""

import os
import random
import struct
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Type

from cyclonedds.core import (DDSException, InstanceState, Policy, Qos, ReadCondition, SampleState,
                             ViewState, WaitSet)
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from cyclonedds._clayer import ddspy_take

import ros2_types as T

# ---------------------------------------------------------------------------------------------
# QoS profiles, as rmw defines them (history depth does not take part in matching).


def make_qos(reliable: bool = True, transient_local: bool = False, depth: Optional[int] = 10,
             extra: Sequence = ()) -> Qos:
    """depth None = keep all."""
    return Qos(
        Policy.Reliability.Reliable(duration(seconds=1)) if reliable else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.History.KeepAll if depth is None else Policy.History.KeepLast(depth),
        *extra)


QOS_DEFAULT = make_qos(True, False, 10)            # rmw_qos_profile_default
QOS_SERVICES = make_qos(True, False, 10)           # rmw_qos_profile_services_default
QOS_PARAMETERS = make_qos(True, False, 1000)       # rmw_qos_profile_parameters
QOS_SENSOR_DATA = make_qos(False, False, 5)        # rmw_qos_profile_sensor_data
QOS_ACTION_STATUS = make_qos(True, True, 1)        # rcl_action_qos_profile_status_default
QOS_DISCOVERY_INFO = make_qos(True, True, 1)       # rmw_cyclonedds' ros_discovery_info writer
# Our ros_discovery_info reader keeps more than the one sample rmw's does (rmw takes each one
# as it arrives; we read them later), so it holds the latest sample of every participant.
QOS_DISCOVERY_INFO_READER = make_qos(True, True, 1000, (Policy.IgnoreLocal.Participant,))


def localhost_config(rcvbuf: int = 0, max_participant_index: int = 32) -> str:
    """Cyclone DDS XML: loopback only, unicast discovery on 127.0.0.1 (like
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); `rcvbuf` > 0 sets the socket receive buffer
    (Internal/SocketReceiveBufferSize), 0 keeps Cyclone's default."""
    rcv = (f'<Internal><SocketReceiveBufferSize min="{int(rcvbuf)}B" max="{int(rcvbuf)}B"/></Internal>'
           if rcvbuf else "")
    return (
        '<CycloneDDS xmlns="https://cdds.io/config"><Domain id="any">'
        '<General><Interfaces><NetworkInterface address="127.0.0.1" multicast="false"/></Interfaces>'
        '<AllowMulticast>false</AllowMulticast></General>'
        '<Discovery><ParticipantIndex>auto</ParticipantIndex>'
        f'<MaxAutoParticipantIndex>{max_participant_index}</MaxAutoParticipantIndex>'
        '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>'
        f'{rcv}</Domain></CycloneDDS>')


def fq_name(name: str, namespace: str = "/") -> str:
    """'chatter' -> '/chatter'; '/a/b' unchanged (no ~ or substitutions)."""
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}"


def node_fqn(node: str) -> str:
    return node if node.startswith("/") else "/" + node


class PeerTimeout(TimeoutError):
    """Nothing (or not enough) arrived in time; the message says what was seen."""


_ANY = SampleState.Any | ViewState.Any | InstanceState.Any


def _ns(seconds: float) -> int:
    return max(0, int(seconds * 1e9))


# ---------------------------------------------------------------------------------------------
# Endpoints


class Subscription:
    """A DDS reader on `rt/<name>`. `raw=True` yields (bytes, SampleInfo) with the CDR bytes
    (incl. the 4-byte encapsulation header) instead of decoded messages."""

    def __init__(self, peer: "Peer", dds_topic: str, msg_type: Type[IdlStruct], qos: Qos,
                 raw: bool = False):
        self.peer = peer
        self.dds_topic = dds_topic
        self.type = msg_type
        self.raw = raw
        self.reader = DataReader(peer.dp, peer.topic(dds_topic, msg_type), qos=qos)
        self._cond = ReadCondition(self.reader, _ANY)
        self._ws = WaitSet(peer.dp)
        self._ws.attach(self._cond)
        peer._endpoint_created(reader=self.reader)

    def take(self, max_n: int = 1000) -> list:
        """Everything available now (valid samples only)."""
        if self.raw:
            ret = ddspy_take(self.reader._ref, _ANY, max_n)
            if isinstance(ret, int):
                raise RuntimeError(f"dds_take on {self.dds_topic} failed: {ret}")
            return [(data, info) for data, info in ret if info.valid_data]
        return [s for s in self.reader.take(N=max_n) if s.sample_info.valid_data]

    def wait_data(self, timeout: float) -> bool:
        return self._ws.wait(_ns(timeout)) > 0

    def wait(self, n: int = 1, timeout: float = 10.0, predicate: Optional[Callable[[Any], bool]] = None,
             what: str = "") -> list:
        """Take samples until `n` satisfying `predicate` arrived; PeerTimeout otherwise."""
        got: list = []
        other = 0
        deadline = time.monotonic() + timeout
        while True:
            for s in self.take():
                if predicate is None or predicate(s):
                    got.append(s)
                    if len(got) >= n:
                        return got
                else:
                    other += 1
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerTimeout(
                    f"{what or self.dds_topic}: got {len(got)} of {n} samples in {timeout:.1f} s "
                    f"({other} others did not match; {self.matched()} matched writers)")
            self.wait_data(min(left, 0.2))

    def matched(self) -> int:
        return self.reader.get_subscription_matched_status().current_count

    def wait_matched(self, n: int = 1, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while self.matched() < n:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True


def _writer_qos(qos: Qos) -> Qos:
    """rmw_cyclonedds writers do not dispose their instance when deleted (autodispose false)."""
    policies = list(qos)
    if not any(type(p).__name__ == "WriterDataLifecycle" for p in policies):
        policies.append(Policy.WriterDataLifecycle(autodispose=False))
    return Qos(*policies)


class Publication:
    def __init__(self, peer: "Peer", dds_topic: str, msg_type: Type[IdlStruct], qos: Qos):
        self.peer = peer
        self.dds_topic = dds_topic
        self.type = msg_type
        self.writer = DataWriter(peer.dp, peer.topic(dds_topic, msg_type), qos=_writer_qos(qos))
        peer._endpoint_created(writer=self.writer)

    def write(self, msg, timestamp_ns: Optional[int] = None):
        self.writer.write(msg, timestamp=timestamp_ns)

    def matched(self) -> int:
        return self.writer.get_publication_matched_status().current_count

    def wait_matched(self, n: int = 1, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while self.matched() < n:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def wait_for_acks(self, timeout: float = 5.0) -> bool:
        return self.writer.wait_for_acks(_ns(timeout))


def _split_reply(data: bytes) -> Tuple[int, int, bytes]:
    """rmw_cyclonedds payload -> (client id, sequence number, CDR of the body with its own
    encapsulation header). The 16-byte header keeps the body's 8-byte alignment."""
    if len(data) < 20:
        raise ValueError(f"payload of {len(data)} bytes is shorter than the 16-byte request header")
    order = "<" if data[1] & 1 else ">"
    guid, seq = struct.unpack_from(order + "Qq", data, 4)
    return guid, seq, data[:4] + data[20:]


@dataclass
class ServiceInfo:
    client_id: int
    seq: int
    publication_handle: int


class ServiceClient:
    """A client in the rmw_cyclonedds request/reply mapping."""

    def __init__(self, peer: "Peer", name: str, req_type: Type[IdlStruct], resp_type: Type[IdlStruct],
                 qos: Qos = QOS_SERVICES):
        self.peer = peer
        self.name = fq_name(name)
        self.req_type, self.resp_type = req_type, resp_type
        self.wire_req = T.cyclone_request_type(req_type)
        self.pub = Publication(peer, f"rq{self.name}Request", self.wire_req, qos)
        self.sub = Subscription(peer, f"rr{self.name}Reply", T.cyclone_reply_type(resp_type), qos, raw=True)
        # rmw_cyclonedds: header.guid = the request writer's instance handle ("pubiid").
        self.client_id = self.pub.writer.get_instance_handle() & 0xFFFF_FFFF_FFFF_FFFF
        self.seq = 0
        self.foreign_replies: List[Tuple[int, int, bytes]] = []

    def is_available(self) -> bool:
        return self.pub.matched() > 0 and self.sub.matched() > 0

    def wait_for_service(self, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while not self.is_available():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def send(self, req) -> int:
        if not isinstance(req, self.req_type):
            raise TypeError(f"{self.name}: request must be {self.req_type.__name__}, not {type(req).__name__}")
        self.seq += 1
        self.pub.write(T.cyclone_wrap(req, self.client_id, self.seq))
        return self.seq

    def receive(self, seq: int, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while True:
            for data, _info in self.sub.take():
                try:
                    guid, rseq, body = _split_reply(data)
                except ValueError:
                    self.foreign_replies.append((-1, -1, data))
                    continue
                if guid == self.client_id and rseq == seq:
                    try:
                        return self.resp_type.deserialize(body)
                    except Exception as e:  # noqa: BLE001
                        raise ValueError(
                            f"{self.name}: reply for seq {seq} does not decode as "
                            f"{self.resp_type.__idl_typename__}: {e}; payload {data.hex(' ')}") from e
                self.foreign_replies.append((guid, rseq, data))
            left = deadline - time.monotonic()
            if left <= 0:
                seen = "; ".join(f"id {g:#018x} seq {s}: {d[:48].hex(' ')}" for g, s, d in self.foreign_replies[-3:])
                raise PeerTimeout(
                    f"{self.name}: no reply for request seq {seq} (client id {self.client_id:#018x}) within "
                    f"{timeout:.1f} s; request writer matched {self.pub.matched()} readers, reply reader matched "
                    f"{self.sub.matched()} writers; {len(self.foreign_replies)} other replies seen"
                    + (f" (last: {seen})" if seen else ""))
            self.sub.wait_data(min(left, 0.2))

    def call(self, req, timeout: float = 10.0, settle: float = 0.3):
        """Like `ros2 service call`: wait for the service, send once, wait for the reply.

        `settle` waits a little after matching so the server has surely matched our reply
        reader too (discovery is not symmetric in time)."""
        if not self.wait_for_service(timeout):
            raise PeerTimeout(
                f"service {self.name} not available after {timeout:.1f} s (request writer matched "
                f"{self.pub.matched()} readers on rq{self.name}Request, reply reader matched "
                f"{self.sub.matched()} writers on rr{self.name}Reply)")
        if settle:
            time.sleep(settle)
        return self.receive(self.send(req), timeout)


class ServiceServer:
    """A server in the rmw_cyclonedds mapping: `handler(request) -> response`. Call poll()."""

    def __init__(self, peer: "Peer", name: str, req_type: Type[IdlStruct], resp_type: Type[IdlStruct],
                 handler: Callable[[Any], Any], qos: Qos = QOS_SERVICES):
        self.name = fq_name(name)
        self.req_type, self.resp_type = req_type, resp_type
        self.handler = handler
        self.wire_resp = T.cyclone_reply_type(resp_type)
        self.sub = Subscription(peer, f"rq{self.name}Request", T.cyclone_request_type(req_type), qos, raw=True)
        self.pub = Publication(peer, f"rr{self.name}Reply", self.wire_resp, qos)
        self.served = 0

    def poll(self) -> int:
        n = 0
        for data, _info in self.sub.take():
            guid, seq, body = _split_reply(data)
            resp = self.handler(self.req_type.deserialize(body))
            self.pub.write(T.cyclone_wrap(resp, guid, seq))
            n += 1
        self.served += n
        return n


# ---------------------------------------------------------------------------------------------
# Actions


def action_types(goal_or_type) -> Dict[str, Type[IdlStruct]]:
    """The rosidl action types for a goal class/instance or an action name
    ('strawberry_interfaces/action/Inspect')."""
    if isinstance(goal_or_type, str):
        prefix = goal_or_type
    else:
        cls = goal_or_type if isinstance(goal_or_type, type) else type(goal_or_type)
        name = T.ros_type_name(cls)
        if not name.endswith("_Goal") or "/action/" not in name:
            raise TypeError(f"{cls.__name__} is not an action goal type")
        prefix = name[:-len("_Goal")]
    parts = ["Goal", "Result", "Feedback", "SendGoal_Request", "SendGoal_Response", "GetResult_Request",
             "GetResult_Response", "FeedbackMessage"]
    return {p: T.lookup(f"{prefix}_{p}") for p in parts}


@dataclass
class ActionOutcome:
    accepted: bool
    goal_id: bytes
    accept_stamp: Optional[T.Time] = None
    status: Optional[int] = None            # from get_result (GoalStatus.STATUS_*)
    result: Any = None
    feedback: List[Any] = field(default_factory=list)       # Feedback messages for our goal, in order
    statuses: List[int] = field(default_factory=list)       # distinct statuses seen for our goal on /status
    foreign_feedback: int = 0


STATUS_NAMES = {0: "UNKNOWN", 1: "ACCEPTED", 2: "EXECUTING", 3: "CANCELING", 4: "SUCCEEDED", 5: "CANCELED",
                6: "ABORTED"}


class ActionClient:
    def __init__(self, peer: "Peer", name: str, action: Any):
        self.peer = peer
        self.name = fq_name(name)
        self.types = action_types(action)
        base = f"{self.name}/_action"
        self.send_goal_client = ServiceClient(peer, f"{base}/send_goal", self.types["SendGoal_Request"],
                                              self.types["SendGoal_Response"])
        self.get_result_client = ServiceClient(peer, f"{base}/get_result", self.types["GetResult_Request"],
                                               self.types["GetResult_Response"])
        self.cancel_client = ServiceClient(peer, f"{base}/cancel_goal", T.CancelGoal_Request, T.CancelGoal_Response)
        self.feedback_sub = Subscription(peer, f"rt{base}/feedback", self.types["FeedbackMessage"], QOS_DEFAULT)
        self.status_sub = Subscription(peer, f"rt{base}/status", T.GoalStatusArray, QOS_ACTION_STATUS)

    def server_state(self) -> Dict[str, bool]:
        return {
            "send_goal": self.send_goal_client.is_available(),
            "get_result": self.get_result_client.is_available(),
            "cancel_goal": self.cancel_client.is_available(),
            "feedback": self.feedback_sub.matched() > 0,
            "status": self.status_sub.matched() > 0,
        }

    def wait_for_server(self, timeout: float = 10.0) -> bool:
        """Like rclpy's ActionClient.wait_for_server: all three services and both topics."""
        deadline = time.monotonic() + timeout
        while not all(self.server_state().values()):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def send_goal(self, goal, timeout: float = 30.0, feedback_cb: Optional[Callable[[Any], None]] = None,
                  goal_id: Optional[bytes] = None, settle: float = 0.3) -> ActionOutcome:
        """Like `ros2 action send_goal --feedback NAME TYPE GOAL`."""
        if not self.wait_for_server(min(timeout, 20.0)):
            raise PeerTimeout(f"action server {self.name} not available: {self.server_state()}")
        if settle:
            time.sleep(settle)
        gid = goal_id or uuid.uuid4().bytes
        out = ActionOutcome(accepted=False, goal_id=gid)
        deadline = time.monotonic() + timeout

        def pump():
            for fm in self.feedback_sub.take():
                if bytes(fm.goal_id.uuid) == gid:
                    out.feedback.append(fm.feedback)
                    if feedback_cb:
                        feedback_cb(fm.feedback)
                else:
                    out.foreign_feedback += 1
            for sa in self.status_sub.take():
                for st in sa.status_list:
                    if bytes(st.goal_info.goal_id.uuid) == gid and (not out.statuses or out.statuses[-1] != st.status):
                        out.statuses.append(st.status)

        req = self.types["SendGoal_Request"](goal_id=T.UUID(uuid=gid), goal=goal)
        seq = self.send_goal_client.send(req)
        resp = self.send_goal_client.receive(seq, max(0.1, deadline - time.monotonic()))
        out.accepted, out.accept_stamp = resp.accepted, resp.stamp
        if not resp.accepted:
            pump()
            return out
        rseq = self.get_result_client.send(self.types["GetResult_Request"](goal_id=T.UUID(uuid=gid)))
        while True:
            pump()
            try:
                res = self.get_result_client.receive(rseq, 0.05)
                break
            except PeerTimeout:
                if time.monotonic() > deadline:
                    raise PeerTimeout(
                        f"action {self.name}: goal {gid.hex()} accepted but no result within {timeout:.1f} s; "
                        f"{len(out.feedback)} feedback, statuses {[STATUS_NAMES.get(s, s) for s in out.statuses]}")
        # Feedback published before the result can still be in flight on its own topic.
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            pump()
            time.sleep(0.02)
        out.status, out.result = res.status, res.result
        return out


# ---------------------------------------------------------------------------------------------
# Parameters


def to_parameter_value(v) -> T.ParameterValue:
    P = T.ParameterType
    if isinstance(v, T.ParameterValue):
        return v
    if v is None:
        return T.ParameterValue(type=P.PARAMETER_NOT_SET)
    if isinstance(v, bool):
        return T.ParameterValue(type=P.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return T.ParameterValue(type=P.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return T.ParameterValue(type=P.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, str):
        return T.ParameterValue(type=P.PARAMETER_STRING, string_value=v)
    if isinstance(v, (bytes, bytearray)):
        return T.ParameterValue(type=P.PARAMETER_BYTE_ARRAY, byte_array_value=bytes(v))
    if isinstance(v, (list, tuple)):
        v = list(v)
        if all(isinstance(x, bool) for x in v):
            return T.ParameterValue(type=P.PARAMETER_BOOL_ARRAY, bool_array_value=v)
        if all(isinstance(x, int) and not isinstance(x, bool) for x in v):
            return T.ParameterValue(type=P.PARAMETER_INTEGER_ARRAY, integer_array_value=v)
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            return T.ParameterValue(type=P.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(x) for x in v])
        if all(isinstance(x, str) for x in v):
            return T.ParameterValue(type=P.PARAMETER_STRING_ARRAY, string_array_value=v)
    raise TypeError(f"no ROS parameter type for {v!r}")


def from_parameter_value(pv: T.ParameterValue):
    P = T.ParameterType
    return {
        P.PARAMETER_NOT_SET: lambda: None,
        P.PARAMETER_BOOL: lambda: pv.bool_value,
        P.PARAMETER_INTEGER: lambda: pv.integer_value,
        P.PARAMETER_DOUBLE: lambda: pv.double_value,
        P.PARAMETER_STRING: lambda: pv.string_value,
        P.PARAMETER_BYTE_ARRAY: lambda: bytes(pv.byte_array_value),
        P.PARAMETER_BOOL_ARRAY: lambda: list(pv.bool_array_value),
        P.PARAMETER_INTEGER_ARRAY: lambda: list(pv.integer_array_value),
        P.PARAMETER_DOUBLE_ARRAY: lambda: list(pv.double_array_value),
        P.PARAMETER_STRING_ARRAY: lambda: list(pv.string_array_value),
    }.get(pv.type, lambda: _raise(ValueError(f"unknown parameter type {pv.type}")))()


def _raise(e):
    raise e


PARAM_SERVICES = {
    "get_parameters": (T.GetParameters_Request, T.GetParameters_Response),
    "set_parameters": (T.SetParameters_Request, T.SetParameters_Response),
    "set_parameters_atomically": (T.SetParametersAtomically_Request, T.SetParametersAtomically_Response),
    "list_parameters": (T.ListParameters_Request, T.ListParameters_Response),
    "describe_parameters": (T.DescribeParameters_Request, T.DescribeParameters_Response),
    "get_parameter_types": (T.GetParameterTypes_Request, T.GetParameterTypes_Response),
}


# ---------------------------------------------------------------------------------------------
# Graph


@dataclass
class NodeInfo:
    namespace: str
    name: str
    participant_gid: bytes
    reader_gids: List[bytes]
    writer_gids: List[bytes]

    @property
    def fqn(self) -> str:
        return self.namespace.rstrip("/") + "/" + self.name


# ---------------------------------------------------------------------------------------------


class Peer:
    """One DDS participant acting as one ROS node (`node_name`, announced on ros_discovery_info)."""

    def __init__(self, domain_id: Optional[int] = None, node_name: str = "rospeer", namespace: str = "/",
                 config: Optional[str] = None, rcvbuf: int = 0, announce: bool = True):
        if domain_id is None:
            domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        self.domain_id = domain_id
        if config is None and not os.environ.get("CYCLONEDDS_URI"):
            config = localhost_config(rcvbuf)
        try:
            self.domain = Domain(domain_id, config) if config else None
        except DDSException as e:
            if e.code != DDSException.DDS_RETCODE_PRECONDITION_NOT_MET:
                raise
            raise RuntimeError(f"domain {domain_id} is already open in this process (another Peer "
                               f"still holds it; take ids from random_domain_id): {e}") from e
        self.dp = DomainParticipant(domain_id, qos=Qos(Policy.Userdata(b"enclave=/;")))
        self.node_name, self.namespace = node_name, namespace
        self._topics: Dict[Tuple[str, str], Topic] = {}
        self._clients: Dict[Tuple[str, str], ServiceClient] = {}
        self._reader_gids: List[bytes] = []
        self._writer_gids: List[bytes] = []
        self._announce = None
        self._lock = threading.Lock()
        self._graph = Subscription(self, "ros_discovery_info", T.ParticipantEntitiesInfo,
                                   QOS_DISCOVERY_INFO_READER)
        self._graph_state: Dict[bytes, T.ParticipantEntitiesInfo] = {}
        if announce:
            self._announce = Publication(self, "ros_discovery_info", T.ParticipantEntitiesInfo,
                                         QOS_DISCOVERY_INFO)
            self._publish_graph()

    # -- plumbing ---------------------------------------------------------------------------

    @property
    def gid(self) -> bytes:
        return self.dp.guid.bytes

    def topic(self, dds_name: str, msg_type: Type[IdlStruct]) -> Topic:
        key = (dds_name, msg_type.__idl_typename__)
        if key not in self._topics:
            self._topics[key] = Topic(self.dp, dds_name, msg_type)
        return self._topics[key]

    def _endpoint_created(self, reader=None, writer=None):
        if reader is not None:
            self._reader_gids.append(reader.guid.bytes)
        if writer is not None:
            self._writer_gids.append(writer.guid.bytes)
        if self._announce is not None:
            self._publish_graph()

    def _publish_graph(self):
        info = T.ParticipantEntitiesInfo(
            gid=T.Gid(data=self.gid),
            node_entities_info_seq=[T.NodeEntitiesInfo(
                node_namespace=self.namespace, node_name=self.node_name,
                reader_gid_seq=[T.Gid(data=g) for g in self._reader_gids],
                writer_gid_seq=[T.Gid(data=g) for g in self._writer_gids])])
        self._announce.write(info)

    def close(self):
        for attr in ("_clients", "_topics"):
            getattr(self, attr).clear()
        self._graph = self._announce = None
        self.dp = None
        self.domain = None
        import gc
        gc.collect()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- topics -----------------------------------------------------------------------------

    def subscribe(self, name: str, msg_type, qos: Qos = QOS_DEFAULT, raw: bool = False) -> Subscription:
        return Subscription(self, "rt" + fq_name(name, self.namespace), T.lookup(msg_type), qos, raw=raw)

    def publisher(self, name: str, msg_type, qos: Qos = QOS_DEFAULT) -> Publication:
        return Publication(self, "rt" + fq_name(name, self.namespace), T.lookup(msg_type), qos)

    def topic_echo(self, name: str, msg_type, n: int = 1, timeout: float = 15.0, qos: Qos = QOS_DEFAULT,
                   predicate=None) -> list:
        """Like `ros2 topic echo --times n`: the first n messages after subscribing."""
        return self.subscribe(name, msg_type, qos).wait(n, timeout, predicate, what=f"topic {name}")

    def topic_pub(self, name: str, msg_type, msg, times: int = 1, rate_hz: float = 10.0,
                  wait_matching: int = 1, timeout: float = 15.0, qos: Qos = QOS_DEFAULT,
                  settle: float = 0.3, keep_alive: float = 0.1) -> Publication:
        """Like `ros2 topic pub --times N -w M --keep-alive K`: wait for M matched subscriptions,
        publish N times at `rate_hz`, wait for the reliable acknowledgements, keep the writer
        K s more (the CLI's default 0.1 s). The writer is deleted when the returned
        Publication is dropped."""
        pub = self.publisher(name, msg_type, qos)
        if wait_matching and not pub.wait_matched(wait_matching, timeout):
            raise PeerTimeout(f"topic {name}: {pub.matched()} of {wait_matching} subscriptions matched "
                              f"after {timeout:.1f} s")
        if settle:
            time.sleep(settle)
        msgs = msg if isinstance(msg, list) else [msg] * times
        for i, m in enumerate(msgs):
            if i:
                time.sleep(1.0 / rate_hz)
            pub.write(m)
        pub.wait_for_acks(5.0)
        if keep_alive:
            time.sleep(keep_alive)
        return pub

    # -- services ---------------------------------------------------------------------------

    def service_client(self, name: str, req_type, resp_type=None) -> ServiceClient:
        req_type = T.lookup(req_type)
        if resp_type is None:
            resp_type = T.lookup(T.ros_type_name(req_type).replace("_Request", "_Response"))
        resp_type = T.lookup(resp_type)
        key = (fq_name(name, self.namespace), req_type.__idl_typename__)
        if key not in self._clients:
            self._clients[key] = ServiceClient(self, fq_name(name, self.namespace), req_type, resp_type)
        return self._clients[key]

    def service_call(self, name: str, req_type, resp_type, req, timeout: float = 15.0):
        """Like `ros2 service call NAME TYPE REQ` (rmw_cyclonedds mapping)."""
        return self.service_client(name, req_type, resp_type).call(req, timeout)

    def service_server(self, name: str, req_type, resp_type, handler) -> ServiceServer:
        return ServiceServer(self, fq_name(name, self.namespace), T.lookup(req_type), T.lookup(resp_type), handler)

    # -- actions ----------------------------------------------------------------------------

    def action_client(self, name: str, action) -> ActionClient:
        return ActionClient(self, fq_name(name, self.namespace), action)

    def action_send_goal(self, name: str, goal, timeout: float = 30.0, feedback_cb=None) -> ActionOutcome:
        """Like `ros2 action send_goal --feedback NAME TYPE GOAL`; the action type comes from
        the goal's class (e.g. Inspect_Goal -> strawberry_interfaces/action/Inspect)."""
        return self.action_client(name, goal).send_goal(goal, timeout, feedback_cb)

    # -- parameters -------------------------------------------------------------------------

    def param_client(self, node: str, service: str) -> ServiceClient:
        req, resp = PARAM_SERVICES[service]
        return self.service_client(f"{node_fqn(node)}/{service}", req, resp)

    def param_get(self, node: str, names: Iterable[str], timeout: float = 15.0) -> Dict[str, Any]:
        """Like `ros2 param get`: {name: python value (None = not set)}."""
        names = list(names)
        resp = self.param_client(node, "get_parameters").call(T.GetParameters_Request(names=names), timeout)
        if len(resp.values) != len(names):
            raise ValueError(f"{node}/get_parameters answered {len(resp.values)} values for {len(names)} names")
        return {n: from_parameter_value(v) for n, v in zip(names, resp.values)}

    def param_get_raw(self, node: str, names: Iterable[str], timeout: float = 15.0) -> List[T.ParameterValue]:
        return self.param_client(node, "get_parameters").call(T.GetParameters_Request(names=list(names)),
                                                              timeout).values

    def param_set(self, node: str, values: Dict[str, Any], timeout: float = 15.0) -> List[T.SetParametersResult]:
        """Like `ros2 param set`: one SetParametersResult per parameter."""
        params = [T.Parameter(name=k, value=to_parameter_value(v)) for k, v in values.items()]
        return self.param_client(node, "set_parameters").call(T.SetParameters_Request(parameters=params),
                                                              timeout).results

    def param_set_atomically(self, node: str, values: Dict[str, Any], timeout: float = 15.0) -> T.SetParametersResult:
        params = [T.Parameter(name=k, value=to_parameter_value(v)) for k, v in values.items()]
        return self.param_client(node, "set_parameters_atomically").call(
            T.SetParametersAtomically_Request(parameters=params), timeout).result

    def param_list(self, node: str, prefixes: Sequence[str] = (), depth: int = 0,
                   timeout: float = 15.0) -> T.ListParametersResult:
        return self.param_client(node, "list_parameters").call(
            T.ListParameters_Request(prefixes=list(prefixes), depth=depth), timeout).result

    def param_describe(self, node: str, names: Iterable[str], timeout: float = 15.0) -> List[T.ParameterDescriptor]:
        return self.param_client(node, "describe_parameters").call(
            T.DescribeParameters_Request(names=list(names)), timeout).descriptors

    def param_types(self, node: str, names: Iterable[str], timeout: float = 15.0) -> List[int]:
        return list(self.param_client(node, "get_parameter_types").call(
            T.GetParameterTypes_Request(names=list(names)), timeout).types)

    # -- graph ------------------------------------------------------------------------------

    def graph_nodes(self) -> List[NodeInfo]:
        """Nodes from the latest ros_discovery_info sample of every other participant."""
        for s in self._graph.take():
            self._graph_state[bytes(s.gid.data)] = s
        out = []
        for pgid, info in self._graph_state.items():
            for n in info.node_entities_info_seq:
                out.append(NodeInfo(n.node_namespace, n.node_name, pgid,
                                    [bytes(g.data) for g in n.reader_gid_seq],
                                    [bytes(g.data) for g in n.writer_gid_seq]))
        return out

    def discovered_endpoints(self) -> List[Dict[str, Any]]:
        """Every remote reader and writer Cyclone has discovered (SEDP), as dicts with
        kind ('reader'/'writer'), gid (16-byte GUID), participant_gid, topic (DDS name), type."""
        from cyclonedds.builtin import (BuiltinDataReader, BuiltinTopicDcpsPublication,
                                        BuiltinTopicDcpsSubscription)
        if not hasattr(self, "_sedp"):
            self._sedp = {"writer": BuiltinDataReader(self.dp, BuiltinTopicDcpsPublication),
                          "reader": BuiltinDataReader(self.dp, BuiltinTopicDcpsSubscription)}
        out = []
        own = self.dp.guid.bytes
        for kind, reader in self._sedp.items():
            for s in reader.read(N=10000):
                if not getattr(s, "topic_name", None) or s.participant_key.bytes == own:
                    continue
                out.append({"kind": kind, "gid": s.key.bytes, "participant_gid": s.participant_key.bytes,
                            "topic": s.topic_name, "type": s.type_name})
        return out

    def node_list(self, timeout: float = 5.0, wait_for: Optional[str] = None) -> List[str]:
        """Like `ros2 node list`: fully qualified names of the other participants' nodes.
        Waits `timeout` s for discovery, or less once `wait_for` (a fq name) is listed."""
        deadline = time.monotonic() + timeout
        while True:
            names = sorted({n.fqn for n in self.graph_nodes()})
            if (wait_for and node_fqn(wait_for) in names) or time.monotonic() > deadline:
                return names
            self._graph.wait_data(min(0.2, max(0.0, deadline - time.monotonic())))


_domain_ids_given: set = set()


def random_domain_id(lo: int = 1, hi: int = 100) -> int:
    """A random id in [lo, hi] that no earlier call in this process returned, while the range
    has one left: a module's long-lived node and a test's own node on the same id would see
    each other's topics, and Cyclone refuses a second configured Domain for a live id."""
    free = [d for d in range(lo, hi + 1) if d not in _domain_ids_given]
    d = random.SystemRandom().choice(free or list(range(lo, hi + 1)))
    _domain_ids_given.add(d)
    return d
