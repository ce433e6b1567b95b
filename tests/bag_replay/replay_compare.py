"""Outputs of the detector and widest_region on a bag as plain JSON, and their comparison with
the expected outputs stored beside the bag (bags/<name>.expected.json). No DDS here: the
replay test turns the messages it took from the Cyclone peer into these records.

Mask RLE: run lengths of the box-local mono8 mask (non-zero = berry), row-major, starting
with a run of zeros (COCO's uncompressed RLE order, but rows first)."""

import math
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np


@dataclass(frozen=True)
class Tolerances:
    score: float = 0.05  # class score, absolute
    mask_iou: float = 0.90  # minimum IoU of the full-image masks
    pixel: float = 2.0  # widest-region pixel, px (Euclidean)
    point_m: float = 0.005  # widest-region 3D points (camera and base_link), metres
    # A berry whose score lies within `score` of the detector's confidence threshold may
    # appear or vanish on a score change inside the tolerance: that is not a difference.
    confidence: float = 0.5

    def as_dict(self):
        return {"score": self.score, "mask_iou": self.mask_iou, "pixel": self.pixel,
                "point_m": self.point_m, "confidence": self.confidence}


def rle_encode(mask: np.ndarray) -> List[int]:
    flat = (mask.reshape(-1) != 0).astype(np.uint8)
    counts, value, run = [], 0, 0
    for v in flat:
        if v == value:
            run += 1
        else:
            counts.append(run)
            value, run = v, 1
    counts.append(run)
    return counts


def rle_decode(counts: List[int], width: int, height: int) -> np.ndarray:
    if sum(counts) != width * height:
        raise ValueError(f"RLE covers {sum(counts)} pixels, the box has {width * height}")
    flat = np.zeros(width * height, np.uint8)
    pos, value = 0, 0
    for c in counts:
        if value:
            flat[pos:pos + c] = 1
        pos += c
        value ^= 1
    return flat.reshape(height, width)


def stamp_key(stamp) -> str:
    return f"{stamp['sec']}.{stamp['nanosec']:09d}"


def _point(p) -> List[float]:
    return [float(p.x), float(p.y), float(p.z)]


def frame_record(det_array, region_array) -> dict:
    """One frame's detections (with their widest regions, matched by berry_id) as JSON."""
    regions = {r.berry_id: r for r in (region_array.regions if region_array is not None else [])}
    dets = []
    for d in det_array.detections:
        m = np.frombuffer(bytes(d.mask.data), np.uint8).reshape(d.mask.height, d.mask.step)[:, :d.mask.width]
        rec = {
            "id": int(d.id),
            "class_id": int(d.class_id),
            "class_name": d.class_name,
            "score": round(float(d.score), 5),
            "bbox": [int(d.bbox.x_offset), int(d.bbox.y_offset), int(d.bbox.width), int(d.bbox.height)],
            "mask_area": int(d.mask_area),
            "mask_rle": rle_encode(m),
            "centroid": _point(d.centroid) if d.centroid_valid else None,
            "widest": None,
        }
        r = regions.get(d.id)
        if r is not None:
            rec["widest"] = {
                "method": int(r.method),
                "valid": bool(r.valid),
                "invalid_reason": r.invalid_reason,
                "u": round(float(r.u), 3),
                "v": round(float(r.v), 3),
                "point_camera": _point(r.point_camera),
                "point_base": _point(r.point_base.point),
                "base_frame": r.point_base.header.frame_id,
            }
        dets.append(rec)
    s = det_array.header.stamp
    return {
        "stamp": {"sec": int(s.sec), "nanosec": int(s.nanosec)},
        "frame_id": det_array.header.frame_id,
        "image_size": [int(det_array.image_width), int(det_array.image_height)],
        "model_name": det_array.model_name,
        "widest_regions_received": region_array is not None,
        "detections": dets,
    }


def full_mask(rec: dict, size) -> np.ndarray:
    x, y, w, h = rec["bbox"]
    out = np.zeros((size[1], size[0]), bool)
    out[y:y + h, x:x + w] = rle_decode(rec["mask_rle"], w, h) != 0
    return out


def mask_iou(a: dict, b: dict, size) -> float:
    ma, mb = full_mask(a, size), full_mask(b, size)
    union = np.logical_or(ma, mb).sum()
    return float(np.logical_and(ma, mb).sum() / union) if union else 1.0


def describe(rec: dict) -> str:
    x, y, w, h = rec["bbox"]
    return f"{rec['class_name']} {rec['score']:.3f} box ({x}, {y}, {w}x{h})"


