"""How much re-detection could gain over this model at best: the tracker with re-detection off and
on, and two oracles that read the labels, on one split.

  python -m ftedge.studies.redetect_ceiling --split val --model artifacts/vitn
  python -m ftedge.studies.redetect_ceiling --split val --set factor=8 --set accept_peak=0.4

Modes (SRA + ATM throughout, the export's tracker settings; --set overrides redetect.* keys):
  off            re-detection off
  on             re-detection on, with the manifest's settings (and --set)
  accept-oracle  the same scan and candidates, but a verification passes exactly when its box
                 overlaps the label (IoU > 0), accepted on its first frame: what a perfect
                 acceptance rule would make of the candidates the scan verifies
  jump-oracle    on each scan frame with the drone in view, the box is put on the label before the
                 frame is tracked: what a perfect re-detection would give this network's tracking
                 (the frame's own result is still the tracker's)

Scored as ftedge-evaluate does (every frame, frame 1 is the initialisation box); "jumps" counts
the frames a candidate was accepted (or, for jump-oracle, the label put in), split into on the
drone (IoU > 0), while it was absent, and onto something else; on synthetic splits the jumps off
the drone (absent or else) whose box overlaps one of the generator's birds or hot spots are counted
as onto a distractor. Writes --out/redetect_ceiling.json and .md.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftedge.datasets import DatasetError, Sequence, load_sequences
from ftedge.eval.metrics import SequenceScores, by_attribute, score_sequence, summarise
from ftedge.manifest import ManifestError
from ftedge.progress import bar as progress_bar
from ftedge.studies.report_files import write_report
from ftedge.studies.verification_probe import overlaps
from ftedge.synth.sequence import SyntheticSequence
from ftedge.synth.splits import split_specs
from ftedge.tracker.backends import make_backend
from ftedge.tracker.core import FrameResult, ReferenceTracker, TrackerConfig
from ftedge.tracker.redetect import REDETECT_DEFAULTS, RedetectConfig, Verification

MODES = ("off", "on", "accept-oracle", "jump-oracle")


class AcceptOracle(ReferenceTracker):
    """A tracker whose verifications pass exactly when their box overlaps `label`, the box of the
    frame being tracked (None: the drone is absent, nothing passes)."""

    label: list[float] | None = None

    def verify(self, grey: np.ndarray, centre: tuple[float, float], kind: str) -> Verification:
        v = super().verify(grey, centre, kind)
        v.passed = self.label is not None and overlaps(v.box, self.label)
        return v


@dataclass
class Jumps:
    on: int = 0
    absent: int = 0
    off: int = 0
    distractor: int = 0  # of absent + off: the box overlaps a bird or hot spot

    def count(self, box: list[float], label: list[float] | None, distractors: list[list[float]] | None = None) -> None:
        if label is not None and overlaps(box, label):
            self.on += 1
            return
        if label is None:
            self.absent += 1
        else:
            self.off += 1
        self.distractor += any(overlaps(box, d) for d in distractors or [])


@dataclass
class ModeRun:
    mode: str
    scores: list[SequenceScores] = field(default_factory=list)
    jumps: Jumps = field(default_factory=Jumps)


def make_tracker(mode: str, backend: Any, redetect: dict[str, Any]) -> ReferenceTracker:
    config = TrackerConfig.from_manifest(backend.manifest)
    settings = dict(redetect, enabled=mode != "off")
    if mode == "accept-oracle":
        return AcceptOracle(backend, config, RedetectConfig.from_manifest(backend.manifest, **{**settings, "confirm": 1}))
    return ReferenceTracker(backend, config, RedetectConfig.from_manifest(backend.manifest, **settings))


def track(tracker: ReferenceTracker, mode: str, seq: Sequence, run: ModeRun,
          scene: SyntheticSequence | None = None) -> None:
    """Track `seq` in `mode` into `run`; `scene`, the generator of a synthetic sequence, says where
    its distractors are."""
    frames = seq.frames()
    tracker.initialize(next(frames), seq.init_box)
    results = []
    for t, frame in enumerate(frames, start=1):
        label = list(seq.gt_rect[t]) if seq.exist[t] else None
        if isinstance(tracker, AcceptOracle):
            tracker.label = label
        if mode == "jump-oracle" and tracker.scanning and label is not None:
            tracker.resume_from(label)
            run.jumps.count(label, label)
        result = tracker.track(frame, True)
        if result.reacquired:
            run.jumps.count(result.box, label, [b for _, b in scene.distractor_boxes(t)] if scene else None)
        results.append(result)
    init = FrameResult(list(seq.init_box), 1.0, 1.0, 0.0, False, False, False)
    rows = [init, *results]
    run.scores.append(score_sequence(seq.name, np.array([r.box for r in rows]), np.array([r.absent for r in rows]),
                                     np.array(seq.exist), seq.gt_rect, seq.attributes))


def report(runs: list[ModeRun], split: str, redetect: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    summaries = {r.mode: summarise(r.scores) for r in runs}
    attributes = {r.mode: by_attribute(r.scores) for r in runs}
    names = sorted({a for per in attributes.values() for a in per})
    settings = ", ".join(f"{k}={v}" for k, v in sorted(redetect.items())) or "the manifest's"
    lines = [f"Re-detection ceiling, {split} ({len(runs[0].scores)} sequences; re-detection settings: {settings}).", "",
             "| mode | AUC | SA | present called lost | absent called absent | jumps (on / absent / off) "
             "| of absent + off: onto a bird or hot spot |",
             "|---|---|---|---|---|---|---|"]
    data: dict[str, Any] = {"split": split, "redetect": redetect, "modes": []}
    for r in runs:
        s, shares = summaries[r.mode], summaries[r.mode].verdicts.shares()
        j = r.jumps
        lines.append(f"| {r.mode} | {100 * s.auc:.1f} | {100 * s.sa:.1f} | {100 * shares['present_called_lost']:.1f} % | "
                     f"{100 * shares['absent_called_absent']:.1f} % | {j.on + j.absent + j.off} ({j.on} / {j.absent} / {j.off}) | "
                     f"{j.distractor} |")
        data["modes"].append({"mode": r.mode, **s.row(), **shares,  # row() is in percent already
                              "jumps": {"on": j.on, "absent": j.absent, "off": j.off, "distractor": j.distractor},
                              "attributes": {a: 100 * x.auc for a, x in attributes[r.mode].items()}})
    lines += ["", "AUC per attribute:", "", "| mode | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for r in runs:
        per = attributes[r.mode]
        lines.append(f"| {r.mode} | " + " | ".join(f"{100 * per[a].auc:.1f}" if a in per else "—" for a in names) + " |")
    return "\n".join(lines) + "\n", data


def setting(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or key not in REDETECT_DEFAULTS or key == "enabled":
        raise argparse.ArgumentTypeError(f"{text!r}: give KEY=VALUE with KEY one of the redetect keys "
                                         f"({', '.join(k for k in REDETECT_DEFAULTS if k != 'enabled')})")
    kind = type(REDETECT_DEFAULTS[key])
    try:
        return key, kind(value)
    except ValueError:
        what = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"{text!r}: redetect.{key} takes {what}") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ftedge.studies.redetect_ceiling", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", type=Path, default=Path("artifacts/vitn"), help="an export folder (default artifacts/vitn)")
    p.add_argument("--split", default="val", help="synthetic split (default val)")
    p.add_argument("--data", type=Path, default=None, help="a dataset split folder instead of --split")
    p.add_argument("--limit", type=int, default=None, help="first N sequences")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    p.add_argument("--set", type=setting, action="append", default=[], metavar="KEY=VALUE",
                   help="a redetect.* setting over the manifest's (repeatable), e.g. factor=8")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("results/redetect_ceiling"))
    args = p.parse_args(argv)
    redetect = dict(args.set)
    try:
        seqs = load_sequences(args.data, args.split, args.limit)
        scenes = {} if args.data else {s.name: SyntheticSequence(s) for s in split_specs(args.split, args.limit)}
        backend = make_backend("onnx", args.model, "fp32", args.threads)
        trackers = {mode: make_tracker(mode, backend, redetect) for mode in args.modes}
    except (DatasetError, ManifestError, OSError, ValueError) as err:
        print(f"redetect_ceiling: {err}", file=sys.stderr)
        return 2
    runs = [ModeRun(mode) for mode in args.modes]
    with progress_bar(total=len(runs) * sum(len(s) - 1 for s in seqs), desc="ceiling", unit="frame") as bar:
        for run in runs:
            for seq in seqs:
                track(trackers[run.mode], run.mode, seq, run, scenes.get(seq.name))
                bar.update(len(seq) - 1)
    text, data = report(runs, str(args.data or args.split), redetect)
    write_report(args.out, "redetect_ceiling", text, data)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
