#!/usr/bin/env python3
"""Whether two training/eval_candidate.sh folders hold the same results, timings aside: the
check that a change meant to leave behaviour alone (a refactor) did (issue 30).

  training/eval_candidate.sh runs/eval_before        # on the commit before the change
  training/eval_candidate.sh runs/eval_after         # on the change
  /usr/bin/python3 training/same_evals.py runs/eval_before runs/eval_after

Prints one line per split and, for a split that differs, every value that changed (its
path in the JSON report, before, after). Exits 1 when any split differs. Timings
(ms_per_frame and other *_ms / *_us / time keys) are left out: they differ run to run.
"""
import json
import os
import re
import sys

SPLITS = ["real", "focus", "test", "unseen", "demo", "clips12", "clips6u", "negatives"]
TIMING = re.compile(r"(^|_)ms($|_)|_us$|time|seconds")


def strip(x):
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if not TIMING.search(k)}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x


def differences(a, b, path=""):
    if type(a) is not type(b):
        yield path, a, b
    elif isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            yield from differences(a.get(k), b.get(k), f"{path}.{k}")
    elif isinstance(a, list):
        if len(a) != len(b):
            yield f"{path} (length)", len(a), len(b)
        else:
            for i, (u, v) in enumerate(zip(a, b)):
                yield from differences(u, v, f"{path}[{i}]")
    elif a != b:
        yield path, a, b


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    before, after = sys.argv[1:]
    differ = compared = 0
    for split in SPLITS:
        pa, pb = (os.path.join(d, f"{split}.json") for d in (before, after))
        if not (os.path.exists(pa) and os.path.exists(pb)):
            print(f"{split}: not in both folders, skipped")
            continue
        compared += 1
        diffs = list(differences(strip(json.load(open(pa))), strip(json.load(open(pb)))))
        if not diffs:
            print(f"{split}: the same")
            continue
        differ += 1
        print(f"{split}: {len(diffs)} values differ")
        for path, a, b in diffs[:40]:
            print(f"  {path}: {a} -> {b}")
    print(f"same_evals: {compared - differ} of {compared} splits the same (timings aside)")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
