"""python -m ftedge.train end to end on tiny settings: phases, validation, records."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ftedge.model.checkpoint import FTEDGE_FORMAT, save_checkpoint
from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset
from ftedge.train.cli import main
from train_fixtures import TINY, write_tiny_dataset


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two short sequences in the AntiUAV410 layout, written by the synthetic generator."""
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny") / "val")


@pytest.fixture(scope="module")
def init_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("init") / "micro_init.pt"
    save_checkpoint(build_model(get_preset("micro"), seed=3), path)
    return path


def test_phase2_run_validates_keeps_best_and_writes_the_record(tmp_path: Path, tiny_dataset: Path,
                                                               init_ckpt: Path) -> None:
    final = tmp_path / "final.pt"
    rc = main([*TINY, "--phase", "2", "--init", str(init_ckpt), "--steps", "2", "--out", str(tmp_path / "run"),
               "--data", str(tiny_dataset),
               "--final", str(final), "--val-data", str(tiny_dataset), "--val-minutes", "0"])
    assert rc == 0
    for name in ("ckpt_last.pth.tar", "ckpt_best.pth.tar", "val_log.csv", "train_log.csv", "curves.png"):
        assert (tmp_path / "run" / name).is_file(), name
    rows = list(csv.DictReader((tmp_path / "run" / "val_log.csv").open()))
    assert len(rows) == 1 and rows[0]["step"] == "2"
    assert 0 <= float(rows[0]["AUC"]) <= 100 and 0 <= float(rows[0]["present_called_lost"]) <= 1
    out = torch.load(final, weights_only=False)
    assert out["format"] == FTEDGE_FORMAT and out["preset"] == "micro"
    rec = out["training"]
    assert rec["phase"] == "2" and rec["steps"] == 2 and rec["weights"] == "best" and rec["samples_per_s"] > 0
    assert rec["best_val"]["step"] == 2 and rec["init"] == str(init_ckpt) and "--phase 2" in rec["command"]
    init = torch.load(init_ckpt, weights_only=False)["net"]
    moved = {k for k, v in out["net"].items() if not torch.equal(v, init[k].half())}
    assert moved and all(k.startswith("cls_head.") for k in moved)
    last = torch.load(tmp_path / "run" / "ckpt_last.pth.tar", weights_only=False)
    assert {"net", "optimizer", "epoch", "elapsed_s", "preset", "next_pair", "args"} <= set(last) and last["next_pair"] == 4


def test_phase2_without_init_fails_clearly(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "ftedge.train", *TINY, "--phase", "2", "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "pass --init" in proc.stderr and not (tmp_path / "ckpt_last.pth.tar").exists()


def test_heads_phase_without_init_and_absent_weight_in_phase2_fail_clearly(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "ftedge.train", *TINY, "--phase", "heads", "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "pass --init" in proc.stderr and not (tmp_path / "ckpt_last.pth.tar").exists()
    proc = subprocess.run([sys.executable, "-m", "ftedge.train", *TINY, "--phase", "2", "--absent-weight", "1",
                           "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2 and "use --phase heads or joint" in proc.stderr
