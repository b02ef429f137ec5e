"""Start points: official-layout checkpoints fine-tune, a wrong preset fails clearly, and the
old single-group trainer's checkpoints still resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset
from ftedge.train.cli import main
from train_fixtures import TINY, write_tiny_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(write_tiny_dataset(tmp_path_factory.mktemp("data") / "train"))


def _run(data: str, out: Path, *extra: str) -> int:
    return main([*TINY, "--data", data, "--val-minutes", "-1", "--out", str(out), "--final", str(out / "f.pt"), *extra])


def test_official_layout_checkpoint_fine_tunes(tmp_path: Path, data: str) -> None:
    model = build_model(get_preset("micro"), seed=4)
    official = tmp_path / "FocusTrack_ep0020.pth.tar"
    # the official trainer's layout: weights under `net` beside its own bookkeeping
    torch.save({"net": model.state_dict(), "epoch": 20, "actor_type": "FocusTrackActor", "net_type": "FocusTrack"},
               official)
    assert _run(data, tmp_path / "run", "--init", str(official), "--steps", "2") == 0
    out = torch.load(tmp_path / "run" / "f.pt", weights_only=False)
    assert out["training"]["init"] == str(official)
    start = model.state_dict()
    assert any(not torch.equal(out["net"][k], start[k].half()) for k in start)  # it trained
    # fine-tuning, not training from scratch: the weights stay near the start point
    assert float((out["net"]["backbone.blocks.0.attn.qkv.weight"].float() - start["backbone.blocks.0.attn.qkv.weight"]).abs().max()) < 0.05


def test_wrong_preset_fails_clearly(tmp_path: Path, data: str, capsys: pytest.CaptureFixture[str]) -> None:
    ckpt = tmp_path / "micro.pth.tar"
    torch.save({"net": build_model(get_preset("micro"), seed=0).state_dict()}, ckpt)
    rc = main(["--preset", "vitn", "--data", data, "--init", str(ckpt), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2 and "does not match preset vitn" in err and "fits preset micro" in err
    assert not (tmp_path / "run" / "ckpt_last.pth.tar").exists()


def test_checkpoint_of_the_single_group_trainer_resumes(tmp_path: Path, data: str) -> None:
    """ckpt_last.pth.tar as the previous trainer wrote it (one AdamW group, pool-sampler state)."""
    model = build_model(get_preset("micro"), seed=0).train()
    opt = torch.optim.AdamW(model.parameters(), lr=4e-4, weight_decay=1e-4)
    out = tmp_path / "run"
    out.mkdir()
    torch.save({"net": model.state_dict(), "optimizer": opt.state_dict(), "epoch": 3, "elapsed_s": 12.0,
                "preset": "micro", "sampler_next_spec": 33, "sampler_rng": np.random.default_rng(0).bit_generator.state,
                "args": {"preset": "micro", "batch": 16, "lr": 4e-4, "out": str(out)}}, out / "ckpt_last.pth.tar")
    assert _run(data, out, "--resume", "--steps", "4") == 0
    state = torch.load(out / "ckpt_last.pth.tar", weights_only=False)
    assert state["epoch"] == 4 and state["next_pair"] == 3 * 16 + 2
    assert len(state["optimizer"]["param_groups"]) == 1  # resumed as it was: every parameter at --lr


def test_layer_selection_starts_a_shallower_student_from_chosen_teacher_blocks() -> None:
    from dataclasses import replace

    from ftedge.model.checkpoint import CheckpointError
    from ftedge.model.focustrack import FocusTrack
    from ftedge.train.layers import default_layers, select_layers

    assert default_layers(12, 4) == [2, 5, 8, 11] and default_layers(12, 6) == [1, 3, 5, 7, 9, 11]
    teacher = build_model(get_preset("micro"), seed=1).state_dict()  # 4 blocks, width 64
    student = FocusTrack(replace(get_preset("micro"), depth=2, atm_layers=(0, 1, 1)))
    assert select_layers(teacher, student, [1, 3]) == [1, 3]
    got = student.state_dict()
    assert torch.equal(got["backbone.blocks.0.attn.qkv.weight"], teacher["backbone.blocks.1.attn.qkv.weight"])
    assert torch.equal(got["backbone.blocks.1.mlp.fc2.bias"], teacher["backbone.blocks.3.mlp.fc2.bias"])
    assert torch.equal(got["cls_head.mlp_head.0.weight"], teacher["cls_head.mlp_head.0.weight"])
    with pytest.raises(CheckpointError, match="give 2 block indices"):
        select_layers(teacher, student, [0, 1, 2])
    wider = build_model(get_preset("vitn"), seed=0).state_dict()
    with pytest.raises(CheckpointError, match="same width"):
        select_layers(wider, student, [0, 1])
