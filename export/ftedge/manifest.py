"""The manifest: the one contract between the exported graphs and the C runtime. Reading it
needs only the standard library (the runtime-side tools and the board bundle import this without
torch); ftedge.export.manifest_build writes it."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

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
# (< 50 px²) from 8 to 24 (docs/results/tracker-settings-2026-12-16.md). On a frame SRA calls
# lost the official tracker moves the box to the best response anyway; the project's models hold
# it (sra.lost_box): SA +4.8, absent frames called absent 68 -> 93 % on the test split
# (docs/results/2026-12-17-lost-box-hold.md). The search floor (input.search.floor) is part of
# how a network was trained, so an export takes it from the training record (0 for any other).
# Re-detection (manifest `redetect`, ftedge.tracker.redetect) is not in the paper: an official
# checkpoint exports with it off. The project's models export with it off too until the C runtime
# makes the same decisions (the reference tracker has it: `--redetect on`, or export with
# `--redetect on`); docs/tracker-settings.md.
OFFICIAL_SETTINGS = {"resize": "official", "box_min_size": 10, "lost_box": "follow", "search_floor": 0.0,
                     "redetect": False}
PROJECT_SETTINGS = {"resize": "exact", "box_min_size": 1, "lost_box": "hold", "search_floor": 0.0,
                    "redetect": False}


def graph_file(role: str, precision: str) -> str:
    """File name of one graph variant: sra.fp32.onnx, sra.int8.onnx, atm.fp32.onnx, ..."""
    return f"{role}.{precision}.onnx"


def resolve_precision(graph: dict[str, Any], asked: str) -> str:
    """The variant a graph runs in: fp32 / int8 as asked, or auto: the graph's
    recommended_precision (what the quantizer timed faster) when the export has that variant,
    else fp32. The C runtime applies the same rule (runtime/src/manifest.c, recommended)."""
    if asked != "auto":
        return asked
    recommended = graph.get("recommended_precision")
    return recommended if recommended in graph.get("variants", {}) else "fp32"


class ManifestError(Exception):
    pass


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
