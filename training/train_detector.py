#!/usr/bin/env python3
"""Trains the shoe detector (anchor-free, 128x128 or --input-size; see vton_train/models.py) and exports ONNX.

  /usr/bin/python3 training/train_detector.py --train data/train/index.json \
      [--val data/test/index.json] --out runs/detector [--steps 35000] [--batch 32]

Loss: penalty-reduced focal loss on the centre heatmap (CenterNet) + L1 on offsets and
log sizes at the centres (+ `--giou W` x the GIoU loss of the decoded boxes there,
Rezatofighi et al. 2019, which weighs a loose box by how much it misses rather than
by its log-size error). Resumes from OUT/checkpoint.pt, shows progress, writes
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


def giou_loss(pred, target, stride=ShoeDetector.STRIDE):
    """Sum of 1 - GIoU between P x 4 predicted and target (offset x, offset y, log w/16,
    log h/16) rows of the same cells, decoded as the C++ detector does."""
    def corners(v):
        cx, cy = v[:, 0] * stride, v[:, 1] * stride
        w, h = torch.exp(v[:, 2].clamp(-6, 6)) * 16, torch.exp(v[:, 3].clamp(-6, 6)) * 16
        return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
    ax0, ay0, ax1, ay1 = corners(pred)
    bx0, by0, bx1, by1 = corners(target)
    inter = (torch.min(ax1, bx1) - torch.max(ax0, bx0)).clamp(min=0) * (torch.min(ay1, by1) - torch.max(ay0, by0)).clamp(min=0)
    union = (ax1 - ax0) * (ay1 - ay0) + (bx1 - bx0) * (by1 - by0) - inter
    hull = (torch.max(ax1, bx1) - torch.min(ax0, bx0)) * (torch.max(ay1, by1) - torch.min(ay0, by0))
    giou = inter / union.clamp(min=1e-6) - (hull - union) / hull.clamp(min=1e-6)
    return (1 - giou).sum()


def loss_fn(out, b, giou=0.0):
    heat = torch.from_numpy(b["heat"])
    mask = torch.from_numpy(b["mask"])
    p = torch.sigmoid(out[:, 0]).clamp(1e-4, 1 - 1e-4)
    pos = heat.eq(1).float()
    focal = -(pos * (1 - p) ** 2 * torch.log(p) + (1 - pos) * (1 - heat) ** 4 * p ** 2 * torch.log(1 - p)).sum()
    n = pos.sum().clamp(min=1)
    target = torch.from_numpy(b["reg"])
    reg = (torch.abs(out[:, 1:] - target) * mask[:, None]).sum() / n
    if giou > 0:
        at = mask.bool()
        reg = reg + giou * giou_loss(out[:, 1:].permute(0, 2, 3, 1)[at], target.permute(0, 2, 3, 1)[at]) / n
    return focal / n + reg


def evaluate(model, data, batch_size=32, input_size=128):
    model.eval()
    dets, truths = [], []
    with torch.no_grad():
        for s in range(0, len(data), batch_size):
            b = data.batch(range(s, min(len(data), s + batch_size)))
            dets += decode(model(torch.from_numpy(b["image"])).numpy(), input_size=input_size)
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
    ap.add_argument("--input-size", type=int, default=128, metavar="N",
                    help="the letterboxed frame's side (a multiple of 16; the C++ detector reads it from the model)")
    ap.add_argument("--expand", type=int, default=4, metavar="E",
                    help="expansion of the stride-16 and stride-8 stages (4: the shipped size; a wider model "
                         "warm-starts from vton_train.widen)")
    ap.add_argument("--giou", type=float, default=0.0, metavar="W",
                    help="weight of the GIoU loss on the boxes at the centres, beside the L1 (0: off)")
    args = ap.parse_args()
    if args.input_size < 32 or args.input_size % 16:
        ap.error(f"--input-size must be a multiple of 16 and >= 32, got {args.input_size}")
    if args.expand < 1:
        ap.error(f"--expand must be >= 1, got {args.expand}")
    if args.giou < 0:
        ap.error(f"--giou must be >= 0, got {args.giou}")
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
    size = args.input_size
    data = DetectionData(args.train, stride=ShoeDetector.STRIDE, size=size, augment=not args.no_augment, seed=args.seed,
                         strong=args.strong, text=args.text, cutouts=cutouts, paste=args.paste)
    vals = [(p, DetectionData([p], stride=ShoeDetector.STRIDE, size=size, augment=False)) for p in args.val]
    model = ShoeDetector(width=args.width, expand=args.expand)
    print(f"ShoeDetector: {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, size, size)) / 1e6:.1f} MFLOPs per {size}x{size} frame; {len(data)} training images",
          flush=True)
    step, history = fit(model, data, args, lambda m, b: (loss_fn(m(torch.from_numpy(b["image"]).to(DEVICE)).cpu(), b, args.giou), ""))

    def held_out():  # AP50 per held-out split (synthetic and real are reported apart)
        per = {p: evaluate(model, v, input_size=size) for p, v in vals}
        first = next(iter(per.values()))
        return ({"ap50": first, "ap50_by_split": per, "val_images": sum(len(v) for _, v in vals)},
                "held-out AP50 " + ", ".join(f"{a:.4f} ({p})" for p, a in per.items()))

    return finish(model, args, step, history, data, name="detector", title="ShoeDetector",
                  input_desc=f"3x{size}x{size} BGR letterboxed frame", input_shape=(3, size, size), output_name="maps",
                  evaluate=held_out if vals else None)

if __name__ == "__main__":
    sys.exit(main())
