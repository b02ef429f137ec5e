"""The manifest: the one contract between the exported graphs and the C runtime."""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path
from typing import Any

import onnx
import onnxruntime
import torch

from ftedge import __version__
from ftedge.graphs import ATM_MASK, ATM_MASK_FULL, InputLayout
from ftedge.model.center_head import SCORE_CLAMP
from ftedge.model.focustrack import IMAGENET_MEAN, IMAGENET_STD
from ftedge.onnx_export import EXPORTER
from ftedge.presets import ModelConfig
from ftedge.tracker.sra import SRA_DEFAULTS

SCHEMA = "ftedge-manifest-v1"
MANIFEST_NAME = "manifest.json"
WEIGHTS_NAME = "weights.pt"

# The template crop's factor and the official clip_box margin (SRA's defaults: ftedge.tracker.sra).
TEMPLATE_FACTOR = 2.0
BOX_CLIP_MARGIN = 10
# Tracker settings that depend on where the weights come from (docs/tracker-settings.md).
# An official checkpoint keeps what the official tracker does: cv2.resize's INTER_LINEAR and
# clip_box's margin 10 doubling as a 10 x 10 px minimum box. The project's own models are
# trained on INTER_LINEAR_EXACT crops (ftedge.train.samples), so they track with those, and keep
# boxes down to 1 px: on the synthetic test split that lifted AUC by 9 points, tiny targets
# (< 50 px²) from 8 to 24 (docs/results/tracker-settings-2026-12-16.md).
OFFICIAL_SETTINGS = {"resize": "official", "box_min_size": 10}
PROJECT_SETTINGS = {"resize": "exact", "box_min_size": 1}


def graph_file(role: str, precision: str) -> str:
    """File name of one graph variant: sra.fp32.onnx, sra.int8.onnx, atm.fp32.onnx, ..."""
    return f"{role}.{precision}.onnx"


class ManifestError(Exception):
    pass


def build_manifest(
    cfg: ModelConfig, layout: InputLayout, opset: int, source: dict[str, Any],
    graphs: dict[str, dict[str, Any]], feature_names: list[str], full_mask: bool,
    settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """settings: resize and box_min_size (default PROJECT_SETTINGS)."""
    settings = {**PROJECT_SETTINGS, **(settings or {})}
    trained = source.get("checkpoint") is not None
    return {
        "schema": SCHEMA,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "model": {
            "preset": cfg.name,
            "config": cfg.to_dict(),
            "trained": trained,
            "weights_note": (
                "weights from the source checkpoint" if trained else
                f"UNTRAINED: seeded random initialisation (seed {source.get('seed')}); "
                "graphs are structurally real but boxes are meaningless"
            ),
            "source": source,
        },
        "input": {
            "channels": layout.channels,
            "thermal_native": layout.thermal_native,
            "layout": "NCHW float32",
            "description": layout.description,
            "value_range": [0.0, 255.0] if layout.thermal_native else None,
            "mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD),
            "normalisation_in_graph": layout.thermal_native,
            "template": {"size": cfg.template_size, "factor": TEMPLATE_FACTOR},
            "search": {"size": cfg.search_size, "base_factor": SRA_DEFAULTS["base_factor"]},
            "padding_value": 0,
            "resize": settings["resize"],
            "resize_modes": {"exact": "cv2.INTER_LINEAR_EXACT on the 8-bit crop",
                             "official": "cv2.resize default INTER_LINEAR, as the official sample_target"},
        },
        "sra": dict(SRA_DEFAULTS, presence_output="presence_logits", presence_index=1,
                    presence="softmax(presence_logits)[presence_index]",
                    peak_score="max of the raw score map (before the Hann window)"),
        "decode": {
            "feat_size": cfg.search_grid,
            "stride": cfg.patch_size,
            "hann_window": {"size": cfg.search_grid, "centered": True,
                            "formula": "0.5*(1-cos(2*pi*k/(n+1))), k=1..n, outer product"},
            "score": f"clamp(sigmoid(centre_logits * mask), {SCORE_CLAMP}, {1 - SCORE_CLAMP}) with ATM, "
                     "clamp(sigmoid(centre_logits)) without",
            "score_clamp": SCORE_CLAMP,
            "size_map": "sigmoid, fraction of the search crop",
            "offset_map": "raw, in feature cells",
            "box_clip_margin": BOX_CLIP_MARGIN,
            "box_min_size": settings["box_min_size"],
            "box_clip": "official clip_box: x1 <= W - box_clip_margin, x2 >= box_clip_margin (same for y); "
                        "w, h >= box_min_size",
        },
        "composition": {
            "atm_inputs_from_sra": {name: name for name in feature_names},
            "atm_mask_output": ATM_MASK,
            "atm_full_mask_output": ATM_MASK_FULL if full_mask else None,
        },
        "export": {
            "exporter": EXPORTER, "opset": opset, "torch": torch.__version__,
            "onnx": onnx.__version__, "onnxruntime_checked_with": onnxruntime.__version__,
            "ftedge": __version__, "static_shapes": True, "batch": 1,
        },
        "graphs": graphs,
    }


def load_manifest(model_dir: str | os.PathLike[str]) -> dict[str, Any]:
    path = Path(model_dir) / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{path}: no manifest here (run `make export` first, or pass the export directory)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ManifestError(f"{path}: not valid JSON ({err}); re-run `make export`") from None
    if manifest.get("schema") != SCHEMA:
        raise ManifestError(f"{path}: schema {manifest.get('schema')!r} is not {SCHEMA!r}; re-run `make export`")
    return manifest
