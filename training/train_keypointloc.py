#!/usr/bin/env python3
"""Trains KeyPointLoc (paper sec. 3.4) on the DESIGN.md dataset format, exports ONNX.

  /usr/bin/python3 training/train_keypointloc.py --train data/train/index.json \
      [--val data/test/index.json] --out runs/keypointloc [--steps 29000] [--batch 32] [--input-size 160]

Resumes from OUT/checkpoint.pt when it exists (same command again), shows progress,
writes OUT/loss.png, exports OUT/keypointloc.onnx (opset 10, dynamic batch) and checks
that OpenCV's DNN loads it and agrees with PyTorch.
Loss: lambda_k * L_keyp (eq. 4, Gaussian-heatmap L2) + lambda_s * L_seg (cross-entropy
of the leg mask), lambda = 0.5 / 0.5 as in the paper. One change to eq. 4: pixels near a
keypoint weigh (1 + fg_weight * G) (default 10). The minimum is the same, but plain L2
sits for thousands of steps at "all heatmaps zero" (a 4 % foreground); measured on 1200
shoes, 250 steps: held-out MPJPE 65.3 px plain vs 34.4 px weighted.
"""
import argparse
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vton_train.dataset import KeyPointLocData  # noqa: E402
from vton_train.keypoints import decode_heatmaps  # noqa: E402
from vton_train.models import KeyPointLoc, count_flops, count_parameters  # noqa: E402
from vton_train.trainer import DEVICE, add_common_args, finish, fit, keep_freed_memory  # noqa: E402


def heatmap_l2(heat, target, w, fg_weight):
    """Eq. 4: the squared error summed over each heatmap's pixels, weighted by w per
    keypoint; pixels near a keypoint count (1 + fg_weight * G) times (same minimum)."""
    if fg_weight:
        w = w * (1 + fg_weight * target.clamp(min=0))
    return ((heat - target) ** 2 * w).sum(dim=(2, 3)).mean()


def losses(out, batch, fg_weight=0.0):
    heat = out[:, :40]
    target = torch.from_numpy(batch["heatmaps"])
    w = torch.from_numpy(batch["weights"])[:, :, None, None]
    l_keyp = heatmap_l2(heat, target, w, fg_weight)
    valid = torch.from_numpy(batch["leg_valid"])[:, None, None].expand_as(out[:, 40])
    l_seg = (F.binary_cross_entropy_with_logits(out[:, 40], torch.from_numpy(batch["leg"]), reduction="none")
             * valid).sum() / valid.sum().clamp(min=1)
    return 0.5 * l_keyp + 0.5 * l_seg, l_keyp.item(), l_seg.item()


