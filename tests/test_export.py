"""Export and split: manifest contract, ORT vs PyTorch, split vs monolithic, thermal input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from conftest import export_micro
from ftedge import export as export_module
from ftedge.checkpoint import sha256_file
from ftedge.graphs import fold_grey_normalisation, normalise_grey
from ftedge.manifest import load_manifest
from ftedge.model.backbone import ErfGelu
from ftedge.onnx_export import ExportError
from ftedge.verify import main as verify_main
from ftedge.verify import verify_export


def test_manifest_matches_the_graphs(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    assert manifest["model"]["preset"] == "micro"
    assert manifest["model"]["trained"] is False and "UNTRAINED" in manifest["model"]["weights_note"]
    assert manifest["input"]["channels"] == 1 and manifest["input"]["thermal_native"] is True
    assert manifest["sra"].items() >= {"t_logits": 0.8, "t_score": 0.5, "base_factor": 6.0,
                                     "step": 1.0, "max_factor": 8.0}.items()
    assert manifest["export"]["opset"] == 18 and "dynamo" in manifest["export"]["exporter"]
    for role, graph in manifest["graphs"].items():
        variant = graph["variants"]["fp32"]
        path = micro_export / variant["file"]
        assert path.name == f"{role}.fp32.onnx" and sha256_file(path) == variant["sha256"]
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        assert [(i.name, i.shape) for i in sess.get_inputs()] == [(i["name"], i["shape"]) for i in graph["inputs"]]
        assert [(o.name, o.shape) for o in sess.get_outputs()] == [(o["name"], o["shape"]) for o in graph["outputs"]]
    sra_out = {o["name"]: o["shape"] for o in manifest["graphs"]["sra"]["outputs"]}
    assert sra_out == {"centre_logits": [1, 1, 16, 16], "size_map": [1, 2, 16, 16], "offset_map": [1, 2, 16, 16],
                       "presence_logits": [1, 2], "feat_l2": [1, 256, 64], "feat_l3": [1, 256, 64],
                       "feat_l4": [1, 256, 64]}
    assert [i["name"] for i in manifest["graphs"]["atm"]["inputs"]] == ["feat_l2", "feat_l3", "feat_l4"]
    assert [o["name"] for o in manifest["graphs"]["atm"]["outputs"]] == ["mask"]


def test_export_verified_every_graph(micro_export: Path) -> None:
    report = json.loads((micro_export / "verify.json").read_text())
    assert report["passed"] is True
    names = {c["name"] for c in report["checks"]}
    assert {"split score_map vs monolithic", "atm.mask vs torch", "sra.feat_l4 vs torch",
            "thermal-native score_map vs 3-channel"} <= names
    split = [c for c in report["checks"] if c["name"].startswith("split")]
    assert split and all(c["tolerance"] == 1e-5 and c["max_abs_error"] <= 1e-5 for c in split)


def test_folded_patch_embedding_equals_the_normalised_rgb_path() -> None:
    torch.manual_seed(0)
    conv = torch.nn.Conv2d(3, 32, 16, 16)
    grey = torch.randint(0, 256, (2, 1, 64, 64)).float()
    folded = fold_grey_normalisation(conv)
    assert folded.in_channels == 1
    torch.testing.assert_close(folded(grey), conv(normalise_grey(grey)), atol=1e-5, rtol=1e-5)


def test_rgb_input_and_full_mask_options(tmp_path: Path) -> None:
    out = export_micro(tmp_path / "rgb", "--input", "rgb", "--full-mask")
    manifest = load_manifest(out)
    assert manifest["input"]["channels"] == 3 and manifest["input"]["normalisation_in_graph"] is False
    atm = manifest["graphs"]["atm"]
    assert [(o["name"], o["shape"]) for o in atm["outputs"]] == [("mask", [1, 1, 16, 16]), ("mask_full", [1, 1, 256, 256])]
    assert all(c.passed for c in verify_export(out, pairs=2, progress=False))
    sess = ort.InferenceSession(str(out / atm["variants"]["fp32"]["file"]), providers=["CPUExecutionProvider"])
    feeds = {i.name: np.random.default_rng(1).normal(size=i.shape).astype(np.float32) for i in sess.get_inputs()}
    mask, full = sess.run(None, feeds)
    expected = torch.nn.functional.interpolate(torch.from_numpy(mask), size=(256, 256), mode="bilinear",
                                               align_corners=False)
    np.testing.assert_allclose(full, expected.numpy(), atol=1e-6)


def test_verify_catches_graphs_from_another_model(micro_export: Path, tmp_path: Path) -> None:
    other = export_micro(tmp_path / "other", "--seed", "99")
    tampered = tmp_path / "tampered"
    shutil.copytree(micro_export, tampered)
    shutil.copy(other / "atm.fp32.onnx", tampered / "atm.fp32.onnx")
    failed = {c.name for c in verify_export(tampered, pairs=2, progress=False) if not c.passed}
    assert "atm.mask vs torch" in failed
    assert not any(name.startswith("sra.") for name in failed)
    assert verify_main([str(tampered), "--pairs", "2"]) == 1


def test_failed_export_leaves_existing_graphs_untouched(micro_export: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "keep"
    shutil.copytree(micro_export, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_export = export_module.export_onnx
    calls = []

    def fail_on_atm(module, args, path, *rest, **kw):  # type: ignore[no-untyped-def]
        calls.append(path.name)
        if path.name.startswith("atm"):
            raise ExportError("exporting atm.fp32.onnx failed: simulated")
        return real_export(module, args, path, *rest, **kw)

    monkeypatch.setattr(export_module, "export_onnx", fail_on_atm)
    with pytest.raises(ExportError, match="simulated"):
        export_micro(out, "--seed", "5")
    assert calls == ["sra.fp32.onnx", "atm.fp32.onnx"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no staging left, nothing replaced


def test_failed_export_into_a_new_folder_removes_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args, **kw):  # type: ignore[no-untyped-def]
        raise ExportError("exporting sra.fp32.onnx failed: simulated")

    monkeypatch.setattr(export_module, "export_onnx", boom)
    with pytest.raises(ExportError):
        export_micro(tmp_path / "new" / "dir")
    assert not (tmp_path / "new" / "dir").exists()


def test_onnx_runtime_fuses_the_exported_gelu(micro_export: Path, tmp_path: Path) -> None:
    """The MLP's GELU is written so that ORT's GeluFusion matches it (one Gelu kernel per block
    instead of Div, Erf, Add, Mul, Mul), and it still equals torch's exact GELU."""
    x = torch.linspace(-8, 8, 10001)
    assert torch.allclose(ErfGelu()(x), torch.nn.functional.gelu(x), atol=2e-6)
    options = ort.SessionOptions()
    options.optimized_model_filepath = str(tmp_path / "optimized.onnx")
    ort.InferenceSession(str(micro_export / "sra.fp32.onnx"), options, providers=["CPUExecutionProvider"])
    ops = [n.op_type for n in onnx.load(str(tmp_path / "optimized.onnx")).graph.node]
    depth = load_manifest(micro_export)["model"]["config"]["depth"]
    assert ops.count("Gelu") == depth and "Erf" not in ops
