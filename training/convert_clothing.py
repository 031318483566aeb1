#!/usr/bin/env python3
"""Converts clothing-dataset-small (CC0 1.0) into two DESIGN.md dataset splits.

  /usr/bin/python3 training/convert_clothing.py --mirror CLOTHING_GIT_DIR --out data/clothing
  /usr/bin/python3 training/convert_clothing.py --src CLOTHING_CHECKOUT --out data/clothing [--max-negatives 1000]

github.com/alexeygrigorev/clothing-dataset-small holds 3,781 phone photos of single pieces
of clothing (lying on floors, beds, sofas, hung on doors; mostly from above, nobody wearing
them), about 400x533 px, in train/ validation/ test/ folders of 10 classes, one of which is
"shoes" (297 photos: a pair or a single shoe, not worn). --mirror reads them straight from a
(bare) git directory (git cat-file, at --commit), --src from a checkout. It writes:

  OUT/shoes/      the shoe photos. They have no boxes: each image has "shoes": [] and
                  "unlabelled_shoe": true, and the split's "labels" say "boxes": false. A
                  later step pseudo-labels them. NOT a negative set: do not give this index to
                  a trainer or to vton-eval before it has boxes (they read "shoes": [] as
                  "no shoe here" and do not look at "unlabelled_shoe").
  OUT/negatives/  the other nine classes (3,484 photos): hard negatives, "shoes": [] meaning
                  no shoe in the picture ("labels": "boxes": true). --max-negatives N keeps a
                  seeded random N of them.

Every photo is re-encoded as JPEG (--quality) with its longer side at most --max-side
(never enlarged). Intrinsics are a nominal 60 degree horizontal field of view. "source" is
clothing-dataset-small/<folder>/<class>/<id>. Progress is printed per 250 photos; the end
prints counts per class and folder.
"""
import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter

import cv2
import numpy as np

FOLDERS = ("train", "validation", "test")
SHOE_CLASS = "shoes"
SOURCE = ("clothing-dataset-small (github.com/alexeygrigorev/clothing-dataset-small @ {commit}), "
          "CC0 1.0; derived by training/convert_clothing.py")


class GitSource:
    """Files of one commit of a (bare) git directory, read through one `git cat-file --batch`."""

    def __init__(self, git_dir, commit):
        self.git_dir = git_dir
        try:
            self.commit = self._git("rev-parse", "--verify", commit + "^{commit}").decode().strip()
        except subprocess.CalledProcessError:
            sys.exit(f"convert_clothing: {git_dir} has no commit {commit}")
        self.names = self._git("ls-tree", "-r", "--name-only", self.commit).decode().splitlines()
        self._cat = subprocess.Popen(["git", "--git-dir", git_dir, "cat-file", "--batch"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE)

    def _git(self, *args):
        return subprocess.run(["git", "--git-dir", self.git_dir, *args], check=True, capture_output=True).stdout

    def read(self, name):
        self._cat.stdin.write(f"{self.commit}:{name}\n".encode())
        self._cat.stdin.flush()
        header = self._cat.stdout.readline().decode().split()
        if len(header) != 3:
            sys.exit(f"convert_clothing: {self.git_dir} has no {name} at {self.commit}")
        data = self._cat.stdout.read(int(header[2]))
        self._cat.stdout.read(1)  # the newline after the object
        return data

    def where(self):
        return f"{self.git_dir} @ {self.commit[:7]}"


class DirSource:
    """Files of a checkout."""

    def __init__(self, root):
        self.root, self.commit = root, None
        self.names = sorted(os.path.relpath(os.path.join(d, f), root).replace(os.sep, "/")
                            for d, _, fs in os.walk(root) if "/.git" not in d + "/" for f in fs)
        head = os.path.join(root, ".git")
        if os.path.isdir(head):
            try:
                self.commit = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], check=True,
                                             capture_output=True).stdout.decode().strip()
            except subprocess.CalledProcessError:
                pass

    def read(self, name):
        with open(os.path.join(self.root, name), "rb") as f:
            return f.read()

    def where(self):
        return self.root


def intrinsics_for(out_w, out_h, hfov_deg=60.0):
    """The photos record no camera: a nominal 60 degree horizontal field of view."""
    f = out_w / 2 / np.tan(np.radians(hfov_deg) / 2)
    return [round(f, 3), round(f, 3), out_w / 2, out_h / 2]


