"""Anti-UAV metrics on small hand-computed cases, one per official convention (docs/metrics.md)."""

from __future__ import annotations

import numpy as np
import pytest

from ftedge.eval.metrics import by_attribute, iou, score_sequence, summarise

BOX = [0.0, 0.0, 10.0, 10.0]


def score(pred: list[list[float]], gt: list[list[float]], exist: list[int] | None = None,
          empty: list[bool] | None = None):
    exist = exist if exist is not None else [1] * len(gt)
    empty = empty if empty is not None else [False] * len(gt)
    return score_sequence("s", np.array(pred, dtype=float), np.array(empty), np.array(exist), gt)


def test_iou_hand_cases() -> None:
    a = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 0, 0]], dtype=float)
    b = np.array([[0, 0, 10, 10], [5, 0, 10, 10], [20, 20, 5, 5], [0, 0, 10, 10]], dtype=float)
    np.testing.assert_allclose(iou(a, b), [1.0, 50 / 150, 0.0, 0.0])


def test_perfect_tracking() -> None:
    gt = [[10.0, 10.0, 8.0, 4.0]] * 5
    s = score(gt, gt)
    assert s.auc == pytest.approx(20 / 21)  # IoU 1 beats every threshold but 1 itself
    assert s.p20 == 1.0 and s.pnorm == 1.0 and s.sa == 1.0


def test_half_overlap_and_centre_error() -> None:
    pred = [BOX] + [[5.0, 0.0, 10.0, 10.0]] * 3  # IoU 1/3, centre error 5 px (frame 1 := ground truth)
    s = score(pred, [BOX] * 4)
    assert s.auc == pytest.approx((20 + 3 * 7) / (4 * 21))  # thresholds 0 .. 0.30 are beaten
    assert s.precision[4] == 0.25 and s.precision[5] == 1.0 and s.p20 == 1.0
    assert s.norm_precision[49] == 0.25 and s.norm_precision[50] == 1.0  # 5 / 10 = 0.5 normalised
    assert s.sa == pytest.approx((1 + 3 / 3) / 4)


# 1. Frames without the target count: IoU -1 (missed at every threshold), centre error -1 (hit).
def test_1_absent_frames_count_as_iou_miss_and_centre_hit() -> None:
    far = [30.0, 0.0, 10.0, 10.0]  # present frame, 30 px off, no overlap
    s = score([BOX, far, [3.0, 3.0, 5.0, 5.0], BOX], [BOX, BOX, [], []], exist=[1, 1, 0, 0])
    assert s.success[0] == 0.25 and s.auc == pytest.approx(20 / 21 / 4)  # over all 4 frames
    assert s.p20 == 0.75 and s.precision[0] == 0.75  # the absent frames are hits at every distance
    assert s.pnorm == 0.75
    assert s.frames == 4 and s.present_frames == 2


# 2. The first predicted box is replaced by the ground truth for AUC, P and Pnorm, not for SA.
def test_2_first_frame_is_ground_truth_except_for_sa() -> None:
    s = score([[5.0, 0.0, 10.0, 10.0], BOX], [BOX, BOX])
    assert s.auc == pytest.approx(20 / 21) and s.precision[0] == 1.0 and s.norm_precision[0] == 1.0
    assert s.sa == pytest.approx((1 / 3 + 1) / 2)


# 3. Normalised precision is pytracking's value at 0.20 (not the curve's mean).
def test_3_pnorm_is_the_value_at_0_20() -> None:
    shifted = [2.5, 0.0, 10.0, 10.0]  # centre error 2.5 px = 0.25 of the width
    s = score([BOX, shifted, shifted], [BOX] * 3)
    assert s.pnorm == pytest.approx(1 / 3)
    assert s.norm_precision.mean() == pytest.approx((51 + 2 * 26) / (3 * 51))  # what the old mean gave
    # per axis: (2 / 20, 2 / 10) -> 0.2236 misses 0.20; divided by one size it would not
    s2 = score([[0, 0, 20, 10], [2.0, 2.0, 20.0, 10.0]], [[0.0, 0.0, 20.0, 10.0]] * 2)
    assert s2.pnorm == 0.5 and s2.norm_precision[23] == 1.0


def test_3_pnorm_normalises_each_axis_by_its_own_side() -> None:
    """pytracking's calc_err_center(normalized=True) divides each centre coordinate by the
    ground truth's own side (lib/test/analysis/extract_results.py in FocusTrack). On a 40 x 10
    box four conventions give four answers: per axis (pytracking) 3/4, by sqrt(area) = 20 px 1/2,
    by the width 1, by the height 1/4."""
    gt = [[100.0, 100.0, 40.0, 10.0]] * 4
    along = [106.0, 100.0, 40.0, 10.0]  # 6 px along the long side: 0.15 per axis, 0.30 by sqrt(area)
    across = [100.0, 102.5, 40.0, 10.0]  # 2.5 px across: 0.25 per axis, 0.125 by sqrt(area)
    s = score([gt[0], along, along, across], gt)
    assert s.pnorm == 0.75
    assert s.norm_precision[14] == 0.25 and s.norm_precision[16] == 0.75  # errors 0, 0.15, 0.15, 0.25
    assert s.norm_precision[24] == 0.75 and s.norm_precision[26] == 1.0


