"""Checkpoint loading never runs code from the file (issue 17).

Each payload tries to create a marker file while it is unpickled; the loader must refuse it
with one line and the marker must not exist afterwards. Payloads go through os.system,
numpy.testing's runstring (an `exec`), and every callable the loader's allow-list admits.
"""

from __future__ import annotations

import collections
import io
import os
import pickle
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np
import numpy.testing._private.utils as np_testing_utils
import pytest
import torch

from ftedge.model.checkpoint import SAFE_GLOBALS, CheckpointError, load_into, read_state_dict
from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset

REPO = Path(__file__).resolve().parents[1]


class _Call:
    """Pickles as a call of `func(*args)`: what a hostile checkpoint puts next to the weights."""

    def __init__(self, func: Any, *args: Any) -> None:
        self.func, self.args = func, args

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return self.func, self.args


def _touch_command(marker: Path) -> str:
    return f"touch {marker}"


def _evil_checkpoint(path: Path, payload: Any) -> None:
    torch.save({"net": {"w": torch.zeros(2)}, "settings": payload, "epoch": 1}, path)


def _assert_refused(path: Path, marker: Path, fragment: str) -> None:
    with pytest.raises(CheckpointError) as err:
        read_state_dict(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"checkpoint {path}: refused")
    assert fragment in message
    assert not marker.exists(), "the payload ran while the checkpoint was read"


def test_os_system_payload_is_refused_and_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran_os_system"
    path = tmp_path / "evil.pth.tar"
    _evil_checkpoint(path, _Call(os.system, _touch_command(marker)))
    _assert_refused(path, marker, "system")


def test_numpy_runstring_payload_is_refused_and_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran_runstring"
    path = tmp_path / "evil.pth.tar"
    code = f"open({str(marker)!r}, 'w').close()"
    _evil_checkpoint(path, _Call(np_testing_utils.runstring, code, {}))
    _assert_refused(path, marker, "numpy.testing._private.utils.runstring")


def test_builtin_exec_and_eval_are_refused(tmp_path: Path) -> None:
    marker = tmp_path / "ran_exec"
    for func in (exec, eval, getattr):
        path = tmp_path / f"evil_{func.__name__}.pth.tar"
        _evil_checkpoint(path, _Call(func, f"open({str(marker)!r}, 'w').close()"))
        _assert_refused(path, marker, func.__name__)


