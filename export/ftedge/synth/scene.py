"""Static parts of a synthetic long-range thermal scene, in radiometric-like 14-bit counts.

The scene is larger than the frame so the camera can pan and jump across it. Sky (a vertical
gradient with cloud structure) over terrain (ridges, tree lines, buildings), plus a foreground
mask that hides targets passing behind terrain or occluders.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

SKY_COUNTS = (7300.0, 7700.0)  # a cold sky, top to horizon
TERRAIN_COUNTS = (7900.0, 8400.0)
MAX_COUNTS = 16383  # 14-bit sensor


@dataclass
class Scene:
    radiance: np.ndarray  # float32 [H+2m, W+2m]
    foreground: np.ndarray  # bool, True where terrain/occluders hide what flies behind
    horizon: np.ndarray  # int row of the skyline per scene column
    margin: int


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    """Zero-mean, unit-peak low-frequency noise (blurred at a reduced size for speed)."""
    scale = max(1, int(sigma // 4))
    small = rng.normal(0.0, 1.0, (shape[0] // scale + 2, shape[1] // scale + 2)).astype(np.float32)
    small = cv2.GaussianBlur(small, (0, 0), sigmaX=max(sigma / scale, 0.5))
    field = cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return field / (np.abs(field).max() + 1e-6)


def build_scene(rng: np.random.Generator, width: int, height: int, margin: int, terrain: bool) -> Scene:
    h, w = height + 2 * margin, width + 2 * margin
    top, bottom = rng.uniform(*SKY_COUNTS), rng.uniform(*SKY_COUNTS) + 150.0
    radiance = np.repeat(np.linspace(top, bottom, h, dtype=np.float32)[:, None], w, axis=1)
    cloud_cover = rng.uniform(0.0, 1.0)
    clouds = np.clip(_smooth_noise(rng, (h, w), 40.0) + cloud_cover - 0.5, 0.0, None)
    radiance += clouds * rng.uniform(150.0, 450.0)  # clouds are warmer than clear sky
    radiance += _smooth_noise(rng, (h, w), 8.0) * rng.uniform(5.0, 25.0)

    foreground = np.zeros((h, w), dtype=bool)
    horizon = np.full(w, h, dtype=np.int64)
    if terrain:
        base = margin + int(height * rng.uniform(0.62, 0.92))
        ridge = base + 25.0 * _smooth_noise(rng, (1, w), 60.0)[0] + 6.0 * _smooth_noise(rng, (1, w), 6.0)[0]
        tree_line = rng.uniform(0.3, 1.0) * 5.0 * np.abs(_smooth_noise(rng, (1, w), 1.5)[0])
        horizon = np.clip((ridge - tree_line).astype(np.int64), 0, h)
        rows = np.arange(h)[:, None]
        ground = rows >= horizon[None, :]
        terrain_counts = rng.uniform(*TERRAIN_COUNTS)
        texture = _smooth_noise(rng, (h, w), 4.0) * rng.uniform(40.0, 120.0)
        radiance = np.where(ground, terrain_counts + texture + (rows - horizon[None, :]) * 0.8, radiance)
        foreground |= ground
        for _ in range(rng.integers(0, 4)):  # buildings: warm blocks on the skyline
            bw, bh = int(rng.uniform(15, 70)), int(rng.uniform(10, 45))
            bx = int(rng.uniform(0, w - bw))
            by = int(horizon[bx:bx + bw].min()) - bh
            radiance[by:by + bh + 6, bx:bx + bw] = terrain_counts + rng.uniform(100.0, 400.0)
            foreground[by:by + bh + 6, bx:bx + bw] = True
            horizon[bx:bx + bw] = np.minimum(horizon[bx:bx + bw], by)
    return Scene(radiance.astype(np.float32), foreground, horizon, margin)


def add_occluder(scene: Scene, rng: np.random.Generator, cx: float, cy: float, size: float) -> None:
    """A tree in front of the flight path: a canopy at scene point (cx, cy) on a trunk that
    reaches down to the skyline (or the scene's bottom edge)."""
    h, w = scene.radiance.shape
    rx, ry = max(6.0, size * rng.uniform(1.5, 2.5)), max(6.0, size * rng.uniform(1.5, 3.0))
    yy, xx = np.ogrid[:h, :w]
    canopy_shape = ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1.0
    canopy_shape &= _smooth_noise(rng, (h, w), 1.5) > -0.5  # ragged foliage edge
    col = int(np.clip(cx, 0, w - 1))
    trunk_w = max(2.0, rx * 0.25)
    trunk = (np.abs(xx - cx) <= trunk_w / 2) & (yy >= cy) & (yy <= scene.horizon[col] + 2)
    blob = canopy_shape | trunk
    canopy = rng.uniform(*TERRAIN_COUNTS) - 150.0 + 60.0 * _smooth_noise(rng, (h, w), 2.0)
    scene.radiance[blob] = canopy[blob]
    scene.foreground |= blob
