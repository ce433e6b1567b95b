"""The replay comparison on its own (no DDS): a change of class, score, mask, widest pixel or
3D point beyond the tolerances is reported with its frame and berry; changes inside them,
and berries at the confidence threshold, are not."""

import copy
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from replay_compare import Tolerances, compare, rle_decode, rle_encode, stamp_key  # noqa: E402

TOL = Tolerances()


def disc(cx, cy, r, w, h):
    yy, xx = np.mgrid[0:h, 0:w]
    return ((xx - cx) ** 2 + (yy - cy) ** 2 <= r * r).astype(np.uint8)


def detection(i, x, y, r, cls="ripe", score=0.9):
    w = h = 2 * r + 1
    return {
        "id": i, "class_id": {"ripe": 0, "unripe": 1, "affected": 2}[cls], "class_name": cls,
        "score": score, "bbox": [x, y, w, h], "mask_area": int(disc(r, r, r, w, h).sum()),
        "mask_rle": rle_encode(disc(r, r, r, w, h)), "centroid": [0.0, 0.0, 0.25],
        "widest": {"method": 1, "valid": True, "invalid_reason": "", "u": x + r, "v": y + r,
                   "point_camera": [0.01, 0.02, 0.25], "point_base": [0.5, 0.1, 1.3], "base_frame": "base_link"},
    }


def doc():
    frames = []
    for k in range(2):
        frames.append({
            "stamp": {"sec": 100, "nanosec": k * 33_333_333}, "frame_id": "camera_color_optical_frame",
            "image_size": [640, 480], "model_name": "m", "widest_regions_received": True,
            "detections": [detection(0, 100, 100, 30), detection(1, 300, 200, 20, "unripe", 0.8)],
        })
    return {"frames": frames}


def got_of(d):
    return {stamp_key(f["stamp"]): f for f in copy.deepcopy(d["frames"])}


def test_rle_round_trip():
    m = disc(5, 4, 3, 11, 9)
    m[0, 0] = 1
    assert (rle_decode(rle_encode(m), 11, 9) == m).all()
    assert rle_encode(np.zeros((2, 2), np.uint8)) == [4]
    with pytest.raises(ValueError):
        rle_decode([3], 2, 2)


def test_identical_outputs_agree_and_order_does_not_matter():
    d = doc()
    got = got_of(d)
    for f in got.values():
        f["detections"].reverse()
        for i, x in enumerate(f["detections"]):
            x["id"] = i
    assert compare(d, got, TOL) == []


def test_changes_inside_the_tolerances_pass():
    d = doc()
    got = got_of(d)
    f = got[stamp_key(d["frames"][1]["stamp"])]
    x = f["detections"][0]
    x["score"] += 0.04
    x["widest"]["u"] += 1.2
    x["widest"]["v"] -= 1.2
    x["widest"]["point_camera"][2] += 0.004
    assert compare(d, got, TOL) == []


@pytest.mark.parametrize("change, message", [
    (lambda x: x.update(class_id=2, class_name="affected"), "class expected ripe (0), got affected (2)"),
    (lambda x: x.update(score=0.8), "score expected 0.900, got 0.800"),
    (lambda x: x.update(bbox=[x["bbox"][0] + 8] + x["bbox"][1:]), "mask IoU"),
    (lambda x: x["widest"].update(u=x["widest"]["u"] + 3), "px > 2.0 px"),
    (lambda x: x["widest"]["point_base"].__setitem__(0, 0.507), "base_link point expected (0.5000, 0.1000, 1.3000)"),
    (lambda x: x["widest"].update(valid=False, invalid_reason="no depth"), "valid expected True"),
])
def test_a_change_names_frame_and_berry(change, message):
    d = doc()
    got = got_of(d)
    change(got[stamp_key(d["frames"][1]["stamp"])]["detections"][0])
    diffs = compare(d, got, TOL)
    assert len(diffs) == 1, diffs
    assert diffs[0].startswith("frame 1 (stamp 100.033333333), berry 0 (expected ripe 0.900 box (100, 100, 61x61)"), diffs
    assert message in diffs[0], diffs


def test_missing_extra_and_threshold_berries():
    d = doc()
    got = got_of(d)
    f0 = got[stamp_key(d["frames"][0]["stamp"])]
    del f0["detections"][1]
    f0["detections"].append(detection(1, 500, 50, 10, "ripe", 0.95))
    diffs = compare(d, got, TOL)
    assert any("berry 1: expected unripe 0.800 box (300, 200, 41x41), not detected" in x for x in diffs), diffs
    assert any("unexpected detection #1 ripe 0.950" in x for x in diffs), diffs
    # Scores within the tolerance of the threshold may come and go.
    d2 = doc()
    d2["frames"][0]["detections"][1]["score"] = 0.53
    got2 = got_of(d2)
    del got2[stamp_key(d2["frames"][0]["stamp"])]["detections"][1]
    got2[stamp_key(d2["frames"][0]["stamp"])]["detections"].append(detection(1, 500, 50, 10, "ripe", 0.52))
    assert compare(d2, got2, TOL) == []


def test_missing_frames_and_widest_regions():
    d = doc()
    got = got_of(d)
    got.pop(stamp_key(d["frames"][0]["stamp"]))
    got[stamp_key(d["frames"][1]["stamp"])]["widest_regions_received"] = False
    diffs = compare(d, got, TOL)
    assert "frame 0 (stamp 100.000000000): no detections message arrived for this frame" in diffs
    assert "frame 1 (stamp 100.033333333): no widest-region message arrived for this frame" in diffs


def test_committed_expected_outputs_are_well_formed():
    bags = HERE.parents[1] / "bags"
    files = sorted(bags.glob("*.expected.json"))
    if not files:
        if os.environ.get("BAG_REPLAY_REQUIRE") == "1":
            pytest.fail("no expected outputs in bags/")
        pytest.skip("no expected outputs yet")
    for p in files:
        e = json.loads(p.read_text())
        assert (bags / e["bag"] / "metadata.yaml").exists(), p
        assert e["frames"], p
        for f in e["frames"]:
            for x in f["detections"]:
                _, _, w, h = x["bbox"]
                assert rle_decode(x["mask_rle"], w, h).sum() == x["mask_area"], (p, x["id"])
        # Compared with itself it agrees: the comparison reads every field it writes.
        assert compare(e, {stamp_key(f["stamp"]): f for f in e["frames"]}, TOL) == [], p
