"""A short headless run of the simulator node (`sim_node`) checked from an independent
Cyclone DDS peer (tests/interop/rospeer.py, rmw_cyclonedds wire conventions, hand-written
types): every topic is offered with the right DDS type and QoS, its samples decode and make
sense, the FollowJointTrajectory server behaves as ros2_control's JTC, the sim services answer,
and the node stops cleanly on SIGINT.

    .venv/bin/python -m pytest tests/sim/test_sim_node.py -v

One sim_node process serves the whole module (started by the `sim` fixture, stopped with
SIGINT at the end: exit status 0 expected). Tests run in file order: the joint-state home
check comes before the arm is moved, `/sim/reset` returns it home, `/sim/regenerate_world`
comes last (a new world restarts the sim's clock).

Environment:
  SIM_NODE          path of the binary (default target/debug/sim_node; `cargo build -p sim_node`)
  SIM_REQUIRE_NODE  1 = fail instead of skip when the binary is missing
  SIM_DOMAIN_ID     fixed ROS_DOMAIN_ID (default: random 101..199, apart from tests/interop's 1..100)
  SIM_CAMERA_HZ     camera_rate_hz for the run (default 5.0, keeps a 2-core machine free)
  CYCLONEDDS_URI    overrides the peer's built-in localhost-only Cyclone configuration
"""

import math
import os
import signal
import struct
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
sys.path.insert(0, str(REPO / "tests" / "interop"))

import sim_types as S  # noqa: E402  (registers the extra types in ros2_types' table)
import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402
from cyclonedds.core import Policy  # noqa: E402

SIM_NODE = os.environ.get("SIM_NODE", str(REPO / "target" / "debug" / "sim_node"))
CAMERA_HZ = float(os.environ.get("SIM_CAMERA_HZ", "5.0"))
NODE_FQN = "/sim"
COLOR_FRAME = "camera_color_optical_frame"
JOINTS = ["j1", "j2", "j3", "j4", "j5"]
HOME = [0.0, 0.0, math.pi / 2, 0.0, 0.0]
# urdf/strawberry_robot.urdf
LIMITS = {"j1": (-math.radians(150), math.radians(150)), "j2": (-math.radians(60), math.radians(120)),
          "j3": (-math.radians(110), math.radians(120)), "j4": (-math.radians(90), math.radians(90)),
          "j5": (-math.radians(200), math.radians(200))}
FJT = "/arm_controller/follow_joint_trajectory"
FJT_TYPE = "control_msgs/action/FollowJointTrajectory"

STARTUP_TIMEOUT = 90.0   # world build + MuJoCo model + first render on a busy 2-core machine
FIRST_TIMEOUT = 30.0     # first sample of a topic (includes discovery and matching)
TIMEOUT = 20.0

QOS_SENSOR = R.make_qos(reliable=False, transient_local=False, depth=5)
QOS_RELIABLE = R.make_qos(reliable=True, transient_local=False, depth=10)
QOS_TF = R.make_qos(reliable=True, transient_local=False, depth=100)
QOS_LATCHED = R.make_qos(reliable=True, transient_local=True, depth=1)
QOS_CLOCK = R.make_qos(reliable=False, transient_local=False, depth=1)

CAM = "/camera/camera"
# topic -> (hand-written type, reliable, transient_local, history depth) as the sim must offer it.
TOPICS = {
    f"{CAM}/color/image_raw": (T.Image, False, False, 5),
    f"{CAM}/color/camera_info": (T.CameraInfo, True, False, 10),
    f"{CAM}/color/image_raw/compressed": (S.CompressedImage, False, False, 5),
    f"{CAM}/aligned_depth_to_color/image_raw": (T.Image, False, False, 5),
    f"{CAM}/aligned_depth_to_color/camera_info": (T.CameraInfo, True, False, 10),
    f"{CAM}/aligned_depth_to_color/image_raw/compressedDepth": (S.CompressedImage, False, False, 5),
    "/joint_states": (T.JointState, True, False, 10),
    "/tf": (S.TFMessage, True, False, 100),
    "/tf_static": (S.TFMessage, True, True, 1),
    "/robot_description": (T.String, True, True, 1),
    "/clock": (S.Clock, False, False, 1),
    "/spectrometer/reading": (T.SpectrometerReading, True, False, 10),
    "/spectrometer/lrf_a": (S.LaserScan, False, False, 5),
    "/spectrometer/lrf_b": (S.Range, False, False, 5),
    "/sim/ground_truth": (T.GroundTruthArray, True, False, 10),
}


def qos_for(topic: str):
    _ty, reliable, tl, depth = TOPICS[topic]
    return R.make_qos(reliable=reliable, transient_local=tl, depth=depth)


def stamp_of(header) -> tuple:
    return (header.stamp.sec, header.stamp.nanosec)


