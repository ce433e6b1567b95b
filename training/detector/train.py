"""Train the strawberry instance-segmentation model (RGB or RGB-D) on the simulator's export.

The thesis compares MaskRCNN (RGB) with MaskRCNN-D (RGB + depth clipped beyond 30 cm, §5.1).
We keep that comparison with one recipe for both, on YOLO-seg (ultralytics, AGPL-3.0, used as a
training tool only: nothing of it is linked into the stack; the ONNX file is what ships):

    cargo run --release -p sim --bin sim_export -- --out data/seg --seed 1 --worlds 160 --views 3
    .venv-train/bin/python training/detector/train.py --data data/seg --channels 3 --out models/detector
    .venv-train/bin/python training/detector/train.py --data data/seg --channels 4 --out models/detector

The 4-channel images are the exporter's `images_rgbd/` PNGs (alpha = depth clipped at 30 cm, 8 bits).
ultralytics reads them with OpenCV as B, G, R, A and flips to RGB only for 3 channels, so the
RGB-D model sees B, G, R, D; the Rust detector feeds the same order.
"""

import argparse
import json
import os
import shutil
import time
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")

from ultralytics import YOLO  # noqa: E402


def rgbd_layout(data: Path) -> Path:
    """ultralytics finds labels by replacing /images/ with /labels/: give the RGB-D PNGs that shape."""
    root = data.parent / (data.name + "_rgbd")
    for split in ("train", "val", "test"):
        (root / split).mkdir(parents=True, exist_ok=True)
        # Hard links, not a symlinked folder: ultralytics resolves symlinks before it looks for labels.
        for name, target in (("images", "images_rgbd"), ("labels", "labels")):
            folder = root / split / name
            if folder.is_symlink():
                folder.unlink()
            folder.mkdir(exist_ok=True)
            for f in (data / split / target).iterdir():
                if not (folder / f.name).exists():
                    os.link(f, folder / f.name)
    yaml = (data / "dataset.yaml").read_text().replace(f"path: {data}", f"path: {root.resolve()}")
    yaml = "\n".join(l for l in yaml.splitlines() if not l.startswith("path:"))
    (root / "dataset.yaml").write_text(f"path: {root.resolve()}\nchannels: 4\n{yaml}\n")
    return root / "dataset.yaml"


def merged(exports: list[Path]) -> Path:
    """Several exports as one data set: hard links under data/merged_<names>, prefixed by export."""
    if len(exports) == 1:
        return exports[0]
    root = exports[0].parent / ("merged_" + "_".join(e.name for e in exports))
    for k, export in enumerate(exports):
        for split in ("train", "val", "test"):
            for sub in ("images", "images_rgbd", "labels"):
                src = export / split / sub
                if not src.is_dir():
                    continue
                dst = root / split / sub
                dst.mkdir(parents=True, exist_ok=True)
                for f in src.iterdir():
                    if f.suffix == ".cache":
                        continue
                    try:
                        os.link(f, dst / f"e{k}_{f.name}")
                    except FileExistsError:  # merged before, or by a second run right now
                        pass
    yaml = (exports[0] / "dataset.yaml").read_text()
    yaml = "\n".join(f"path: {root}" if l.startswith("path:") else l for l in yaml.splitlines())
    (root / "dataset.yaml").write_text(f"# merged from {', '.join(map(str, exports))}\n{yaml}\n")
    return root


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, nargs="+", default=[Path("data/seg")],
                    help="one or more sim_export folders (several are merged by hard links)")
    ap.add_argument("--channels", type=int, choices=(3, 4), default=3)
    ap.add_argument("--model", default="yolo11n-seg.yaml", help="architecture; built from yaml, no weights")
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("models/detector"))
    ap.add_argument("--tag", default="", help="suffix of the run and model names (e.g. _e10)")
    ap.add_argument("--weights", type=Path, help="start from this checkpoint (.pt) instead of random weights")
    ap.add_argument("--hours", type=float, help="train for this long instead of --epochs (ultralytics fits the schedule)")
    ap.add_argument("--lr0", type=float, help="fixed AdamW learning rate (fine-tuning); default: ultralytics' auto optimiser")
    ap.add_argument("--warmup-epochs", type=float, default=3.0,
                    help="ultralytics' warm-up (its bias lr starts at 0.1: use 0 when fine-tuning)")
    ap.add_argument("--export-only", type=Path, help="skip training: validate and export this run's best.pt")
    args = ap.parse_args()
    args.data = merged(args.data)

    data_yaml = (args.data / "dataset.yaml").resolve() if args.channels == 3 else rgbd_layout(args.data.resolve())
    if args.channels == 3:
        text = (args.data / "dataset.yaml").read_text()
        fixed = "\n".join(f"path: {args.data.resolve()}" if l.startswith("path:") else l for l in text.splitlines())
        data_yaml = args.data.resolve() / "dataset_abs.yaml"
        data_yaml.write_text(fixed + "\n")
    kind = "rgb" if args.channels == 3 else "rgbd"
    name = f"strawberry_{kind}{args.tag}"

    started = time.time()
    if args.export_only:
        best_pt = args.export_only / "weights" / "best.pt"
        train_s = float("nan")
    else:
        model = YOLO(str(args.weights)) if args.weights else YOLO(args.model)
        extra = {"time": args.hours} if args.hours else {}
        if args.lr0:
            extra |= {"optimizer": "AdamW", "lr0": args.lr0, "lrf": 0.1}
        model.train(**extra,
            data=str(data_yaml), imgsz=args.imgsz, epochs=args.epochs, batch=args.batch, seed=args.seed,
            deterministic=True, device="cpu", workers=args.workers, plots=False, amp=False, cache="ram",
            project=str(Path("runs").resolve()), name=name, exist_ok=True, verbose=False, patience=0,
            warmup_epochs=args.warmup_epochs,
        )
        train_s = time.time() - started
        best_pt = Path(model.trainer.save_dir) / "weights" / "best.pt"
    best = YOLO(str(best_pt))
    metrics = best.val(data=str(data_yaml), imgsz=args.imgsz, split="val", device="cpu", plots=False, verbose=False)
    onnx_path = Path(best.export(format="onnx", imgsz=args.imgsz, opset=17, simplify=True, dynamic=False))
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / f"{name}.onnx"
    shutil.copyfile(onnx_path, target)
    summary = {
        "model": args.model, "init_weights": str(args.weights) if args.weights else None,
        "hours": args.hours, "channels": args.channels, "imgsz": args.imgsz, "epochs": args.epochs,
        "batch": args.batch, "seed": args.seed, "lr0": args.lr0, "warmup_epochs": args.warmup_epochs, "data": str(args.data), "train_seconds": None if train_s != train_s else round(train_s),
        "val_mask_map50_95": float(metrics.seg.map), "val_mask_map50": float(metrics.seg.map50),
        "val_box_map50_95": float(metrics.box.map),
        "train_images": len(list((args.data / "train" / "images").glob("*.png"))),
        "val_images": len(list((args.data / "val" / "images").glob("*.png"))),
    }
    (args.out / f"{name}.train.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
