"""The paper's training schedules: what each phase trains and freezes."""

from __future__ import annotations

import pytest
import torch

from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset
from ftedge.train.losses import absent_peak_loss
from ftedge.train.objective import AbsentPeak, compute_losses
from ftedge.train.phases import ATM, BACKBONE, PHASES, SRA_HEAD, param_groups, part_lrs, set_modes


def _batch(n: int = 2, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    z, x = torch.randn(n, 3, 128, 128, generator=g), torch.randn(n, 3, 256, 256, generator=g)
    box = torch.cat([0.3 + 0.4 * torch.rand(n, 2, generator=g), 0.05 + 0.1 * torch.rand(n, 2, generator=g)], 1)
    present = torch.tensor([True, False] * (n // 2))
    return z, x, box * present[:, None], present, torch.tensor([1.0, 0.0] * (n // 2))


def _steps(phase: str, steps: int = 2, **lr: float) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    model = build_model(get_preset("micro"), seed=0)
    lrs = part_lrs(PHASES[phase], lr.get("lr", 1e-2), lr.get("backbone_lr", 1e-2), lr.get("atm_lr", 0.0))
    opt = torch.optim.AdamW(param_groups(model, lrs))
    set_modes(model, lrs)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    for i in range(steps):
        values, _ = compute_losses(model, _batch(seed=i), PHASES[phase], lrs)
        opt.zero_grad()
        values["loss"].backward()
        opt.step()
    return before, model.state_dict()


def _changed(before: dict[str, torch.Tensor], after: dict[str, torch.Tensor]) -> set[str]:
    return {k for k in before if not torch.equal(before[k], after[k])}


def test_phase2_changes_only_the_presence_head() -> None:
    before, after = _steps("2")
    changed = _changed(before, after)
    assert changed and all(k.startswith(SRA_HEAD) for k in changed), sorted(changed)[:5]
    # every presence-head parameter moved, and every other tensor (BatchNorm statistics too) is byte-identical
    assert {k for k in before if k.startswith(SRA_HEAD)} <= changed


def test_phase2_with_atm_rate_trains_atm_too_but_not_the_backbone() -> None:
    changed = _changed(*_steps("2", atm_lr=1e-2))
    assert any(k.startswith(ATM) for k in changed) and any(k.startswith(SRA_HEAD) for k in changed)
    assert not any(k.startswith((BACKBONE, "box_head.")) for k in changed)


def test_phase1_leaves_the_presence_head_alone_and_trains_the_rest() -> None:
    changed = _changed(*_steps("1"))
    assert not any(k.startswith(SRA_HEAD) for k in changed)
    assert any(k.startswith(BACKBONE) for k in changed) and any(k.startswith(ATM) for k in changed)


def test_joint_trains_everything_with_separate_backbone_rate() -> None:
    model = build_model(get_preset("micro"), seed=0)
    groups = param_groups(model, part_lrs(PHASES["joint"], 4e-4, 4e-5, 0.0))
    rates = {g["part"]: g["lr"] for g in groups}
    assert rates == {"backbone.": 4e-5, "box_head.": 4e-4, "decoder.": 4e-4, "cls_head.": 4e-4}
    assert sum(len(g["params"]) for g in groups) == len(list(model.parameters())) - 1  # all but pos_embed
    changed = _changed(*_steps("joint"))
    assert any(k.startswith(SRA_HEAD) for k in changed) and any(k.startswith(BACKBONE) for k in changed)


def test_phase_sampling_ratios_follow_the_paper() -> None:
    assert PHASES["1"].negative_fraction == 0.0 and PHASES["1"].ce_weight == 0.0
    assert PHASES["2"].negative_fraction == PHASES["joint"].negative_fraction == 0.3


def test_heads_phase_trains_every_head_and_leaves_the_backbone_byte_identical() -> None:
    before, after = _steps("heads")
    changed = _changed(before, after)
    assert not any(k.startswith(BACKBONE) for k in changed), sorted(changed)[:5]
    for part in ("box_head.", ATM, SRA_HEAD):
        assert any(k.startswith(part) for k in changed), part
    assert PHASES["heads"].negative_fraction == 0.3 and PHASES["heads"].box_losses


def test_absent_peak_loss_pushes_the_deciding_logit_of_negatives_only() -> None:
    logits = torch.full((3, 1, 4, 4), -5.0)
    logits[1, 0, 2, 3] = 0.5  # one positive cell keeps an absent target "present" (peak >= 0.5)
    logits[1, 0, 0, 0] = -1.5  # below the margin's line: no push
    logits[2, 0, 1, 1] = 3.0  # a present sample's peak is left alone
    logits.requires_grad_(True)
    present = torch.tensor([False, False, True])
    loss = absent_peak_loss(logits, present, margin=1.0)
    assert loss.item() == pytest.approx((0.0 + 1.5) / 2)  # mean over the two negatives
    loss.backward()
    grad = logits.grad
    assert grad is not None and grad[1, 0, 2, 3] == pytest.approx(0.5) and grad.abs().sum() == pytest.approx(0.5)
    none = absent_peak_loss(logits, torch.tensor([True, True, True]), margin=1.0)
    assert none.item() == 0.0 and none.requires_grad  # zero with a gradient path (DDP)


def test_absent_weight_adds_the_hinge_to_the_paper_loss_and_its_gradient_lowers_negative_peaks() -> None:
    model = build_model(get_preset("micro"), seed=0)
    lrs = part_lrs(PHASES["heads"], 0.1, 0.0, 0.0)
    opt = torch.optim.SGD(param_groups(model, lrs))
    model.eval()  # fixed BatchNorm statistics: the two forwards below see the same model
    batch = _batch(n=4, seed=5)
    paper, _ = compute_losses(model, batch, PHASES["heads"], lrs)
    hinged, outputs = compute_losses(model, batch, PHASES["heads"], lrs, AbsentPeak(weight=3.0, margin=2.0))
    assert "absent" not in paper and hinged["absent"].item() > 0
    assert hinged["loss"].item() == pytest.approx(paper["loss"].item() + 3.0 * hinged["absent"].item(), rel=1e-5)

    def negative_peak() -> float:
        with torch.no_grad():
            logits = model.forward_sra(batch[0], batch[1]).centre_logits
        return float(logits[~batch[3]].flatten(1).max(dim=1).values.mean())

    start = negative_peak()
    for _ in range(3):  # descend on the hinge alone: its gradient reaches the centre head
        values, _ = compute_losses(model, batch, PHASES["heads"], lrs, AbsentPeak(weight=1.0, margin=2.0))
        opt.zero_grad()
        values["absent"].backward()
        opt.step()
    assert negative_peak() < start - 0.1
