"""What a new user tripped over (issue 32, items 12, 13, 14, 18, 19): outputs named after their
input and never replacing a shipped file without --force, progress lines in logs, --minutes as
wall time, exports without the verification references, render without GIFs, and --jobs N
giving exactly the results of --jobs 1."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from ftedge.export.cli import DEFAULT_CHECKPOINT, checkpoint_name, default_out
from ftedge.model.checkpoint import save_checkpoint
from ftedge.model.focustrack import build_model
from ftedge.model.presets import get_preset
from ftedge.progress import LineProgress
from ftedge.tracked import dataset_name, is_tracked
from ftedge.train.loop import WallBudget
from train_fixtures import TINY, write_tiny_dataset

REPO = Path(__file__).resolve().parents[1]


def command(*argv: str, cwd: Path = REPO, **env: str) -> subprocess.CompletedProcess[str]:
    """A command as a user runs it with its output going to a file (no terminal)."""
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "PYTHONWARNINGS": "ignore", **env})


def result_files(folder: Path) -> dict[str, bytes]:
    """A results folder's files, less the per-frame timings (seconds differ from run to run)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.endswith("_time.txt")}


@pytest.fixture(scope="module")
def tiny_val(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two short sequences in the AntiUAV410 layout, in a folder named like a split (…/val)."""
    return write_tiny_dataset(tmp_path_factory.mktemp("AntiUAV-tiny") / "val", sequences=2, length=24)


@pytest.fixture(scope="module")
def micro_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ckpt") / "micro_finetuned.pth.tar"
    save_checkpoint(build_model(get_preset("micro"), seed=5), path)
    return path


# --- item 12: outputs named after their input; shipped files need --force -------------------

def test_names_follow_the_input() -> None:
    assert dataset_name(Path("/data/AntiUAV410/val")) == "AntiUAV410-val"
    assert dataset_name(Path("/data/my flights")) == "my_flights"
    assert checkpoint_name(Path("FocusTrack_ep0010.pth.tar")) == "FocusTrack_ep0010"
    assert default_out("vitn", None) == Path("artifacts/vitn")
    assert default_out("vitn", DEFAULT_CHECKPOINT) == Path("artifacts/vitn")
    assert default_out("vitb", Path("/x/FocusTrack_ep0010.pth.tar")) == Path("artifacts/vitb-FocusTrack_ep0010")
    assert is_tracked(DEFAULT_CHECKPOINT), "the default model is shipped in the repository"


def test_export_of_another_checkpoint_keeps_the_default_export(micro_ckpt: Path) -> None:
    printed = command(sys.executable, "-m", "ftedge.export", "--ckpt", str(micro_ckpt), "--print-out")
    assert printed.returncode == 0 and printed.stdout.strip() == "artifacts/micro-micro_finetuned"
    default = command(sys.executable, "-m", "ftedge.export", "--print-out")
    assert default.stdout.strip() == "artifacts/vitn"
    # make's export, calib and quantize steps use that same folder (and a calibration set of its own)
    plan = command("make", "-n", "--no-print-directory", "quantize", f"CKPT={micro_ckpt}")
    assert plan.returncode == 0, plan.stderr
    lines = [line for line in plan.stdout.splitlines() if "-m ftedge." in line]
    assert any("-m ftedge.export" in line and "--out artifacts/micro-micro_finetuned" in line for line in lines)
    assert any("-m ftedge.calib.collect --model artifacts/micro-micro_finetuned "
               "--out calib/sets/micro-micro_finetuned-val" in line for line in lines)
    assert any("-m ftedge.quantize --model artifacts/micro-micro_finetuned" in line for line in lines)
    assert not any("artifacts/vitn" in line for line in lines)


def test_make_default_pipeline_keeps_its_paths() -> None:
    plan = command("make", "-n", "--no-print-directory", "-B", "quantize")
    assert plan.returncode == 0, plan.stderr
    assert "-m ftedge.calib.collect --model artifacts/vitn --out calib/sets/vitn-val" in plan.stdout
    assert "-m ftedge.quantize --model artifacts/vitn --calib calib/sets/vitn-val" in plan.stdout


def test_calibration_on_a_real_split_is_not_named_like_the_synthetic_one(micro_export: Path, tiny_val: Path,
                                                                          tmp_path: Path) -> None:
    done = command(sys.executable, "-m", "ftedge.calib.collect", "--model", str(micro_export), "--data", str(tiny_val),
                   "--count", "8", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "calib/sets/micro-AntiUAV-tiny0-val/samples.npz").is_file()
    assert not (tmp_path / "calib/sets/micro-val").exists()


def test_training_on_data_is_named_after_it_and_a_shipped_model_needs_force(tiny_val: Path, tmp_path: Path) -> None:
    """In a repository that ships models/micro_synthetic.pt: training refuses to replace it before
    it starts, --data runs are named after the data, and --force replaces the shipped file."""
    repo = tmp_path / "clone"
    shipped = repo / "models" / "micro_synthetic.pt"
    shipped.parent.mkdir(parents=True)
    shipped.write_bytes(b"the shipped model")
    git = ["git", "-C", str(repo), "-c", "user.email=t@example.invalid", "-c", "user.name=t"]
    for step in (["init", "-q"], ["add", "models/micro_synthetic.pt"], ["commit", "-q", "-m", "ship"]):
        subprocess.run(git + step, check=True, capture_output=True)
    quick = [*TINY, "--steps", "1", "--val-minutes", "-1", "--save-minutes", "100"]

    refused = command(sys.executable, "-m", "ftedge.train", *quick, cwd=repo)
    assert refused.returncode == 2
    [line] = refused.stderr.strip().splitlines()
    assert "models/micro_synthetic.pt" in line and "--force" in line and "tracked" in line
    assert shipped.read_bytes() == b"the shipped model" and not (repo / "artifacts").exists()

    with_data = command(sys.executable, "-m", "ftedge.train", *quick, "--data", str(tiny_val), cwd=repo,
                        FTEDGE_PROGRESS_SECONDS="0.05")
    assert with_data.returncode == 0, with_data.stderr
    name = "micro_AntiUAV-tiny0-val"  # the fixture's folder: <tmp>/AntiUAV-tiny0/val
    assert (repo / "models" / f"{name}.pt").is_file() and (repo / "artifacts/train" / name / "ckpt_last.pth.tar").is_file()
    assert shipped.read_bytes() == b"the shipped model"
    # item 13: off a terminal the bar is plain lines (no carriage returns), start and end at least
    progress = [line for line in with_data.stderr.splitlines() if line.startswith("train micro phase joint:")]
    assert progress and progress[-1].endswith("(done)") and "step=1," in progress[-1]
    assert "\r" not in with_data.stderr

    forced = command(sys.executable, "-m", "ftedge.train", *quick, "--force", cwd=repo)
    assert forced.returncode == 0, forced.stderr
    assert torch.load(shipped, weights_only=False)["preset"] == "micro"


# --- item 13: progress lines off a terminal ---------------------------------------------------

def test_line_progress_reports_while_one_call_blocks() -> None:
    """A five-minute export step is one call: the timer still prints while it runs."""
    stream = io.StringIO()
    release = threading.Event()
    with LineProgress(total=5, desc="export vitb", unit="step", interval=0.02, stream=stream) as bar:
        bar.set_postfix_str("exporting sra")
        deadline = time.monotonic() + 120  # generous: a loaded machine may run the timer late
        while stream.getvalue().count("\n") < 3 and time.monotonic() < deadline:
            release.wait(0.01)  # the main thread "blocked" in a long step, not updating the bar
        bar.update(5)
    lines = stream.getvalue().splitlines()
    assert len(lines) >= 4 and all(line.startswith("export vitb: 0/5 step (0 %)") for line in lines[:3])
    assert all(line.endswith("[exporting sra]") for line in lines[:3])  # the timer's, while blocked
    assert lines[-1].startswith("export vitb: 5/5 step (100 %)") and lines[-1].endswith("(done)")
    assert "\r" not in stream.getvalue()


def test_a_step_that_fails_before_its_first_unit_prints_no_progress() -> None:
    stream = io.StringIO()
    with pytest.raises(ValueError), LineProgress(total=5, desc="track", unit="frame", interval=1000, stream=stream):
        raise ValueError("bad input")  # the command's one line is all the user sees
    assert stream.getvalue() == ""


def test_tracking_into_a_log_prints_progress_lines(micro_export: Path, tiny_val: Path, tmp_path: Path) -> None:
    done = command(sys.executable, "-m", "ftedge.eval.track", "--model", str(micro_export), "--data", str(tiny_val),
                   "--out", str(tmp_path / "t"))
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("track t:")]
    assert lines[0].startswith("track t: 1/46 frame (2 %)") and lines[0].endswith("(started)")
    assert "46/46 frame (100 %)" in lines[-1] and "\r" not in done.stderr


# --- item 14: --minutes is wall time ----------------------------------------------------------

def test_wall_budget_keeps_the_closing_validation() -> None:
    clock = WallBudget(120.0)
    assert not clock.over(119.0)  # nothing kept: the budget alone
    clock.keep_for_validation(80.0)  # the probe (then each measured validation) says 80 s
    assert clock.reserve == pytest.approx(80.0 * WallBudget.MARGIN)
    assert clock.over(120.0 - clock.reserve) and not clock.over(120.0 - clock.reserve - 1.0)
    assert clock.training_seconds == pytest.approx(120.0 - clock.reserve)


def test_a_budget_the_validation_fills_says_so_and_trains_one_step(tiny_val: Path, tmp_path: Path) -> None:
    """--minutes 0.001 (60 ms) cannot hold the closing validation: the run says what to change."""
    final = tmp_path / "final.pt"
    done = command(sys.executable, "-m", "ftedge.train", *TINY, "--minutes", "0.001", "--val-data", str(tiny_val),
                   "--val-minutes", "0", "--out", str(tmp_path / "run"), "--final", str(final))
    assert done.returncode == 0, done.stderr
    assert "closing validation" in done.stderr and "--val-sequences" in done.stderr and "training 1 step" in done.stderr
    record = torch.load(final, weights_only=False)["training"]
    assert record["steps"] == 1 and len(record["val_history"]) == 1
    assert "--minutes 0.001: wall time; about" in done.stdout


# --- item 18: exports without the verification references, render without GIFs ---------------

def test_export_without_references_tracks_and_says_what_it_lacks(tmp_path: Path) -> None:
    out = tmp_path / "lean"
    done = command(sys.executable, "-m", "ftedge.export", "--preset", "micro", "--out", str(out), "--no-reference")
    assert done.returncode == 0, done.stderr
    assert "split score_map vs monolithic" in done.stdout  # verified with the references before dropping them
    progress = [line for line in done.stderr.splitlines() if line.startswith("export micro:")]  # item 13
    assert progress[0].startswith("export micro: 1/5 step") and progress[-1].endswith("(done)")
    assert sorted(p.name for p in out.iterdir()) == ["atm.fp32.onnx", "manifest.json", "sra.fp32.onnx", "verify.json"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["graphs"]) == {"sra", "atm"} and manifest["model"]["source"]["weights_file"] is None
    tracked = command(sys.executable, "-m", "ftedge.eval.track", "--model", str(out), "--split", "demo", "--limit", "1",
                      "--out", str(tmp_path / "t"))
    assert tracked.returncode == 0, tracked.stderr
    torch_backend = command(sys.executable, "-m", "ftedge.eval.track", "--model", str(out), "--split", "demo",
                            "--limit", "1", "--backend", "torch", "--out", str(tmp_path / "t2"))
    assert torch_backend.returncode == 2
    [line] = torch_backend.stderr.strip().splitlines()  # no progress line: it failed before its first frame
    assert line.startswith("ftedge.eval.track: ") and "--no-reference" in line and "weights.pt" in line


def test_render_no_gif(micro_export: Path, tiny_val: Path, tmp_path: Path) -> None:
    from ftedge.eval.render import main as render_main
    from ftedge.eval.track import main as track_main

    assert track_main(["--model", str(micro_export), "--data", str(tiny_val), "--out", str(tmp_path / "r")]) == 0
    assert render_main([str(tmp_path / "r"), "--data", str(tiny_val), "--no-gif", "--out", str(tmp_path / "a")]) == 0
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["overview.png", "tiny_0_sheet.png", "tiny_1_sheet.png"]
    assert render_main([str(tmp_path / "r"), "--data", str(tiny_val), "--out", str(tmp_path / "b")]) == 0
    assert (tmp_path / "b" / "tiny_0.gif").is_file()


# --- item 19: --jobs N gives the results of --jobs 1 -------------------------------------------

def test_track_jobs_2_writes_what_jobs_1_writes(micro_export: Path, tiny_val: Path, tmp_path: Path) -> None:
    from ftedge.datasets import load_sequences
    from ftedge.eval.track import main as track_main, run_tracking

    base = ["--model", str(micro_export), "--data", str(tiny_val), "--threads", "2"]
    assert track_main([*base, "--jobs", "1", "--out", str(tmp_path / "j1")]) == 0
    assert track_main([*base, "--jobs", "2", "--out", str(tmp_path / "j2")]) == 0
    one, two = result_files(tmp_path / "j1"), result_files(tmp_path / "j2")
    assert len(one) == 6 and one == two  # 2 sequences x (.txt, .json, _frames.csv)
    # and what one tracker over both sequences in one process (ftedge.eval.track.run_tracking) writes
    run_tracking(micro_export, load_sequences(tiny_val, None, None), tmp_path / "single")
    assert result_files(tmp_path / "single") == one


def test_int8_accuracy_and_ablation_jobs_2_match_jobs_1(micro_int8_export: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from ftedge.eval import jobs as jobs_module
    from ftedge.studies import ablation, int8_accuracy

    still_pending: list[int] = []  # tasks left each time the pool hands back finished ones

    def watched_wait(futures, **kwargs):  # type: ignore[no-untyped-def]
        finished, pending = real_wait(futures, **kwargs)
        still_pending.append(len(pending))
        return finished, pending

    real_wait = jobs_module.wait
    monkeypatch.setattr(jobs_module, "wait", watched_wait)
    args = ["--model", str(micro_int8_export), "--split", "val", "--limit", "2", "--frames", "12", "--replicas", "2"]
    reports = []
    for jobs in ("1", "2"):
        out = tmp_path / f"int8-{jobs}"
        assert int8_accuracy.main([*args, "--jobs", jobs, "--out", str(out)]) == 0
        reports.append(json.loads((out / "report.json").read_text()))
        for sub in ("fp32/replica0", "fp32/replica1", "int8/replica0", "int8/replica1"):
            assert result_files(out / sub) == result_files(tmp_path / "int8-1" / sub), sub
    assert reports[0] == reports[1]
    # 8 tasks on 2 workers: the bar moves as each finishes, not once when all are done
    assert still_pending and still_pending[0] >= 4, still_pending

    configs = ["--model", str(micro_int8_export), "--split", "val", "--limit", "1", "--configs", "fixed_factor_6",
               "sra_atm", "--fps-sequences", "0"]
    for jobs in ("1", "2"):
        assert ablation.main([*configs, "--jobs", jobs, "--out", str(tmp_path / f"abl-{jobs}")]) == 0
    for name in ("fixed_factor_6", "sra_atm"):
        assert result_files(tmp_path / "abl-1" / name) == result_files(tmp_path / "abl-2" / name), name
    first, second = (json.loads((tmp_path / f"abl-{j}" / "report.json").read_text())["configurations"] for j in "12")
    assert first == second
