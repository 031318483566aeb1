#!/usr/bin/env python3
"""KeyPointLoc(arch="slim" / "lite" / "trim"), the cheaper networks for the server's CPU (models.py): each
exports at opset 10 and OpenCV DNN computes what PyTorch does; a trained base network's
state cuts down to it (slim_state_from_base) with every tensor in place, the hidden
channels kept being those that feed the block's output most; and a warm start from a
base checkpoint (trainer.warm_start) goes through that cut.

usage: slim_keypointloc_test.py WORK_DIR
"""
import os
import shutil
import sys
import unittest

import torch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "training"))
from vton_train.models import KeyPointLoc, count_flops, slim_state_from_base  # noqa: E402
from vton_train.trainer import export_onnx, warm_start  # noqa: E402


def trained_like(model):
    """Weights and batch-norm statistics that are not a fresh init's (no two alike)."""
    torch.manual_seed(0)
    with torch.no_grad():
        for p in model.parameters():
            p.normal_(0, 0.2)
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    return model


class SlimKeyPointLoc(unittest.TestCase):
    work = None

    def test_smaller_and_the_same_output(self):
        base, slim = KeyPointLoc(width=0.75), KeyPointLoc(width=0.75, arch="slim")
        lite = KeyPointLoc(width=0.75, arch="lite")
        flops = {n: count_flops(m, (3, 128, 128)) for n, m in (("base", base), ("lite", lite), ("slim", slim))}
        self.assertLess(flops["slim"], 0.8 * flops["base"])
        self.assertLess(flops["slim"], flops["lite"])
        self.assertLess(flops["lite"], 0.9 * flops["base"])
        x = torch.randn(2, 3, 128, 128)
        for m in (slim, lite):  # 41 maps at stride 4, as the base network's
            self.assertEqual(tuple(m.eval()(x).shape), tuple(base.eval()(x).shape))
        with self.assertRaises(ValueError):
            KeyPointLoc(arch="tiny")

    def test_lite_keeps_stage1_and_the_leg_branch(self):
        base = trained_like(KeyPointLoc(width=0.75)).state_dict()
        cut = slim_state_from_base(base, arch="lite")
        lite = KeyPointLoc(width=0.75, arch="lite")
        lite.load_state_dict(cut, strict=True)
        for k in ("stage1.body.0.0.weight", "leg.2.0.weight", "leg.4.weight"):
            self.assertTrue(torch.equal(cut[k], base[k]), k)
        self.assertTrue(torch.equal(cut["stage4.1.body.0.0.weight"], base["stage4.2.body.0.0.weight"]))

    def test_trim_drops_only_the_residual_blocks(self):
        base = trained_like(KeyPointLoc(width=0.75)).state_dict()
        cut = slim_state_from_base(base, arch="trim")
        trim = KeyPointLoc(width=0.75, arch="trim")
        trim.load_state_dict(cut, strict=True)
        self.assertIsInstance(trim.stage1, torch.nn.Identity)
        self.assertFalse(any(k.startswith("stage1.") for k in cut))
        for k in ("stage2.0.body.0.0.weight", "stage3.1.body.2.0.weight", "leg.2.0.weight", "leg.4.weight"):
            self.assertTrue(torch.equal(cut[k], base[k]), k)  # no channel cut, the leg branch whole
        self.assertTrue(torch.equal(cut["stage4.1.body.0.0.weight"], base["stage4.2.body.0.0.weight"]))
        self.assertLess(count_flops(trim, (3, 128, 128)), count_flops(KeyPointLoc(width=0.75), (3, 128, 128)))

    def test_exports_and_runs_in_opencv(self):
        slim = trained_like(KeyPointLoc(width=0.75, arch="slim"))
        diff = export_onnx(slim, os.path.join(self.work, "slim.onnx"), (3, 128, 128), "maps")
        self.assertLess(diff, 1e-3)

    def test_cut_from_a_base_state(self):
        base = trained_like(KeyPointLoc(width=0.75)).state_dict()
        cut = slim_state_from_base(base)
        slim = KeyPointLoc(width=0.75, arch="slim")
        slim.load_state_dict(cut, strict=True)  # every tensor present, every shape right
        # Moved blocks: the slim stage4.1 is the base's stage4.2, its leg.2 the base's leg.4.
        self.assertTrue(torch.equal(cut["stage4.1.body.2.0.weight"], base["stage4.2.body.2.0.weight"]))
        self.assertTrue(torch.equal(cut["leg.2.weight"], base["leg.4.weight"]))
        # A pruned block: 3/4 of its hidden channels, the highest-scoring, in their order.
        p = "stage2.1.body"
        proj, dw = base[f"{p}.2.0.weight"], base[f"{p}.1.0.weight"]
        score = proj.abs().sum(dim=(0, 2, 3)) * dw.abs().sum(dim=(1, 2, 3))
        keep = torch.sort(torch.topk(score, proj.shape[1] * 3 // 4).indices).values
        self.assertEqual(cut[f"{p}.0.0.weight"].shape[0], len(keep))
        self.assertTrue(torch.equal(cut[f"{p}.0.0.weight"], base[f"{p}.0.0.weight"][keep]))
        self.assertTrue(torch.equal(cut[f"{p}.0.1.running_mean"], base[f"{p}.0.1.running_mean"][keep]))
        self.assertTrue(torch.equal(cut[f"{p}.1.0.weight"], dw[keep]))
        self.assertTrue(torch.equal(cut[f"{p}.2.0.weight"], proj[:, keep]))

    def test_warm_start_from_a_base_checkpoint(self):
        base = trained_like(KeyPointLoc(width=0.75))
        path = os.path.join(self.work, "base_checkpoint.pt")
        torch.save({"model": base.state_dict()}, path)
        slim = KeyPointLoc(width=0.75, arch="slim")
        warm_start(slim, path)
        self.assertTrue(torch.equal(slim.state_dict()["stem.0.weight"], base.state_dict()["stem.0.weight"]))
        self.assertTrue(torch.equal(slim.state_dict()["stage4.1.body.0.0.weight"],
                                    base.state_dict()["stage4.2.body.0.0.weight"]))


if __name__ == "__main__":
    SlimKeyPointLoc.work = sys.argv.pop(1)
    shutil.rmtree(SlimKeyPointLoc.work, ignore_errors=True)
    os.makedirs(SlimKeyPointLoc.work)
    torch.set_num_threads(1)
    unittest.main(verbosity=2)
