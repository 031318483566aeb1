#!/usr/bin/env python3
"""Copies a trained model into assets/models/ with its model card (Markdown).

  /usr/bin/python3 training/model_card.py RUN_DIR [--assets assets/models]
      [--eval EVAL.json] [--eval-unseen EVAL.json] [--eval-real EVAL.json] [--notes TEXT]

Reads RUN_DIR/summary.json (written by the train_*.py scripts) and, when given, the
vton-eval --json reports of the test, unseen and real splits (C++ pipeline, OpenCV DNN).
The real split (assets/real/ccp_eval) labels boxes and leg masks only: the figures it
cannot measure say "not labelled".
"""
import argparse
import json
import os
import shutil

ap = argparse.ArgumentParser()
ap.add_argument("run")
ap.add_argument("--assets", default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  "assets", "models"))
ap.add_argument("--eval", help="vton-eval --json report on the test split")
ap.add_argument("--eval-unseen", help="vton-eval --json report on the unseen split")
ap.add_argument("--eval-real", help="vton-eval --json report on the real split (assets/real/ccp_eval)")
ap.add_argument("--notes", default="", help="Markdown appended to the card (text, or @FILE)")
ap.add_argument("--status", default="", help="Markdown put first, after the title (text, or @FILE)")
args = ap.parse_args()
with open(os.path.join(args.run, "summary.json")) as f:
    s = json.load(f)
os.makedirs(args.assets, exist_ok=True)
name = s["model"]
shutil.copy(s["onnx"], os.path.join(args.assets, name + ".onnx"))
metrics = {k: s[k] for k in ("ap50", "side_acc", "mpjpe_px_160", "leg_miou") if k in s}

# Which vton-eval figures belong to which network (targets from issue 4 / DESIGN.md).
ROWS = {
    "detector": [("detection AP50", "ap50", "{:.4f}", ">= 0.94 (real: >= 0.6)"),
                 ("recall at the operating threshold", "recall", "{:.3f}", ""),
                 ("false positives per image at the operating threshold", "false_positives_per_image", "{:.3f}", "")],
    "classifier": [("side Acc (true boxes)", "side_acc", "{:.4f}", ">= 0.99"),
                   ("side Acc with the PnP fit of each side's labelling", "side_acc_with_pose", "{:.4f}", ""),
                   ("side Acc, the pipeline's (classifier + pair of feet, one frame)", "side_acc_pipeline", "{:.4f}", "")],
    "keypointloc": [("MPJPE, px in the 160 crop (visible)", "mpjpe_px_160", "{:.2f}", "reported"),
                    ("MPJPE, mm (recovered pose)", "mpjpe_mm", "{:.1f}", "reported"),
                    ("leg mIoU (in the crop)", "leg_miou", "{:.4f}", ">= 0.835"),
                    ("OPA mean, deg (the pipeline's side)", "opa_mean_deg", "{:.2f}", "<= 15"),
                    ("OPA median, deg", "opa_median_deg", "{:.2f}", "")],
}
TARGET_MS = {"detector": 3.0, "classifier": 0.5, "keypointloc": 5.0}


def load(path):
    if not path:
        return None
    with open(path) as f:
        return json.load(f)


test, unseen, real = load(args.eval), load(args.eval_unseen), load(args.eval_real)
# The label each figure needs (vton-eval's *_shoes counts; 0 = the split lacks it).
NEEDS = {"side_acc": "side_shoes", "side_acc_with_pose": "side_shoes", "side_acc_pipeline": "side_shoes",
         "mpjpe_px_160": "keypoint_shoes", "mpjpe_mm": "pose_shoes", "leg_miou": "mask_shoes",
         "opa_mean_deg": "pose_shoes", "opa_median_deg": "pose_shoes"}


def cell(report, key, fmt):
    if not report or key not in report:
        return "–"
    if report.get(NEEDS.get(key, ""), 1) == 0:
        return "not labelled"
    if report[key] is None:  # vton-eval writes null for a figure it could not measure
        return "–"
    return fmt.format(report[key])


def text(arg):
    if arg.startswith("@"):
        with open(arg[1:]) as f:
            return f.read().rstrip("\n")
    return arg


lines = [f"# {name}.onnx — model card", ""]
if args.status:
    lines += [text(args.status), ""]
lines += [
    f"- **Input:** {s['input']}, normalized (x / 255 - 0.5) / 0.25; dynamic batch; ONNX opset 10.",
    f"- **Size:** {s['parameters'] / 1e3:.1f} K parameters, {s['mflops']:.1f} MFLOPs per input.",
    f"- **Trained on:** {', '.join(s['train'])} ({s['train_samples']} training samples: shoes for the crop "
    f"networks, frames for the detector), {s['steps']} steps of batch {s['batch']} "
    f"({s['steps'] * s['batch']} samples drawn), by training/train_{name}.py"
    + (f", warm-started from {s['init']} (the tensors that match; the rest fresh)." if s.get("init") else "."),
    f"- **Final training loss:** {s['final_loss']:.4f}." if s.get("final_loss") is not None else None,
    f"- **Held-out metrics in PyTorch** ({', '.join(s.get('val', []))}): "
    + (", ".join(f"{k} = {v:.4f}" for k, v in metrics.items()) if metrics else "none") + ".",
    f"- **OpenCV DNN vs PyTorch:** max |diff| = {s['opencv_max_diff']:.2e}.",
    f"- **Date:** {s['date']}.",
]
if test:
    lines += ["", "## Measured by vton-eval (C++ pipeline, OpenCV DNN)", "",
              "| metric | synthetic test split | synthetic unseen split | real photos (CCP eval) | target |",
              "|---|---|---|---|---|"]
    for label, key, fmt, target in ROWS.get(name, []):
        lines.append(f"| {label} | {cell(test, key, fmt)} | {cell(unseen, key, fmt)} | {cell(real, key, fmt)} | {target} |")
    lines += ["", f"Test split: {test['images']} images, {test['shoes']} shoes"
              + (f"; unseen split (a catalog shoe and a floor family never trained on): {unseen['images']} images, "
                 f"{unseen['shoes']} shoes" if unseen else "")
              + (f"; real split (`assets/real/ccp_eval`, real street photos framed as phone views of the feet, "
                 f"never trained on): {real['images']} images, {real['shoes']} shoes" if real else "") + "."]
    if name == "keypointloc" and test.get("ablation"):
        lines += ["", "Table 3 (PnP on the first J keypoints, true side): "
                  + ", ".join(f"J = {a['keypoints']}: OPA mean {a['opa_mean_deg']:.2f} deg" for a in test["ablation"])
                  + "."]
    times = [t for t in test.get("timing", []) if t["network"] == name]
    if times:
        lines += ["", f"Inference time (OpenCV DNN, one thread, crop/letterbox included; target "
                  f"<= {TARGET_MS[name]} ms per image): "
                  + ", ".join(f"batch {t['batch']}: {t['ms_per_image']:.2f} ms per image" for t in times) + "."]
if os.path.exists(os.path.join(args.run, "loss.png")):
    shutil.copy(os.path.join(args.run, "loss.png"), os.path.join(args.assets, name + "_loss.png"))
    lines += ["", f"Training loss: `{name}_loss.png`."]
if args.notes:
    lines += ["", text(args.notes)]
with open(os.path.join(args.assets, name + ".md"), "w") as f:
    f.write("\n".join(l for l in lines if l is not None) + "\n")
print(f"shipped {name}.onnx and {name}.md to {args.assets}")
