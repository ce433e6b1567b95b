"""Interop tests: the Rust `interop_fixture` node against a Fast DDS (C++) peer.

The peer (tests/interop/fastdds_peer, plain eProsima Fast DDS 2.9 from Debian, IDL written by
hand) speaks ROS 2 the way rmw_fastrtps does; the expected values come from PROTOCOL.md.

Environment:
  INTEROP_FIXTURE   fixture command (default <repo>/target/debug/interop_fixture); may hold
                    arguments, e.g. "tests/interop/fastdds_peer/build/fastdds_peer mock-fixture"
                    to test the peer and this file against the peer's own stand-in.
  FASTDDS_PEER      a prebuilt peer binary (default: build it with fastdds_peer/build.sh).
  CDR_SAMPLES_BIN   the `cdr_samples` example binary (default <repo>/target/debug/examples/cdr_samples;
                    test_self_cdr_samples is skipped when it is not built).
  INTEROP_DOMAIN_ID fixed ROS_DOMAIN_ID (default: random 101..220, apart from test_cyclone's 1..100).

Tests named test_self_* need no fixture (the peer against itself).
"""

import hashlib
import json
import os
import queue
import random
import shlex
import signal
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
PEER_DIR = HERE / "fastdds_peer"
DEFAULT_FIXTURE = REPO / "target" / "debug" / "interop_fixture"

FRAME = "camera_color_optical_frame"


def f32(x):
    """Round a Python float to the nearest float32."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def free_domain_id():
    """INTEROP_DOMAIN_ID if set, else random (Fast DDS ports are 7400 + 250 * domain + offsets,
    so domains above 232 overflow)."""
    if os.environ.get("INTEROP_DOMAIN_ID"):
        return int(os.environ["INTEROP_DOMAIN_ID"])
    return random.SystemRandom().randint(101, 220)


# ---------------------------------------------------------------------------------------------
# processes


class Proc:
    """A child process whose stdout is read as JSON lines in a thread."""

    def __init__(self, args, env, log_path, name):
        self.name = name
        self.args = [str(a) for a in args]
        self.log_path = Path(log_path)
        self.log = open(self.log_path, "w")
        self.events = []
        self.raw = []
        self._q = queue.Queue()
        self.p = subprocess.Popen(
            self.args,
            stdout=subprocess.PIPE,
            stderr=self.log,
            stdin=subprocess.DEVNULL,
            env=env,
            text=True,
            bufsize=1,
            cwd=str(REPO),
        )
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self):
        for line in self.p.stdout:
            line = line.strip()
            if not line:
                continue
            self.raw.append(line)
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            self.events.append(ev)
            self._q.put(ev)
        self._q.put(None)

    def wait_event(self, pred, timeout):
        """Next event (after those already consumed by earlier waits) matching pred."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            try:
                ev = self._q.get(timeout=left)
            except queue.Empty:
                return None
            if ev is None:
                return None
            if pred(ev):
                return ev

    def wait(self, timeout):
        try:
            rc = self.p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            rc = None
        self._t.join(timeout=5)
        return rc

    def stop(self, grace=5.0):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self.p.terminate()
                try:
                    self.p.wait(timeout=grace)
                except subprocess.TimeoutExpired:
                    self.p.kill()
                    self.p.wait(timeout=grace)
        self._t.join(timeout=5)
        self.log.flush()
        return self.p.returncode

    def stderr_tail(self, n=3000):
        self.log.flush()
        try:
            return self.log_path.read_text(errors="replace")[-n:]
        except OSError:
            return ""

    def close(self):
        self.stop()
        self.log.close()

    def describe(self):
        return (
            f"{self.name}: {' '.join(self.args)}\n  rc={self.p.returncode}\n"
            f"  stdout (last lines): {self.raw[-8:]}\n  stderr (tail): {self.stderr_tail(1500)}"
        )

    def of(self, event):
        return [e for e in self.events if e.get("event") == event]


