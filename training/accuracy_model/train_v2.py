"""Accuracy model v2: a residual image trunk, an ensemble of heads (uncertainty), 3D
displacements (dx, dy, dz: 3D NGVS, thesis §8.2) and a within-berry ranking loss.

Data: a grid-scan export split by world (`sim_export --grid --vary --distance-jitter 0.02`,
`sim::gridscan::split_of_world`); every choice (epochs, ranking weight) is made on the
validation worlds, the test worlds are reported once, at the end.

    .venv-train/bin/python training/accuracy_model/train_v2.py \
        --data data/accuracy/v2/grid --out data/accuracy/run_v2

Graph contract: inputs `image` f32 [1, C, 96, 96] (as v1) and `displacement` f32 [N, 3]
(cm, camera optical x right / y down / z forward; z > 0 moves the camera toward the
berry); outputs `accuracy` [N] (the heads' mean), `gradient` [N, 3] (its exact derivative
per cm), `heads` [N, H] and `head_gradients` [N, H, 3] (each head's own, for the
uncertainty: their spread). The heads' backward pass is written out as matrix products, as
in v1, so the gradients are ordinary graph ops.

Training pairs are drawn as one image and K displacements of the same berry (the image
trunk runs once for K pairs, which is what makes the bigger trunk affordable on a CPU).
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

from train import DEPTH_CENTRE_M, DEPTH_HALF_RANGE_M, SIDE, Export, depth_channel, save_with_metadata

MASK64 = (1 << 64) - 1
D_SCALE = 2.0


def split_of_world(world_seed: int) -> int:
    """sim::gridscan::split_of_world: 0 train, 1 val, 2 test (80 / 10 / 10 by world)."""
    h = (world_seed * 0x9E3779B97F4A7C15) & MASK64
    r = (h >> 32) % 10
    return 1 if r == 8 else 2 if r == 9 else 0


class Res(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.a = nn.Conv2d(c, c, 3, 1, 1)
        self.b = nn.Conv2d(c, c, 3, 1, 1)

    def forward(self, x):
        return F.relu(x + self.b(F.relu(self.a(x))))


class Head(nn.Module):
    """Displacement MLP and fusion of one ensemble member (tanh: smooth, exact gradient)."""

    def __init__(self, feat, dims, dh=32, fh=64, fh2=32):
        super().__init__()
        self.d1 = nn.Linear(dims, dh)
        self.d2 = nn.Linear(dh, dh)
        self.fa = nn.Linear(feat, fh)
        self.fb = nn.Linear(dh, fh, bias=False)
        self.f2 = nn.Linear(fh, fh2)
        self.out = nn.Linear(fh2, 1)

    def forward(self, f, d, with_gradient=False):
        h1 = torch.tanh(self.d1(d / D_SCALE))
        h2 = torch.tanh(self.d2(h1))
        u1 = torch.tanh(self.fa(f) + self.fb(h2))
        u2 = torch.tanh(self.f2(u1))
        acc = torch.sigmoid(self.out(u2)).squeeze(-1)
        if not with_gradient:
            return acc
        g = (acc * (1 - acc)).unsqueeze(-1) * self.out.weight
        g = (g * (1 - u2 * u2)) @ self.f2.weight
        g = (g * (1 - u1 * u1)) @ self.fb.weight
        g = (g * (1 - h2 * h2)) @ self.d2.weight
        g = (g * (1 - h1 * h1)) @ self.d1.weight
        return acc, g / D_SCALE


class AccuracyNetV2(nn.Module):
    def __init__(self, channels=3, dims=3, heads=5, width=(24, 48, 64, 96), feat=128):
        super().__init__()
        w = width
        self.trunk = nn.Sequential(
            nn.Conv2d(channels, w[0], 3, 2, 1), nn.ReLU(),  # 48
            nn.Conv2d(w[0], w[1], 3, 2, 1), nn.ReLU(),  # 24
            Res(w[1]),
            nn.Conv2d(w[1], w[2], 3, 2, 1), nn.ReLU(),  # 12
            Res(w[2]),
            nn.Conv2d(w[2], w[3], 3, 2, 1), nn.ReLU(),  # 6
            Res(w[3]),
            nn.Flatten(),
            nn.Linear(w[3] * 6 * 6, feat), nn.ReLU(),
        )
        self.heads = nn.ModuleList(Head(feat, dims) for _ in range(heads))
        self.dims = dims

    def features(self, image):
        return self.trunk(image)

    def all_heads(self, f, d):
        """[N, H] accuracies for features f [N, F] and displacements d [N, dims]."""
        return torch.stack([h(f, d) for h in self.heads], -1)

    def forward_with_gradient(self, image, d):
        f = self.features(image).expand(d.shape[0], -1)
        accs, grads = zip(*(h(f, d, True) for h in self.heads))
        heads = torch.stack(accs, -1)  # [N, H]
        head_gradients = torch.stack(grads, 1)  # [N, H, dims]
        return heads.mean(-1), head_gradients.mean(1), heads, head_gradients


def load(folder, channels):
    positions = [json.loads(line) for line in open(os.path.join(folder, "positions.jsonl"))]
    t = time.time()
    images = np.zeros((len(positions), SIDE, SIDE, channels), np.uint8)
    for i, p in enumerate(positions):
        images[i, :, :, :3] = np.asarray(Image.open(os.path.join(folder, p["image"])).convert("RGB"))
        if channels == 4:
            images[i, :, :, 3] = depth_channel(np.asarray(Image.open(os.path.join(folder, p["depth_image"]))))
        if i % 20000 == 0:
            print(f"  {i}/{len(positions)} images", flush=True)
    print(f"{len(positions)} positions, images loaded in {time.time() - t:.0f} s", flush=True)
    berries = defaultdict(list)
    for i, p in enumerate(positions):
        berries[(p["world_seed"], p["berry"])].append(i)
    xyz = np.array([[p["dx"], p["dy"], p.get("dz", 0.0)] for p in positions], np.float64) * 100.0
    acc = np.array([p["accuracy"] for p in positions], np.float32)
    return positions, images, dict(berries), xyz, acc


def draw(keys, berries, xyz, rng, n_images, k, near=0.5, near_fraction=0.5):
    """n_images anchor positions, each with k targets of the same berry: the first is the
    anchor itself (d = 0), then a share within `near` cm in the plane (Algorithm 2), the
    rest any position of the berry."""
    anchors = np.zeros(n_images, np.int64)
    targets = np.zeros((n_images, k), np.int64)
    for m in range(n_images):
        idx = np.asarray(berries[keys[rng.integers(len(keys))]])
        a = rng.integers(len(idx))
        anchors[m] = idx[a]
        plane = np.linalg.norm(xyz[idx, :2] - xyz[idx[a], :2], axis=-1)
        close = np.nonzero(plane < near)[0]
        targets[m, 0] = idx[a]
        for j in range(1, k):
            if rng.random() < near_fraction and len(close):
                targets[m, j] = idx[close[rng.integers(len(close))]]
            else:
                targets[m, j] = idx[rng.integers(len(idx))]
    return anchors, targets


def to_tensor(images, idx):
    return torch.from_numpy(images[idx]).permute(0, 3, 1, 2).float() / 255.0


def predict(net, images, xyz, anchors, targets, bs=128):
    """[M, K] mean and [M, K] std over heads for anchors [M] and targets [M, K]."""
    net.eval()
    means, stds = [], []
    with torch.no_grad():
        for s in range(0, len(anchors), bs):
            a, t = anchors[s : s + bs], targets[s : s + bs]
            f = net.features(to_tensor(images, a))  # [B, F]
            k = t.shape[1]
            d = torch.from_numpy((xyz[t] - xyz[a][:, None]).astype(np.float32)).reshape(-1, net.dims)
            h = net.all_heads(f.repeat_interleave(k, 0), d).reshape(len(a), k, -1)
            means.append(h.mean(-1))
            stds.append(h.std(-1))
    net.train()
    return torch.cat(means).numpy(), torch.cat(stds).numpy()


def spearman(a, b):
    if len(a) < 3:
        return float("nan")
    ra = np.argsort(np.argsort(a)).astype(np.float64)
    rb = np.argsort(np.argsort(b)).astype(np.float64)
    ra -= ra.mean()
    rb -= rb.mean()
    den = math.sqrt((ra * ra).sum() * (rb * rb).sum())
    return float((ra * rb).sum() / den) if den > 0 else float("nan")


def ranking_report(net, keys, berries, xyz, acc, images, fine_radius=1.0, fine_min=0.8):
    """Per berry, from the widest region's image (index 0, d = 0 there): Spearman of the
    predictions for every scanned position against the truth, the same among the positions
    that matter to NGVS (within fine_radius cm in the plane, true accuracy >= fine_min), and
    the regret of moving to the best predicted position within 0.6 / 1.2 cm (true best minus
    true at the pick), with the oracle's headroom there."""
    rows = []
    for key in keys:
        idx = np.asarray(berries[key])
        start = idx[0]
        if abs(xyz[start]).max() > 0.1:  # the widest region itself (pixel-rounded)
            continue
        pred, std = predict(net, images, xyz, np.array([start]), idx[None])
        pred, std = pred[0], std[0]
        plane = np.linalg.norm(xyz[idx, :2], axis=-1)
        fine = (plane < fine_radius) & (acc[idx] >= fine_min)
        row = {"all": spearman(pred, acc[idx]), "fine": spearman(pred[fine], acc[idx][fine]) if fine.sum() >= 3 else float("nan")}
        for r in (0.6, 1.2):
            inside = np.nonzero((plane <= r) & (np.abs(xyz[idx, 2]) < 1e-6))[0]
            best = acc[idx][inside].max()
            pick = inside[np.argmax(pred[inside])]
            row[f"regret_{r}"] = float(best - acc[idx][pick])
            row[f"headroom_{r}"] = float(best - acc[start])
        rows.append(row)
    med = lambda k: float(np.nanmedian([r[k] for r in rows])) if rows else float("nan")
    mean = lambda k: float(np.nanmean([r[k] for r in rows])) if rows else float("nan")
    out = {"berries": len(rows), "spearman_all_median": med("all"), "spearman_fine_median": med("fine"),
           "spearman_fine_le0_share": float(np.mean([r["fine"] <= 0 for r in rows if not math.isnan(r["fine"])]))}
    for r in (0.6, 1.2):
        h, g = mean(f"headroom_{r}"), mean(f"regret_{r}")
        out[f"regret_{r}cm_mean"] = g
        out[f"capture_{r}cm"] = (h - g) / h if h > 0 else float("nan")
    return out


