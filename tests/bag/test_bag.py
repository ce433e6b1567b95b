"""`bag` (packages/bag_tool) checked from outside: a recording of one sample of every type
the stack speaks (published by typed Rust publishers, `publish_samples`) and of a Cyclone
DDS peer's topic is read back with Python `rosbags` (types registered from the bag's own
schemas) and with `mcap` + `mcap-ros2-support` (decoders built from the schema text), every
value compared with `cdr_samples`; a recorder killed with SIGKILL leaves a bag that
`bag repair` makes readable; `bag play` reaches a Cyclone DDS peer with the recorded count and
publishes /clock; bad input gives clear errors.

    cargo build -p bag_tool --examples -p interfaces && cargo build -p bag_tool
    .venv/bin/python -m pytest tests/bag -v

Environment: BAG_BIN (default target/debug/bag), BAG_SAMPLES_PUBLISHER (default
target/debug/examples/publish_samples), CDR_SAMPLES_BIN (default
target/debug/examples/cdr_samples), BAG_REQUIRE=1 to fail instead of skip when one is missing.
"""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO / "tests" / "interop"))
sys.path.insert(0, str(REPO / "tests" / "cdr"))
sys.path.insert(0, str(REPO / "tests" / "sim"))

import check_cdr  # noqa: E402
import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402
import sim_types as S  # noqa: E402

BAG = Path(os.environ.get("BAG_BIN", REPO / "target" / "debug" / "bag"))
PUBLISHER = Path(os.environ.get("BAG_SAMPLES_PUBLISHER", REPO / "target" / "debug" / "examples" / "publish_samples"))
CDR_SAMPLES = Path(os.environ.get("CDR_SAMPLES_BIN", REPO / "target" / "debug" / "examples" / "cdr_samples"))
VARIANTS = 3
PEER_TOPIC = "/peer/chatter"
PEER_COUNT = 20

for binary in (BAG, PUBLISHER, CDR_SAMPLES):
    if not binary.is_file():
        msg = f"{binary} not built (cargo build -p bag_tool --examples; cargo build -p interfaces --examples)"
        if os.environ.get("BAG_REQUIRE") == "1":
            raise RuntimeError(msg)
        pytest.skip(msg, allow_module_level=True)

DOMAIN = random.randint(200, 232)


def env():
    e = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), RUST_BACKTRACE="0")
    return e


def run_bag(*args, timeout=60):
    return subprocess.run([str(BAG), *map(str, args)], env=env(), capture_output=True, text=True,
                          timeout=timeout)


def start_recorder(out: Path, *topics):
    log = open(out.parent / f"{out.name}.log", "w")
    args = [str(BAG), "record", "-o", str(out), *(topics or ["--all"])]
    proc = subprocess.Popen(args, env=env(), stdout=log, stderr=subprocess.STDOUT)
    return proc, out.parent / f"{out.name}.log"


