"""The synthetic generator: determinism, challenges, splits, the AntiUAV410 writer and reader."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest

from ftedge.datasets import DatasetError, read_dataset, read_sequence
from ftedge.synth.__main__ import main as synth_main
from ftedge.synth.sequence import SequenceSpec, SyntheticSequence
from ftedge.synth.splits import SPLIT_VERSION, split_specs

SMALL = dict(width=160, height=120, length=40)


def test_same_spec_gives_identical_frames_in_any_order() -> None:
    spec = SequenceSpec("a", seed=7, challenges=("FM", "DBC"), **SMALL)
    one, two = SyntheticSequence(spec), SyntheticSequence(spec)
    late_first = two.frame16(30)
    assert np.array_equal(one.frame16(30), late_first)
    assert np.array_equal(one.frame16(3), two.frame16(3))
    assert one.labels() == two.labels()
    other = SyntheticSequence(SequenceSpec("b", seed=8, challenges=("FM", "DBC"), **SMALL))
    assert not np.array_equal(one.frame16(3), other.frame16(3))


def test_frames_are_14_bit_counts_with_a_visible_target() -> None:
    seq = SyntheticSequence(SequenceSpec("c", seed=11, **SMALL))
    frame = seq.frame16(0)
    assert frame.dtype == np.uint16 and frame.shape == (120, 160) and frame.max() <= 16383
    x, y, w, h = seq.labels()[1][0]
    patch = frame[int(y):int(y + h) + 1, int(x):int(x + w) + 1].astype(float)
    background = np.median(frame)
    assert np.abs(patch - background).max() > 3 * seq.noise_sigma  # the drone stands out


def test_out_of_view_and_crossover() -> None:
    ov = SyntheticSequence(SequenceSpec("ov", seed=21, challenges=("OV",), length=120))
    exist, boxes = ov.labels()
    assert exist[0] == 1 and 0 in exist and exist[-1] == 1  # leaves and comes back
    assert all((b == []) == (not e) for e, b in zip(exist, boxes))
    tc = SyntheticSequence(SequenceSpec("tc", seed=22, challenges=("TC",), length=120))
    amplitude = np.abs(tc.plan.amplitude)
    assert amplitude.min() < 0.05 * amplitude.max()  # contrast fades to ~0 ...
    assert sum(tc.labels()[0]) == 120  # ... while the target still exists


def test_distractor_boxes_are_where_the_birds_and_hot_spots_are_drawn() -> None:
    spec = SequenceSpec("dbc", seed=31, challenges=("DBC",), length=60)
    seq = SyntheticSequence(spec)
    bare = SyntheticSequence(spec)
    bare.distractors = []  # the same frames without birds and hot spots
    seen = 0
    for t in (0, 30, 59):
        drawn = seq.frame16(t).astype(float) - bare.frame16(t).astype(float)
        boxes = seq.distractor_boxes(t)
        for _, (x, y, w, h) in boxes:
            assert drawn[max(int(y), 0):int(y + h) + 1, max(int(x), 0):int(x + w) + 1].max() > 30
            seen += 1
        outside = np.ones(drawn.shape, bool)
        for _, (x, y, w, h) in boxes:  # sprites spill 1-2 px beyond their box
            outside[max(int(y) - 3, 0):int(y + h) + 4, max(int(x) - 3, 0):int(x + w) + 4] = False
        assert np.abs(drawn[outside]).max() <= 1  # nothing drawn anywhere else (rounding aside)
    assert seen > 0 and {k for k, _ in seq.distractor_boxes(0)} <= {"bird", "hotspot"}
    assert SyntheticSequence(SequenceSpec("plain", seed=31, length=20)).distractor_boxes(0) == []


def test_sizes_and_attributes() -> None:
    for i in range(12):
        seq = SyntheticSequence(SequenceSpec(f"s{i}", seed=100 + i, challenges=("SV",), length=60))
        boxes = [b for b in seq.labels()[1] if b]
        assert all(1.0 <= min(b[2], b[3]) and max(b[2], b[3]) <= 48.0 for b in boxes)
        attrs = seq.attributes()
        assert attrs[0] == "SV" and attrs[-1] in {"TS", "SS", "MS", "NS"}
    with pytest.raises(ValueError, match="unknown challenges"):
        SyntheticSequence(SequenceSpec("x", seed=1, challenges=("XX",)))


def test_test_split_is_fixed() -> None:
    """Changing the test split or the generator must come with a SPLIT_VERSION bump."""
    specs = split_specs("test")
    assert len(specs) == 24 and all(s.length == 120 for s in specs)
    first = SyntheticSequence(specs[0])
    fingerprint = hashlib.sha256(json.dumps([asdict(s) for s in specs]).encode()
                                 + json.dumps(first.labels()).encode() + first.frame16(0).tobytes()).hexdigest()
    assert SPLIT_VERSION == 1
    assert fingerprint == TEST_SPLIT_V1_FINGERPRINT
    for spec in specs:  # every test sequence starts with a visible target to initialise on
        assert SyntheticSequence(spec).labels()[0][0] == 1


TEST_SPLIT_V1_FINGERPRINT = "bb2aa0521f4626957794a7b8fa26645ff4e91b9552fd6647ff3d2f4a3ad45c33"


def test_writer_and_reader_round_trip(tmp_path: Path) -> None:
    assert synth_main(["--split", "val", "--limit", "1", "--out", str(tmp_path / "a"), "--frames16"]) == 0
    assert synth_main(["--split", "val", "--limit", "1", "--out", str(tmp_path / "b")]) == 0
    folder_a, folder_b = tmp_path / "a" / "val" / "val_0000", tmp_path / "b" / "val" / "val_0000"
    jpgs = sorted(folder_a.glob("*.jpg"))
    assert len(jpgs) == 120 and jpgs[0].name == "000001.jpg"
    assert all(p.read_bytes() == (folder_b / p.name).read_bytes() for p in jpgs[:5])  # byte-identical
    labels = json.loads((folder_a / "IR_label.json").read_text())
    assert len(labels["exist"]) == len(labels["gt_rect"]) == 120
    assert all(len(b) == 4 for b in labels["gt_rect"])  # absent frames are zero boxes, as AntiUAV410

    seq = read_sequence(folder_a)
    spec = split_specs("val", 1)[0]
    exist, boxes = SyntheticSequence(spec).labels()
    assert seq.exist == exist and seq.gt_rect == boxes and "FM" in seq.attributes
    frame = next(seq.frames())
    assert frame.dtype == np.uint8 and frame.shape == (512, 640)
    raw = cv2.imread(str(folder_a / "ir16" / "000001.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(raw, SyntheticSequence(spec).frame16(0))
    assert [s.name for s in read_dataset(tmp_path / "a" / "val")] == ["val_0000"]


def _sequence_folder(root: Path, frames: int = 3, labels: object | None = None) -> Path:
    folder = root / "seq"
    folder.mkdir(parents=True)
    for i in range(frames):
        cv2.imwrite(str(folder / f"{i + 1:06d}.jpg"), np.full((32, 32, 3), 100, np.uint8))
    if labels is None:
        labels = {"exist": [1] * frames, "gt_rect": [[4, 4, 6, 6]] * frames}
    (folder / "IR_label.json").write_text(labels if isinstance(labels, str) else json.dumps(labels))
    return folder


@pytest.mark.parametrize("case, fragment", [
    ("missing", "no IR_label.json or infrared.json"),
    ("malformed", "label file is not valid JSON"),
    ("mismatch", "labels 3 frames but"),
    ("empty", "empty sequence"),
    ("unreadable", "cannot read this image"),
    ("present_without_box", "marked present but has no positive box"),
])
def test_bad_sequences_name_the_file(tmp_path: Path, case: str, fragment: str) -> None:
    if case == "missing":
        folder = _sequence_folder(tmp_path)
        (folder / "IR_label.json").unlink()
    elif case == "malformed":
        folder = _sequence_folder(tmp_path, labels='{"exist": [1, 1, 1], "gt_rect": ')
    elif case == "mismatch":
        folder = _sequence_folder(tmp_path, frames=3)
        (folder / "000003.jpg").unlink()
    elif case == "empty":
        folder = _sequence_folder(tmp_path, frames=0, labels={"exist": [], "gt_rect": []})
    elif case == "unreadable":
        folder = _sequence_folder(tmp_path)
        (folder / "000002.jpg").write_bytes(b"not a jpeg")
    else:
        folder = _sequence_folder(tmp_path, labels={"exist": [1, 1, 1], "gt_rect": [[4, 4, 6, 6], [], [4, 4, 6, 6]]})
    with pytest.raises(DatasetError, match=fragment) as err:
        list(read_sequence(folder).frames())
    assert str(folder) in str(err.value)


def test_anti_uav_310_layout(tmp_path: Path) -> None:
    folder = tmp_path / "20190925_101846_1_4"
    (folder / "infrared").mkdir(parents=True)
    for i in range(2):
        cv2.imwrite(str(folder / "infrared" / f"{i + 1:06d}.jpg"), np.full((20, 20), 50, np.uint8))
    (folder / "infrared.json").write_text(json.dumps({"exist": [1, 0], "gt_rect": [[1, 2, 3, 4], []]}))
    seq = read_dataset(tmp_path)[0]
    assert seq.exist == [1, 0] and seq.gt_rect == [[1, 2, 3, 4], []] and len(list(seq.frames())) == 2
