#!/usr/bin/env python3
"""Trains the left/right side classifier (paper sec. 3.3) and exports ONNX.

  /usr/bin/python3 training/train_classifier.py --train data/train/index.json \
      [--val data/test/index.json] --out runs/classifier [--steps 5000] [--batch 64]

Resumes from OUT/checkpoint.pt, shows progress, writes OUT/loss.png, exports
OUT/classifier.onnx (opset 10, dynamic batch) and checks it in OpenCV's DNN.
"""
import argparse
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train_keypointloc import plot_losses  # noqa: E402
from vton_train.dataset import SideData  # noqa: E402
from vton_train import write_summary  # noqa: E402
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


def export_onnx(model, path, size=96):
    import cv2
    model.eval()
    x = torch.randn(2, 3, size, size)
    torch.onnx.export(model, x, path, opset_version=10, input_names=["image"], output_names=["logits"],
                      dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}})
    with torch.no_grad():
        ref = model(x).numpy()
    net = cv2.dnn.readNetFromONNX(path)
    net.setInput(x.numpy())
    diff = float(np.abs(net.forward() - ref).max())
    model.train()
    return diff


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", nargs="+", required=True)
    ap.add_argument("--val", nargs="*", default=[])
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--width", type=float, default=0.75, help="channel multiplier")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--no-augment", action="store_true")
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--save-every", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    data = SideData(args.train, augment=not args.no_augment, seed=args.seed)
    val = SideData(args.val, augment=False) if args.val else None
    model = SideClassifier(width=args.width)
    print(f"SideClassifier: {count_parameters(model) / 1e3:.1f} K parameters, "
          f"{count_flops(model, (3, 96, 96)) / 1e6:.1f} MFLOPs per 96x96 crop; {len(data)} training shoes", flush=True)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, args.steps))
    ckpt = os.path.join(args.out, "checkpoint.pt")
    step, history = 0, []
    if os.path.exists(ckpt):
        ck = torch.load(ckpt)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        step, history = ck["step"], ck["history"]
        print(f"resumed from {ckpt} at step {step}", flush=True)

    def save():
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "step": step, "history": history, "args": vars(args)}, ckpt + ".tmp")
        os.replace(ckpt + ".tmp", ckpt)

    rng = np.random.default_rng(args.seed + step)
    data.rng = np.random.default_rng(args.seed + 7919 + step)  # fresh augmentations after a resume
    t0, seen, running = time.time(), 0, []
    while step < args.steps:
        b = data.batch(rng.integers(0, len(data), args.batch))
        loss = F.cross_entropy(model(torch.from_numpy(b["image"])), torch.from_numpy(b["label"]))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        step += 1
        seen += args.batch
        running.append(loss.item())
        if step % args.log_every == 0 or step == args.steps:
            history.append((step, float(np.mean(running))))
            rate = seen / (time.time() - t0)
            print(f"step {step}/{args.steps}  loss {history[-1][1]:.4f}  {rate:.1f} img/s  "
                  f"ETA {(args.steps - step) * args.batch / max(rate, 1e-9) / 60:.1f} min", flush=True)
            running = []
        if step % args.save_every == 0:
            save()
    save()
    plot_losses(history, os.path.join(args.out, "loss.png"))
    path = os.path.join(args.out, "classifier.onnx")
    diff = export_onnx(model, path)
    print(f"exported {path}; OpenCV DNN vs PyTorch max |diff| = {diff:.2e}", flush=True)
    summary = f"SideClassifier after {step} steps: loss {history[0][1]:.4f} -> {history[-1][1]:.4f}" if history else ""
    metrics = {}
    if val is not None:
        acc = accuracy(model, val)
        metrics = {"side_acc": acc, "val": args.val, "val_shoes": len(val)}
        summary += f"; held-out side Acc {acc:.4f}"
    print(summary, flush=True)
    write_summary(args.out, model="classifier", input="3x96x96 BGR crop", onnx=path,
                  parameters=count_parameters(model), mflops=count_flops(model, (3, 96, 96)) / 1e6,
                  steps=step, batch=args.batch, train=args.train, train_shoes=len(data),
                  final_loss=history[-1][1] if history else None, opencv_max_diff=diff, **metrics)
    return 0 if diff < 1e-3 else 1


if __name__ == "__main__":
    sys.exit(main())
