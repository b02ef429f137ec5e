"""Checkpoint loading and saving.

Reads official FocusTrack checkpoints (`.pth.tar`, weights under `net`), plain state dicts,
DataParallel (`module.`) prefixes and the project's own checkpoints (see `save_checkpoint`).
A mismatch is reported with the offending keys and the preset(s) the file would fit.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import types
import zipfile
from pathlib import Path
from typing import Any

import torch

from ftedge.atomic import atomic_path
from ftedge.model.focustrack import FocusTrack
from ftedge.presets import PRESETS, ModelConfig

FTEDGE_FORMAT = "ftedge-checkpoint-v1"
_SHOW = 5  # keys listed per category in a mismatch message


class CheckpointError(Exception):
    """A checkpoint that cannot be used, with a message naming the file and the fix."""


def sha256_file(path: str | os.PathLike[str]) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


class _Opaque:
    """Stands in for a class the checkpoint names but this process need not (or must not) run."""

    def __new__(cls, *args: Any, **kwargs: Any) -> "_Opaque":
        return super().__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        self.state = state


_SAFE_MODULE_PREFIXES = ("torch", "collections", "numpy", "_codecs")
_SAFE_BUILTINS = {"set", "frozenset", "dict", "list", "tuple", "slice", "complex", "bytearray",
                  "int", "float", "bool", "str", "bytes"}


class _LenientUnpickler(pickle.Unpickler):
    """Rebuilds tensors and containers; every other class becomes an inert _Opaque."""

    def find_class(self, module: str, name: str) -> Any:
        if module == "builtins" and name in _SAFE_BUILTINS:
            return super().find_class(module, name)
        if module.split(".")[0] in _SAFE_MODULE_PREFIXES:
            try:
                return super().find_class(module, name)
            except (ImportError, AttributeError):
                pass
        return _Opaque


_lenient_pickle = types.ModuleType("ftedge_lenient_pickle")
_lenient_pickle.Unpickler = _LenientUnpickler  # type: ignore[attr-defined]
_lenient_pickle.load = pickle.load  # type: ignore[attr-defined]


def _torch_load(path: Path) -> Any:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        # Official training checkpoints also pickle the trainer's objects (settings, stats)
        # from the official code base. Their weights are plain tensors: rebuild those and
        # replace the rest with inert placeholders instead of importing or running anything.
        return torch.load(path, map_location="cpu", weights_only=False, pickle_module=_lenient_pickle)


def read_state_dict(path: str | os.PathLike[str]) -> tuple[dict[str, torch.Tensor], str | None]:
    """The state dict in a checkpoint file, and the preset it records (own format only)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file (check the CKPT path)")
    try:
        obj = _torch_load(path)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError,
            OSError, AttributeError, ModuleNotFoundError) as err:
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(
            f"checkpoint {path}: cannot be read as a PyTorch checkpoint ({first_line}); "
            "re-download or re-save it with torch.save"
        ) from None
    preset = None
    if isinstance(obj, dict) and obj.get("format") == FTEDGE_FORMAT:
        preset = obj.get("preset")
    if isinstance(obj, dict):
        for key in ("net", "state_dict", "model"):
            if key in obj and isinstance(obj[key], dict):
                obj = obj[key]
                break
    if not isinstance(obj, dict) or not obj or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(
            f"checkpoint {path}: holds no state dict (expected tensors at the top level or "
            "under 'net', 'state_dict' or 'model')"
        )
    if all(k.startswith("module.") for k in obj):
        obj = {k[len("module."):]: v for k, v in obj.items()}
    return obj, preset


def expected_shapes(cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    with torch.device("meta"):
        model = FocusTrack(cfg)
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def fitting_presets(state: dict[str, torch.Tensor]) -> list[str]:
    shapes = {k: tuple(v.shape) for k, v in state.items()}
    return [name for name, cfg in PRESETS.items() if expected_shapes(cfg) == shapes]


def describe_mismatch(state: dict[str, torch.Tensor], cfg: ModelConfig) -> str | None:
    """None if `state` fits `cfg` exactly, else a one-line description of what differs."""
    want = expected_shapes(cfg)
    missing = [k for k in want if k not in state]
    unexpected = [k for k in state if k not in want]
    wrong = [f"{k} {tuple(state[k].shape)} != {want[k]}" for k in want
             if k in state and tuple(state[k].shape) != want[k]]
    if not (missing or unexpected or wrong):
        return None
    parts = []
    for label, items in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong)):
        if items:
            more = f" (+{len(items) - _SHOW} more)" if len(items) > _SHOW else ""
            parts.append(f"{len(items)} {label}: {', '.join(items[:_SHOW])}{more}")
    fits = fitting_presets(state)
    hint = (f"it fits preset {' / '.join(fits)}: pass PRESET={fits[0]}" if fits
            else "it fits no preset: is it a FocusTrack checkpoint?")
    return f"does not match preset {cfg.name}: {'; '.join(parts)}; {hint}"


def load_into(model: FocusTrack, path: str | os.PathLike[str]) -> None:
    """Load a checkpoint strictly into `model`, or raise CheckpointError explaining why not."""
    state, _ = read_state_dict(path)
    problem = describe_mismatch(state, model.cfg)
    if problem:
        raise CheckpointError(f"checkpoint {path}: {problem}")
    model.load_state_dict(state, strict=True)


def detect_preset(path: str | os.PathLike[str]) -> str:
    """The preset a checkpoint was made for (recorded, or inferred from its shapes)."""
    state, recorded = read_state_dict(path)
    if recorded in PRESETS:
        return recorded
    fits = fitting_presets(state)
    if not fits:
        raise CheckpointError(
            f"checkpoint {path}: its keys and shapes fit no preset ({', '.join(PRESETS)}); "
            "pass PRESET=... to see what differs"
        )
    return fits[0]


def save_checkpoint(model: FocusTrack, path: str | os.PathLike[str], **extra: Any) -> None:
    """The project's own format: weights under 'net' (like the official files) plus the preset."""
    payload = {"format": FTEDGE_FORMAT, "preset": model.cfg.name, "config": model.cfg.to_dict(),
               "net": model.state_dict(), **extra}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
