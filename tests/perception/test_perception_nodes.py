"""The perception nodes on the simulator's topics, checked from the independent Cyclone DDS peer
(tests/interop/rospeer.py, hand-written types): sim_node (camera facing a berry of world 1) ->
detector (the committed RGB-D model) -> widest_region (the committed regressor), each its own
process, as a user would run them. Then bad input on a second detector's remapped topics.

    .venv/bin/python -m pytest tests/perception -v

Environment: PERCEPTION_BIN (default target/debug), PERCEPTION_REQUIRE=1 fails instead of
skipping when a binary or model is missing.
"""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
FACED_BERRY = 2  # the berry the sim starts facing (start_facing_berry)
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO / "tests" / "interop"))
sys.path.insert(0, str(REPO / "tests" / "sim"))

import sim_types as S  # noqa: E402,F401  (registers the sim's extra types)
import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402

BIN = Path(os.environ.get("PERCEPTION_BIN", REPO / "target" / "debug"))
DETECTOR_MODEL = REPO / "models" / "detector" / "strawberry_rgbd.onnx"
REGRESSOR_MODEL = REPO / "models" / "widest_region" / "widest_region.onnx"
CAM = "/camera/camera"
COLOR_FRAME = "camera_color_optical_frame"
QOS_SENSOR = R.make_qos(reliable=False, transient_local=False, depth=5)
QOS_RELIABLE = R.make_qos(reliable=True, transient_local=False, depth=10)
TIMEOUT = 120.0  # model load + first frames on a busy 2-core machine


def need(path: Path, what: str):
    if not path.exists():
        msg = f"{path} missing ({what})"
        if os.environ.get("PERCEPTION_REQUIRE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)


class Proc:
    def __init__(self, name, cmd, domain_id, log_dir):
        self.name, self.log = name, log_dir / f"{name}.log"
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        with open(self.log, "wb") as f:
            self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=env)

    def text(self):
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def context(self):
        state = "running" if self.proc.poll() is None else f"EXITED {self.proc.returncode}"
        tail = "\n".join(self.text().splitlines()[-25:])
        return f"\n--- {self.name} ({state}), {self.log}:\n{tail}\n---"

    def alive(self):
        return self.proc.poll() is None

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    for b in ("sim_node", "detector", "widest_region"):
        need(BIN / b, f"cargo build -p {b}")
    need(DETECTOR_MODEL, "the committed detector model")
    need(REGRESSOR_MODEL, "the committed widest-region regressor")
    domain_id = R.random_domain_id(200, 230)
    logs = tmp_path_factory.mktemp("perception")
    procs = {
        "sim": Proc("sim", [str(BIN / "sim_node"), "--ros-args", "-p", "camera_rate_hz:=2.0",
                            "-p", f"start_facing_berry:={FACED_BERRY}", "-p", "start_distance:=0.28",
                            "-p", "publish_compressed:=false"], domain_id, logs),
        "detector": Proc("detector", [str(BIN / "detector"), "--ros-args", "-p", f"model:={DETECTOR_MODEL}",
                                      "-p", "confidence:=0.5"], domain_id, logs),
        "widest": Proc("widest", [str(BIN / "widest_region"), "--ros-args", "-p", "method:=regressor",
                                  "-p", f"model:={REGRESSOR_MODEL}"], domain_id, logs),
        # A second detector on topics only the test writes to, for bad input.
        "bad": Proc("bad", [str(BIN / "detector"), "--ros-args", "-r", "__node:=detector_bad",
                            "-p", f"model:={DETECTOR_MODEL}",
                            "-p", "color_topic:=/bad/color", "-p", "depth_topic:=/bad/depth",
                            "-p", "camera_info_topic:=/bad/camera_info",
                            "-r", "/strawberry/detections:=/bad/detections",
                            "-r", "/strawberry/debug_image:=/bad/debug_image",
                            "-r", "/strawberry/markers:=/bad/markers"], domain_id, logs),
    }
    peer = R.Peer(domain_id=domain_id, node_name="perception_test_peer")
    yield peer, procs
    peer.close()
    codes = {n: p.stop() for n, p in procs.items()}
    assert all(c == 0 for c in codes.values()), f"exit codes {codes}" + "".join(p.context() for p in procs.values())


def ctx(procs):
    return "".join(p.context() for p in procs.values())


@pytest.fixture(scope="module")
def outputs(stack):
    """A few detection and widest-region sets, the ground truth and colour stamps of the same run."""
    peer, procs = stack
    det = peer.subscribe("/strawberry/detections", T.StrawberryDetectionArray, QOS_RELIABLE)
    wr = peer.subscribe("/strawberry/widest_regions", T.WidestRegionArray, QOS_RELIABLE)
    gt = peer.subscribe("/sim/ground_truth", T.GroundTruthArray, QOS_RELIABLE)
    try:
        dets = det.wait(3, TIMEOUT, what="/strawberry/detections")
        regions = wr.wait(3, TIMEOUT, what="/strawberry/widest_regions")
    except R.PeerTimeout as e:
        pytest.fail(f"{e}{ctx(procs)}")
    time.sleep(1.0)
    truths = {(g.header.stamp.sec, g.header.stamp.nanosec): g for g in gt.take()}
    return dets + det.take(), regions + wr.take(), truths


