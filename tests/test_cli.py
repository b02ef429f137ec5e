"""The commands a user types: --help, bad input, and the official-checkpoint export."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import REPO, run_command as run
from ftedge.model.checkpoint import sha256_file
from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset


def export_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return run(sys.executable, "-m", "ftedge.export", *args)


@pytest.mark.parametrize("module", ["ftedge.export", "ftedge.export.verify"])
def test_help(module: str) -> None:
    result = run(sys.executable, "-m", module, "--help")
    assert result.returncode == 0 and "usage:" in result.stdout


def _one_line_error(result: subprocess.CompletedProcess[str]) -> str:
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_missing_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "out"
    line = _one_line_error(export_cli("--ckpt", str(tmp_path / "nope.pth.tar"), "--preset", "micro", "--out", str(out)))
    assert "nope.pth.tar: no such file" in line
    assert not out.exists()


def test_corrupt_checkpoint_leaves_existing_output_alone(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pth.tar"
    bad.write_bytes(b"\x00garbage" * 100)
    out = tmp_path / "out"
    out.mkdir()
    (out / "sra.fp32.onnx").write_bytes(b"previous good graph")
    line = _one_line_error(export_cli("--ckpt", str(bad), "--preset", "micro", "--out", str(out)))
    assert "bad.pth.tar: cannot be read as a PyTorch checkpoint" in line
    assert [p.name for p in out.iterdir()] == ["sra.fp32.onnx"]
    assert (out / "sra.fp32.onnx").read_bytes() == b"previous good graph"


def test_wrong_preset_names_the_one_that_fits(tmp_path: Path) -> None:
    ckpt = tmp_path / "micro.pth.tar"
    torch.save({"net": build_model(get_preset("micro"), seed=1).state_dict()}, ckpt)
    line = _one_line_error(export_cli("--ckpt", str(ckpt), "--preset", "vits", "--out", str(tmp_path / "o")))
    assert "does not match preset vits" in line and "PRESET=micro" in line


def test_unknown_preset_is_refused() -> None:
    result = export_cli("--preset", "vitx")
    assert result.returncode == 2 and "invalid choice: 'vitx'" in result.stderr


def test_unwritable_output_directory(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    line = _one_line_error(export_cli("--preset", "micro", "--out", str(blocker / "sub")))
    assert "output directory" in line and "not writable" in line


def test_verify_without_an_export(tmp_path: Path) -> None:
    line = _one_line_error(run(sys.executable, "-m", "ftedge.export.verify", str(tmp_path)))
    assert "no manifest here" in line and "make export" in line


def test_make_export_of_an_official_checkpoint(official_micro_checkpoint: Path, official_micro_export: Path) -> None:
    """`make export CKPT=... PRESET=...` on seeded weights in the official layout (conftest: micro,
    the same code path as the paper's vitb, whose strict layout test_checkpoint checks)."""
    manifest = json.loads((official_micro_export / "manifest.json").read_text())
    assert manifest["model"]["preset"] == "micro" and manifest["model"]["trained"] is True
    assert manifest["model"]["source"]["sha256"] == sha256_file(official_micro_checkpoint)
    assert manifest["input"]["channels"] == 1  # edge presets take the thermal-native input
    assert json.loads((official_micro_export / "verify.json").read_text())["passed"] is True
    assert {p.name for p in official_micro_export.iterdir()} == {
        "sra.fp32.onnx", "atm.fp32.onnx", "monolithic.fp32.onnx", "weights.pt", "manifest.json", "verify.json"}


def test_the_input_layout_follows_the_preset() -> None:
    from ftedge.export.cli import resolve_layout

    assert resolve_layout("vitb", "auto").channels == 3  # the paper model keeps the official input
    assert resolve_layout("vitn", "auto").channels == resolve_layout("micro", "auto").channels == 1
    assert resolve_layout("vitn", "rgb").channels == 3 and resolve_layout("vitb", "grey").channels == 1


def test_export_without_arguments_uses_the_trained_default_model(default_export: Path) -> None:
    """conftest's default_export is `python -m ftedge.export --out DIR`, nothing else."""
    from ftedge.export.cli import DEFAULT_CHECKPOINT, build_parser, default_checkpoint

    assert DEFAULT_CHECKPOINT.is_file(), "the trained default model belongs in models/"
    manifest = json.loads((default_export / "manifest.json").read_text())
    assert manifest["model"]["preset"] == "vitn" and manifest["model"]["trained"] is True
    assert manifest["model"]["source"]["sha256"] == sha256_file(DEFAULT_CHECKPOINT)
    assert manifest["input"]["channels"] == 1
    parse = build_parser().parse_args
    assert default_checkpoint(parse([])) == DEFAULT_CHECKPOINT
    assert default_checkpoint(parse(["--random"])) is None  # seeded random weights, even for vitn
    assert default_checkpoint(parse(["--preset", "micro"])) is None
    assert default_checkpoint(parse(["--ckpt", "x.pt", "--random"])) == Path("x.pt")


def test_make_runs_only_the_steps_whose_inputs_changed(tmp_path: Path) -> None:
    """export -> calib -> quantize are file targets: `make -n quantize` plans only the steps whose
    output is older than an input, and every step when make cannot know the export folder."""
    ckpt, out, calib = tmp_path / "model.pt", tmp_path / "export", tmp_path / "calib"
    chain = [ckpt, out / "sra.fp32.onnx", calib / "samples.npz", out / "sra.int8.onnx"]
    base = max(p.stat().st_mtime for p in (REPO / "export/ftedge").rglob("*.py")) + 100

    def stamp(path: Path, offset: float) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
        os.utime(path, (base + offset, base + offset))

    def planned(*args: str) -> list[str]:
        done = run("make", "-n", "--no-print-directory", "quantize", f"CKPT={ckpt}", *args)
        assert done.returncode == 0, done.stderr
        steps = {"ftedge.export": "export", "ftedge.calib.collect": "calib", "ftedge.quantize": "quantize"}
        return [step for module, step in steps.items() if f"-m {module} " in done.stdout + " "]

    files = ("PRESET=micro", f"OUT={out}", f"CALIB_SET={calib}")
    for i, path in enumerate(chain):
        stamp(path, i)
    assert planned(*files) == []
    stamp(calib / "samples.npz", 10)  # a new calibration set: only quantize again
    assert planned(*files) == ["quantize"]
    stamp(ckpt, 20)  # a new checkpoint: everything after it
    assert planned(*files) == ["export", "calib", "quantize"]
    for i, path in enumerate(chain):
        stamp(path, 30 + i)
    assert planned(*files, "QUANT_ARGS=--sweep") == ["export", "calib", "quantize"]  # arguments: always
    assert planned() == ["export", "calib", "quantize"]  # the export folder is the checkpoint's preset's
