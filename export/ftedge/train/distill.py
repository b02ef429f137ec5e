"""Distillation from a teacher FocusTrack (e.g. the official ViT-B) into any student preset.

The teacher runs in eval mode without gradients on the same crops. The student learns its
outputs as soft targets, beside the ground truth:
  centre   binary cross entropy of the student's score map (ATM mask applied) to the teacher's
  box      L1 of size and offset maps to the teacher's, weighted per cell by the teacher's score
  presence KL divergence of the presence softmax at temperature T (x T^2)
  mask     binary cross entropy of the ATM mask to the teacher's
  features (optional) MSE of a learned linear projection of the student's final search tokens
           to the teacher's (FitNets-style hint; the projection is trained, then dropped)
Phase 2 distils presence only (the rest of the student is frozen).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from ftedge.model.center_head import score_from_logits
from ftedge.model.checkpoint import CheckpointError, detect_preset, load_into
from ftedge.model.focustrack import FocusTrack, build_model
from ftedge.model.presets import get_preset

TEMPERATURE = 2.0


def load_teacher(path: Path, device: torch.device | str) -> FocusTrack:
    """The teacher from any checkpoint load_into reads (preset detected), frozen, eval mode."""
    preset = detect_preset(path)
    teacher = build_model(get_preset(preset), seed=None)
    load_into(teacher, path)
    teacher = teacher.float().to(device).eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    return teacher


@torch.no_grad()
def teacher_targets(teacher: FocusTrack, z: torch.Tensor, x: torch.Tensor) -> dict[str, torch.Tensor]:
    sra = teacher.forward_sra(z, x)
    mask, _ = teacher.forward_atm(sra.atm_features)
    return {"score": score_from_logits(sra.centre_logits, mask), "size": sra.size_map, "offset": sra.offset_map,
            "presence_logits": sra.presence_logits, "mask": mask, "tokens": sra.atm_features[-1]}


def check_compatible(student: FocusTrack, teacher: FocusTrack) -> None:
    s, t = student.cfg, teacher.cfg
    if (s.search_grid, s.template_grid) != (t.search_grid, t.template_grid):
        raise CheckpointError(f"teacher {t.name} maps crops to {t.search_grid}x{t.search_grid} cells, "
                              f"student {s.name} to {s.search_grid}x{s.search_grid}: they cannot be matched")


class FeatureProjection(nn.Module):
    """Student search tokens -> teacher width (for the feature hint)."""

    def __init__(self, student_dim: int, teacher_dim: int) -> None:
        super().__init__()
        self.proj = nn.Linear(student_dim, teacher_dim)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.proj(tokens)


def _soft_bce(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """BCE to soft targets in fp32, written out (F.binary_cross_entropy refuses CUDA autocast)."""
    p, t = pred.float().clamp(1e-6, 1 - 1e-6), target.float()
    return -(t * torch.log(p) + (1 - t) * torch.log(1 - p)).mean()


def _presence_kl(student_logits: torch.Tensor, teacher_logits: torch.Tensor) -> torch.Tensor:
    t = TEMPERATURE
    return F.kl_div(F.log_softmax(student_logits.float() / t, -1), F.softmax(teacher_logits.float() / t, -1),
                    reduction="batchmean") * t * t


def distill_losses(outputs: dict[str, Any], target: dict[str, torch.Tensor],
                   projection: FeatureProjection | None) -> dict[str, torch.Tensor]:
    """Soft-target losses of the student's outputs (objective.compute_losses' second result)."""
    if "sra" not in outputs:  # phase 2: the presence head alone
        return {"kd_presence": _presence_kl(outputs["presence_logits"], target["presence_logits"])}
    sra = outputs["sra"]
    student_score = score_from_logits(sra.centre_logits, outputs["mask"])
    weight = target["score"]
    per_cell = (sra.size_map - target["size"]).abs().sum(1, keepdim=True) + \
        (sra.offset_map - target["offset"]).abs().sum(1, keepdim=True)
    out = {
        "kd_centre": _soft_bce(student_score, target["score"]),
        "kd_box": (per_cell * weight).sum() / weight.sum().clamp(min=1e-6),
        "kd_presence": _presence_kl(sra.presence_logits, target["presence_logits"]),
        "kd_mask": _soft_bce(outputs["mask"], target["mask"]),
    }
    if projection is not None:
        out["kd_features"] = F.mse_loss(projection(sra.atm_features[-1]).float(), target["tokens"].float())
    return out
