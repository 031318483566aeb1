#!/usr/bin/env python3
"""Copies a trained model into assets/models/ with its model card (Markdown).

  /usr/bin/python3 training/model_card.py RUN_DIR [--assets assets/models] [--notes TEXT]

Reads RUN_DIR/summary.json (written by the train_*.py scripts).
"""
import argparse
import json
import os
import shutil

ap = argparse.ArgumentParser()
ap.add_argument("run")
ap.add_argument("--assets", default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  "assets", "models"))
ap.add_argument("--notes", default="")
args = ap.parse_args()
with open(os.path.join(args.run, "summary.json")) as f:
    s = json.load(f)
os.makedirs(args.assets, exist_ok=True)
name = s["model"]
shutil.copy(s["onnx"], os.path.join(args.assets, name + ".onnx"))
metrics = {k: s[k] for k in ("ap50", "side_acc", "mpjpe_px_160", "leg_miou") if k in s}
lines = [
    f"# {name}.onnx — model card", "",
    f"- **Input:** {s['input']}, normalized (x / 255 - 0.5) / 0.25; dynamic batch; ONNX opset 10.",
    f"- **Size:** {s['parameters'] / 1e3:.1f} K parameters, {s['mflops']:.1f} MFLOPs per input.",
    f"- **Trained on:** {', '.join(s['train'])} ({s['train_samples']} training samples: shoes for the crop "
    f"networks, frames for the detector), {s['steps']} steps of batch {s['batch']} "
    f"({s['steps'] * s['batch']} samples drawn), by training/train_{name}.py.",
    f"- **Final training loss:** {s['final_loss']:.4f}." if s.get("final_loss") is not None else "",
    f"- **Held-out metrics** ({', '.join(s.get('val', []))}): "
    + (", ".join(f"{k} = {v:.4f}" for k, v in metrics.items()) if metrics else "none") + ".",
    f"- **OpenCV DNN vs PyTorch:** max |diff| = {s['opencv_max_diff']:.2e}.",
    f"- **Date:** {s['date']}.",
]
if args.notes:
    lines += ["", args.notes]
with open(os.path.join(args.assets, name + ".md"), "w") as f:
    f.write("\n".join(l for l in lines if l is not None) + "\n")
print(f"shipped {name}.onnx and {name}.md to {args.assets}")
