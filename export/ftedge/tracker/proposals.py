"""Where a small hot or cold target may be in a whole frame: the full-frame detector that
re-detection and automatic initialisation share (runtime/src/proposals.c is its twin, on the same
integers, so both rank the same peaks in the same order).

On the 8-bit (AGC'd) frame:
  1. s = the 3 x 3 sum of each pixel (edge pixels repeated): single-pixel noise averages out;
  2. the top-hats of s with a k x k square: white = s - opening(s) answers hot spots smaller than
     the window, black = closing(s) - s cold ones; t = the larger, and the polarity is hot where
     white >= black (windows stop at the frame's edge, as OpenCV's morphology does by default);
  3. the score is t^2 / local variance of s over 31 x 31 (window clipped to the frame, variance
     at least 1), i.e. the contrast in units of the local clutter: a faint drone in flat sky
     outranks a bright edge in busy ground. Computed from exact integers as
     t^2 N^2 / max(N S2 - S1^2, N^2) in double precision, which C reproduces bit for bit;
  4. peaks are pixels equal to the k x k maximum of the score with t >= 9 x min_contrast (the
     contrast in grey levels); taken in order, one closer than k px (Chebyshev) to a peak
     already taken is dropped.
The order: peaks within `radius` px (Chebyshev) of `near` first, then the others; within each,
highest score first, ties top row then left.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

CLUTTER_WINDOW = 31


@dataclass(frozen=True)
class Proposal:
    x: int
    y: int
    score: float  # contrast^2 / local clutter variance
    contrast: int  # top-hat of the 3 x 3 sum, /9 = grey levels
    hot: bool

    def as_dict(self) -> dict[str, float | int | bool]:
        return {"x": self.x, "y": self.y, "score": self.score, "contrast": self.contrast, "hot": self.hot}


def check_window(window: int) -> int:
    if window < 3 or window % 2 == 0 or window > 63:
        raise ValueError(f"top-hat window {window} must be an odd number of px from 3 to 63 (redetect.tophat)")
    return window


def _box_sum(values: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Sum over the size x size window clipped to the frame, and the window's pixel count (int64)."""
    integral = np.pad(np.cumsum(np.cumsum(values.astype(np.int64), 0), 1), ((1, 0), (1, 0)))
    h, w = values.shape
    r = size // 2
    y0, y1 = np.clip(np.arange(h) - r, 0, h), np.clip(np.arange(h) + r + 1, 0, h)
    x0, x1 = np.clip(np.arange(w) - r, 0, w), np.clip(np.arange(w) + r + 1, 0, w)
    total = (integral[y1][:, x1] - integral[y0][:, x1] - integral[y1][:, x0] + integral[y0][:, x0])
    return total, np.outer(y1 - y0, x1 - x0).astype(np.int64)


def detector_maps(grey: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(score, contrast, hot) per pixel of a uint8 frame."""
    if grey.dtype != np.uint8 or grey.ndim != 2 or min(grey.shape) < 1:
        raise ValueError(f"proposals take a 2-D uint8 frame, not {grey.dtype} {grey.shape}")
    padded = np.pad(grey.astype(np.int32), 1, mode="edge")
    h, w = grey.shape
    s = sum(padded[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)).astype(np.uint16)
    kernel = np.ones((check_window(window), window), np.uint8)
    white = cv2.morphologyEx(s, cv2.MORPH_TOPHAT, kernel).astype(np.int64)
    black = cv2.morphologyEx(s, cv2.MORPH_BLACKHAT, kernel).astype(np.int64)
    contrast = np.maximum(white, black)
    s1, n = _box_sum(s, CLUTTER_WINDOW)
    s2, _ = _box_sum(s.astype(np.int64) ** 2, CLUTTER_WINDOW)
    variance_n2 = np.maximum(n * s2 - s1 * s1, n * n)
    score = (contrast * contrast * n * n).astype(np.float64) / variance_n2.astype(np.float64)
    return score, contrast, white >= black


def propose(grey: np.ndarray, count: int, window: int = 15, min_contrast: int = 8,
            near: tuple[float, float] | None = None, radius: float = 0.0) -> list[Proposal]:
    """At most `count` peaks, those within `radius` px of `near` first (see the module doc)."""
    score, contrast, hot = detector_maps(grey, window)
    local_max = cv2.dilate(score, np.ones((window, window), np.uint8))
    ys, xs = np.nonzero((score == local_max) & (contrast >= 9 * max(min_contrast, 1)))
    far = np.zeros(len(xs), dtype=bool)
    if near is not None:
        far = np.maximum(np.abs(xs + 0.5 - near[0]), np.abs(ys + 0.5 - near[1])) > radius
    order = np.lexsort((xs, ys, -score[ys, xs], far))
    taken: list[Proposal] = []
    for group in (False, True):  # suppression within each group, so a near peak is never lost to a far one
        kept: list[Proposal] = []
        for i in order[far[order] == group]:
            x, y = int(xs[i]), int(ys[i])
            if any(max(abs(x - p.x), abs(y - p.y)) < window for p in kept):
                continue
            kept.append(Proposal(x, y, float(score[y, x]), int(contrast[y, x]), bool(hot[y, x])))
            if len(taken) + len(kept) >= count:
                break
        taken += kept
        if len(taken) >= count:
            break
    return taken[:count]