# 4. Zero-size boxes on present frames: the toolkit scores them (IoU 0, centre error computed);
#    pytracking's Pnorm takes the previous box first, in order.
def test_4_zero_size_predictions() -> None:
    gt = [[10.0, 10.0, 4.0, 4.0]] * 4
    pred = [gt[0], gt[0], [30.0, 30.0, 0.0, 0.0], [50.0, 50.0, 4.0, 0.0]]
    s = score(pred, gt)
    # toolkit: frame 3's centre (29.5, 29.5) is 25.46 px from (11.5, 11.5); frame 4's (51.5, 49.5) 55.2 px
    assert s.success[0] == 0.5
    assert s.p20 == 0.5 and s.precision[25] == 0.5 and s.precision[26] == 0.75
    assert s.pnorm == 1.0  # both zero-size boxes inherit frame 2's exact box
    assert s.sa == pytest.approx(0.5)


# 5. SA on absent frames: 1 only for an empty entry; any 4-value box, all zeros included, scores 0.
def test_5_sa_on_absent_frames_needs_an_empty_entry() -> None:
    pred = [BOX, [0.0] * 4, [0.0] * 4, [3.0, 3.0, 5.0, 5.0], [0.0] * 4]
    s = score(pred, [BOX, [], [], [], BOX], exist=[1, 0, 0, 0, 1], empty=[False, True, False, False, True])
    assert s.sa == pytest.approx((1 + 1 + 0 + 0 + 0) / 5)  # the present frame answered empty scores 0
    # an empty entry on a present frame is the box [0, 0, 0, 0] for P: centre (-0.5, -0.5) vs (4.5, 4.5)
    assert s.precision[7] == 0.8 and s.precision[8] == 1.0


def test_5_present_frames_without_a_box_are_skipped_by_sa() -> None:
    s = score([BOX, BOX, BOX], [BOX, [], BOX], exist=[1, 1, 1])
    assert s.sa == 1.0 and s.present_frames == 2 and s.success[0] == pytest.approx(2 / 3)


# 6. Sequences with no present frame stay in the averages (AUC 0, P 1, their own SA).
def test_6_sequences_without_target_count_in_averages() -> None:
    gone = score([[0.0] * 4, [0.0] * 4, [5.0, 5.0, 4.0, 4.0]], [[], [], []], exist=[0, 0, 0],
                 empty=[True, True, False])
    assert gone.auc == 0.0 and gone.p20 == 1.0 and gone.pnorm == 1.0 and gone.sa == pytest.approx(2 / 3)
    far = [50.0, 50.0, 10.0, 10.0]
    bad = score([BOX, far, far, far], [BOX] * 4)  # only the ground-truth first frame hits
    total = summarise([bad, gone])
    assert total.sequences == 2
    assert total.auc == pytest.approx((20 / 21 / 4 + 0) / 2) and total.p20 == pytest.approx((0.25 + 1) / 2)
    assert total.pnorm == pytest.approx((0.25 + 1) / 2) and total.sa == pytest.approx((0.25 + 2 / 3) / 2)


def test_summaries_average_over_sequences_and_attributes() -> None:
    gt = [BOX] * 2
    good = score_sequence("a", np.array(gt), np.zeros(2, bool), np.ones(2), gt, ["FM", "TS"])
    bad = score_sequence("b", np.array([[50.0, 50.0, 10.0, 10.0]] * 2), np.zeros(2, bool), np.ones(2), gt, ["FM"])
    total = summarise([good, bad])
    assert total.sequences == 2 and total.auc == pytest.approx((20 / 21 + 10 / 21) / 2)
    assert total.sa == pytest.approx(0.5)
    per = by_attribute([good, bad])
    assert set(per) == {"FM", "TS"} and per["TS"].sa == 1.0 and per["FM"].sequences == 2
    assert per["TS"].row() == {"AUC": pytest.approx(100 * 20 / 21), "P": 100.0, "Pnorm": 100.0, "SA": 100.0}


def test_length_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="2 predictions for 3 labelled frames"):
        score_sequence("s", np.zeros((2, 4)), np.zeros(2, bool), np.ones(3), [[1, 1, 1, 1]] * 3)


def test_sequence_with_nothing_to_score_for_sa_is_an_error() -> None:
    with pytest.raises(ValueError, match="no frame to score"):
        score([BOX], [[]], exist=[1])


def test_presence_verdicts_pool_frames_after_the_first() -> None:
    # frame 1 initialises (called absent here on purpose: it must not count); then present,
    # present-called-absent, absent-called-absent, absent-with-a-box
    a = score([BOX] * 5, [BOX, BOX, BOX, [], []], exist=[1, 1, 1, 0, 0], empty=[True, False, True, True, False])
    assert (a.verdicts.present, a.verdicts.present_called_absent) == (2, 1)
    assert (a.verdicts.absent, a.verdicts.absent_called_absent) == (2, 1)
    b = score([BOX] * 3, [BOX] * 3)  # present throughout, never called absent
    shares = summarise([a, b]).verdicts.shares()
    assert shares["present_called_lost"] == pytest.approx(1 / 4) and shares["absent_called_absent"] == 0.5
    assert np.isnan(b.verdicts.shares()["absent_called_absent"])  # no absent frame: no share
