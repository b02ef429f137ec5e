"""Reading calibration sets and feeding them to onnxruntime.quantization.

A set is refused for any model other than the one it was collected with (weights and fp32
SRA graph hashes in its manifest), since crops replayed by another model's tracker are not
the inputs this model's graphs will see.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch
from onnxruntime.quantization import CalibrationDataReader

from ftedge.calib.collect import CALIB_SCHEMA, MANIFEST_NAME, SAMPLES_NAME
from ftedge.model.graphs import normalise_grey
from ftedge.ort_session import session


class CalibrationError(Exception):
    pass


@dataclass
class CalibrationSet:
    path: Path
    manifest: dict[str, Any]
    template: np.ndarray  # uint8 [N, 128, 128]
    search: np.ndarray  # uint8 [N, 256, 256]
    stratum: np.ndarray
    sequence: np.ndarray

    def __len__(self) -> int:
        return len(self.search)

    def graph_inputs(self, index: int, channels: int) -> dict[str, np.ndarray]:
        """The SRA graph's feeds for sample `index`, in the model's input layout."""
        z = self.template[index].astype(np.float32)[None, None]
        x = self.search[index].astype(np.float32)[None, None]
        if channels == 3:
            z, x = normalise_grey(torch.from_numpy(z)).numpy(), normalise_grey(torch.from_numpy(x)).numpy()
        return {"template": z, "search": x}

    def split(self, holdout_every: int = 4) -> tuple[list[int], list[int]]:
        """(calibration indices, held-out indices): every k-th sample is held out."""
        idx = list(range(len(self)))
        return [i for i in idx if i % holdout_every], idx[::holdout_every]


def load_calibration(path: Path, model_manifest: dict[str, Any]) -> CalibrationSet:
    path = Path(path)
    manifest_path, samples_path = path / MANIFEST_NAME, path / SAMPLES_NAME
    if not manifest_path.is_file() or not samples_path.is_file():
        raise CalibrationError(f"{path}: no calibration set here (run `make calib` or python -m ftedge.calib.collect)")
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("schema") != CALIB_SCHEMA:
        raise CalibrationError(f"{manifest_path}: schema {manifest.get('schema')!r} is not {CALIB_SCHEMA!r}; collect it again")
    want = model_manifest["model"]["source"]["weights_sha256"]
    graph = model_manifest["graphs"]["sra"]["variants"]["fp32"]["sha256"]
    made = manifest["model"]
    if made["weights_sha256"] != want or made["sra_fp32_sha256"] != graph:
        raise CalibrationError(
            f"{path}: collected for model {made['preset']} (weights {made['weights_sha256'][:12]}), not for "
            f"this {model_manifest['model']['preset']} export (weights {want[:12]}); collect a set for it "
            "with `make calib`")
    with np.load(samples_path) as data:
        return CalibrationSet(path, manifest, data["template"], data["search"], data["stratum"], data["sequence"])


class SraReader(CalibrationDataReader):
    def __init__(self, calib: CalibrationSet, indices: list[int], channels: int) -> None:
        self.calib, self.indices, self.channels = calib, indices, channels
        self.position = 0

    def get_next(self) -> dict[str, np.ndarray] | None:
        if self.position >= len(self.indices):
            return None
        feeds = self.calib.graph_inputs(self.indices[self.position], self.channels)
        self.position += 1
        return feeds

    def rewind(self) -> None:
        self.position = 0


class FeedListReader(CalibrationDataReader):
    """Feeds from a prepared list, in order."""

    def __init__(self, feeds: list[dict[str, np.ndarray]]) -> None:
        self.feeds, self.position = feeds, 0

    def get_next(self) -> dict[str, np.ndarray] | None:
        if self.position >= len(self.feeds):
            return None
        self.position += 1
        return self.feeds[self.position - 1]

    def rewind(self) -> None:
        self.position = 0


class AtmReader(FeedListReader):
    """ATM feeds: the fp32 SRA graph's feature outputs on the calibration crops."""

    def __init__(self, calib: CalibrationSet, indices: list[int], channels: int, sra_fp32: Path,
                 feature_map: dict[str, str], threads: int = 2) -> None:
        sra: ort.InferenceSession = session(sra_fp32, threads)
        wanted = list(dict.fromkeys(feature_map.values()))
        feeds = []
        for i in indices:
            outputs = dict(zip(wanted, sra.run(wanted, calib.graph_inputs(i, channels))))
            feeds.append({name: outputs[src] for name, src in feature_map.items()})
        super().__init__(feeds)
