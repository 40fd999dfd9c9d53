"""The learning-curve plateau test: the last 20 % of env steps add less than 3 %."""

from __future__ import annotations

import numpy as np
import pytest


def test_a_rising_curve_is_not_on_its_plateau_and_a_flat_one_is(curves) -> None:
    steps = np.arange(1, 11) * 1000.0
    rising = curves.plateau(steps, steps / 10.0, window=1)
    assert not rising["plateau"] and rising["relative_gain"] == pytest.approx(100 / 80 - 1)
    flat = curves.plateau(steps, np.full(10, 263.0) + np.array([0, 1] * 5), window=2)
    assert flat["plateau"] and abs(flat["relative_gain"]) < 0.01


def test_smoothing_is_a_trailing_mean(curves) -> None:
    np.testing.assert_allclose(curves.smooth(np.array([0.0, 2, 4, 6]), 2), [0, 1, 3, 5])
    with pytest.raises(ValueError, match="two evaluations"):
        curves.plateau(np.array([1.0]), np.array([1.0]))
