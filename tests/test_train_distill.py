"""Distillation: the student's outputs move toward the teacher's on a fixed batch; the teacher
stays frozen in eval mode."""

from __future__ import annotations

from pathlib import Path

import torch

from ftedge.model.center_head import score_from_logits
from ftedge.model.checkpoint import save_checkpoint
from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset
from ftedge.train.distill import FeatureProjection, load_teacher, teacher_targets
from ftedge.train.engine import TrainLoss
from ftedge.train.phases import PHASES, param_groups, part_lrs, set_modes


def _batch() -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    z, x = torch.randn(4, 3, 128, 128, generator=g), torch.randn(4, 3, 256, 256, generator=g)
    box = torch.tensor([[0.5, 0.5, 0.1, 0.1], [0.4, 0.6, 0.08, 0.05], [0, 0, 0, 0], [0, 0, 0, 0.0]])
    return z, x, box, torch.tensor([True, True, False, False]), torch.ones(4)


def _gap(student: torch.nn.Module, target: dict[str, torch.Tensor], batch: tuple[torch.Tensor, ...]) -> tuple[float, ...]:
    """Mean distances of the student's score map, box maps and presence to the teacher's."""
    with torch.no_grad():
        sra = student.forward_sra(batch[0], batch[1])
        mask, _ = student.forward_atm(sra.atm_features)
        score = score_from_logits(sra.centre_logits, mask)
        presence = sra.presence_logits.softmax(-1)[:, 1]
    return (float((score - target["score"]).abs().mean()),
            float((sra.size_map - target["size"]).abs().mean() + (sra.offset_map - target["offset"]).abs().mean()),
            float((presence - target["presence_logits"].softmax(-1)[:, 1]).abs().mean()))


def test_student_moves_toward_the_teacher(tmp_path: Path) -> None:
    teacher_model = build_model(get_preset("micro"), seed=1)
    with torch.no_grad():  # a teacher with a clear opinion: high centre scores, "present" everywhere
        teacher_model.box_head.conv5_ctr.bias.fill_(2.0)
        teacher_model.cls_head.mlp_head[2].bias.copy_(torch.tensor([-2.0, 2.0]))
    save_checkpoint(teacher_model, tmp_path / "teacher.pt")
    teacher = load_teacher(tmp_path / "teacher.pt", "cpu")
    assert not teacher.training and not any(p.requires_grad for p in teacher.parameters())

    student = build_model(get_preset("micro"), seed=2)
    phase = PHASES["joint"]
    lrs = part_lrs(phase, 1e-2, 1e-2, 0.0)
    projection = FeatureProjection(64, 64)
    opt = torch.optim.AdamW(param_groups(student, lrs) + [{"params": projection.parameters(), "lr": 1e-2}])
    set_modes(student, lrs)
    loss = TrainLoss(student, phase, lrs, gt_weight=0.0, kd_weight=1.0, projection=projection)
    batch = _batch()
    target = teacher_targets(teacher, batch[0], batch[1])
    before = _gap(student, target, batch)
    teacher_before = {k: v.clone() for k, v in teacher.state_dict().items()}
    for _ in range(10):
        values = loss(batch, target)
        assert {"kd_centre", "kd_box", "kd_presence", "kd_mask", "kd_features"} <= set(values)
        opt.zero_grad()
        values["loss"].backward()
        opt.step()
    after = _gap(student, target, batch)
    print("gap before", before, "after", after)
    assert after[0] < before[0] and after[1] < 0.5 * before[1] and after[2] < 0.5 * before[2], (before, after)
    assert all(torch.equal(v, teacher.state_dict()[k]) for k, v in teacher_before.items())


def test_cli_distils_into_another_preset(tmp_path: Path) -> None:
    from ftedge.train.cli import main
    from train_fixtures import TINY, write_tiny_dataset

    data = write_tiny_dataset(tmp_path / "data")
    save_checkpoint(build_model(get_preset("micro"), seed=9), tmp_path / "teacher.pt")
    assert main([*TINY, "--data", str(data), "--teacher", str(tmp_path / "teacher.pt"), "--kd-features",
                 "--steps", "1", "--val-minutes", "-1", "--out", str(tmp_path / "run"),
                 "--final", str(tmp_path / "f.pt")]) == 0
    rec = torch.load(tmp_path / "f.pt", weights_only=False)["training"]
    assert rec["teacher"] == str(tmp_path / "teacher.pt") and "kd_presence" in rec["final_losses"]
    assert "kd_projection" in torch.load(tmp_path / "run" / "ckpt_last.pth.tar", weights_only=False)