def secs(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def ids(topics):
    return [t.strip("/").replace("/", ".") for t in topics]


# ---------------------------------------------------------------------------------------------
# the node under test


class SimProcess:
    def __init__(self, proc: subprocess.Popen, log: Path, domain_id: int, started: float):
        self.proc, self.log, self.domain_id, self.started = proc, log, domain_id, started

    def log_text(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""

    def log_tail(self, n: int = 40) -> str:
        return "\n".join(self.log_text().splitlines()[-n:]) or "(empty log)"

    def context(self) -> str:
        state = "running" if self.proc.poll() is None else f"EXITED with {self.proc.returncode}"
        return (f"\n--- sim_node (pid {self.proc.pid}, ROS_DOMAIN_ID={self.domain_id}, {state}); log "
                f"{self.log}, last lines:\n{self.log_tail()}\n---")

    def check_alive(self):
        if self.proc.poll() is not None:
            pytest.fail(f"sim_node is not running{self.context()}")

    def stop(self, timeout: float = 30.0):
        """SIGINT, as ros2 launch / Ctrl-C; escalates only if the node hangs. Returns
        (exit status, seconds to exit, escalated signal or None)."""
        if self.proc.poll() is not None:
            return self.proc.returncode, 0.0, None
        t0 = time.monotonic()
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
            return self.proc.returncode, time.monotonic() - t0, None
        except subprocess.TimeoutExpired:
            pass
        for sig in (signal.SIGTERM, signal.SIGKILL):
            self.proc.send_signal(sig)
            try:
                self.proc.wait(5)
                return self.proc.returncode, time.monotonic() - t0, sig
            except subprocess.TimeoutExpired:
                continue
        return None, time.monotonic() - t0, signal.SIGKILL


@pytest.fixture(scope="module")
def domain_id() -> int:
    if os.environ.get("SIM_DOMAIN_ID"):
        return int(os.environ["SIM_DOMAIN_ID"])
    return R.random_domain_id(101, 199)


@pytest.fixture(scope="module")
def sim(domain_id, tmp_path_factory):
    if not os.access(SIM_NODE, os.X_OK):
        msg = f"{SIM_NODE} not built (cargo build -p sim_node)"
        if os.environ.get("SIM_REQUIRE_NODE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    log = tmp_path_factory.mktemp("sim") / "sim_node.log"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))   # RUST_LOG: the node's default unless set
    cmd = [SIM_NODE, "--ros-args", "-p", "rate_factor:=1.0", "-p", f"camera_rate_hz:={CAMERA_HZ}"]
    with open(log, "wb") as logf:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=logf, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env)
    sp = SimProcess(proc, log, domain_id, time.monotonic())
    time.sleep(0.3)
    sp.check_alive()
    yield sp
    rc, took, escalated = sp.stop()
    # Teardown check (also done by test_zz_sigint_clean_shutdown when the whole module runs).
    assert escalated is None and rc == 0, (
        f"sim_node did not stop cleanly on SIGINT: exit status {rc} after {took:.1f} s"
        f"{f', needed {escalated.name}' if escalated else ''}{sp.context()}")


@pytest.fixture(scope="module")
def peer(sim, domain_id):
    p = R.Peer(domain_id=domain_id, node_name="sim_test_peer")
    # Ready = the node is in the graph and its loop runs (/clock ticks).
    deadline = time.monotonic() + STARTUP_TIMEOUT
    names = p.node_list(timeout=STARTUP_TIMEOUT, wait_for=NODE_FQN)
    if NODE_FQN not in names:
        p.close()
        pytest.fail(f"{NODE_FQN} not in the ROS graph after {STARTUP_TIMEOUT:.0f} s (nodes: {names})"
                    f"{sim.context()}")
    clock = p.subscribe("/clock", S.Clock, QOS_CLOCK)
    try:
        clock.wait(1, max(5.0, deadline - time.monotonic()), what="first /clock")
    except R.PeerTimeout as e:
        p.close()
        pytest.fail(f"{e}{sim.context()}")
    p.ready_after = time.monotonic() - sim.started
    yield p
    p.close()


@pytest.fixture
def live(sim, peer):
    sim.check_alive()
    yield peer
    sim.check_alive()


@pytest.fixture(scope="module")
def sim_participant(peer) -> bytes:
    for n in peer.graph_nodes():
        if n.fqn == NODE_FQN:
            return n.participant_gid
    pytest.fail(f"{NODE_FQN} not in ros_discovery_info")


def sim_node_info(peer) -> R.NodeInfo:
    for n in peer.graph_nodes():
        if n.fqn == NODE_FQN:
            return n
    raise AssertionError(f"{NODE_FQN} not in ros_discovery_info")


_sedp_readers = {}


def sedp_writers(peer, participant: bytes, dds_topic: str, timeout: float = FIRST_TIMEOUT) -> list:
    """The sim participant's writers on `dds_topic` from Cyclone's DCPSPublication builtin topic
    (SEDP), waiting for discovery."""
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
    if id(peer) not in _sedp_readers:
        _sedp_readers[id(peer)] = BuiltinDataReader(peer.dp, BuiltinTopicDcpsPublication)
    reader = _sedp_readers[id(peer)]
    deadline = time.monotonic() + timeout
    while True:
        found = [s for s in reader.read(N=10000)
                 if getattr(s, "topic_name", None) == dds_topic and s.participant_key.bytes == participant]
        if found or time.monotonic() > deadline:
            return found
        time.sleep(0.1)


def latest_joint_state(peer, timeout: float = TIMEOUT, n: int = 3) -> T.JointState:
    """The last of `n` fresh /joint_states samples (taken after subscribing)."""
    sub = peer.subscribe("/joint_states", T.JointState, QOS_RELIABLE)
    return sub.wait(n, timeout, what="/joint_states")[-1]


def positions_by_name(js: T.JointState) -> dict:
    return dict(zip(js.name, js.position))


# ---------------------------------------------------------------------------------------------
# 1. every topic is offered by the sim's participant with the DDS type and QoS of the table


@pytest.mark.parametrize("topic", list(TOPICS), ids=ids(TOPICS))
def test_topic_offered_with_type_reliability_durability(live, sim_participant, topic):
    ty, reliable, tl, _depth = TOPICS[topic]
    dds = "rt" + topic
    writers = sedp_writers(live, sim_participant, dds)
    assert writers, (f"no writer of the sim's participant on {dds} after {FIRST_TIMEOUT:.0f} s of discovery; "
                     f"the sim offers: {sorted({e['topic'] for e in live.discovered_endpoints() if e['kind'] == 'writer' and e['participant_gid'] == sim_participant})}")
    assert len(writers) == 1, f"{len(writers)} writers on {dds} from the sim's participant (expected 1)"
    w = writers[0]
    problems = []
    if w.type_name != ty.__idl_typename__:
        problems.append(f"type {w.type_name!r}, expected {ty.__idl_typename__!r}")
    rel = w.qos[Policy.Reliability]
    if reliable and not isinstance(rel, Policy.Reliability.Reliable):
        problems.append(f"reliability {rel}, expected RELIABLE")
    if not reliable and rel != Policy.Reliability.BestEffort:
        problems.append(f"reliability {rel}, expected BEST_EFFORT")
    dur = w.qos[Policy.Durability]
    want_dur = Policy.Durability.TransientLocal if tl else Policy.Durability.Volatile
    if dur != want_dur:
        problems.append(f"durability {dur}, expected {want_dur}")
    # The graph names this writer as the sim node's (what `ros2 topic info -v` shows).
    node = sim_node_info(live)
    if w.key.bytes not in node.writer_gids:
        problems.append(f"writer {w.key} is not among node {NODE_FQN}'s writer gids in ros_discovery_info")
    assert not problems, f"{dds}: " + "; ".join(problems)


@pytest.mark.parametrize("topic", list(TOPICS), ids=ids(TOPICS))
@pytest.mark.xfail(strict=False, reason=(
    "known limitation of rustdds 0.15.1: its SEDP publication data carries no PID_HISTORY "
    "(sedp_messages.rs: 'PublicationBuiltinTopicData does not contain History QoS'), so peers "
    "show KEEP_LAST 1 whatever the writer keeps; matching is unaffected (history is not an RxO policy)"))
def test_topic_offered_with_history(live, sim_participant, topic):
    """History kind/depth as announced in SEDP (PID_HISTORY); Cyclone reports its default,
    KEEP_LAST 1, for a writer whose announcement has no PID_HISTORY."""
    depth = TOPICS[topic][3]
    dds = "rt" + topic
    writers = sedp_writers(live, sim_participant, dds)
    assert writers, f"no writer of the sim's participant on {dds}"
    hist = writers[0].qos[Policy.History]
    assert hist == Policy.History.KeepLast(depth), (
        f"{dds}: SEDP publication data reports {hist}, expected KEEP_LAST {depth} "
        f"(KEEP_LAST 1 is what Cyclone assumes when the writer's SEDP DATA carries no PID_HISTORY; "
        f"`ros2 topic info -v` on rmw_cyclonedds shows this value)")


@pytest.mark.parametrize("topic", list(TOPICS), ids=ids(TOPICS))
def test_topic_delivers_decodable_sample(live, topic):
    ty = TOPICS[topic][0]
    sub = live.subscribe(topic, ty, qos_for(topic))
    got = sub.wait(1, FIRST_TIMEOUT, what=f"topic {topic}")
    assert isinstance(got[0], ty)


# ---------------------------------------------------------------------------------------------
# 2. content


def test_color_image(live):
    sub = live.subscribe(f"{CAM}/color/image_raw", T.Image, QOS_SENSOR)
    imgs = sub.wait(3, FIRST_TIMEOUT, what="colour image_raw")
    stamps = []
    for im in imgs:
        assert (im.width, im.height, im.encoding, im.step, im.is_bigendian) == (640, 480, "rgb8", 1920, 0)
        assert im.header.frame_id == COLOR_FRAME
        assert len(im.data) == 1920 * 480
        px = np.frombuffer(im.data, np.uint8).reshape(480, 640, 3)
        assert px.std() > 5.0, f"image is (nearly) constant: std {px.std():.2f}"
        assert len(np.unique(px.reshape(-1, 3)[::97], axis=0)) > 50, "image has too few distinct colours"
        stamps.append(stamp_of(im.header))
    assert all(a < b for a, b in zip(stamps, stamps[1:])), f"stamps not increasing: {stamps}"
    # Frames come at camera_rate_hz of sim time.
    dt = np.diff([s + ns * 1e-9 for s, ns in stamps])
    assert np.all(dt >= 0.9 / CAMERA_HZ), f"frame intervals {dt} below 1/{CAMERA_HZ} s"


def test_depth_image(live):
    sub = live.subscribe(f"{CAM}/aligned_depth_to_color/image_raw", T.Image, QOS_SENSOR)
    imgs = sub.wait(2, FIRST_TIMEOUT, what="aligned depth image_raw")
    for im in imgs:
        assert (im.width, im.height, im.encoding, im.step, im.is_bigendian) == (640, 480, "16UC1", 1280, 0)
        assert im.header.frame_id == COLOR_FRAME
        assert len(im.data) == 1280 * 480
        d = np.frombuffer(im.data, "<u2")
        nz = d[d > 0]
        frac = nz.size / d.size
        bands = [f"{float((d.reshape(480, 640)[r:r + 60] > 0).mean()):.0%}" for r in range(0, 480, 60)]
        assert frac > 0.5, (f"only {frac:.1%} of depth pixels are valid (non-zero); valid fraction per "
                            f"60-row band, top to bottom: {bands}")
        assert nz.min() >= 100 and nz.max() <= 10000, f"depth range {nz.min()}..{nz.max()} mm outside 100..10000"
        assert nz.std() > 1.0, "depth is constant"


def test_depth_invalid_regions_stay_invalid(live):
    """Pixels with no return read 0; noise must not turn them into isolated valid readings
    (a valid pixel whose 4 neighbours are all 0)."""
    sub = live.subscribe(f"{CAM}/aligned_depth_to_color/image_raw", T.Image, QOS_SENSOR)
    im = sub.wait(1, FIRST_TIMEOUT, what="aligned depth image_raw")[0]
    d = np.frombuffer(im.data, "<u2").reshape(480, 640)
    v = d > 0
    inner = v[1:-1, 1:-1]
    isolated = inner & ~v[:-2, 1:-1] & ~v[2:, 1:-1] & ~v[1:-1, :-2] & ~v[1:-1, 2:]
    n = int(isolated.sum())
    vals = d[1:-1, 1:-1][isolated]
    detail = (f"; their depths {np.percentile(vals, [0, 50, 100]).astype(int).tolist()} mm (min/median/max), "
              f"rows {int(np.nonzero(isolated)[0].min()) + 1}..{int(np.nonzero(isolated)[0].max()) + 1}") if n else ""
    assert n <= 0.001 * d.size, (f"{n} isolated valid depth pixels ({n / d.size:.2%} of the image) inside "
                                 f"invalid (0) regions{detail}")


@pytest.mark.parametrize("which", ["color", "aligned_depth_to_color"])
def test_camera_info(live, which):
    sub = live.subscribe(f"{CAM}/{which}/camera_info", T.CameraInfo, QOS_RELIABLE)
    info = sub.wait(1, FIRST_TIMEOUT, what=f"{which}/camera_info")[0]
    assert info.header.frame_id == COLOR_FRAME
    assert (info.width, info.height) == (640, 480)
    assert info.distortion_model == "plumb_bob"
    assert len(info.d) == 5
    k = list(info.k)
    fx, fy, cx, cy = k[0], k[4], k[2], k[5]
    assert abs(fx - 625.0) < 5.0 and abs(fy - 625.0) < 5.0 and abs(fx - fy) < 1e-6, f"K = {k}"
    assert abs(cx - 319.5) < 1e-6 and abs(cy - 239.5) < 1e-6, f"K = {k}"
    assert k[1] == 0.0 and k[3] == 0.0 and k[6] == 0.0 and k[7] == 0.0 and k[8] == 1.0, f"K = {k}"
    p = list(info.p)
    assert (p[0], p[2], p[5], p[6], p[10]) == (fx, cx, fy, cy, 1.0), f"P = {p} does not carry K"


def test_compressed_color_is_jpeg(live):
    msg = live.subscribe(f"{CAM}/color/image_raw/compressed", S.CompressedImage, QOS_SENSOR).wait(
        1, FIRST_TIMEOUT, what="compressed")[0]
    assert msg.header.frame_id == COLOR_FRAME
    assert "jpeg" in msg.format, msg.format
    data = bytes(msg.data)
    assert data[:3] == b"\xff\xd8\xff", f"not a JPEG: {data[:8].hex(' ')}"
    # SOFn marker: height, width
    i = 2
    size = None
    while i + 4 < len(data):
        if data[i] != 0xFF:
            i += 1
            continue
        marker = data[i + 1]
        if marker in (0xC0, 0xC1, 0xC2):
            size = struct.unpack(">HH", data[i + 5:i + 9])
            break
        i += 2 + struct.unpack(">H", data[i + 2:i + 4])[0]
    assert size == (480, 640), f"JPEG frame size {size}"


def test_compressed_depth_is_png(live):
    msg = live.subscribe(f"{CAM}/aligned_depth_to_color/image_raw/compressedDepth", S.CompressedImage,
                         QOS_SENSOR).wait(1, FIRST_TIMEOUT, what="compressedDepth")[0]
    assert msg.header.frame_id == COLOR_FRAME
    assert msg.format.startswith("16UC1") and "compressedDepth" in msg.format and "png" in msg.format, msg.format
    data = bytes(msg.data)
    # compressed_depth_image_transport: 12-byte ConfigHeader, then the PNG.
    png = data[12:]
    assert png[:8] == b"\x89PNG\r\n\x1a\n", f"no PNG after the 12-byte header: {data[:24].hex(' ')}"
    w, h, bit_depth, colour_type = struct.unpack(">IIBB", png[16:26])
    assert (w, h, bit_depth, colour_type) == (640, 480, 16, 0)


def test_joint_states_at_home(live):
    js = latest_joint_state(live)
    assert list(js.name) == JOINTS
    assert len(js.position) == 5
    err = [abs(p - h) for p, h in zip(js.position, HOME)]
    assert max(err) < 0.03, f"positions {list(js.position)} not at home {HOME}"


def test_clock_increasing(live):
    sub = live.subscribe("/clock", S.Clock, QOS_CLOCK)
    t0 = time.monotonic()
    first = sub.wait(1, FIRST_TIMEOUT, what="/clock")[0]
    w0 = time.monotonic()
    time.sleep(2.0)
    rest = []
    rest += sub.wait(20, TIMEOUT, what="/clock")
    w1 = time.monotonic()
    ts = [secs(first.clock)] + [secs(c.clock) for c in rest]
    assert all(a < b for a, b in zip(ts, ts[1:])), f"/clock not strictly increasing: {ts[:30]}"
    assert ts[0] > 0.0
    ratio = (ts[-1] - ts[0]) / (w1 - w0)
    print(f"/clock: sim {ts[-1] - ts[0]:.2f} s in wall {w1 - w0:.2f} s (x{ratio:.2f}); "
          f"first sample {w0 - t0:.2f} s after subscribing")


def test_tf_static_late_joiner(live, sim, domain_id):
    # The sim published /tf_static once at start; a participant that joins later gets it from
    # the writer's transient-local history.
    wait = 3.0 - (time.monotonic() - sim.started)
    if wait > 0:
        time.sleep(wait)
    # A second participant in this process (config "": it shares the process's Cyclone domain
    # and its localhost configuration); new to the sim, so discovered from scratch.
    late = R.Peer(domain_id=domain_id, node_name="late_joiner", config="")
    try:
        t0 = time.monotonic()
        msg = late.subscribe("/tf_static", S.TFMessage, QOS_LATCHED).wait(1, FIRST_TIMEOUT,
                                                                           what="/tf_static (late joiner)")[0]
        print(f"/tf_static: delivered to a late joiner {time.monotonic() - t0:.2f} s after subscribing "
              f"({time.monotonic() - sim.started:.1f} s after the sim started), {len(msg.transforms)} transforms")
        children = {t.child_frame_id for t in msg.transforms}
        for frame in (COLOR_FRAME, "projector_frame"):
            assert frame in children, f"{frame} not a child in /tf_static: {sorted(children)}"
        for t in msg.transforms:
            assert t.header.frame_id and t.header.frame_id != t.child_frame_id
            q = t.transform.rotation
            assert abs(math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2) - 1.0) < 1e-6
    finally:
        late.close()


def test_robot_description(live):
    msg = live.subscribe("/robot_description", T.String, QOS_LATCHED).wait(
        1, FIRST_TIMEOUT, what="/robot_description")[0]
    assert "<robot" in msg.data
    for j in JOINTS:
        assert f'name="{j}"' in msg.data


def test_spectrometer_reading_and_lrfs(live):
    rd = live.subscribe("/spectrometer/reading", T.SpectrometerReading, QOS_RELIABLE)
    scan_sub = live.subscribe("/spectrometer/lrf_a", S.LaserScan, QOS_SENSOR)
    range_sub = live.subscribe("/spectrometer/lrf_b", S.Range, QOS_SENSOR)
    readings = rd.wait(3, FIRST_TIMEOUT, what="/spectrometer/reading")
    for r in readings:
        assert math.isfinite(r.accuracy) and 0.0 <= r.accuracy <= 1.0, f"accuracy {r.accuracy}"
    scan = scan_sub.wait(1, FIRST_TIMEOUT, what="/spectrometer/lrf_a")[0]
    assert len(scan.ranges) == 15, f"LaserScan has {len(scan.ranges)} ranges"
    assert readings[-1].lrf_a_beams == len(scan.ranges)
    for r in scan.ranges:
        assert math.isinf(r) or scan.range_min <= r <= scan.range_max, f"range {r} outside limits"
    rng = range_sub.wait(1, FIRST_TIMEOUT, what="/spectrometer/lrf_b")[0]
    assert rng.radiation_type in (S.Range.ULTRASOUND, S.Range.INFRARED)
    assert math.isinf(rng.range) or rng.min_range <= rng.range <= rng.max_range


def test_ground_truth_matches_color_stamp(live):
    gt_sub = live.subscribe("/sim/ground_truth", T.GroundTruthArray, QOS_RELIABLE)
    img_sub = live.subscribe(f"{CAM}/color/image_raw", T.Image, QOS_SENSOR)
    assert gt_sub.wait_matched(1, FIRST_TIMEOUT) and img_sub.wait_matched(1, FIRST_TIMEOUT)
    imgs = img_sub.wait(3, FIRST_TIMEOUT, what="colour image_raw")
    time.sleep(0.5)
    gts = {}
    for g in gt_sub.take():
        gts[stamp_of(g.header)] = g
    img_stamps = [stamp_of(i.header) for i in imgs]
    # Only images whose ground truth could have been published after our reader matched count;
    # the GT of the same frame is published just before the image, reliably.
    matched = [s for s in img_stamps if s in gts]
    assert matched, f"no ground truth with a colour image's stamp: images {img_stamps}, GT {sorted(gts)[:10]}"
    assert len(matched) >= len(img_stamps) - 1, f"images {img_stamps}, GT stamps {sorted(gts)}"
    g = gts[matched[-1]]
    assert g.header.frame_id == COLOR_FRAME
    assert g.world_seed == 1  # the default seed
    for b in g.berries:
        assert (b.mask.width, b.mask.height) == (b.bbox.width, b.bbox.height)
        assert b.mask.encoding == "mono8" and len(b.mask.data) == b.mask.step * b.mask.height
        assert b.bbox.x_offset + b.bbox.width <= 640 and b.bbox.y_offset + b.bbox.height <= 480
        assert sum(1 for v in bytes(b.mask.data) if v) == b.visible_pixels
        assert b.class_id in (0, 1, 2)
    print(f"/sim/ground_truth: {len(g.berries)} visible berries at stamp {matched[-1]}")


# ---------------------------------------------------------------------------------------------
# 3. FollowJointTrajectory


def duration(t: float) -> T.Duration:
    sec = int(math.floor(t))
    return T.Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def fjt_goal(points) -> S.FollowJointTrajectory_Goal:
    """points: [(time_from_start s, [5 positions])]."""
    return S.FollowJointTrajectory_Goal(trajectory=S.JointTrajectory(
        joint_names=list(JOINTS),
        points=[S.JointTrajectoryPoint(positions=[float(x) for x in pos], time_from_start=duration(t))
                for t, pos in points]))


def with_joint(base, name, value):
    q = list(base)
    q[JOINTS.index(name)] = value
    return q


@pytest.fixture(scope="module")
def fjt(peer):
    client = R.ActionClient(peer, FJT, FJT_TYPE)
    assert client.wait_for_server(FIRST_TIMEOUT), f"{FJT} server not complete: {client.server_state()}"
    return client


@pytest.fixture(scope="module")
def valid_goal(sim, peer, fjt):
    """One valid 2-point goal (j1 0 -> 0.15 at 1 s -> 0.3 at 2 s, others at home), run once and
    looked at by the tests below."""
    sim.check_alive()
    start = positions_by_name(latest_joint_state(peer))
    q0 = [start[j] for j in JOINTS]
    goal = fjt_goal([(1.0, with_joint(q0, "j1", 0.15)), (2.0, with_joint(q0, "j1", 0.3))])
    t0 = time.monotonic()
    out = fjt.send_goal(goal, timeout=60.0)
    took = time.monotonic() - t0
    js = latest_joint_state(peer) if out.accepted else None
    return out, took, js, q0


def test_fjt_valid_goal_succeeds(valid_goal, sim):
    out, took, js, q0 = valid_goal
    assert out.accepted, f"valid goal rejected{sim.context()}"
    assert out.status == T.GoalStatus.STATUS_SUCCEEDED, (
        f"status {R.STATUS_NAMES.get(out.status, out.status)}, result {out.result}; statuses seen "
        f"{[R.STATUS_NAMES.get(s, s) for s in out.statuses]}")
    assert out.result.error_code == S.FollowJointTrajectory_Result.SUCCESSFUL, out.result
    pos = positions_by_name(js)
    assert abs(pos["j1"] - 0.3) <= 0.03, f"/joint_states after the goal: {pos}"
    for j, q in zip(JOINTS[1:], q0[1:]):
        assert abs(pos[j] - q) <= 0.03, f"{j} moved: {pos}"
    print(f"FollowJointTrajectory 2 s goal: result after {took:.2f} s wall; "
          f"statuses {[R.STATUS_NAMES.get(s, s) for s in out.statuses]}; final j1 {pos['j1']:.4f}")


def test_fjt_feedback_during_valid_goal(valid_goal):
    out, _took, _js, q0 = valid_goal
    assert out.accepted
    assert out.feedback, "no feedback for the accepted goal before its result"
    for fb in out.feedback:
        assert list(fb.joint_names) == JOINTS
        assert len(fb.desired.positions) == 5 and len(fb.actual.positions) == 5
        assert len(fb.error.positions) == 5
    d1 = [fb.desired.positions[0] for fb in out.feedback]
    assert min(d1) >= q0[0] - 0.01 and max(d1) <= 0.3 + 0.01, f"desired j1 outside the trajectory: {d1}"
    assert max(d1) - min(d1) > 0.05, f"desired j1 does not progress: {d1}"
    print(f"feedback: {len(out.feedback)} messages during the 2 s goal")


def test_fjt_goal_beyond_limit_rejected(live, fjt):
    before = positions_by_name(latest_joint_state(live))
    q0 = [before[j] for j in JOINTS]
    assert 2.5 > LIMITS["j2"][1]
    goal = fjt_goal([(1.0, with_joint(q0, "j2", 1.0)), (2.0, with_joint(q0, "j2", 2.5))])
    out = fjt.send_goal(goal, timeout=30.0)
    assert not out.accepted, "goal with j2 = 2.5 rad (upper limit 120 deg = 2.094 rad) was accepted"
    assert not out.statuses, f"rejected goal appears on /status: {out.statuses}"
    time.sleep(1.0)
    after = positions_by_name(latest_joint_state(live))
    assert abs(after["j2"] - before["j2"]) < 0.01, f"arm moved after a rejected goal: {before} -> {after}"


def test_fjt_tolerances_are_live(live, fjt):
    """`ros2 param set /sim goal_tolerance 1e-9` (with goal_time 1 ms): the next goal, which the
    simulated arm ends a few µrad off, aborts with GOAL_TOLERANCE_VIOLATED; with the defaults
    back, the same goal succeeds."""
    before = positions_by_name(latest_joint_state(live))
    q0 = [before[j] for j in JOINTS]
    goal = fjt_goal([(1.0, with_joint(q0, "j1", q0[0] + 0.1))])
    try:
        res = live.param_set(NODE_FQN, {"goal_tolerance": 1e-9, "goal_time": 0.001})
        assert all(r.successful for r in res), res
        out = fjt.send_goal(goal, timeout=60.0)
        assert out.accepted
        assert out.status == T.GoalStatus.STATUS_ABORTED, (out.status, out.result)
        assert out.result.error_code == S.FollowJointTrajectory_Result.GOAL_TOLERANCE_VIOLATED, out.result
    finally:
        res = live.param_set(NODE_FQN, {"goal_tolerance": 0.02, "goal_time": 2.0})
        assert all(r.successful for r in res), res
    out = fjt.send_goal(fjt_goal([(1.0, q0)]), timeout=60.0)
    assert out.status == T.GoalStatus.STATUS_SUCCEEDED, (out.status, out.result)


def test_fjt_cancel_long_goal(live, fjt):
    before = positions_by_name(latest_joint_state(live))
    q0 = [before[j] for j in JOINTS]
    target = -0.9
    goal = fjt_goal([(4.0, with_joint(q0, "j1", (q0[0] + target) / 2)), (8.0, with_joint(q0, "j1", target))])
    gid = uuid.uuid4().bytes
    assert fjt.wait_for_server(TIMEOUT)
    time.sleep(0.3)
    feedback, statuses = [], []

    def pump():
        for fm in fjt.feedback_sub.take():
            if bytes(fm.goal_id.uuid) == gid:
                feedback.append(fm.feedback)
        for sa in fjt.status_sub.take():
            for st in sa.status_list:
                if bytes(st.goal_info.goal_id.uuid) == gid and (not statuses or statuses[-1] != st.status):
                    statuses.append(st.status)

    seq = fjt.send_goal_client.send(S.FollowJointTrajectory_SendGoal_Request(goal_id=T.UUID(uuid=gid), goal=goal))
    resp = fjt.send_goal_client.receive(seq, TIMEOUT)
    assert resp.accepted, "long goal rejected"
    rseq = fjt.get_result_client.send(S.FollowJointTrajectory_GetResult_Request(goal_id=T.UUID(uuid=gid)))
    # Let it run ~2 s of its 8 s.
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        pump()
        time.sleep(0.02)
    assert feedback, "no feedback in the first 2 s of the long goal"
    at_cancel = feedback[-1].actual.positions[0]
    cseq = fjt.cancel_client.send(T.CancelGoal_Request(goal_info=T.GoalInfo(goal_id=T.UUID(uuid=gid))))
    cresp = fjt.cancel_client.receive(cseq, TIMEOUT)
    assert cresp.return_code == T.CancelGoal_Response.ERROR_NONE, f"cancel answered {cresp}"
    assert [bytes(g.goal_id.uuid) for g in cresp.goals_canceling] == [gid], cresp
    deadline = time.monotonic() + TIMEOUT
    while True:
        pump()
        try:
            res = fjt.get_result_client.receive(rseq, 0.05)
            break
        except R.PeerTimeout:
            assert time.monotonic() < deadline, f"no result {TIMEOUT:.0f} s after cancel; statuses {statuses}"
    end = time.monotonic() + 0.5     # status published with the result can still be in flight
    while time.monotonic() < end:
        pump()
        time.sleep(0.02)
    assert res.status == T.GoalStatus.STATUS_CANCELED, (
        f"result status {R.STATUS_NAMES.get(res.status, res.status)} ({res.result}); "
        f"statuses seen {[R.STATUS_NAMES.get(s, s) for s in statuses]}")
    time.sleep(1.0)
    a = positions_by_name(latest_joint_state(live))["j1"]
    time.sleep(0.5)
    b = positions_by_name(latest_joint_state(live))["j1"]
    print(f"cancel: j1 {q0[0]:.3f} -> {at_cancel:.3f} at cancel -> {b:.3f} held (target {target}); "
          f"statuses {[R.STATUS_NAMES.get(s, s) for s in statuses]}; {len(feedback)} feedback")
    assert abs(b - a) < 0.01, f"arm still moving after cancel: j1 {a:.4f} -> {b:.4f}"
    assert abs(b - target) > 0.3, f"arm reached (near) the target after cancel: j1 {b:.4f}"
    assert abs(b - at_cancel) < 0.1, f"arm did not stop where it was canceled: {at_cancel:.4f} -> {b:.4f}"
    assert statuses and statuses[-1] == T.GoalStatus.STATUS_CANCELED, (
        f"/status for the canceled goal: {[R.STATUS_NAMES.get(s, s) for s in statuses]}")


# ---------------------------------------------------------------------------------------------
# 4. sim services


def last_clock(sub, settle: float = 0.3) -> float:
    """The newest /clock value after `settle` s of draining."""
    end = time.monotonic() + settle
    last = None
    while time.monotonic() < end or last is None:
        for c in sub.take():
            last = secs(c.clock)
        if last is None and time.monotonic() > end + TIMEOUT:
            raise R.PeerTimeout("no /clock")
        time.sleep(0.02)
    return last


def sensors_after(subs, t_reply: float, seed=None, within: float = 5.0) -> dict:
    """Wall seconds from `t_reply` to the first /joint_states, colour image and ground truth
    (of world `seed` if given) that arrive after a short drain; None = nothing within `within`."""
    js, img, gt = subs
    time.sleep(0.3)
    for s_ in subs:
        s_.take()
    first = {"joint_states": None, "image": None, "ground_truth": None}
    end = t_reply + 0.3 + within
    while time.monotonic() < end and None in first.values():
        now = time.monotonic() - t_reply
        if first["joint_states"] is None and js.take():
            first["joint_states"] = now
        if first["image"] is None and img.take():
            first["image"] = now
        if first["ground_truth"] is None and any(seed is None or g.world_seed == seed for g in gt.take()):
            first["ground_truth"] = now
        time.sleep(0.02)
    return first


def sensor_subs(peer):
    subs = (peer.subscribe("/joint_states", T.JointState, QOS_RELIABLE),
            peer.subscribe(f"{CAM}/color/image_raw", T.Image, QOS_SENSOR),
            peer.subscribe("/sim/ground_truth", T.GroundTruthArray, QOS_RELIABLE))
    for s_ in subs:
        assert s_.wait_matched(1, FIRST_TIMEOUT)
    subs[0].wait(1, FIRST_TIMEOUT, what="/joint_states")
    return subs


def test_reset(live):
    resp = live.service_call("/sim/reset", T.ResetSim_Request, T.ResetSim_Response, T.ResetSim_Request(),
                             timeout=30.0)
    assert resp.success, f"reset failed: {resp.message!r}"
    time.sleep(0.5)
    js = latest_joint_state(live)
    err = [abs(p - h) for p, h in zip(js.position, HOME)]
    assert max(err) < 0.03, f"positions {list(js.position)} not at home {HOME} after /sim/reset"


def test_reset_keep_clock_keeps_clock(live):
    clock = live.subscribe("/clock", S.Clock, QOS_CLOCK)
    c_before = last_clock(clock)
    resp = live.service_call("/sim/reset", T.ResetSim_Request, T.ResetSim_Response,
                             T.ResetSim_Request(keep_clock=True), timeout=30.0)
    assert resp.success, resp
    c_after = last_clock(clock)
    assert c_after >= c_before, f"/clock went back from {c_before:.3f} to {c_after:.3f} with keep_clock true"


def test_reset_restarts_clock(live):
    """ResetSim.srv: 'Put the arm back to its home pose and the clock ... back to their start';
    keep_clock false (the default) resets /clock, and the sensors go on."""
    clock = live.subscribe("/clock", S.Clock, QOS_CLOCK)
    subs = sensor_subs(live)
    time.sleep(max(0.0, 3.0 - last_clock(clock)))
    c_before = last_clock(clock)
    resp = live.service_call("/sim/reset", T.ResetSim_Request, T.ResetSim_Response,
                             T.ResetSim_Request(keep_clock=False), timeout=30.0)
    t_reply = time.monotonic()
    assert resp.success, resp
    first = sensors_after(subs, t_reply)
    c_after = last_clock(clock, settle=0.0)
    waited = time.monotonic() - t_reply
    print(f"reset(keep_clock=false): /clock {c_before:.2f} s before, {c_after:.2f} s {waited:.1f} s after; "
          f"first samples after the reply (wall s): {first}")
    assert c_after < c_before and c_after <= waited + 1.0, (
        f"/clock not back to its start after /sim/reset(keep_clock=false): {c_before:.2f} s before the call, "
        f"{c_after:.2f} s {waited:.1f} s after the reply")
    silent = [k for k, v in first.items() if v is None]
    assert not silent, f"no {', '.join(silent)} within 5 s after /sim/reset: {first}"


@pytest.fixture(scope="module")
def regenerated(sim, peer):
    """One /sim/regenerate_world call with a new seed, after a few seconds of sim time, watched
    from before the call: (response, seconds to answer, /clock before and after, first sensor
    samples after the reply)."""
    sim.check_alive()
    seed = 4242
    clock = peer.subscribe("/clock", S.Clock, QOS_CLOCK)
    subs = sensor_subs(peer)
    time.sleep(max(0.0, 3.0 - last_clock(clock)))   # some sim time behind us
    c_before = last_clock(clock)
    t0 = time.monotonic()
    resp = peer.service_call("/sim/regenerate_world", T.RegenerateWorld_Request, T.RegenerateWorld_Response,
                             T.RegenerateWorld_Request(seed=seed), timeout=60.0)
    t_reply = time.monotonic()
    first = sensors_after(subs, t_reply, seed) if resp.success else {}
    c_after = last_clock(clock, settle=0.0)
    return dict(seed=seed, resp=resp, took=t_reply - t0, c_before=c_before, c_after=c_after,
                after_s=time.monotonic() - t_reply, first=first)


def test_regenerate_world(regenerated):
    r, resp = regenerated, regenerated["resp"]
    assert resp.success, f"regenerate_world failed: {resp.message!r}"
    assert resp.berry_count > 0 and resp.plant_count > 0, resp
    print(f"regenerate_world seed {r['seed']}: {resp.plant_count} plants, {resp.berry_count} berries "
          f"(answered in {r['took']:.2f} s)")


def test_sensors_keep_publishing_after_regenerate(regenerated):
    """After a new world the sensors go on within a few frames (ground truth of the new world)."""
    r = regenerated
    assert r["resp"].success
    print(f"regenerate_world: /clock {r['c_before']:.2f} s before the call, {r['c_after']:.2f} s "
          f"{r['after_s']:.1f} s after the reply; first samples after the reply (wall s): {r['first']}")
    silent = [k for k, v in r["first"].items() if v is None]
    assert not silent, (f"no {', '.join(silent)} within 5 s after /sim/regenerate_world (seed {r['seed']}) "
                        f"answered; /clock was {r['c_before']:.2f} s before the call and {r['c_after']:.2f} s "
                        f"{r['after_s']:.1f} s after the reply; first samples (wall s after the reply): {r['first']}")


# ---------------------------------------------------------------------------------------------
# last: shutdown


def test_live_parameters_take_effect_when_set(live):
    """`ros2 param set /sim ...`: the camera noise, the JPEG quality and the compressed copies
    change from the next frame; the world (seed, plants, light...) is read-only and a set of it
    is refused with the reason. (rate_factor: the next test; the trajectory tolerances:
    test_fjt_tolerances_are_live.)"""
    def frames(topic, typ, n):
        sub = live.subscribe(topic, typ, QOS_SENSOR)
        # Up to three frames may predate the set: one being encoded, one queued for the
        # image thread, one delivered before the subscription matched.
        got = sub.wait(n + 3, FIRST_TIMEOUT, what=topic)
        return got[3:]

    def set_ok(values):
        res = live.param_set(NODE_FQN, values)
        assert all(r.successful for r in res), res

    colour = f"{CAM}/color/image_raw"
    try:
        set_ok({"noise": False})
        a, b = frames(colour, T.Image, 2)
        assert bytes(a.data) == bytes(b.data), "without noise a still scene renders the same twice"
        set_ok({"noise": True})
        a, b = frames(colour, T.Image, 2)
        assert bytes(a.data) != bytes(b.data), "with noise two frames differ"

        jpeg = f"{CAM}/color/image_raw/compressed"
        set_ok({"jpeg_quality": 95})
        fine = np.mean([len(m.data) for m in frames(jpeg, S.CompressedImage, 2)])
        set_ok({"jpeg_quality": 10})
        coarse = np.mean([len(m.data) for m in frames(jpeg, S.CompressedImage, 2)])
        assert coarse < 0.5 * fine, f"JPEG quality 10: {coarse:.0f} bytes, 95: {fine:.0f}"

        set_ok({"publish_compressed": False})
        sub = live.subscribe(jpeg, S.CompressedImage, QOS_SENSOR)
        live.subscribe(colour, T.Image, QOS_SENSOR).wait(2, FIRST_TIMEOUT, what=colour)
        sub.take()
        live.subscribe(colour, T.Image, QOS_SENSOR).wait(2, FIRST_TIMEOUT, what=colour)
        assert not sub.take(), "compressed copies after publish_compressed false"
    finally:
        set_ok({"noise": True, "jpeg_quality": 80, "publish_compressed": True})
    for name, value in [("seed", 7), ("plants_per_row", 5), ("light", 0.5), ("camera_rate_hz", 10.0)]:
        res = live.param_set(NODE_FQN, {name: value})
        assert not res[0].successful and "read-only" in res[0].reason, (name, res)


def sim_pace(live, wall_s: float = 2.0) -> float:
    """Sim seconds per wall second over `wall_s`, from /clock."""
    sub = live.subscribe("/clock", S.Clock, QOS_CLOCK)
    first = sub.wait(1, FIRST_TIMEOUT, what="/clock")[-1]
    w0 = time.monotonic()
    time.sleep(wall_s)
    sub.take()
    last = sub.wait(1, TIMEOUT, what="/clock")[-1]
    return (secs(last.clock) - secs(first.clock)) / (time.monotonic() - w0)


def test_rate_factor_is_live(live):
    """`ros2 param set /sim rate_factor 0.1` slows the sim from the next step (a debug build may
    run below real time at 1.0, so the pace is compared with the one before the set)."""
    before = sim_pace(live)
    try:
        res = live.param_set(NODE_FQN, {"rate_factor": 0.1})
        assert res[0].successful, res
        slowed = sim_pace(live)
    finally:
        assert live.param_set(NODE_FQN, {"rate_factor": 1.0})[0].successful
    assert slowed <= 0.12 and slowed < 0.7 * before, f"x{slowed:.2f} at 0.1, x{before:.2f} at 1.0"


def test_zz_sigint_clean_shutdown(sim, peer):
    sim.check_alive()
    rc, took, escalated = sim.stop()
    assert escalated is None, f"sim_node ignored SIGINT for 30 s, needed {escalated.name}{sim.context()}"
    assert rc == 0, f"sim_node exit status {rc} after SIGINT{sim.context()}"
    assert "shutting down" in sim.log_text(), f"no 'shutting down' line{sim.context()}"
    print(f"SIGINT -> exit 0 in {took:.2f} s; node ready {peer.ready_after:.2f} s after start")
