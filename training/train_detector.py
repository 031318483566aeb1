#!/usr/bin/env python3
"""Trains the shoe detector (anchor-free, 128x128; see vton_train/models.py) and exports ONNX.

  /usr/bin/python3 training/train_detector.py --train data/train/index.json \
      [--val data/test/index.json] --out runs/detector [--steps 35000] [--batch 32]

Loss: penalty-reduced focal loss on the centre heatmap (CenterNet) + L1 on offsets and
log sizes at the centres. Resumes from OUT/checkpoint.pt, shows progress, writes
OUT/loss.png, exports OUT/detector.onnx (opset 10, dynamic batch), checks it in OpenCV
DNN, and reports AP50 on --val.
"""
import argparse
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vton_train.dataset import DetectionData, ShoeCutouts  # noqa: E402
from vton_train.detection import average_precision, decode  # noqa: E402
from vton_train.trainer import DEVICE, add_common_args, finish, fit, keep_freed_memory  # noqa: E402
from vton_train.models import ShoeDetector, count_flops, count_parameters  # noqa: E402


def loss_fn(out, b):
    heat = torch.from_numpy(b["heat"])
    mask = torch.from_numpy(b["mask"])
    p = torch.sigmoid(out[:, 0]).clamp(1e-4, 1 - 1e-4)
    pos = heat.eq(1).float()
    focal = -(pos * (1 - p) ** 2 * torch.log(p) + (1 - pos) * (1 - heat) ** 4 * p ** 2 * torch.log(1 - p)).sum()
    n = pos.sum().clamp(min=1)
    reg = (torch.abs(out[:, 1:] - torch.from_numpy(b["reg"])) * mask[:, None]).sum() / n
    return focal / n + reg


def evaluate(model, data, batch_size=32):
    model.eval()
    dets, truths = [], []
    with torch.no_grad():
        for s in range(0, len(data), batch_size):
            b = data.batch(range(s, min(len(data), s + batch_size)))
            dets += decode(model(torch.from_numpy(b["image"])).numpy())
            truths += [list(map(tuple, bx[:c])) for bx, c in zip(b["boxes"], b["count"])]
    model.train()
    return average_precision(dets, truths)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap, steps=35000, batch=32, lr=0.002, width=0.75)
    ap.add_argument("--strong", type=float, default=0.0, metavar="P",
                    help="share of frames with strong photometric augmentation (sim-to-real)")
    ap.add_argument("--text", type=float, default=0.0, metavar="P", help="share of frames with on-screen text drawn")
    ap.add_argument("--cutouts", nargs="*", default=[], metavar="INDEX",
                    help="datasets with shoe masks (real data): their shoes are pasted onto --paste of the frames")
    ap.add_argument("--paste", type=float, default=0.0, metavar="P", help="share of frames that get pasted shoes")
    args = ap.parse_args()
    for flag in ("strong", "text", "paste"):
        if not 0 <= getattr(args, flag) <= 1:
            ap.error(f"--{flag} must be in [0, 1], got {getattr(args, flag)}")
    if args.paste > 0 and not args.cutouts:
        ap.error("--paste needs --cutouts INDEX (a dataset with shoe masks)")
    keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    cutouts = ShoeCutouts(args.cutouts, seed=args.seed) if args.cutouts else None
    if cutouts is not None:
        print(f"copy-paste: {len(cutouts)} real shoe cutouts from {', '.join(args.cutouts)}", flush=True)
    data = DetectionData(args.train, stride=ShoeDetector.STRIDE, augment=not args.no_augment, seed=args.seed,
                         strong=args.strong, text=args.text, cutouts=cutouts, paste=args.paste)
    vals = [(p, DetectionData([p], stride=ShoeDetector.STRIDE, augment=False)) for p in args.val]
    model = ShoeDetector(width=args.width)
    print(f"ShoeDetector: {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, 128, 128)) / 1e6:.1f} MFLOPs per 128x128 frame; {len(data)} training images",
          flush=True)
    step, history = fit(model, data, args, lambda m, b: (loss_fn(m(torch.from_numpy(b["image"]).to(DEVICE)).cpu(), b), ""))

    def held_out():  # AP50 per held-out split (synthetic and real are reported apart)
        per = {p: evaluate(model, v) for p, v in vals}
        first = next(iter(per.values()))
        return ({"ap50": first, "ap50_by_split": per, "val_images": sum(len(v) for _, v in vals)},
                "held-out AP50 " + ", ".join(f"{a:.4f} ({p})" for p, a in per.items()))

    return finish(model, args, step, history, data, name="detector", title="ShoeDetector",
                  input_desc="3x128x128 BGR letterboxed frame", input_shape=(3, 128, 128), output_name="maps",
                  evaluate=held_out if vals else None)

if __name__ == "__main__":
    sys.exit(main())