def test_detections_find_the_berries_the_sim_shows(stack, outputs):
    _, procs = stack
    dets, _, truths = outputs
    d = dets[-1]
    assert d.header.frame_id == COLOR_FRAME
    assert (d.image_width, d.image_height) == (640, 480)
    assert d.model_name == "strawberry_rgbd"
    assert d.detections, f"no berries detected{ctx(procs)}"
    for x in d.detections:
        assert x.class_name in ("ripe", "unripe", "affected") and x.class_id in (0, 1, 2)
        assert 0.5 <= x.score <= 1.0
        assert x.mask.encoding == "mono8" and (x.mask.width, x.mask.height) == (x.bbox.width, x.bbox.height)
        assert x.mask_area == sum(1 for v in bytes(x.mask.data) if v) > 0
        assert x.bbox.x_offset + x.bbox.width <= 640 and x.bbox.y_offset + x.bbox.height <= 480
        assert x.centroid_valid and 0.1 < x.centroid.z < 1.5, x.centroid
    # The faced berry (the largest in view) is found with its class, where the sim drew it.
    key = (d.header.stamp.sec, d.header.stamp.nanosec)
    g = truths.get(key)
    if g is None:
        pytest.skip("no ground truth with the detections' stamp arrived (reader matched late)")  # not a missing prerequisite
    big = max(g.berries, key=lambda b: b.visible_pixels)
    cx, cy = big.bbox.x_offset + big.bbox.width / 2, big.bbox.y_offset + big.bbox.height / 2
    hits = [x for x in d.detections
            if abs(x.bbox.x_offset + x.bbox.width / 2 - cx) < 15 and abs(x.bbox.y_offset + x.bbox.height / 2 - cy) < 15]
    assert hits, f"faced berry at ({cx:.0f}, {cy:.0f}) not detected: {[(x.bbox.x_offset, x.bbox.y_offset) for x in d.detections]}"
    assert hits[0].class_id == big.class_id


def test_widest_regions_land_on_the_true_widest_region(stack, outputs):
    _, procs = stack
    _, regions, truths = outputs
    r = regions[-1]
    assert r.header.frame_id == COLOR_FRAME
    valid = [x for x in r.regions if x.valid]
    assert valid, f"no valid widest region: {[x.invalid_reason for x in r.regions]}{ctx(procs)}"
    for x in valid:
        assert x.method == T.WidestRegion.METHOD_REGRESSOR
        assert x.point_base.header.frame_id == "base_link"
        # The row is in front of the robot (+x), fruit roughly at table height.
        assert x.point_base.point.x > 0.2, x.point_base.point
    key = (r.header.stamp.sec, r.header.stamp.nanosec)
    g = truths.get(key)
    if g is None:
        pytest.skip("no ground truth with the regions' stamp")  # not a missing prerequisite
    # The berry the sim faces (start_facing_berry:=2); another one can look bigger.
    big = next((b for b in g.berries if b.berry_id == FACED_BERRY), None)
    assert big is not None, f"berry {FACED_BERRY} not in the ground truth: {[b.berry_id for b in g.berries]}"
    best = min(valid, key=lambda x: math.hypot(x.u - big.widest_u, x.v - big.widest_v))
    px = math.hypot(best.u - big.widest_u, best.v - big.widest_v)
    # The sim's widest_u/v is the projection of the widest-region point nearest the camera; the
    # regressor learned ContourMax of the full silhouette: a few % of the berry apart.
    size = max(big.bbox.width, big.bbox.height)
    print(f"widest pixel {px:.1f} px from the sim's, berry {size} px")
    assert px < 0.15 * size, f"widest pixel off by {px:.1f} px on a {size} px berry"
    # 3D: the sim put the camera 0.28 m from the centre of this berry's widest cross-section
    # (start_distance); the lifted point is on the near surface, one radius (berries are 2-5 cm
    # wide) closer.
    p = best.point_camera
    print(f"widest region at {p.x:.3f} {p.y:.3f} {p.z:.3f} m in the camera frame")
    assert 0.28 - 0.03 < p.z < 0.28, f"widest region {p.z:.3f} m deep, the camera is 0.28 m from its centre"
    # And it deprojects back to its own pixel through the D435 intrinsics (fx = fy ~ 625).
    u = 625.2 * p.x / p.z + 319.5
    assert abs(u - best.u) < 2.0, (u, best.u)