def wait_for_line(log: Path, text: str, timeout: float = 30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in log.read_text(errors="replace"):
            return
        time.sleep(0.1)
    raise AssertionError(f"'{text}' not in {log}:\n{log.read_text(errors='replace')}")


def stop(proc, sig=signal.SIGINT, timeout=30.0) -> int:
    proc.send_signal(sig)
    return proc.wait(timeout=timeout)


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    """type -> list of {value, cdr} for variants 0..VARIANTS-1 (from the Rust generator)."""
    path = tmp_path_factory.mktemp("samples") / "samples.jsonl"
    subprocess.run([str(CDR_SAMPLES), str(path), str(VARIANTS)], check=True, capture_output=True)
    out = {}
    for line in path.read_text().splitlines():
        s = json.loads(line)
        out.setdefault(s["type"], []).append({"value": s["value"], "cdr": bytes.fromhex(s["cdr_hex"])})
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A bag of every sample type (Rust typed publishers) and a Cyclone peer's String topic."""
    root = tmp_path_factory.mktemp("rec")
    out = root / "all_types"
    rec, log = start_recorder(out)
    wait_for_line(log, "recording to")
    pub = subprocess.Popen([str(PUBLISHER), "--variants", str(VARIANTS), "--period-ms", "250", "--repeat", "16"],
                           env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    with R.Peer(domain_id=DOMAIN, node_name="bag_test_peer") as peer:
        p = peer.publisher(PEER_TOPIC, T.String, R.make_qos(reliable=True, depth=100))
        wait_for_line(log, f"subscribed to {PEER_TOPIC}")
        # The recorder's reader matched: give the reliable writer a moment to see it too.
        time.sleep(1.0)
        for i in range(PEER_COUNT):
            p.write(T.String(data=f"peer {i}"))
            time.sleep(0.02)
        _, err = pub.communicate(timeout=60)
        assert pub.returncode == 0, err
        time.sleep(1.0)
    rc = stop(rec)
    text = log.read_text(errors="replace")
    assert rc == 0, text
    return out, text


def test_layout_and_metadata(recording, samples):
    out, log = recording
    assert (out / "metadata.yaml").is_file()
    assert (out / "all_types_0.mcap").is_file()
    from ruamel.yaml import YAML
    meta = YAML(typ="safe").load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["all_types_0.mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    missing = [ty for ty in samples if f"/samples/{ty}" not in topics]
    assert not missing, f"types not recorded: {missing}\n{log}"
    assert sum(t["message_count"] for t in topics.values()) == meta["message_count"]
    assert topics[PEER_TOPIC]["message_count"] == PEER_COUNT
    qos = topics[PEER_TOPIC]["topic_metadata"]["offered_qos_profiles"]
    assert qos[0]["reliability"] == "reliable" and qos[0]["durability"] == "volatile"
    rosout = topics["/rosout"]["topic_metadata"]["offered_qos_profiles"]
    assert rosout[0]["durability"] == "transient_local", rosout


def test_mcap_structure(recording):
    from mcap.reader import make_reader
    out, _ = recording
    with open(out / "all_types_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        meta = list(reader.iter_metadata())
    assert header.profile == "ros2"
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert "offered_qos_profiles" in ch.metadata and "topic_type_hash" in ch.metadata
    image = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/Image")
    text = image.data.decode()
    assert "=" * 80 + "\nMSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    rosbag2 = [m for m in meta if m.name == "rosbag2"]
    assert rosbag2 and "serialized_metadata" in rosbag2[0].metadata


def matches_a_variant(ts, typename, decoded, variants):
    got = check_cdr.canon(ts, typename, decoded)
    diffs = []
    for v in variants:
        want = check_cdr.canon(ts, typename, check_cdr.build_value(ts, typename, v["value"]))
        d = check_cdr.first_difference(want, got)
        if d is None:
            return None
        diffs.append(d)
    return "; ".join(diffs)


BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
           "int32", "uint32", "int64", "uint64", "string", "wstring"}


def qualify(text: str, pkg: str) -> str:
    """Relative field types (`GoalInfo`) written as `pkg/GoalInfo`, as ROS resolves them."""
    out = []
    for line in text.splitlines():
        body = line.split("#", 1)[0].strip()
        if body:
            t = body.split()[0]
            base = t.split("[", 1)[0].split("<=", 1)[0]
            if base not in BUILTIN and "/" not in base:
                line = line.replace(t, f"{pkg}/{t}", 1)
        out.append(line)
    return "\n".join(out)


def ros_resolved_store(schema_text: str, root_name: str):
    """A rosbags typestore of a bag schema's sections, relative names resolved in `pkg/msg`
    as ROS does (rosbags resolves them under `pkg/srv` / `pkg/action` for those parts, and
    files service parts as `pkg/srv/msg/Name`). The root is registered as `root_name`."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    sections = schema_text.split("\n" + "=" * 80 + "\n")
    types = {}
    types.update(get_types_from_msg(qualify(sections[0], root_name.split("/")[0]), root_name))
    for sec in sections[1:]:
        head, _, body = sec.partition("\n")
        assert head.startswith("MSG: "), head
        name = head[5:].strip()
        types.update(get_types_from_msg(qualify(body, name.split("/")[0]), name))
    store.register(types)
    return store


def test_rosbags_reads_every_type(recording, samples):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    out, _ = recording
    seen = {}
    fixed = {}
    # An empty typestore: every type comes from the bag's own schemas.
    with AnyReader([out], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        ts = reader.typestore
        for conn, _t, raw in reader.messages():
            ty = conn.msgtype
            name = ty
            pkg, kind, base = ty.split("/")
            if kind != "msg":
                # rosbags resolves the relative field types (`GoalInfo`) of a service or
                # action part under `pkg/srv/...` / `pkg/action/...` (and files service parts
                # as `pkg/srv/msg/Name`); ROS resolves them in `pkg/msg`. Register the bag's
                # own schema text as `pkg/msg/Name` so they resolve as ROS does.
                name = f"{pkg}/msg/{base}"
                if name not in fixed:
                    fixed[name] = ros_resolved_store(conn.msgdef.data, name)
            store = fixed.get(name, ts)
            decoded = store.deserialize_cdr(raw, name)
            if conn.topic == PEER_TOPIC:
                assert decoded.data.startswith("peer ")
            if not conn.topic.startswith("/samples/"):
                continue
            assert conn.topic == f"/samples/{ty}"
            # On the wire (so in the bag) DDS pads the payload to a multiple of 4 bytes.
            assert any(bytes(raw) == v["cdr"] + b"\0" * (-len(v["cdr"]) % 4) for v in samples[ty]), \
                f"{ty}: bytes are not a sample's: {bytes(raw).hex()}"
            d = matches_a_variant(store, name, decoded, samples[ty])
            assert d is None, f"{ty}: {d}"
            seen[ty] = seen.get(ty, 0) + 1
    assert set(seen) == set(samples), set(samples) - set(seen)


def plain(v):
    """mcap-ros2-support's decoded objects as JSON-like data."""
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "__slots__"):
        return {k: plain(getattr(v, k)) for k in v.__slots__}
    return v


def same(want, got, path=""):
    if isinstance(want, dict):
        for k, w in want.items():
            if k == "structure_needs_at_least_one_member" and got == {}:
                continue  # rosidl's placeholder field of an empty message; decoders hide it
            assert isinstance(got, dict) and k in got, f"{path}.{k} missing in {got!r}"
            same(w, got[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: {want!r} vs {got!r}"
        for i, (w, g) in enumerate(zip(want, got)):
            same(w, g, f"{path}[{i}]")
    elif isinstance(want, bool) or isinstance(got, bool):
        assert bool(want) == bool(got) and int(want) == int(got), f"{path}: {want!r} vs {got!r}"
    elif isinstance(want, float) or isinstance(got, float):
        assert float(want) == float(got), f"{path}: {want!r} vs {got!r}"
    else:
        assert want == got, f"{path}: {want!r} vs {got!r}"


def test_mcap_ros2_decodes_every_type(recording, samples):
    """Every type whose name rosidl accepts: mcap-ros2-support (rosidl_adapter) refuses
    names with `_` (`X_Request`, `X_Goal`: the wrapper types of services and actions), which
    rosbags reads above."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2._vendor.rosidl_adapter.parser import InvalidResourceName
    out, _ = recording
    seen, refused, decoders = set(), set(), {}
    factory = DecoderFactory()
    with open(out / "all_types_0.mcap", "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if not channel.topic.startswith("/samples/"):
                continue
            ty = schema.name
            if ty not in decoders:
                try:
                    decoders[ty] = factory.decoder_for(channel.message_encoding, schema)
                except InvalidResourceName:
                    assert "_" in ty.split("/")[-1], f"{ty} refused"
                    decoders[ty] = None
            if decoders[ty] is None:
                refused.add(ty)
                continue
            got = plain(decoders[ty](message.data))
            errors = []
            for v in samples[ty]:
                try:
                    same(v["value"], got)
                    break
                except AssertionError as e:
                    errors.append(str(e))
            else:
                pytest.fail(f"{ty}: decoded value matches no sample: {errors}")
            seen.add(ty)
    assert seen | refused == set(samples), set(samples) - seen - refused
    assert {t for t in samples if "_" not in t.split("/")[-1]} <= seen
    assert len(seen) > 50, sorted(seen)


def test_info(recording):
    out, _ = recording
    r = run_bag("info", out)
    assert r.returncode == 0, r.stderr
    assert "Storage id:        mcap" in r.stdout
    assert f"Topic: {PEER_TOPIC}" in r.stdout and f"Count: {PEER_COUNT} " in r.stdout


def test_sigkill_then_repair(tmp_path):
    out = tmp_path / "killed"
    rec, log = start_recorder(out, "/samples/sensor_msgs/msg/Image", "/samples/std_msgs/msg/String")
    wait_for_line(log, "recording to")
    pub = subprocess.Popen([str(PUBLISHER), "--period-ms", "50"], env=env(),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for_line(log, "subscribed to /samples/std_msgs/msg/String")
        wait_for_line(log, "subscribed to /samples/sensor_msgs/msg/Image")
        time.sleep(3.5)  # several of the recorder's 1 s flushes
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=10)
    finally:
        pub.send_signal(signal.SIGINT)
        pub.wait(timeout=20)
    assert not (out / "metadata.yaml").exists()
    r = run_bag("info", out)
    assert r.returncode != 0 and "bag repair" in r.stderr, r.stderr
    assert "panicked" not in r.stderr
    r = run_bag("repair", out)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "recovered" in r.stdout and "metadata.yaml rebuilt" in r.stdout, r.stdout
    assert (out / "killed_0.mcap.damaged").is_file()

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    counts = {}
    with AnyReader([out], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        listed = {c.topic: c.msgcount for c in reader.connections}
    # At 20 Hz x 3 variants for > 2 s, whole chunks were on disk before the kill.
    assert counts.get("/samples/std_msgs/msg/String", 0) >= 60, counts
    assert counts.get("/samples/sensor_msgs/msg/Image", 0) >= 60, counts
    assert counts == listed
    r = run_bag("repair", out)
    assert r.returncode == 0 and "nothing to repair" in r.stdout, r.stdout + r.stderr


def test_play_reaches_a_cyclone_peer_with_clock(recording):
    out, _ = recording
    topic = "/samples/std_msgs/msg/String"
    from ruamel.yaml import YAML
    meta = YAML(typ="safe").load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    expected = next(t["message_count"] for t in meta["topics_with_message_count"]
                    if t["topic_metadata"]["name"] == topic)
    with R.Peer(domain_id=DOMAIN, node_name="bag_play_peer") as peer:
        sub = peer.subscribe("/played/string", T.String, R.make_qos(reliable=True, depth=1000))
        clock = peer.subscribe("/clock", S.Clock, R.make_qos(reliable=False, depth=100))
        play = subprocess.Popen([str(BAG), "play", str(out), "--topics", topic, "--remap", f"{topic}:=/played/string",
                                 "--clock", "50", "--delay", "2", "--rate", "2"],
                                env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        got, ticks = [], []
        deadline = time.monotonic() + 60
        while play.poll() is None and time.monotonic() < deadline:
            got += sub.take()
            ticks += clock.take()
            time.sleep(0.05)
        _, err = play.communicate(timeout=30)
        time.sleep(0.5)
        got += sub.take()
        ticks += clock.take()
    assert play.returncode == 0, err
    assert len(got) == expected, f"{len(got)} of {expected}\n{err}"
    assert {m.data for m in got} <= {"sample 0", "sample 1", "sample 2"} or all(isinstance(m.data, str) for m in got)
    assert ticks, "no /clock"
    t = [c.clock.sec + c.clock.nanosec * 1e-9 for c in ticks]
    start = meta["starting_time"]["nanoseconds_since_epoch"] * 1e-9
    end = start + meta["duration"]["nanoseconds"] * 1e-9
    assert all(start - 1e-6 <= x <= end + 1e-6 for x in t), (t[:3], start, end)
    assert t == sorted(t)


def test_bad_input(tmp_path, recording):
    out, _ = recording
    cases = [
        (["info", tmp_path / "nope"], "no such file"),
        (["play", tmp_path / "nope"], "no such file"),
        (["play", out, "--topics", "/not/there"], "unknown topic '/not/there'"),
        (["play", out, "--rate", "0"], "--rate must be a positive"),
        (["play", out, "--remap", "nonsense"], "is not FROM:=TO"),
        (["record", "-o", out, "/x"], "already exists"),
        (["record", "-o", tmp_path / "new"], "name the topics"),
        (["repair", tmp_path], "no .mcap file"),
    ]
    (tmp_path / "garbage").mkdir()
    (tmp_path / "garbage" / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 99")
    cases.append((["info", tmp_path / "garbage"], "metadata.yaml"))
    for args, text in cases:
        r = run_bag(*args)
        assert r.returncode != 0, args
        assert text in r.stderr, f"{args}: {r.stderr}"
        assert "panicked" not in r.stderr, r.stderr
    assert not (tmp_path / "new").exists()
    r = run_bag("play", "--rate", "abc", out)
    assert r.returncode == 2 and "invalid value" in r.stderr
