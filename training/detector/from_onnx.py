"""A trainable ultralytics checkpoint from a committed ONNX detector, so a model can be fine-tuned
without its original `.pt` (which is not committed; only the ONNX graphs ship).

    .venv-train/bin/python training/detector/from_onnx.py models/detector/strawberry_rgbd.onnx \
        --calibrate data/seg_dr --out data/det_init/strawberry_rgbd_from_onnx.pt
    # the RGB model of the same weights: the depth input dropped, B, G, R reordered to R, G, B
    .venv-train/bin/python training/detector/from_onnx.py models/detector/strawberry_rgbd.onnx \
        --channels 3 --calibrate data/seg_dr --out data/det_init/strawberry_rgb_from_rgbd.pt

ultralytics exports with each convolution's batch norm folded into it (y = W'x + b'). Training
needs the batch norm back, and in training mode a batch norm normalises with the batch's own
statistics, so setting it to the identity would change what the network computes. Instead each
batch norm is set from the folded layer's output statistics on calibration images (mean m and
variance v of W'x per channel): running mean m, running variance v, weight sqrt(v + eps), bias
m + b'. In eval mode that is exactly W'x + b'; in training mode, on batches like the calibration
images, nearly so. `--check` compares the rebuilt model's raw outputs with ONNX Runtime's.
"""

import argparse
import os
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import onnx  # noqa: E402
import torch  # noqa: E402
from onnx import numpy_helper  # noqa: E402
from ultralytics.nn.modules import Conv  # noqa: E402
from ultralytics.nn.tasks import SegmentationModel  # noqa: E402


def letterbox(img: np.ndarray, size: int) -> np.ndarray:
    """The 640x480 frame into size x size with bands of 114 (what training and the stack do)."""
    h, w = img.shape[:2]
    s = size / max(h, w)
    nh, nw = round(h * s), round(w * s)
    out = np.full((size, size, img.shape[2]), 114, dtype=np.uint8)
    top, left = (size - nh) // 2, (size - nw) // 2
    out[top:top + nh, left:left + nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)
    return out


def calibration_batch(export: Path, channels: int, size: int, n: int) -> torch.Tensor:
    """n training images of an export as the network sees them: RGB for 3 channels, B, G, R, D for 4."""
    folder = export / "train" / ("images" if channels == 3 else "images_rgbd")
    files = sorted(folder.glob("*.png"))[:n]
    if not files:
        raise SystemExit(f"no calibration images in {folder}")
    batch = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if channels == 3:
            img = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2RGB)
        batch.append(letterbox(img, size).transpose(2, 0, 1))
    return torch.from_numpy(np.stack(batch)).float() / 255.0


def first_tensor(out):
    """The model's first output tensor (the head's decoded boxes, scores and mask coefficients)."""
    while not isinstance(out, torch.Tensor):
        out = out[0] if isinstance(out, (list, tuple)) else next(iter(out.values()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("onnx", type=Path)
    ap.add_argument("--channels", type=int, choices=(3, 4), help="default: the ONNX model's")
    ap.add_argument("--arch", default="yolo11n-seg.yaml")
    ap.add_argument("--calibrate", type=Path, required=True, help="a sim_export folder (its train images)")
    ap.add_argument("--images", type=int, default=64, help="calibration images")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--check", action="store_true", help="compare with ONNX Runtime (same channels only)")
    args = ap.parse_args()

    graph = onnx.load(str(args.onnx))
    meta = {p.key: p.value for p in graph.metadata_props}
    source_channels = int(meta.get("channels", "3"))
    channels = args.channels or source_channels
    size = int(eval(meta.get("imgsz", "[320, 320]"))[0])
    names = eval(meta["names"])
    weights = {i.name: torch.from_numpy(numpy_helper.to_array(i).copy()) for i in graph.graph.initializer}

    model = SegmentationModel(args.arch, ch=channels, nc=len(names), verbose=False)
    model.names = names
    state = model.state_dict()
    for key in state:
        if key.endswith(("running_mean", "running_var", "num_batches_tracked")) or ".bn." in key:
            continue
        source = weights.get(key)
        if source is None:
            raise SystemExit(f"{key} is not in {args.onnx}: not a {args.arch} export?")
        if key == "model.0.conv.weight" and channels != source_channels:
            # B, G, R, D -> R, G, B: the depth filter goes, the colour filters swap.
            if (source_channels, channels) != (4, 3):
                raise SystemExit(f"cannot turn {source_channels} input channels into {channels}")
            source = source[:, [2, 1, 0]]
        if source.shape != state[key].shape:
            raise SystemExit(f"{key}: {tuple(source.shape)} in the ONNX, {tuple(state[key].shape)} in {args.arch}")
        state[key] = source
    model.load_state_dict(state)

    # Batch norms as the identity plus the folded bias first (eval mode then equals the ONNX),
    # then, from one eval pass over the calibration images, each layer's own statistics.
    convs = [(n, m) for n, m in model.named_modules() if isinstance(m, Conv) and hasattr(m, "bn")]
    for name, m in convs:
        m.bn.running_mean.zero_()
        m.bn.running_var.fill_(1.0 - m.bn.eps)
        m.bn.weight.data.fill_(1.0)
        m.bn.bias.data.copy_(weights[f"{name}.conv.bias"])
    stats = {}

    def hook(name):
        def record(_module, _inputs, output):
            x = output.detach().double()
            stats[name] = (x.mean(dim=(0, 2, 3)), x.var(dim=(0, 2, 3), unbiased=False))
        return record

    handles = [m.conv.register_forward_hook(hook(name)) for name, m in convs]
    batch = calibration_batch(args.calibrate, channels, size, args.images)
    model.eval()
    with torch.no_grad():
        reference = model(batch)
    for h in handles:
        h.remove()
    for name, m in convs:
        mean, var = stats[name]
        m.bn.running_mean.copy_(mean.float())
        m.bn.running_var.copy_(var.float())
        m.bn.weight.data.copy_((var + m.bn.eps).sqrt().float())
        m.bn.bias.data.add_(mean.float())
    with torch.no_grad():
        after = model(batch)
    reference = first_tensor(reference)
    drift = (first_tensor(after) - reference).abs().max().item()
    print(f"eval-mode output after calibration differs by {drift:.2e} (outputs up to {reference.abs().max():.1f})")
    if args.check and channels == source_channels:
        import onnxruntime as ort
        session = ort.InferenceSession(str(args.onnx), providers=["CPUExecutionProvider"])
        ours = reference[:1].numpy()
        theirs = session.run(None, {session.get_inputs()[0].name: batch[:1].numpy()})[0]
        print(f"against ONNX Runtime: max abs difference {np.abs(ours - theirs).max():.2e} "
              f"(outputs up to {np.abs(theirs).max():.1f})")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    model.args = {"imgsz": size, "task": "segment"}
    model.task = "segment"
    torch.save({"model": model.float(), "ema": None, "epoch": -1, "optimizer": None,
                "train_args": {"imgsz": size, "task": "segment", "channels": channels},
                "source": str(args.onnx)}, args.out)
    print(f"{args.out}: {channels}-channel {args.arch} from {args.onnx} ({len(convs)} batch norms calibrated "
          f"on {len(batch)} images of {args.calibrate})")


if __name__ == "__main__":
    main()
