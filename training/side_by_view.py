#!/usr/bin/env python3
"""Side accuracy of classifier ONNX models on a split, by view: all shoes, the plain views,
and those seen from above or end-on (where the part labels of the factored head are near
ties: SideData.part_min_sin). The classifier card's by-view figures come from this.

  /usr/bin/python3 training/side_by_view.py --data DATA/test/index.json \
      assets/models/classifier.onnx [more.onnx ...] [--min-sin 0.2]

Runs OpenCV DNN on SideData's un-augmented crops (not quite the C++ crops of vton-eval,
which may differ by a few thousandths).
"""
import argparse
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vton_train.dataset import SideData  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a dataset index.json with poses")
    ap.add_argument("--min-sin", type=float, default=0.2, help="plain view: both parts at least this far from a tie")
    ap.add_argument("models", nargs="+", help="classifier ONNX files")
    args = ap.parse_args()
    data = SideData([args.data], augment=False)
    data.part_min_sin = args.min_sin
    samples = []
    for i in range(len(data)):
        samples.append(data.sample(i))
        if (i + 1) % 200 == 0 or i + 1 == len(data):
            print(f"\rcrops {i + 1}/{len(data)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    x = np.stack([s["image"] for s in samples])
    y = np.array([s["label"] for s in samples])
    plain = np.array([s["parts_known"] > 0 for s in samples])
    print(f"{args.data}: {len(y)} shoes, {plain.sum()} plain views, {(~plain).sum()} from above or end-on "
          f"(|cos| or |sin| < {args.min_sin})")
    for path in args.models:
        net = cv2.dnn.readNetFromONNX(path)
        net.setInput(x)
        ok = net.forward().argmax(1) == y
        print(f"  {path}: side Acc {ok.mean():.4f}; plain views {ok[plain].mean():.4f}; "
              f"from above or end-on {ok[~plain].mean():.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
