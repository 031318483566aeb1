"""Reads the DESIGN.md dataset format (core/dataset/dataset.h) and makes KeyPointLoc samples.

A sample is one shoe: a square crop around its box, warped to `size` x `size`, with the
40 keypoints (crop pixels), their visibility, Gaussian target heatmaps (paper eq. 4) at
`size / stride`, and the leg mask in the same crop at heatmap resolution.
"""
import json
import os

import cv2
import numpy as np

NUM_KEYPOINTS = 40


def normalize(bgr):
    """H x W x 3 BGR (0..255) -> 3 x H x W network input, (x / 255 - 0.5) / 0.25."""
    return ((np.asarray(bgr, np.float32) / 255.0 - 0.5) / 0.25).transpose(2, 0, 1).copy()


def stack(samples):
    """A list of sample dicts -> one dict of stacked arrays (a batch)."""
    return {k: np.stack([s[k] for s in samples]) for k in samples[0]}


def load_index(path):
    """Returns (root folder, list of (image dict, shoe dict)) of a dataset index."""
    with open(path) as f:
        index = json.load(f)
    if index.get("format") != "vton-dataset/1":
        raise ValueError(f"{path}: format is {index.get('format')!r}, expected 'vton-dataset/1'")
    root = os.path.dirname(os.path.abspath(path))
    items = []
    for image in index["images"]:
        for shoe in image["shoes"]:
            # Real data may lack keypoints (dataset.h): such a shoe teaches the leg mask only.
            n = len(shoe.get("keypoints", []))
            if n not in (0, NUM_KEYPOINTS):
                raise ValueError(f"{path}: {image['file']}: {n} keypoints, expected 40 (or none)")
            if shoe.get("side") not in ("left", "right", "unknown"):
                raise ValueError(f"{path}: {image['file']}: side {shoe.get('side')!r} (left, right or unknown)")
            items.append((image, shoe))
    return root, items


def crop_transform(box, size, scale=1.35, shift=(0.0, 0.0), angle_deg=0.0, flip=False):
    """2x3 affine from frame pixels to crop pixels: a square of side scale * max(w, h)
    centred on the box (shifted by `shift` in box sizes), rotated, optionally mirrored."""
    x, y, w, h = box
    side = max(w, h, 1.0) * scale
    cx = x + w / 2 + shift[0] * w
    cy = y + h / 2 + shift[1] * h
    m = cv2.getRotationMatrix2D((cx, cy), angle_deg, size / side)
    m[0, 2] += size / 2 - cx
    m[1, 2] += size / 2 - cy
    if flip:
        m = np.array([[-1, 0, size - 1], [0, 1, 0]], np.float64) @ np.vstack([m, [0, 0, 1]])
    return m


def gaussian_heatmaps(points, valid, size, sigma):
    """Paper eq. 4 targets: one size x size map per keypoint, a Gaussian at its location
    (keypoint coordinates in heatmap pixels, pixel centres at integers)."""
    grid = np.arange(size, dtype=np.float32)
    p = np.asarray(points, np.float32).reshape(-1, 2)
    gx = np.exp(-((grid[None, :] - p[:, :1]) ** 2) / (2 * sigma * sigma))  # separable Gaussian
    gy = np.exp(-((grid[None, :] - p[:, 1:]) ** 2) / (2 * sigma * sigma))
    maps = gy[:, :, None] * gx[:, None, :]
    maps[~np.asarray(valid, bool)] = 0
    return maps