class Writer:
    """One split: images/ and index.json."""

    def __init__(self, out, split, labels, commit):
        self.root, self.split, self.labels, self.commit, self.images = os.path.join(out, split), split, labels, commit, []
        os.makedirs(os.path.join(self.root, "images"), exist_ok=True)

    def add(self, name, bgr, quality, source, extra):
        h, w = bgr.shape[:2]
        cv2.imwrite(os.path.join(self.root, "images", name + ".jpg"), bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        self.images.append({"file": f"images/{name}.jpg", "width": w, "height": h, "intrinsics": intrinsics_for(w, h),
                            "source": source, "shoes": [], **extra})

    def save(self):
        """index.json, and beside it train_part.json (the source's train and validation
        folders) and test_part.json (its test folder): mine training negatives from the
        first, measure shoes drawn on nothing on the second."""
        def write(name, split, images):
            index = {"format": "vton-dataset/1", "split": split, "fps": 0,
                     "source": SOURCE.format(commit=(self.commit or "unknown commit")[:7]),
                     "labels": self.labels, "images": images}
            with open(os.path.join(self.root, name), "w") as f:
                json.dump(index, f, indent=1)
        write("index.json", self.split, self.images)
        test = [im for im in self.images if "/test/" in im["source"]]
        write("train_part.json", self.split + "_train_part", [im for im in self.images if im not in test])
        write("test_part.json", self.split + "_test_part", test)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--mirror", help="a (bare) git directory of github.com/alexeygrigorev/clothing-dataset-small")
    where.add_argument("--src", help="a checkout of it (train/ validation/ test/ with one folder per class)")
    ap.add_argument("--commit", default="HEAD", help="with --mirror: the commit to read")
    ap.add_argument("--out", required=True, help="writes OUT/shoes and OUT/negatives")
    ap.add_argument("--max-negatives", type=int, default=None, help="keep at most N non-shoe photos (seeded random)")
    ap.add_argument("--max-side", type=int, default=640)
    ap.add_argument("--quality", type=int, default=90)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.max_negatives is not None and args.max_negatives < 0:
        ap.error(f"--max-negatives must be >= 0, got {args.max_negatives}")
    src = GitSource(args.mirror, args.commit) if args.mirror else DirSource(args.src)
    photos = []  # (folder, class, id, path)
    for name in src.names:
        parts = name.split("/")
        if len(parts) == 3 and parts[0] in FOLDERS and parts[2].lower().endswith((".jpg", ".jpeg", ".png")):
            photos.append((parts[0], parts[1], os.path.splitext(parts[2])[0], name))
    if not photos:
        sys.exit(f"convert_clothing: no {{train,validation,test}}/<class>/*.jpg in {src.where()}")
    if len({p[2] for p in photos}) != len(photos):
        sys.exit("convert_clothing: photo ids repeat across folders; file names would collide")
    found = Counter((p[0], p[1]) for p in photos)
    shoes = [p for p in photos if p[1] == SHOE_CLASS]
    negatives = [p for p in photos if p[1] != SHOE_CLASS]
    if args.max_negatives is not None and args.max_negatives < len(negatives):
        keep = np.random.default_rng(args.seed).choice(len(negatives), args.max_negatives, replace=False)
        negatives = [negatives[i] for i in sorted(keep)]
    no_boxes = {"side": False, "keypoints": False, "pose": False, "boxes": False, "leg_mask": False}
    writers = {"shoes": Writer(args.out, "shoes", no_boxes, src.commit),
               "negatives": Writer(args.out, "negatives", dict(no_boxes, boxes=True), src.commit)}
    written = Counter()
    resized = unreadable = 0
    todo = [("shoes", p) for p in shoes] + [("negatives", p) for p in negatives]
    t0 = time.time()
    for n, (split, (folder, cls, pid, path)) in enumerate(todo, 1):
        bgr = cv2.imdecode(np.frombuffer(src.read(path), np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            unreadable += 1
            print(f"convert_clothing: skipped {path}: not an image", flush=True)
            continue
        h, w = bgr.shape[:2]
        s = min(1.0, args.max_side / max(w, h))
        if s < 1.0:
            bgr = cv2.resize(bgr, (max(1, int(round(w * s))), max(1, int(round(h * s)))), interpolation=cv2.INTER_AREA)
            resized += 1
        extra = {"unlabelled_shoe": True} if split == "shoes" else {}
        writers[split].add(pid, bgr, args.quality, f"clothing-dataset-small/{folder}/{cls}/{pid}", extra)
        written[(split, folder, cls)] += 1
        if n % 250 == 0 or n == len(todo):
            print(f"convert_clothing: {n}/{len(todo)} photos  {time.time() - t0:.0f} s", flush=True)
    for w in writers.values():
        w.save()
    print(f"convert_clothing: read {src.where()}: {len(photos)} photos")
    classes = sorted({c for _, c in found})
    print("convert_clothing: photos per class (train / validation / test = all):")
    for c in classes:
        per = [found[(f, c)] for f in FOLDERS]
        print(f"  {c:<11} {per[0]:>4} / {per[1]:>3} / {per[2]:>3} = {sum(per):>4}")
    for split, w in writers.items():
        per = Counter()
        for (sp, folder, _), v in written.items():
            if sp == split:
                per[folder] += v
        sizes = Counter((im["width"], im["height"]) for im in w.images).most_common(3)
        print(f"convert_clothing: {split}: {len(w.images)} images "
              f"({', '.join(f'{per[f]} {f}' for f in FOLDERS)}) -> {w.root}/index.json (and train_part.json, test_part.json: the train + validation and the test folders); "
              f"commonest sizes {sizes}")
    print(f"convert_clothing: {resized} photos made smaller (longer side > {args.max_side}), "
          f"{unreadable} unreadable, in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
