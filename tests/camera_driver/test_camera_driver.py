"""camera_driver (the emulated RealSense D435) checked from an independent Cyclone DDS peer
(tests/interop/rospeer.py, rmw_cyclonedds wire conventions, hand-written types): it replays a
small generated image folder (colour PNG + 16-bit depth PNG + camera_info.yaml, with three bad
frames in it) and must offer realsense-ros 4.x's topics with the right types and QoS, publish
camera_info with the file's intrinsics, matching colour/depth stamps, the configured rate,
image_transport /compressed and /compressedDepth that decode back to the raw images, latched
/tf_static, skip bad frames with a clear log line and keep running, refuse to start when
nothing can be published, and stop cleanly on SIGINT.

    cargo build -p camera_driver && .venv/bin/python -m pytest tests/camera_driver -v -s

Environment: CAMERA_DRIVER (binary, default target/debug/camera_driver), CAMERA_DRIVER_REQUIRE=1
(fail instead of skip when it is not built), CD_DOMAIN_ID (fixed ROS_DOMAIN_ID; default random
201..230, apart from tests/interop's 1..100 and tests/sim's 101..199).
"""

import os
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests" / "interop"))
sys.path.insert(0, str(REPO / "tests" / "sim"))

import cd_types as C  # noqa: E402
import sim_types as S  # noqa: E402
import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402
from cyclonedds.core import Policy  # noqa: E402

NODE = os.environ.get("CAMERA_DRIVER", str(REPO / "target" / "debug" / "camera_driver"))
NODE_FQN = "/camera_driver"
W, H, FPS = 640, 480, 30
N_FRAMES = 24
BAD = {5: "16-bit", 10: "registered to colour", 15: "cannot read"}
FX, FY, CX, CY = 612.5, 611.0, 318.25, 242.75
CAM = "/camera/camera"
OPTICAL = "camera_color_optical_frame"
STARTUP_TIMEOUT = 60.0
TIMEOUT = 20.0

TOPICS = {
    f"{CAM}/color/image_raw": (T.Image, False, False),
    f"{CAM}/color/camera_info": (T.CameraInfo, True, False),
    f"{CAM}/color/image_raw/compressed": (S.CompressedImage, False, False),
    f"{CAM}/aligned_depth_to_color/image_raw": (T.Image, False, False),
    f"{CAM}/aligned_depth_to_color/camera_info": (T.CameraInfo, True, False),
    f"{CAM}/aligned_depth_to_color/image_raw/compressedDepth": (S.CompressedImage, False, False),
    "/tf_static": (S.TFMessage, True, True),
}
QOS_SENSOR = R.make_qos(reliable=False, transient_local=False, depth=5)
QOS_RELIABLE = R.make_qos(reliable=True, transient_local=False, depth=10)
QOS_LATCHED = R.make_qos(reliable=True, transient_local=True, depth=1)


# ---------------------------------------------------------------------------------------------
# PNG / JPEG by hand (no imaging library in the venv): enough to write the test folder and read
# back what the node sends.

def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_bytes(arr: np.ndarray) -> bytes:
    """uint8 HxWx3 (RGB), uint8 HxW (grey) or uint16 HxW (grey, 16-bit) to PNG."""
    h, w = arr.shape[:2]
    if arr.dtype == np.uint16:
        ctype, depth, rows = 0, 16, arr.astype(">u2").tobytes()
    elif arr.ndim == 3:
        ctype, depth, rows = 2, 8, arr.tobytes()
    else:
        ctype, depth, rows = 0, 8, arr.tobytes()
    stride = len(rows) // h
    raw = b"".join(b"\x00" + rows[i * stride:(i + 1) * stride] for i in range(h))
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(raw, 1)) + _chunk(b"IEND", b""))


