"""Train the widest-region regressor (thesis §4.4.2) on the simulator's berry crops.

Input: the berry's box grown 1.4x about its centre, made square and resized to 224 x 224 (RGB,
0-1); output: the widest region's (x, y) in that crop, normalised to [0, 1] (sigmoid), labelled
by ContourMax on the berry's full, unoccluded silhouette (sim_export's crops.jsonl).
The thesis used a weight-standardised VGG-16; a small CNN is enough to beat its RMSE here
and runs at hundreds of crops per second on a 2-core CPU.

    cargo run --release -p sim --bin sim_export -- --out data/seg --seed 1 --worlds 160 --views 3
    .venv-train/bin/python training/widest_region/train.py --data data/seg --out models/widest_region
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from PIL import Image


def load(data: Path, split: str):
    rows = [json.loads(l) for l in (data / split / "crops.jsonl").read_text().splitlines() if l.strip()]
    images = np.stack([np.asarray(Image.open(data / split / r["file"]).convert("RGB")) for r in rows])
    x = torch.from_numpy(images).permute(0, 3, 1, 2).contiguous()  # uint8 N,3,224,224
    y = torch.tensor([[r["x"], r["y"]] for r in rows], dtype=torch.float32)
    return x, y


def block(cin, cout):
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
    )


class WidestRegionNet(nn.Module):
    """Five stride-2 stages (224 -> 7), then a small head to (x, y) in [0, 1]."""

    def __init__(self):
        super().__init__()
        self.features = nn.Sequential(block(3, 16), block(16, 32), block(32, 48), block(48, 64), block(64, 96))
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(96 * 7 * 7, 128), nn.ReLU(inplace=True), nn.Linear(128, 2))

    def forward(self, x):
        return torch.sigmoid(self.head(self.features(x)))


def augment(x: torch.Tensor, y: torch.Tensor, gen: torch.Generator):
    x = x.float() / 255.0
    flip = torch.rand(x.shape[0], generator=gen) < 0.5
    x[flip] = x[flip].flip(-1)
    y = y.clone()
    y[flip, 0] = 1.0 - y[flip, 0]
    gain = 0.8 + 0.4 * torch.rand(x.shape[0], 1, 1, 1, generator=gen)
    x = (x * gain).clamp(0, 1)
    return x, y


def rmse_px(model, x, y):
    model.eval()
    with torch.no_grad():
        pred = torch.cat([model(x[i : i + 64].float() / 255.0) for i in range(0, len(x), 64)])
    return float(224.0 * torch.sqrt(((pred - y) ** 2).sum(1).mean()))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data/seg"))
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("models/widest_region"))
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    xt, yt = load(args.data, "train")
    xv, yv = load(args.data, "val")
    model = WidestRegionNet()
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    steps = args.epochs * ((len(xt) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps)
    best, best_state, started = float("inf"), None, time.time()
    for epoch in range(args.epochs):
        model.train()
        order = torch.randperm(len(xt), generator=gen)
        for i in range(0, len(xt), args.batch):
            idx = order[i : i + args.batch]
            x, y = augment(xt[idx], yt[idx], gen)
            loss = ((model(x) - y) ** 2).sum(1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
        val = rmse_px(model, xv, yv)
        if val < best:
            best, best_state = val, {k: v.clone() for k, v in model.state_dict().items()}
        print(f"epoch {epoch + 1}/{args.epochs} loss {float(loss):.5f} val RMSE {val:.2f} px ({time.time() - started:.0f} s)", flush=True)
    model.load_state_dict(best_state)
    model.eval()
    args.out.mkdir(parents=True, exist_ok=True)
    onnx_path = args.out / "widest_region.onnx"
    torch.onnx.export(
        model, torch.zeros(1, 3, 224, 224), onnx_path, input_names=["crop"], output_names=["widest"],
        dynamic_axes={"crop": {0: "batch"}, "widest": {0: "batch"}}, opset_version=17, dynamo=False,
    )
    import onnx

    m = onnx.load(onnx_path)
    for k, v in {"task": "widest_region", "input": "RGB crop of the 1.4x expanded square box, 224x224, 0-1",
                 "output": "widest region (x, y) in the crop, normalised to [0, 1]"}.items():
        m.metadata_props.add(key=k, value=v)
    onnx.save(m, onnx_path)
    summary = {"epochs": args.epochs, "batch": args.batch, "lr": args.lr, "seed": args.seed, "data": str(args.data),
               "train_crops": len(xt), "val_crops": len(xv), "val_rmse_px": round(best, 3),
               "train_seconds": round(time.time() - started), "parameters": sum(p.numel() for p in model.parameters())}
    (args.out / "widest_region.train.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
