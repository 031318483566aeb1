#!/usr/bin/python3
"""Writes a Y4M clip for Chromium's fake camera (--use-file-for-fake-video-capture) from a
folder of frames (a vton-synth clip's images), so that the page's camera sees real
renders with ground truth. Chromium loops the file.

usage: make_y4m.py IMAGES_DIR OUT.y4m [--fps 30] [--repeat N] [--pingpong] [--hold N] [--count N]
       make_y4m.py --solid GREY OUT.y4m [--size 640x480] [--frames 30]
  --pingpong  play the frames forwards then backwards (a loop with no jump)
  --hold N    show each image for N frames (still photos as a clip); images of another
              size than the first are then skipped; --count N takes the first N
  --solid     frames of one grey level instead (an empty floor, or a dark room at 5)
"""
import argparse
import os
import sys

import cv2
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("images", nargs="?")
    ap.add_argument("out")
    ap.add_argument("--solid", type=int)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--pingpong", action="store_true")
    ap.add_argument("--hold", type=int, default=1)
    ap.add_argument("--count", type=int, default=0)
    a = ap.parse_args()
    if a.solid is not None:
        w, h = (int(x) for x in a.size.split("x"))
        frame = cv2.cvtColor(np.full((h, w, 3), a.solid, np.uint8), cv2.COLOR_BGR2YUV_I420).tobytes()
        with open(a.out, "wb") as out:
            out.write(f"YUV4MPEG2 W{w} H{h} F{a.fps}:1 Ip A1:1 C420jpeg\n".encode())
            for _ in range(a.frames):
                out.write(b"FRAME\n" + frame)
        print(f"make_y4m: wrote {a.frames} frames {w}x{h} of grey {a.solid} to {a.out}")
        return
    files = sorted(f for f in os.listdir(a.images) if f.lower().endswith((".jpg", ".jpeg", ".png")))
    if not files:
        sys.exit(f"make_y4m: no images in {a.images}")
    order = files + (files[-2:0:-1] if a.pingpong else [])
    first = cv2.imread(os.path.join(a.images, files[0]))
    h, w = first.shape[:2]
    with open(a.out, "wb") as out:
        out.write(f"YUV4MPEG2 W{w} H{h} F{a.fps}:1 Ip A1:1 C420jpeg\n".encode())
        n = 0
        for _ in range(a.repeat):
            for f in order:
                bgr = cv2.imread(os.path.join(a.images, f))
                if bgr.shape[:2] != (h, w):
                    if a.hold > 1:
                        continue
                    sys.exit(f"make_y4m: {f} is {bgr.shape[1]}x{bgr.shape[0]}, not {w}x{h}")
                if a.count and n >= a.count * a.hold:
                    break
                frame = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_I420).tobytes()
                for _ in range(a.hold):
                    out.write(b"FRAME\n")
                    out.write(frame)
                    n += 1
    print(f"make_y4m: wrote {n} frames {w}x{h} at {a.fps} fps to {a.out}")


if __name__ == "__main__":
    main()
