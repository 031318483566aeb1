#!/usr/bin/env python3
"""A few training steps of KeyPointLoc, the side classifier and the detector on a tiny synthetic dataset lower the loss, resume
from the checkpoint, warm-start a new run from another (--init), and export an ONNX model that OpenCV's DNN loads and agrees with.

usage: train_smoke_test.py DATASET_INDEX WORK_DIR
"""
import json
import os
import re
import shutil
import subprocess
import sys
import unittest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "training", "train_keypointloc.py")
CLASSIFIER = os.path.join(ROOT, "training", "train_classifier.py")
DETECTOR = os.path.join(ROOT, "training", "train_detector.py")


class KeyPointLocSmoke(unittest.TestCase):
    index, work = None, None

    def run_train(self, steps):
        cmd = [sys.executable, SCRIPT, "--train", self.index, "--val", self.index, "--out", self.work,
               "--steps", str(steps), "--batch", "8", "--log-every", "5", "--no-augment", "--threads", "2"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        return p.stdout

    def test_trains_resumes_and_exports(self):
        shutil.rmtree(self.work, ignore_errors=True)
        out = self.run_train(25)
        m = re.search(r"loss ([0-9.]+) -> ([0-9.]+)", out)
        self.assertIsNotNone(m, out)
        first, last = float(m.group(1)), float(m.group(2))
        self.assertLess(last, 0.95 * first, out)  # the loss really went down (17.3 -> 15.3 measured)
        self.assertIn("K parameters", out)
        self.assertIn("MFLOPs", out)
        diff = float(re.search(r"max \|diff\| = ([0-9.e+-]+)", out).group(1))
        self.assertLess(diff, 1e-3)
        self.assertTrue(os.path.exists(os.path.join(self.work, "loss.png")))
        # The same command resumes where it stopped.
        out2 = self.run_train(30)
        self.assertIn("resumed from", out2)
        self.assertIn("at step 25", out2)

        import cv2  # the exported model runs in OpenCV with a batch of 3
        import numpy as np
        net = cv2.dnn.readNetFromONNX(os.path.join(self.work, "keypointloc.onnx"))
        net.setInput(np.zeros((3, 3, 160, 160), np.float32))
        self.assertEqual(net.forward().shape, (3, 41, 40, 40))


class OtherNetworksSmoke(unittest.TestCase):
    def run_script(self, script, name, steps, batch, onnx, extra=()):
        work = KeyPointLocSmoke.work + "_" + name
        shutil.rmtree(work, ignore_errors=True)
        cmd = [sys.executable, script, "--train", KeyPointLocSmoke.index, "--val", KeyPointLocSmoke.index,
               "--out", work, "--steps", str(steps), "--batch", str(batch), "--log-every", "5", "--no-augment",
               "--threads", "2"] + list(extra)
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        m = re.search(r"loss ([0-9.]+) -> ([0-9.]+)", p.stdout)
        self.assertLess(float(m.group(2)), float(m.group(1)), p.stdout)
        diff = float(re.search(r"max \|diff\| = ([0-9.e+-]+)", p.stdout).group(1))
        self.assertLess(diff, 1e-3)
        self.assertTrue(os.path.exists(os.path.join(work, onnx)))

    def test_classifier(self):
        self.run_script(CLASSIFIER, "classifier", 40, 16, "classifier.onnx")

    def test_detector(self):
        self.run_script(DETECTOR, "detector", 20, 8, "detector.onnx")

    def test_keypointloc_at_another_crop_size(self):
        """--input-size trains and exports KeyPointLoc at another crop (the file declares it; C++ reads it)."""
        self.run_script(SCRIPT, "keypointloc_96", 12, 4, "keypointloc.onnx", ["--input-size", "96"])
        import cv2
        import numpy as np
        import onnx
        path = os.path.join(KeyPointLocSmoke.work + "_keypointloc_96", "keypointloc.onnx")
        dims = [d.dim_value for d in onnx.load(path).graph.input[0].type.tensor_type.shape.dim]
        self.assertEqual(dims[1:], [3, 96, 96])
        net = cv2.dnn.readNetFromONNX(path)
        net.setInput(np.zeros((2, 3, 96, 96), np.float32))
        self.assertEqual(net.forward().shape, (2, 41, 24, 24))
        bad = subprocess.run([sys.executable, SCRIPT, "--train", KeyPointLocSmoke.index, "--out", path + "_bad",
                              "--input-size", "100"], capture_output=True, text=True, timeout=600)
        self.assertNotEqual(bad.returncode, 0)
        self.assertIn("--input-size must be a multiple of 16", bad.stderr)

    def test_warm_start(self):
        """--init copies every matching tensor into a new run, and refuses another network's checkpoint."""
        self.run_script(DETECTOR, "detector_stage1", 10, 4, "detector.onnx")
        source = os.path.join(KeyPointLocSmoke.work + "_detector_stage1", "checkpoint.pt")
        work = KeyPointLocSmoke.work + "_detector_stage2"
        shutil.rmtree(work, ignore_errors=True)
        base = ["--train", KeyPointLocSmoke.index, "--out", work, "--steps", "2", "--batch", "4", "--threads", "2",
                "--init", source]
        p = subprocess.run([sys.executable, DETECTOR] + base, capture_output=True, text=True, timeout=600)
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        self.assertRegex(p.stdout, r"warm start from .*: (\d+) of \1 tensors copied; new: none")
        with open(os.path.join(work, "summary.json")) as f:
            self.assertEqual(json.load(f)["init"], source)
        wrong = subprocess.run([sys.executable, CLASSIFIER] + base[:3] + [work + "_cls"] + base[4:],
                               capture_output=True, text=True, timeout=600)
        self.assertNotEqual(wrong.returncode, 0)
        self.assertIn("no tensor matches this network", wrong.stdout + wrong.stderr)


if __name__ == "__main__":
    KeyPointLocSmoke.index, KeyPointLocSmoke.work = sys.argv[1], sys.argv[2]
    unittest.main(argv=sys.argv[:1], verbosity=2)
