"""Interop tests: the Rust `interop_fixture` node against an independent Cyclone DDS peer
(cyclonedds-python with hand-written types, rmw_cyclonedds wire conventions). PROTOCOL.md
beside this file is the contract.

    .venv/bin/python -m pytest tests/interop/test_cyclone.py -v

Environment:
  INTEROP_FIXTURE          path of the fixture binary (default target/debug/interop_fixture)
  INTEROP_REQUIRE_FIXTURE  1 = fail instead of skip when the binary is missing
  INTEROP_DOMAIN_ID        fixed ROS_DOMAIN_ID (default: random 1..100 per test session)
  CYCLONEDDS_URI           overrides the peer's built-in localhost-only Cyclone configuration

The type checks at the end (hand-written types vs rosbags' definitions) need no fixture.
"""

import math
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests" / "cdr"))

import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402

FIXTURE = os.environ.get("INTEROP_FIXTURE", str(REPO / "target" / "debug" / "interop_fixture"))
NODE = "interop_fixture"
FRAME = "camera_color_optical_frame"
FIRST_TIMEOUT = 30.0   # the first sample of a topic includes discovery
TIMEOUT = 15.0


# ---------------------------------------------------------------------------------------------
# fixtures


class FixtureProcess:
    def __init__(self, proc: subprocess.Popen, log: Path, domain_id: int):
        self.proc, self.log, self.domain_id = proc, log, domain_id

    def log_tail(self, n: int = 40) -> str:
        try:
            lines = self.log.read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        return "\n".join(lines[-n:]) or "(empty log)"

    def context(self) -> str:
        state = "running" if self.proc.poll() is None else f"EXITED with {self.proc.returncode}"
        return (f"\n--- interop_fixture (pid {self.proc.pid}, ROS_DOMAIN_ID={self.domain_id}, {state}); "
                f"log {self.log}, last lines:\n{self.log_tail()}\n---")

    def check_alive(self):
        if self.proc.poll() is not None:
            pytest.fail(f"interop_fixture is not running{self.context()}")

    def stop(self):
        if self.proc.poll() is None:
            for sig, wait in ((signal.SIGINT, 5), (signal.SIGTERM, 3), (signal.SIGKILL, 3)):
                self.proc.send_signal(sig)
                try:
                    self.proc.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue


@pytest.fixture(scope="session")
def domain_id() -> int:
    if os.environ.get("INTEROP_DOMAIN_ID"):
        return int(os.environ["INTEROP_DOMAIN_ID"])
    return R.random_domain_id(1, 100)


