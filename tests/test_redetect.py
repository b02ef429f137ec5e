"""Re-detection in the reference tracker: the full-frame proposals on crafted frames, the coverage
grid, the settings' checks, and the scan state machine driven by a backend that answers only
where a target really is."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftedge.manifest import load_manifest
from ftedge.tracker.proposals import propose
from ftedge.tracker.redetect import RedetectConfig, coverage_cells
from redetect_fixtures import noisy_frame, put_blob, tracker_for


def test_proposals_find_a_hot_and_a_cold_target_with_their_polarity() -> None:
    frame = noisy_frame()
    put_blob(frame, 60, 50, +60)
    put_blob(frame, 250, 180, -50)
    found = propose(frame, 5)
    assert len(found) >= 2
    top = {(p.x, p.y): p.hot for p in found[:2]}
    assert any(abs(x - 60) <= 1 and abs(y - 50) <= 1 and hot for (x, y), hot in top.items())
    assert any(abs(x - 250) <= 1 and abs(y - 180) <= 1 and not hot for (x, y), hot in top.items())
    assert found[0].score >= found[1].score


def test_a_faint_target_in_flat_sky_outranks_a_bright_one_in_clutter() -> None:
    frame = noisy_frame(seed=1)
    frame[:, 160:] = noisy_frame(seed=2, shape=(240, 160), sigma=25.0)  # busy ground on the right
    put_blob(frame, 60, 120, +30)  # faint, flat sky
    put_blob(frame, 240, 120, +60)  # brighter, in the clutter
    assert abs(propose(frame, 3)[0].x - 60) <= 1


def test_near_peaks_come_first_and_no_target_gives_no_proposal() -> None:
    frame = noisy_frame()
    put_blob(frame, 60, 50, +80)
    put_blob(frame, 250, 180, +30)
    assert abs(propose(frame, 2)[0].x - 60) <= 1
    near = propose(frame, 2, near=(250.5, 180.5), radius=20)
    assert abs(near[0].x - 250) <= 1 and abs(near[1].x - 60) <= 1
    assert propose(noisy_frame(seed=3), 10) == []  # 2-level noise never reaches 8 grey levels


def test_proposals_refuse_a_bad_window_and_frame() -> None:
    with pytest.raises(ValueError, match=r"top-hat window 14 must be an odd number.*redetect.tophat"):
        propose(noisy_frame(), 3, window=14)
    with pytest.raises(ValueError, match="2-D uint8 frame"):
        propose(np.zeros((10, 10), np.uint16), 3)


def test_coverage_grid_starts_at_the_trusted_box_and_stays_in_the_frame() -> None:
    cells = coverage_cells(320, 240, 40, (100.0, 100.0), 1.0)
    assert cells[0] == (100.0, 100.0)
    assert len(cells) == 25 and len(set(cells)) == 25  # offsets -2..2 half sides, all inside
    assert {abs(x - 100) for x, _ in cells} == {0, 20, 40}
    distances = [(x - 100) ** 2 + (y - 100) ** 2 for x, y in cells]
    assert distances == sorted(distances)
    edge = coverage_cells(320, 240, 40, (5.0, 5.0), 1.0)
    assert all(0 <= x < 320 and 0 <= y < 240 for x, y in edge) and len(edge) == 9


@pytest.mark.parametrize("setting, message", [
    ({"trigger": 0}, "trigger 0 must be at least 1"), ({"per_frame": -1}, "per_frame -1"),
    ({"peaks": 0, "coverage": 0}, "must visit at least one candidate"), ({"tophat": 4}, "top-hat window 4"),
    ({"factor": 0}, "factor 0 must be above 0"), ({"accept_peak": 1.5}, "within 0..1"),
    ({"size_ratio": 0.5}, "size_ratio 0.5"), ({"confirm": 0}, "confirm 0"), ({"radius": -1}, "radius -1"),
])
def test_bad_settings_are_refused_with_one_line(setting: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message) as err:
        RedetectConfig(**setting)
    assert "\n" not in str(err.value)


def test_manifest_section_and_its_absence(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    assert manifest["redetect"]["enabled"] is False  # off until the C runtime has it
    on = {**manifest, "redetect": {**manifest["redetect"], "enabled": True}}
    assert RedetectConfig.from_manifest(on) == RedetectConfig(enabled=True)  # the section holds the defaults
    assert RedetectConfig.from_manifest(on, trigger=7).trigger == 7
    older = {k: v for k, v in manifest.items() if k != "redetect"}
    assert RedetectConfig.from_manifest(older) == RedetectConfig()  # older exports: off
    assert not RedetectConfig().enabled


def test_scan_finds_the_target_elsewhere_and_tracking_resumes(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    tracker = tracker_for(manifest)
    start = noisy_frame()
    put_blob(start, 60, 60, +80)
    tracker.initialize(start, [57.0, 57.0, 6.0, 6.0])
    moved = noisy_frame(seed=4)
    put_blob(moved, 230, 170, +80)  # far outside any SRA crop around the old box
    results = [tracker.track(moved, use_atm=False) for _ in range(4)]
    assert results[0].absent and not results[0].scan and results[1].scan  # trigger 2
    accepted = [i for i, r in enumerate(results) if r.reacquired]
    assert accepted == [1] and not results[1].absent and 1 <= results[1].verified <= 2
    cx, cy = (results[accepted[0]].box[0] + 3, results[accepted[0]].box[1] + 3)
    assert abs(cx - 230.5) < 3 and abs(cy - 170.5) < 3
    after = results[accepted[0] + 1:]
    assert all(not r.absent and not r.scan for r in after)  # tracking from the re-acquired box
    assert tracker.rd.accepted == 1 and tracker.rd.scans >= 1


def test_no_target_gives_no_jump_and_a_scan_visits_peaks_then_cells(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    tracker = tracker_for(manifest, peaks=3, coverage=2, per_frame=1)
    start = noisy_frame()
    put_blob(start, 60, 60, +80)
    tracker.initialize(start, [57.0, 57.0, 6.0, 6.0])
    empty = noisy_frame(seed=5)
    for dx, dy in ((100, 40), (200, 150), (280, 60)):  # faint blobs the stand-in does not "see"
        put_blob(empty, dx, dy, +25)
    results, kinds = [], []
    for _ in range(12):
        results.append(tracker.track(empty, use_atm=False))
        kinds += [v.kind for v in tracker.verifications]
    assert not any(r.reacquired for r in results) and all(r.absent for r in results)
    # frame 1 waits (trigger 2); then 3 detector ranks, 2 cells, and again: 11 verifications, 3 scans
    assert kinds == ["peak"] * 3 + ["cell"] * 2 + ["peak"] * 3 + ["cell"] * 2 + ["peak"]
    assert tracker.rd.scans == 3


def test_confirmation_needs_a_second_frame(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    tracker = tracker_for(manifest, confirm=2, per_frame=1, peaks=1, coverage=0)
    start = noisy_frame()
    put_blob(start, 60, 60, +80)
    tracker.initialize(start, [57.0, 57.0, 6.0, 6.0])
    moved = noisy_frame(seed=4)
    put_blob(moved, 230, 170, +80)
    results = [tracker.track(moved, use_atm=False) for _ in range(4)]
    # frame 2 is the first scan frame: its pass is pending; frame 3 confirms it
    assert [r.reacquired for r in results] == [False, False, True, False]
    assert [r.verified for r in results] == [0, 1, 1, 0]
