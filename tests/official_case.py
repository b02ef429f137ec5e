"""The combined metrics case: four small sequences and their result files, written once here so
the test and the scratch run of the official FocusTrack analysis code (docs/metrics.md) score
the very same files.

  always    40 frames, always present; the first predicted box is off the ground truth
  absent10  40 frames, 10 absent (5 answered with an empty entry, 5 with a box), 2 present
            frames answered empty; the txt holds the tracker's box there
  tiny      40 frames of a 3-4 px target, 8 absent; txt rows only (another tracker's format):
            4 absent frames answered with all-zero rows, 4 with boxes; 2 zero-size boxes on
            present frames
  gone      12 frames, never present; 6 answered empty, 6 with a box
"""

from __future__ import annotations

import json
import math
from pathlib import Path

ATTRIBUTES = {"always": ["FM"], "absent10": ["OV"], "tiny": ["TS"], "gone": ["OV"]}
TOOLKIT_ATTRIBUTES = ["TC", "OV", "SV", "FM", "OC", "DBC", "TS", "SS", "MS", "NS"]  # its att file columns
TXT_ONLY = {"tiny"}

Entry = list[float]  # [x, y, w, h], or [] for "the tracker reports the target absent"


def _r(v: float) -> float:
    return float(f"{v:.3f}")


def sequence(name: str) -> tuple[list[int], list[Entry], list[Entry], list[Entry]]:
    """(exist, gt_rect with [] where absent, result entries, txt rows) of one sequence; the txt
    row of an empty entry is the box the tracker holds there (as ftedge.eval.track writes it)."""
    exist, gt, res, held = [], [], [], []
    if name == "always":
        for t in range(40):
            box = [50.0 + 2 * t, 40.0 + t, 20.0, 12.0]
            dx = 6 * math.sin(0.7 * t) + (30 if t % 13 == 5 else 0)
            dy = 4 * math.cos(0.5 * t)
            s = 1 + 0.3 * math.sin(0.3 * t)
            exist.append(1)
            gt.append(box)
            res.append([_r(box[0] + dx), _r(box[1] + dy), _r(box[2] * s), _r(box[3] / s)])
        res[0] = [53.0, 42.0, 20.0, 12.0]  # not the ground truth: AUC/P/Pnorm replace it, SA does not
    elif name == "absent10":
        for t in range(40):
            present = not 15 <= t < 25
            box = [100.0 - t, 60.0 + 0.5 * t, 10.0, 8.0]
            exist.append(int(present))
            gt.append(box if present else [])
            if 15 <= t < 20 or t in (30, 31):
                res.append([])
                held.append([box[0] + 2.0, box[1] - 1.0, 10.0, 8.0])
            else:
                res.append([_r(box[0] + 3 * math.sin(t)), _r(box[1] + 2 * math.cos(1.3 * t)), 10.0, _r(8 + math.sin(t))])
        res[0] = gt[0]
    elif name == "tiny":
        for t in range(40):
            present = not 10 <= t < 18
            box = [20.0 + 0.5 * t, 30.0, 3.0 + t % 2, 3.0]
            exist.append(int(present))
            gt.append(box if present else [])
            if 10 <= t < 14:
                res.append([0.0, 0.0, 0.0, 0.0])
            elif t == 25:
                res.append([box[0] + 1, box[1], 0.0, 0.0])
            elif t == 26:
                res.append([box[0] + 30, box[1] - 1, 3.0, 0.0])
            else:
                res.append([_r(box[0] + 1.5 * math.sin(2 * t)), _r(box[1] + math.cos(t)), 3.0, 3.0])
        res[0] = gt[0]
    elif name == "gone":
        for t in range(12):
            exist.append(0)
            gt.append([])
            res.append([] if t < 6 else [5.0 * t, 10.0, 6.0, 6.0])
            held.append([5.0 * t, 10.0, 6.0, 6.0])
    else:
        raise KeyError(name)
    it = iter(held)
    return exist, gt, res, [e if e else next(it) for e in res]


def labels() -> list[tuple[str, list[int], list[Entry], list[str]]]:
    """ftedge.eval.evaluate's labels for the case."""
    return [(name, *sequence(name)[:2], ATTRIBUTES[name]) for name in ATTRIBUTES]


def rows(boxes: list[Entry]) -> str:
    """The txt form: x,y,w,h rows."""
    return "".join(",".join(f"{v:.3f}" for v in e) + "\n" for e in boxes)


def write_results(folder: Path) -> None:
    """As ftedge.eval.track writes them (<seq>.json + <seq>.txt), except the txt-only sequence."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ATTRIBUTES:
        _, _, res, txt = sequence(name)
        (folder / f"{name}.txt").write_text(rows(txt))
        if name not in TXT_ONLY:
            (folder / f"{name}.json").write_text(json.dumps({"res": res}) + "\n")


def write_labels(root: Path) -> None:
    """AntiUAV410 layout for the official readers: <seq>/IR_label.json (zeros where absent, which
    pytracking's np.array(gt_rect) needs), empty numbered .jpg files, annos/test/att/<seq>.txt."""
    for name in ATTRIBUTES:
        exist, gt, _, _ = sequence(name)
        seq = root / "test" / name
        seq.mkdir(parents=True, exist_ok=True)
        (seq / "IR_label.json").write_text(json.dumps({"exist": exist, "gt_rect": [g or [0, 0, 0, 0] for g in gt]}))
        for i in range(len(exist)):
            (seq / f"{i + 1:06d}.jpg").write_bytes(b"")
        att = root / "annos" / "test" / "att"
        att.mkdir(parents=True, exist_ok=True)
        (att / f"{name}.txt").write_text(",".join(str(int(a in ATTRIBUTES[name])) for a in TOOLKIT_ATTRIBUTES) + "\n")
