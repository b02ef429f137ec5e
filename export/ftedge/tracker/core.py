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

With re-detection on (manifest `redetect`, ftedge.tracker.redetect; not in the paper), a frame
SRA calls lost after `trigger` such frames in a row also verifies candidates elsewhere in the
frame (after_frame), and an accepted one becomes the box.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ftedge.tracker.agc import PercentileAgc
from ftedge.tracker.backends import Backend
from ftedge.tracker.crop import check_resize, sample_target
from ftedge.tracker.decode import clip_box, decode_box, hann_window, map_box_back, score_map
from ftedge.tracker.proposals import Proposal, propose
from ftedge.tracker.redetect import (RedetectConfig, RedetectState, Verification, box_centre, box_size_ok,
                                     coverage_cells, verification_side)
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
    scan: bool = False  # a scan frame: re-detection had it (verified may be 0 where a budget left no time)
    verified: int = 0  # verifications run on this frame
    reacquired: bool = False  # a verified candidate was accepted: box, presence and peak are its

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max())
    return e / e.sum()


class ReferenceTracker:
    def __init__(self, backend: Backend, config: TrackerConfig | None = None,
                 redetect: RedetectConfig | None = None) -> None:
        self.backend = backend
        self.config = config or TrackerConfig.from_manifest(backend.manifest)
        self.redetect = redetect or RedetectConfig.from_manifest(backend.manifest)
        self.rd = RedetectState()
        self.verifications: list[Verification] = []  # this frame's, for views and studies
        self._cells: list[tuple[float, float]] = []
        self.window = hann_window(backend.manifest["decode"]["feat_size"])
        self.agc = PercentileAgc()
        self.state: list[float] = []
        self.factor = self.config.base_factor
        self.use_hann = True
        # The last crops fed to the graphs (uint8), for calibration-data collection.
        self.template_crop: np.ndarray | None = None
        self.search_crop: np.ndarray | None = None
        self.last_grey: np.ndarray | None = None  # the last tracked frame after AGC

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
        self.rd = RedetectState(trusted=list(box))
        self.verifications = []

    @property
    def scanning(self) -> bool:
        """Whether a scan is under way as this frame starts (the last frame verified candidates)."""
        return self.redetect.enabled and self.rd.lost_run >= self.redetect.trigger

    def track(self, frame: np.ndarray, use_atm: bool, verifications: int | None = None) -> FrameResult:
        """verifications: how many re-detection may run on this frame (None: redetect.per_frame)."""
        grey = self.last_grey = self._grey8(frame)
        crop, resize_factor = self.crop_search(grey)
        sra = self.backend.run_sra(crop.astype(np.float32)[None, None])
        # While scanning, re-detection has the frame's spare time; ATM only reweights the held crop.
        mask = self.backend.run_atm(sra) if use_atm and not self.scanning else None
        result = self.update(grey, sra, mask, resize_factor)
        if self.redetect.enabled:
            slots = self.redetect.per_frame if verifications is None else verifications
            result = self.after_frame(grey, result, slots)
        return result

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

    # -- re-detection (ftedge.tracker.redetect) --------------------------------------------------
    def resume_from(self, box: list[float]) -> None:
        """Tracking goes on from `box` (an accepted candidate): the base factor with the window on,
        and re-detection starts over with `box` as the last trusted one."""
        self.state = list(box)
        self.factor, self.use_hann = self.config.base_factor, True
        self.rd.trust(box)

    def verify(self, grey: np.ndarray, centre: tuple[float, float], kind: str) -> Verification:
        """One SRA run centred on `centre` at redetect.factor of the last trusted size, Hann off."""
        cfg, rd, trusted = self.config, self.redetect, self.rd.trusted
        w, h = trusted[2], trusted[3]
        around = [centre[0] - 0.5 * w, centre[1] - 0.5 * h, w, h]
        crop, resize_factor = sample_target(grey, around, rd.factor, cfg.search_size, cfg.resize, cfg.search_floor)
        sra = self.backend.run_sra(crop.astype(np.float32)[None, None])
        scores = score_map(sra["centre_logits"], None, cfg.score_clamp)[0, 0]
        box_norm = decode_box(scores, sra["size_map"][0], sra["offset_map"][0])
        box = clip_box(map_box_back(box_norm, around, cfg.search_size, resize_factor), grey.shape[0], grey.shape[1],
                       cfg.clip_margin, cfg.box_min_size)
        presence = float(softmax(sra["presence_logits"][0].astype(np.float64))[cfg.presence_index])
        peak = float(scores.max())
        passed = presence >= rd.accept_presence and peak >= rd.accept_peak and box_size_ok(box, trusted, rd.size_ratio)
        return Verification(centre, kind, presence, peak, box, passed)

    def _next_candidate(self, grey: np.ndarray, proposals: list[Proposal] | None
                        ) -> tuple[tuple[float, float] | None, str, list[Proposal] | None]:
        """The scan's next candidate (None when the scan has nothing to visit), and the frame's proposals."""
        cfg, rd, st = self.config, self.redetect, self.rd
        for _ in range(2):  # at most one wrap to a new scan
            if st.rank == 0:
                st.scans += 1
            if st.rank < rd.peaks:
                if proposals is None:
                    t = st.trusted
                    proposals = propose(grey, rd.peaks, rd.tophat, rd.min_contrast, box_centre(t),
                                        rd.radius * verification_side(t, rd.factor, cfg.search_floor))
                if st.rank < len(proposals):
                    p = proposals[st.rank]
                    st.rank += 1
                    return (p.x + 0.5, p.y + 0.5), "peak", proposals
                st.rank = rd.peaks  # fewer peaks than ranks: on to the cells
            if st.rank < rd.peaks + rd.coverage:
                cell = self._cells[st.coverage_next % len(self._cells)]
                st.coverage_next += 1
                st.rank += 1
                if st.rank >= rd.peaks + rd.coverage:
                    st.rank = 0
                return cell, "cell", proposals
            st.rank = 0
        return None, "", proposals

    def after_frame(self, grey: np.ndarray, result: FrameResult, slots: int) -> FrameResult:
        """Re-detection's part of a frame SRA has decided: count lost frames, verify up to `slots`
        candidates on a scan frame, and resume from an accepted one."""
        cfg, rd, st = self.config, self.redetect, self.rd
        self.verifications = []
        if not result.absent:
            st.trust(result.box)
            return result
        st.lost_run += 1
        if st.lost_run < rd.trigger:
            return result
        if st.lost_run == rd.trigger:  # a new lost period: the coverage starts nearest the trusted box
            st.rank, st.coverage_next = 0, 0
            t = st.trusted
            side = verification_side(t, rd.factor, cfg.search_floor)
            self._cells = coverage_cells(grey.shape[1], grey.shape[0], side, box_centre(t), rd.radius)
        result.scan = True
        best: Verification | None = None
        proposals: list[Proposal] | None = None
        for slot in range(slots):
            if slot == 0 and st.pending is not None:
                v = self.verify(grey, box_centre(st.pending.box), "confirm")
                st.pending, st.passes = (v, st.passes + 1) if v.passed else (None, 0)
            else:
                centre, kind, proposals = self._next_candidate(grey, proposals)
                if centre is None:
                    break
                v = self.verify(grey, centre, kind)
                if v.passed and (best is None or v.peak > best.peak):
                    best = v
            self.verifications.append(v)
        result.verified = len(self.verifications)
        accept = None
        if st.pending is not None and st.passes >= rd.confirm:
            accept = st.pending
        elif best is not None and st.pending is None:
            st.pending, st.passes = best, 1
            if rd.confirm <= 1:
                accept = best
        if accept is None:
            return result
        self.resume_from(accept.box)
        st.accepted += 1
        result.box, result.presence, result.peak_score = list(accept.box), accept.presence, accept.peak
        result.absent, result.reacquired = False, True
        return result
