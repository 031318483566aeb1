#!/usr/bin/env python3
"""The pipeline's own false boxes on a real split, as KeyPointLoc negatives.

  build/release/tools/vton-infer --images data/ccp/train/images --out infer.json
  /usr/bin/python3 training/mine_false_boxes.py --index data/ccp/train/index.json --infer infer.json \
      --out data/ccp/train/false_boxes.json

A detection of vton-infer (every shoe it reports, shown or hidden) is a false box when it
overlaps no labelled shoe (IoU < --max-iou, and under --max-covered of every shoe box inside
it) and holds under --max-shoe-pixels of the image's shoe_mask. The output index has the split's images
with those boxes as shoes marked "negative": true (and side "unknown"; the images' shoe masks
are left out, since their labels would name the wrong shoes): KeyPointLocData crops
them as it crops shoes, with all heatmaps zero and every keypoint weighted, so that KeyPointLoc
learns to be unsure on what the detector mistakes for a shoe (trousers, bags, dark corners).
Shown boxes, the ones a user would see drawn on nothing, are listed first in the summary.
"""
import argparse
import json
import os
import sys

import cv2
import numpy as np


def iou(a, b):
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / max(1e-6, a[2] * a[3] + b[2] * b[3] - inter), inter / max(1e-6, b[2] * b[3])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--index", required=True, help="the real split's index.json (with shoe masks)")
    ap.add_argument("--infer", required=True, help="vton-infer's results on the split's images")
    ap.add_argument("--out", required=True, help="the negatives' index, next to --index")
    ap.add_argument("--max-iou", type=float, default=0.1)
    ap.add_argument("--max-covered", type=float, default=0.2)
    ap.add_argument("--max-shoe-pixels", type=float, default=0.05)
    args = ap.parse_args()
    if os.path.dirname(os.path.abspath(args.out)) != os.path.dirname(os.path.abspath(args.index)):
        ap.error("--out must be in the folder of --index (its paths are relative)")
    root = os.path.dirname(os.path.abspath(args.index))
    with open(args.index) as f:
        index = json.load(f)
    for name in ("max_iou", "max_covered", "max_shoe_pixels"):
        if not 0 <= getattr(args, name) <= 1:
            ap.error(f"--{name.replace('_', '-')} must be in [0, 1], got {getattr(args, name)}")
    with open(args.infer) as f:
        frames = {}
        for fr in json.load(f)["frames"]:
            name = os.path.basename(fr["name"])
            if name in frames:
                sys.exit(f"mine_false_boxes: {args.infer}: two frames named {name!r} (results are matched by file name)")
            frames[name] = fr
    images, counts = [], {"shown": 0, "held": 0, "hidden": 0}
    detections = kept = 0
    for i, im in enumerate(index["images"]):
        if i % 500 == 0:
            print(f"mine_false_boxes: image {i} of {len(index['images'])}, {kept} false boxes so far", flush=True)
        fr = frames.get(os.path.basename(im["file"]))
        if fr is None:
            continue
        truth = [s["box"] for s in im["shoes"]]
        shoe_mask = None
        negatives = []
        for s in fr["shoes"]:
            detections += 1
            b = s["box"]
            if any(iou(b, t)[0] >= args.max_iou or iou(b, t)[1] > args.max_covered for t in truth):
                continue
            if im.get("shoe_mask"):
                if shoe_mask is None:
                    shoe_mask = cv2.imread(os.path.join(root, im["shoe_mask"]), cv2.IMREAD_GRAYSCALE)
                    if shoe_mask is None:
                        sys.exit(f"mine_false_boxes: cannot read {os.path.join(root, im['shoe_mask'])}")
                h, w = shoe_mask.shape
                x0, y0 = min(w, max(0, int(b[0]))), min(h, max(0, int(b[1])))
                x1, y1 = min(w, max(0, int(b[0] + b[2]) + 1)), min(h, max(0, int(b[1] + b[3]) + 1))
                patch = shoe_mask[y0:y1, x0:x1]
                if patch.size and (patch > 0).mean() > args.max_shoe_pixels:
                    continue
            negatives.append({"box": b, "side": "unknown", "track": len(negatives), "asset": "real",
                              "variant": "", "negative": True, "display": s["display"]})
            counts[s["display"]] = counts.get(s["display"], 0) + 1
        if negatives:
            kept += len(negatives)
            out = {k: v for k, v in im.items() if k not in ("shoes", "shoe_mask", "shoe_labels", "shoe_silhouettes")}
            out["shoes"] = negatives
            images.append(out)
    with open(args.out, "w") as f:
        json.dump({"format": "vton-dataset/1", "split": index.get("split", "") + "_false_boxes", "fps": 0,
                   "images": images}, f)
    print(f"mine_false_boxes: {detections} detections on {len(index['images'])} images: {kept} false boxes "
          f"({counts['shown']} shown, {counts['held']} held, {counts['hidden']} hidden) in {len(images)} images; "
          f"wrote {args.out}")


if __name__ == "__main__":
    main()
