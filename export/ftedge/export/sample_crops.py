"""Seeded thermal-looking template/search crops for checking exported graphs.

Not a benchmark data set (that is the synthetic sequence generator's job): just crops with
the statistics the graphs meet at run time — a smooth sky with cloud structure, a tree line,
sensor noise, a small hot or cold target near the centre or none at all, and zero padding
where the crop leaves the frame — so numerical checks do not run on uniform noise.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

FRAME_W, FRAME_H = 640, 512


def _thermal_frame(rng: np.random.Generator, target_xywh: tuple[float, float, float, float] | None) -> np.ndarray:
    h, w = FRAME_H, FRAME_W
    sky = np.linspace(rng.uniform(90, 130), rng.uniform(40, 80), h, dtype=np.float32)[:, None]
    frame = np.repeat(sky, w, axis=1)
    clouds = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), sigmaX=25)
    frame += clouds / (np.abs(clouds).max() + 1e-6) * rng.uniform(5, 25)
    horizon = int(h * rng.uniform(0.7, 0.9))
    ridge = horizon + (8 * np.sin(np.arange(w) / rng.uniform(20, 60))).astype(int)
    rows = np.arange(h)[:, None]
    frame = np.where(rows >= ridge[None, :], rng.uniform(140, 190), frame)
    if target_xywh is not None:
        x, y, tw, th = target_xywh
        yy, xx = np.mgrid[0:h, 0:w]
        blob = np.exp(-(((xx - (x + tw / 2)) / (tw / 2)) ** 2 + ((yy - (y + th / 2)) / (th / 2)) ** 2) * 2)
        frame += blob.astype(np.float32) * rng.choice([-1.0, 1.0]) * rng.uniform(30, 80)
    frame += rng.normal(0, 2.0, (h, w)).astype(np.float32)
    return np.clip(frame, 0, 255).astype(np.uint8)


def square_crop(frame: np.ndarray, box_xywh: tuple[float, float, float, float], factor: float, out_size: int) -> np.ndarray:
    """A zero-padded square crop of side ceil(factor * sqrt(w*h)) around the box, resized."""
    x, y, w, h = box_xywh
    side = max(1, math.ceil(math.sqrt(w * h) * factor))
    x1 = round(x + 0.5 * w - 0.5 * side)
    y1 = round(y + 0.5 * h - 0.5 * side)
    padded = cv2.copyMakeBorder(frame, side, side, side, side, cv2.BORDER_CONSTANT, value=0)
    crop = padded[y1 + side:y1 + 2 * side, x1 + side:x1 + 2 * side]
    return cv2.resize(crop, (out_size, out_size))


def sample_crop_pairs(
    count: int, seed: int = 0, template_size: int = 128, search_size: int = 256
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`count` (template, search) pairs as float32 [1,1,H,W] arrays of 0..255 grey values."""
    rng = np.random.default_rng(seed)
    pairs = []
    for i in range(count):
        tw, th = rng.uniform(4, 30), rng.uniform(3, 20)
        # Near the border sometimes, so the search crop is partly zero padding.
        x = rng.uniform(-tw / 2, FRAME_W - tw / 2) if i % 3 == 2 else rng.uniform(100, FRAME_W - 100)
        y = rng.uniform(20, FRAME_H * 0.6)
        box = (x, y, tw, th)
        template = square_crop(_thermal_frame(rng, box), box, 2.0, template_size)
        present = i % 4 != 3  # every fourth search crop has no target (out of view)
        moved = (x + rng.normal(0, tw), y + rng.normal(0, th), tw, th)
        frame = _thermal_frame(rng, moved if present else None)
        factor = float(6 + i % 3)  # base factor and the SRA-enlarged ones
        search = square_crop(frame, box, factor, search_size)
        pairs.append(tuple(a.astype(np.float32)[None, None] for a in (template, search)))
    return pairs
