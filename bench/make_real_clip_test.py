#!/usr/bin/env python3
"""bench/make_real_clip.py makes a small clip: its frames are 640x480 JPEGs in order, every
frame keeps a labelled shoe in view, the boxes lie in the frame, each shot is one photo, the
same seed gives the same clip, and the README credits each source with its licence; bad flags are refused."""
import json
import os
import subprocess
import sys
import tempfile

import cv2

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def run(*args):
    return subprocess.run([sys.executable, os.path.join(HERE, "make_real_clip.py"), *args], cwd=ROOT,
                          capture_output=True, text=True)


def main():
    with tempfile.TemporaryDirectory() as out:
        r = run("--out", out, "--max-photos", "4", "--frames-per-photo", "5", "--seed", "3")
        assert r.returncode == 0, r.stderr
        assert "20 frames (4 photos" in r.stdout, r.stdout
        clip = json.load(open(os.path.join(out, "clip.json")))
        assert len(clip["frames"]) == 20
        names = sorted(os.listdir(os.path.join(out, "images")))
        assert names == [f"frame_{i:05d}.jpg" for i in range(20)], names
        for f in clip["frames"]:
            img = cv2.imread(os.path.join(out, f["file"]))
            assert img is not None and img.shape == (480, 640, 3), f["file"]
            assert f["boxes"], f"{f['file']}: no labelled shoe in view"
            for x, y, w, h in f["boxes"]:
                assert 0 <= x and 0 <= y and x + w <= 640.01 and y + h <= 480.01 and w > 0 and h > 0, (f["file"], x, y, w, h)
        # Each shot is one photo.
        photos = [f["photo"] for f in clip["frames"]]
        assert all(len(set(photos[k:k + 5])) == 1 for k in range(0, 20, 5)), photos
        readme = open(os.path.join(out, "README.md")).read()
        assert "Apache-2.0" in readme and "CC BY 4.0" in readme, readme
        # The same seed, the same clip.
        with tempfile.TemporaryDirectory() as again:
            assert run("--out", again, "--max-photos", "4", "--frames-per-photo", "5", "--seed", "3").returncode == 0
            assert json.load(open(os.path.join(again, "clip.json")))["frames"] == clip["frames"]
    for bad, says in ((["--frames-per-photo", "1"], "--frames-per-photo must be >= 2"),
                      (["--quality", "0"], "--quality must be in [1, 100]"),
                      (["--data", "no/such/index.json"], "--data no/such/index.json")):
        r = run("--out", os.path.join(tempfile.gettempdir(), "make_real_clip_refused"), *bad)
        assert r.returncode != 0 and says in r.stderr, (bad, r.stderr)
    print("make_real_clip_test: ok")


if __name__ == "__main__":
    main()