def test_export_cli_refuses_the_file_and_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran_from_export"
    path = tmp_path / "evil.pth.tar"
    _evil_checkpoint(path, _Call(os.system, _touch_command(marker)))
    env = {**os.environ, "PYTHONPATH": str(REPO / "export")}
    proc = subprocess.run([sys.executable, "-m", "ftedge.export", "--ckpt", str(path), "--preset", "micro",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=300)
    assert proc.returncode != 0
    assert "refused" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not marker.exists()
    assert not (tmp_path / "out").exists()


def _raw_reduce(module: str, name: str, args: tuple[Any, ...]) -> bytes:
    """A protocol-2 pickle calling module.name(*args), wrapped in a dict next to some weights."""
    inner = pickle.dumps(args, protocol=2)[2:-1]  # the args tuple without PROTO and STOP
    call = b"c" + module.encode() + b"\n" + name.encode() + b"\n" + inner + b"R"
    return b"\x80\x02}q\x00(X\x08\x00\x00\x00settingsq\x01" + call + b"u."


def _allowed_callables() -> list[tuple[str, str]]:
    names = []
    for entry in SAFE_GLOBALS:
        qualified = entry[1] if isinstance(entry, tuple) else f"{entry.__module__}.{entry.__qualname__}"
        module, name = qualified.rsplit(".", 1)
        names.append((module, name))
    return names


@pytest.mark.parametrize("module, name", _allowed_callables())
def test_every_allow_listed_callable_stays_inert(tmp_path: Path, module: str, name: str) -> None:
    """Calling an allow-listed global with a hostile command string executes nothing."""
    marker = tmp_path / f"ran_{name}"
    path = tmp_path / f"evil_{name}.pt"
    command = _touch_command(marker)
    attempts = [(command,), (command, {"__builtins__": {}}), (np.dtype("O"), command)]
    for args in attempts:
        try:
            with torch.serialization.safe_globals(SAFE_GLOBALS):
                result = torch._weights_only_unpickler.load(io.BytesIO(_raw_reduce(module, name, args)))
        except (pickle.UnpicklingError, TypeError, ValueError, RuntimeError):
            result = None  # refused, or the callable rejected the arguments: either way nothing ran
        assert not marker.exists(), f"{module}.{name}{args!r} ran the command"
        value = result["settings"] if isinstance(result, dict) else None
        assert not callable(value) or isinstance(value, (np.dtype, type)), value

    # The same call inside a real checkpoint archive, through the project's loader.
    writer = torch._C.PyTorchFileWriter(str(path))
    data = _raw_reduce(module, name, attempts[0])
    writer.write_record("data.pkl", data, len(data))
    writer.write_record("version", b"3\n", 2)
    writer.write_end_of_file()
    del writer
    with pytest.raises(CheckpointError) as err:  # never a usable checkpoint: one line, nothing run
        read_state_dict(path)
    assert "\n" not in str(err.value)
    assert not marker.exists()


def _official_trainer_modules(monkeypatch: pytest.MonkeyPatch) -> dict[str, type]:
    """Classes under the names the official training code pickles (lib.train.admin.*)."""

    class Settings:
        def __init__(self) -> None:
            self.env = EnvironmentSettings()
            self.use_gpu = True
            self.device = torch.device("cpu")
            self.search_area_factor = {"template": 2.0, "search": 4.0}

    class EnvironmentSettings:
        def __init__(self) -> None:
            self.workspace_dir = "/data/focustrack"

    class AverageMeter:
        def __init__(self) -> None:
            self.val, self.avg, self.sum, self.count, self.history = np.float64(0.25), 0.25, 1.0, 4, [0.3]

    class StatValue:
        def __init__(self) -> None:
            self.val, self.history = 1e-4, [1e-4]

    classes = {"lib.train.admin.settings": Settings, "lib.train.admin.local": EnvironmentSettings,
               "lib.train.admin.stats.a": AverageMeter, "lib.train.admin.stats": StatValue}
    for name in ("lib", "lib.train", "lib.train.admin"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    for module_name, cls in classes.items():
        module_name = module_name.removesuffix(".a")
        module = sys.modules.get(module_name) or types.ModuleType(module_name)
        cls.__module__, cls.__qualname__ = module_name, cls.__name__
        setattr(module, cls.__name__, cls)
        monkeypatch.setitem(sys.modules, module_name, module)
    return {cls.__name__: cls for cls in classes.values()}


def test_official_training_checkpoint_layout_loads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The fields base_trainer.save_checkpoint writes: settings, stats, optimizer, numpy scalars."""
    classes = _official_trainer_modules(monkeypatch)
    model = build_model(get_preset("micro"), seed=31)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    stats = collections.OrderedDict(train=collections.OrderedDict(
        {"Loss/total": classes["AverageMeter"](), "LearningRate/group0": classes["StatValue"]()}))
    state = {"epoch": 10, "actor_type": "FocusTrackActor", "net_type": "FocusTrack", "net": model.state_dict(),
             "net_info": None, "constructor": None, "optimizer": optimizer.state_dict(), "stats": stats,
             "settings": classes["Settings"](), "best_iou": np.float64(0.5)}
    path = tmp_path / "FocusTrack_ep0010.pth.tar"
    torch.save(state, path)
    for name in [n for n in sys.modules if n == "lib" or n.startswith("lib.")]:
        monkeypatch.delitem(sys.modules, name)

    target = build_model(get_preset("micro"), seed=32)
    load_into(target, path)
    assert all(torch.equal(v, target.state_dict()[k]) for k, v in model.state_dict().items())


def test_a_training_record_with_torchs_version_object_loads(tmp_path: Path) -> None:
    """ftedge.train's final checkpoints carried torch.__version__ (a TorchVersion) in their
    record; export refused them as unsafe. Such files load (new records hold a plain str)."""
    from ftedge.model.checkpoint import save_checkpoint

    model = build_model(get_preset("micro"), seed=33)
    path = tmp_path / "final.pt"
    save_checkpoint(model, path, training={"torch": torch.__version__, "steps": 3})
    target = build_model(get_preset("micro"), seed=34)
    load_into(target, path)
    assert all(torch.equal(v, target.state_dict()[k]) for k, v in model.state_dict().items())


def test_train_resume_refuses_a_hostile_checkpoint_and_runs_nothing(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """--resume reads ckpt_last.pth.tar from the output folder, which may have been copied in."""
    from ftedge.train.cli import main as train_main

    marker = tmp_path / "ran_on_resume"
    out = tmp_path / "run"
    out.mkdir()
    torch.save({"net": {"w": torch.zeros(2)}, "preset": "micro", "epoch": 1,
                "args": _Call(os.system, _touch_command(marker))}, out / "ckpt_last.pth.tar")
    assert train_main(["--preset", "micro", "--steps", "1", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refused" in err[0] and "ckpt_last.pth.tar" in err[0], err
    assert not marker.exists(), "the payload ran while the training checkpoint was read"


def test_train_resume_still_reads_the_previous_trainers_path_arguments(tmp_path: Path) -> None:
    from ftedge.train.records import load_state

    path = tmp_path / "ckpt_last.pth.tar"
    torch.save({"net": {"w": torch.zeros(2)}, "args": {"init": Path("models/x.pt")}}, path)
    assert load_state(path)["args"]["init"] == Path("models/x.pt")
