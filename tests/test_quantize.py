"""Calibration collection and int8 quantization on the micro model."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import export_micro
from ftedge.calib.collect import main as collect_main
from ftedge.calib.reader import AtmReader, CalibrationError, SraReader, load_calibration
from ftedge.manifest import load_manifest
from ftedge.quantize import main as quantize_main
from ftedge.tracker.backends import OnnxBackend


@pytest.fixture(scope="module")
def calibrated(micro_export: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    model = tmp_path_factory.mktemp("q") / "micro"
    shutil.copytree(micro_export, model)
    calib = model.parent / "calib"
    assert collect_main(["--model", str(model), "--split", "val", "--limit", "2", "--count", "32",
                         "--out", str(calib)]) == 0
    return model, calib


def test_calibration_set_is_stratified_and_tied_to_its_model(calibrated: tuple[Path, Path], tmp_path: Path) -> None:
    model, calib = calibrated
    manifest = load_manifest(model)
    data = load_calibration(calib, manifest)
    meta = json.loads((calib / "manifest.json").read_text())
    assert len(data) == meta["samples"] == 32 and meta["sequences"] == 2
    assert sum(meta["strata"].values()) == 32 and meta["tracked_frames"] == 2 * 119
    assert meta["sources"] == ["synthetic:val:v1"]
    assert np.bincount(data.sequence).tolist() == [16, 16]  # evenly over sequences
    assert data.search.dtype == np.uint8 and data.search.shape == (32, 256, 256)
    first = next(iter(SraReader(data, [0], 1)))
    assert first["template"].shape == (1, 1, 128, 128) and first["search"].dtype == np.float32
    atm = AtmReader(data, [0, 1], 1, model / "sra.fp32.onnx", manifest["composition"]["atm_inputs_from_sra"])
    assert set(atm.get_next()) == {"feat_l2", "feat_l3", "feat_l4"}

    other = export_micro(tmp_path / "other", "--seed", "3")
    with pytest.raises(CalibrationError, match="collected for model micro .* collect a set for it"):
        load_calibration(calib, load_manifest(other))


def test_int8_graphs_load_and_agree_with_fp32(calibrated: tuple[Path, Path]) -> None:
    model, calib = calibrated
    assert quantize_main(["--model", str(model), "--calib", str(calib), "--trials", "2"]) == 0
    manifest = load_manifest(model)
    for role in ("sra", "atm"):
        variant = manifest["graphs"][role]["variants"]["int8"]
        assert (model / variant["file"]).is_file() and variant["file"] == f"{role}.int8.onnx"
        assert variant["quantization"]["format"] == "QDQ"
        assert manifest["graphs"][role]["recommended_precision"] in ("fp32", "int8")
    report = json.loads((model / "quantization_report.json").read_text())
    sra = next(g for g in report["graphs"] if g["role"] == "sra")
    # Measured on this random micro model: 20-42 dB on the maps across runs; its presence
    # logits are ~0.03 in size, so their SQNR says nothing and is not checked here.
    maps = {k: v for k, v in sra["agreement"]["sqnr_db"].items() if k.endswith(("_logits", "_map")) and k != "presence_logits"}
    assert set(maps) == {"centre_logits", "size_map", "offset_map"} and min(maps.values()) > 15.0
    assert sra["sensitivity"] and sra["trials"]
    assert "## sra graph" in (model / "quantization_report.md").read_text()

    crop = np.random.default_rng(0).uniform(0, 255, (1, 1, 256, 256)).astype(np.float32)
    fp32, int8 = OnnxBackend(model, "fp32"), OnnxBackend(model, "int8")
    for b in (fp32, int8):
        b.set_template(crop[:, :, :128, :128])
    out32, out8 = fp32.run_sra(crop), int8.run_sra(crop)
    assert np.abs(out32["presence_logits"] - out8["presence_logits"]).max() < 0.05


def test_quantize_refuses_missing_or_foreign_calibration(calibrated: tuple[Path, Path], tmp_path: Path) -> None:
    model, _ = calibrated
    before = sorted(p.name for p in model.iterdir())
    assert quantize_main(["--model", str(model), "--calib", str(tmp_path / "none")]) == 2
    assert sorted(p.name for p in model.iterdir()) == before
