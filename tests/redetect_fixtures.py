"""Crafted frames and a stand-in network for the re-detection tests (test_redetect.py and the
studies built on re-detection)."""

from __future__ import annotations

import numpy as np

from ftedge.tracker.core import ReferenceTracker, TrackerConfig
from ftedge.tracker.redetect import RedetectConfig


def noisy_frame(seed: int = 0, shape: tuple[int, int] = (240, 320), level: int = 90, sigma: float = 2.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal(level, sigma, shape), 0, 255).astype(np.uint8)


def put_blob(frame: np.ndarray, x: int, y: int, delta: int, radius: int = 2) -> None:
    yy, xx = np.mgrid[0:frame.shape[0], 0:frame.shape[1]]
    inside = (xx - x) ** 2 + (yy - y) ** 2 <= radius ** 2
    frame[inside] = np.clip(frame[inside].astype(int) + delta, 0, 255)


class SeeingBackend:
    """A stand-in network that sees the target only when the crop's centre region holds a hot blob:
    high presence and peak there, and a box at the crop's centre; otherwise 'lost'."""

    name = "seeing"

    def __init__(self, manifest: dict, atm: bool = False) -> None:
        self.manifest = manifest
        self.atm = atm  # False: ATM is off in the test, a call fails it; True: a mask that changes nothing
        self.runs = 0

    def set_template(self, template: np.ndarray) -> None:
        pass

    def run_sra(self, search: np.ndarray) -> dict[str, np.ndarray]:
        self.runs += 1
        crop = search[0, 0]
        centre = crop[96:160, 96:160]
        seen = centre.max() - np.median(crop) > 40
        iy, ix = np.unravel_index(int(np.argmax(centre)), centre.shape)
        logits = np.full((1, 1, 16, 16), -6.0, np.float32)
        cell_y, cell_x = (96 + iy) // 16, (96 + ix) // 16
        if seen:
            logits[0, 0, cell_y, cell_x] = 4.0
        offset = np.zeros((1, 2, 16, 16), np.float32)
        offset[0, 0], offset[0, 1] = ((96 + ix) % 16 + 0.5) / 16, ((96 + iy) % 16 + 0.5) / 16
        p = 4.0 if seen else -4.0
        return {"centre_logits": logits, "size_map": np.full((1, 2, 16, 16), 6 / 60, np.float32),
                "offset_map": offset, "presence_logits": np.array([[0.0, p]], np.float32)}

    def run_atm(self, sra: dict[str, np.ndarray]) -> np.ndarray:
        if not self.atm:
            raise AssertionError("ATM is off in this test")
        return np.ones_like(sra["centre_logits"])


def tracker_for(manifest: dict, atm: bool = False, **settings: object) -> ReferenceTracker:
    return ReferenceTracker(SeeingBackend(manifest, atm), TrackerConfig.from_manifest(manifest),
                            RedetectConfig(**{"enabled": True, "trigger": 2, "per_frame": 2, "confirm": 1, **settings}))
