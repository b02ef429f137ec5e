"""One module that turns a batch into the total loss, so DistributedDataParallel wraps the
whole computation (its gradient hooks need the forward to run through it)."""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ftedge.model.focustrack import FocusTrack
from ftedge.train.distill import FeatureProjection, distill_losses
from ftedge.train.objective import NO_ABSENT_PEAK, AbsentPeak, Batch, compute_losses
from ftedge.train.phases import Phase


class TrainLoss(nn.Module):
    def __init__(self, model: FocusTrack, phase: Phase, lrs: dict[str, float], gt_weight: float = 1.0,
                 kd_weight: float = 0.0, projection: FeatureProjection | None = None,
                 absent: AbsentPeak = NO_ABSENT_PEAK) -> None:
        super().__init__()
        self.model = model
        self.projection = projection
        self.phase, self.lrs = phase, lrs
        self.gt_weight, self.kd_weight = gt_weight, kd_weight
        self.absent = absent

    def forward(self, batch: Batch, teacher: dict[str, torch.Tensor] | None = None) -> dict[str, Any]:
        values, outputs = compute_losses(self.model, batch, self.phase, self.lrs, self.absent)
        total = self.gt_weight * values["loss"]
        if teacher is not None:
            kd = distill_losses(outputs, teacher, self.projection)
            values.update(kd)
            total = total + self.kd_weight * sum(kd.values())
        values["gt_loss"] = values["loss"]
        values["loss"] = total
        return values