@pytest.fixture(scope="session")
def fixture_proc(domain_id, tmp_path_factory):
    if not os.access(FIXTURE, os.X_OK):
        msg = f"interop fixture {FIXTURE} not built (cargo build -p interop_fixture)"
        if os.environ.get("INTEROP_REQUIRE_FIXTURE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    log = tmp_path_factory.mktemp("interop") / "interop_fixture.log"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    env.setdefault("RUST_LOG", "warn")
    with open(log, "wb") as logf:
        proc = subprocess.Popen([FIXTURE, "--ros-args", "-r", f"__node:={NODE}"], stdout=logf,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
    fx = FixtureProcess(proc, log, domain_id)
    time.sleep(0.5)
    fx.check_alive()
    yield fx
    fx.stop()


@pytest.fixture(scope="session")
def peer(fixture_proc, domain_id):
    p = R.Peer(domain_id=domain_id, node_name="interop_peer")
    yield p
    p.close()


@pytest.fixture
def fx(fixture_proc):
    fixture_proc.check_alive()
    yield fixture_proc
    fixture_proc.check_alive()


# ---------------------------------------------------------------------------------------------
# comparison helpers: collect every mismatch, then fail once with all of them


class Expect:
    def __init__(self, what: str, fx: FixtureProcess = None):
        self.what, self.fx, self.problems = what, fx, []

    def eq(self, path, actual, expected):
        if actual != expected or type(actual) is not type(expected) and not (
                isinstance(actual, (int, float)) and isinstance(expected, (int, float))):
            self.problems.append(f"{path}: got {actual!r}, expected {expected!r}")

    def close(self, path, actual, expected, tol):
        if not (isinstance(actual, float) and math.isclose(actual, expected, rel_tol=0, abs_tol=tol)):
            self.problems.append(f"{path}: got {actual!r}, expected {expected!r} (± {tol})")

    def f32(self, path, actual, expected, tol=1e-6):
        self.close(path, actual, float(np.float32(expected)), tol)

    def seq_close(self, path, actual, expected, tol):
        if len(actual) != len(expected):
            self.problems.append(f"{path}: got {len(actual)} elements {list(actual)!r}, expected {expected!r}")
            return
        for i, (a, e) in enumerate(zip(actual, expected)):
            self.close(f"{path}[{i}]", a, e, tol)

    def blob(self, path, actual: bytes, expected: bytes):
        if not isinstance(actual, (bytes, bytearray)):
            actual = bytes(actual)
        if actual == expected:
            return
        if len(actual) != len(expected):
            self.problems.append(f"{path}: {len(actual)} bytes, expected {len(expected)}")
        for i, (a, e) in enumerate(zip(actual, expected)):
            if a != e:
                self.problems.append(f"{path}: first difference at byte {i}: got {actual[i:i + 8].hex(' ')}, "
                                     f"expected {expected[i:i + 8].hex(' ')}")
                break

    def header(self, path, h, seq):
        self.eq(f"{path}.stamp.sec", h.stamp.sec, seq)
        self.eq(f"{path}.stamp.nanosec", h.stamp.nanosec, 500)
        self.eq(f"{path}.frame_id", h.frame_id, FRAME)

    def check(self):
        if self.problems:
            ctx = self.fx.context() if self.fx else ""
            shown = "\n  ".join(self.problems[:25])
            more = f"\n  ... and {len(self.problems) - 25} more" if len(self.problems) > 25 else ""
            pytest.fail(f"{self.what}: {len(self.problems)} mismatches:\n  {shown}{more}{ctx}", pytrace=False)


def wait_samples(sub: R.Subscription, n: int, fx: FixtureProcess, what: str, predicate=None, timeout=FIRST_TIMEOUT):
    try:
        return sub.wait(n, timeout, predicate, what=what)
    except R.PeerTimeout as e:
        pytest.fail(f"{e}{fx.context()}", pytrace=False)


def check_seqs(what, seqs, fx):
    if any(b <= a for a, b in zip(seqs, seqs[1:])):
        pytest.fail(f"{what}: header.stamp.sec (= seq) not increasing: {seqs}{fx.context()}", pytrace=False)


# ---------------------------------------------------------------------------------------------
# Rust -> peer


def test_image(peer, fx):
    sub = peer.subscribe("/interop/image", T.Image)
    samples = wait_samples(sub, 3, fx, "topic /interop/image")
    idx = np.arange(9216, dtype=np.int64)
    seqs = []
    for m in samples:
        seq = m.header.stamp.sec
        seqs.append(seq)
        e = Expect(f"/interop/image seq {seq}", fx)
        e.header("header", m.header, seq)
        e.eq("height", m.height, 48)
        e.eq("width", m.width, 64)
        e.eq("encoding", m.encoding, "rgb8")
        e.eq("is_bigendian", m.is_bigendian, 0)
        e.eq("step", m.step, 192)
        e.blob("data", m.data, ((idx * 7 + seq) % 256).astype(np.uint8).tobytes())
        e.check()
    check_seqs("/interop/image", seqs, fx)


def test_camera_info(peer, fx):
    sub = peer.subscribe("/interop/camera_info", T.CameraInfo)
    for m in wait_samples(sub, 2, fx, "topic /interop/camera_info"):
        seq = m.header.stamp.sec
        e = Expect(f"/interop/camera_info seq {seq}", fx)
        e.header("header", m.header, seq)
        e.eq("height", m.height, 48)
        e.eq("width", m.width, 64)
        e.eq("distortion_model", m.distortion_model, "plumb_bob")
        e.eq("d", list(m.d), [0.1, 0.2, 0.3, 0.4, 0.5])
        e.eq("k", list(m.k), [float(i) for i in range(1, 10)])
        e.eq("r", list(m.r), [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
        e.eq("p", list(m.p), [float(i) for i in range(1, 13)])
        e.eq("binning_x", m.binning_x, 1)
        e.eq("binning_y", m.binning_y, 2)
        e.eq("roi", (m.roi.x_offset, m.roi.y_offset, m.roi.height, m.roi.width, m.roi.do_rectify),
             (1, 2, 3, 4, True))
        e.check()


def test_joint_states(peer, fx):
    sub = peer.subscribe("/interop/joint_states", T.JointState)
    for m in wait_samples(sub, 2, fx, "topic /interop/joint_states"):
        seq = m.header.stamp.sec
        e = Expect(f"/interop/joint_states seq {seq}", fx)
        e.header("header", m.header, seq)
        e.eq("name", list(m.name), ["j1", "j2", "j3", "j4", "j5"])
        e.seq_close("position", m.position, [0.1 * (k + 1) + seq for k in range(5)], 1e-9)
        e.eq("velocity", list(m.velocity), [])
        e.eq("effort", list(m.effort), [1.5])
        e.check()


def test_detections(peer, fx):
    sub = peer.subscribe("/interop/detections", T.StrawberryDetectionArray)
    for m in wait_samples(sub, 2, fx, "topic /interop/detections"):
        seq = m.header.stamp.sec
        e = Expect(f"/interop/detections seq {seq}", fx)
        e.header("header", m.header, seq)
        e.eq("image_width", m.image_width, 64)
        e.eq("image_height", m.image_height, 48)
        e.eq("model_name", m.model_name, "fixture")
        e.eq("len(detections)", len(m.detections), 2)
        for k, d in enumerate(m.detections[:2]):
            p = f"detections[{k}]"
            e.eq(f"{p}.id", d.id, k)
            e.eq(f"{p}.track_id", d.track_id, 10 + k if k == 0 else -1)
            e.eq(f"{p}.class_id", d.class_id, k)
            e.eq(f"{p}.class_name", d.class_name, ["ripe", "unripe"][k])
            e.f32(f"{p}.score", d.score, 0.5 + 0.25 * k, tol=0.0)
            b = d.bbox
            e.eq(f"{p}.bbox", (b.x_offset, b.y_offset, b.height, b.width, b.do_rectify), (3 + k, 4, 5, 3, False))
            e.eq(f"{p}.mask.encoding", d.mask.encoding, "mono8")
            e.eq(f"{p}.mask.(height, width, step)", (d.mask.height, d.mask.width, d.mask.step), (5, 3, 3))
            e.eq(f"{p}.mask.header.frame_id", d.mask.header.frame_id, FRAME)
            e.blob(f"{p}.mask.data", d.mask.data, bytes(255 * (i % 2) for i in range(15)))
            e.eq(f"{p}.mask_area", d.mask_area, 7 + k)
            e.seq_close(f"{p}.centroid", [d.centroid.x, d.centroid.y, d.centroid.z], [0.1 * k, -0.2, 0.3], 1e-12)
            e.eq(f"{p}.centroid_valid", d.centroid_valid, k == 0)
        e.check()


# ---------------------------------------------------------------------------------------------
# peer -> Rust


@pytest.fixture(scope="session")
def echo_sub(peer, fixture_proc):
    sub = peer.subscribe("/interop/chatter_echo", T.String)
    if not sub.wait_matched(1, FIRST_TIMEOUT):
        pytest.fail(f"no writer on /interop/chatter_echo matched in {FIRST_TIMEOUT} s{fixture_proc.context()}")
    return sub


def publish_and_expect_echo(peer, echo_sub, fx, topic, msg_type, msg, expected: str, keep_alive=0.1,
                            hold_writer=True, timeout=TIMEOUT):
    """`ros2 topic pub --times 1` and wait for the fixture's echo. hold_writer keeps our
    writer alive until the echo arrived; otherwise it is deleted `keep_alive` s after the
    sample was acknowledged."""
    echo_sub.take()  # drop older echoes
    try:
        pub = peer.topic_pub(  # noqa: F841 - held (writer alive) until the echo arrived
            topic, msg_type, msg, times=1, timeout=FIRST_TIMEOUT, keep_alive=keep_alive)
    except R.PeerTimeout as e:
        pytest.fail(f"{e}{fx.context()}", pytrace=False)
    if not hold_writer:
        del pub
    seen = []

    def match(s):
        seen.append(s.data)
        return s.data == expected
    try:
        echo_sub.wait(1, timeout, match)
        return
    except R.PeerTimeout:
        pass
    pytest.fail(f"published on {topic}, expected {expected!r} on /interop/chatter_echo within {timeout} s; "
                f"got {seen[-5:]!r}{fx.context()}", pytrace=False)


def test_chatter_echo(peer, echo_sub, fx):
    token = f"hello from cyclone {uuid.uuid4().hex[:8]} äöü"
    publish_and_expect_echo(peer, echo_sub, fx, "/interop/chatter", T.String, T.String(data=token),
                            f"echo: {token}")


@pytest.mark.xfail(strict=False, reason=(
    "observed 2026-12-13: the fixture (rustdds reader) loses about half of the samples whose "
    "writer is deleted right after the sample was acknowledged (before the fixture's loop takes it); "
    "with the writer kept 0.1 s (ros2 topic pub's default --keep-alive) none is lost"))
def test_chatter_echo_writer_gone_at_once(peer, echo_sub, fx):
    """A sample a reliable reader has acknowledged must stay readable after its writer left
    (DDS: the instance becomes NOT_ALIVE_NO_WRITERS, the data stays in the reader cache),
    e.g. `ros2 topic pub --times 1 --keep-alive 0`."""
    lost = []
    for i in range(6):
        token = f"short-lived writer {i} {uuid.uuid4().hex[:6]}"
        try:
            publish_and_expect_echo(peer, echo_sub, fx, "/interop/chatter", T.String, T.String(data=token),
                                    f"echo: {token}", keep_alive=0.0, hold_writer=False, timeout=3.0)
        except pytest.fail.Exception:
            lost.append(i)
    assert not lost, f"no echo for {len(lost)} of 6 samples whose writer was deleted right after the ack: {lost}"


def test_peer_joint_states_echo(peer, echo_sub, fx):
    names = ["shoulder", "elbow", f"w{uuid.uuid4().hex[:4]}"]
    pos = [1.0, -2.5, 0.3333333]
    msg = T.JointState(header=T.Header(stamp=T.Time(sec=1, nanosec=2), frame_id="base_link"),
                       name=names, position=pos, velocity=[0.0] * 3, effort=[])
    expected = f"joint_states: {','.join(names)} {','.join(f'{x:.3f}' for x in pos)}"
    publish_and_expect_echo(peer, echo_sub, fx, "/interop/peer_joint_states", T.JointState, msg, expected)


@pytest.mark.parametrize("width,height,encoding,channels", [(64, 48, "rgb8", 3), (640, 480, "rgb8", 3),
                                                            (640, 480, "16UC1", 2)])
def test_peer_image_echo(peer, echo_sub, fx, width, height, encoding, channels):
    rng = np.random.default_rng(width * height + channels)
    data = rng.integers(0, 256, width * height * channels, dtype=np.uint8).tobytes()
    msg = T.Image(header=T.Header(stamp=T.Time(sec=5, nanosec=6), frame_id=FRAME), height=height, width=width,
                  encoding=encoding, is_bigendian=0, step=width * channels, data=data)
    expected = f"image: {width}x{height} {encoding} sum={int(np.frombuffer(data, np.uint8).sum(dtype=np.uint64))}"
    publish_and_expect_echo(peer, echo_sub, fx, "/interop/peer_image", T.Image, msg, expected)


# ---------------------------------------------------------------------------------------------
# service


@pytest.mark.parametrize("seed,plants", [(12345, 7), (42, -1), (2**63 + 99, 0)])
def test_regenerate_world(peer, fx, seed, plants):
    req = T.RegenerateWorld_Request(seed=seed, plants_per_row=plants, occlusion=0.25, light=-1.0)
    try:
        resp = peer.service_call("/interop/regenerate_world", T.RegenerateWorld_Request,
                                 T.RegenerateWorld_Response, req, timeout=FIRST_TIMEOUT)
    except (R.PeerTimeout, ValueError) as e:
        pytest.fail(f"{e}{fx.context()}", pytrace=False)
    e = Expect(f"/interop/regenerate_world seed {seed} plants_per_row {plants}", fx)
    e.eq("success", resp.success, True)
    e.eq("message", resp.message, f"seed {seed} plants {plants}")
    e.eq("plant_count", resp.plant_count, max(plants, 0))
    e.eq("berry_count", resp.berry_count, seed % 100)
    e.check()


# ---------------------------------------------------------------------------------------------
# action


def test_a_duplicate_goal_id_is_refused_and_not_run_again(peer, fx):
    """rclcpp's rule: a SendGoal whose goal id the server knows is rejected, and the goal runs
    once (the fixture's goal publishes its 3 feedback messages once)."""
    client = peer.action_client("/interop/inspect", T.Inspect_Goal)
    gid = uuid.uuid4().bytes
    goal = T.Inspect_Goal(track_ids=[7], method=T.Inspect_Goal.METHOD_NGVS,
                          timeout_per_berry=T.Duration(sec=3, nanosec=0))
    try:
        first = client.send_goal(goal, timeout=60.0, goal_id=gid)
        again = client.send_goal(goal, timeout=20.0, goal_id=gid)
    except (R.PeerTimeout, ValueError) as e:
        pytest.fail(f"{e}{fx.context()}", pytrace=False)
    e = Expect("a goal id sent twice", fx)
    e.eq("first accepted", first.accepted, True)
    e.eq("first status", R.STATUS_NAMES.get(first.status, first.status), "SUCCEEDED")
    e.eq("first feedback messages", len(first.feedback), 3)
    e.eq("second accepted", again.accepted, False)
    time.sleep(1.0)
    extra = [fm for fm in client.feedback_sub.take() if bytes(fm.goal_id.uuid) == gid]
    e.eq("feedback for the id after the refusal", len(again.feedback) + len(extra), 0)
    e.check()


@pytest.mark.parametrize("track_ids", [[5, 9, 11], []])
def test_inspect_action(peer, fx, track_ids):
    goal = T.Inspect_Goal(track_ids=track_ids, method=T.Inspect_Goal.METHOD_NGVS,
                          timeout_per_berry=T.Duration(sec=3, nanosec=0))
    try:
        out = peer.action_send_goal("/interop/inspect", goal, timeout=60.0)
    except (R.PeerTimeout, ValueError) as e:
        pytest.fail(f"{e}{fx.context()}", pytrace=False)
    e = Expect(f"/interop/inspect goal {track_ids}", fx)
    e.eq("accepted", out.accepted, True)
    if not out.accepted:
        e.check()
    e.eq("get_result status", R.STATUS_NAMES.get(out.status, out.status), "SUCCEEDED")
    e.eq("number of feedback messages for our goal", len(out.feedback), 3)
    for i, f in enumerate(out.feedback[:3]):
        p = f"feedback[{i}]"
        e.eq(f"{p}.track_id", f.track_id, track_ids[0] if track_ids else -1)
        e.eq(f"{p}.berry_index", f.berry_index, 0)
        e.eq(f"{p}.berry_count", f.berry_count, len(track_ids))
        e.eq(f"{p}.phase", f.phase, "ngvs")
        e.eq(f"{p}.iteration", f.iteration, i)
        e.f32(f"{p}.predicted_accuracy", f.predicted_accuracy, 0.5 + 0.1 * i)
        e.f32(f"{p}.gradient_x", f.gradient_x, 0.25 * i)
        e.f32(f"{p}.gradient_z", f.gradient_z, -0.25 * i)
        e.eq(f"{p}.camera_pose.header.frame_id", f.camera_pose.header.frame_id, "base_link")
    r = out.result
    if r is not None:
        e.eq("result.succeeded", r.succeeded, len(track_ids))
        e.eq("result.failed", r.failed, 0)
        e.eq("result.message", r.message, f"inspected {len(track_ids)}")
        e.eq("len(result.inspections)", len(r.inspections), len(track_ids))
        for k, (ins, tid) in enumerate(zip(r.inspections, track_ids)):
            p = f"result.inspections[{k}]"
            e.eq(f"{p}.track_id", ins.track_id, tid)
            e.eq(f"{p}.class_id", ins.class_id, 0)
            e.eq(f"{p}.outcome", ins.outcome, T.BerryInspection.OUTCOME_SUCCEEDED)
            e.eq(f"{p}.reason", ins.reason, "ok")
            e.f32(f"{p}.reading.accuracy", ins.reading.accuracy, 0.9, tol=0.0)
            e.f32(f"{p}.reading.brix", ins.reading.brix, 8.5, tol=0.0)
    # The status topic must have listed our goal at some point (ros2 action send_goal shows it).
    if not out.statuses:
        e.problems.append(f"no GoalStatusArray on /interop/inspect/_action/status listed goal {out.goal_id.hex()}")
    elif out.statuses[-1] != T.GoalStatus.STATUS_SUCCEEDED:
        e.problems.append(f"last status seen on /status for our goal: "
                          f"{[R.STATUS_NAMES.get(s, s) for s in out.statuses]}, expected SUCCEEDED last")
    e.check()


# ---------------------------------------------------------------------------------------------
# graph


def test_node_list(peer, fx):
    names = peer.node_list(timeout=FIRST_TIMEOUT, wait_for=f"/{NODE}")
    if f"/{NODE}" not in names:
        raw = [(n.namespace, n.name) for n in peer.graph_nodes()]
        pytest.fail(f"ros_discovery_info does not list /{NODE}; nodes seen: {raw}{fx.context()}", pytrace=False)
    info = [n for n in peer.graph_nodes() if n.name == NODE]
    assert info[0].namespace == "/", f"namespace {info[0].namespace!r}, expected '/'"
    assert len(info[0].participant_gid) == 16


def _fixture_endpoints(peer, fx, wanted_prefixes):
    """(node info, the fixture participant's SEDP endpoints whose DDS topic starts with one of
    wanted_prefixes), waiting for the ones PROTOCOL.md implies."""
    peer.node_list(timeout=FIRST_TIMEOUT, wait_for=f"/{NODE}")
    nodes = [n for n in peer.graph_nodes() if n.name == NODE]
    assert nodes, f"/{NODE} not in ros_discovery_info{fx.context()}"
    node = nodes[0]
    must = {("writer", "rt/interop/image"), ("reader", "rt/interop/chatter"),
            ("reader", "rq/interop/regenerate_worldRequest"), ("writer", "rr/interop/regenerate_worldReply"),
            ("reader", f"rq/{NODE}/get_parametersRequest")}
    deadline = time.monotonic() + TIMEOUT
    while True:
        eps = [e for e in peer.discovered_endpoints() if e["participant_gid"] == node.participant_gid]
        have = {(e["kind"], e["topic"]) for e in eps}
        if must <= have or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert must <= have, (
        f"SEDP shows no {sorted(must - have)} for the participant that ros_discovery_info names "
        f"({node.participant_gid.hex()}); its endpoints: {sorted(have)}{fx.context()}")
    return node, [e for e in eps if e["topic"].startswith(tuple(wanted_prefixes))]


def _unlisted(node, eps):
    out = []
    for e in sorted(eps, key=lambda e: (e["kind"], e["topic"])):
        gids = node.writer_gids if e["kind"] == "writer" else node.reader_gids
        if e["gid"] not in gids:
            out.append(f"{e['kind']} {e['topic']} ({e['gid'].hex()})")
    return out


def _still_unlisted(peer, fx, prefixes, keep=lambda m: True):
    """Endpoints not (yet) in the node's ros_discovery_info entry, re-reading the entry until
    they all are or TIMEOUT passes: the entry is republished on every new endpoint and a
    large one takes a moment to arrive (rustdds fragments it)."""
    deadline = time.monotonic() + TIMEOUT
    while True:
        node, eps = _fixture_endpoints(peer, fx, prefixes)
        missing = [m for m in _unlisted(node, eps) if keep(m)]
        if not missing or time.monotonic() > deadline:
            return missing
        time.sleep(0.5)


def test_node_topic_gids(peer, fx):
    """The gids in ros_discovery_info are the DDS GUIDs of the node's topic endpoints (what
    `ros2 node info` uses to attribute publishers/subscribers to nodes)."""
    missing = _still_unlisted(peer, fx, ["rt/"])
    assert not missing, (f"{len(missing)} topic endpoints of /{NODE} are not in its ros_discovery_info "
                         f"entry: {missing}{fx.context()}")


ACTION_INTERNAL = ("/_action/send_goal", "/_action/get_result")


def test_node_service_gids(peer, fx):
    """rmw_cyclonedds also lists each service's request reader and reply writer under the
    node (`ros2 node info` shows the node's services from these)."""
    missing = _still_unlisted(peer, fx, ["rq/", "rr/"], lambda m: not any(a in m for a in ACTION_INTERNAL))
    assert not missing, (f"{len(missing)} service endpoints of /{NODE} are not in its "
                         f"ros_discovery_info entry: {missing}")


@pytest.mark.xfail(strict=True, reason=(
    "known limitation: an action's send_goal and get_result endpoints are made on the DDS "
    "participant, not through the ros2-client node (ros2-client builds their `action` DDS type "
    "names only for its own one-mapping action servers), so they are not in ros_discovery_info; "
    "the action's feedback/status topics and cancel_goal service are"))
def test_action_internal_service_gids(peer, fx):
    node, eps = _fixture_endpoints(peer, fx, ["rq/", "rr/"])
    missing = [m for m in _unlisted(node, eps) if any(a in m for a in ACTION_INTERNAL)]
    assert not missing, missing


# ---------------------------------------------------------------------------------------------
# parameters


def _param_call(fx, fn, *args):
    try:
        return fn(*args, timeout=FIRST_TIMEOUT)
    except (R.PeerTimeout, ValueError) as e:
        pytest.fail(f"{e}{fx.context()}", pytrace=False)


DEFAULTS = {"greeting": "hello", "rate_hz": 10.0, "count": 3, "enabled": True}


def test_param_get_defaults(peer, fx):
    got = _param_call(fx, peer.param_get, NODE, list(DEFAULTS))
    e = Expect("get_parameters of the declared defaults", fx)
    for k, v in DEFAULTS.items():
        e.eq(k, got[k], v)
    e.check()
    P = T.ParameterType
    types = _param_call(fx, peer.param_types, NODE, list(DEFAULTS))
    assert types == [P.PARAMETER_STRING, P.PARAMETER_DOUBLE, P.PARAMETER_INTEGER, P.PARAMETER_BOOL], \
        f"get_parameter_types: {types}{fx.context()}"


def test_param_list_and_describe(peer, fx):
    res = _param_call(fx, peer.param_list, NODE)
    missing = set(DEFAULTS) - set(res.names)
    assert not missing, f"list_parameters lacks {sorted(missing)}: got {list(res.names)}{fx.context()}"
    desc = _param_call(fx, peer.param_describe, NODE, ["greeting", "count"])
    assert [(d.name, d.type) for d in desc] == [("greeting", T.ParameterType.PARAMETER_STRING),
                                                ("count", T.ParameterType.PARAMETER_INTEGER)], \
        f"describe_parameters: {desc}{fx.context()}"


def test_param_set_roundtrip(peer, fx):
    try:
        res = _param_call(fx, peer.param_set, NODE, {"greeting": "bonjour", "count": 5})
        assert [r.successful for r in res] == [True, True], f"set_parameters results: {res}{fx.context()}"
        got = _param_call(fx, peer.param_get, NODE, ["greeting", "count"])
        assert got == {"greeting": "bonjour", "count": 5}, f"after set: {got}{fx.context()}"
        res = _param_call(fx, peer.param_set_atomically, NODE, {"enabled": False})
        assert res.successful, f"set_parameters_atomically: {res}{fx.context()}"
        got = _param_call(fx, peer.param_get, NODE, ["enabled"])
        assert got == {"enabled": False}, f"after atomic set: {got}{fx.context()}"
    finally:
        peer.param_set(NODE, {"greeting": "hello", "count": 3, "enabled": True})


def test_param_set_rate_hz_rejected(peer, fx):
    res = _param_call(fx, peer.param_set, NODE, {"rate_hz": -1.0})
    assert len(res) == 1, f"set_parameters answered {len(res)} results for 1 parameter{fx.context()}"
    assert not res[0].successful, f"rate_hz = -1 was accepted: {res[0]}{fx.context()}"
    assert res[0].reason.strip(), f"rejection of rate_hz = -1 gives no reason{fx.context()}"
    got = _param_call(fx, peer.param_get, NODE, ["rate_hz"])
    assert got == {"rate_hz": 10.0}, f"rate_hz after the rejected set: {got}{fx.context()}"
    res = _param_call(fx, peer.param_set, NODE, {"rate_hz": 20.0})
    try:
        assert res[0].successful, f"rate_hz = 20.0 rejected: {res[0]}{fx.context()}"
        assert _param_call(fx, peer.param_get, NODE, ["rate_hz"]) == {"rate_hz": 20.0}
    finally:
        peer.param_set(NODE, {"rate_hz": 10.0})


# ---------------------------------------------------------------------------------------------
# the hand-written types against rosbags' (independent) definitions; no fixture needed


def _sample_value(cls, counter):
    """A value of `cls` with distinct non-default contents in every field."""
    from cyclonedds.idl._type_normalize import get_extended_type_hints
    from cyclonedds.idl.types import array, sequence
    import typing

    def make(t):
        counter[0] += 1
        c = counter[0]
        if isinstance(t, type) and issubclass(t, T.IdlStruct):
            return _sample_value(t, counter)
        if t is str:
            return f"s{c}"
        if t is bool:
            return c % 2 == 1
        if isinstance(t, (array, sequence)):
            n = t.length if isinstance(t, array) else min(2, t.max_length or 2)
            sub = t.subtype
            if sub in (T.uint8, T.byte) or getattr(sub, "__metadata__", None) in (("uint8",), ("byte",)):
                return bytes((c * 3 + i) % 256 for i in range(n))
            return [make(sub) for _ in range(n)]
        meta = getattr(t, "__metadata__", (None,))[0]
        if meta in ("float32", "float64"):
            return c + 0.5
        if meta is not None:
            return c % 100 + (100 if meta.startswith("u") else -50)
        raise TypeError(f"unhandled {t!r}")
    del typing
    return cls(**{k: make(v) for k, v in get_extended_type_hints(cls).items()})


def _to_json(v):
    if isinstance(v, T.IdlStruct):
        from cyclonedds.idl._type_normalize import get_extended_type_hints
        return {k: _to_json(getattr(v, k)) for k in get_extended_type_hints(type(v))}
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, list):
        return [_to_json(x) for x in v]
    return v


@pytest.fixture(scope="module")
def typestore():
    import check_cdr
    return check_cdr.build_typestore()


@pytest.mark.parametrize("name", sorted(T.ROS_TYPES))
def test_hand_written_type_matches_rosbags(typestore, name):
    """cyclonedds-python's encoding of our hand-written type == rosbags' encoding of the same
    value (rosbags' own Jazzy definitions, or the .msg files for strawberry_interfaces)."""
    import check_cdr
    cls = T.ROS_TYPES[name]
    value = _sample_value(cls, [0])
    cdr = value.serialize()
    ok, detail = check_cdr.check_sample(typestore, {"type": name, "value": _to_json(value), "cdr_hex": cdr.hex()})
    assert ok, f"{name}: {detail}"


def test_image_fast_decode():
    """A 640x480 rgb8 image (921,600 bytes) decodes well inside one 30 Hz frame."""
    img = T.Image(height=480, width=640, encoding="rgb8", step=1920, data=bytes(range(256)) * 3600)
    cdr = img.serialize()
    T.Image.deserialize(cdr)
    t0 = time.perf_counter()
    for _ in range(10):
        out = T.Image.deserialize(cdr)
    per = (time.perf_counter() - t0) / 10
    assert out.data == img.data and isinstance(out.data, bytes)
    assert per < 0.010, f"Image decode takes {per * 1e3:.1f} ms"
