"""The re-detection ceiling study: its oracles read the labels as they say, and the command runs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from ftedge.datasets import Sequence
from ftedge.manifest import load_manifest
from ftedge.studies.redetect_ceiling import AcceptOracle, Jumps, ModeRun, main, setting, track
from ftedge.tracker.core import TrackerConfig
from ftedge.tracker.redetect import RedetectConfig
from redetect_fixtures import SeeingBackend, noisy_frame, put_blob, tracker_for

START, MOVED = [57.0, 57.0, 6.0, 6.0], [227.0, 167.0, 6.0, 6.0]


def frames_with_a_jump(moved_frames: int) -> list[np.ndarray]:
    start = noisy_frame()
    put_blob(start, 60, 60, +80)
    moved = noisy_frame(seed=4)
    put_blob(moved, 230, 170, +80)  # far outside any SRA crop around the old box
    return [start] + [moved] * moved_frames


def sequence(frames: list[np.ndarray], exist: list[int], boxes: list[list[float]]) -> Sequence:
    return Sequence("crafted", exist, boxes, lambda: iter(frames), ["FM"])


def test_the_accept_oracle_passes_exactly_the_verifications_on_the_label(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    oracle = AcceptOracle(SeeingBackend(manifest), TrackerConfig.from_manifest(manifest),
                          RedetectConfig(enabled=True))
    frames = frames_with_a_jump(1)
    oracle.initialize(frames[0], START)
    grey = oracle._grey8(frames[1])
    centre = (230.5, 170.5)
    oracle.label = MOVED
    assert oracle.verify(grey, centre, "peak").passed
    oracle.label = None  # the drone absent: even a verification the network likes fails
    seen = oracle.verify(grey, centre, "peak")
    assert not seen.passed and seen.peak > 0.9
    oracle.label = [20.0, 200.0, 6.0, 6.0]  # elsewhere
    assert not oracle.verify(grey, centre, "peak").passed
    oracle.label = [20.0, 200.0, 6.0, 6.0]
    assert not oracle.verify(grey, (100.5, 100.5), "cell").passed  # nothing seen, nothing on the label


def test_the_jump_oracle_puts_the_box_on_the_label_once_scanning(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    seq = sequence(frames_with_a_jump(5), [1] * 6, [START] + [MOVED] * 5)
    run = ModeRun("jump-oracle")
    # the stand-in does not see the moved blob from the old box: lost on frames 2 and 3, then the label
    track(tracker_for(manifest, atm=True, peaks=0, coverage=1, per_frame=1, accept_peak=1.0), "jump-oracle", seq, run)
    assert (run.jumps.on, run.jumps.absent, run.jumps.off) == (1, 0, 0)
    held = ModeRun("on")
    track(tracker_for(manifest, atm=True, peaks=0, coverage=1, per_frame=1, accept_peak=1.0), "on", seq, held)
    assert held.jumps.on == 0 and run.scores[0].auc > held.scores[0].auc  # the same tracker left on its own


def test_jumps_off_the_drone_are_scored_against_the_distractors() -> None:
    jumps, bird = Jumps(), [100.0, 40.0, 6.0, 4.0]
    jumps.count([101.0, 41.0, 5.0, 5.0], [10.0, 10.0, 5.0, 5.0], [bird])  # drone elsewhere, on the bird
    jumps.count([101.0, 41.0, 5.0, 5.0], None, [bird])  # drone absent, on the bird
    jumps.count([60.0, 60.0, 5.0, 5.0], None, [bird])  # absent, on nothing known
    jumps.count([101.0, 41.0, 5.0, 5.0], [100.0, 40.0, 5.0, 5.0], [bird])  # on the drone beside a bird
    assert (jumps.on, jumps.absent, jumps.off, jumps.distractor) == (1, 2, 1, 2)


def test_the_command_reports_every_mode(micro_export: Path, tmp_path: Path) -> None:
    rc = main(["--split", "demo", "--limit", "1", "--model", str(micro_export), "--threads", "1",
               "--set", "per_frame=1", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "redetect_ceiling.json").read_text())
    modes = {m["mode"]: m for m in data["modes"]}
    assert list(modes) == ["off", "on", "accept-oracle", "jump-oracle"] and data["redetect"] == {"per_frame": 1}
    assert sum(modes["off"]["jumps"].values()) == 0
    oracle = modes["accept-oracle"]["jumps"]
    assert oracle["absent"] == 0 and oracle["off"] == 0  # it accepts only what overlaps the label
    text = (tmp_path / "redetect_ceiling.md").read_text()
    assert text.startswith("Re-detection ceiling, demo")
    off_row = next(line for line in text.splitlines() if line.startswith("| off |"))
    assert off_row.split(" | ")[1] == f"{modes['off']['AUC']:.1f}"  # the JSON in the table's percent
    assert 0 <= modes["off"]["AUC"] <= 100 and 0 <= modes["off"]["SA"] <= 100


def test_a_bad_setting_or_model_is_one_line(micro_export: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    for argv, names in ((["--model", str(tmp_path / "nope")], "nope"),
                        (["--model", str(micro_export), "--set", "factor=0"], "factor 0")):
        assert main([*argv, "--split", "demo", "--limit", "1", "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("redetect_ceiling:") and names in err and "\n" not in err
    assert not (tmp_path / "out").exists()  # nothing written


def test_set_parses_each_key_as_its_kind() -> None:
    assert setting("factor=8") == ("factor", 8.0) and setting("trigger=3") == ("trigger", 3)
    for text, says in (("trigger=2.5", "takes a whole number"), ("factor=wide", "takes a number"),
                       ("enabled=1", "one of the redetect keys"), ("factor", "KEY=VALUE")):
        with pytest.raises(argparse.ArgumentTypeError, match=says):
            setting(text)
