#!/usr/bin/env python3
"""Shoes drawn on photos with no shoe in them: what a user would see drawn on nothing.

  build/release/tools/vton-infer --images data/clothing/negatives/images --out infer.json [--keypointloc F]
  /usr/bin/python3 training/count_drawn_on_negatives.py --index data/clothing/negatives/test_part.json --infer infer.json [--json F]

--index: a split whose images hold no shoe ("shoes": [], labels.boxes true; convert_clothing.py's
negatives). Prints the drawn (shown or held) and hidden shoes per image, over the index's images only,
so that a held-out part (one not mined for training negatives) can be measured.
"""
import argparse
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--index", required=True)
    ap.add_argument("--infer", required=True)
    ap.add_argument("--json", help="also write the counts as JSON (training/compare_evals.py reads it)")
    args = ap.parse_args()
    try:
        index, infer = json.load(open(args.index)), json.load(open(args.infer))
    except (OSError, ValueError) as e:
        sys.exit(f"count_drawn_on_negatives: {e}")
    if not index.get("labels", {}).get("boxes") or any(im["shoes"] for im in index["images"]):
        sys.exit(f"count_drawn_on_negatives: {args.index} is not a split of shoe-free photos")
    wanted = {os.path.basename(im["file"]) for im in index["images"]}
    frames = [f for f in infer["frames"] if f["name"] in wanted]
    if len(frames) != len(wanted):
        sys.exit(f"count_drawn_on_negatives: {args.infer} has {len(frames)} of the index's {len(wanted)} images")
    drawn = sum(s.get("display") in ("shown", "held") for f in frames for s in f["shoes"])
    hidden = sum(s.get("display") == "hidden" for f in frames for s in f["shoes"])
    with_drawn = sum(any(s.get("display") in ("shown", "held") for s in f["shoes"]) for f in frames)
    print(f"{len(frames)} shoe-free photos: {drawn} shoes drawn on nothing ({drawn / len(frames):.3f} per photo, "
          f"on {with_drawn} photos), {hidden} more found and hidden by the rules")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"photos": len(frames), "drawn": drawn, "photos_with_drawn": with_drawn, "hidden": hidden}, f)


if __name__ == "__main__":
    main()
