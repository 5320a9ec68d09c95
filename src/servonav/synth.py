"""Deterministic synthetic aerial textures: fields, roads, building blocks and trees.

Everything is drawn from a seeded generator, so the demo data and the test scenes are reproducible
bit for bit and carry no licence question. ``newer=True`` draws the same place some years later:
other illumination, some buildings rebuilt, fields re-sown.
"""

from __future__ import annotations

import cv2
import numpy as np


def _noise(rng: np.random.Generator, shape: tuple[int, int], scale: float) -> np.ndarray:
    """Smooth value noise of roughly ``scale`` pixels, zero mean, unit std."""
    h, w = shape
    gh, gw = max(2, int(h / scale) + 2), max(2, int(w / scale) + 2)
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    out = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    return (out - out.mean()) / (out.std() + 1e-9)


def aerial_texture(
    width: int = 1024, height: int = 768, seed: int = 0, newer: bool = False, change_amount: float = 1.0
) -> np.ndarray:
    """A grey aerial-like image ``(height, width)`` uint8.

    ``newer`` keeps the layout (roads, most blocks, trees) and changes crops, some buildings and the
    overall illumination, as a second survey of the same place would; ``change_amount`` scales how many fields
    and buildings change (1: 40 % of the fields, 15 % of the buildings).
    """
    rng = np.random.default_rng(seed)
    change = np.random.default_rng(seed + 1000)
    amount = float(change_amount)
    h, w = height, width
    img = 110 + 18 * _noise(rng, (h, w), 60) + 8 * _noise(rng, (h, w), 12)
    # Fields: a patchwork of polygons with stripes (crop rows).
    n_fields = max(6, (w * h) // 30000)
    for _ in range(n_fields):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        fw, fh = rng.uniform(60, 220), rng.uniform(60, 220)
        ang = rng.uniform(0, 180)
        box = cv2.boxPoints(((cx, cy), (fw, fh), ang)).astype(np.int32)
        level = rng.uniform(70, 170)
        period = rng.uniform(4, 10)
        if newer and change.uniform() < 0.4 * amount:
            level = change.uniform(70, 170)
        m = np.zeros((h, w), np.uint8)
        cv2.fillPoly(m, [box], 1)
        yy, xx = np.mgrid[0:h, 0:w]
        t = np.deg2rad(ang)
        stripes = 10 * np.sin(2 * np.pi * (xx * np.cos(t) + yy * np.sin(t)) / period)
        img = np.where(m > 0, level + stripes + 6 * _noise(rng, (h, w), 8), img)
    # Roads: a few long straight lines and a ring.
    for _ in range(max(3, w // 250)):
        p0 = (int(rng.uniform(0, w)), 0)
        p1 = (int(rng.uniform(0, w)), h)
        cv2.line(img, p0, p1, float(rng.uniform(190, 215)), int(rng.integers(5, 11)))
    for _ in range(max(2, h // 250)):
        p0 = (0, int(rng.uniform(0, h)))
        p1 = (w, int(rng.uniform(0, h)))
        cv2.line(img, p0, p1, float(rng.uniform(185, 210)), int(rng.integers(4, 9)))
    # Building blocks: rectangles with a shadow on their south-east side.
    for _ in range(max(20, (w * h) // 4000)):
        x, y = int(rng.uniform(0, w)), int(rng.uniform(0, h))
        bw, bh = int(rng.integers(8, 30)), int(rng.integers(8, 30))
        roof = float(rng.uniform(40, 240))
        rebuilt = newer and change.uniform() < 0.15 * amount
        if rebuilt:
            roof = float(change.uniform(40, 240))
            bw, bh = int(change.integers(8, 30)), int(change.integers(8, 30))
        cv2.rectangle(img, (x + 3, y + 3), (x + bw + 3, y + bh + 3), 35.0, -1)
        cv2.rectangle(img, (x, y), (x + bw, y + bh), roof, -1)
    # Trees: dark blobs.
    for _ in range(max(40, (w * h) // 2500)):
        x, y = int(rng.uniform(0, w)), int(rng.uniform(0, h))
        r = int(rng.integers(2, 6))
        cv2.circle(img, (x, y), r, float(rng.uniform(25, 70)), -1)
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.7)
    if newer:  # another day, another sun: an affine change plus a gentle gamma
        img = 255.0 * np.clip((1.08 * img + 6.0) / 255.0, 0, 1) ** 0.92
        img += 4.0 * _noise(change, (h, w), 150)
    return np.clip(img, 0, 255).astype(np.uint8)


def smooth_texture(width: int = 256, height: int = 256, seed: int = 0) -> np.ndarray:
    """A smooth random texture (float32, 0-255), for interpolation-accuracy tests."""
    rng = np.random.default_rng(seed)
    img = 128 + 40 * _noise(rng, (height, width), 24) + 15 * _noise(rng, (height, width), 10)
    return np.clip(img, 0, 255).astype(np.float32)


#: The shipped demo scene: texture size (px), generator seed and how much the newer survey changed.
DEMO_TEXTURE = {"width": 1000, "height": 750, "seed": 7, "change_amount": 0.4}


def demo_textures() -> tuple[np.ndarray, np.ndarray]:
    """The demo model texture and its "newer" survey (uint8, 750 x 1000, 1 mm per pixel).

    The shipped ``servonav/data/demo.png`` and ``demo_newer.png`` are these arrays written as PNG.
    """
    t = DEMO_TEXTURE
    return (aerial_texture(t["width"], t["height"], t["seed"]),
            aerial_texture(t["width"], t["height"], t["seed"], newer=True, change_amount=t["change_amount"]))
