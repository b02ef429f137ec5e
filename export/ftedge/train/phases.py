"""The paper's training schedules: which parameters a phase trains, at which learning rate,
which modules run frozen (eval mode, no gradients), and which pairs it samples.

  joint  single-phase training (the paper's "Single-Phase"): every module, positives and
         negatives 7:3, all losses.
  1      phase 1: no SRA presence head (cls_head frozen, CE weight 0), positives only.
  2      phase 2: the SRA presence head alone on positives and negatives 7:3; the backbone,
         box head and (by default) ATM frozen. The official code (build_optimizer_scheduler,
         TRAIN_SECOND_STAGE) trains only cls_head; the paper's text also lists ATM at 4e-5:
         --phase2-atm-lr 4e-5 trains ATM's decoder too (0, the default, keeps it frozen).
  heads  beyond the paper: everything but the backbone (box head, ATM, SRA head) over the
         frozen backbone, positives and negatives 7:3, all losses. Re-fits the heads of a
         trained model (e.g. with --absent-weight) without the backbone's backward pass
         (on 2 CPU cores the synthetic renderer bounds both: 13.8 vs 12.9 pairs/s joint),
         with the backbone's features left exactly as they were.

Learning rates as the paper (and the official BACKBONE_MULTIPLIER 0.1): backbone 4e-5,
everything else 4e-4.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ftedge.model.focustrack import FocusTrack

# Parameter-name prefixes of the model's parts (the official state-dict layout).
BACKBONE, BOX_HEAD, ATM, SRA_HEAD = "backbone.", "box_head.", "decoder.", "cls_head."
PARTS = (BACKBONE, BOX_HEAD, ATM, SRA_HEAD)
MODULE_OF = {BACKBONE: "backbone", BOX_HEAD: "box_head", ATM: "decoder", SRA_HEAD: "cls_head"}
# The ImageNet position table official checkpoints carry: unused by the forward, never trained
# (DistributedDataParallel would wait for its gradient otherwise).
UNUSED = frozenset({"backbone.pos_embed"})


@dataclass(frozen=True)
class Phase:
    name: str
    negative_fraction: float  # share of negative pairs
    ce_weight: float  # weight of the presence cross entropy
    box_losses: bool  # focal, L1, GIoU (and the mask loss when ATM trains)


PHASES = {
    "joint": Phase("joint", 0.3, 1.0, True),
    "1": Phase("1", 0.0, 0.0, True),
    "2": Phase("2", 0.3, 1.0, False),
    "heads": Phase("heads", 0.3, 1.0, True),
}


def part_of(name: str) -> str:
    for prefix in PARTS:
        if name.startswith(prefix):
            return prefix
    raise ValueError(f"parameter {name} belongs to no known part of the model")


def part_lrs(phase: Phase, lr: float, backbone_lr: float, phase2_atm_lr: float) -> dict[str, float]:
    """Learning rate per part; a part missing from the result is frozen."""
    if phase.name == "joint":
        return {BACKBONE: backbone_lr, BOX_HEAD: lr, ATM: lr, SRA_HEAD: lr}
    if phase.name == "1":
        return {BACKBONE: backbone_lr, BOX_HEAD: lr, ATM: lr}
    if phase.name == "heads":
        return {BOX_HEAD: lr, ATM: lr, SRA_HEAD: lr}
    return {SRA_HEAD: lr} | ({ATM: phase2_atm_lr} if phase2_atm_lr > 0 else {})


def param_groups(model: FocusTrack, lrs: dict[str, float]) -> list[dict[str, object]]:
    """AdamW groups, one per trained part (each remembers its peak lr as base_lr); sets
    requires_grad so frozen parts get no gradients at all."""
    groups: dict[str, list[torch.nn.Parameter]] = {}
    for name, p in model.named_parameters():
        part = part_of(name)
        p.requires_grad_(part in lrs and name not in UNUSED)
        if p.requires_grad:
            groups.setdefault(part, []).append(p)
    return [{"params": groups[part], "lr": lrs[part], "base_lr": lrs[part], "part": part}
            for part in PARTS if part in groups]


def set_modes(model: FocusTrack, lrs: dict[str, float]) -> FocusTrack:
    """Trained parts in train mode, frozen ones in eval mode (the box head's BatchNorm keeps
    its running statistics untouched)."""
    model.train()
    for prefix, attr in MODULE_OF.items():
        if prefix not in lrs:
            getattr(model, attr).eval()
    return model


def backbone_frozen(lrs: dict[str, float]) -> bool:
    return BACKBONE not in lrs
