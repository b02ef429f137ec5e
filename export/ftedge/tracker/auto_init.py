"""Automatic initialisation: the first compact, salient proposal of the full-frame detector
(ftedge.tracker.proposals, the detector re-detection uses: all its proposals, in its order without
a near group).
The Python twin of runtime/src/blob.c's ft_blob_find (the C runtime's --auto-init): same integers,
same order, same box.

  salient   the 3 x 3 mean around the proposal (C integer division: truncated toward 0) differs
            from the frame's median by at least max(40, 4 x the median absolute deviation) grey
            levels, toward the proposal's polarity (hot: above the median, cold: below);
  compact   the 4-connected region of that polarity within half that difference, grown from the
            proposal, fits inside a 96 x 96 window around it and holds at least 2 px.
The box is the region's bounding box grown by 1 px on every side.
"""

from __future__ import annotations

import numpy as np

from ftedge.tracker.proposals import propose

WINDOW = 96  # the compact region must fit inside this window around the proposal
MIN_CONTRAST = 40
MAD_FACTOR = 4


def _median(hist: np.ndarray, n: int) -> int:
    """The first value whose cumulative count reaches half the pixels (blob.c's median_of)."""
    return int(np.argmax(np.cumsum(hist) * 2 >= n))


def _local_deviation(g: np.ndarray, x: int, y: int, median: int) -> int:
    h, w = g.shape
    patch = g[max(y - 1, 0):min(y + 2, h), max(x - 1, 0):min(x + 2, w)].astype(np.int64) - median
    total, n = int(patch.sum()), patch.size
    return abs(total) // n * (1 if total >= 0 else -1)  # C's truncating division


def _grow(g: np.ndarray, median: int, bx: int, by: int, best: int) -> list[float] | None:
    h, w = g.shape
    hot, threshold = best > 0, abs(best) // 2
    x0, y0 = bx - WINDOW // 2, by - WINDOW // 2
    seen = {(bx, by)}
    stack = [(bx, by)]
    minx = maxx = bx
    miny = maxy = by
    area = 0
    while stack:
        cx, cy = stack.pop()
        area += 1
        minx, maxx, miny, maxy = min(minx, cx), max(maxx, cx), min(miny, cy), max(maxy, cy)
        for nx, ny in ((cx + 1, cy), (cx - 1, cy), (cx, cy + 1), (cx, cy - 1)):
            if nx < 0 or ny < 0 or nx >= w or ny >= h:
                continue
            d = int(g[ny, nx]) - median
            if (d if hot else -d) < threshold:
                continue
            wx, wy = nx - x0, ny - y0
            if wx <= 0 or wy <= 0 or wx >= WINDOW - 1 or wy >= WINDOW - 1:
                return None  # touches the window: not compact
            if (nx, ny) not in seen:
                seen.add((nx, ny))
                stack.append((nx, ny))
    if area < 2:
        return None
    return [float(minx - 1), float(miny - 1), float(maxx - minx + 3), float(maxy - miny + 3)]


def auto_init_box(grey: np.ndarray, window: int = 15, min_contrast: int = 8) -> list[float] | None:
    """[x, y, w, h] of the target to start on in a uint8 frame, or None when nothing salient and
    compact is in view. window, min_contrast: the detector's (manifest redetect.tophat / min_contrast)."""
    if grey.dtype != np.uint8 or grey.ndim != 2:
        raise ValueError(f"auto-init takes a 2-D uint8 frame, not {grey.dtype} {grey.shape}")
    h, w = grey.shape
    if w < 3 or h < 3:
        return None
    n = grey.size
    median = _median(np.bincount(grey.ravel(), minlength=256), n)
    mad = _median(np.bincount(np.abs(grey.astype(np.int64) - median).ravel(), minlength=256), n)
    need = max(MAD_FACTOR * mad, MIN_CONTRAST)
    for p in propose(grey, grey.size, window, min_contrast):  # every proposal
        d = _local_deviation(grey, p.x, p.y, median)
        if abs(d) < need or (d > 0) != p.hot:
            continue
        box = _grow(grey, median, p.x, p.y, d)
        if box is not None:
            return box
    return None
