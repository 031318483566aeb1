#!/usr/bin/env python3
"""A serving clip made of real photos: slow pans, zooms and small rotations over each
labelled photo of the committed real splits, 640x480, so that the server's decoding,
detection, tracking and encoding see real content (issue 28).

  /usr/bin/python3 bench/make_real_clip.py --out build/real_clip
      [--data assets/real/ccp_eval/index.json assets/real/focus_feet/index.json]
      [--frames-per-photo 30] [--max-photos 60] [--seed 0] [--quality 95]

Each photo with at least one labelled shoe becomes one shot of --frames-per-photo frames
(a camera held over the feet for a second at 30 fps): the view starts around the shoes and
drifts (pan), closes in or backs off (zoom 1.0-1.5x of the photo) and turns up to 6 degrees,
smoothly, always keeping the shoes' boxes in view where they fit. Shots follow each other
as cuts, so the server also sees the new-shoe path (detections, two KeyPointLoc crops)
about once a second. Photos are taken in a seeded shuffled order, the sources interleaved.

Writes OUT/images/frame_NNNNN.jpg (vton-loadtest --clip OUT/images and
bench/server_figures.py --real-clip OUT/images read it), OUT/clip.json (each frame's source
photo, its photo -> frame affine and the shoes' boxes in the frame) and OUT/README.md (the
sources, their licences and credits: every photo comes from a split whose licence allows
redistribution, training/data_cards/README.md).
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

WIDTH, HEIGHT = 640, 480
DEFAULT_DATA = ["assets/real/ccp_eval/index.json", "assets/real/focus_feet/index.json"]


def load_split(path):
    with open(path) as f:
        index = json.load(f)
    root = os.path.dirname(path)
    photos = [im for im in index["images"] if im.get("shoes")]
    return root, index, photos


def smooth(t):
    """0 -> 1 with zero speed at both ends (a hand that starts and stops)."""
    return t * t * (3 - 2 * t)


def shot(photo_size, boxes, n, rng):
    """n affines (photo -> 640x480 frame) of one shot over a photo: the frame's window
    (4:3, its width = photo width / zoom) moves between two views around the shoes."""
    pw, ph = photo_size
    b = np.array(boxes, np.float64)
    x0, y0 = b[:, 0].min(), b[:, 1].min()
    x1, y1 = (b[:, 0] + b[:, 2]).max(), (b[:, 1] + b[:, 3]).max()
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    # The widest window that is 4:3 and inside the photo; zoom 1 = that window.
    base_w = min(pw, ph * WIDTH / HEIGHT)

    def view():
        zoom = rng.uniform(1.0, 1.5)
        w = base_w / zoom
        h = w * HEIGHT / WIDTH
        # The window must hold the shoes when it can; then pan within what is left.
        need_w, need_h = (x1 - x0) * 1.1, (y1 - y0) * 1.1
        if need_w > w or need_h > h:
            w = min(base_w, max(w, need_w, need_h * WIDTH / HEIGHT))
            h = w * HEIGHT / WIDTH
        slack = np.maximum(0.0, np.array([w - need_w, h - need_h]) / 2)
        c = centre + rng.uniform(-1, 1, 2) * slack * 0.8
        c = np.clip(c, [w / 2, h / 2], [pw - w / 2, ph - h / 2]) if w <= pw and h <= ph else c
        return c, w, rng.uniform(-6, 6)

    (ca, wa, ra), (cb, wb, rb) = view(), view()
    out = []
    for i in range(n):
        t = smooth(i / max(1, n - 1))
        c, w, r = ca + (cb - ca) * t, wa + (wb - wa) * t, ra + (rb - ra) * t
        s = WIDTH / w
        m = cv2.getRotationMatrix2D((float(c[0]), float(c[1])), r, s)  # about c, scaled
        m[:, 2] += np.array([WIDTH / 2, HEIGHT / 2]) - c  # c -> the frame's centre
        out.append(m)
    return out


def box_in_frame(m, box):
    x, y, w, h = box
    pts = np.array([[x, y, 1], [x + w, y, 1], [x, y + h, 1], [x + w, y + h, 1]]) @ m.T
    lo = np.clip(pts.min(0), 0, [WIDTH, HEIGHT])
    hi = np.clip(pts.max(0), 0, [WIDTH, HEIGHT])
    return [round(float(v), 2) for v in (lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1])]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="the clip's folder (OUT/images, OUT/clip.json, OUT/README.md)")
    ap.add_argument("--data", nargs="+", default=DEFAULT_DATA, help="real splits (DESIGN.md dataset format)")
    ap.add_argument("--frames-per-photo", type=int, default=30)
    ap.add_argument("--max-photos", type=int, default=60, help="0 = every labelled photo")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quality", type=int, default=95, help="JPEG quality of the written frames (vton-loadtest "
                                                              "re-encodes them at its --jpeg-quality)")
    a = ap.parse_args()
    if a.frames_per_photo < 2:
        ap.error(f"--frames-per-photo must be >= 2, got {a.frames_per_photo}")
    if a.max_photos < 0:
        ap.error(f"--max-photos must be >= 0, got {a.max_photos}")
    if not 1 <= a.quality <= 100:
        ap.error(f"--quality must be in [1, 100], got {a.quality}")
    rng = np.random.default_rng(a.seed)
    splits = []
    for p in a.data:
        try:
            root, index, photos = load_split(p)
        except (OSError, ValueError, KeyError) as e:
            sys.exit(f"make_real_clip: --data {p}: {e}")
        if not photos:
            sys.exit(f"make_real_clip: --data {p}: no photo with a labelled shoe")
        order = rng.permutation(len(photos))
        splits.append((p, root, index, [photos[i] for i in order]))
    # Interleave the sources in proportion to their sizes: photo k of a source of n sits
    # at (k + 0.5) / n of the way through.
    queue = sorted(((k + 0.5) / len(s[3]), si, photo) for si, s in enumerate(splits) for k, photo in enumerate(s[3]))
    queue = [(si, photo) for _, si, photo in queue]
    if a.max_photos:
        queue = queue[:a.max_photos]
    img_dir = os.path.join(a.out, "images")
    os.makedirs(img_dir, exist_ok=True)
    for f in os.listdir(img_dir):
        if f.startswith("frame_") and f.endswith(".jpg"):
            os.remove(os.path.join(img_dir, f))
    frames, per_source, t0, shoes_in_view = [], {}, time.time(), 0
    n_total = len(queue) * a.frames_per_photo
    for si, photo in queue:
        src, root, index, _ = splits[si]
        img = cv2.imread(os.path.join(root, photo["file"]), cv2.IMREAD_COLOR)
        if img is None:
            sys.exit(f"make_real_clip: cannot read {os.path.join(root, photo['file'])}")
        boxes = [s["box"] for s in photo["shoes"]]
        for m in shot((img.shape[1], img.shape[0]), boxes, a.frames_per_photo, rng):
            frame = cv2.warpAffine(img, m, (WIDTH, HEIGHT), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            name = f"frame_{len(frames):05d}.jpg"
            cv2.imwrite(os.path.join(img_dir, name), frame, [cv2.IMWRITE_JPEG_QUALITY, a.quality])
            in_frame = [b for b in (box_in_frame(m, b) for b in boxes) if b[2] * b[3] > 0]
            shoes_in_view += len(in_frame)
            frames.append({"file": f"images/{name}", "source": src, "photo": photo["file"],
                           "photo_to_frame": np.round(m, 5).tolist(), "boxes": in_frame})
            if len(frames) % 500 == 0:
                el = time.time() - t0
                print(f"make_real_clip: frame {len(frames)} of {n_total} ({el:.0f} s, "
                      f"ETA {el / len(frames) * (n_total - len(frames)):.0f} s)", flush=True)
        per_source[src] = per_source.get(src, 0) + 1
    licences = {}
    for src, root, index, _ in splits:
        licences[src] = index.get("source", "see the split's README.md and LICENSE")
    with open(os.path.join(a.out, "clip.json"), "w") as f:
        json.dump({"format": "vton-real-clip/1", "width": WIDTH, "height": HEIGHT, "fps": 30,
                   "frames_per_photo": a.frames_per_photo, "seed": a.seed, "sources": licences, "frames": frames}, f)
    with open(os.path.join(a.out, "README.md"), "w") as f:
        f.write("# A serving clip of real photos (bench/make_real_clip.py)\n\n"
                f"{len(frames)} frames of {WIDTH}x{HEIGHT}, {len(queue)} shots of {a.frames_per_photo} frames "
                f"(pans, zooms, small turns over one photo each), seed {a.seed}. Derived from:\n\n")
        for src, root, index, _ in splits:
            f.write(f"- `{src}` ({per_source.get(src, 0)} photos): {licences[src]}. Licence and credit: "
                    f"`{os.path.join(root, 'LICENSE')}` and `{os.path.join(root, 'README.md')}`; the photos are "
                    "cropped, scaled, rotated and re-encoded here.\n")
    print(f"make_real_clip: {len(frames)} frames ({len(queue)} photos: "
          + ", ".join(f"{n} from {s}" for s, n in per_source.items())
          + f"), {shoes_in_view / max(1, len(frames)):.2f} labelled shoes in view per frame, "
            f"in {time.time() - t0:.0f} s -> {img_dir}")


if __name__ == "__main__":
    main()
