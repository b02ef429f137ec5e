"""AGC: exact histogram percentiles, temporal smoothing, 8-bit pass-through."""

from __future__ import annotations

import numpy as np
import pytest

from ftedge.tracker.agc import AgcConfig, PercentileAgc, histogram_percentile


def test_histogram_percentile_is_the_first_value_reaching_the_count() -> None:
    hist = np.zeros(65536, dtype=np.int64)
    hist[[100, 200, 300, 400]] = 25  # 100 pixels
    assert histogram_percentile(hist, 1.0) == 100
    assert histogram_percentile(hist, 25.0) == 100  # exactly 25 pixels at or below 100
    assert histogram_percentile(hist, 26.0) == 200
    assert histogram_percentile(hist, 99.0) == 400


def test_stretch_maps_the_limits_to_0_and_255() -> None:
    frame = np.repeat(np.arange(1000, 1100, dtype=np.uint16)[None], 100, axis=0)
    out = PercentileAgc(AgcConfig(low_percent=0.0, high_percent=100.0, smoothing=0.0))(frame)
    assert out.dtype == np.uint8 and out[0, 0] == 0 and out[0, -1] == 255
    assert np.all(np.diff(out[0].astype(int)) >= 0)


def test_limits_are_smoothed_over_time() -> None:
    agc = PercentileAgc(AgcConfig(smoothing=0.5, min_span=1.0))
    dark = np.full((10, 10), 1000, dtype=np.uint16)
    dark[0, :5] = 2000
    agc(dark)
    first = agc.limits
    bright = dark + 1000
    agc(bright)
    assert agc.limits == pytest.approx(((first[0] + 2000) / 2, (first[1] + 3000) / 2))


def test_eight_bit_passes_through_and_other_types_are_refused() -> None:
    frame = np.arange(256, dtype=np.uint8).reshape(16, 16)
    assert PercentileAgc()(frame) is frame
    with pytest.raises(ValueError, match="uint8 or uint16"):
        PercentileAgc()(frame.astype(np.float32))
