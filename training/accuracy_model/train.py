"""Accuracy estimation model (thesis §4.6.3): view image + displacement -> sensor accuracy.

Trains on the simulator's grid-scan data set (`sim_export --grid`, thesis Algorithms 1-2) and
exports an ONNX graph whose outputs are the accuracy AND its exact gradient with respect to the
displacement input. The displacement branch and the fusion head are small tanh MLPs whose
backward pass is written out by hand in `forward_with_gradient`, so the gradient is ordinary
graph ops (MatMul, Mul) that ONNX Runtime runs in the same call; it is checked against autograd
here and against finite differences in Rust (packages/servoing/tests/onnx_model.rs).

    .venv-train/bin/python training/accuracy_model/train.py \
        --data data/accuracy/set1/grid --out models/accuracy

Graph contract: inputs `image` f32 [1, C, 96, 96] (RGB 0-1, and with `--channels 4` the aligned
depth as a fourth channel, see DEPTH_*) and `displacement` f32 [N, 2] (cm, camera optical x
right / y down); outputs `accuracy` [N] and `gradient` [N, 2] (per cm).

    .venv-train/bin/python training/accuracy_model/train.py --channels 4 \
        --data data/accuracy/set4/grid --out models/accuracy
"""

import argparse
import json
import math
import os
import random
import time
from collections import defaultdict

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

MASK64 = (1 << 64) - 1
SIDE = 96
# Displacements enter the MLP as cm / D_SCALE (keeps tanh inputs in range for ±4 cm).
D_SCALE = 2.0
# Depth channel: z-depth around the camera's distance to the widest region (rho = 28 cm),
# ((clamp((z - 0.28) / 0.05, -1, 1) + 1) / 2) quantised to 1/255; no return reads as far (1).
# The Rust side (servoing::View) encodes it the same way.
DEPTH_CENTRE_M = 0.28
DEPTH_HALF_RANGE_M = 0.05


def depth_channel(mm: np.ndarray) -> np.ndarray:
    z = mm.astype(np.float64) / 1000.0  # float64, as the Rust side computes it
    c = np.clip((z - DEPTH_CENTRE_M) / DEPTH_HALF_RANGE_M, -1.0, 1.0)
    c[mm == 0] = 1.0
    return np.round((c + 1.0) / 2.0 * 255.0).astype(np.uint8)


def split_of(world_seed: int, berry: int) -> int:
    """The exporter's split (sim::gridscan::split_of): 0 train, 1 val, 2 test, by berry."""
    h = ((world_seed * 0x9E3779B97F4A7C15) & MASK64) ^ ((berry * 0xC2B2AE3D27D4EB4F) & MASK64)
    r = (h >> 32) % 10
    return 1 if r == 8 else 2 if r == 9 else 0


