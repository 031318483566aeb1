#!/usr/bin/env python3
"""Real data in the training code: the real evaluation split (assets/real/ccp_eval: unknown
sides, no keypoints, shoe masks) feeds the detector (with strong augmentation, on-screen
text and pasted real shoes), KeyPointLoc (leg masks only) and not the side classifier;
a shipped ONNX model turns back into a PyTorch network that computes the same.

usage: real_data_test.py WORK_DIR
"""
import json
import os
import shutil
import sys
import unittest

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "training"))
from vton_train.dataset import DetectionData, KeyPointLocData, ShoeCutouts, SideData  # noqa: E402

REAL = os.path.join(ROOT, "assets", "real", "ccp_eval", "index.json")


class RealData(unittest.TestCase):
    work = None

    @classmethod
    def setUpClass(cls):
        # A small copy of the real split: 12 frames, plus one with no shoe (a hard negative).
        with open(REAL) as f:
            index = json.load(f)
        index["images"] = index["images"][:12]
        neg = dict(index["images"][0], shoes=[])
        index["images"].append(neg)
        os.makedirs(cls.work, exist_ok=True)
        root = os.path.dirname(REAL)
        for im in index["images"]:
            for k in ("file", "mask", "shoe_mask"):
                im[k] = os.path.join(root, im[k])
        cls.index = os.path.join(cls.work, "index.json")
        with open(cls.index, "w") as f:
            json.dump(index, f)
        cls.frames = index["images"]

    def test_detector_frames_with_pasted_shoes(self):
        cut = ShoeCutouts([self.index], seed=1)
        self.assertGreater(len(cut), 5)
        data = DetectionData([self.index], stride=4, seed=3, strong=1.0, text=1.0, cutouts=cut, paste=1.0)
        plain = DetectionData([self.index], stride=4, augment=False)
        b = data.batch(range(len(data)))
        p = plain.batch(range(len(plain)))
        self.assertEqual(b["image"].shape, (13, 3, 128, 128))
        self.assertTrue(np.isfinite(b["image"]).all())
        # Pasting adds shoes (each with a centre on the heatmap); the negative frame has none
        # of its own.
        self.assertGreater(b["count"].sum(), p["count"].sum())
        self.assertEqual(p["count"][-1], 0)
        self.assertEqual(int(b["mask"].sum()), int(b["count"].sum()))
        self.assertLessEqual(b["count"].max(), 4)

    def test_keypointloc_learns_only_the_leg_from_real_shoes(self):
        data = KeyPointLocData([self.index], seed=0, strong=1.0)
        b = data.batch(range(len(data)))
        self.assertEqual(len(data), sum(len(im["shoes"]) for im in self.frames))
        self.assertEqual(float(b["weights"].sum()), 0.0)  # no keypoints, no keypoint loss
        self.assertEqual(float(b["heatmaps"].sum()), 0.0)
        self.assertTrue((b["leg_valid"] == 1).all())
        self.assertGreater(float(b["leg"].mean()), 0.05)  # the legs above the shoes

    def test_keypointloc_negatives_are_off_every_shoe_and_weighted(self):
        # --negatives 1: every sample a crop moved off the shoes (when one fits), every
        # keypoint weighted (these real shoes have no keypoints: a weighted sample is a
        # negative); its boxes stay off every shoe box (the crop's shoe-pixel limit is
        # not checked here).
        data = KeyPointLocData([self.index], seed=2, negatives=1.0)
        b = data.batch(range(len(data)))
        negative = b["weights"].sum(axis=1) == 40
        self.assertGreater(int(negative.sum()), len(data) // 2)
        self.assertEqual(float(b["weights"][~negative].sum()), 0.0)
        for i in range(len(data)):
            box = data._negative_box(i)
            if box is None:
                continue
            for other in data.items[i][1]["shoes"]:
                bx, by, bw, bh = other["box"]
                ix = max(0.0, min(box[0] + box[2], bx + bw) - max(box[0], bx))
                iy = max(0.0, min(box[1] + box[3], by + bh) - max(box[1], by))
                self.assertLess(ix * iy / (bw * bh), 0.2)
        # A false box (training/mine_false_boxes.py: "negative": true) is cropped where it
        # is and teaches no shoe there; the real shoes beside it still teach only the leg.
        with open(self.index) as f:
            index = json.load(f)
        im = index["images"][0]
        im["shoes"] = im["shoes"] + [{"box": [5, 5, 60, 60], "side": "unknown", "track": 9, "asset": "real",
                                      "variant": "", "negative": True}]
        path = os.path.join(self.work, "false_boxes.json")
        with open(path, "w") as f:
            json.dump({"format": "vton-dataset/1", "split": "x", "fps": 0, "images": [im]}, f)
        data = KeyPointLocData([path], seed=0)
        b = data.batch(range(len(data)))
        self.assertEqual(b["weights"][:-1].sum(), 0.0)
        self.assertEqual(float(b["weights"][-1].sum()), 40.0)
        self.assertEqual(float(b["heatmaps"].sum()), 0.0)

    def test_side_classifier_skips_unknown_sides(self):
        with self.assertRaisesRegex(ValueError, "no shoe with a known side"):
            SideData([self.index])

    def shipped_back_to_pytorch(self, network):
        import subprocess
        out = os.path.join(self.work, network + ".pt")
        p = subprocess.run([sys.executable, "-m", "vton_train.from_onnx", network,
                            os.path.join(ROOT, "assets", "models", network + ".onnx"), out],
                           cwd=os.path.join(ROOT, "training"), capture_output=True, text=True, timeout=300)
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        self.assertIn("max |diff| vs OpenCV", p.stdout)
        self.assertTrue(os.path.exists(out))

    def test_shipped_detector_back_to_pytorch(self):
        self.shipped_back_to_pytorch("detector")

    def test_shipped_classifier_back_to_pytorch(self):  # the factored head and its linear layer
        self.shipped_back_to_pytorch("classifier")


if __name__ == "__main__":
    RealData.work = sys.argv.pop(1)
    shutil.rmtree(RealData.work, ignore_errors=True)
    unittest.main(verbosity=2)