def png_decode_grey16(data: bytes) -> np.ndarray:
    """A 16-bit grey PNG (any filter types) to uint16 HxW."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, ihdr = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
    w, h, depth, ctype, _c, _f, interlace = ihdr
    assert (depth, ctype, interlace) == (16, 0, 0), f"PNG is depth {depth} colour type {ctype}"
    raw, bpp, stride = zlib.decompress(idat), 2, w * 2
    out = np.zeros((h, stride), np.int32)
    prev = np.zeros(stride, np.int32)
    for y in range(h):
        ft = raw[y * (stride + 1)]
        line = np.frombuffer(raw, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, np.int32)
        if ft == 0:
            cur = line
        elif ft == 2:
            cur = (line + prev) & 0xFF
        else:
            for i in range(stride):
                a = cur[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                if ft == 1:
                    p = a
                elif ft == 3:
                    p = (a + b) // 2
                else:
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (line[i] + p) & 0xFF
        out[y], prev = cur, cur
    return (out[:, 0::2] * 256 + out[:, 1::2]).astype(np.uint16)


def jpeg_size(data: bytes):
    """(width, height, components) from a JPEG's SOF marker."""
    assert data[:2] == b"\xff\xd8" and data[-2:] == b"\xff\xd9", "not a complete JPEG"
    pos = 2
    while pos < len(data):
        marker, (n,) = data[pos + 1], struct.unpack(">H", data[pos + 2:pos + 4])
        if 0xC0 <= marker <= 0xC3:
            h, w = struct.unpack(">HH", data[pos + 5:pos + 9])
            return w, h, data[pos + 9]
        pos += 2 + n
    raise AssertionError("no SOF marker")


# ---------------------------------------------------------------------------------------------
# the test folder: frame i is recognisable from its pixel (0, 0)

def colour_of(i: int, w: int = W, h: int = H) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x % 256, y % 256, (x + y + 11 * i) % 256], axis=-1).astype(np.uint8)
    img[0:8, 0:8] = (8 * i, 255 - i, 0)
    return img


def depth_of(i: int, w: int = W, h: int = H) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    d = (400 + (7 * x + 3 * y) % 2000).astype(np.uint16)
    d[:, 20:40] = 0                       # no data
    d[0, 0] = 1000 + i
    return d


def frame_of_colour(img: T.Image) -> int:
    px = np.frombuffer(img.data, np.uint8, 3)
    return int(px[0]) // 8


def frame_of_depth(img: T.Image) -> int:
    return int(np.frombuffer(img.data, "<u2", 1)[0]) - 1000


def intrinsics_yaml(w=W, h=H) -> str:
    return (f"image_width: {w}\nimage_height: {h}\ncamera_name: camera\n"
            f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{FX}, 0, {CX}, 0, {FY}, {CY}, 0, 0, 1]\n"
            "distortion_model: plumb_bob\n"
            "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n")


