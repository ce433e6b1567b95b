"""An ensemble of independently trained accuracy models v2 as one ONNX graph: each member's
trunk runs on the image, every member's heads are outputs, `accuracy` and `gradient` are the
mean over all heads. Independent trunks disagree where the data did not teach them, which a
shared trunk's heads cannot show (their spread stays small where the model errs).

    .venv-train/bin/python training/accuracy_model/ensemble_v2.py \
        --members data/accuracy/run_v2_c3 data/accuracy/run_v2_c3_s6 data/accuracy/run_v2_c3_s7 \
        --out data/accuracy/ensemble_v2_c3/accuracy_v2_ensemble.onnx

Same graph contract as train_v2.py (inputs `image` [1, C, 96, 96] and `displacement` [N, 3] cm;
outputs `accuracy` [N], `gradient` [N, 3], `heads` [N, H], `head_gradients` [N, H, 3]) with
H = the members' heads together. Checked against torch through onnxruntime.
"""

import argparse
import json
import os

import numpy as np
import torch
import torch.nn as nn

from train import SIDE, save_with_metadata
from train_v2 import AccuracyNetV2


class Ensemble(nn.Module):
    def __init__(self, nets):
        super().__init__()
        self.nets = nn.ModuleList(nets)

    def forward(self, image, d):
        outs = [net.forward_with_gradient(image, d) for net in self.nets]
        heads = torch.cat([o[2] for o in outs], -1)  # [N, H]
        head_gradients = torch.cat([o[3] for o in outs], 1)  # [N, H, dims]
        return heads.mean(-1), head_gradients.mean(1), heads, head_gradients


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", nargs="+", required=True, help="train_v2.py output folders (checkpoint.pt)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    torch.manual_seed(0)

    nets, summaries = [], []
    for folder in args.members:
        ck = torch.load(os.path.join(folder, "checkpoint.pt"), map_location="cpu", weights_only=False)
        a = ck["args"]
        net = AccuracyNetV2(a["channels"], 3, a["heads"])
        net.load_state_dict(ck["state"])
        nets.append(net.eval())
        summaries.append(json.load(open(os.path.join(folder, "training_v2.json"))))
    channels = summaries[0]["args"]["channels"]
    assert all(s["args"]["channels"] == channels for s in summaries), "members differ in channels"
    ensemble = Ensemble(nets).eval()
    heads = sum(s["args"]["heads"] for s in summaries)

    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    torch.onnx.export(
        ensemble, (torch.zeros(1, channels, SIDE, SIDE), torch.zeros(5, 3)), args.out,
        dynamo=False, opset_version=17,
        input_names=["image", "displacement"], output_names=["accuracy", "gradient", "heads", "head_gradients"],
        dynamic_axes={"displacement": {0: "n"}, "accuracy": {0: "n"}, "gradient": {0: "n"}, "heads": {0: "n"}, "head_gradients": {0: "n"}},
    )
    import onnx
    import onnxruntime as ort

    first = onnx.load(os.path.join(args.members[0], "accuracy_v2.onnx"))
    meta = {p.key: p.value for p in first.metadata_props}
    meta.update({
        "heads": str(heads),
        "train_seed": ",".join(str(s["args"]["seed"]) for s in summaries),
        "ensemble_of": ",".join(os.path.basename(os.path.normpath(m)) for m in args.members),
        "test_rmse": "see the members",
        "test_spearman_fine_median": ",".join(f"{s['test']['spearman_fine_median']:.3f}" for s in summaries),
    })
    save_with_metadata(onnx.load(args.out), args.out, meta)

    # The graph against torch, and the mean gradient against autograd.
    rng = np.random.default_rng(7)
    img = torch.from_numpy(rng.uniform(0, 1, (1, channels, SIDE, SIDE)).astype(np.float32))
    d = torch.from_numpy(rng.uniform(-2, 2, (7, 3)).astype(np.float32)).requires_grad_(True)
    a, g, _, _ = ensemble(img, d)
    (ga,) = torch.autograd.grad(a.sum(), d)
    gerr = float((g - ga).abs().max())
    with torch.no_grad():
        ref = ensemble(img, d.detach())
    sess = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    got = sess.run(None, {"image": img.numpy(), "displacement": d.detach().numpy()})
    oerr = max(float(np.abs(o - r.numpy()).max()) for o, r in zip(got, ref))
    print(f"heads {heads}; manual vs autograd gradient {gerr:.2e}; onnxruntime vs torch {oerr:.2e}")
    assert gerr < 1e-5 and oerr < 1e-4, (gerr, oerr)
    with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
        json.dump({"members": args.members, "heads": heads, "seeds": [s["args"]["seed"] for s in summaries],
                   "member_validation": [s["validation"] for s in summaries],
                   "gradient_check": {"manual_vs_autograd": gerr, "onnxruntime_vs_torch": oerr},
                   "onnx_bytes": os.path.getsize(args.out)}, f, indent=1)


if __name__ == "__main__":
    main()