@pytest.fixture(scope="session")
def peer_bin():
    prebuilt = os.environ.get("FASTDDS_PEER")
    if prebuilt:
        path = Path(prebuilt)
        if not path.is_file():
            pytest.fail(f"FASTDDS_PEER={prebuilt} does not exist")
        return path
    res = subprocess.run(
        ["bash", str(PEER_DIR / "build.sh")],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    if res.returncode != 0:
        pytest.fail(f"fastdds_peer/build.sh failed (rc {res.returncode}):\n{res.stderr[-4000:]}")
    path = PEER_DIR / "build" / "fastdds_peer"
    assert path.is_file(), res.stderr[-2000:]
    return path


class Runner:
    """Starts peer processes on one domain and cleans them up."""

    def __init__(self, peer, domain, log_dir):
        self.peer = peer
        self.domain = domain
        self.log_dir = Path(log_dir)
        self.procs = []
        self.env = dict(os.environ)
        self.env["ROS_DOMAIN_ID"] = str(domain)
        # Fast DDS must not pick up a profile file meant for something else.
        self.env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        self.env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
        self.env.pop("RMW_FASTRTPS_USE_QOS_FROM_XML", None)
        self.n = 0

    def start(self, *args):
        self.n += 1
        name = f"peer-{self.n}-{args[0]}"
        p = Proc([self.peer, *args], self.env, self.log_dir / f"{name}.log", name)
        self.procs.append(p)
        return p

    def run(self, *args, timeout=120):
        p = self.start(*args)
        rc = p.wait(timeout)
        return rc, p

    def close(self):
        for p in self.procs:
            p.close()


# ---------------------------------------------------------------------------------------------
# the Rust fixture


class Fixture:
    def __init__(self, cmd, domain, log_path):
        self.cmd = cmd
        self.domain = domain
        self.log_path = log_path

    def log_tail(self, n=3000):
        try:
            return Path(self.log_path).read_text(errors="replace")[-n:]
        except OSError:
            return ""


@pytest.fixture(scope="module")
def fixture(peer_bin, tmp_path_factory):
    spec = os.environ.get("INTEROP_FIXTURE", str(DEFAULT_FIXTURE))
    cmd = shlex.split(spec)
    exe = Path(cmd[0])
    if not exe.is_absolute():
        exe = REPO / exe
        cmd[0] = str(exe)
    if not exe.is_file():
        msg = f"interop fixture not built: {exe} (set INTEROP_FIXTURE or build packages/interop_fixture)"
        if os.environ.get("INTEROP_REQUIRE_FIXTURE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    domain = free_domain_id()
    log_dir = tmp_path_factory.mktemp("fastdds_interop")
    log_path = log_dir / "interop_fixture.log"
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("RUST_LOG", "info")
    log = open(log_path, "w")
    proc = subprocess.Popen(
        cmd + ["--ros-args", "-r", "__node:=interop_fixture"],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=env,
        cwd=str(REPO),
    )
    fx = Fixture(cmd, domain, log_path)
    fx.proc = proc
    fx.log_dir = log_dir
    time.sleep(1.0)
    if proc.poll() is not None:
        log.close()
        pytest.fail(f"interop_fixture exited at start (rc {proc.returncode}):\n{fx.log_tail()}")
    yield fx
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
    log.close()


@pytest.fixture
def peer(fixture, peer_bin, tmp_path):
    r = Runner(peer_bin, fixture.domain, tmp_path)
    r.fixture = fixture
    yield r
    r.close()


def context(runner, *procs):
    """Failure context: the peer processes and the fixture's log."""
    parts = [p.describe() for p in procs]
    fx = getattr(runner, "fixture", None)
    if fx is not None:
        alive = fx.proc.poll() is None
        parts.append(f"fixture {'running' if alive else f'EXITED rc={fx.proc.returncode}'}; log tail:\n"
                     f"{fx.log_tail(2000)}")
    return "\n".join(parts)


def messages(p):
    return [e["msg"] for e in p.of("message")]


# ---------------------------------------------------------------------------------------------
# Rust -> Fast DDS


def image_sha256(seq):
    return hashlib.sha256(bytes((i * 7 + seq) % 256 for i in range(9216))).hexdigest()


def check_header(h, what):
    assert h["stamp"]["nanosec"] == 500, f"{what}: stamp {h['stamp']}"
    assert h["frame_id"] == FRAME, f"{what}: frame_id {h['frame_id']!r}"
    return h["stamp"]["sec"]


def check_consecutive(seqs, what):
    assert seqs == sorted(seqs), f"{what}: out of order {seqs}"
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), f"{what}: gaps in a reliable stream {seqs}"


def test_image(peer):
    rc, p = peer.run("echo", "--topic", "/interop/image", "--type", "image", "--count", "5",
                     "--timeout", "60", timeout=90)
    msgs = messages(p)
    assert rc == 0 and len(msgs) == 5, context(peer, p)
    seqs = []
    for m in msgs:
        seq = check_header(m["header"], "image")
        seqs.append(seq)
        assert (m["height"], m["width"], m["encoding"], m["is_bigendian"], m["step"]) == (48, 64, "rgb8", 0, 192), m
        assert m["data_len"] == 9216
        assert m["data_sha256"] == image_sha256(seq), f"image seq {seq}: data differs (head {m['data_head']})"
        assert m["data_head"] == [(i * 7 + seq) % 256 for i in range(16)]
    check_consecutive(seqs, "image")


def test_camera_info(peer):
    rc, p = peer.run("echo", "--topic", "/interop/camera_info", "--type", "camera_info", "--count", "3",
                     "--timeout", "60", timeout=90)
    msgs = messages(p)
    assert rc == 0 and len(msgs) == 3, context(peer, p)
    seqs = []
    for m in msgs:
        seqs.append(check_header(m["header"], "camera_info"))
        assert (m["height"], m["width"]) == (48, 64)
        assert m["distortion_model"] == "plumb_bob"
        assert m["d"] == [0.1, 0.2, 0.3, 0.4, 0.5]
        assert m["k"] == [float(i) for i in range(1, 10)]
        assert m["r"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        assert m["p"] == [float(i) for i in range(1, 13)]
        assert (m["binning_x"], m["binning_y"]) == (1, 2)
        assert m["roi"] == {"x_offset": 1, "y_offset": 2, "height": 3, "width": 4, "do_rectify": True}
    check_consecutive(seqs, "camera_info")


def test_joint_states(peer):
    rc, p = peer.run("echo", "--topic", "/interop/joint_states", "--type", "joint_states", "--count", "3",
                     "--timeout", "60", timeout=90)
    msgs = messages(p)
    assert rc == 0 and len(msgs) == 3, context(peer, p)
    seqs = []
    for m in msgs:
        seq = check_header(m["header"], "joint_states")
        seqs.append(seq)
        assert m["name"] == ["j1", "j2", "j3", "j4", "j5"]
        assert m["position"] == pytest.approx([0.1 * (k + 1) + seq for k in range(5)], rel=1e-12, abs=1e-12)
        assert m["velocity"] == []
        assert m["effort"] == [1.5]
    check_consecutive(seqs, "joint_states")


def test_detections(peer):
    rc, p = peer.run("echo", "--topic", "/interop/detections", "--type", "detections", "--count", "3",
                     "--timeout", "60", timeout=90)
    msgs = messages(p)
    assert rc == 0 and len(msgs) == 3, context(peer, p)
    seqs = []
    for m in msgs:
        seqs.append(check_header(m["header"], "detections"))
        assert (m["image_width"], m["image_height"], m["model_name"]) == (64, 48, "fixture")
        dets = m["detections"]
        assert len(dets) == 2, dets
        for k, d in enumerate(dets):
            where = f"detection {k}"
            assert d["id"] == k, where
            assert d["track_id"] == (10 if k == 0 else -1), where
            assert d["class_id"] == k, where
            assert d["class_name"] == ("ripe" if k == 0 else "unripe"), where
            assert f32(d["score"]) == f32(0.5 + 0.25 * k), where
            assert d["bbox"] == {"x_offset": 3 + k, "y_offset": 4, "height": 5, "width": 3, "do_rectify": False}
            mask = d["mask"]
            assert (mask["encoding"], mask["height"], mask["width"], mask["step"]) == ("mono8", 5, 3, 3), mask
            assert mask["data"] == [255 * (i % 2) for i in range(15)], mask
            assert mask["header"]["frame_id"] == FRAME, mask["header"]
            assert d["mask_area"] == 7 + k, where
            assert d["centroid"] == pytest.approx({"x": 0.1 * k, "y": -0.2, "z": 0.3}, abs=1e-12), where
            assert d["centroid_valid"] is (k == 0), where
    check_consecutive(seqs, "detections")


# ---------------------------------------------------------------------------------------------
# Fast DDS -> Rust (the fixture echoes on /interop/chatter_echo)

ECHO_CASES = {
    "string": ("/interop/chatter", "echo: "),
    "joint_states": ("/interop/peer_joint_states", "joint_states: "),
    "image": ("/interop/peer_image", "image: "),
}


@pytest.mark.parametrize("kind", list(ECHO_CASES))
def test_peer_to_fixture(peer, kind):
    topic, prefix = ECHO_CASES[kind]
    echo = peer.start("echo", "--topic", "/interop/chatter_echo", "--type", "string", "--count", "0",
                      "--timeout", "90")
    matched = echo.wait_event(lambda e: e.get("event") == "matched", 45)
    assert matched, "echo never matched the fixture's /interop/chatter_echo writer\n" + context(peer, echo)
    rc, pub = peer.run("pub", "--topic", topic, "--type", kind, "--duration", "3", "--rate", "10",
                       "--wait-match", "30", timeout=60)
    assert rc == 0, context(peer, pub, echo)
    assert pub.of("matched") and pub.of("matched")[0]["matched"], \
        f"the fixture never subscribed to {topic}\n" + context(peer, pub, echo)
    expected = [e["expect_echo"] for e in pub.of("published")]
    assert len(expected) >= 20, context(peer, pub)
    want = set(expected)
    seen = set()
    end = time.monotonic() + 15
    while time.monotonic() < end and not want <= seen:
        ev = echo.wait_event(lambda e: e.get("event") == "message", max(0.1, end - time.monotonic()))
        if ev is None:
            break
        seen.add(ev["msg"]["data"])
    echo.stop()
    ours = {s for s in seen if s.startswith(prefix)}
    unexpected = ours - want
    assert not unexpected, f"echoes that match nothing published: {sorted(unexpected)[:5]}, " \
                           f"expected e.g. {expected[:2]}\n" + context(peer, echo)
    missing = [e for e in expected if e not in seen]
    # Reliable and matched before the first sample: every sample should come back.  Allow the
    # very first one to race the fixture's matching of our writer.
    assert len(missing) <= 1, f"{len(missing)}/{len(expected)} echoes missing, e.g. {missing[:3]}; " \
                              f"seen {sorted(seen)[:3]}\n" + context(peer, pub, echo)


# ---------------------------------------------------------------------------------------------
# service, action, parameters


@pytest.mark.parametrize("seed,plants", [(1234, 7), (2024, -3)])
def test_regenerate_world(peer, seed, plants):
    rc, p = peer.run("call-regenerate", "--seed", str(seed), "--plants", str(plants), "--timeout", "30",
                     "--wait-match", "30", timeout=90)
    resp = p.of("response")
    assert rc == 0 and resp, context(peer, p)
    r = resp[0]
    assert r["success"] is True, r
    assert r["message"] == f"seed {seed} plants {plants}", r
    assert r["plant_count"] == max(plants, 0), r
    assert r["berry_count"] == seed % 100, r


def test_inspect_action(peer):
    rc, p = peer.run("send-goal", "--action", "/interop/inspect", "--track-ids", "1,2", "--timeout", "60",
                     "--wait-match", "30", "--expect-feedback", "3", timeout=120)
    goal = p.of("goal_response")
    assert goal and goal[0]["accepted"] is True, context(peer, p)
    results = p.of("result")
    assert rc == 0 and results, context(peer, p)
    fbs = [e["feedback"] for e in p.of("feedback") if e["mine"]]
    assert len(fbs) == 3, f"feedback: {fbs}\n" + context(peer, p)
    fbs.sort(key=lambda f: f["iteration"])
    for i, f in enumerate(fbs):
        assert f["iteration"] == i, fbs
        assert f["track_id"] == 1, f
        assert f["berry_index"] == 0, f
        assert f["berry_count"] == 2, f
        assert f["phase"] == "ngvs", f
        assert f["predicted_accuracy"] == pytest.approx(0.5 + 0.1 * i, abs=1e-6), f
        assert f["gradient_x"] == pytest.approx(0.25 * i, abs=1e-7), f
        assert f["gradient_z"] == pytest.approx(-0.25 * i, abs=1e-7), f
        assert f["camera_pose"]["header"]["frame_id"] == "base_link", f
    res = results[0]
    assert res["status"] == 4, f"GoalStatus SUCCEEDED is 4: {res}"
    r = res["result"]
    assert [b["track_id"] for b in r["inspections"]] == [1, 2], r
    for b in r["inspections"]:
        assert (b["class_id"], b["outcome"], b["reason"]) == (0, 0, "ok"), b
        assert f32(b["reading"]["accuracy"]) == f32(0.9), b["reading"]
        assert f32(b["reading"]["brix"]) == f32(8.5), b["reading"]
    assert (r["succeeded"], r["failed"], r["message"]) == (2, 0, "inspected 2"), r
    statuses = [e["status"] for e in p.of("status")]
    assert statuses and statuses[-1] == 4, f"status topic for the goal: {statuses}\n" + context(peer, p)


def param_get(peer, *names):
    args = ["param-get", "--node", "/interop_fixture"]
    for n in names:
        args += ["--name", n]
    rc, p = peer.run(*args, "--timeout", "30", "--wait-match", "30", timeout=90)
    got = p.of("param_get")
    assert rc == 0 and got, context(peer, p)
    return {v["name"]: v["value"] for v in got[0]["values"]}, p


def param_set(peer, name, value, ptype):
    rc, p = peer.run("param-set", "--node", "/interop_fixture", "--name", name, "--value", str(value),
                     "--ptype", ptype, "--timeout", "30", "--wait-match", "30", timeout=90)
    got = p.of("param_set")
    assert rc == 0 and got and len(got[0]["results"]) == 1, context(peer, p)
    return got[0]["results"][0], p


def test_parameters(peer):
    values, p = param_get(peer, "greeting", "rate_hz", "count", "enabled")
    assert values["greeting"] == {"type": 4, "type_name": "string", "value": "hello"}, values
    assert values["rate_hz"] == {"type": 3, "type_name": "double", "value": 10.0}, values
    assert values["count"] == {"type": 2, "type_name": "integer", "value": 3}, values
    assert values["enabled"] == {"type": 1, "type_name": "bool", "value": True}, values

    res, p = param_set(peer, "greeting", "hola from fastdds", "string")
    assert res["successful"] is True, f"{res}\n" + context(peer, p)
    values, p = param_get(peer, "greeting")
    assert values["greeting"]["value"] == "hola from fastdds", values

    res, p = param_set(peer, "rate_hz", "-1.0", "double")
    assert res["successful"] is False, f"non-positive rate_hz accepted: {res}"
    assert res["reason"], f"rejection without a reason: {res}"
    values, p = param_get(peer, "rate_hz")
    assert values["rate_hz"]["value"] == 10.0, values

    res, p = param_set(peer, "greeting", "hello", "string")
    assert res["successful"] is True, res


def test_fixture_still_running(fixture):
    assert fixture.proc.poll() is None, f"fixture exited (rc {fixture.proc.returncode}):\n{fixture.log_tail()}"


# ---------------------------------------------------------------------------------------------
# the peer against itself (no fixture needed)


@pytest.fixture
def self_runner(peer_bin, tmp_path):
    r = Runner(peer_bin, free_domain_id(), tmp_path)
    yield r
    r.close()


@pytest.mark.parametrize("kind", ["string", "joint_states", "image"])
def test_self_pub_echo(self_runner, kind):
    r = self_runner
    echo_type = {"string": "string", "joint_states": "joint_states", "image": "image"}[kind]
    echo = r.start("echo", "--topic", "/selftest/" + kind, "--type", echo_type, "--count", "5", "--timeout", "60")
    assert echo.wait_event(lambda e: e.get("event") == "ready", 30), context(r, echo)
    rc, pub = r.run("pub", "--topic", "/selftest/" + kind, "--type", kind, "--duration", "2", "--wait-match", "30",
                    timeout=60)
    assert rc == 0, context(r, pub)
    assert echo.wait(60) == 0, context(r, echo, pub)
    msgs = messages(echo)
    assert len(msgs) == 5
    if kind == "string":
        assert all(m["data"].startswith("hello from fastdds ") for m in msgs), msgs
    elif kind == "joint_states":
        for m in msgs:
            assert m["name"] == ["fj1", "fj2", "fj3"]
            assert m["position"][1:] == [-1.25, 3.14159]
    else:
        for m in msgs:
            assert (m["width"], m["height"], m["encoding"], m["step"], m["data_len"]) == (16, 8, "mono8", 16, 128)
            i = m["data_head"][0]
            data = bytes((k * 3 + i) % 256 for k in range(128))
            assert m["data_sha256"] == hashlib.sha256(data).hexdigest()
            assert m["data_sum"] == sum(data)


def test_self_bench(self_runner):
    """bench-send -> bench-recv (4 MB receive buffer, UDPv4): both topics arrive at about 30 Hz."""
    r = self_runner
    recv = r.start("bench-recv", "--duration", "3", "--rcvbuf", str(4 * 1024 * 1024))
    time.sleep(0.5)
    rc_send, send = r.run("bench-send", "--duration", "4", "--wait-match", "30", timeout=60)
    assert rc_send == 0, context(r, send)
    assert recv.wait(60) == 0, context(r, recv, send)
    lines = {e["topic"]: e for e in recv.events if "topic" in e and "received" in e}
    assert set(lines) == {"/bench/color", "/bench/depth"}, context(r, recv)
    for topic, e in lines.items():
        assert e["peer"] == "fastdds"
        assert e["received"] >= 45, f"{topic}: {e}"  # 3 s at 30 Hz = 90
        assert e["bad_size"] == 0, e
        assert e["lost"] == e["last_seq"] - e["first_seq"] + 1 - e["received"], e
        assert 0 <= e["latency_ms_p50"] <= e["latency_ms_p99"], e


# ---------------------------------------------------------------------------------------------
# CDR: the Rust encoder's samples decoded and re-encoded by the Fast DDS types (no network)

CDR_SAMPLES = Path(os.environ.get("CDR_SAMPLES_BIN", str(REPO / "target" / "debug" / "examples" / "cdr_samples")))

# Types whose decoded value the peer prints in full (the others are checked byte for byte only).
CDR_DECODED = {
    "builtin_interfaces/msg/Time", "std_msgs/msg/Header", "std_msgs/msg/String", "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/JointState", "sensor_msgs/msg/RegionOfInterest",
    "geometry_msgs/msg/PoseStamped", "strawberry_interfaces/msg/StrawberryDetectionArray",
    "strawberry_interfaces/msg/BerryInspection", "strawberry_interfaces/action/Inspect_Feedback",
    "strawberry_interfaces/action/Inspect_Result", "strawberry_interfaces/action/Inspect_Goal",
    "strawberry_interfaces/action/Inspect_GetResult_Response",
    "strawberry_interfaces/srv/RegenerateWorld_Request", "strawberry_interfaces/srv/RegenerateWorld_Response",
}
IMAGE_SUMMARY = {"data_len", "data_sum", "data_sha256", "data_head"}


def compare_decoded(got, want, path="value"):
    """Differences between the peer's decoded JSON and the sample's value (field names as .msg)."""
    diffs = []
    if isinstance(want, dict):
        if not isinstance(got, dict):
            return [f"{path}: {got!r} is not an object"]
        if "encoding" in want and "data" in want and "step" in want:  # an Image: the peer adds a summary
            data = bytes(want["data"])
            summary = {"data_len": len(data), "data_sum": sum(data), "data_sha256": hashlib.sha256(data).hexdigest()}
            for k, v in summary.items():
                if got.get(k) != v:
                    diffs.append(f"{path}.{k}: {got.get(k)!r} != {v!r}")
        for k, v in want.items():
            if k not in got:
                diffs.append(f"{path}.{k}: missing")
            else:
                diffs += compare_decoded(got[k], v, f"{path}.{k}")
        for k in got:
            if k not in want and k not in IMAGE_SUMMARY:
                diffs.append(f"{path}.{k}: not in the sample")
    elif isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return [f"{path}: {got!r} != {want!r}"]
        for i, (g, w) in enumerate(zip(got, want)):
            diffs += compare_decoded(g, w, f"{path}[{i}]")
    elif isinstance(want, bool) or isinstance(got, bool):
        if got is not want:
            diffs.append(f"{path}: {got!r} != {want!r}")
    elif isinstance(want, float) or isinstance(got, float):
        if got != pytest.approx(want, rel=1e-6, abs=1e-30, nan_ok=True):
            diffs.append(f"{path}: {got!r} != {want!r}")
    elif got != want:
        diffs.append(f"{path}: {got!r} != {want!r}")
    return diffs


def test_self_cdr_samples(peer_bin, tmp_path):
    """Every Rust-encoded sample of a type the peer declares decodes with the hand-written IDL and
    re-encodes to the same bytes; the decoded values of the main types equal the sample's."""
    if not CDR_SAMPLES.is_file():
        msg = f"{CDR_SAMPLES} not built (cargo build -p interfaces --example cdr_samples)"
        if os.environ.get("CDR_REQUIRE_SAMPLES") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    out = tmp_path / "cdr.jsonl"
    subprocess.run([str(CDR_SAMPLES), str(out)], check=True, capture_output=True, timeout=120)
    samples = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    feed = "".join(f"{s['type']} {s['cdr_hex']}\n" for s in samples)
    res = subprocess.run([str(peer_bin), "cdr-check"], input=feed, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    checks = [json.loads(line) for line in res.stdout.splitlines()]
    assert len(checks) == len(samples)
    known = [(s, c) for s, c in zip(samples, checks) if c["known"]]
    known_types = {s["type"] for s, _ in known}
    # The types the interop tests use must all be among the samples.
    assert CDR_DECODED <= known_types, f"no samples for {sorted(CDR_DECODED - known_types)}"
    failures = []
    for s, c in known:
        if not c["decoded_ok"]:
            failures.append(f"{s['type']}: does not decode")
        elif not c["roundtrip"]:
            failures.append(f"{s['type']}: re-encoded {c.get('reencoded_hex', '')[:120]} != {s['cdr_hex'][:120]}")
        elif s["type"] in CDR_DECODED:
            d = compare_decoded(c["decoded"], s["value"])
            if d:
                failures.append(f"{s['type']}: " + "; ".join(d[:5]))
    assert not failures, f"{len(failures)} of {len(known)} samples:\n" + "\n".join(failures[:20])
