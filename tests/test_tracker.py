"""The reference tracker: official crop arithmetic, decoding, SRA logic, and back-end agreement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftedge.datasets import synthetic_sequence
from ftedge.eval.evaluate import labels_for, run as evaluate_run
from ftedge.eval.track import run_tracking, track_sequence
from ftedge.manifest import load_manifest
from ftedge.synth.sequence import SequenceSpec
from ftedge.tracker.backends import OnnxBackend, TorchBackend
from ftedge.tracker.core import ReferenceTracker, TrackerConfig
from ftedge.tracker.crop import crop_window, sample_target
from ftedge.tracker.decode import clip_box, decode_box, hann_window, map_box_back


def test_crop_window_rounds_half_to_even() -> None:
    # centre 108, side 32: 108 - 16 = 92 exactly; centre 108.5 -> 92.5 -> round() = 92 (even)
    assert crop_window([100.0, 100.0, 16.0, 16.0], 2.0) == (92, 92, 32)
    assert crop_window([100.5, 100.5, 16.0, 16.0], 2.0) == (92, 92, 32)
    assert crop_window([101.5, 100.0, 16.0, 16.0], 2.0) == (94, 92, 32)
    # ceil(6 * sqrt(15)) = 24; 1.5 - 12 = -10.5 and 2.5 - 12 = -9.5 both round to -10
    assert crop_window([0.0, 0.0, 3.0, 5.0], 6.0) == (-10, -10, 24)


def test_crop_content_and_zero_padding() -> None:
    frame = (np.arange(200 * 200) % 251).astype(np.uint8).reshape(200, 200)
    crop, factor = sample_target(frame, [100.0, 100.0, 16.0, 16.0], 2.0, 32)
    assert factor == 1.0 and np.array_equal(crop, frame[92:124, 92:124])
    # Reaching the right edge exactly: the official arithmetic drops the last column and pads it.
    crop, _ = sample_target(frame, [176.0, 100.0, 16.0, 16.0], 2.0, 32)  # x1 = 168, x2 = 200
    assert np.array_equal(crop[:, :31], frame[92:124, 168:199]) and not crop[:, 31].any()
    crop, _ = sample_target(frame, [-8.0, -8.0, 16.0, 16.0], 2.0, 32)  # x1 = y1 = -16
    assert not crop[:16].any() and not crop[:, :16].any() and np.array_equal(crop[16:, 16:], frame[:16, :16])


def test_hann_window() -> None:
    w = hann_window(16)
    k = np.arange(1, 17)
    one_d = 0.5 * (1 - np.cos(2 * np.pi * k / 17))
    np.testing.assert_allclose(w, np.outer(one_d, one_d), rtol=1e-6)
    assert w[7, 7] == w[8, 8] == w.max() and np.allclose(w, w.T) and np.allclose(w, w[::-1, ::-1])


def test_decode_map_back_and_clip() -> None:
    response = np.zeros((16, 16), np.float32)
    response[3, 5] = 1.0
    size = np.zeros((2, 16, 16), np.float32)
    offset = np.zeros((2, 16, 16), np.float32)
    size[:, 3, 5] = (0.25, 0.125)
    offset[:, 3, 5] = (0.5, 0.25)
    box = decode_box(response, size, offset)
    assert box == pytest.approx([5.5 / 16, 3.25 / 16, 0.25, 0.125])
    # search crop 256 px of a 512 px square (resize factor 0.5) centred on the previous box
    frame_box = map_box_back(box, [100.0, 100.0, 20.0, 20.0], 256, 0.5)
    assert frame_box == pytest.approx([110 - 256 + 176 - 64, 110 - 256 + 104 - 32, 128, 64])
    assert clip_box([-5.0, 630.0, 3.0, 40.0], 512, 640, 10) == [0, 502, 10, 10]


class ScriptedBackend:
    """Plays back presence logits and peak scores, to drive the SRA state machine."""

    name = "scripted"

    def __init__(self, manifest: dict, script: list[tuple[float, float]]) -> None:
        # SRA's state machine alone: re-detection's extra graph runs (tests/test_redetect.py) are off.
        self.manifest = {k: v for k, v in manifest.items() if k != "redetect"}
        self.script = iter(script)

    def set_template(self, template: np.ndarray) -> None:
        assert template.shape == (1, 1, 128, 128)

    def run_sra(self, search: np.ndarray) -> dict[str, np.ndarray]:
        assert search.shape == (1, 1, 256, 256)
        presence, peak = next(self.script)
        logits = np.full((1, 1, 16, 16), -9.0, np.float32)
        logits[0, 0, 8, 8] = np.log(peak / (1 - peak))
        p = np.log(presence / (1 - presence))
        return {"centre_logits": logits, "size_map": np.full((1, 2, 16, 16), 0.1, np.float32),
                "offset_map": np.full((1, 2, 16, 16), 0.5, np.float32),
                "presence_logits": np.array([[0.0, p]], np.float32)}

    def run_atm(self, sra: dict[str, np.ndarray]) -> np.ndarray:
        raise AssertionError("ATM is off in this test")


def test_sra_grows_the_search_region_and_returns(micro_export: Path) -> None:
    lost, sure_low_peak, found = (0.3, 0.2), (0.9, 0.2), (0.9, 0.9)
    script = [lost, lost, lost, lost, found, (0.3, 0.7), sure_low_peak]
    tracker = ReferenceTracker(ScriptedBackend(load_manifest(micro_export), script))
    frame = np.full((240, 320), 90, np.uint8)
    tracker.initialize(frame, [150.0, 110.0, 10.0, 10.0])
    results = [tracker.track(frame, use_atm=False) for _ in script]
    assert [r.factor for r in results] == [6, 7, 8, 8, 8, 6, 6]
    assert [r.hann for r in results] == [True, False, False, False, False, True, True]
    assert [r.absent for r in results] == [True, True, True, True, False, False, False]
    assert results[0].presence == pytest.approx(0.3) and results[0].peak_score == pytest.approx(0.2)


def test_lost_box_hold_keeps_the_last_trusted_box(micro_export: Path) -> None:
    # The scripted response sits off centre with a small size, so every decoded box differs
    # from the one before: "follow" moves on the lost frames, "hold" keeps the initial box
    # there and moves again on the first frame found.
    lost, found = (0.3, 0.2), (0.9, 0.9)
    script = [lost, lost, lost, found]
    manifest = load_manifest(micro_export)
    frame = np.full((240, 320), 90, np.uint8)
    start = [150.0, 110.0, 10.0, 10.0]
    boxes = {}
    for mode in ("follow", "hold"):
        tracker = ReferenceTracker(ScriptedBackend(manifest, script), TrackerConfig.from_manifest(manifest, lost_box=mode))
        tracker.initialize(frame, start)
        results = [tracker.track(frame, use_atm=False) for _ in script]
        assert [r.factor for r in results] == [6, 7, 8, 8]  # the search region grows either way
        boxes[mode] = [r.box for r in results]
    assert boxes["hold"][:3] == [start] * 3
    assert all(box != start for box in boxes["follow"]) and boxes["hold"][3] != start
    # Without SRA (a fixed factor) nothing is called lost for the search, so hold never holds.
    config = TrackerConfig.from_manifest(manifest, lost_box="hold", sra=False)
    tracker = ReferenceTracker(ScriptedBackend(manifest, script), config)
    tracker.initialize(frame, start)
    assert tracker.track(frame, use_atm=False).box != start


def test_lost_box_comes_from_the_manifest_and_is_checked(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    assert manifest["sra"]["lost_box"] == "hold"  # the project's setting for its own exports
    assert TrackerConfig.from_manifest(manifest).lost_box == "hold"
    older = {**manifest, "sra": {k: v for k, v in manifest["sra"].items() if k != "lost_box"}}
    assert TrackerConfig.from_manifest(older).lost_box == "follow"  # what the official tracker does
    with pytest.raises(ValueError, match="lost box 'sideways' is unknown: choose follow or hold"):
        TrackerConfig.from_manifest(manifest, lost_box="sideways")


def test_fixed_factor_never_adapts(micro_export: Path) -> None:
    manifest = load_manifest(micro_export)
    config = TrackerConfig.from_manifest(manifest, sra=False, base_factor=4.0)
    tracker = ReferenceTracker(ScriptedBackend(manifest, [(0.1, 0.1)] * 3), config)
    frame = np.full((240, 320), 90, np.uint8)
    tracker.initialize(frame, [150.0, 110.0, 10.0, 10.0])
    assert [tracker.track(frame, False).factor for _ in range(3)] == [4.0, 4.0, 4.0]


def test_torch_and_onnx_back_ends_track_alike(micro_export: Path) -> None:
    seq = synthetic_sequence(SequenceSpec("agree", seed=5, width=320, height=256, length=25, challenges=("FM",)))
    runs = {}
    for backend in (TorchBackend(micro_export), OnnxBackend(micro_export)):
        results, _ = track_sequence(ReferenceTracker(backend), seq, use_atm=True)
        runs[backend.name] = results
    for a, b in zip(runs["torch"], runs["onnx"]):
        assert a.factor == b.factor and a.hann == b.hann
        np.testing.assert_allclose(a.box, b.box, atol=1e-2)
        assert a.presence == pytest.approx(b.presence, abs=1e-5)


def test_track_and_evaluate_write_consistent_reports(micro_export: Path, tmp_path: Path) -> None:
    seqs = [synthetic_sequence(SequenceSpec(f"s{i}", seed=40 + i, width=160, height=120, length=12,
                                            challenges=("OV",) if i else ())) for i in range(2)]
    out = tmp_path / "sra_atm"
    run_tracking(micro_export, seqs, out)
    for seq in seqs:
        rows = (out / f"{seq.name}.txt").read_text().splitlines()
        assert len(rows) == 12 and len(rows[0].split(",")) == 4
        assert len((out / f"{seq.name}_frames.csv").read_text().splitlines()) == 13
    labels = [(s.name, s.exist, s.gt_rect, s.attributes) for s in seqs]
    report = evaluate_run([out], labels, tmp_path / "eval")
    assert report["sra_atm"]["sequences"] == 2
    assert (tmp_path / "eval" / "success.png").stat().st_size > 1000
    assert "| sra_atm |" in (tmp_path / "eval" / "report.md").read_text()
    assert labels_for(None, "demo")[0][0] == "demo_0000"