def rmse_near(net, keys, berries, xyz, acc, images, seed, n=4000):
    """Algorithm-2 pairs (|d| < 0.5 cm in the plane, not the anchor itself): Table 6.5."""
    rng = np.random.default_rng(seed)
    anchors, targets = draw(keys, berries, xyz, rng, n, 2, near_fraction=1.0)
    targets = targets[:, 1:]
    keep = targets[:, 0] != anchors
    pred, _ = predict(net, images, xyz, anchors[keep], targets[keep])
    return float(np.sqrt(((pred[:, 0] - acc[targets[keep][:, 0]]) ** 2).mean()))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="grid-scan folder (positions.jsonl, images/, DATASET.json)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--images-per-epoch", type=int, default=6000)
    ap.add_argument("--k", type=int, default=8, help="displacements per image")
    ap.add_argument("--batch", type=int, default=48, help="images per step (x k pairs)")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--heads", type=int, default=5)
    ap.add_argument("--rank-weight", type=float, default=0.5, help="weight of the within-berry pairwise ranking loss")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--channels", type=int, choices=(3, 4), default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--resume", action="store_true", help="carry on from OUT/resume.pt (written after every epoch)")
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    random.seed(args.seed)
    started = time.time()
    dev = torch.device(args.device)

    positions, images, berries, xyz, acc = load(args.data, args.channels)
    split = {k: split_of_world(k[0]) for k in berries}
    keys = [sorted(k for k in berries if split[k] == s) for s in range(3)]
    worlds = [len({k[0] for k in ks}) for ks in keys]
    print(f"berries train/val/test: {[len(k) for k in keys]}, worlds {worlds}", flush=True)

    net = AccuracyNetV2(args.channels, 3, args.heads).to(dev)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    steps = args.epochs * math.ceil(args.images_per_epoch / args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps)
    best, best_state, history = -float("inf"), None, []
    H, K = args.heads, args.k
    start_epoch = 0
    resume_path = os.path.join(args.out, "resume.pt")
    if args.resume and os.path.exists(resume_path):
        # A session's processes end when it stops: carry on from the last finished epoch
        # with the same weights, optimiser, schedule and random streams.
        r = torch.load(resume_path, weights_only=False)
        same = lambda a: {k: v for k, v in a.items() if k not in ("resume", "threads", "device")}
        if same(r["args"]) != same(vars(args)):
            raise SystemExit(f"{resume_path} was written with other arguments: {r['args']}")
        net.load_state_dict(r["net"])
        opt.load_state_dict(r["opt"])
        sched.load_state_dict(r["sched"])
        rng.bit_generator.state = r["rng"]
        torch.set_rng_state(r["torch_rng"])
        random.setstate(r["random"])
        best, best_state, history, start_epoch = r["best"], r["best_state"], r["history"], r["epoch"]
        print(f"resumed after epoch {start_epoch} from {resume_path}", flush=True)
    for epoch in range(start_epoch, args.epochs):
        t = time.time()
        anchors, targets = draw(keys[0], berries, xyz, rng, args.images_per_epoch, K)
        order = rng.permutation(len(anchors))
        total, n = 0.0, 0
        for s in range(0, len(order), args.batch):
            b = order[s : s + args.batch]
            a, tg = anchors[b], targets[b]
            img = to_tensor(images, a)
            img[:, :3] = (img[:, :3] * (0.85 + 0.3 * torch.rand(len(img), 1, 1, 1))).clamp(0, 1)
            if args.channels == 4:
                img[:, 3] = (img[:, 3] + 0.015 * torch.randn_like(img[:, 3])).clamp(0, 1)
            img = img.to(dev)
            d = torch.from_numpy((xyz[tg] - xyz[a][:, None]).astype(np.float32)).reshape(-1, 3).to(dev)
            y = torch.from_numpy(acc[tg]).to(dev)  # [B, K]
            f = net.features(img).repeat_interleave(K, 0)
            p = net.all_heads(f, d).reshape(len(b), K, H)  # [B, K, H]
            # Each head sees its own bootstrap weights: the ensemble's spread is its uncertainty.
            w = torch.poisson(torch.ones(len(b), 1, H, device=dev))
            mse = (w * (p - y[..., None]) ** 2).sum() / (w.sum() * K).clamp(min=1)
            # Within one image's K targets: order pairs as the truth does (logistic on the
            # difference of predictions, for true differences above 0.02).
            dy = y[:, :, None] - y[:, None, :]  # [B, K, K]
            dp = p[:, :, None, :] - p[:, None, :, :]  # [B, K, K, H]
            mask = (dy > 0.02).float()[..., None] * w[:, :, None, :]
            rank = (F.softplus(-dp * 20.0) * mask).sum() / mask.sum().clamp(min=1) / 20.0
            loss = mse + args.rank_weight * rank
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(mse.detach()) * len(b)
            n += len(b)
        net.cpu()
        val = ranking_report(net, keys[1], berries, xyz, acc, images)
        val["rmse_near"] = rmse_near(net, keys[1], berries, xyz, acc, images, 1)
        net.to(dev)
        # Selection on validation worlds: what NGVS needs (fine ranking), then the RMSE.
        score = val["spearman_fine_median"] - val["rmse_near"]
        history.append({"epoch": epoch + 1, "train_mse": total / n, **val, "seconds": time.time() - t})
        if best_state is None or score > best:
            best, best_state = score, {k: x.detach().cpu().clone() for k, x in net.state_dict().items()}
        print(f"epoch {epoch + 1}/{args.epochs}: train mse {total / n:.4f}, val rmse {val['rmse_near']:.4f}, "
              f"spearman all {val['spearman_all_median']:.3f} fine {val['spearman_fine_median']:.3f}, "
              f"capture 0.6/1.2 cm {val['capture_0.6cm']:.2f}/{val['capture_1.2cm']:.2f}, {time.time() - t:.0f} s", flush=True)
        os.makedirs(args.out, exist_ok=True)
        torch.save({"state": best_state, "history": history, "args": vars(args)}, os.path.join(args.out, "checkpoint.pt"))
        resume = {"net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                  "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "random": random.getstate(),
                  "best": best, "best_state": best_state, "history": history, "epoch": epoch + 1, "args": vars(args)}
        torch.save(resume, resume_path + ".tmp")
        os.replace(resume_path + ".tmp", resume_path)  # never a half-written checkpoint
    net = net.cpu()
    net.load_state_dict(best_state)
    net.eval()
    best_epoch = max(history, key=lambda h: h["spearman_fine_median"] - h["rmse_near"])["epoch"]

    # The test worlds, once.
    test = ranking_report(net, keys[2], berries, xyz, acc, images)
    test["rmse_near"] = rmse_near(net, keys[2], berries, xyz, acc, images, 2)
    val = ranking_report(net, keys[1], berries, xyz, acc, images)
    val["rmse_near"] = rmse_near(net, keys[1], berries, xyz, acc, images, 1)
    print("validation:", json.dumps(val), "\ntest:", json.dumps(test), flush=True)

    # Hand-written gradients against autograd.
    rng2 = np.random.default_rng(7)
    img = to_tensor(images, np.array(berries[keys[2][0]][:1]))
    d = torch.from_numpy(rng2.uniform(-2, 2, (8, 3)).astype(np.float32)).requires_grad_(True)
    a, g, heads, hg = net.forward_with_gradient(img, d)
    (ga,) = torch.autograd.grad(a.sum(), d)
    gerr = float((g - ga).abs().max())
    print(f"manual vs autograd gradient: max abs diff {gerr:.2e}")
    assert gerr < 1e-5, gerr

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "accuracy_v2.onnx")
    torch.onnx.export(
        Export(net).eval(), (torch.zeros(1, args.channels, SIDE, SIDE), torch.zeros(5, 3)), path,
        dynamo=False, opset_version=17,
        input_names=["image", "displacement"], output_names=["accuracy", "gradient", "heads", "head_gradients"],
        dynamic_axes={"displacement": {0: "n"}, "accuracy": {0: "n"}, "gradient": {0: "n"}, "heads": {0: "n"}, "head_gradients": {0: "n"}},
    )
    import onnx
    import onnxruntime as ort

    model = onnx.load(path)
    card = json.load(open(os.path.join(args.data, "DATASET.json")))
    meta = {
        "displacement_unit": "cm",
        "displacement_axes": "camera optical x right, y down, z forward (toward the berry)",
        "view_side": str(SIDE),
        "channels": str(args.channels),
        "image": "RGB float 0-1, NCHW, batch 1" if args.channels == 3 else
                 f"R, G, B, depth float 0-1; depth = (clamp((z_m - {DEPTH_CENTRE_M}) / {DEPTH_HALF_RANGE_M}, -1, 1) + 1) / 2",
        "outputs": "accuracy [N] (mean of heads); gradient [N,3] per cm, analytic; heads [N,H]; head_gradients [N,H,3]",
        "heads": str(args.heads),
        "train_seed": str(args.seed),
        "data": f"{len(positions)} grid positions, {sum(len(k) for k in keys)} berries, {card['worlds']} worlds (seed {card['seed']}), split by world",
        "test_rmse": f"{test['rmse_near']:.4f}",
        "test_spearman_fine_median": f"{test['spearman_fine_median']:.3f}",
    }
    save_with_metadata(model, path, meta)
    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    with torch.no_grad():
        dd = torch.from_numpy(rng2.uniform(-2, 2, (7, 3)).astype(np.float32))
        ref = net.forward_with_gradient(img, dd)
    got = sess.run(None, {"image": img.numpy(), "displacement": dd.numpy()})
    oerr = max(float(np.abs(o - r.numpy()).max()) for o, r in zip(got, ref))
    print(f"onnxruntime vs torch: max abs diff {oerr:.2e}")
    assert oerr < 1e-4, oerr

    summary = {
        "args": vars(args), "positions": len(positions), "worlds": worlds,
        "berries": [len(k) for k in keys], "best_epoch": best_epoch,
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "validation": val, "test": test, "history": history,
        "gradient_check": {"manual_vs_autograd": gerr, "onnxruntime_vs_torch": oerr},
        "train_seconds": round(time.time() - started), "torch": torch.__version__,
        "onnx_bytes": os.path.getsize(path),
    }
    with open(os.path.join(args.out, "training_v2.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}, indent=1))


if __name__ == "__main__":
    main()
