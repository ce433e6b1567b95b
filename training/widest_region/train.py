"""Train the widest-region regressor (thesis §4.4.2) on the simulator's berry crops.

Input: the berry's box grown 1.4x about its centre, made square and resized to 224 x 224 (RGB,
0-1); output: the widest region's (x, y) in that crop, normalised to [0, 1] (sigmoid), labelled
by ContourMax on the berry's full, unoccluded silhouette (sim_export's crops.jsonl).
The thesis used a weight-standardised VGG-16; a small CNN is enough to beat its RMSE here
and runs at hundreds of crops per second on a 2-core CPU.

    cargo run --release -p sim --bin sim_export -- --out data/seg --seed 1 --worlds 160 --views 3
    .venv-train/bin/python training/widest_region/train.py --data data/seg --out models/widest_region

Fine-tuning the committed model on more data (several exports are concatenated):

    .venv-train/bin/python training/widest_region/train.py --data data/seg data/seg_dr \
        --init-onnx models/widest_region/widest_region.onnx --epochs 8 --lr 5e-4 --out data/wr_dr

The ONNX graph has each batch norm folded into its convolution (y = W'x + b'); `--init-onnx`
puts W' back into the convolution and sets the batch norm from that layer's output statistics on
training crops (running mean m, variance v, weight sqrt(v + eps), bias m + b'), which in eval
mode is exactly the exported network and in training mode nearly so.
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


def from_onnx(model: "WidestRegionNet", path: Path, calibration: torch.Tensor) -> None:
    """Load an exported WidestRegionNet, unfolding its batch norms (see the module docs)."""
    import onnx
    from onnx import numpy_helper

    graph = onnx.load(str(path)).graph
    tensors = {i.name: torch.from_numpy(numpy_helper.to_array(i).copy()) for i in graph.initializer}
    convs = [n for n in graph.node if n.op_type == "Conv"]
    pairs = [(m, bn) for m, bn in zip(model.features.modules(), list(model.features.modules())[1:])
             if isinstance(m, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d)]
    if len(convs) != len(pairs):
        raise SystemExit(f"{path}: {len(convs)} convolutions, the network has {len(pairs)}")
    biases = []
    for node, (conv, bn) in zip(convs, pairs):
        weight = tensors[node.input[1]]
        if weight.shape != conv.weight.shape:
            raise SystemExit(f"{path}: {node.input[1]} is {tuple(weight.shape)}, want {tuple(conv.weight.shape)}")
        conv.weight.data.copy_(weight)
        biases.append(tensors[node.input[2]])
        bn.running_mean.zero_()
        bn.running_var.fill_(1.0 - bn.eps)
        bn.weight.data.fill_(1.0)
        bn.bias.data.copy_(biases[-1])
    for name in ("head.1.weight", "head.1.bias", "head.3.weight", "head.3.bias"):
        dict(model.named_parameters())[name].data.copy_(tensors[name])
    stats = {}
    handles = [conv.register_forward_hook(
        lambda _m, _i, out, k=k: stats.__setitem__(k, (out.double().mean((0, 2, 3)), out.double().var((0, 2, 3), unbiased=False))))
        for k, (conv, _bn) in enumerate(pairs)]
    model.eval()
    with torch.no_grad():
        before = model(calibration)
    for h in handles:
        h.remove()
    for k, (_conv, bn) in enumerate(pairs):
        mean, var = stats[k]
        bn.running_mean.copy_(mean.float())
        bn.running_var.copy_(var.float())
        bn.weight.data.copy_((var + bn.eps).sqrt().float())
        bn.bias.data.add_(mean.float())
    with torch.no_grad():
        drift = (model(calibration) - before).abs().max().item()
    print(f"initialised from {path}: {len(pairs)} batch norms calibrated on {len(calibration)} crops "
          f"(eval output moved by {drift:.1e})", flush=True)


def rmse_px(model, x, y):
    model.eval()
    with torch.no_grad():
        pred = torch.cat([model(x[i : i + 64].float() / 255.0) for i in range(0, len(x), 64)])
    return float(224.0 * torch.sqrt(((pred - y) ** 2).sum(1).mean()))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, nargs="+", default=[Path("data/seg")],
                    help="one or more sim_export folders (their crops are concatenated)")
    ap.add_argument("--init-onnx", type=Path, help="fine-tune this exported model instead of random weights")
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("models/widest_region"))
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    def load_all(split):
        parts = [load(d, split) for d in args.data]
        return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])

    xt, yt = load_all("train")
    xv, yv = load_all("val")
    model = WidestRegionNet()
    if args.init_onnx:
        pick = torch.randperm(len(xt), generator=torch.Generator().manual_seed(args.seed))[:256]
        from_onnx(model, args.init_onnx, xt[pick].float() / 255.0)
        print(f"validation RMSE before fine-tuning {rmse_px(model, xv, yv):.2f} px", flush=True)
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
    summary = {"epochs": args.epochs, "batch": args.batch, "lr": args.lr, "seed": args.seed,
               "data": [str(d) for d in args.data], "init_onnx": str(args.init_onnx) if args.init_onnx else None,
               "train_crops": len(xt), "val_crops": len(xv), "val_rmse_px": round(best, 3),
               "train_seconds": round(time.time() - started), "parameters": sum(p.numel() for p in model.parameters())}
    (args.out / "widest_region.train.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
