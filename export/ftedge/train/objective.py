"""The training objective of one batch, per phase.

Losses as in the paper: focal loss on the centre heat map, L1 (x5) + GIoU (x2) on the box at
the ground-truth centre, cross entropy on presence, focal loss on the ATM mask against
box-shaped pseudo masks. Beyond the paper, `mask_drop` computes the centre loss without the
ATM mask on that fraction of samples, so the SRA-only graph stays accurate when the runtime
switches ATM off, and `AbsentPeak` (--absent-weight) adds a hinge on each negative's highest
centre logit (losses.absent_peak_loss).

Phase 2 runs the frozen backbone (and box head) under no_grad, so a step costs one forward
of the backbone plus the small presence head's forward and backward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from ftedge.model.center_head import score_from_logits
from ftedge.model.focustrack import FocusTrack
from ftedge.model.graphs import normalise_grey
from ftedge.train import losses as L
from ftedge.train.phases import ATM, Phase

# (template [B,3,128,128], search [B,3,256,256] normalised, box [B,4], present [B],
#  use_mask [B]: 1 where the centre loss sees the ATM mask, 0 where --mask-drop drops it)
Batch = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


@dataclass(frozen=True)
class AbsentPeak:
    """The optional hinge on negatives' highest centre logit: weight 0 leaves the paper's loss."""
    weight: float = 0.0
    margin: float = 1.0


NO_ABSENT_PEAK = AbsentPeak()


def to_batch(pairs: dict[str, Any], mask_drop: float, device: torch.device | str = "cpu") -> Batch:
    """A collated PairDataset batch -> model inputs on `device`."""
    z = pairs["template"].to(device, non_blocking=True).float()[:, None]
    x = pairs["search"].to(device, non_blocking=True).float()[:, None]
    box = pairs["box"].to(device).float()
    present = pairs["present"].to(device).bool()
    use_mask = (pairs["drop_u"].to(device) >= mask_drop).float()
    return normalise_grey(z), normalise_grey(x), box, present, use_mask


def _box_terms(out: dict[str, torch.Tensor], size_map: torch.Tensor, offset_map: torch.Tensor,
               box: torch.Tensor, present: torch.Tensor) -> None:
    if present.any():
        pred = L.box_at_gt_centre(size_map, offset_map, box)[present]
        out["l1"] = F.l1_loss(pred, box[present])
        out["giou"] = L.giou_loss(pred, box[present])
    else:
        # Zero, but through both branches: DistributedDataParallel waits for every gradient.
        out["l1"] = out["giou"] = (size_map.sum() + offset_map.sum()) * 0


def dropped_mask_score(centre_logits: torch.Tensor, mask: torch.Tensor, use_mask: torch.Tensor) -> torch.Tensor:
    use = use_mask.to(mask.dtype)[:, None, None, None]
    # Per sample: score with the mask, or without it (mask = 1) when dropped.
    return score_from_logits(centre_logits, mask * use + (1 - use))


def full_losses(model: FocusTrack, batch: Batch, phase: Phase,
                absent: AbsentPeak = NO_ABSENT_PEAK) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Joint training, phase 1 and heads: every loss (phase 1 weighs CE with 0 and skips it).
    Also returns the outputs (for distillation)."""
    z, x, box, present, use_mask = batch
    grid = model.cfg.search_grid
    sra = model.forward_sra(z, x)
    mask, _ = model.forward_atm(sra.atm_features)
    score = dropped_mask_score(sra.centre_logits, mask, use_mask)
    out = {"focal": L.heatmap_focal_loss(score, L.centre_heatmap(box, present, grid)),
           "mask": L.binary_focal_loss(mask, L.box_mask(box, present, grid))}
    if phase.ce_weight > 0:
        out["ce"] = F.cross_entropy(sra.presence_logits, present.long())
    _box_terms(out, sra.size_map, sra.offset_map, box, present)
    out["loss"] = (L.FOCAL_WEIGHT * out["focal"] + L.L1_WEIGHT * out["l1"] + L.GIOU_WEIGHT * out["giou"]
                   + L.MASK_WEIGHT * out["mask"] + phase.ce_weight * out.get("ce", 0.0))
    if absent.weight > 0:
        out["absent"] = L.absent_peak_loss(sra.centre_logits, present, absent.margin)
        out["loss"] = out["loss"] + absent.weight * out["absent"]
    outputs = {"sra": sra, "mask": mask, "score": score}
    return out, outputs


def presence_losses(model: FocusTrack, batch: Batch, phase: Phase,
                    lrs: dict[str, float]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Phase 2: CE on the presence head over a frozen backbone (plus ATM's losses if ATM trains)."""
    z, x, box, present, _ = batch
    with torch.no_grad():
        _, before_norm, atm_features = model.backbone(z, x)
    presence_logits = model.cls_head(before_norm)
    outputs: dict[str, Any] = {"presence_logits": presence_logits}
    out = {"ce": F.cross_entropy(presence_logits, present.long())}
    out["loss"] = phase.ce_weight * out["ce"]
    if ATM in lrs:
        grid = model.cfg.search_grid
        with torch.no_grad():
            tokens = atm_features[-1]  # the normed search tokens, as forward_sra feeds the box head
            feat = tokens.transpose(1, 2).reshape(tokens.shape[0], -1, grid, grid)
            centre_logits, _, _ = model.box_head(feat)
        mask, _ = model.forward_atm(atm_features)
        out["focal"] = L.heatmap_focal_loss(score_from_logits(centre_logits, mask),
                                            L.centre_heatmap(box, present, grid))
        out["mask"] = L.binary_focal_loss(mask, L.box_mask(box, present, grid))
        out["loss"] = out["loss"] + L.FOCAL_WEIGHT * out["focal"] + L.MASK_WEIGHT * out["mask"]
        outputs["mask"] = mask
    return out, outputs


def compute_losses(model: FocusTrack, batch: Batch, phase: Phase, lrs: dict[str, float],
                   absent: AbsentPeak = NO_ABSENT_PEAK) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """The ground-truth losses of `batch` ("loss": their weighted sum) and the outputs."""
    if phase.box_losses:
        return full_losses(model, batch, phase, absent)
    return presence_losses(model, batch, phase, lrs)