class KeyPointLocData:
    """Samples for KeyPointLoc from one or more dataset indexes (numpy, no torch)."""

    def __init__(self, index_paths, size=160, stride=4, sigma=1.5, augment=True, seed=0, strong=0.0, negatives=0.0,
                 drift=0.0):
        self.size, self.stride, self.sigma, self.augment = size, stride, sigma, augment
        self.strong = strong  # share of crops with strong_photometric (sim-to-real)
        # Share of samples that are crops off the shoe (negative_sample): up the leg, or
        # beside the shoe, with no keypoint, so that KeyPointLoc learns to be unsure there.
        self.negatives = negatives
        # Share of shoe crops shifted well off their box (drift_shift), the keypoints
        # labelled where the shoe is: a tracked box that has drifted up the leg (issue 27)
        # still sees the shoe it left, and its keypoints pull the next box back onto it.
        self.drift = drift
        self.rng = np.random.default_rng(seed)
        self.items = []
        for p in index_paths:
            root, items = load_index(p)
            self.items += [(root, im, sh) for im, sh in items]
        if not self.items:
            raise ValueError(f"no annotated shoes in {index_paths}")
        # Per-shoe crop cache, filled on first use: a square of CACHE_SPAN box sizes
        # around each box, big enough for every augmentation, so that after the first
        # epoch a sample warps a small cached crop instead of decoding a whole JPEG.
        self._cache_size = int(np.ceil(size * self.CACHE_SPAN / self.crop_scale / 8)) * 8
        n, c = len(self.items), self._cache_size
        self._crops = np.zeros((n, c, c, 3), np.uint8)   # pages are touched only when filled
        self._masks = np.zeros((n, c, c), np.uint8)
        self._cached = np.zeros(n, bool)
        self._cache_m = np.zeros((n, 2, 3), np.float64)  # frame -> cached crop

    def __len__(self):
        return len(self.items)

    CACHE_SPAN = 2.2  # box sizes covered by the cached crop
    crop_scale = 1.35  # the un-augmented crop: this many box sizes (core/inference matches)
    # KeyPointLoc sees every shoe as a right shoe: a left shoe's crop is mirrored (and its
    # keypoints with it; keypoint k of a left shoe mirrored is keypoint k of a right one).
    # A crop rarely shows which foot a shoe is for (only the arch and the toe's slant
    # differ), so with both sides in training the heatmaps split between the two
    # labellings and the argmax mixes them; mirrored, one labelling is ever right. The
    # side comes from the classifier (core/inference mirrors the same way). "random":
    # half of the crops, at random (the side classifier, whose label flips with them).
    mirror = "left"

    def _cached_crop(self, i):
        """(cached BGR crop, cached leg mask or None, frame -> cache affine) of item i."""
        if not self._cached[i]:
            root, image, shoe = self.items[i]
            img = cv2.imread(os.path.join(root, image["file"]), cv2.IMREAD_COLOR)
            if img is None:
                raise FileNotFoundError(os.path.join(root, image["file"]))
            c = self._cache_size
            m = crop_transform(shoe["box"], c, scale=self.CACHE_SPAN)
            self._crops[i] = cv2.warpAffine(img, m, (c, c), flags=cv2.INTER_AREA if c < 160 else cv2.INTER_LINEAR,
                                            borderMode=cv2.BORDER_CONSTANT, borderValue=(114, 114, 114))
            if image.get("mask"):
                mask = cv2.imread(os.path.join(root, image["mask"]), cv2.IMREAD_GRAYSCALE)
                if mask is None:
                    raise FileNotFoundError(os.path.join(root, image["mask"]))
                self._masks[i] = cv2.warpAffine(mask, m, (c, c), flags=cv2.INTER_LINEAR)
            self._cache_m[i] = m
            self._cached[i] = True
        has_mask = bool(self.items[i][1].get("mask"))
        return self._crops[i], self._masks[i] if has_mask else None, self._cache_m[i]

    # Augmentation ranges (scale, shift, rotation) of the crop around the box.
    scale_range, shift_range, angle_range = (1.15, 1.6), 0.12, 25

    def _crop(self, i):
        """The (augmented) crop of item i: BGR float image, its leg mask (or None), the
        frame -> crop affine, and whether it was mirrored. Colour jitter comes on top of
        the renderer's."""
        cached, cached_mask, to_cache = self._cached_crop(i)
        shoe = self.items[i][2]
        r = self.rng
        if self.mirror == "left" and shoe["side"] != "unknown":
            flip = shoe["side"] == "left"
        elif self.mirror == "left":  # no side label (and so no keypoints): a free mirror
            flip = bool(self.augment and r.random() < 0.5)
        else:
            flip = bool(self.augment and r.random() < 0.5)
        if self.augment and self.drift > 0 and not shoe.get("negative") and r.random() < self.drift:
            # Within the cached square (CACHE_SPAN / 2 = 1.1 box sizes from the centre):
            # scale / 2 + shift <= 1.1.
            m = crop_transform(shoe["box"], self.size, scale=r.uniform(*self.drift_scale_range),
                               shift=self.drift_shift(r),
                               angle_deg=r.uniform(-self.angle_range, self.angle_range), flip=flip)
        elif self.augment:
            s = self.shift_range
            m = crop_transform(shoe["box"], self.size, scale=r.uniform(*self.scale_range),
                               shift=(r.uniform(-s, s), r.uniform(-s, s)),
                               angle_deg=r.uniform(-self.angle_range, self.angle_range), flip=flip)
        else:
            m = crop_transform(shoe["box"], self.size, scale=self.crop_scale, flip=flip)
        # cache -> crop = (frame -> crop) o (cache -> frame)
        from_cache = m @ np.vstack([cv2.invertAffineTransform(to_cache), [0, 0, 1]])
        crop = cv2.warpAffine(cached, from_cache, (self.size, self.size), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(114, 114, 114)).astype(np.float32)
        mask = None
        if cached_mask is not None:
            mask = cv2.warpAffine(cached_mask, from_cache, (self.size, self.size), flags=cv2.INTER_LINEAR)
        if self.augment:
            if r.random() < self.strong:
                crop = strong_photometric(crop.astype(np.uint8), r).astype(np.float32)
            else:
                crop = np.clip(crop * r.uniform(0.75, 1.25, 3) + r.uniform(-20, 20), 0, 255)
        return crop, mask, m, flip

    drift_scale_range, drift_range = (1.15, 1.45), (0.2, 0.38)

    @classmethod
    def drift_shift(cls, r):
        """A drifted crop's centre, in box sizes from the box's: up the leg (60 %; image y
        grows downwards) or to either side."""
        d = r.uniform(*cls.drift_range)
        if r.random() < 0.6:
            return (r.uniform(-0.3, 0.3) * d, -d)
        return (r.choice([-1.0, 1.0]) * d, r.uniform(-0.3, 0.3) * d)

    def _negative_box(self, i):
        """A box of shoe i's size moved off every shoe of its image: up onto the leg (where
        a tracked box drifts, issue 27) or beside the shoe; None when none fits in 8 tries."""
        _, image, shoe = self.items[i]
        x, y, w, h = shoe["box"]
        boxes = [s["box"] for s in image["shoes"]]
        r = self.rng
        # The widest crop of such a box (scale_range's top) may hold at most a fifth of any
        # shoe's box: a crop with most of a shoe in it is not a negative.
        reach = max(w, h, 1.0) * self.scale_range[1] * (1 + self.shift_range)
        for _ in range(8):
            if r.random() < 0.6:
                dx, dy = r.uniform(-0.4, 0.4) * w, -r.uniform(0.9, 1.8) * h
            else:
                dx, dy = r.choice([-1.0, 1.0]) * r.uniform(1.3, 2.5) * w, r.uniform(-0.6, 0.4) * h
            cx, cy = x + dx + w / 2, y + dy + h / 2
            if not (0 <= cx < image["width"] and 0 <= cy < image["height"]):
                continue
            square = [cx - reach / 2, cy - reach / 2, reach, reach]
            if all(_covered(o, square) <= 0.2 for o in boxes):
                return [x + dx, y + dy, w, h]
        return None

    def negative_sample(self, i):
        """A crop off the shoes of item i's image (_negative_box): all heatmaps zero, every
        keypoint weighted, the leg mask where the image has one; None when no box fits.
        Where the image has a shoe mask (real data labels shoes that have no box, in the
        mask only), a crop that holds more than 3 % shoe pixels is tried again."""
        root, image, _ = self.items[i]
        r = self.rng
        s = self.shift_range
        shoes = image.get("shoe_mask") or image.get("shoe_labels")
        img = shoe_mask = None
        for _ in range(4):
            box = self._negative_box(i)
            if box is None:
                return None
            m = crop_transform(box, self.size, scale=r.uniform(*self.scale_range),
                               shift=(r.uniform(-s, s), r.uniform(-s, s)),
                               angle_deg=r.uniform(-self.angle_range, self.angle_range), flip=bool(r.random() < 0.5))
            if not shoes:
                break
            if shoe_mask is None:
                shoe_mask = cv2.imread(os.path.join(root, shoes), cv2.IMREAD_GRAYSCALE)
                if shoe_mask is None:
                    raise FileNotFoundError(os.path.join(root, shoes))
            if (cv2.warpAffine(shoe_mask, m, (self.size, self.size), flags=cv2.INTER_NEAREST) > 0).mean() <= 0.03:
                break
        else:
            return None
        img = cv2.imread(os.path.join(root, image["file"]), cv2.IMREAD_COLOR)
        if img is None:
            raise FileNotFoundError(os.path.join(root, image["file"]))
        crop = cv2.warpAffine(img, m, (self.size, self.size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=(114, 114, 114))
        if r.random() < self.strong:
            crop = strong_photometric(crop, r).astype(np.float32)
        else:
            crop = np.clip(crop.astype(np.float32) * r.uniform(0.75, 1.25, 3) + r.uniform(-20, 20), 0, 255)
        crop_mask = None
        if image.get("mask"):
            mask = cv2.imread(os.path.join(root, image["mask"]), cv2.IMREAD_GRAYSCALE)
            if mask is None:
                raise FileNotFoundError(os.path.join(root, image["mask"]))
            crop_mask = cv2.warpAffine(mask, m, (self.size, self.size), flags=cv2.INTER_LINEAR)
        return self._no_shoe(crop, crop_mask)

    def _no_shoe(self, crop, crop_mask):
        """The sample of a crop with no shoe in it: all heatmaps zero and every keypoint
        weighted (KeyPointLoc learns low peaks there), the leg mask where there is one."""
        hm_size = self.size // self.stride
        leg = np.zeros((hm_size, hm_size), np.float32)
        if crop_mask is not None:
            leg = (cv2.resize(crop_mask, (hm_size, hm_size), interpolation=cv2.INTER_AREA) > 127).astype(np.float32)
        return {
            "image": normalize(crop),
            "heatmaps": np.zeros((NUM_KEYPOINTS, hm_size, hm_size), np.float32),
            "weights": np.ones(NUM_KEYPOINTS, np.float32),
            "keypoints": np.zeros((NUM_KEYPOINTS, 2), np.float32),
            "visible": np.zeros(NUM_KEYPOINTS, np.float32),
            "leg": leg,
            "leg_valid": np.float32(crop_mask is not None),
        }

    def sample(self, i):
        if (self.augment and self.negatives > 0 and not self.items[i][2].get("negative")
                and self.rng.random() < self.negatives):
            negative = self.negative_sample(i)
            if negative is not None:
                return negative
        shoe = self.items[i][2]
        crop, crop_mask, m, _ = self._crop(i)
        if shoe.get("negative"):  # a false box (mine_false_boxes.py): no shoe in the crop
            return self._no_shoe(crop, crop_mask)
        labelled = len(shoe.get("keypoints", [])) == NUM_KEYPOINTS
        kps = np.asarray(shoe["keypoints"], np.float32) if labelled else np.zeros((NUM_KEYPOINTS, 3), np.float32)
        pts = np.c_[kps[:, :2], np.ones(NUM_KEYPOINTS)] @ m.T  # crop pixels
        visible = kps[:, 2] > 0
        inside = (pts[:, 0] >= 0) & (pts[:, 0] < self.size) & (pts[:, 1] >= 0) & (pts[:, 1] < self.size)
        inside &= labelled
        hm_size = self.size // self.stride
        # Heatmap pixel centres: crop pixel c maps to (c + 0.5) / stride - 0.5.
        hm_pts = (pts + 0.5) / self.stride - 0.5
        heatmaps = gaussian_heatmaps(hm_pts, inside, hm_size, self.sigma)
        # Hidden keypoints are still located (their projections are known) but count less.
        weights = np.where(inside, np.where(visible, 1.0, 0.5), 0.0).astype(np.float32)
        leg = np.zeros((hm_size, hm_size), np.float32)
        if crop_mask is not None:  # in the crop, then area-averaged down to the heatmap grid
            leg = (cv2.resize(crop_mask, (hm_size, hm_size), interpolation=cv2.INTER_AREA) > 127).astype(np.float32)
        return {
            "image": normalize(crop),
            "heatmaps": heatmaps,
            "weights": weights,
            "keypoints": pts.astype(np.float32),
            "visible": (visible & inside).astype(np.float32),
            "leg": leg,
            "leg_valid": np.float32(crop_mask is not None),  # images without a mask teach no leg
        }

    def batch(self, indices):
        return stack([self.sample(i) for i in indices])


class SideData(KeyPointLocData):
    """Crops for the side classifier: size x size around each box; label 0 = left,
    1 = right. Mirroring the crop turns a left shoe into a right one, so the flip
    augmentation flips the label too."""

    scale_range, shift_range, angle_range = (1.1, 1.5), 0.1, 20
    mirror = "random"  # the label flips with the crop (sample)

    def __init__(self, index_paths, size=96, augment=True, seed=0, crop_scale=1.35):
        # A wider crop shows more context (the other foot, the legs); augmentation scales
        # around it by the same factors as at 1.35, and the cache grows to cover them.
        f = crop_scale / 1.35
        self.crop_scale = crop_scale
        self.scale_range = (self.scale_range[0] * f, self.scale_range[1] * f)
        self.CACHE_SPAN = self.CACHE_SPAN * f
        super().__init__(index_paths, size=size, augment=augment, seed=seed)
        self.items = [it for it in self.items if it[2]["side"] != "unknown"]  # no label to learn
        if not self.items:
            raise ValueError(f"no shoe with a known side in {index_paths}")

    # batch(): half the crops, each with its mirror image (the other label) beside it, so
    # that every batch holds only the difference between a shoe and its mirror image to
    # learn from, the one thing that tells the sides apart.
    mirror_pairs = False

    # Part labels only where the pose makes them plain: |cos| between the outer side's
    # normal and the line of sight, and |sin| of the turn from up to toe in the crop, at
    # least this. Below it (a shoe seen from above or end-on) a part is a coin toss given
    # the image, while the side itself may still show (offset lacing): the side loss alone
    # teaches those crops. 0 keeps every part label.
    part_min_sin = 0.0

    def sample(self, i):
        image, shoe = self.items[i][1], self.items[i][2]
        crop, _, m, flip = self._crop(i)
        label = 0 if shoe["side"] == "left" else 1
        outer, toe = self.parts(image, shoe, m, self.part_min_sin)
        return {"image": normalize(crop), "label": np.int64(1 - label if flip else label),
                "outer": np.float32(outer), "toe": np.float32(toe), "parts_known": np.float32(outer >= 0)}

    @staticmethod
    def parts(image, shoe, crop_from_frame, min_sin=0.0):
        """The two things a crop shows that together tell the feet apart, from the
        pose label: (outer side facing the camera, toe turned clockwise from the shoe's
        up direction in the crop), each 1.0 or 0.0; (-1, -1) without a pose.

        Shoe model space (DESIGN.md): +x toe, +y up, w = x cross y the wearer's right; a
        right shoe's outer side is +w, a left one's -w. In the image (y down) the turn
        from up to toe is cross2d(up, toe) = ((up x toe) . z_cam) = -(w . z_cam), which
        for a shoe in front of the camera has the sign of w . (camera - shoe): so for a
        right shoe the two parts agree, for a left one they differ, and side = XNOR of
        them (exact under orthographic projection). Mirroring the crop flips the turn and
        the side and keeps the outer part. (-1, -1) too where either part is nearer a tie
        than min_sin (see part_min_sin)."""
        if not all(k in shoe for k in ("model", "view")) or "intrinsics" not in image:
            return -1.0, -1.0
        gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])
        cam = gl_from_cv @ np.array(shoe["view"], np.float64).reshape(4, 4).T @ \
            np.array(shoe["model"], np.float64).reshape(4, 4).T
        fx, fy, cx, cy = image["intrinsics"]
        pts = cam[:3, :3] @ np.array([[0, 0, 0], [0.12, 0, 0], [-0.12, 0, 0], [0, 0.1, 0]], np.float64).T
        pts = pts + cam[:3, 3:4]
        if (pts[2] <= 1e-3).any():
            return -1.0, -1.0
        px = np.stack([fx * pts[0] / pts[2] + cx, fy * pts[1] / pts[2] + cy, np.ones(4)], 0)
        c = crop_from_frame @ px  # 2 x 4: origin, toe, heel, up in crop pixels
        toe_v, up_v = c[:, 1] - c[:, 2], c[:, 3] - c[:, 0]
        turn = up_v[0] * toe_v[1] - up_v[1] * toe_v[0]
        w = np.cross(cam[:3, 0], cam[:3, 1])
        outer_normal = w if shoe["side"] == "right" else -w
        to_camera = -(cam[:3, :3] @ np.array([0, 0.04, 0]) + cam[:3, 3])
        if min_sin > 0:
            cos_outer = outer_normal @ to_camera / max(np.linalg.norm(to_camera), 1e-9)
            sin_turn = turn / max(np.linalg.norm(up_v) * np.linalg.norm(toe_v), 1e-9)
            if min(abs(cos_outer), abs(sin_turn)) < min_sin:
                return -1.0, -1.0
        return float(outer_normal @ to_camera > 0), float(turn > 0)

    def batch(self, indices):
        if not (self.mirror_pairs and self.augment):
            return super().batch(indices)
        indices = list(indices)
        samples = [self.sample(i) for i in indices[:max(1, len(indices) // 2)]]
        samples += [dict(s, image=s["image"][:, :, ::-1].copy(), label=np.int64(1 - s["label"]),
                         toe=np.float32(1 - s["toe"]) if s["parts_known"] else s["toe"]) for s in samples]
        return stack(samples)


def strong_photometric(x, rng):
    """Photometric augmentation much stronger than the renderer's, against the sim-to-real
    gap: gamma, colour gains and offsets, hue and saturation, grey, low light, blur
    (lens or motion), sensor noise and JPEG. x: H x W x 3 uint8 BGR -> uint8."""
    x = x.astype(np.float32)
    x = 255.0 * (x / 255.0) ** rng.uniform(0.6, 1.6)
    x = x * rng.uniform(0.6, 1.4, 3) + rng.uniform(-30, 30, 3)
    x = np.clip(x, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:  # hue and saturation
        hsv = cv2.cvtColor(x, cv2.COLOR_BGR2HSV).astype(np.int32)
        hsv[..., 0] = (hsv[..., 0] + rng.integers(0, 180)) % 180
        hsv[..., 1] = np.clip(hsv[..., 1] * rng.uniform(0.3, 1.4), 0, 255)
        x = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2BGR)
    if rng.random() < 0.15:
        x = cv2.cvtColor(cv2.cvtColor(x, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    if rng.random() < 0.2:  # low light: dark, then the sensor's noise on top
        x = (x.astype(np.float32) * rng.uniform(0.25, 0.6)).astype(np.uint8)
    r = rng.random()
    if r < 0.25:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.4, 1.3))
    elif r < 0.35:
        k = int(rng.integers(3, 7))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2] = 1.0 / k
        m = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), rng.uniform(0, 180), 1.0)
        kernel = cv2.warpAffine(kernel, m, (k, k))
        x = cv2.filter2D(x, -1, kernel / max(kernel.sum(), 1e-6))
    if rng.random() < 0.5:
        x = np.clip(x + rng.normal(0, rng.uniform(1, 8), x.shape), 0, 255).astype(np.uint8)
    if rng.random() < 0.3:
        ok, enc = cv2.imencode(".jpg", x, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(25, 90))])
        x = cv2.imdecode(enc, cv2.IMREAD_COLOR)
    return x