class AccuracyNet(nn.Module):
    def __init__(self, channels=3, feat=64, dh=32, fh=64, fh2=32):
        super().__init__()
        # Image branch: the crop at half resolution (0.9 mm per pixel at rho) through four
        # stride-2 convolutions; flattened, not pooled, so where things sit in the view counts.
        self.cnn = nn.Sequential(
            nn.AvgPool2d(2),
            nn.Conv2d(channels, 16, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(16, 32, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, 2, 1), nn.ReLU(),
            nn.Flatten(),
            nn.Linear(64 * 3 * 3, feat), nn.ReLU(),
        )
        # Displacement branch and fusion head: tanh layers (smooth, so the gradient is too).
        self.d1 = nn.Linear(2, dh)
        self.d2 = nn.Linear(dh, dh)
        self.fa = nn.Linear(feat, fh)  # image features into the fusion layer
        self.fb = nn.Linear(dh, fh, bias=False)  # displacement features into it
        self.f2 = nn.Linear(fh, fh2)
        self.out = nn.Linear(fh2, 1)

    def features(self, image):
        return self.cnn(image)

    def head(self, f, d):
        h1 = torch.tanh(self.d1(d / D_SCALE))
        h2 = torch.tanh(self.d2(h1))
        u1 = torch.tanh(self.fa(f) + self.fb(h2))
        u2 = torch.tanh(self.f2(u1))
        acc = torch.sigmoid(self.out(u2)).squeeze(-1)
        return acc, (h1, h2, u1, u2)

    def forward(self, image, d):
        return self.head(self.features(image), d)[0]

    def forward_with_gradient(self, image, d):
        """accuracy [N] and d accuracy / d d [N, 2] by explicit backpropagation."""
        f = self.features(image)
        f = f.expand(d.shape[0], -1)  # one image, N displacements (no-op when batches match)
        acc, (h1, h2, u1, u2) = self.head(f, d)
        g = (acc * (1 - acc)).unsqueeze(-1) * self.out.weight  # d acc / d u2   [N, fh2]
        g = (g * (1 - u2 * u2)) @ self.f2.weight  # d / d u1              [N, fh]
        g = (g * (1 - u1 * u1)) @ self.fb.weight  # d / d h2              [N, dh]
        g = (g * (1 - h2 * h2)) @ self.d2.weight  # d / d h1              [N, dh]
        g = (g * (1 - h1 * h1)) @ self.d1.weight  # d / d (d / D_SCALE)   [N, 2]
        return acc, g / D_SCALE


class Export(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image, displacement):
        return self.net.forward_with_gradient(image, displacement)


def load(folders, channels=3):
    """Grid-scan folders of one or more exports (their worlds must differ), image paths joined."""
    positions = []
    for data in folders:
        for line in open(os.path.join(data, "positions.jsonl")):
            p = json.loads(line)
            p["image"] = os.path.join(data, p["image"])
            if p.get("depth_image"):
                p["depth_image"] = os.path.join(data, p["depth_image"])
            elif channels == 4:
                raise SystemExit(f"{data}: positions without depth_image (export again: the RGB-D model needs depth crops)")
            positions.append(p)
    t = time.time()
    images = np.zeros((len(positions), SIDE, SIDE, channels), np.uint8)
    for i, p in enumerate(positions):
        images[i, :, :, :3] = np.asarray(Image.open(p["image"]).convert("RGB"))
        if channels == 4:
            images[i, :, :, 3] = depth_channel(np.asarray(Image.open(p["depth_image"])))
    print(f"{len(positions)} positions, images loaded in {time.time() - t:.0f} s")
    berries = defaultdict(list)
    for i, p in enumerate(positions):
        berries[(p["world_seed"], p["berry"])].append(i)
    xy = np.array([[p["dx"], p["dy"]] for p in positions]) * 100.0  # cm
    acc = np.array([p["accuracy"] for p in positions], np.float32)
    split = {k: split_of(*k) for k in berries}
    return positions, images, berries, xy, acc, split


def draw_pairs(keys, berries, xy, rng, n, near_fraction=0.5, self_fraction=0.1, near=0.5):
    """Pairs (i, j) of one berry: a share within `near` cm (Algorithm 2), a share of i with
    itself (zero displacement predicts the current accuracy, thesis Fig. 6.4), the rest any
    two positions of the berry (the GBS grid asks about displacements of several cm)."""
    out = np.zeros((n, 2), np.int64)
    close = {}
    for k in keys:
        idx = np.array(berries[k])
        p = xy[idx]
        dist = np.linalg.norm(p[:, None] - p[None], axis=-1)
        close[k] = (idx, dist)
    for m in range(n):
        idx, dist = close[keys[rng.integers(len(keys))]]
        a = rng.integers(len(idx))
        r = rng.random()
        if r < self_fraction:
            b = a
        elif r < self_fraction + near_fraction:
            cand = np.nonzero((dist[a] < near) & (np.arange(len(idx)) != a))[0]
            b = cand[rng.integers(len(cand))] if len(cand) else a
        else:
            b = rng.integers(len(idx))
        out[m] = (idx[a], idx[b])
    return out


def batches(pairs, images, xy, acc, bs, shuffle, rng):
    order = rng.permutation(len(pairs)) if shuffle else np.arange(len(pairs))
    for s in range(0, len(order), bs):
        p = pairs[order[s : s + bs]]
        img = torch.from_numpy(images[p[:, 0]]).permute(0, 3, 1, 2).float() / 255.0
        d = torch.from_numpy((xy[p[:, 1]] - xy[p[:, 0]]).astype(np.float32))
        y = torch.from_numpy(acc[p[:, 1]])
        yield img, d, y


def rmse(net, pairs, images, xy, acc, rng):
    net.eval()
    se, n = 0.0, 0
    with torch.no_grad():
        for img, d, y in batches(pairs, images, xy, acc, 512, False, rng):
            se += float(((net(img, d) - y) ** 2).sum())
            n += len(y)
    net.train()
    return math.sqrt(se / max(n, 1))


def save_with_metadata(model, path, meta):
    """Write the ONNX `model` to `path` with `meta` (str -> str) as its metadata, which the Rust
    side reads back (units, axes, data, test figures)."""
    import onnx

    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.save(model, path)


def exporter_test_pairs(folders, positions):
    """The exporters' own Algorithm-2 test pairs (pairs_test.jsonl), as position indices."""
    by_image = {p["image"]: i for i, p in enumerate(positions)}
    by_key = defaultdict(dict)
    for i, p in enumerate(positions):
        by_key[(p["world_seed"], p["berry"])][(round(p["dx"] * 1e6), round(p["dy"] * 1e6))] = i
    out = []
    lines = [(data, line) for data in folders for line in open(os.path.join(data, "pairs_test.jsonl"))]
    for data, line in lines:
        q = json.loads(line)
        i = by_image[os.path.join(data, q["image1"])]
        p = positions[i]
        target = (round((p["dx"] + q["dx"]) * 1e6), round((p["dy"] + q["dy"]) * 1e6))
        cand = by_key[(q["world_seed"], q["berry"])]
        # The displacement is a float difference: match the second position to a micrometre.
        j = min(cand.items(), key=lambda kv: abs(kv[0][0] - target[0]) + abs(kv[0][1] - target[1]))[1]
        out.append((i, j))
    return np.array(out, np.int64)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, nargs="+", help="grid-scan folders (positions.jsonl, images/)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--pairs-per-epoch", type=int, default=24000)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--channels", type=int, choices=(3, 4), default=3, help="4: RGB + aligned depth")
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    random.seed(args.seed)
    started = time.time()

    positions, images, berries, xy, acc, split = load(args.data, args.channels)
    keys = [sorted(k for k in berries if split[k] == s) for s in range(3)]
    print(f"berries train/val/test: {[len(k) for k in keys]}")
    # Fixed held-out sets: Algorithm 2 (|d| < 0.5 cm) as the thesis evaluates, and the mixed
    # distribution the model trains on.
    val_near = draw_pairs(keys[1], berries, xy, np.random.default_rng(1), 4000, 1.0, 0.0)
    test_near = draw_pairs(keys[2], berries, xy, np.random.default_rng(2), 4000, 1.0, 0.0)
    test_mixed = draw_pairs(keys[2], berries, xy, np.random.default_rng(3), 4000)
    test_exporter = exporter_test_pairs(args.data, positions)

    net = AccuracyNet(args.channels)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    steps = args.epochs * math.ceil(args.pairs_per_epoch / args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps)
    best, best_state = float("inf"), None
    for epoch in range(args.epochs):
        t = time.time()
        train_pairs = draw_pairs(keys[0], berries, xy, rng, args.pairs_per_epoch)
        total, n = 0.0, 0
        for img, d, y in batches(train_pairs, images, xy, acc, args.batch, True, rng):
            # Light photometric jitter: the sun and the camera's exposure vary.
            img = img.clone()
            img[:, :3] = (img[:, :3] * (0.85 + 0.3 * torch.rand(len(img), 1, 1, 1))).clamp(0, 1)
            if args.channels == 4:
                # The D435's depth noise at 28 cm is a millimetre or two (thesis Table 5.1).
                img[:, 3] = (img[:, 3] + 0.015 * torch.randn_like(img[:, 3])).clamp(0, 1)
            loss = F.mse_loss(net(img, d), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss) * len(y)
            n += len(y)
        v = rmse(net, val_near, images, xy, acc, rng)
        if v < best:
            best, best_state = v, {k: x.clone() for k, x in net.state_dict().items()}
        print(f"epoch {epoch + 1}/{args.epochs}: train rmse {math.sqrt(total / n):.4f}, val rmse (<0.5 cm) {v:.4f}, {time.time() - t:.0f} s", flush=True)
    net.load_state_dict(best_state)
    net.eval()

    metrics = {
        "val_rmse_near": rmse(net, val_near, images, xy, acc, rng),
        "test_rmse_near": rmse(net, test_near, images, xy, acc, rng),
        "test_rmse_mixed": rmse(net, test_mixed, images, xy, acc, rng),
        "test_rmse_exporter_pairs": rmse(net, test_exporter, images, xy, acc, rng) if len(test_exporter) else None,
        "test_pairs_exporter": int(len(test_exporter)),
        "test_accuracy_std": float(acc[test_near[:, 1]].std()),
    }
    print(json.dumps(metrics, indent=1))

    # The hand-written gradient against autograd on held-out views.
    img = torch.from_numpy(images[test_near[:8, 0]]).permute(0, 3, 1, 2).float() / 255.0
    d = torch.from_numpy(rng.uniform(-3, 3, (8, 2)).astype(np.float32)).requires_grad_(True)
    a, g = net.forward_with_gradient(img, d)
    (ga,) = torch.autograd.grad(a.sum(), d)
    gerr = float((g - ga).abs().max())
    print(f"manual vs autograd gradient: max abs diff {gerr:.2e}")
    assert gerr < 1e-5, gerr

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "accuracy.onnx")
    export = Export(net).eval()
    ex_img = torch.zeros(1, args.channels, SIDE, SIDE)
    ex_d = torch.zeros(5, 2)
    torch.onnx.export(
        export, (ex_img, ex_d), path, dynamo=False, opset_version=17,
        input_names=["image", "displacement"], output_names=["accuracy", "gradient"],
        dynamic_axes={"displacement": {0: "n"}, "accuracy": {0: "n"}, "gradient": {0: "n"}},
    )
    import onnx
    import onnxruntime as ort

    model = onnx.load(path)
    n_worlds = len({p["world_seed"] for p in positions})
    meta = {
        "displacement_unit": "cm",
        "displacement_axes": "camera optical x right, y down",
        "view_side": str(SIDE),
        "image": "RGB float 0-1, NCHW, batch 1" if args.channels == 3 else
                 f"R, G, B, depth float 0-1, NCHW, batch 1; depth = (clamp((z_m - {DEPTH_CENTRE_M}) / {DEPTH_HALF_RANGE_M}, -1, 1) + 1) / 2 quantised to 1/255, no return = 1",
        "channels": str(args.channels),
        "outputs": "accuracy [N]; gradient [N,2] = d accuracy / d displacement (per cm), analytic",
        "train_seed": str(args.seed),
        "data": f"{len(positions)} grid positions, {sum(len(k) for k in keys)} berries, {n_worlds} worlds",
        "test_rmse": f"{metrics['test_rmse_near']:.4f}",
    }
    save_with_metadata(model, path, meta)

    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    with torch.no_grad():
        img1 = img[:1]
        dd = torch.from_numpy(rng.uniform(-3, 3, (7, 2)).astype(np.float32))
        ta, tg = net.forward_with_gradient(img1, dd)
    oa, og = sess.run(None, {"image": img1.numpy(), "displacement": dd.numpy()})
    oerr = max(float(np.abs(oa - ta.numpy()).max()), float(np.abs(og - tg.numpy()).max()))
    print(f"onnxruntime vs torch: max abs diff {oerr:.2e}")
    assert oerr < 1e-4, oerr

    summary = {
        "args": vars(args),
        "positions": len(positions),
        "worlds": n_worlds,
        "berries": [len(k) for k in keys],
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "metrics": metrics,
        "gradient_check": {"manual_vs_autograd": gerr, "onnxruntime_vs_torch": oerr},
        "train_seconds": round(time.time() - started),
        "torch": torch.__version__,
        "onnx_bytes": os.path.getsize(path),
    }
    with open(os.path.join(args.out, "training.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