def evaluate(model, data, batch_size=32):
    """MPJPE (px in a 160 crop whatever the input size, visible keypoints) and leg-mask IoU
    on un-augmented crops."""
    model.eval()
    errs, inter, union = [], 0.0, 0.0
    with torch.no_grad():
        for s in range(0, len(data), batch_size):
            b = data.batch(range(s, min(len(data), s + batch_size)))
            out = model(torch.from_numpy(b["image"])).numpy()
            pts, _ = decode_heatmaps(out[:, :40])
            vis = b["visible"] > 0
            errs.append(np.linalg.norm(pts - b["keypoints"], axis=-1)[vis])
            pred = out[:, 40] > 0
            truth = b["leg"] > 0.5
            inter += (pred & truth).sum()
            union += (pred | truth).sum()
    model.train()
    e = np.concatenate(errs) * (160.0 / data.size) if errs else np.zeros(0)
    return float(e.mean()) if e.size else float("nan"), float(inter / union) if union else 1.0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_args(ap, steps=29000, batch=32, lr=2e-3, width=0.75)
    ap.add_argument("--strong", type=float, default=0.0, metavar="P",
                    help="share of crops with strong photometric augmentation (sim-to-real)")
    ap.add_argument("--negatives", type=float, default=0.0, metavar="P",
                    help="share of samples cropped off the shoe (up the leg, beside it) with no keypoint: "
                         "KeyPointLoc learns to be unsure there (issue 27)")
    ap.add_argument("--drift", type=float, default=0.0, metavar="P",
                    help="share of shoe crops shifted 0.2-0.38 box sizes off their box (up the leg or aside), the "
                         "keypoints labelled where the shoe is: a drifted tracked box still finds its shoe (issue 27)")
    ap.add_argument("--fg-weight", type=float, default=10.0,
                    help="heatmap pixels count (1 + w * G) times in eq. 4 (0 = the paper's plain sum)")
    ap.add_argument("--input-size", type=int, default=160, metavar="N",
                    help="the crop's side (a multiple of 16, the network's stride; the C++ KeyPointLoc reads it "
                         "from the model)")
    ap.add_argument("--arch", choices=KeyPointLoc.ARCHS, default="base",
                    help="base (the paper-sized network), lite, slim or trim (fewer blocks and channels for the server's "
                         "CPU; --init from a base run's checkpoint cuts them down, see models.KeyPointLoc)")
    ap.add_argument("--teacher", metavar="CHECKPOINT",
                    help="distillation: a trained base KeyPointLoc's checkpoint whose maps the network also learns "
                         "(weighted MSE on the heatmaps, cross-entropy on its leg probabilities)")
    ap.add_argument("--teacher-weight", type=float, default=1.0, metavar="W",
                    help="weight of the teacher's terms against the labels' (with --teacher)")
    args = ap.parse_args()
    if args.input_size < 64 or args.input_size % 16:
        ap.error(f"--input-size must be a multiple of 16 and >= 64, got {args.input_size}")
    size = args.input_size
    keep_freed_memory()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    data = KeyPointLocData(args.train, size=size, augment=not args.no_augment, seed=args.seed,
                          strong=args.strong, negatives=args.negatives, drift=args.drift)
    vals = [(p, KeyPointLocData([p], size=size, augment=False)) for p in args.val]
    model = KeyPointLoc(width=args.width, arch=args.arch)
    print(f"KeyPointLoc ({args.arch}): {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, size, size)) / 1e6:.1f} MFLOPs per {size}x{size} crop; "
          f"{len(data)} training shoes; device {DEVICE}, {args.threads} threads", flush=True)

    teacher = None
    if args.teacher:
        teacher = KeyPointLoc(width=args.width)
        ck = torch.load(args.teacher, map_location="cpu")
        teacher.load_state_dict(ck.get("model", ck))
        teacher.to(DEVICE).eval()
        for p in teacher.parameters():
            p.requires_grad_(False)
        print(f"distilling from {args.teacher} (weight {args.teacher_weight})", flush=True)

    def step_loss(m, b):
        x = torch.from_numpy(b["image"]).to(DEVICE)
        out = m(x).cpu()
        loss, lk, ls = losses(out, b, args.fg_weight)
        if teacher is None:
            return loss, f" (keyp {lk:.3f}, seg {ls:.3f})"
        with torch.no_grad():
            t = teacher(x).cpu()
        tk = heatmap_l2(out[:, :40], t[:, :40], 1.0, args.fg_weight)  # eq. 4 around the teacher's peaks
        tsg = F.binary_cross_entropy_with_logits(out[:, 40], torch.sigmoid(t[:, 40]))
        loss = loss + args.teacher_weight * (0.5 * tk + 0.5 * tsg)
        return loss, f" (keyp {lk:.3f}, seg {ls:.3f}, teacher keyp {tk.item():.3f}, seg {tsg.item():.3f})"

    step, history = fit(model, data, args, step_loss)
    def held_out():  # per held-out split (synthetic and real apart; real has no keypoints)
        per = {p: evaluate(model, v) for p, v in vals}
        mpjpe, miou = next(iter(per.values()))
        return ({"mpjpe_px_160": mpjpe, "leg_miou": miou, "val_shoes": sum(len(v) for _, v in vals),
                 "by_split": {p: {"mpjpe_px_160": a, "leg_iou": b} for p, (a, b) in per.items()}},
                "held-out " + "; ".join(f"MPJPE {a:.2f} px, leg IoU {b:.3f} ({p})" for p, (a, b) in per.items()))

    return finish(model, args, step, history, data, name="keypointloc", title="KeyPointLoc",
                  input_desc=f"3x{size}x{size} BGR crop", input_shape=(3, size, size), output_name="maps",
                  evaluate=held_out if vals else None)

if __name__ == "__main__":
    sys.exit(main())
