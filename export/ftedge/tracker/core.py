"""The reference tracker: crop, infer, decode, and FocusTrack's search region adjustment.

Per frame: crop the search region at the current factor around the previous box, run the
SRA graph (and ATM when asked), score = sigmoid(centre_logits [* mask]), weight it with the
Hann window when that is on, decode the box at the maximum, map it back and clip it. Then SRA:
presence = softmax(presence_logits)[presence_index]; if presence < T_logits and the raw peak score <
T_score, the factor grows by `step` up to `max_factor` and the Hann window goes off;
otherwise the factor returns to the base and the window comes back on.

On a frame called lost, `lost_box` (manifest sra.lost_box) decides what the next crop is cut
around: `follow` (the official tracker) moves the box to this frame's best response anyway;
`hold` keeps the last box the tracker did not call lost, so the enlarged search grows around
where the target was seen rather than around background the response picked.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ftedge.tracker.agc import PercentileAgc
from ftedge.tracker.backends import Backend
from ftedge.tracker.crop import check_resize, sample_target
from ftedge.tracker.decode import clip_box, decode_box, hann_window, map_box_back, score_map
from ftedge.tracker.sra import LOST_BOX_MODES, SRA_DEFAULTS


@dataclass
class TrackerConfig:
    t_logits: float = SRA_DEFAULTS["t_logits"]
    t_score: float = SRA_DEFAULTS["t_score"]
    base_factor: float = SRA_DEFAULTS["base_factor"]
    step: float = SRA_DEFAULTS["step"]
    max_factor: float = SRA_DEFAULTS["max_factor"]
    template_factor: float = 2.0
    template_size: int = 128
    search_size: int = 256
    score_clamp: float = 1e-4
    clip_margin: int = 10  # the box keeps this many px inside the frame (official clip_box margin)
    box_min_size: int = 10  # boxes are at least this wide and high (the official margin's other job)
    resize: str = "exact"  # crop resize: exact (INTER_LINEAR_EXACT) or official (INTER_LINEAR)
    presence_index: int = 1  # which of the two presence logits' softmax is "present"
    sra: bool = True  # False: a fixed search factor (base_factor) with the Hann window always on
    lost_box: str = "follow"  # on a frame called lost: follow its response (official) or hold the box
    search_floor: float = 0.0  # the search crop treats a smaller sqrt(w h) as this many px (0: official)

    def __post_init__(self) -> None:
        check_resize(self.resize)
        if self.presence_index not in (0, 1):
            raise ValueError(f"presence index {self.presence_index} must be 0 or 1 (sra.presence_index)")
        if not self.box_min_size >= 1:
            raise ValueError(f"box minimum size {self.box_min_size} must be at least 1 px")
        if not self.search_floor >= 0:
            raise ValueError(f"search floor {self.search_floor} must be 0 (none) or more px (input.search.floor)")
        if not self.step > 0:
            raise ValueError(f"SRA step {self.step} must be above 0 (sra.step)")
        if self.sra and not self.max_factor >= self.base_factor:
            raise ValueError(f"SRA max factor {self.max_factor} is below the base factor {self.base_factor}: "
                             "raise sra.max_factor")
        if self.lost_box not in LOST_BOX_MODES:
            raise ValueError(f"lost box {self.lost_box!r} is unknown: choose {' or '.join(LOST_BOX_MODES)} (sra.lost_box)")

    @classmethod
    def from_manifest(cls, manifest: dict[str, Any], **overrides: Any) -> "TrackerConfig":
        sra, inp, dec = manifest["sra"], manifest["input"], manifest["decode"]
        values = dict(t_logits=sra["t_logits"], t_score=sra["t_score"], base_factor=sra["base_factor"],
                      step=sra["step"], max_factor=sra["max_factor"], template_factor=inp["template"]["factor"],
                      template_size=inp["template"]["size"], search_size=inp["search"]["size"],
                      score_clamp=dec["score_clamp"], clip_margin=dec["box_clip_margin"],
                      # Manifests older than these fields: today's behaviour (one margin, exact).
                      box_min_size=dec.get("box_min_size", dec["box_clip_margin"]),
                      resize=inp.get("resize", "exact"), presence_index=sra.get("presence_index", 1),
                      lost_box=sra.get("lost_box", "follow"), search_floor=inp["search"].get("floor", 0.0))
        values.update(overrides)
        return cls(**values)


@dataclass
class FrameResult:
    box: list[float]  # [x, y, w, h] in the frame: the box the next crop is cut around
    presence: float
    peak_score: float  # max of the raw score map (before the Hann window)
    factor: float  # the search factor used on this frame
    atm_used: bool
    hann: bool  # whether the window weighted this frame's decoding
    absent: bool  # the tracker's own "lost it" verdict: presence < T_logits and peak < T_score

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max())
    return e / e.sum()


class ReferenceTracker:
    def __init__(self, backend: Backend, config: TrackerConfig | None = None) -> None:
        self.backend = backend
        self.config = config or TrackerConfig.from_manifest(backend.manifest)
        self.window = hann_window(backend.manifest["decode"]["feat_size"])
        self.agc = PercentileAgc()
        self.state: list[float] = []
        self.factor = self.config.base_factor
        self.use_hann = True
        # The last crops fed to the graphs (uint8), for calibration-data collection.
        self.template_crop: np.ndarray | None = None
        self.search_crop: np.ndarray | None = None

    def _grey8(self, frame: np.ndarray) -> np.ndarray:
        return self.agc(frame)  # 16-bit through AGC; 8-bit unchanged

    def initialize(self, frame: np.ndarray, box: list[float]) -> None:
        cfg = self.config
        self.agc.reset()
        crop, _ = sample_target(self._grey8(frame), box, cfg.template_factor, cfg.template_size, cfg.resize)
        self.template_crop = crop
        self.backend.set_template(crop.astype(np.float32)[None, None])
        self.state = list(box)
        self.factor = cfg.base_factor
        self.use_hann = True

    def track(self, frame: np.ndarray, use_atm: bool) -> FrameResult:
        grey = self._grey8(frame)
        crop, resize_factor = self.crop_search(grey)
        sra = self.backend.run_sra(crop.astype(np.float32)[None, None])
        mask = self.backend.run_atm(sra) if use_atm else None
        return self.update(grey, sra, mask, resize_factor)

    def crop_search(self, grey: np.ndarray) -> tuple[np.ndarray, float]:
        """The search crop around the current box at the current factor (uint8), and its resize factor."""
        cfg = self.config
        crop, resize_factor = sample_target(grey, self.state, self.factor, cfg.search_size, cfg.resize,
                                            cfg.search_floor)
        self.search_crop = crop
        return crop, resize_factor

    def update(self, grey: np.ndarray, sra: dict[str, np.ndarray], mask: np.ndarray | None,
               resize_factor: float) -> FrameResult:
        """Decodes the graphs' outputs for the crop_search crop into the frame's box, then applies
        SRA's rule (presence < T_logits and peak < T_score: factor + step, Hann off, and with
        lost_box hold the box stays where it was)."""
        cfg = self.config
        factor, hann, use_atm = self.factor, self.use_hann, mask is not None
        scores = score_map(sra["centre_logits"], mask, cfg.score_clamp)[0, 0]
        response = scores * self.window if hann else scores
        box_norm = decode_box(response, sra["size_map"][0], sra["offset_map"][0])
        box = map_box_back(box_norm, self.state, cfg.search_size, resize_factor)
        decoded = clip_box(box, grey.shape[0], grey.shape[1], cfg.clip_margin, cfg.box_min_size)

        presence = float(softmax(sra["presence_logits"][0].astype(np.float64))[cfg.presence_index])
        peak = float(scores.max())
        lost = presence < cfg.t_logits and peak < cfg.t_score
        if not (cfg.sra and lost and cfg.lost_box == "hold"):
            self.state = decoded
        if cfg.sra:
            if lost:
                self.factor = min(self.factor + cfg.step, cfg.max_factor)
                self.use_hann = False
            else:
                self.factor = cfg.base_factor
                self.use_hann = True
        return FrameResult(list(self.state), presence, peak, factor, use_atm, hann, lost)
