#!/usr/bin/env python3
"""Trains the left/right side classifier (paper sec. 3.3) and exports ONNX.

  /usr/bin/python3 training/train_classifier.py --train data/train/index.json \
      [--val data/test/index.json] --out runs/classifier [--steps 3000] [--batch 64]

Resumes from OUT/checkpoint.pt, shows progress, writes OUT/loss.png, exports
OUT/classifier.onnx (opset 10, dynamic batch) and checks it in OpenCV's DNN.
"""
import argparse
import os
import sys

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vton_train.dataset import SideData  # noqa: E402
from vton_train.trainer import DEVICE, add_common_args, finish, fit, keep_freed_memory  # noqa: E402
from vton_train.models import SideClassifier, count_flops, count_parameters  # noqa: E402


def accuracy(model, data, batch_size=64):
    model.eval()
    correct = 0
    with torch.no_grad():
        for s in range(0, len(data), batch_size):
            b = data.batch(range(s, min(len(data), s + batch_size)))
            pred = model(torch.from_numpy(b["image"])).argmax(1).numpy()
            correct += int((pred == b["label"]).sum())
    model.train()
    return correct / max(1, len(data))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap, steps=3000, batch=64, lr=0.002, width=0.5)
    ap.add_argument("--crop-scale", type=float, default=1.35,
                    help="crop side in box sizes (core/inference SideClassifierOptions.crop_scale must match)")
    ap.add_argument("--no-mirror-pairs", dest="mirror_pairs", action="store_false",
                    help="plain batches (default: half the crops and their mirror images, labels flipped)")
    args = ap.parse_args()
    keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    data = SideData(args.train, augment=not args.no_augment, seed=args.seed, crop_scale=args.crop_scale)
    data.mirror_pairs = args.mirror_pairs
    val = SideData(args.val, augment=False, crop_scale=args.crop_scale) if args.val else None
    model = SideClassifier(width=args.width)
    print(f"SideClassifier: {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, 96, 96)) / 1e6:.1f} MFLOPs per 96x96 crop; {len(data)} training shoes", flush=True)
    step, history = fit(model, data, args, lambda m, b: (
        F.cross_entropy(m(torch.from_numpy(b["image"]).to(DEVICE)).cpu(), torch.from_numpy(b["label"])), ""))

    def held_out():
        acc = accuracy(model, val)
        return {"side_acc": acc, "val_shoes": len(val)}, f"held-out side Acc {acc:.4f}"

    return finish(model, args, step, history, data, name="classifier", title="SideClassifier",
                  input_desc="3x96x96 BGR crop", input_shape=(3, 96, 96), output_name="logits",
                  evaluate=held_out if val is not None else None)

if __name__ == "__main__":
    sys.exit(main())
