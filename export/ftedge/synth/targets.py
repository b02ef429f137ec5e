"""Small thermal targets: a multirotor drone silhouette, birds, and static hot spots."""

from __future__ import annotations

import math

import cv2
import numpy as np

SUPERSAMPLE = 4


def drone_sprite(width: float, height: float, arm_angle: float) -> np.ndarray:
    """Coverage in [0, 1] of a drone of the given box size, on a pixel grid 2 px larger.

    Drawn 4x supersampled (hot body, four arms with motors) and area-averaged down, so a
    3 px target is a soft blob and a 40 px one shows its arms.
    """
    pw, ph = math.ceil(width) + 2, math.ceil(height) + 2
    s = SUPERSAMPLE
    canvas = np.zeros((ph * s, pw * s), dtype=np.float32)
    cx, cy = pw * s / 2, ph * s / 2
    rx, ry = width * s / 2, height * s / 2
    body = (max(1, int(rx * 0.35)), max(1, int(ry * 0.45)))
    cv2.ellipse(canvas, (int(cx), int(cy)), body, 0, 0, 360, 1.0, -1, cv2.LINE_AA)
    thickness = max(1, int(min(rx, ry) * 0.22))
    for sign_x, sign_y in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        end = (int(cx + sign_x * rx * 0.8 * math.cos(arm_angle)), int(cy + sign_y * ry * 0.8))
        cv2.line(canvas, (int(cx), int(cy)), end, 0.8, thickness, cv2.LINE_AA)
        cv2.circle(canvas, end, max(1, int(min(rx, ry) * 0.22)), 0.9, -1, cv2.LINE_AA)
    return cv2.resize(canvas, (pw, ph), interpolation=cv2.INTER_AREA)


def blob_sprite(width: float, height: float) -> np.ndarray:
    """A soft elliptical blob (birds, hot spots), on a grid 2 px larger than its box."""
    pw, ph = math.ceil(width) + 2, math.ceil(height) + 2
    yy, xx = np.mgrid[0:ph, 0:pw].astype(np.float32)
    r2 = ((xx + 0.5 - pw / 2) / (width / 2 + 0.5)) ** 2 + ((yy + 0.5 - ph / 2) / (height / 2 + 0.5)) ** 2
    return np.clip(1.5 - r2, 0.0, 1.0)


def paste(frame: np.ndarray, sprite: np.ndarray, x: float, y: float, amplitude: float,
          hidden: np.ndarray | None = None) -> float:
    """Add `amplitude * sprite` centred at (x, y) (sub-pixel); returns the visible fraction.

    `hidden` marks frame pixels in front of the target (terrain, occluders): nothing is
    added there.
    """
    ph, pw = sprite.shape
    fx, fy = x - pw / 2, y - ph / 2
    ix, iy = math.floor(fx), math.floor(fy)
    shift = np.float32([[1, 0, fx - ix], [0, 1, fy - iy]])
    sprite = cv2.warpAffine(sprite, shift, (pw, ph), flags=cv2.INTER_LINEAR)
    total = float(sprite.sum())
    h, w = frame.shape
    x0, y0, x1, y1 = max(ix, 0), max(iy, 0), min(ix + pw, w), min(iy + ph, h)
    if total <= 0 or x0 >= x1 or y0 >= y1:
        return 0.0
    part = sprite[y0 - iy:y1 - iy, x0 - ix:x1 - ix]
    if hidden is not None:
        part = np.where(hidden[y0:y1, x0:x1], 0.0, part)
    frame[y0:y1, x0:x1] += amplitude * part
    return float(part.sum()) / total
