"""Bag replay regression: each bag of bags/ is played over DDS with `bag play` (as a user would)
into a detector and a widest_region process; their outputs, taken by the independent Cyclone
DDS peer (tests/interop/rospeer.py), must match bags/<name>.expected.json within the stated
tolerances (replay_compare.Tolerances): class equal, score within 0.05, mask IoU >= 0.9, widest
pixel within 2 px, widest-region points (camera and base_link) within 5 mm.

    .venv/bin/python -m pytest tests/bag_replay -v               # compare
    .venv/bin/python -m pytest tests/bag_replay --regenerate     # rewrite the expected outputs

Comparing runs the nodes with the parameters stored in the expected file ("generated_with");
regenerating uses the deployed models (or BAG_REPLAY_DETECTOR_MODEL, BAG_REPLAY_WIDEST_METHOD,
BAG_REPLAY_WIDEST_MODEL). Environment: BAG_REPLAY_BIN (default target/debug), BAG_REPLAY_REQUIRE=1
fails instead of skipping when a binary, bag or model is missing, BAG_REPLAY_REGENERATE=1 is
--regenerate.
"""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO / "tests" / "interop"))
sys.path.insert(0, str(HERE))

import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402
from replay_compare import Tolerances, compare, frame_record, stamp_key  # noqa: E402

BIN = Path(os.environ.get("BAG_REPLAY_BIN", REPO / "target" / "debug"))
BAGS = REPO / "bags"
BAG_NAMES = ["ripe_near", "unripe_occluded", "affected_dim"]
DEPLOYED = {
    "detector_model": os.environ.get("BAG_REPLAY_DETECTOR_MODEL", "models/detector/strawberry_rgbd.onnx"),
    "confidence": 0.5,
    "widest_method": os.environ.get("BAG_REPLAY_WIDEST_METHOD", "regressor"),
    "widest_model": os.environ.get("BAG_REPLAY_WIDEST_MODEL", "models/widest_region/widest_region.onnx"),
}
# The detector takes 50-100 ms a frame in a debug build on this 2-core machine, more when the
# machine is busy: frames 33 ms apart in the bag go out 1.3 s apart, so none is dropped.
PLAY_RATE = 0.025
DISCOVERY_S = 3.0
TIMEOUT = 120.0  # node start (model load) and the last frame on a busy machine
QOS_RELIABLE = R.make_qos(reliable=True, transient_local=False, depth=50)
TOL = Tolerances()


def regenerating(config) -> bool:
    return config.getoption("--regenerate", default=False) or os.environ.get("BAG_REPLAY_REGENERATE") == "1"


def need(path: Path, what: str):
    if not path.exists():
        msg = f"{path} missing ({what})"
        if os.environ.get("BAG_REPLAY_REQUIRE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def resolve(p: str) -> Path:
    return Path(p) if os.path.isabs(p) else REPO / p


class Proc:
    def __init__(self, name, cmd, domain_id, log_dir):
        self.name, self.cmd, self.log = name, cmd, log_dir / f"{name}.log"
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        with open(self.log, "wb") as f:
            self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=env)

    def context(self):
        state = "running" if self.proc.poll() is None else f"EXITED {self.proc.returncode}"
        text = self.log.read_text(errors="replace") if self.log.exists() else ""
        tail = "\n".join(text.splitlines()[-20:])
        return f"\n--- {self.name} ({state}), {self.log}:\n{tail}\n---"

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


def node_config(expected_path: Path, regen: bool) -> dict:
    if regen:
        return dict(DEPLOYED)
    need(expected_path, "expected outputs: run with --regenerate (bags/README.md)")
    return json.loads(expected_path.read_text())["generated_with"]


