"""pytest wrapper around check_cdr.py: the Rust CDR samples (JSONL named by env CDR_SAMPLES,
written by `cargo run -p interfaces --example cdr_samples -- OUT.jsonl`) must match rosbags
byte for byte.

    CDR_SAMPLES=/tmp/cdr.jsonl .venv/bin/python -m pytest tests/cdr -v

Without CDR_SAMPLES the sample test is skipped (CDR_REQUIRE_SAMPLES=1 makes that a failure).
"""

import json
import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import check_cdr  # noqa: E402


def _samples():
    path = os.environ.get("CDR_SAMPLES")
    if not path:
        return None, []
    p = Path(path)
    if not p.is_file():
        return p, []
    out = []
    for lineno, line in enumerate(p.read_text().splitlines(), 1):
        if line.strip():
            out.append((lineno, line))
    return p, out


SAMPLES_PATH, SAMPLES = _samples()


def _id(item):
    lineno, line = item
    try:
        return f"{json.loads(line)['type']}@{lineno}"
    except (ValueError, KeyError, TypeError):
        return f"line{lineno}"


@pytest.fixture(scope="module")
def typestore():
    return check_cdr.build_typestore()


def test_samples_present():
    if SAMPLES_PATH is None:
        msg = "CDR_SAMPLES not set (path of the cdr_samples JSONL)"
        if os.environ.get("CDR_REQUIRE_SAMPLES") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    assert SAMPLES_PATH.is_file(), f"CDR_SAMPLES={SAMPLES_PATH} does not exist"
    assert SAMPLES, f"{SAMPLES_PATH} holds no samples"


@pytest.mark.parametrize("item", SAMPLES, ids=[_id(s) for s in SAMPLES])
def test_sample_matches_rosbags(typestore, item):
    lineno, line = item
    try:
        sample = json.loads(line)
        sample["type"], sample["value"], sample["cdr_hex"]  # noqa: B018
    except (ValueError, KeyError, TypeError) as e:
        pytest.fail(f"{SAMPLES_PATH}:{lineno}: not a {{type, value, cdr_hex}} object: {e}")
    ok, detail = check_cdr.check_sample(typestore, sample)
    assert ok, f"{sample['type']} ({SAMPLES_PATH}:{lineno}): {detail}"


def test_script_exit_code():
    """The command-line script agrees (exit 0 iff every sample is OK)."""
    if not SAMPLES:
        if os.environ.get("CDR_REQUIRE_SAMPLES") == "1":
            pytest.fail("no samples")
        pytest.skip("no samples")
    rc = check_cdr.main([str(SAMPLES_PATH)])
    assert rc == 0, f"check_cdr.py {SAMPLES_PATH} exited {rc} (see its FAIL lines above)"


def _hand_camera_info():
    """sensor_msgs/CameraInfo encoded by hand with struct (little-endian XCDR1, alignment
    counted after the 4-byte encapsulation header)."""
    import struct
    b = bytearray()

    def al(n):
        b.extend(b"\0" * ((-len(b)) % n))

    def u32(v):
        al(4)
        b.extend(struct.pack("<I", v))

    def f64(v):
        al(8)
        b.extend(struct.pack("<d", v))

    def string(t):
        e = t.encode()
        u32(len(e) + 1)
        b.extend(e + b"\0")

    d = [0.1, 0.2, 0.3, 0.4, 0.5]
    k = [float(i) for i in range(1, 10)]
    r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    p = [float(i) for i in range(1, 13)]
    u32(7), u32(500), string("camera_color_optical_frame")
    u32(48), u32(64), string("plumb_bob")
    u32(len(d))
    for x in d + k + r + p:
        f64(x)
    for v in (1, 2, 1, 2, 3, 4):
        u32(v)
    b.append(1)
    value = {"header": {"stamp": {"sec": 7, "nanosec": 500}, "frame_id": "camera_color_optical_frame"},
             "height": 48, "width": 64, "distortion_model": "plumb_bob", "d": d, "k": k, "r": r, "p": p,
             "binning_x": 1, "binning_y": 2,
             "roi": {"x_offset": 1, "y_offset": 2, "height": 3, "width": 4, "do_rectify": True}}
    return {"type": "sensor_msgs/msg/CameraInfo", "value": value, "cdr_hex": "00010000" + b.hex()}


def test_checker_on_hand_made_bytes(typestore):
    """The checker accepts known-good bytes and pinpoints a wrong byte (no Rust needed)."""
    hi = {"type": "std_msgs/msg/String", "value": {"data": "hi"}, "cdr_hex": "00 01 00 00 03 00 00 00 68 69 00"}
    assert check_cdr.check_sample(typestore, hi) == (True, "11 bytes")
    ci = _hand_camera_info()
    ok, detail = check_cdr.check_sample(typestore, ci)
    assert ok, detail
    bad = dict(ci, value=dict(ci["value"], binning_y=3))
    ok, detail = check_cdr.check_sample(typestore, bad)
    assert not ok and "offset 360" in detail and "binning_y" in detail, detail
    ok, detail = check_cdr.check_sample(typestore, dict(hi, type="std_msgs/msg/Strin"))
    assert not ok and "no independent definition" in detail, detail
