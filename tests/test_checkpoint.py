"""Checkpoint loading: official files, plain and prefixed state dicts, own format, bad input."""

from __future__ import annotations

import pickle
import sys
import types
from pathlib import Path

import pytest
import torch

from ftedge.model.checkpoint import CheckpointError, detect_preset, load_into, read_state_dict, save_checkpoint
from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sb = b.state_dict()
    return all(torch.equal(v, sb[k]) for k, v in a.state_dict().items())


def test_official_vitb_layout_loads_strictly(tmp_path: Path) -> None:
    source = build_model(get_preset("vitb"), seed=11)
    path = tmp_path / "FocusTrack_ep0010.pth.tar"
    torch.save({"epoch": 10, "net_type": "FocusTrack", "net": source.state_dict()}, path)
    target = build_model(get_preset("vitb"), seed=12)
    load_into(target, path)
    assert _same_weights(source, target)
    assert detect_preset(path) == "vitb"


def test_official_file_with_foreign_pickled_objects_loads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Official training files pickle the trainer's settings from the official code base."""
    settings_mod = types.ModuleType("lib.train.admin.settings")

    class Settings:
        def __init__(self) -> None:
            self.project_path = "train/focustrack"

    Settings.__module__ = settings_mod.__name__
    Settings.__qualname__ = "Settings"
    settings_mod.Settings = Settings  # type: ignore[attr-defined]
    for name in ("lib", "lib.train", "lib.train.admin"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    monkeypatch.setitem(sys.modules, settings_mod.__name__, settings_mod)
    source = build_model(get_preset("micro"), seed=13)
    path = tmp_path / "official.pth.tar"
    torch.save({"net": source.state_dict(), "settings": Settings(), "epoch": 3}, path)
    for name in ("lib.train.admin.settings", "lib.train.admin", "lib.train", "lib"):
        monkeypatch.delitem(sys.modules, name)

    with pytest.raises(pickle.UnpicklingError):  # the safe loader alone refuses it
        torch.load(path, weights_only=True)
    target = build_model(get_preset("micro"), seed=14)
    load_into(target, path)
    assert _same_weights(source, target)


@pytest.mark.parametrize("wrap", ["plain", "module_prefix", "state_dict_key"])
def test_plain_and_wrapped_state_dicts(tmp_path: Path, wrap: str) -> None:
    source = build_model(get_preset("micro"), seed=15)
    state = source.state_dict()
    payload = {
        "plain": state,
        "module_prefix": {f"module.{k}": v for k, v in state.items()},
        "state_dict_key": {"state_dict": state},
    }[wrap]
    path = tmp_path / "weights.pth"
    torch.save(payload, path)
    target = build_model(get_preset("micro"), seed=16)
    load_into(target, path)
    assert _same_weights(source, target)


def test_own_format_records_the_preset(tmp_path: Path) -> None:
    model = build_model(get_preset("micro"), seed=17)
    path = tmp_path / "own.pt"
    save_checkpoint(model, path)
    state, preset = read_state_dict(path)
    assert preset == "micro" and set(state) == set(model.state_dict())
    assert detect_preset(path) == "micro"


def test_mismatch_lists_keys_and_the_preset_that_fits(tmp_path: Path) -> None:
    path = tmp_path / "micro.pth"
    torch.save({"net": build_model(get_preset("micro"), seed=18).state_dict()}, path)
    with pytest.raises(CheckpointError) as err:
        load_into(build_model(get_preset("vitt"), seed=None), path)
    message = str(err.value)
    assert "does not match preset vitt" in message
    assert "missing: backbone.blocks.4." in message  # micro has 4 blocks, vitt 12
    assert "wrong shape: backbone.cls_token (1, 1, 64) != (1, 1, 192)" in message
    assert "fits preset micro" in message and "\n" not in message


def test_unknown_keys_are_reported_as_unexpected(tmp_path: Path) -> None:
    state = build_model(get_preset("micro"), seed=19).state_dict()
    state["backbone.norm5.weight"] = torch.ones(64)
    path = tmp_path / "extra.pth"
    torch.save(state, path)
    with pytest.raises(CheckpointError, match=r"1 unexpected: backbone\.norm5\.weight.*fits no preset"):
        load_into(build_model(get_preset("micro"), seed=None), path)


@pytest.mark.parametrize("content, fragment", [
    (b"not a checkpoint at all", "cannot be read as a PyTorch checkpoint"),
    (None, "no such file"),
])
def test_unreadable_files(tmp_path: Path, content: bytes | None, fragment: str) -> None:
    path = tmp_path / "broken.pth.tar"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(CheckpointError, match=fragment):
        read_state_dict(path)


def test_truncated_checkpoint(tmp_path: Path) -> None:
    path = tmp_path / "truncated.pth"
    torch.save({"net": build_model(get_preset("micro"), seed=20).state_dict()}, path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="cannot be read"):
        read_state_dict(path)


def test_file_without_tensors(tmp_path: Path) -> None:
    path = tmp_path / "list.pth"
    torch.save({"epoch": 3, "net": {"a": 1}}, path)
    with pytest.raises(CheckpointError, match="holds no state dict"):
        read_state_dict(path)
