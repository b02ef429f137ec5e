"""Builds the manifest an export writes (ftedge.manifest reads it): the graphs' input layout,
the tracker's SRA and decode settings, the composition of the two graphs and the versions they
were exported with."""

from __future__ import annotations

import datetime as _dt
from typing import Any

import onnx
import onnxruntime
import torch

from ftedge import __version__
from ftedge.export.onnx_export import EXPORTER
from ftedge.manifest import BOX_CLIP_MARGIN, PROJECT_SETTINGS, SCHEMA, TEMPLATE_FACTOR
from ftedge.model.center_head import SCORE_CLAMP
from ftedge.model.focustrack import IMAGENET_MEAN, IMAGENET_STD
from ftedge.model.graphs import ATM_MASK, ATM_MASK_FULL, InputLayout
from ftedge.model.presets import ModelConfig
from ftedge.tracker.redetect import REDETECT_DEFAULTS
from ftedge.tracker.sra import SRA_DEFAULTS


def build_manifest(
    cfg: ModelConfig, layout: InputLayout, opset: int, source: dict[str, Any],
    graphs: dict[str, dict[str, Any]], feature_names: list[str], full_mask: bool,
    settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """settings: resize, box_min_size, lost_box, search_floor and redetect (default PROJECT_SETTINGS)."""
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
            "search": {"size": cfg.search_size, "base_factor": SRA_DEFAULTS["base_factor"],
                       "floor": settings["search_floor"],
                       "side": "ceil(factor * max(sqrt(w * h), floor)); floor 0: the official crop"},
            "padding_value": 0,
            "resize": settings["resize"],
            "resize_modes": {"exact": "cv2.INTER_LINEAR_EXACT on the 8-bit crop",
                             "official": "cv2.resize default INTER_LINEAR, as the official sample_target"},
        },
        "sra": dict(SRA_DEFAULTS, presence_output="presence_logits", presence_index=1,
                    presence="softmax(presence_logits)[presence_index]",
                    peak_score="max of the raw score map (before the Hann window)",
                    lost_box=settings["lost_box"],
                    lost_box_modes={"follow": "a frame called lost moves the box to its best response (official)",
                                    "hold": "a frame called lost keeps the last box not called lost"}),
        "redetect": dict(REDETECT_DEFAULTS, enabled=bool(settings["redetect"]),
                         about="full-frame re-detection after SRA has lost the target (ftedge.tracker.redetect, "
                               "docs/tracker-settings.md); not in the paper"),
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
