"""How well a model's SRA run verifies re-detection candidates: on the frames a tracker calls lost,
one verification (ReferenceTracker.verify: factor redetect.factor of the last trusted size, the
first frame's template, Hann off) centred on the drone, and one on each detector peak away from it.

  python -m ftedge.studies.verification_probe --split val --model artifacts/vitn
  python -m ftedge.studies.verification_probe --split val --model artifacts/vitn --model artifacts/vitn-new
  python -m ftedge.studies.verification_probe --split val --model artifacts/vitn --factor 6 --factor 8

The lost frames, their trusted boxes and AGC'd frames come from the first --model's tracker (SRA +
ATM, re-detection off), so every model verifies the very same crops. A verification on the drone
counts as found when peak >= T and its box overlaps the label (IoU > 0); one on a peak away from
the drone (Chebyshev distance above half the verification side), a false pass when peak >= T.
Both rates are given for several T: the acceptance threshold redetect.accept_peak trades the one
for the other. --factor verifies at other crop factors than the manifest's redetect.factor (the
frames, centres and "away" distances are the first verifier's: the first model, the first factor). Writes
--out/verification_probe.json and .md.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftedge.datasets import DatasetError, Sequence, load_sequences
from ftedge.eval.metrics import iou
from ftedge.manifest import ManifestError
from ftedge.studies.report_files import write_report
from ftedge.tracker.backends import make_backend
from ftedge.tracker.core import ReferenceTracker, TrackerConfig
from ftedge.tracker.proposals import propose
from ftedge.tracker.redetect import RedetectConfig, verification_side

THRESHOLDS = (0.2, 0.3, 0.4, 0.5)
OFFSETS = (0.0, 0.2)  # of the verification side, in a fixed random direction per frame
PEAKS = 8


@dataclass
class Tally:
    """Per model: the peak of each on-drone verification (and whether its box overlaps the label),
    and the peak of each away-from-drone one."""

    on_drone: dict[float, list[tuple[float, bool]]] = field(default_factory=lambda: {o: [] for o in OFFSETS})
    away: list[float] = field(default_factory=list)

    def found(self, offset: float, threshold: float) -> float:
        runs = self.on_drone[offset]
        return 100.0 * sum(p >= threshold and hit for p, hit in runs) / max(len(runs), 1)

    def false_pass(self, threshold: float) -> float:
        return 100.0 * sum(p >= threshold for p in self.away) / max(len(self.away), 1)


def overlaps(box: list[float], label: list[float]) -> bool:
    return bool(iou(np.array([box], np.float64), np.array([label], np.float64))[0] > 0)


def _verifiers(model: Path, threads: int, factors: list[float]) -> list[ReferenceTracker]:
    """One verifier per factor (none given: the manifest's redetect.factor), sharing the model's session."""
    backend = make_backend("onnx", model, "fp32", threads)
    manifest_factor = RedetectConfig.from_manifest(backend.manifest).factor
    return [ReferenceTracker(backend, TrackerConfig.from_manifest(backend.manifest),
                             RedetectConfig(factor=f, accept_presence=0.0, accept_peak=0.0, size_ratio=1e9))
            for f in factors or [manifest_factor]]


def probe_sequence(seq: Sequence, trackers: list[ReferenceTracker], seed: int, tallies: list[Tally]) -> int:
    """Adds this sequence's verifications to `tallies`; returns its lost frames with the drone present."""
    rng = np.random.default_rng(seed)
    frames = seq.frames()
    first = next(frames)
    for tr in trackers:
        tr.initialize(first, seq.init_box)
    lead = trackers[0]
    trusted, lost_present = list(seq.init_box), 0
    for t, frame in enumerate(frames, start=1):
        result = lead.track(frame, True)
        if not result.absent:
            trusted = list(result.box)
            continue
        grey = lead.last_grey
        side = verification_side(trusted, lead.redetect.factor, lead.config.search_floor)
        gt = seq.gt_rect[t] if seq.exist[t] else None
        gx, gy = (gt[0] + gt[2] / 2, gt[1] + gt[3] / 2) if gt else (math.inf, math.inf)
        angle = rng.uniform(0, 2 * math.pi)
        peaks = [(p.x + 0.5, p.y + 0.5) for p in propose(grey, PEAKS, lead.redetect.tophat, lead.redetect.min_contrast)]
        away = [c for c in peaks if max(abs(c[0] - gx), abs(c[1] - gy)) > side / 2]
        lost_present += gt is not None
        for tr, tally in zip(trackers, tallies):
            tr.rd.trusted = trusted
            if gt is not None:
                for offset in OFFSETS:
                    centre = (gx + offset * side * math.cos(angle), gy + offset * side * math.sin(angle))
                    v = tr.verify(grey, centre, "cell")
                    tally.on_drone[offset].append((v.peak, overlaps(v.box, gt)))
            tally.away.extend(tr.verify(grey, c, "peak").peak for c in away)
    return lost_present


def report(models: list[tuple[Path, float]], tallies: list[Tally], split: str, lost_present: int) -> tuple[str, dict]:
    rows = ["| model | factor | T | on the drone: found | 0.2 side off: found | away from it: false pass |",
            "|---|---|---|---|---|---|"]
    data: dict = {"split": split, "lost_present_frames": lost_present, "models": []}
    for (model, factor), tally in zip(models, tallies):
        entry = {"model": str(model), "factor": factor, "away_verifications": len(tally.away), "thresholds": []}
        for th in THRESHOLDS:
            found = [tally.found(o, th) for o in OFFSETS]
            rows.append(f"| {model} | {factor:g} | {th:g} | {found[0]:.1f} % | {found[1]:.1f} % | "
                        f"{tally.false_pass(th):.1f} % |")
            entry["thresholds"].append({"threshold": th, "found_centred": found[0], "found_off": found[1],
                                        "false_pass": tally.false_pass(th)})
        data["models"].append(entry)
    head = (f"Verification probe, {split}: {lost_present} frames called lost with the drone present "
            f"(first model's tracker); {len(tallies[0].away)} verifications on detector peaks away from it.\n\n")
    return head + "\n".join(rows) + "\n", data


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ftedge.studies.verification_probe", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", type=Path, action="append", required=True,
                   help="an export folder (repeatable; the first one's tracker picks the frames)")
    p.add_argument("--split", default="val", help="synthetic split (default val)")
    p.add_argument("--data", type=Path, default=None, help="a dataset split folder instead of --split")
    p.add_argument("--limit", type=int, default=None, help="first N sequences")
    p.add_argument("--factor", type=float, action="append", default=[],
                   help="verify at this crop factor (repeatable; default the manifest's redetect.factor)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("results/verification_probe"))
    args = p.parse_args(argv)
    try:
        seqs = load_sequences(args.data, args.split, args.limit)
        pairs = [(m, v) for m in args.model for v in _verifiers(m, args.threads, args.factor)]
    except (DatasetError, ManifestError, OSError, ValueError) as err:
        print(f"verification_probe: {err}", file=sys.stderr)
        return 2
    trackers = [v for _, v in pairs]
    tallies = [Tally() for _ in trackers]
    lost_present = sum(probe_sequence(seq, trackers, k, tallies) for k, seq in enumerate(seqs))
    text, data = report([(m, v.redetect.factor) for m, v in pairs], tallies, str(args.data or args.split), lost_present)
    write_report(args.out, "verification_probe", text, data)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
