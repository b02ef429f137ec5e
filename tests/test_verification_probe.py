"""The verification probe: its rates, and that every model verifies the same crops."""

from __future__ import annotations

import json
from pathlib import Path

from ftedge.studies.verification_probe import Tally, main


def test_found_needs_the_peak_and_an_overlapping_box_and_false_passes_count_peaks() -> None:
    tally = Tally()
    tally.on_drone[0.0] = [(0.6, True), (0.6, False), (0.3, True), (0.1, False)]
    tally.away = [0.55, 0.45, 0.2, 0.1]
    assert tally.found(0.0, 0.5) == 25.0  # the 0.6 off the drone is not found
    assert tally.found(0.0, 0.3) == 50.0
    assert tally.false_pass(0.5) == 25.0 and tally.false_pass(0.4) == 50.0
    assert Tally().found(0.0, 0.5) == 0.0  # no frames: nothing found, no division by zero


def test_two_models_verify_the_same_crops(micro_export: Path, tmp_path: Path) -> None:
    rc = main(["--split", "demo", "--limit", "1", "--model", str(micro_export), "--model", str(micro_export),
               "--threads", "1", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "verification_probe.json").read_text())
    first, second = data["models"]
    assert first["thresholds"] == second["thresholds"] and first["away_verifications"] == second["away_verifications"]
    assert [t["threshold"] for t in first["thresholds"]] == [0.2, 0.3, 0.4, 0.5]
    assert (tmp_path / "verification_probe.md").read_text().startswith("Verification probe, demo")


def test_a_missing_model_is_one_line(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["--model", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("verification_probe:") and "\n" not in err


def test_factors_verify_the_same_frames_at_their_own_crop(micro_export: Path, tmp_path: Path) -> None:
    rc = main(["--split", "demo", "--limit", "1", "--model", str(micro_export), "--factor", "6", "--factor", "8",
               "--threads", "1", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "verification_probe.json").read_text())
    six, eight = data["models"]
    assert (six["factor"], eight["factor"]) == (6.0, 8.0)
    assert six["away_verifications"] == eight["away_verifications"]  # the same centres
    assert "| 8 | 0.5 |" in (tmp_path / "verification_probe.md").read_text()
    assert main(["--split", "demo", "--limit", "1", "--model", str(micro_export), "--factor", "0",
                 "--out", str(tmp_path / "bad")]) == 2