def overlay_text(x, rng):
    """On-screen text (captions, watermarks, UI) drawn over a frame: a hard negative the
    real footage has and the renders do not."""
    for _ in range(int(rng.integers(1, 4))):
        n = int(rng.integers(2, 12))
        text = "".join(chr(int(c)) for c in rng.integers(33, 127, n))
        colour = tuple(int(c) for c in (rng.integers(0, 256, 3) if rng.random() < 0.5 else [255] * 3))
        scale = rng.uniform(0.25, 0.9)
        org = (int(rng.integers(0, x.shape[1] - 10)), int(rng.integers(10, x.shape[0])))
        cv2.putText(x, text, org, int(rng.choice([0, 1, 2, 3, 4, 6])), scale, colour, int(rng.integers(1, 3)),
                    cv2.LINE_AA)
    return x


class ShoeCutouts:
    """Real shoes cut out by their masks (images with a "shoe_mask", dataset.h), for
    pasting onto other frames (copy-paste augmentation): BGR crop and alpha per shoe,
    at most `size` px on the long side."""

    def __init__(self, index_paths, limit=2000, size=64, seed=0):
        self.items = []
        rng = np.random.default_rng(seed)
        entries = []
        for p in index_paths:
            with open(p) as f:
                index = json.load(f)
            root = os.path.dirname(os.path.abspath(p))
            entries += [(root, im) for im in index["images"] if im.get("shoe_mask") and im["shoes"]]
        for k in rng.permutation(len(entries))[:limit]:
            root, im = entries[k]
            img = cv2.imread(os.path.join(root, im["file"]), cv2.IMREAD_COLOR)
            mask = cv2.imread(os.path.join(root, im["shoe_mask"]), cv2.IMREAD_GRAYSCALE)
            if img is None or mask is None:
                continue
            for shoe in im["shoes"]:
                x, y, w, h = [int(round(v)) for v in shoe["box"]]
                if w < 8 or h < 8:
                    continue
                a = mask[y:y + h, x:x + w]
                if a.mean() < 40:  # the box holds little of the mask (a merged or cut shoe)
                    continue
                f = min(1.0, size / max(w, h))
                self.items.append((cv2.resize(img[y:y + h, x:x + w], None, fx=f, fy=f, interpolation=cv2.INTER_AREA),
                                   cv2.resize(a, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)))
        if not self.items:
            raise ValueError(f"no shoe with a shoe_mask in {index_paths}")

    def __len__(self):
        return len(self.items)

    def paste(self, x, boxes, rng, count):
        """Pastes `count` random shoes onto x (H x W x 3 uint8, in place) where they do not
        cover a box of `boxes` (input px, x y w h) much; appends their boxes."""
        for _ in range(count):
            bgr, alpha = self.items[int(rng.integers(len(self.items)))]
            side = rng.uniform(8, 44)  # long side in the 128 input
            f = side / max(bgr.shape[:2])
            if rng.random() < 0.5:
                bgr, alpha = bgr[:, ::-1], alpha[:, ::-1]
            bgr = cv2.resize(bgr, None, fx=f, fy=f, interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR)
            alpha = cv2.resize(alpha, (bgr.shape[1], bgr.shape[0]), interpolation=cv2.INTER_LINEAR)
            h, w = alpha.shape
            if h < 4 or w < 4 or h >= x.shape[0] or w >= x.shape[1]:
                continue
            px, py = int(rng.integers(0, x.shape[1] - w)), int(rng.integers(0, x.shape[0] - h))
            new = [px, py, w, h]
            if any(_overlap(new, b) > 0.3 for b in boxes):
                continue
            a = (alpha.astype(np.float32) / 255.0)[..., None]
            region = x[py:py + h, px:px + w].astype(np.float32)
            x[py:py + h, px:px + w] = (a * bgr + (1 - a) * region).astype(np.uint8)
            ys, xs = np.nonzero(alpha > 127)
            if len(xs):
                boxes.append([px + xs.min(), py + ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1])


