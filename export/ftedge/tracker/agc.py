"""Automatic gain control: 16-bit thermal counts to 8-bit frames.

A percentile linear stretch (default 1 %..99 %) whose limits are smoothed over time so the
image does not flicker. Percentiles are read off the exact 16-bit histogram (the smallest
value whose cumulative count reaches max(p * N, 1)), which integer C code reproduces bit for bit.
8-bit input passes through unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class AgcConfig:
    low_percent: float = 1.0
    high_percent: float = 99.0
    smoothing: float = 0.9  # weight of the previous limits (0: none)
    min_span: float = 32.0  # counts; keeps a flat scene from amplifying noise to full range


def histogram_percentile(histogram: np.ndarray, percent: float) -> int:
    cumulative = np.cumsum(histogram, dtype=np.int64)
    target = max(percent / 100.0 * cumulative[-1], 1.0)  # at least one pixel: 0 % is the minimum
    return int(np.searchsorted(cumulative, target, side="left"))


class PercentileAgc:
    def __init__(self, config: AgcConfig | None = None) -> None:
        self.config = config or AgcConfig()
        self.limits: tuple[float, float] | None = None

    def reset(self) -> None:
        self.limits = None

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if frame.dtype == np.uint8:
            return frame
        if frame.dtype != np.uint16:
            raise ValueError(f"AGC takes uint8 or uint16 frames, not {frame.dtype}")
        cfg = self.config
        hist = np.bincount(frame.ravel(), minlength=65536)
        lo, hi = float(histogram_percentile(hist, cfg.low_percent)), float(histogram_percentile(hist, cfg.high_percent))
        if self.limits is not None:
            a = cfg.smoothing
            lo, hi = a * self.limits[0] + (1 - a) * lo, a * self.limits[1] + (1 - a) * hi
        self.limits = (lo, hi)
        span = max(hi - lo, cfg.min_span)
        scaled = (frame.astype(np.float32) - np.float32(lo)) * np.float32(255.0 / span)
        return np.clip(np.floor(scaled + 0.5), 0, 255).astype(np.uint8)
