#!/usr/bin/env python3
"""The pseudo-labels' error per shoe shape, on renders (where the truth is known).

  /usr/bin/python3 training/pseudo_label_error.py runs/data/test/index.json runs/data/test/pseudo.json

TRUTH is a render split; LABELLED is vton-pseudo-label's output for it (same images, same
order; with --max-images, the first N). For each labelled shoe (keypoints changed by the
labelling): the mean distance of its true-visible keypoints, in px of a 160 crop (the
model cards' unit), and whether the label's side is the true one; per asset, the median
and mean of that error and the share of right sides.
"""
import json
import sys

import numpy as np


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        truth = json.load(f)["images"]
    with open(sys.argv[2]) as f:
        labelled = json.load(f)["images"]
    err, side = {}, {}
    for it, il in zip(truth, labelled):
        for st, sl in zip(it["shoes"], il["shoes"]):
            kt, kl = np.asarray(st["keypoints"], float), np.asarray(sl["keypoints"], float)
            if kt.shape != (40, 3) or kl.shape != (40, 3) or np.allclose(kt[:, :2], kl[:, :2]):
                continue  # not labelled
            visible = kt[:, 2] > 0
            if not visible.any():
                continue
            to_crop = 160.0 / (1.35 * max(st["box"][2], st["box"][3]))
            err.setdefault(st["asset"], []).append(np.linalg.norm(kt[visible, :2] - kl[visible, :2], axis=1).mean() * to_crop)
            side.setdefault(st["asset"], []).append(st["side"] == sl["side"])
    print("| asset | labelled shoes | label error, median / mean (px, 160 crop) | side right |")
    print("|---|---|---|---|")
    for a in sorted(err):
        e = np.asarray(err[a])
        print(f"| {a} | {len(e)} | {np.median(e):.1f} / {e.mean():.1f} | {100 * np.mean(side[a]):.0f} % |")


if __name__ == "__main__":
    main()
