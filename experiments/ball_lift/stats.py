"""Statistics of the BallLift study as the field does them (Agarwal et al. 2021, ``rliable``).

Scores are (runs, tasks) matrices per controller: one row per training seed (or per episode
of a fixed controller), one column per simulator, every controller on the same simulators.

- ``interval_estimates``: IQM (the mean of the middle 50 % of all run x task scores) and
  other aggregates with 95 % stratified-bootstrap intervals (runs resampled within each
  task);
- ``performance_profiles``: the fraction of run x task scores above each threshold tau, with
  its bootstrap band;
- ``paired_differences``: per-task differences of two controllers' mean scores on the same
  tasks, their mean and a bootstrap interval over tasks (the comparison a shared task set
  allows and independent aggregates ignore);
- ``caption``: the number of runs and tasks and the kind of interval, for every figure.

Scores are normalised by the caller (e.g. return / maximum return) so that tasks weigh alike.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np


def _aggregates() -> dict[str, Callable[[np.ndarray], float]]:
    from rliable import metrics

    return {
        "iqm": metrics.aggregate_iqm,
        "mean": metrics.aggregate_mean,
        "median": metrics.aggregate_median,
    }


def _check(scores: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """(runs, tasks) float arrays, every controller on the same number of tasks."""
    out = {}
    for name, s in scores.items():
        a = np.asarray(s, dtype=np.float64)
        if a.ndim != 2 or min(a.shape) < 1:
            raise ValueError(f"scores[{name!r}] must be a (runs, tasks) array, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"scores[{name!r}] holds non-finite values")
        out[name] = a
    tasks = {a.shape[1] for a in out.values()}
    if len(tasks) > 1:
        raise ValueError(f"every controller must be scored on the same tasks, got {tasks}")
    return out


def interval_estimates(
    scores: Mapping[str, np.ndarray],
    aggregates: Sequence[str] = ("iqm",),
    reps: int = 2000,
    seed: int = 0,
) -> dict[str, dict[str, tuple[float, float, float]]]:
    """Aggregate scores with 95 % stratified-bootstrap intervals.

    Args:
        scores: controller -> (runs, tasks) normalised scores.
        aggregates: names among ``iqm``, ``mean``, ``median``.
        reps: bootstrap resamples.
        seed: the bootstrap's random seed.

    Returns:
        controller -> aggregate -> (point, low, high).
    """
    from rliable import library as rly

    data = _check(scores)
    funcs = _aggregates()
    unknown = [a for a in aggregates if a not in funcs]
    if unknown:
        raise ValueError(f"unknown aggregates {unknown}; allowed {sorted(funcs)}")

    def func(x: np.ndarray) -> np.ndarray:
        return np.array([funcs[a](x) for a in aggregates])

    # rliable's stratified bootstrap draws its indices from NumPy's legacy global generator
    np.random.seed(seed)  # noqa: NPY002
    points, cis = rly.get_interval_estimates(data, func, reps=reps)
    return {
        name: {
            a: (float(points[name][k]), float(cis[name][0, k]), float(cis[name][1, k]))
            for k, a in enumerate(aggregates)
        }
        for name in data
    }


def performance_profiles(
    scores: Mapping[str, np.ndarray], taus: np.ndarray, reps: int = 2000, seed: int = 0
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Score distributions: the fraction of run x task scores > tau, with its 95 % band.

    Returns:
        controller -> (profile (len(taus),), band (2, len(taus))).
    """
    from rliable import library as rly

    data = _check(scores)
    np.random.seed(seed)  # noqa: NPY002 - rliable draws its bootstrap from the legacy generator
    profiles, bands = rly.create_performance_profile(data, np.asarray(taus), reps=reps)
    return {name: (np.asarray(profiles[name]), np.asarray(bands[name])) for name in data}


def paired_differences(
    a: np.ndarray, b: np.ndarray, reps: int = 2000, seed: int = 0
) -> tuple[float, float, float, np.ndarray]:
    """Per-task difference of two controllers on the same tasks: mean with a 95 % interval.

    Each controller's score on a task is its mean over runs; the interval is a percentile
    bootstrap over tasks.

    Returns:
        (mean difference a - b, low, high, per-task differences (tasks,)).
    """
    data = _check({"a": a, "b": b})
    diff = data["a"].mean(axis=0) - data["b"].mean(axis=0)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, diff.size, size=(reps, diff.size))
    boot = diff[idx].mean(axis=1)
    low, high = np.percentile(boot, [2.5, 97.5])
    return float(diff.mean()), float(low), float(high), diff


def caption(scores: Mapping[str, np.ndarray], interval: str = "95 % stratified bootstrap") -> str:
    """'<runs> runs x <tasks> tasks per controller, <interval> intervals' (per controller if
    the run counts differ)."""
    data = _check(scores)
    tasks = next(iter(data.values())).shape[1]
    runs = {name: a.shape[0] for name, a in data.items()}
    if len(set(runs.values())) == 1:
        who = f"{next(iter(runs.values()))} runs"
    else:
        who = "runs: " + ", ".join(f"{k} {n}" for n, k in runs.items())
    return f"{who} x {tasks} tasks per controller; {interval} intervals"
