"""Square crops around the target, exactly as the official tracker cuts them.

side = ceil(factor * max(sqrt(w * h), floor)), floor 0 (the official crop) unless a model was
trained with a search floor (manifest `input.search.floor`, docs/tracker-settings.md); the
top-left corner is Python's round() (half to even) of the centre minus half the side; the part
outside the frame is zero-padded — including the official arithmetic's extra column/row of
padding at the right/bottom edge whenever the crop reaches it — and the square is resized to the output size bilinearly on the 8-bit image.

The resize mode (manifest `input.resize`, docs/tracker-settings.md):
  exact     OpenCV's INTER_LINEAR_EXACT: bit-exact by design on every machine, what the project's
            models are trained on and what the C runtime reproduces;
  official  cv2.resize's default INTER_LINEAR, as the official sample_target: what an official
            checkpoint was trained and evaluated with. The two differ by at most one grey level
            on a few percent of the pixels.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


RESIZE_MODES = ("exact", "official")
_INTERPOLATION = {"exact": cv2.INTER_LINEAR_EXACT, "official": cv2.INTER_LINEAR}


class CropError(ValueError):
    pass


def check_resize(mode: str) -> str:
    if mode not in _INTERPOLATION:
        raise ValueError(f"resize mode {mode!r} is unknown: choose {' or '.join(RESIZE_MODES)}")
    return mode


def crop_window(box: list[float], factor: float, floor: float = 0.0) -> tuple[int, int, int]:
    """(x1, y1, side) of the square crop for a [x, y, w, h] box, cut as if the box's sqrt(w h)
    were at least `floor` px."""
    x, y, w, h = box
    side = math.ceil(max(math.sqrt(w * h), floor) * factor)
    if side < 1:
        raise CropError(f"box {box} is too small to crop at factor {factor}")
    return round(x + 0.5 * w - side * 0.5), round(y + 0.5 * h - side * 0.5), side


def sample_target(frame: np.ndarray, box: list[float], factor: float, output_size: int,
                  resize: str = "exact", floor: float = 0.0) -> tuple[np.ndarray, float]:
    """The [output_size, output_size] uint8 crop and its resize factor (output / side)."""
    interpolation = _INTERPOLATION[check_resize(resize)]
    x1, y1, side = crop_window(box, factor, floor)
    x2, y2 = x1 + side, y1 + side
    height, width = frame.shape[:2]
    x1_pad, y1_pad = max(0, -x1), max(0, -y1)
    x2_pad, y2_pad = max(x2 - width + 1, 0), max(y2 - height + 1, 0)
    inner = frame[max(y1 + y1_pad, 0):max(y2 - y2_pad, 0), max(x1 + x1_pad, 0):max(x2 - x2_pad, 0)]
    if inner.size == 0 or inner.shape[0] + y1_pad + y2_pad != side or inner.shape[1] + x1_pad + x2_pad != side:
        padded = np.zeros((side, side), dtype=frame.dtype)  # the crop misses the frame entirely
    else:
        padded = cv2.copyMakeBorder(inner, y1_pad, y2_pad, x1_pad, x2_pad, cv2.BORDER_CONSTANT, value=0)
    return cv2.resize(padded, (output_size, output_size), interpolation=interpolation), output_size / side