def make_folder(root: Path, n: int = N_FRAMES, bad: dict = BAD, intrinsics: bool = True,
                w: int = W, h: int = H) -> Path:
    (root / "color").mkdir(parents=True)
    (root / "depth").mkdir()
    for i in range(n):
        name = f"frame_{i:04d}"
        colour = png_bytes(colour_of(i, w, h))
        depth = png_bytes(depth_of(i, w, h))
        if "16-bit" in bad.get(i, ""):
            depth = png_bytes((depth_of(i) // 16).astype(np.uint8))
        if "registered" in bad.get(i, ""):
            depth = png_bytes(depth_of(i)[: H // 2, : W // 2].copy())
        if "cannot read" in bad.get(i, ""):
            colour = b"\x89PNG truncated"
        (root / "color" / f"{name}.png").write_bytes(colour)
        (root / "depth" / f"{name}.png").write_bytes(depth)
    if intrinsics:
        (root / "camera_info.yaml").write_text(intrinsics_yaml(w, h))
    return root


# ---------------------------------------------------------------------------------------------
# the node under test

class NodeProcess:
    def __init__(self, cmd, log: Path, env):
        self.log = log
        with open(log, "wb") as f:
            self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=env)

    def text(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""

    def context(self) -> str:
        state = "running" if self.proc.poll() is None else f"EXITED with {self.proc.returncode}"
        tail = "\n".join(self.text().splitlines()[-30:])
        return f"\n--- camera_driver ({state}), log {self.log}:\n{tail}\n---"

    def stop(self, timeout: float = 20.0):
        if self.proc.poll() is not None:
            return self.proc.returncode
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            return None


def need_binary():
    if not os.access(NODE, os.X_OK):
        msg = f"{NODE} not built (cargo build -p camera_driver)"
        if os.environ.get("CAMERA_DRIVER_REQUIRE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)


def start(source: Path, domain_id: int, log: Path, *params: str, w: int = W, h: int = H) -> NodeProcess:
    need_binary()
    cmd = [NODE, "--ros-args", "-p", f"source:={source}",
           "-p", f"rgb_camera.color_profile:={w}x{h}x{FPS}",
           "-p", f"depth_module.depth_profile:={w}x{h}x{FPS}"]
    for p in params:
        cmd += ["-p", p]
    return NodeProcess(cmd, log, dict(os.environ, ROS_DOMAIN_ID=str(domain_id)))


@pytest.fixture(scope="module")
def domain_id() -> int:
    return int(os.environ.get("CD_DOMAIN_ID") or R.random_domain_id(201, 230))


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return make_folder(tmp_path_factory.mktemp("cd") / "frames")


@pytest.fixture(scope="module")
def driver(folder, domain_id, tmp_path_factory):
    node = start(folder, domain_id, tmp_path_factory.mktemp("cdlog") / "camera_driver.log")
    time.sleep(0.3)
    if node.proc.poll() is not None:
        pytest.fail(f"camera_driver exited at start{node.context()}")
    yield node
    rc = node.stop()
    assert rc == 0, f"camera_driver did not stop cleanly on SIGINT (exit status {rc}){node.context()}"


@pytest.fixture(scope="module")
def peer(driver, domain_id):
    p = R.Peer(domain_id=domain_id, node_name="camera_driver_test_peer")
    names = p.node_list(timeout=STARTUP_TIMEOUT, wait_for=NODE_FQN)
    if NODE_FQN not in names:
        p.close()
        pytest.fail(f"{NODE_FQN} not in the ROS graph after {STARTUP_TIMEOUT:.0f} s: {names}{driver.context()}")
    yield p
    p.close()


@pytest.fixture
def live(driver, peer):
    assert driver.proc.poll() is None, f"camera_driver is not running{driver.context()}"
    yield peer
    assert driver.proc.poll() is None, f"camera_driver stopped during the test{driver.context()}"


def stamp_of(header) -> tuple:
    return (header.stamp.sec, header.stamp.nanosec)


def secs(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


_sedp = {}


def sedp_writers(peer, dds_topic: str, timeout: float = TIMEOUT) -> list:
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
    node = next((n for n in peer.graph_nodes() if n.fqn == NODE_FQN), None)
    assert node is not None, f"{NODE_FQN} not in ros_discovery_info"
    if id(peer) not in _sedp:
        _sedp[id(peer)] = BuiltinDataReader(peer.dp, BuiltinTopicDcpsPublication)
    deadline = time.monotonic() + timeout
    while True:
        found = [s for s in _sedp[id(peer)].read(N=10000)
                 if getattr(s, "topic_name", None) == dds_topic and s.key.bytes in node.writer_gids]
        if found or time.monotonic() > deadline:
            return found
        time.sleep(0.1)


def collect(sub, seconds: float) -> list:
    """(arrival monotonic time, sample) for everything that arrives in `seconds`."""
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        for s in sub.take():
            out.append((time.monotonic(), s))
        time.sleep(0.002)
    return out


# ---------------------------------------------------------------------------------------------
# 1. topics, types, QoS

@pytest.mark.parametrize("topic", list(TOPICS), ids=[t.strip("/").replace("/", ".") for t in TOPICS])
def test_topic_offered_with_type_and_qos(live, topic):
    ty, reliable, tl = TOPICS[topic]
    writers = sedp_writers(live, "rt" + topic)
    assert len(writers) == 1, f"{len(writers)} writers of {NODE_FQN} on rt{topic}"
    w = writers[0]
    assert w.type_name == ty.__idl_typename__
    rel = w.qos[Policy.Reliability]
    assert isinstance(rel, Policy.Reliability.Reliable) if reliable else rel == Policy.Reliability.BestEffort, rel
    want = Policy.Durability.TransientLocal if tl else Policy.Durability.Volatile
    assert w.qos[Policy.Durability] == want


def test_no_point_cloud_unless_enabled(live):
    assert not sedp_writers(live, f"rt{CAM}/depth/color/points", timeout=1.0)


# ---------------------------------------------------------------------------------------------
# 2. content

def test_images_camera_info_and_matching_stamps(live):
    color = live.subscribe(f"{CAM}/color/image_raw", T.Image, QOS_SENSOR)
    depth = live.subscribe(f"{CAM}/aligned_depth_to_color/image_raw", T.Image, QOS_SENSOR)
    cinfo = live.subscribe(f"{CAM}/color/camera_info", T.CameraInfo, QOS_RELIABLE)
    dinfo = live.subscribe(f"{CAM}/aligned_depth_to_color/camera_info", T.CameraInfo, QOS_RELIABLE)
    color.wait(1, TIMEOUT, what="first colour image")
    # Collect all four at once so that they cover the same frames.
    samples = {"color": [], "depth": [], "cinfo": [], "dinfo": []}
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        for k, s in zip(samples, (color, depth, cinfo, dinfo)):
            samples[k] += s.take()
        time.sleep(0.002)
    assert len(samples["color"]) >= 10, f"only {len(samples['color'])} colour images in 3 s"
    by_stamp = {}
    for im in samples["color"]:
        assert (im.width, im.height, im.encoding, im.step, im.is_bigendian) == (W, H, "rgb8", 3 * W, 0)
        assert im.header.frame_id == OPTICAL
        i = frame_of_colour(im)
        assert i not in BAD, f"bad frame {i} was published"
        assert np.array_equal(np.frombuffer(im.data, np.uint8).reshape(H, W, 3), colour_of(i)), f"frame {i} pixels"
        by_stamp[stamp_of(im.header)] = i
    matched = 0
    for im in samples["depth"]:
        assert (im.width, im.height, im.encoding, im.step, im.is_bigendian) == (W, H, "16UC1", 2 * W, 0)
        assert im.header.frame_id == OPTICAL
        i = frame_of_depth(im)
        assert np.array_equal(np.frombuffer(im.data, "<u2").reshape(H, W)[1:], depth_of(i)[1:])
        if stamp_of(im.header) in by_stamp:
            assert by_stamp[stamp_of(im.header)] == i, "colour and depth with one stamp come from different frames"
            matched += 1
    assert matched >= len(samples["color"]) // 2, (
        f"only {matched} of {len(samples['color'])} colour stamps have a depth image with the same stamp")
    for k in ("cinfo", "dinfo"):
        assert samples[k], f"no {k}"
        for info in samples[k]:
            assert (info.width, info.height, info.distortion_model) == (W, H, "plumb_bob")
            assert info.header.frame_id == OPTICAL
            assert np.allclose(info.k, [FX, 0, CX, 0, FY, CY, 0, 0, 1])
            assert np.allclose(info.p, [FX, 0, CX, 0, 0, FY, CY, 0, 0, 0, 1, 0])
            assert list(info.d) == [0.0] * 5
        stamps = {stamp_of(i.header) for i in samples[k]}
        assert len(stamps & set(by_stamp)) >= len(by_stamp) // 2, f"{k} stamps do not match the images'"


def test_rate_and_compressed_rate(live):
    """The colour stream at the profile's 30 Hz, and what the Cyclone peer gets on /compressed."""
    raw = live.subscribe(f"{CAM}/color/image_raw", T.Image, QOS_SENSOR)
    comp = live.subscribe(f"{CAM}/color/image_raw/compressed", S.CompressedImage, QOS_SENSOR)
    comp.wait(1, TIMEOUT, what="first /compressed")
    raw.take()
    seconds = 5.0
    t0 = time.monotonic()
    got = {"raw": [], "compressed": []}
    while time.monotonic() - t0 < seconds:
        got["raw"] += raw.take()
        got["compressed"] += comp.take()
        time.sleep(0.002)
    rates = {k: len(v) / seconds for k, v in got.items()}
    stamps = sorted(secs(m.header) for m in got["compressed"])
    gaps = np.diff(stamps)
    # Bad frames (3 of 24) are skipped, not replaced: the good ones keep the profile's period.
    print(f"\n[camera_driver] Cyclone peer, {seconds:.0f} s at profile {FPS} Hz: image_raw {rates['raw']:.1f} Hz, "
          f"/compressed {rates['compressed']:.1f} Hz (median stamp gap {1000 * np.median(gaps):.1f} ms)")
    assert np.median(gaps) == pytest.approx(1.0 / FPS, rel=0.1)
    # Never faster than the profile; slower only if this machine is overloaded.
    assert rates["compressed"] <= FPS * 1.1
    assert rates["compressed"] >= FPS * 0.5, f"/compressed at {rates['compressed']:.1f} Hz"


def test_compressed_decode_to_the_raw_images(live):
    comp = live.subscribe(f"{CAM}/color/image_raw/compressed", S.CompressedImage, QOS_SENSOR)
    cdep = live.subscribe(f"{CAM}/aligned_depth_to_color/image_raw/compressedDepth", S.CompressedImage, QOS_SENSOR)
    jpeg = comp.wait(2, TIMEOUT, what="/compressed")[-1]
    assert jpeg.format == "rgb8; jpeg compressed bgr8"
    assert jpeg.header.frame_id == OPTICAL
    assert jpeg_size(bytes(jpeg.data)) == (W, H, 3)
    msg = cdep.wait(2, TIMEOUT, what="/compressedDepth")[-1]
    assert msg.format == "16UC1; compressedDepth png"
    data = bytes(msg.data)
    fmt, a, b = struct.unpack("<iff", data[:12])
    assert (fmt, a, b) == (0, 0.0, 0.0), "ConfigHeader of a 16UC1 image: INV_DEPTH, depthParam 0"
    d = png_decode_grey16(data[12:])
    i = int(d[0, 0]) - 1000
    assert 0 <= i < N_FRAMES and i not in BAD
    assert np.array_equal(d[1:], depth_of(i)[1:])


def test_tf_static_latched(live):
    sub = live.subscribe("/tf_static", S.TFMessage, QOS_LATCHED)
    tf = sub.wait(1, TIMEOUT, what="/tf_static (transient local)")[0]
    pairs = [(t.header.frame_id, t.child_frame_id) for t in tf.transforms]
    assert pairs == [("camera_link", "camera_depth_frame"), ("camera_depth_frame", "camera_depth_optical_frame"),
                     ("camera_link", "camera_color_frame"), ("camera_color_frame", "camera_color_optical_frame"),
                     ("camera_link", "camera_aligned_depth_to_color_frame"),
                     ("camera_aligned_depth_to_color_frame", "camera_color_optical_frame")]
    t = tf.transforms[2].transform
    assert (t.translation.x, t.translation.y, t.translation.z) == (0.0, 0.015, 0.0)
    q = tf.transforms[3].transform.rotation
    assert np.allclose([q.x, q.y, q.z, q.w], [-0.5, 0.5, -0.5, 0.5])


def test_bad_frames_skipped_logged_and_node_runs(live, driver):
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and not all(f"frame {i} skipped" in driver.text() for i in BAD):
        time.sleep(0.2)
    log = driver.text()
    for i, why in BAD.items():
        lines = [l for l in log.splitlines() if f"frame {i} skipped" in l]
        assert lines, f"no log line for bad frame {i}{driver.context()}"
        assert why in lines[0], f"frame {i}: {lines[0]!r} does not say {why!r}"
        assert len(lines) == 1, f"frame {i} was reported {len(lines)} times (bad frames are not re-read)"


def test_parameters_in_the_wrappers_style(live):
    got = live.param_get(NODE_FQN, ["rgb_camera.color_profile", "depth_module.depth_profile",
                                    "align_depth.enable", "enable_color", "enable_depth", "loop",
                                    "pointcloud.enable", "rate_factor"])
    assert got == {"rgb_camera.color_profile": "640x480x30", "depth_module.depth_profile": "640x480x30",
                   "align_depth.enable": True, "enable_color": True, "enable_depth": True, "loop": True,
                   "pointcloud.enable": False, "rate_factor": 1.0}
    # rate_factor changes the pace at run time.
    res = live.param_set(NODE_FQN, {"rate_factor": 0.5})
    assert res[0].successful, res[0].reason
    sub = live.subscribe(f"{CAM}/color/image_raw/compressed", S.CompressedImage, QOS_SENSOR)
    sub.wait(1, TIMEOUT)
    time.sleep(0.5)
    sub.take()
    n = len(collect(sub, 3.0))
    assert live.param_set(NODE_FQN, {"rate_factor": 1.0})[0].successful
    assert n / 3.0 <= FPS * 0.5 * 1.15, f"{n / 3.0:.1f} Hz at rate_factor 0.5"
    # A read-only parameter and a bad value are refused; the node keeps running.
    assert not live.param_set(NODE_FQN, {"rgb_camera.color_profile": "1280x720x30"})[0].successful
    assert not live.param_set(NODE_FQN, {"rate_factor": -1.0})[0].successful


# ---------------------------------------------------------------------------------------------
# 3. start-up errors: a clear message and a non-zero exit when nothing can be published

def run_to_exit(source: Path, tmp: Path, *params, timeout: float = 30.0):
    node = start(source, 231, tmp / "fail.log", *params)
    try:
        rc = node.proc.wait(timeout)
    except subprocess.TimeoutExpired:
        node.stop()
        pytest.fail(f"camera_driver kept running with nothing to publish{node.context()}")
    return rc, node.text()


def test_missing_folder_fails_start(tmp_path):
    rc, log = run_to_exit(tmp_path / "no_such_folder", tmp_path)
    assert rc != 0 and "does not exist" in log, log


def test_missing_intrinsics_fails_start(tmp_path):
    src = make_folder(tmp_path / "f", n=2, bad={}, intrinsics=False)
    rc, log = run_to_exit(src, tmp_path)
    assert rc != 0 and "camera_info.yaml" in log and "missing" in log, log


def test_no_good_frame_fails_start(tmp_path):
    src = make_folder(tmp_path / "f", n=2, bad={0: "16-bit", 1: "cannot read"})
    rc, log = run_to_exit(src, tmp_path)
    assert rc != 0 and "nothing to publish" in log, log
    assert "frame 0 skipped" in log and "frame 1 skipped" in log


def test_bad_parameter_fails_start(tmp_path):
    src = make_folder(tmp_path / "f", n=1, bad={})
    rc, log = run_to_exit(src, tmp_path, "rgb_camera.color_profile:=640x480")
    assert rc != 0 and "rgb_camera.color_profile" in log, log


# ---------------------------------------------------------------------------------------------
# 4. the point cloud and unaligned depth; a source played once (loop false)

def test_point_cloud_and_unaligned_depth(tmp_path):
    # A small frame: a 640x480 cloud is 4.7 MB, more than a default receive buffer takes best effort.
    w, h = 80, 60
    src = make_folder(tmp_path / "f", n=3, bad={}, w=w, h=h)
    dom = R.random_domain_id(201, 230)
    node = start(src, dom, tmp_path / "pc.log", "pointcloud.enable:=true", "align_depth.enable:=false",
                 "rate_factor:=0.2", w=w, h=h)
    try:
        with R.Peer(domain_id=dom, node_name="pc_peer") as p:
            pts = p.subscribe(f"{CAM}/depth/color/points", C.PointCloud2, QOS_SENSOR)
            dep = p.subscribe(f"{CAM}/depth/image_rect_raw", T.Image, QOS_SENSOR)
            try:
                pc = pts.wait(1, STARTUP_TIMEOUT, what="point cloud")[0]
                depths = dep.wait(1, TIMEOUT, what="depth/image_rect_raw")
            except R.PeerTimeout as e:
                pytest.fail(f"{e}{node.context()}")
            assert [(f.name, f.offset, f.datatype, f.count) for f in pc.fields] == [
                ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("rgb", 12, 7, 1)]
            assert (pc.height, pc.point_step, pc.is_dense, pc.is_bigendian) == (1, 16, True, False)
            assert pc.header.frame_id == OPTICAL and depths[0].header.frame_id == OPTICAL
            pts_arr = np.frombuffer(bytes(pc.data), "<f4").reshape(-1, 4)
            xyz = pts_arr[:, :3]
            i = int(round(xyz[0, 2] * 1000)) - 1000      # pixel (0, 0) holds 1000 + frame
            d = depth_of(i, w, h)
            assert pc.width == np.count_nonzero(d) == len(xyz)
            v, u = np.nonzero(d)
            z = d[v, u] / 1000.0
            assert np.allclose(xyz[:, 2], z, atol=1e-6)
            assert np.allclose(xyz[:, 0], (u - CX) / FX * z, atol=1e-5)
            assert np.allclose(xyz[:, 1], (v - CY) / FY * z, atol=1e-5)
            rgb = pts_arr[:, 3].view("<u4")
            c = colour_of(i, w, h)[v, u].astype(np.uint32)
            assert np.array_equal(rgb, (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2])
    finally:
        assert node.stop() == 0, node.context()


def test_loop_false_plays_once_and_keeps_serving(tmp_path):
    src = make_folder(tmp_path / "f", n=2, bad={}, w=80, h=60)
    node = start(src, R.random_domain_id(201, 230), tmp_path / "once.log", "loop:=false", w=80, h=60)
    try:
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while "end of the source" not in node.text() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert "end of the source" in node.text() and "2 frames published" in node.text(), node.context()
        time.sleep(0.5)
        assert node.proc.poll() is None, node.context()
    finally:
        assert node.stop() == 0, node.context()


# ---------------------------------------------------------------------------------------------
# 5. a rosbag2 MCAP recording written by the independent `rosbags` library

def write_rosbags_bag(path: Path, n: int, w: int, h: int):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    Image, CameraInfo = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/CameraInfo"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    RoI = ts.types["sensor_msgs/msg/RegionOfInterest"]
    t0 = 1_700_000_000_000_000_000
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        conns = {k: bag.add_connection(topic, ty.__msgtype__, typestore=ts) for k, topic, ty in [
            ("c", f"{CAM}/color/image_raw", Image), ("d", f"{CAM}/aligned_depth_to_color/image_raw", Image),
            ("i", f"{CAM}/color/camera_info", CameraInfo)]}
        for i in range(n):
            t = t0 + i * 50_000_000                      # 20 Hz recording
            hdr = Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=OPTICAL)
            info = CameraInfo(header=hdr, height=h, width=w, distortion_model="plumb_bob",
                              d=np.zeros(5), k=np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1.0]),
                              r=np.eye(3).ravel(), p=np.array([FX, 0, CX, 0, 0, FY, CY, 0, 0, 0, 1, 0.0]),
                              binning_x=0, binning_y=0,
                              roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
            col = Image(header=hdr, height=h, width=w, encoding="rgb8", is_bigendian=0, step=3 * w,
                        data=colour_of(i, w, h).ravel())
            dep = Image(header=hdr, height=h, width=w, encoding="16UC1", is_bigendian=0, step=2 * w,
                        data=depth_of(i, w, h).astype("<u2").view(np.uint8).ravel())
            bag.write(conns["i"], t, ts.serialize_cdr(info, CameraInfo.__msgtype__))
            bag.write(conns["c"], t, ts.serialize_cdr(col, Image.__msgtype__))
            bag.write(conns["d"], t + 1_000_000, ts.serialize_cdr(dep, Image.__msgtype__))


def test_rosbag2_source(tmp_path):
    w, h = 80, 60
    bag = tmp_path / "rec"
    write_rosbags_bag(bag, 6, w, h)
    dom = R.random_domain_id(201, 230)
    node = start(bag, dom, tmp_path / "bag.log", w=w, h=h)
    try:
        with R.Peer(domain_id=dom, node_name="bag_peer") as p:
            color = p.subscribe(f"{CAM}/color/image_raw", T.Image, QOS_SENSOR)
            depth = p.subscribe(f"{CAM}/aligned_depth_to_color/image_raw", T.Image, QOS_SENSOR)
            info = p.subscribe(f"{CAM}/color/camera_info", T.CameraInfo, QOS_RELIABLE)
            try:
                color.wait(1, STARTUP_TIMEOUT, what="colour from the bag")
            except R.PeerTimeout as e:
                pytest.fail(f"{e}{node.context()}")
            got = {"c": [], "d": [], "i": []}
            end = time.monotonic() + 2.0
            while time.monotonic() < end:
                got["c"] += color.take()
                got["d"] += depth.take()
                got["i"] += info.take()
                time.sleep(0.002)
        # Paced by the recording's log times: 20 Hz.
        stamps = sorted(secs(m.header) for m in got["c"])
        assert np.median(np.diff(stamps)) == pytest.approx(0.05, rel=0.15), stamps
        by_stamp = {stamp_of(m.header): frame_of_colour(m) for m in got["c"]}
        for m in got["c"]:
            assert np.array_equal(np.frombuffer(m.data, np.uint8).reshape(h, w, 3), colour_of(frame_of_colour(m), w, h))
        same = [m for m in got["d"] if stamp_of(m.header) in by_stamp]
        assert same, "no depth with a colour image's stamp"
        for m in same:
            assert by_stamp[stamp_of(m.header)] == frame_of_depth(m)
        assert got["i"] and np.allclose(got["i"][0].k, [FX, 0, CX, 0, FY, CY, 0, 0, 1])
        assert "rosbag2" in node.text() and "6 frames" in node.text(), node.context()
    finally:
        assert node.stop() == 0, node.context()
