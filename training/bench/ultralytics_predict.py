"""The peer of `perception_eval bench`: the same ONNX detector through ultralytics' own Python
predictor (letterbox, ONNX Runtime, NMS, masks), timed per 640x480 frame after a warm-up.

    .venv-train/bin/python training/bench/ultralytics_predict.py MODEL.onnx IMAGE.png [IMAGE.png ...]

Prints one JSON line: {"ms_per_frame": ..., "fps": ..., "frames": ...}. Needs .venv-train
(ultralytics, onnxruntime); `perception_eval bench --python .venv-train/bin/python` runs it.
"""

import json
import os
import sys
import time

os.environ.setdefault("YOLO_OFFLINE", "1")

import cv2  # noqa: E402
from ultralytics import YOLO  # noqa: E402


def main():
    model_path, images = sys.argv[1], sys.argv[2:]
    frames = [cv2.imread(p, cv2.IMREAD_UNCHANGED) for p in images]
    model = YOLO(model_path, task="segment")
    for f in frames[:2]:
        model.predict(f, imgsz=320, conf=0.5, device="cpu", verbose=False)
    n = 0
    start = time.perf_counter()
    while n < 40:
        for f in frames:
            model.predict(f, imgsz=320, conf=0.5, device="cpu", verbose=False, retina_masks=True)
            n += 1
    per = (time.perf_counter() - start) / n
    print(json.dumps({"ms_per_frame": per * 1e3, "fps": 1.0 / per, "frames": n}))


if __name__ == "__main__":
    main()