def image(encoding, w, h, data, sec=1, frame=COLOR_FRAME, step=None):
    bpp = {"rgb8": 3, "bgr8": 3, "mono8": 1, "16UC1": 2, "32FC1": 4, "yuv422": 2}[encoding]
    return T.Image(header=T.Header(stamp=T.Time(sec=sec, nanosec=0), frame_id=frame), height=h, width=w,
                   encoding=encoding, is_bigendian=0, step=step if step is not None else w * bpp, data=data)


def test_bad_input_is_rejected_and_the_node_keeps_running(stack):
    peer, procs = stack
    bad = procs["bad"]
    out = peer.subscribe("/bad/detections", T.StrawberryDetectionArray, QOS_RELIABLE)
    color = peer.publisher("/bad/color", T.Image, QOS_SENSOR)
    depth = peer.publisher("/bad/depth", T.Image, QOS_SENSOR)
    assert color.wait_matched(1, TIMEOUT) and depth.wait_matched(1, TIMEOUT), ctx(procs)
    w, h = 64, 48
    # Each bad pair with the words its log line must carry. A pair is re-sent until its line
    # appears: the node only works on the newest frame when several arrive at once, and the
    # first best-effort sample after matching may be lost.
    cases = [
        ("yuv422", image("yuv422", w, h, bytes(w * h * 2), sec=1), image("16UC1", w, h, bytes(w * h * 2), sec=1)),
        ("data has 10 bytes", image("rgb8", w, h, bytes(10), sec=2), image("16UC1", w, h, bytes(w * h * 2), sec=2)),
        ("depth is 32x24, colour 64x48", image("rgb8", w, h, bytes(w * h * 3), sec=3),
         image("16UC1", w // 2, h // 2, bytes(w * h // 2), sec=3)),
        ("depth topic carries rgb8", image("rgb8", w, h, bytes(w * h * 3), sec=4), image("rgb8", w, h, bytes(w * h * 3), sec=4)),
    ]
    for words, c, d in cases:
        for _ in range(5):
            depth.write(d)
            color.write(c)
            deadline = time.monotonic() + 3.0
            while words not in bad.text() and time.monotonic() < deadline:
                time.sleep(0.2)
            if words in bad.text():
                break
        assert words in bad.text(), f"no log line saying {words!r}{bad.context()}"
    # Colour whose depth never comes (RGB-D model): skipped, not guessed.
    color.write(image("rgb8", w, h, bytes(w * h * 3), sec=5))
    time.sleep(2.0)
    got = out.take()
    assert bad.alive(), f"detector died on bad input{bad.context()}"
    assert not got, f"detections published for bad input: {got}"
    # A good frame afterwards (NaN depth everywhere is valid input): it still works.
    ok = []
    for _ in range(6):
        depth.write(image("32FC1", w, h, b"\x00\x00\xc0\x7f" * (w * h), sec=6))
        color.write(image("rgb8", w, h, bytes(w * h * 3), sec=6))
        try:
            ok = out.wait(1, 10.0, what="detections after a good frame")
            break
        except R.PeerTimeout:
            continue
    assert ok, f"no detections for a good frame after the bad ones{bad.context()}"
    assert ok[0].header.stamp.sec == 6 and ok[0].image_width == w


def test_detector_parameters_take_effect_when_set(stack):
    """`ros2 param set /detector ...`: a parameter that is not read-only takes effect from the
    next frame (the confidence filters the published scores, the debug image stops and starts);
    a read-only one is refused with the reason."""
    peer, procs = stack
    det = peer.subscribe("/strawberry/detections", T.StrawberryDetectionArray, QOS_RELIABLE)
    dbg = peer.subscribe("/strawberry/debug_image", T.Image, QOS_SENSOR)

    def set_and_collect(sub, values, seconds=3.0):
        res = peer.param_set("/detector", values)
        assert all(r.successful for r in res), [r.reason for r in res]
        time.sleep(1.5)  # frames already in the model when the set came
        sub.take()
        time.sleep(seconds)  # the camera runs at 2 Hz here
        return sub.take()

    try:
        strict = set_and_collect(det, {"confidence": 0.999})
        assert strict, f"no detection sets after the set{ctx(procs)}"
        scores = [d.score for m in strict for d in m.detections]
        assert all(s >= 0.999 for s in scores), f"scores below the new confidence: {scores}"
        loose = set_and_collect(det, {"confidence": 0.5})
        scores = [d.score for m in loose for d in m.detections]
        assert any(s < 0.999 for s in scores), f"the confidence did not come back down: {scores}"
        assert not set_and_collect(dbg, {"publish_debug_image": False}), "debug images after turning them off"
        assert set_and_collect(dbg, {"publish_debug_image": True}), f"no debug images after turning them on{ctx(procs)}"
        refused = peer.param_set("/detector", {"model": "other.onnx"})
        assert not refused[0].successful and "read-only" in refused[0].reason, refused[0]
    finally:
        peer.param_set("/detector", {"confidence": 0.5, "publish_debug_image": True})
