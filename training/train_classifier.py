#!/usr/bin/env python3
"""Trains the left/right side classifier (paper sec. 3.3) and exports ONNX.

  /usr/bin/python3 training/train_classifier.py --train data/train/index.json \
      [--val data/test/index.json] --out runs/classifier [--steps 3000] [--batch 64]

The head is factored (models.SideClassifier): it learns which side of the shoe faces the
camera and which way the toe turns, each from its own label, and composes the side.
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
    """(side Acc, outer-part Acc, toe-part Acc); the parts only for a factored model
    (None otherwise) and on the shoes whose pose gives them."""
    model.eval()
    correct, parts, known = 0, [0, 0], 0
    with torch.no_grad():
        for s in range(0, len(data), batch_size):
            b = data.batch(range(s, min(len(data), s + batch_size)))
            z = model.parts(torch.from_numpy(b["image"]))
            pred = (model.compose(z) if model.factored else z).argmax(1).numpy()
            correct += int((pred == b["label"]).sum())
            if model.factored:
                k = b["parts_known"] > 0
                z = z.numpy()[k] > 0
                parts[0] += int((z[:, 0] == (b["outer"][k] > 0.5)).sum())
                parts[1] += int((z[:, 1] == (b["toe"][k] > 0.5)).sum())
                known += int(k.sum())
    model.train()
    n = max(1, len(data))
    if not model.factored:
        return correct / n, None, None
    return correct / n, parts[0] / max(1, known), parts[1] / max(1, known)


def loss(model, b, part_weight):
    """Cross-entropy of the side; a factored model also learns its two parts from
    their own labels (SideData.parts), which is what makes it learn at all."""
    x = torch.from_numpy(b["image"]).to(DEVICE)
    if not model.factored:
        return F.cross_entropy(model(x).cpu(), torch.from_numpy(b["label"])), ""
    z = model.parts(x).cpu()
    side = F.cross_entropy(model.compose(z), torch.from_numpy(b["label"]))
    k = torch.from_numpy(b["parts_known"])
    target = torch.stack([torch.from_numpy(b["outer"]), torch.from_numpy(b["toe"])], 1).clamp(0, 1)
    per = F.binary_cross_entropy_with_logits(z, target, reduction="none").mean(1)
    part = (per * k).sum() / k.sum().clamp(min=1)
    return side + part_weight * part, f"  (side {side.item():.3f}, parts {part.item():.3f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap, steps=3000, batch=64, lr=0.002, width=0.5)
    ap.add_argument("--crop-scale", type=float, default=1.35,
                    help="crop side in box sizes (core/inference SideClassifierOptions.crop_scale must match)")
    ap.add_argument("--no-mirror-pairs", dest="mirror_pairs", action="store_false",
                    help="plain batches (default: half the crops and their mirror images, labels flipped)")
    ap.add_argument("--plain", dest="factored", action="store_false",
                    help="one side logit pair learnt from the side label alone (default: the factored "
                         "head, outer side x toe turn, see models.SideClassifier)")
    ap.add_argument("--part-weight", type=float, default=1.0, help="weight of the two part losses")
    ap.add_argument("--part-min-sin", type=float, default=0.0, metavar="S",
                    help="part labels only where both parts are plain (|cos| of the outer side to the "
                         "line of sight and |sin| of the toe turn >= S; SideData.part_min_sin); 0 = all")
    args = ap.parse_args()
    keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    data = SideData(args.train, augment=not args.no_augment, seed=args.seed, crop_scale=args.crop_scale)
    data.mirror_pairs = args.mirror_pairs
    data.part_min_sin = args.part_min_sin
    val = SideData(args.val, augment=False, crop_scale=args.crop_scale) if args.val else None
    model = SideClassifier(width=args.width, factored=args.factored)
    print(f"SideClassifier: {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, 96, 96)) / 1e6:.1f} MFLOPs per 96x96 crop; {len(data)} training shoes", flush=True)
    step, history = fit(model, data, args, lambda m, b: loss(m, b, args.part_weight))

    def held_out():
        acc, outer, toe = accuracy(model, val)
        metrics, text = {"side_acc": acc, "val_shoes": len(val)}, f"held-out side Acc {acc:.4f}"
        if outer is not None:
            metrics.update(outer_part_acc=outer, toe_part_acc=toe)
            text += f" (parts: outer side {outer:.4f}, toe turn {toe:.4f})"
        return metrics, text

    return finish(model, args, step, history, data, name="classifier", title="SideClassifier",
                  input_desc="3x96x96 BGR crop", input_shape=(3, 96, 96), output_name="logits",
                  evaluate=held_out if val is not None else None)

if __name__ == "__main__":
    sys.exit(main())
