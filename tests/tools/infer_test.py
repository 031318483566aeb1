#!/usr/bin/env python3
"""vton-infer end to end: a folder of photos (one unreadable) and a video made from a
synthetic clip, with overlays. Checks the JSON it writes field by field.

usage: infer_test.py VTON_INFER DATASET_DIR OUT_DIR [MODELS_DIR]
"""
import glob
import json
import os
import shutil
import subprocess
import sys

import cv2


def run(cmd):
    print("+", " ".join(cmd), flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    print(p.stdout, flush=True)
    return p


def check_frames(results, expect_frames, expect_errors=0):
    frames = results["frames"]
    assert len(frames) == expect_frames, f"{len(frames)} frames, expected {expect_frames}"
    errors = [f for f in frames if "error" in f]
    assert len(errors) == expect_errors, f"{len(errors)} frames with errors, expected {expect_errors}"
    shoes = 0
    for f in frames:
        if "error" in f:
            continue
        assert len(f["intrinsics"]) == 4 and f["width"] > 0 and f["height"] > 0
        for s in f["shoes"]:
            shoes += 1
            assert len(s["box"]) == 4 and 0 <= s["score"] <= 1, s
            assert s["side"] in ("left", "right") and 0 <= s["side_confidence"] <= 1, s
            assert len(s["keypoints"]) == 40 and all(len(k) == 3 and 0 <= k[2] <= 1 for k in s["keypoints"])
            pose = s["cam_from_model"]
            if pose is not None:
                q = pose["rotation_wxyz"]
                assert abs(sum(v * v for v in q) - 1) < 1e-3 and len(pose["translation_m"]) == 3
    return shoes


def main():
    infer, dataset, out = sys.argv[1:4]
    models = sys.argv[4] if len(sys.argv) > 4 else None
    extra = ["--models", models] if models else []
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)

    # 1. A folder of photos with one file that is not an image: reported, skipped, run goes on.
    photos = os.path.join(out, "photos")
    os.makedirs(photos)
    for src in sorted(glob.glob(os.path.join(dataset, "images", "*.jpg")))[:4]:
        shutil.copy(src, photos)
    with open(os.path.join(photos, "broken.jpg"), "wb") as f:
        f.write(b"not a jpeg")
    p = run([infer, "--images", photos, "--out", os.path.join(out, "photos.json"), "--overlays",
             os.path.join(out, "overlays"), "--hfov", "55"] + extra)
    assert p.returncode == 0, "vton-infer --images failed"
    assert "cannot decode" in p.stdout and "broken.jpg" in p.stdout, "the unreadable file is not named"
    with open(os.path.join(out, "photos.json")) as f:
        res = json.load(f)
    shoes = check_frames(res, 5, expect_errors=1)
    pngs = glob.glob(os.path.join(out, "overlays", "*.png"))
    assert len(pngs) == 4, f"{len(pngs)} overlays, expected 4"
    assert cv2.imread(pngs[0]) is not None
    print(f"photos: 4 frames + 1 unreadable, {shoes} shoes")

    # 2. A video (MJPEG AVI written by OpenCV) from the clip's frames: one session.
    clip = sorted(glob.glob(os.path.join(dataset, "clips", "clip_*")))[0]
    frames = sorted(glob.glob(os.path.join(clip, "images", "*.jpg")))
    first = cv2.imread(frames[0])
    video = os.path.join(out, "clip.avi")
    w = cv2.VideoWriter(video, cv2.VideoWriter_fourcc(*"MJPG"), 30, (first.shape[1], first.shape[0]))
    for fr in frames:
        w.write(cv2.imread(fr))
    w.release()
    p = run([infer, "--video", video, "--out", os.path.join(out, "video.json"),
             "--intrinsics", "300,300,159.5,119.5"] + extra)
    assert p.returncode == 0, "vton-infer --video failed"
    with open(os.path.join(out, "video.json")) as f:
        res = json.load(f)
    assert res["fps"] == 30, res["fps"]
    check_frames(res, len(frames))
    assert res["frames"][0]["intrinsics"] == [300, 300, 159.5, 119.5]
    assert res["frames"][0]["detector_ran"], "the first frame of a video must run the detector"

    # 3. Names with quotes and backslashes (a photo, an unreadable file, the folder) still
    # give valid JSON that carries them unchanged.
    odd = os.path.join(out, 'odd "folder"')
    os.makedirs(odd)
    shutil.copy(sorted(glob.glob(os.path.join(dataset, "images", "*.jpg")))[0], os.path.join(odd, 'a "quoted" \\ name.jpg'))
    with open(os.path.join(odd, 'b "broken".jpg'), "wb") as f:
        f.write(b"not a jpeg")
    p = run([infer, "--images", odd, "--out", os.path.join(out, "odd.json")] + extra)
    assert p.returncode == 0, "vton-infer on odd names failed"
    with open(os.path.join(out, "odd.json")) as f:
        res = json.load(f)
    assert res["source"] == odd, res["source"]
    assert [fr["name"] for fr in res["frames"]] == ['a "quoted" \\ name.jpg', 'b "broken".jpg'], res["frames"]
    check_frames(res, 2, expect_errors=1)
    assert 'b "broken".jpg' in res["frames"][1]["error"], res["frames"][1]["error"]

    # 4. Bad input: clear errors naming the flag.
    p = run([infer, "--video", os.path.join(out, "missing.mp4"), "--out", os.path.join(out, "x.json")] + extra)
    assert p.returncode != 0 and "--video" in p.stdout and "missing.mp4" in p.stdout
    p = run([infer, "--images", photos, "--out", os.path.join(out, "x.json"), "--intrinsics", "1,2"] + extra)
    assert p.returncode == 2 and "--intrinsics" in p.stdout
    print("vton-infer: ok")


if __name__ == "__main__":
    main()
