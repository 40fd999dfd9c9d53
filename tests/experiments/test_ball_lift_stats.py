"""The study's statistics: IQM with stratified-bootstrap intervals, profiles, paired differences."""

from __future__ import annotations

import numpy as np
import pytest


def test_iqm_is_the_mean_of_the_middle_half_with_an_interval_around_it(stats) -> None:
    # 4 runs x 5 tasks: the 20 scores 0..19; the middle half is 5..14, whose mean is 9.5
    scores = {"a": np.arange(20.0).reshape(4, 5), "b": np.arange(20.0).reshape(4, 5) + 100}
    est = stats.interval_estimates(scores, aggregates=("iqm", "mean"), reps=500)
    point, low, high = est["a"]["iqm"]
    assert point == pytest.approx(9.5)
    assert low <= point <= high and high - low > 0
    assert est["a"]["mean"][0] == pytest.approx(9.5)
    assert est["b"]["iqm"][0] == pytest.approx(109.5)
    again = stats.interval_estimates(scores, aggregates=("iqm", "mean"), reps=500)
    assert again["a"]["iqm"] == est["a"]["iqm"]  # seeded


def test_profiles_fall_from_one_to_zero(stats) -> None:
    scores = {"a": np.linspace(0, 1, 12).reshape(3, 4)}
    prof = stats.performance_profiles(scores, np.array([-0.1, 0.5, 1.1]), reps=200)
    profile, band = prof["a"]
    assert profile[0] == 1.0 and profile[-1] == 0.0 and 0 < profile[1] < 1
    assert band.shape == (2, 3)


def test_paired_differences_use_the_shared_tasks(stats) -> None:
    rng = np.random.default_rng(0)
    task_effect = rng.normal(0, 10, size=16)  # tasks vary much more than the controllers
    a = task_effect + 1.0 + rng.normal(0, 0.1, size=(3, 16))
    b = task_effect + rng.normal(0, 0.1, size=(5, 16))
    mean, low, high, per_task = stats.paired_differences(a, b, reps=1000)
    assert low <= mean <= high
    assert mean == pytest.approx(1.0, abs=0.1) and low > 0  # clear once tasks are paired
    assert per_task.shape == (16,)


def test_bad_scores_are_named_and_captions_count_runs_and_tasks(stats) -> None:
    with pytest.raises(ValueError, match="same tasks"):
        stats.interval_estimates({"a": np.ones((2, 3)), "b": np.ones((2, 4))})
    with pytest.raises(ValueError, match=r"scores\['a'\]"):
        stats.interval_estimates({"a": np.ones(3)})
    with pytest.raises(ValueError, match="aggregates"):
        stats.interval_estimates({"a": np.ones((2, 3))}, aggregates=("max",))
    assert stats.caption({"a": np.ones((5, 16))}) == (
        "5 runs x 16 tasks per controller; 95 % stratified bootstrap intervals"
    )
    assert "5 pearl, 3 sac" in stats.caption({"pearl": np.ones((5, 16)), "sac": np.ones((3, 16))})
