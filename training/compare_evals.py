#!/usr/bin/env python3
"""The figures that decide a model change, one column per training/eval_candidate.sh folder.

  /usr/bin/python3 training/compare_evals.py runs/eval_shipped runs/eval_5f [...]

Real photos first (AP50, leg mIoU, what the user sees: drawn-on-shoe, median cover, drawn
on nothing; shoes drawn on shoe-free photos), then renders: the network alone (MPJPE, OPA), single frames, and tracked clips
(tracking skips detection, as the server runs). A dash: that split was not measured.
"""
import json
import os
import sys


def tracked(j):
    return [c for c in j["clips"] if c["track_skips_detection"]][-1]["cover"]


ROWS = [
    ("real: AP50", "real", lambda j: j["ap50"]),
    ("real: leg mIoU (in the crop)", "real", lambda j: j["leg_miou"]),
    ("real: drawn-on-shoe", "real", lambda j: j["cover"]["drawn_on_shoe_rate"]),
    ("real: median cover IoU / of the drawn ones", "real",
     lambda j: f"{j['cover']['cover_iou_median']:.3f} / {j['cover']['cover_iou_median_drawn']:.3f}"),
    ("real: drawn / on nothing", "real", lambda j: f"{j['cover']['drawn_shoes']} / {j['cover']['drawn_on_nothing']}"),
    ("shoe-free photos (clothing, held out): drawn on nothing", "negatives",
     lambda j: f"{j['drawn']} of {j['photos']}"),
    ("focus_feet: AP50", "focus", lambda j: j["ap50"]),
    ("focus_feet: poses shown", "focus", lambda j: f"{j['pipeline_shown']} of {j['pipeline_shoes']}"),
    ("test: MPJPE (px, 160 crop) / leg mIoU", "test", lambda j: f"{j['mpjpe_px_160']:.2f} / {j['leg_miou']:.3f}"),
    ("test: OPA mean (deg)", "test", lambda j: j["opa_mean_deg"]),
    ("test: single frames drawn-on-shoe / on nothing", "test",
     lambda j: f"{j['cover']['drawn_on_shoe_rate']:.3f} / {j['cover']['drawn_on_nothing']}"),
    ("test: 4 clips tracked, drawn-on-shoe / median cover", "test",
     lambda j: f"{tracked(j)['drawn_on_shoe_rate']:.3f} / {tracked(j)['cover_iou_median']:.3f}"),
    ("unseen: MPJPE / OPA mean", "unseen", lambda j: f"{j['mpjpe_px_160']:.2f} / {j['opa_mean_deg']:.2f}"),
    ("unseen: single frames drawn-on-shoe", "unseen", lambda j: j["cover"]["drawn_on_shoe_rate"]),
    ("unseen: 2 clips tracked, drawn-on-shoe", "unseen", lambda j: tracked(j)["drawn_on_shoe_rate"]),
    ("demo clip tracked: drawn-on-shoe / on nothing", "demo",
     lambda j: f"{tracked(j)['drawn_on_shoe_rate']:.3f} / {tracked(j)['drawn_on_nothing']}"),
    ("12 more test clips tracked: drawn-on-shoe / on nothing", "clips12",
     lambda j: f"{tracked(j)['drawn_on_shoe_rate']:.3f} / {tracked(j)['drawn_on_nothing']}"),
    ("6 more unseen clips tracked: drawn-on-shoe / on nothing", "clips6u",
     lambda j: f"{tracked(j)['drawn_on_shoe_rate']:.3f} / {tracked(j)['drawn_on_nothing']}"),
]


def value(folder, split, f):
    path = os.path.join(folder, split + ".json")
    if not os.path.exists(path):
        return "-"
    with open(path) as fh:
        j = json.load(fh)
    try:
        v = f(j)
    except (KeyError, IndexError):
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def main():
    folders = sys.argv[1:]
    if not folders:
        sys.exit(__doc__)
    print("| figure | " + " | ".join(os.path.basename(d.rstrip("/")) for d in folders) + " |")
    print("|---|" + "---|" * len(folders))
    for name, split, f in ROWS:
        print(f"| {name} | " + " | ".join(value(d, split, f) for d in folders) + " |")


if __name__ == "__main__":
    main()
