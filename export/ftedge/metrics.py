"""Anti-UAV benchmark metrics.

Per sequence, over the frames where the target exists:
  success curve  fraction of frames with IoU > t, t in 21 steps over [0, 1]; AUC = its mean
  precision      fraction with centre error <= d px, d = 0..50; P = the value at 20 px
  normalised P   centre error divided per axis by the ground-truth size, thresholds 0..0.5 in
                 51 steps; Pnorm = the curve's mean (LaSOT's definition)
and over all frames the state accuracy (AntiUAV410):
  SA = mean of IoU where the target exists (0 if the tracker reported it absent) and of
       1/0 where it does not (1 when the tracker reported absence).
Centres follow the official toolkit: x + (w - 1) / 2. Dataset figures average the
per-sequence curves (and SA) over sequences; per attribute over the sequences tagged with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

IOU_THRESHOLDS = np.linspace(0, 1, 21)
CENTRE_THRESHOLDS = np.arange(0, 51, dtype=np.float64)
NORM_THRESHOLDS = np.linspace(0, 0.5, 51)


def iou(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """IoU of [N, 4] x, y, w, h boxes (0 where either box is empty)."""
    x1 = np.maximum(pred[:, 0], gt[:, 0])
    y1 = np.maximum(pred[:, 1], gt[:, 1])
    x2 = np.minimum(pred[:, 0] + pred[:, 2], gt[:, 0] + gt[:, 2])
    y2 = np.minimum(pred[:, 1] + pred[:, 3], gt[:, 1] + gt[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    union = pred[:, 2] * pred[:, 3] + gt[:, 2] * gt[:, 3] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def centres(boxes: np.ndarray) -> np.ndarray:
    return boxes[:, :2] + (boxes[:, 2:] - 1) / 2


@dataclass
class SequenceScores:
    name: str
    attributes: list[str]
    success: np.ndarray  # over IOU_THRESHOLDS
    precision: np.ndarray  # over CENTRE_THRESHOLDS
    norm_precision: np.ndarray  # over NORM_THRESHOLDS
    sa: float
    frames: int
    present_frames: int

    @property
    def auc(self) -> float:
        return float(self.success.mean())

    @property
    def p20(self) -> float:
        return float(self.precision[20])

    @property
    def pnorm(self) -> float:
        return float(self.norm_precision.mean())


def score_sequence(name: str, pred: np.ndarray, reported_absent: np.ndarray, exist: np.ndarray,
                   gt: list[list[float]], attributes: list[str] | None = None) -> SequenceScores:
    """pred [N, 4] boxes; reported_absent [N] bools; exist [N]; gt per frame ([] when absent)."""
    n = len(exist)
    if len(pred) != n or len(reported_absent) != n or len(gt) != n:
        raise ValueError(f"sequence {name}: {len(pred)} predictions for {n} labelled frames")
    exist = np.asarray(exist, dtype=bool)
    gt_arr = np.array([b if (e and len(b) == 4) else [0.0, 0.0, 0.0, 0.0] for b, e in zip(gt, exist)], dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64).reshape(n, 4)
    absent = np.asarray(reported_absent, dtype=bool) | (pred[:, 2] <= 0) | (pred[:, 3] <= 0)
    ious = np.where(absent, 0.0, iou(pred, gt_arr))
    sa_frames = np.where(exist, ious, absent.astype(np.float64))
    present = exist
    if present.any():
        ious_p = ious[present]
        err = np.linalg.norm(centres(pred[present]) - centres(gt_arr[present]), axis=1)
        norm_err = np.linalg.norm((centres(pred[present]) - centres(gt_arr[present])) / gt_arr[present, 2:], axis=1)
        err = np.where(absent[present], np.inf, err)
        norm_err = np.where(absent[present], np.inf, norm_err)
        success = (ious_p[:, None] > IOU_THRESHOLDS[None, :]).mean(axis=0)
        precision = (err[:, None] <= CENTRE_THRESHOLDS[None, :]).mean(axis=0)
        norm_precision = (norm_err[:, None] <= NORM_THRESHOLDS[None, :]).mean(axis=0)
    else:
        success = np.zeros_like(IOU_THRESHOLDS)
        precision = np.zeros_like(CENTRE_THRESHOLDS)
        norm_precision = np.zeros_like(NORM_THRESHOLDS)
    return SequenceScores(name, list(attributes or []), success, precision, norm_precision,
                          float(sa_frames.mean()), n, int(present.sum()))


@dataclass
class Summary:
    sequences: int
    auc: float
    p20: float
    pnorm: float
    sa: float
    success: list[float] = field(repr=False)
    precision: list[float] = field(repr=False)

    def row(self) -> dict[str, float]:
        return {"AUC": 100 * self.auc, "P": 100 * self.p20, "Pnorm": 100 * self.pnorm, "SA": 100 * self.sa}


def summarise(scores: list[SequenceScores]) -> Summary:
    if not scores:
        raise ValueError("no sequences to summarise")
    with_target = [s for s in scores if s.present_frames] or scores
    success = np.mean([s.success for s in with_target], axis=0)
    precision = np.mean([s.precision for s in with_target], axis=0)
    norm_precision = np.mean([s.norm_precision for s in with_target], axis=0)
    return Summary(len(scores), float(success.mean()), float(precision[20]), float(norm_precision.mean()),
                   float(np.mean([s.sa for s in scores])), success.tolist(), precision.tolist())


def by_attribute(scores: list[SequenceScores]) -> dict[str, Summary]:
    names = sorted({a for s in scores for a in s.attributes})
    return {a: summarise([s for s in scores if a in s.attributes]) for a in names}
