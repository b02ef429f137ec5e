"""Shared fixtures: one micro-preset export per test session (a few seconds), and a copy of it
with int8 graphs. Registers tests/skip_guard.py: a skip not in tests/allowed_skips.txt fails the run."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from ftedge.atomic import write_json
from ftedge.calib.reader import FeedListReader
from ftedge.export.cli import build_parser, run_export
from ftedge.export.sample_crops import sample_crop_pairs
from ftedge.manifest import load_manifest
from ftedge.ort_session import session
from ftedge.quantize.cli import QuantConfig, quantize

# A skip whose reason is not in tests/allowed_skips.txt fails the run (issue 20).
pytest_plugins = ["skip_guard"]

REPO = Path(__file__).resolve().parents[1]
SHARED_REFERENCE = Path(os.environ.get("FTEDGE_SHARED", REPO.parent / "shared")) / "reference"


def export_micro(out: Path, *extra: str) -> Path:
    args = build_parser().parse_args(["--preset", "micro", "--out", str(out), *extra])
    return run_export(args)


@pytest.fixture(scope="session")
def micro_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return export_micro(tmp_path_factory.mktemp("micro") / "export")


@pytest.fixture(scope="session")
def default_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The trained default model (models/vitn_synthetic.pt), exported once per session."""
    args = build_parser().parse_args(["--out", str(tmp_path_factory.mktemp("vitn") / "export")])
    return run_export(args)


@pytest.fixture(scope="session")
def micro_int8_export(micro_export: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The micro export with int8 graphs, quantized with ftedge.quantize.cli on 16 thermal-looking
    crop pairs (ftedge.export.sample_crops: sky, tree line, noise, a small target or none), so the
    activation ranges are the ones the graphs meet at run time, not uniform noise's (the full
    calibration + sensitivity pipeline is tested in test_quantize.py and takes minutes)."""
    model = tmp_path_factory.mktemp("int8") / "micro"
    shutil.copytree(micro_export, model)
    manifest = load_manifest(model)
    sra_feeds = [{"template": t, "search": x} for t, x in sample_crop_pairs(16, seed=0)]
    sra = session(model / "sra.fp32.onnx", 2)
    features = list(manifest["composition"]["atm_inputs_from_sra"])
    atm_feeds = [dict(zip(features, sra.run(features, f))) for f in sra_feeds]
    for role, feeds in (("sra", sra_feeds), ("atm", atm_feeds)):
        quantize(model / f"{role}.fp32.onnx", model / f"{role}.int8.onnx", FeedListReader(feeds), QuantConfig(), None)
        manifest["graphs"][role]["variants"]["int8"] = {"file": f"{role}.int8.onnx"}
    write_json(model / "manifest.json", manifest)
    return model