def _covered(a, b):
    """The share of box a's area inside box b."""
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    return ix * iy / max(1e-6, a[2] * a[3])


def _overlap(a, b):
    """Intersection over the smaller box's area."""
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    return ix * iy / max(1e-6, min(a[2] * a[3], b[2] * b[3]))


class DetectionData:
    """Whole frames for the detector: letterboxed to size x size, with CenterNet targets
    on a (size / stride)^2 grid: Gaussian centre heatmap, offsets, log sizes.

    Sim-to-real options: `strong` photometric augmentation (strong_photometric, on a
    share of the frames), on-screen `text` on a share, and `cutouts` (ShoeCutouts): real
    shoes pasted onto a share of the frames with their boxes."""

    def __init__(self, index_paths, *, stride, size=128, augment=True, seed=0, strong=0.0, text=0.0,
                 cutouts=None, paste=0.0):
        self.size, self.stride, self.augment = size, stride, augment
        self.strong, self.text, self.cutouts, self.paste = strong, text, cutouts, paste
        self.rng = np.random.default_rng(seed)
        self.images = []
        for p in index_paths:
            with open(p) as f:
                index = json.load(f)
            root = os.path.dirname(os.path.abspath(p))
            # A photo of a shoe whose box nobody drew (convert_clothing.py's shoes/) is not a
            # hard negative: it would teach "shoe = background". Left out until labelled.
            unlabelled = sum(bool(im.get("unlabelled_shoe")) for im in index["images"])
            if unlabelled:
                print(f"{p}: {unlabelled} images with an unlabelled shoe left out", flush=True)
            self.images += [(root, im) for im in index["images"] if not im.get("unlabelled_shoe")]
        if not self.images:
            raise ValueError(f"no images in {index_paths}")
        self._cache = {}

    def __len__(self):
        return len(self.images)

    def _small(self, i):
        """The frame area-averaged down to the letterbox (warpAffine has no INTER_AREA):
        halved while at least 2x remains, then area-averaged to the size, exactly as
        core/inference/detector.cc does, and its scale; cached after first use
        (augmentation works on the small image)."""
        if i not in self._cache:
            root, im = self.images[i]
            img = cv2.imread(os.path.join(root, im["file"]), cv2.IMREAD_COLOR)
            if img is None:
                raise FileNotFoundError(os.path.join(root, im["file"]))
            s0 = self.size / max(img.shape[1], img.shape[0])
            half_up = lambda v: max(1, int(np.floor(v + 0.5)))  # noqa: E731  (std::lround)
            w, h = half_up(img.shape[1] * s0), half_up(img.shape[0] * s0)
            while img.shape[1] // 2 >= 2 * w and img.shape[0] // 2 >= 2 * h:  # halved first, as in C++
                img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
            self._cache[i] = (cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA), s0)
        return self._cache[i]

    def sample(self, i):
        root, im = self.images[i]
        small, s0 = self._small(i)
        r = self.rng
        m = np.array([[s0, 0, 0], [0, s0, 0]], np.float64)  # frame -> letterbox
        a = np.array([[1, 0, 0], [0, 1, 0]], np.float64)    # letterbox -> input
        flip = bool(self.augment and r.random() < 0.5)
        if self.augment:  # scale jitter and shift, mirror
            a = a * r.uniform(0.8, 1.2)
            a[:, 2] += r.uniform(-0.1, 0.1, 2) * self.size
        if flip:
            a = np.array([[-1, 0, self.size - 1], [0, 1, 0]], np.float64) @ np.vstack([a, [0, 0, 1]])
        x = cv2.warpAffine(small, a, (self.size, self.size), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=(114, 114, 114))
        m = a @ np.vstack([m, [0, 0, 1]])  # frame -> input, for the boxes
        boxes = []
        for shoe in im["shoes"]:
            bx, by, bw, bh = shoe["box"]
            corners = np.array([[bx, by, 1], [bx + bw, by, 1], [bx, by + bh, 1], [bx + bw, by + bh, 1]]) @ m.T
            x0, y0 = corners.min(0)
            x1, y1 = corners.max(0)
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, self.size), min(y1, self.size)
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            boxes.append([x0, y0, x1 - x0, y1 - y0])
        if self.augment:
            if self.cutouts is not None and len(boxes) < 4 and r.random() < self.paste:
                self.cutouts.paste(x, boxes, r, int(r.integers(1, 5 - len(boxes))))
            if r.random() < self.text:
                x = overlay_text(x, r)
            if r.random() < self.strong:
                x = strong_photometric(x, r).astype(np.float32)
            else:
                x = np.clip(x.astype(np.float32) * r.uniform(0.75, 1.25, 3) + r.uniform(-20, 20), 0, 255)
        boxes = boxes[:4]
        g = self.size // self.stride
        heat = np.zeros((g, g), np.float32)
        reg = np.zeros((4, g, g), np.float32)
        mask = np.zeros((g, g), np.float32)
        ys, xs = np.mgrid[0:g, 0:g].astype(np.float32)
        for x0, y0, bw, bh in boxes:
            x1, y1 = x0 + bw, y0 + bh
            cx, cy = (x0 + x1) / 2 / self.stride, (y0 + y1) / 2 / self.stride
            sigma = max(0.5, 0.15 * max(x1 - x0, y1 - y0) / self.stride)
            heat = np.maximum(heat, np.exp(-((xs - cx + 0.5) ** 2 + (ys - cy + 0.5) ** 2) / (2 * sigma ** 2)))
            ix, iy = min(int(cx), g - 1), min(int(cy), g - 1)
            reg[:, iy, ix] = [cx - ix, cy - iy, np.log((x1 - x0) / 16), np.log((y1 - y0) / 16)]
            mask[iy, ix] = 1
            heat[iy, ix] = 1
        return {"image": normalize(x), "heat": heat, "reg": reg, "mask": mask,
                "boxes": np.array(boxes + [[0, 0, 0, 0]] * (4 - len(boxes)), np.float32)[:4],
                "count": np.int64(len(boxes))}

    def batch(self, indices):
        return stack([self.sample(i) for i in indices])
