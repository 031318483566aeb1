#!/usr/bin/env python3
"""The exact ONNX rewrite for OpenCV's fast depthwise path (vton_train.fast_depthwise):
the rewritten graph computes what the exported one does in OpenCV DNN, at the trained
input size and at others, at several batch sizes; it is idempotent; the shipped models
have it.

usage: fast_depthwise_test.py WORK_DIR
"""
import os
import shutil
import sys
import unittest

import cv2
import numpy as np
import onnx
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "training"))
from vton_train.fast_depthwise import widen_small_depthwise  # noqa: E402
from vton_train.models import KeyPointLoc, ShoeDetector, SideClassifier  # noqa: E402


def opencv(path, x):
    net = cv2.dnn.readNetFromONNX(path)
    net.setInput(x)
    return net.forward()


class FastDepthwise(unittest.TestCase):
    work = None

    def export_both(self, name, model, size):
        torch.manual_seed(0)
        for m in model.modules():  # batch-norm statistics that are not the identity
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
        model.eval()
        plain = os.path.join(self.work, name + "_plain.onnx")
        fast = os.path.join(self.work, name + "_fast.onnx")
        torch.onnx.export(model, torch.randn(2, 3, size, size), plain, opset_version=10, input_names=["image"],
                          output_names=["out"], dynamic_axes={"image": {0: "batch"}, "out": {0: "batch"}})
        graph = onnx.load(plain)
        n = widen_small_depthwise(graph)
        onnx.save(graph, fast)
        return plain, fast, n, model

    def check(self, name, model, size, expected, other_sizes):
        plain, fast, n, model = self.export_both(name, model, size)
        self.assertEqual(n, expected)
        rng = np.random.default_rng(0)
        for s in [size] + other_sizes:
            for batch in (1, 3):
                x = rng.standard_normal((batch, 3, s, s)).astype(np.float32)
                a, b = opencv(plain, x), opencv(fast, x)
                self.assertEqual(a.shape, b.shape, f"{name} at {s}, batch {batch}")
                self.assertLess(float(np.abs(a - b).max()), 1e-4, f"{name} at {s}, batch {batch}")
                with torch.no_grad():
                    ref = model(torch.from_numpy(x)).numpy()
                self.assertLess(float(np.abs(b - ref).max()), 1e-3, f"{name} at {s}, batch {batch} vs PyTorch")
        again = onnx.load(fast)
        self.assertEqual(widen_small_depthwise(again), 0)  # idempotent

    def test_detector(self):  # stride-1 depthwise at 16 x 16 (padding only) and 8 x 8 (padding and slice)
        self.check("detector", ShoeDetector(width=0.75), 128, 4, [160, 96])

    def test_keypointloc(self):  # stride-1 depthwise at 10 x 10
        self.check("keypointloc", KeyPointLoc(width=0.75), 160, 2, [128, 192])

    def test_side_classifier_has_none(self):  # its small maps are stride 2, already fast
        self.check("classifier", SideClassifier(width=0.5), 96, 0, [])

    def test_hand_built_graph_branches(self):
        """The branches no network has: a convolution with two consumers (slice straight
        after it), one whose ReLU is a graph output, one that is itself a graph output."""
        from onnx import TensorProto, helper, numpy_helper
        rng = np.random.default_rng(2)
        c, h = 8, 6
        inits = []
        for k in ("a", "b", "d"):
            inits += [numpy_helper.from_array(rng.standard_normal((c, 1, 3, 3)).astype(np.float32), f"w{k}"),
                      numpy_helper.from_array(rng.standard_normal(c).astype(np.float32), f"b{k}")]
        dw = dict(group=c, kernel_shape=[3, 3], pads=[1, 1, 1, 1])
        nodes = [helper.make_node("Conv", ["x", "wa", "ba"], ["a"], **dw),  # two consumers
                 helper.make_node("Relu", ["a"], ["ra"]),
                 helper.make_node("Add", ["a", "ra"], ["s"]),
                 helper.make_node("Conv", ["s", "wb", "bb"], ["b"], **dw),  # its ReLU is an output
                 helper.make_node("Relu", ["b"], ["out1"]),
                 helper.make_node("Conv", ["out1", "wd", "bd"], ["out2"], **dw)]  # itself an output
        shape = [1, c, h, h]
        graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)],
                                  [helper.make_tensor_value_info(n, TensorProto.FLOAT, shape) for n in ("out1", "out2")],
                                  inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 10)])
        plain = os.path.join(self.work, "hand_plain.onnx")
        fast = os.path.join(self.work, "hand_fast.onnx")
        onnx.save(model, plain)
        self.assertEqual(widen_small_depthwise(model), 3)
        onnx.save(model, fast)
        x = rng.standard_normal(shape).astype(np.float32)
        for out in ("out1", "out2"):
            outs = []
            for p in (plain, fast):
                net = cv2.dnn.readNetFromONNX(p)
                net.setInput(x)
                outs.append(net.forward(out))
            self.assertEqual(outs[0].shape, outs[1].shape, out)
            self.assertLess(float(np.abs(outs[0] - outs[1]).max()), 1e-4, out)

    def test_shipped_models_are_rewritten(self):
        for name in ("detector", "classifier", "keypointloc"):
            graph = onnx.load(os.path.join(ROOT, "assets", "models", name + ".onnx"))
            self.assertEqual(widen_small_depthwise(graph), 0, f"{name}.onnx has small depthwise convolutions left")


if __name__ == "__main__":
    FastDepthwise.work = sys.argv.pop(1)
    shutil.rmtree(FastDepthwise.work, ignore_errors=True)
    os.makedirs(FastDepthwise.work)
    torch.set_num_threads(1)
    unittest.main(verbosity=2)
