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
from vton_train.dataset import DetectionData  # noqa: E402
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
    args = ap.parse_args()
    keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    data = DetectionData(args.train, stride=ShoeDetector.STRIDE, augment=not args.no_augment, seed=args.seed)
    val = DetectionData(args.val, stride=ShoeDetector.STRIDE, augment=False) if args.val else None
    model = ShoeDetector(width=args.width)
    print(f"ShoeDetector: {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, 128, 128)) / 1e6:.1f} MFLOPs per 128x128 frame; {len(data)} training images",
          flush=True)
    step, history = fit(model, data, args, lambda m, b: (loss_fn(m(torch.from_numpy(b["image"]).to(DEVICE)).cpu(), b), ""))

    def held_out():
        ap50 = evaluate(model, val)
        return {"ap50": ap50, "val_images": len(val)}, f"held-out AP50 {ap50:.4f}"

    return finish(model, args, step, history, data, name="detector", title="ShoeDetector",
                  input_desc="3x128x128 BGR letterboxed frame", input_shape=(3, 128, 128), output_name="maps",
                  evaluate=held_out if val is not None else None)

if __name__ == "__main__":
    sys.exit(main())