def replay(name: str, cfg: dict, tmp: Path):
    """Plays bags/<name> through fresh detector and widest_region processes; returns
    {stamp key: frame record} and the number of colour frames in the bag."""
    for b in ("detector", "widest_region", "bag"):
        need(BIN / b, f"cargo build -p {'bag_tool' if b == 'bag' else b}")
    bag_dir = BAGS / name
    need(bag_dir / "metadata.yaml", "cargo run -p bag_fixtures -- --out bags")
    need(resolve(cfg["detector_model"]), "the detector model")
    if cfg["widest_method"] == "regressor":
        need(resolve(cfg["widest_model"]), "the widest-region regressor")
    domain_id = R.random_domain_id(150, 199)
    procs = {
        "detector": Proc("detector", [str(BIN / "detector"), "--ros-args",
                                      "-p", f"model:={resolve(cfg['detector_model'])}",
                                      "-p", f"confidence:={cfg['confidence']}"], domain_id, tmp),
        "widest_region": Proc("widest_region", [str(BIN / "widest_region"), "--ros-args",
                                                "-p", f"method:={cfg['widest_method']}",
                                                "-p", f"model:={resolve(cfg['widest_model'])}"], domain_id, tmp),
    }
    ctx = lambda: "".join(p.context() for p in procs.values())  # noqa: E731
    peer = R.Peer(domain_id=domain_id, node_name="bag_replay_peer")
    try:
        det = peer.subscribe("/strawberry/detections", T.StrawberryDetectionArray, QOS_RELIABLE)
        wr = peer.subscribe("/strawberry/widest_regions", T.WidestRegionArray, QOS_RELIABLE)
        # Both nodes create their publishers once their models are loaded.
        if not (det.wait_matched(1, TIMEOUT) and wr.wait_matched(1, TIMEOUT)):
            pytest.fail(f"the nodes did not come up in {TIMEOUT:.0f} s{ctx()}")
        n_frames = colour_frames(bag_dir)
        play = subprocess.run([str(BIN / "bag"), "play", str(bag_dir), "--rate", str(PLAY_RATE),
                               "--delay", str(DISCOVERY_S)], cwd=REPO, capture_output=True, text=True,
                              env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id)), timeout=TIMEOUT)
        if play.returncode != 0:
            pytest.fail(f"bag play exited {play.returncode}:\n{play.stdout}\n{play.stderr}{ctx()}")
        dets, regions = {}, {}
        deadline = time.monotonic() + TIMEOUT
        while (len(dets) < n_frames or len(regions) < n_frames) and time.monotonic() < deadline:
            for m in det.take():
                dets[key_of(m)] = m
            for m in wr.take():
                regions[key_of(m)] = m
            det.wait_data(0.2)
        time.sleep(0.5)  # anything late (a repeated stamp would show as a difference)
        for m in det.take():
            dets[key_of(m)] = m
        for m in wr.take():
            regions[key_of(m)] = m
        frames = {k: frame_record(d, regions.get(k)) for k, d in dets.items()}
        return frames, n_frames, ctx()
    finally:
        peer.close()
        codes = {n: p.stop() for n, p in procs.items()}
        if any(c != 0 for c in codes.values()):
            pytest.fail(f"node exit codes {codes}{ctx()}")


def key_of(msg) -> str:
    return stamp_key({"sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec})


def colour_frames(bag_dir: Path) -> int:
    import yaml  # noqa: PLC0415  (pyyaml comes with the venv's rosbags)
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for t in meta["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == "/camera/camera/color/image_raw":
            return int(t["message_count"])
    raise AssertionError(f"{bag_dir}: no colour topic")


@pytest.mark.parametrize("name", BAG_NAMES)
def test_bag_replay_matches_expected_outputs(name, request, tmp_path):
    regen = regenerating(request.config)
    expected_path = BAGS / f"{name}.expected.json"
    cfg = node_config(expected_path, regen)
    frames, n_frames, logs = replay(name, cfg, tmp_path)
    if regen:
        # Every frame must have come through before the outputs become the reference.
        assert len(frames) == n_frames and all(f["widest_regions_received"] for f in frames.values()), \
            f"{name}: {len(frames)} of {n_frames} frames came back complete; not writing{logs}"
        with_sha = dict(cfg, detector_model_sha256=sha256(resolve(cfg["detector_model"])))
        if cfg["widest_method"] == "regressor":
            with_sha["widest_model_sha256"] = sha256(resolve(cfg["widest_model"]))
        doc = {
            "bag": name,
            "about": "expected outputs of detector and widest_region on this bag; regenerate with "
                     "`.venv/bin/python -m pytest tests/bag_replay --regenerate` (bags/README.md)",
            "generated_with": with_sha,
            "tolerances": TOL.as_dict(),
            "frames": [frames[k] for k in sorted(frames)],
        }
        expected_path.write_text(json.dumps(doc, indent=1) + "\n")
        return
    expected = json.loads(expected_path.read_text())
    tol = Tolerances(confidence=float(cfg["confidence"]))
    diffs = compare(expected, frames, tol)
    if diffs:
        notes = []
        for key, what in (("detector_model", "detector model"), ("widest_model", "widest-region model")):
            sha_key = f"{key}_sha256"
            if sha_key in cfg and resolve(cfg[key]).exists() and sha256(resolve(cfg[key])) != cfg[sha_key]:
                notes.append(f"note: the {what} {cfg[key]} changed since the expected outputs were made")
        pytest.fail(f"{name}: {len(diffs)} difference(s) from {expected_path.relative_to(REPO)}:\n  "
                    + "\n  ".join(diffs + notes)
                    + "\nIf the change is intended: .venv/bin/python -m pytest tests/bag_replay --regenerate"
                    + logs, pytrace=False)
