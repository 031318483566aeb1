#!/usr/bin/env python3
"""The command-line tools' flags (CLI11): for every tool, --help prints the usage and exits 0,
and a bad value of one numeric flag (an unknown flag for the tools that have no numeric
flag) is an error on stderr that names the flag and the value, with exit status 2. No tool
gets past its flags here.

usage: flags_test.py WORK_DIR TOOL...   (each TOOL a path to a vton-* binary)
"""
import os
import subprocess
import sys

# Per tool (the binary's name): a command line that ends in one bad flag or value; the
# flags a tool requires come first, so that only the last one fails. Its error must name
# the flag and the value.
def bad_lines(work):
    existing_file = os.path.abspath(__file__)  # for --index/--data: never read, parsing fails first
    return {
        "vton-annotate-view": ["--index", existing_file, "--sheet", os.path.join(work, "s.png"), "--count", "abc"],
        "vton-catalog": ["--out", os.path.join(work, "catalog"), "--no-such-flag"],
        "vton-eval": ["--data", existing_file, "--max-images", "-1"],
        "vton-geometry-demo": ["--seconds", "0"],
        "vton-infer": ["--images", work, "--out", os.path.join(work, "x.json"), "--sheet-count", "401"],
        "vton-keypoints": ["--no-such-flag"],
        "vton-pnp-accuracy": ["--views", "many"],
        "vton-pseudo-label": ["--data", existing_file, "--out", os.path.join(work, "p.json"), "--min-iou", "2"],
        "vton-render-preview": ["--out", os.path.join(work, "p.png"), "--no-such-flag"],
        "vton-synth": ["--out", os.path.join(work, "synth"), "--count", "-3"],
    }


def run(cmd):
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=60)
    return p.returncode, p.stdout, p.stderr


def main():
    work, tools = sys.argv[1], sys.argv[2:]
    os.makedirs(work, exist_ok=True)
    lines = bad_lines(work)
    names = sorted(os.path.basename(t) for t in tools)
    assert names == sorted(lines), f"tools given {names}, expected {sorted(lines)}"
    failures = []
    for tool in tools:
        name = os.path.basename(tool)
        rc, out, err = run([tool, "--help"])
        if rc != 0 or "Usage" not in out:
            failures.append(f"{name} --help: exit {rc}, stdout:\n{out}\nstderr:\n{err}")
        args = lines[name]
        bad = args[-1:] if args[-1].startswith("--") else args[-2:]  # the flag [and its value]
        rc, out, err = run([tool] + args)
        if rc != 2 or not all(word in err for word in bad):
            failures.append(f"{name} {' '.join(args)}: exit {rc} (expected 2), stderr must name {' '.join(bad)}:\n{err}")
        else:
            print(f"{name}: --help ok; {' '.join(bad)}: {err.splitlines()[0]}")
    for f in failures:
        print("FAIL", f)
    if failures:
        sys.exit(1)
    print(f"flags: ok ({len(tools)} tools)")


if __name__ == "__main__":
    main()