def _match(expected: List[dict], got: List[dict], size):
    """Greedy by mask IoU (best pairs first); pairs need some overlap."""
    pairs = []
    for i, e in enumerate(expected):
        for j, g in enumerate(got):
            iou = mask_iou(e, g, size)
            if iou > 0.0:
                pairs.append((iou, i, j))
    pairs.sort(key=lambda p: (-p[0], p[1], p[2]))
    used_e, used_g, matches = set(), set(), []
    for iou, i, j in pairs:
        if i not in used_e and j not in used_g:
            used_e.add(i)
            used_g.add(j)
            matches.append((i, j, iou))
    return sorted(matches), [i for i in range(len(expected)) if i not in used_e], \
        [j for j in range(len(got)) if j not in used_g]


def _near_threshold(rec: dict, tol: Tolerances) -> bool:
    return rec["score"] < tol.confidence + tol.score


def compare_frame(k: int, exp: dict, got: Optional[dict], tol: Tolerances) -> List[str]:
    where = f"frame {k} (stamp {stamp_key(exp['stamp'])})"
    if got is None:
        return [f"{where}: no detections message arrived for this frame"]
    out = []
    if got["model_name"] != exp["model_name"]:
        out.append(f"{where}: model_name expected {exp['model_name']!r}, got {got['model_name']!r}")
    if got["image_size"] != exp["image_size"] or got["frame_id"] != exp["frame_id"]:
        out.append(f"{where}: image {exp['image_size']} in {exp['frame_id']!r} expected, "
                   f"got {got['image_size']} in {got['frame_id']!r}")
    if not got["widest_regions_received"]:
        out.append(f"{where}: no widest-region message arrived for this frame")
    size = exp["image_size"]
    matches, missing, extra = _match(exp["detections"], got["detections"], size)
    for i, j, iou in matches:
        e, g = exp["detections"][i], got["detections"][j]
        who = f"{where}, berry {i} (expected {describe(e)}; got #{j} {describe(g)})"
        if e["class_id"] != g["class_id"] or e["class_name"] != g["class_name"]:
            out.append(f"{who}: class expected {e['class_name']} ({e['class_id']}), got {g['class_name']} ({g['class_id']})")
        if abs(e["score"] - g["score"]) > tol.score:
            out.append(f"{who}: score expected {e['score']:.3f}, got {g['score']:.3f} (tolerance {tol.score})")
        if iou < tol.mask_iou:
            out.append(f"{who}: mask IoU {iou:.3f} < {tol.mask_iou}")
        out.extend(_compare_widest(who, e.get("widest"), g.get("widest"), tol))
    for i in missing:
        e = exp["detections"][i]
        if not _near_threshold(e, tol):
            out.append(f"{where}, berry {i}: expected {describe(e)}, not detected")
    for j in extra:
        g = got["detections"][j]
        if not _near_threshold(g, tol):
            out.append(f"{where}: unexpected detection #{j} {describe(g)}")
    return out


def _compare_widest(who: str, e: Optional[dict], g: Optional[dict], tol: Tolerances) -> List[str]:
    if e is None and g is None:
        return []
    if e is None or g is None:
        return [f"{who}: widest region expected {'none' if e is None else 'one'}, got {'none' if g is None else 'one'}"]
    out = []
    if e["method"] != g["method"]:
        out.append(f"{who}: widest-region method expected {e['method']}, got {g['method']}")
    if e["valid"] != g["valid"]:
        out.append(f"{who}: widest region valid expected {e['valid']} ({e['invalid_reason']!r}), "
                   f"got {g['valid']} ({g['invalid_reason']!r})")
        return out
    px = math.hypot(e["u"] - g["u"], e["v"] - g["v"])
    if px > tol.pixel:
        out.append(f"{who}: widest pixel expected ({e['u']:.1f}, {e['v']:.1f}), got ({g['u']:.1f}, {g['v']:.1f}): "
                   f"{px:.2f} px > {tol.pixel} px")
    if e["valid"]:
        for key, name in (("point_camera", "camera-frame point"), ("point_base", f"{e['base_frame']} point")):
            d = math.dist(e[key], g[key])
            if d > tol.point_m:
                fmt = lambda p: "(" + ", ".join(f"{v:.4f}" for v in p) + ")"  # noqa: E731
                out.append(f"{who}: widest-region {name} expected {fmt(e[key])}, got {fmt(g[key])}: "
                           f"{d * 1000:.1f} mm > {tol.point_m * 1000:.0f} mm")
    return out


def compare(expected: dict, got_frames: Dict[str, dict], tol: Tolerances) -> List[str]:
    """Every difference, one readable line each; empty when the outputs agree."""
    out = []
    exp_keys = {stamp_key(f["stamp"]) for f in expected["frames"]}
    for k, exp in enumerate(expected["frames"]):
        out.extend(compare_frame(k, exp, got_frames.get(stamp_key(exp["stamp"])), tol))
    for key in sorted(set(got_frames) - exp_keys):
        out.append(f"detections for stamp {key}, which is not a frame of the expected outputs")
    return out
