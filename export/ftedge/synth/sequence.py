"""Deterministic synthetic anti-UAV thermal sequences with random-access frames.

A sequence is fully determined by its SequenceSpec (seed, size, length, challenges): the
scene, the camera path, the target's flight, size, contrast and visibility are planned once,
and frame t is rendered on demand from them plus noise seeded by (seed, t) — so the same spec
always gives byte-identical frames, in any order.

Challenges (AntiUAV410's attribute names):
  FM  fast motion: sprints and abrupt camera displacements (the paper's Fig. 1 case)
  SV  scale variation: the target approaches or recedes (0.5x..2x)
  OC  occlusion: the flight passes behind a tree canopy / mast
  OV  out of view: the target leaves the frame for a while and comes back
  TC  thermal crossover: the target's contrast fades to zero (and may flip sign)
  DBC dynamic background clutter: birds, hot spots, flight near the tree line
plus a size class from the median target area: TS (< 50 px^2), SS (< 200), MS (< 800), NS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftedge.synth.scene import MAX_COUNTS, Scene, add_occluder, build_scene
from ftedge.synth.targets import blob_sprite, drone_sprite, paste

CHALLENGES = ("FM", "SV", "OC", "OV", "TC", "DBC")
SIZE_CLASSES = (("TS", 50.0), ("SS", 200.0), ("MS", 800.0), ("NS", math.inf))
MIN_VISIBLE = 0.25  # below this visible fraction the target counts as absent
CAMERA_MARGIN = 96


@dataclass(frozen=True)
class SequenceSpec:
    name: str
    seed: int
    width: int = 640
    height: int = 512
    length: int = 150
    challenges: tuple[str, ...] = ()
    fps: float = 25.0


@dataclass
class Distractor:
    kind: str  # "bird" or "hotspot"
    path: np.ndarray  # [T, 2] scene coordinates
    size: tuple[float, float]
    amplitude: float


@dataclass
class FramePlan:
    """Per-frame state of the flight, in scene coordinates."""

    centre: np.ndarray  # [T, 2]
    size: np.ndarray  # [T, 2] box width, height
    amplitude: np.ndarray  # [T] counts above (hot) or below (cold) the background
    camera: np.ndarray  # [T, 2] integer top-left of the view in the scene
    gain: np.ndarray  # [T] slow sensor gain drift
    arm_angle: float = 0.6


def _smooth_walk(rng: np.random.Generator, length: int, terms: int = 3) -> np.ndarray:
    """A smooth zero-mean curve in [-1, 1]: a sum of random low-frequency sinusoids."""
    t = np.arange(length, dtype=np.float64)
    curve = np.zeros(length)
    for _ in range(terms):
        period = rng.uniform(0.5, 2.0) * length
        curve += rng.uniform(0.3, 1.0) * np.sin(2 * math.pi * t / period + rng.uniform(0, 2 * math.pi))
    return curve / (np.abs(curve).max() + 1e-9)


def _span(rng: np.random.Generator, length: int, low: int, high: int) -> tuple[int, int]:
    dur = int(rng.integers(low, high + 1))
    start = int(rng.integers(max(12, length // 5), max(13, length - dur - 5)))
    return start, min(start + dur, length)


def _bump(length: int, start: int, end: int, ramp: int) -> np.ndarray:
    """0 outside [start, end), 1 inside, with linear ramps of `ramp` frames."""
    t = np.arange(length, dtype=np.float64)
    up = np.clip((t - start + ramp) / ramp, 0, 1)
    down = np.clip((end + ramp - t) / ramp, 0, 1)
    return np.minimum(up, down)


class SyntheticSequence:
    def __init__(self, spec: SequenceSpec) -> None:
        unknown = set(spec.challenges) - set(CHALLENGES)
        if unknown:
            raise ValueError(f"sequence {spec.name}: unknown challenges {sorted(unknown)}; use {CHALLENGES}")
        self.spec = spec
        w, h = spec.width, spec.height
        # Re-plan (deterministically) until the target is visible on the first frame, which
        # the tracker initialises on.
        for attempt in range(50):
            rng = np.random.default_rng([spec.seed, 0, attempt])
            self.scene: Scene = build_scene(rng, w, h, CAMERA_MARGIN, terrain=rng.uniform() < 0.9)
            self.plan = self._plan_flight(rng)
            if self._label(0, self._visible_fraction(0))[0]:
                break
        self.distractors = self._plan_distractors(rng) if "DBC" in spec.challenges else []
        # Sensor: vignetting, fixed-pattern noise (column offsets + pixel gains), noise level.
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
        self.vignette = 1.0 - np.float32(rng.uniform(0.0, 0.06)) * r2 / 2
        self.fpn_offset = (rng.normal(0, rng.uniform(2, 8), (1, w)) + rng.normal(0, 2, (h, w))).astype(np.float32)
        self.fpn_gain = (1.0 + rng.normal(0, 0.004, (h, w))).astype(np.float32)
        self.noise_sigma = float(rng.uniform(5.0, 14.0))
        self._labels: list[tuple[bool, list[float]]] | None = None

    # -- planning ---------------------------------------------------------------------------
    def _plan_flight(self, rng: np.random.Generator) -> FramePlan:
        spec, scene = self.spec, self.scene
        n, w, h, m = spec.length, spec.width, spec.height, scene.margin
        ch = set(spec.challenges)
        # Size: sqrt(area) skewed small (over half below ~7 px, as in AntiUAV410), 2..40 px.
        side = 2.5 * (36.0 / 2.5) ** (rng.uniform() ** 1.6)
        aspect = rng.uniform(1.2, 2.2)
        scale = np.exp((math.log(2.0) if "SV" in ch else 0.08) * _smooth_walk(rng, n, 2))
        if "SV" in ch and rng.uniform() < 0.5:  # a steady approach or departure
            scale = np.exp(np.linspace(0, rng.choice([-1, 1]) * math.log(rng.uniform(1.6, 2.0)), n))
        sides = np.clip(side * scale, 2.0, 40.0)
        size = np.stack([sides * math.sqrt(aspect), sides / math.sqrt(aspect)], axis=1)
        size = np.clip(size, 2.0, 48.0)

        # Flight: smooth velocity, in the sky band above the horizon.
        speed = rng.uniform(0.3, 2.0)
        heading = rng.uniform(0, 2 * math.pi)
        vel = np.stack([speed * math.cos(heading) + 1.2 * speed * _smooth_walk(rng, n),
                        0.4 * speed * math.sin(heading) + 0.8 * speed * _smooth_walk(rng, n)], axis=1)
        if "FM" in ch:
            for _ in range(int(rng.integers(1, 3))):
                s, e = _span(rng, n, 6, 15)
                boost = rng.uniform(6.0, 14.0)
                angle = rng.uniform(0, 2 * math.pi)
                vel[s:e] += boost * np.array([math.cos(angle), 0.5 * math.sin(angle)])
        pos = np.cumsum(vel, axis=0)
        # Fly in the sky band: above the skyline (frame coordinates), or near it under DBC.
        skyline = float(np.median(scene.horizon)) - m
        lowest = min(skyline - 30.0 + (25.0 if "DBC" in ch else 0.0), h - 30.0)
        lo = np.array([40.0, 30.0])
        hi = np.array([w - 40.0, max(60.0, lowest)])
        start = rng.uniform(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo))
        pos = start + pos - pos[0]
        # Bounce the flight back into the allowed band (fold, keeps motion smooth).
        for axis in range(2):
            span = hi[axis] - lo[axis]
            rel = np.mod(pos[:, axis] - lo[axis], 2 * span)
            pos[:, axis] = lo[axis] + np.where(rel > span, 2 * span - rel, rel)
        if "OV" in ch:  # fly out of the frame, stay out, come back
            s, e = _span(rng, n, 12, 30)
            out = _bump(n, s, e, ramp=8)
            edge = int(rng.integers(0, 3))  # left, right, top
            target = {0: np.array([-60.0, 0.0]), 1: np.array([w + 60.0, 0.0]), 2: np.array([0.0, -60.0])}[edge]
            for t in range(n):
                goal = pos[t].copy()
                if edge < 2:
                    goal[0] = target[0]
                else:
                    goal[1] = target[1]
                pos[t] = (1 - out[t]) * pos[t] + out[t] * goal

        # Camera: slow drift, plus abrupt displacements under FM.
        cam = m + 0.4 * m * np.stack([_smooth_walk(rng, n), _smooth_walk(rng, n)], axis=1)
        if "FM" in ch:
            for _ in range(int(rng.integers(1, 3))):
                t0 = int(rng.integers(15, n - 5))
                cam[t0:] += rng.uniform(-0.9, 0.9, 2) * m
        cam = np.clip(np.round(cam), 0, 2 * m).astype(np.int64)
        centre = pos + cam  # scene coordinates

        # Contrast: hot (mostly) or cold, with thermal crossover fading it to zero.
        amplitude = np.full(n, rng.choice([1.0, 1.0, 1.0, -1.0]) * rng.uniform(80.0, 420.0))
        amplitude *= 1.0 + 0.1 * _smooth_walk(rng, n)
        if "TC" in ch:
            s, e = _span(rng, n, 10, 30)
            amplitude *= 1.0 - _bump(n, s, e, ramp=15)
            if rng.uniform() < 0.3:
                amplitude[e:] *= -0.6
        if "OC" in ch:
            t_oc = int(rng.integers(n // 3, 2 * n // 3))
            add_occluder(scene, rng, float(centre[t_oc, 0]), float(centre[t_oc, 1]), float(sides[t_oc]))
        gain = 1.0 + rng.uniform(0.005, 0.03) * _smooth_walk(rng, n, 1)
        return FramePlan(centre, size, amplitude, cam, gain, arm_angle=float(rng.uniform(0.4, 0.9)))

    def _plan_distractors(self, rng: np.random.Generator) -> list[Distractor]:
        n = self.spec.length
        scene_h, scene_w = self.scene.radiance.shape
        out = []
        for _ in range(int(rng.integers(2, 6))):
            if rng.uniform() < 0.6:
                start = rng.uniform([0, 0], [scene_w, scene_h * 0.6])
                vel = rng.uniform(-2.5, 2.5, 2)
                path = start + np.arange(n)[:, None] * vel + 4.0 * np.stack(
                    [_smooth_walk(rng, n), _smooth_walk(rng, n)], axis=1)
                sz = rng.uniform(2.0, 7.0)
                out.append(Distractor("bird", path, (sz * 1.6, sz), rng.uniform(60.0, 250.0)))
            else:
                col = int(rng.integers(0, scene_w))
                row = float(min(self.scene.horizon[col], scene_h - 5)) + rng.uniform(2, 20)
                sz = rng.uniform(2.0, 6.0)
                out.append(Distractor("hotspot", np.tile([col, row], (n, 1)).astype(float), (sz, sz),
                                      rng.uniform(200.0, 900.0)))
        return out

    # -- rendering --------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.spec.length

    def _render(self, t: int) -> tuple[np.ndarray, float]:
        spec, plan = self.spec, self.plan
        ox, oy = (int(v) for v in plan.camera[t])
        view = self.scene.radiance[oy:oy + spec.height, ox:ox + spec.width].copy()
        hidden = self.scene.foreground[oy:oy + spec.height, ox:ox + spec.width]
        for d in self.distractors:
            flap = 1.0 + 0.3 * math.sin(t * 1.3) if d.kind == "bird" else 1.0
            paste(view, blob_sprite(*d.size), d.path[t, 0] - ox, d.path[t, 1] - oy, d.amplitude * flap)
        w, h = plan.size[t]
        sprite = drone_sprite(w, h, plan.arm_angle)
        cx, cy = plan.centre[t, 0] - ox, plan.centre[t, 1] - oy
        visible = paste(view, sprite, cx, cy, float(plan.amplitude[t]), hidden)
        noise = np.random.default_rng([spec.seed, 1, t]).normal(0.0, self.noise_sigma, view.shape)
        counts = view * self.vignette * np.float32(plan.gain[t]) * self.fpn_gain + self.fpn_offset + noise
        return np.clip(np.round(counts), 0, MAX_COUNTS).astype(np.uint16), visible

    def distractor_boxes(self, t: int) -> list[tuple[str, list[float]]]:
        """The birds and hot spots on frame t (DBC sequences), as (kind, [x, y, w, h]) in frame pixels;
        those outside the frame are left out. Where a tracker's jump landed is scored against these."""
        ox, oy = (int(v) for v in self.plan.camera[t])
        out = []
        for d in self.distractors:
            w, h = d.size
            x, y = float(d.path[t, 0]) - ox - w / 2, float(d.path[t, 1]) - oy - h / 2
            if x + w > 0 and y + h > 0 and x < self.spec.width and y < self.spec.height:
                out.append((d.kind, [x, y, float(w), float(h)]))
        return out

    def frame16(self, t: int) -> np.ndarray:
        """Frame t as 14-bit counts in a uint16 array [H, W]."""
        return self._render(t)[0]

    def _label(self, t: int, visible: float) -> tuple[bool, list[float]]:
        spec, plan = self.spec, self.plan
        ox, oy = plan.camera[t]
        w, h = plan.size[t]
        x0, y0 = plan.centre[t, 0] - ox - w / 2, plan.centre[t, 1] - oy - h / 2
        cx0, cy0 = max(x0, 0.0), max(y0, 0.0)
        cx1, cy1 = min(x0 + w, spec.width), min(y0 + h, spec.height)
        in_frame = max(cx1 - cx0, 0) * max(cy1 - cy0, 0) / (w * h)
        exists = in_frame >= MIN_VISIBLE and visible >= MIN_VISIBLE
        box = [round(float(cx0), 2), round(float(cy0), 2), round(float(cx1 - cx0), 2), round(float(cy1 - cy0), 2)]
        return bool(exists), box if exists else []

    def labels(self) -> tuple[list[int], list[list[float]]]:
        """AntiUAV410-style labels: exist flags and gt_rect ([x, y, w, h], or [] when absent)."""
        if self._labels is None:
            self._labels = [self._label(t, self._visible_fraction(t)) for t in range(len(self))]
        return [int(e) for e, _ in self._labels], [b for _, b in self._labels]

    def _visible_fraction(self, t: int) -> float:
        """Visible fraction of the target sprite, without rendering the whole frame."""
        spec, plan = self.spec, self.plan
        ox, oy = (int(v) for v in plan.camera[t])
        probe = np.zeros((spec.height, spec.width), dtype=np.float32)
        hidden = self.scene.foreground[oy:oy + spec.height, ox:ox + spec.width]
        w, h = plan.size[t]
        return paste(probe, drone_sprite(w, h, plan.arm_angle), plan.centre[t, 0] - ox, plan.centre[t, 1] - oy,
                     1.0, hidden)

    def attributes(self) -> list[str]:
        exist, boxes = self.labels()
        areas = [b[2] * b[3] for b in boxes if b]
        median = float(np.median(areas)) if areas else 0.0
        size_class = next(name for name, limit in SIZE_CLASSES if median < limit)
        return [*self.spec.challenges, size_class]
