"""Anti-UAV metrics on small hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from ftedge.metrics import by_attribute, iou, score_sequence, summarise


def test_iou_hand_cases() -> None:
    a = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 0, 0]], dtype=float)
    b = np.array([[0, 0, 10, 10], [5, 0, 10, 10], [20, 20, 5, 5], [0, 0, 10, 10]], dtype=float)
    np.testing.assert_allclose(iou(a, b), [1.0, 50 / 150, 0.0, 0.0])


def test_perfect_tracking() -> None:
    gt = [[10.0, 10.0, 8.0, 4.0]] * 5
    s = score_sequence("s", np.array(gt), np.zeros(5, bool), np.ones(5), gt)
    assert s.auc == pytest.approx(20 / 21)  # IoU 1 beats every threshold but 1 itself
    assert s.p20 == 1.0 and s.pnorm == 1.0 and s.sa == 1.0


def test_half_overlap_and_centre_error() -> None:
    gt = [[0.0, 0.0, 10.0, 10.0]] * 4
    pred = np.array([[5.0, 0.0, 10.0, 10.0]] * 4)  # IoU 1/3, centre error 5 px
    s = score_sequence("s", pred, np.zeros(4, bool), np.ones(4), gt)
    assert s.auc == pytest.approx(7 / 21)  # thresholds 0, 0.05, ..., 0.30 are beaten
    assert s.precision[4] == 0.0 and s.precision[5] == 1.0 and s.p20 == 1.0
    assert s.norm_precision[50] == 1.0 and s.norm_precision[49] == 0.0  # 5/10 = 0.5 normalised
    assert s.sa == pytest.approx(1 / 3)


def test_absent_frames_and_empty_predictions() -> None:
    # frames: present+tracked, present+reported absent, absent+reported absent, absent+box given
    gt = [[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 10.0, 10.0], [], []]
    exist = np.array([1, 1, 0, 0])
    pred = np.array([[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 0.0, 0.0], [3.0, 3.0, 5.0, 5.0]])
    absent = np.array([False, True, False, False])  # frame 3's zero box also counts as absence
    s = score_sequence("s", pred, absent, exist, gt)
    assert s.sa == pytest.approx((1.0 + 0.0 + 1.0 + 0.0) / 4)
    assert s.present_frames == 2 and s.p20 == 0.5  # the reported-absent frame misses
    assert s.success[0] == 0.5


def test_sequence_without_target_scores_only_sa() -> None:
    s = score_sequence("s", np.zeros((3, 4)), np.ones(3, bool), np.zeros(3), [[], [], []])
    assert s.sa == 1.0 and s.auc == 0.0 and s.present_frames == 0


def test_summaries_average_over_sequences_and_attributes() -> None:
    gt = [[0.0, 0.0, 10.0, 10.0]] * 2
    good = score_sequence("a", np.array(gt), np.zeros(2, bool), np.ones(2), gt, ["FM", "TS"])
    bad = score_sequence("b", np.array([[50.0, 50.0, 10.0, 10.0]] * 2), np.zeros(2, bool), np.ones(2), gt, ["FM"])
    total = summarise([good, bad])
    assert total.sequences == 2 and total.auc == pytest.approx((20 / 21) / 2) and total.sa == pytest.approx(0.5)
    per = by_attribute([good, bad])
    assert set(per) == {"FM", "TS"} and per["TS"].sa == 1.0 and per["FM"].sequences == 2


def test_length_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="2 predictions for 3 labelled frames"):
        score_sequence("s", np.zeros((2, 4)), np.zeros(2, bool), np.ones(3), [[1, 1, 1, 1]] * 3)
