"""Re-detection: getting the target back after SRA has lost it (an extension of the paper, off
for official checkpoints; docs/tracker-settings.md, "Re-detection").

The lost frame on which SRA's run of frames called lost reaches `trigger`, and every lost
frame after it, is a scan frame. A scan visits, one verification at a time, the ranks
0..peaks-1 of the full-frame detector's proposals (ftedge.tracker.proposals, those within
`radius` crop sides of the last trusted box first, recomputed on each scan frame so positions
are fresh), then `coverage` cells of a half-side grid around the last trusted box out to
`radius` sides, nearest first, so a target the detector misses is still visited over time;
then the next scan starts where the coverage left off. A verification runs the SRA graph on a crop centred on the
candidate at `factor` (default 8: at the trained 6 the same hits come with more false passes,
docs/results/2026-12-24-redetect-ceiling.md) of the last trusted target size, with the original
template and the Hann window off, and decodes its box as tracking does.

Acceptance: a verification passes when presence >= accept_presence and the raw peak >=
accept_peak and its box's sqrt(w h) is within `size_ratio` of the last trusted one. A pass is
pending until it passes again on each of the next `confirm - 1` frames (re-verified at its own
box, the first verification of that frame); a pending one that fails is dropped and the scan
goes on. Among this frame's passes the highest peak wins. An accepted candidate becomes the box,
the factor returns to the base with the window on, and tracking resumes from it.

While scanning, ATM is not run: the frame is already called lost and ATM's mask only reweights
the crop around the held box, so the spare time goes to verifications (the C runtime's budget
rule, docs/runtime.md). A frame SRA does not call lost ends the scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ftedge.tracker.crop import crop_window
from ftedge.tracker.proposals import check_window

REDETECT_DEFAULTS: dict[str, Any] = {
    "enabled": False, "trigger": 2, "per_frame": 2, "peaks": 8, "coverage": 2, "tophat": 15,
    "min_contrast": 8, "factor": 8.0, "radius": 2.5, "accept_presence": 0.0, "accept_peak": 0.4, "size_ratio": 2.0,
    "confirm": 2,
}


@dataclass(frozen=True)
class RedetectConfig:
    enabled: bool = REDETECT_DEFAULTS["enabled"]
    trigger: int = REDETECT_DEFAULTS["trigger"]  # consecutive lost frames before scanning
    per_frame: int = REDETECT_DEFAULTS["per_frame"]  # verifications per scan frame (fixed mode)
    peaks: int = REDETECT_DEFAULTS["peaks"]  # detector ranks visited per scan
    coverage: int = REDETECT_DEFAULTS["coverage"]  # coverage cells visited per scan
    tophat: int = REDETECT_DEFAULTS["tophat"]  # detector window, px (odd)
    min_contrast: int = REDETECT_DEFAULTS["min_contrast"]  # grey levels for a detector peak
    factor: float = REDETECT_DEFAULTS["factor"]  # verification crop, of the last trusted size
    radius: float = REDETECT_DEFAULTS["radius"]  # near area, in verification crop sides
    accept_presence: float = REDETECT_DEFAULTS["accept_presence"]
    accept_peak: float = REDETECT_DEFAULTS["accept_peak"]
    size_ratio: float = REDETECT_DEFAULTS["size_ratio"]  # box size within this factor of the trusted
    confirm: int = REDETECT_DEFAULTS["confirm"]  # frames in a row a candidate must pass

    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ValueError(f"re-detection setting {what} (redetect.*)")
        need(self.trigger >= 1, f"trigger {self.trigger} must be at least 1 lost frame")
        need(self.per_frame >= 0, f"per_frame {self.per_frame} must be 0 (budget only) or more verifications")
        need(self.peaks >= 0 and self.coverage >= 0 and self.peaks + self.coverage >= 1,
             f"peaks {self.peaks} + coverage {self.coverage} must visit at least one candidate per scan")
        check_window(self.tophat)
        need(0 <= self.min_contrast <= 255, f"min_contrast {self.min_contrast} must be 0..255 grey levels")
        need(self.factor > 0, f"factor {self.factor} must be above 0")
        need(self.radius >= 0, f"radius {self.radius} must be 0 or more crop sides")
        need(0 <= self.accept_presence <= 1 and 0 <= self.accept_peak <= 1,
             f"accept_presence {self.accept_presence} / accept_peak {self.accept_peak} must be within 0..1")
        need(self.size_ratio >= 1, f"size_ratio {self.size_ratio} must be at least 1")
        need(self.confirm >= 1, f"confirm {self.confirm} must be at least 1 frame")

    @classmethod
    def from_manifest(cls, manifest: dict[str, Any], **overrides: Any) -> "RedetectConfig":
        """The manifest's `redetect` section (absent in older manifests: off)."""
        values = {k: v for k, v in manifest.get("redetect", {}).items() if k in REDETECT_DEFAULTS}
        values.update(overrides)
        return cls(**values)


@dataclass
class Verification:
    centre: tuple[float, float]
    kind: str  # "peak", "cell" or "confirm"
    presence: float
    peak: float
    box: list[float]
    passed: bool


@dataclass
class RedetectState:
    """What re-detection carries between frames."""

    lost_run: int = 0  # consecutive frames called lost
    rank: int = 0  # next candidate of the current scan: < peaks a detector rank, then a cell
    coverage_next: int = 0  # next cell of the coverage order
    pending: Verification | None = None
    passes: int = 0  # consecutive frames the pending candidate passed
    trusted: list[float] = field(default_factory=list)  # last box not called lost
    scans: int = 0
    accepted: int = 0

    def trust(self, box: list[float]) -> None:
        """`box` is trusted (a frame not called lost, or an accepted candidate): any lost run, scan
        position and pending candidate end, and verifications are sized from it."""
        self.lost_run, self.rank, self.pending, self.passes = 0, 0, None, 0
        self.trusted = list(box)


def coverage_cells(width: int, height: int, side: int, centre: tuple[float, float],
                   radius: float) -> list[tuple[float, float]]:
    """Centres of the coverage grid: every half crop side from `centre` (so no point of the near
    area is more than a quarter side from one; verifications pass about as often up to 0.3 side
    off the target, docs/tracker-settings.md), those inside the frame and within `radius` sides
    (Chebyshev), nearest first (ties: row-major). The centre itself always counts."""
    step = 0.5 * side
    reach = int(math.floor(radius * 2 + 1e-9))
    cells = []
    for j in range(-reach, reach + 1):
        for i in range(-reach, reach + 1):
            x, y = centre[0] + i * step, centre[1] + j * step
            if (i == 0 and j == 0) or (0 <= x < width and 0 <= y < height):
                cells.append((i * i + j * j, j, i, x, y))
    cells.sort()
    return [(x, y) for _, _, _, x, y in cells]


def box_centre(box: list[float]) -> tuple[float, float]:
    return box[0] + 0.5 * box[2], box[1] + 0.5 * box[3]


def verification_side(trusted: list[float], factor: float, floor: float) -> int:
    return crop_window(trusted, factor, floor)[2]


def box_size_ok(box: list[float], trusted: list[float], ratio: float) -> bool:
    size, ref = math.sqrt(box[2] * box[3]), math.sqrt(trusted[2] * trusted[3])
    return ref / ratio <= size <= ref * ratio
