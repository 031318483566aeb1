#!/usr/bin/env python3
"""Blends two ONNX models of the same graph by interpolating their weights.

  /usr/bin/python3 training/interpolate_onnx.py A.onnx B.onnx --alpha 0.7 --out blend.onnx

Every floating-point initializer becomes (1 - alpha) * A + alpha * B; the graph is A's.
For two fine-tunes of one network from a common ancestor (here the synthetic-only
detector and its sim-to-real fine-tune) this is weight-space ensembling (WiSE-FT,
Wortsman et al., CVPR 2022): the blend often keeps most of what the fine-tune gained on
the new domain and most of what the ancestor had on the old one, at no cost per frame.
The batch norms of the shipped models are folded into their convolutions, so this
blends the folded weights. The result is checked in OpenCV DNN.
"""
import argparse
import sys

import numpy as np
import onnx
import onnx.numpy_helper


def blend(a_path, b_path, alpha):
    a, b = onnx.load(a_path), onnx.load(b_path)
    wb = {i.name: onnx.numpy_helper.to_array(i) for i in b.graph.initializer}
    if len(wb) != len(a.graph.initializer):
        sys.exit(f"{a_path} has {len(a.graph.initializer)} weights, {b_path} has {len(wb)}: not the same graph")
    blended = 0
    for init in a.graph.initializer:
        x = onnx.numpy_helper.to_array(init)
        y = wb.get(init.name)
        if y is None or y.shape != x.shape or y.dtype != x.dtype:
            sys.exit(f"weight {init.name}: {x.shape} in {a_path}, "
                     f"{None if y is None else y.shape} in {b_path}: not the same graph")
        if np.issubdtype(x.dtype, np.floating):
            init.CopyFrom(onnx.numpy_helper.from_array(((1 - alpha) * x + alpha * y).astype(x.dtype), init.name))
            blended += 1
        elif not np.array_equal(x, y):
            sys.exit(f"integer weight {init.name} differs between the two models")
    return a, blended


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="the model at alpha 0")
    ap.add_argument("b", help="the model at alpha 1")
    ap.add_argument("--alpha", type=float, required=True, help="weight of B, in [0, 1]")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    if not 0.0 <= args.alpha <= 1.0:
        ap.error(f"--alpha must be in [0, 1], got {args.alpha}")
    model, n = blend(args.a, args.b, args.alpha)
    onnx.checker.check_model(model)
    onnx.save(model, args.out)
    import cv2
    cv2.dnn.readNetFromONNX(args.out)  # raises if OpenCV cannot import it
    print(f"{args.out}: {n} weights blended, {1 - args.alpha:g} x {args.a} + {args.alpha:g} x {args.b}; loads in OpenCV DNN")


if __name__ == "__main__":
    main()
