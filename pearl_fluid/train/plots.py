"""Run figures and videos: learning curve PNG, meta-test adaptation PNG, evaluation MP4.

Matplotlib runs on the non-interactive Agg backend (no display needed); videos go through
``imageio`` with the ``imageio-ffmpeg`` plugin (its wheel carries ffmpeg).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(plt: Any, fig: Any, ax: Any, path: str | Path) -> Path:
    """Grid, legend (when anything is labelled), tight layout, save to ``path``, close."""
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def learning_curve(rows: Sequence[Mapping[str, Any]], path: str | Path, title: str = "") -> Path:
    """Plot evaluation returns against environment steps.

    Args:
        rows: metrics rows (``metrics.csv``); uses ``env_steps`` and the ``eval/*`` returns.
        path: PNG destination.
        title: figure title.

    Returns:
        The PNG path.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.6), dpi=110)
    series = {
        "eval/train_return_posterior": "train tasks, after adaptation",
        "eval/test_return_posterior": "held-out tasks, after adaptation",
        "eval/test_return_prior": "held-out tasks, z ~ prior (k=1)",
    }
    for key, label in series.items():
        pts = [(r["env_steps"], r[key]) for r in rows if r.get(key) is not None]
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, marker="o", markersize=3, label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("average return")
    ax.set_title(title)
    return _finish(plt, fig, ax, path)


def adaptation_curve(
    results: Mapping[str, Mapping[str, Any]], path: str | Path, title: str = ""
) -> Path:
    """Plot the meta-test return of trajectory k = 1..K (one line per run/algorithm).

    Args:
        results: label -> a meta-test result with ``return_by_episode`` (K,) and optionally
            ``return_by_episode_std`` (K,) and ``num_exp_traj_eval``.
        path: PNG destination.
        title: figure title.

    Returns:
        The PNG path.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    prior_k = 0
    for label, res in results.items():
        y = np.asarray(res["return_by_episode"], dtype=float)
        k = np.arange(1, len(y) + 1)
        ax.plot(k, y, marker="o", label=label)
        if res.get("return_by_episode_std") is not None:
            s = np.asarray(res["return_by_episode_std"], dtype=float)
            ax.fill_between(k, y - s, y + s, alpha=0.15)
        prior_k = max(prior_k, int(res.get("num_exp_traj_eval", 0)))
    if prior_k:
        ax.axvspan(0.5, prior_k + 0.5, color="grey", alpha=0.12, label="z ~ prior")
    ax.set_xlabel("trajectory k on the new task")
    ax.set_ylabel("average return (held-out tasks)")
    ax.set_title(title)
    return _finish(plt, fig, ax, path)


def compare_runs(
    runs: Mapping[str, Sequence[Mapping[str, Any]]],
    path: str | Path,
    key: str = "eval/test_return_posterior",
    title: str = "",
) -> Path:
    """Plot one metric of several runs against environment steps (e.g. pearl vs baselines).

    Args:
        runs: label -> metrics rows (``read_metrics(run_dir / "metrics.csv")``).
        path: PNG destination.
        key: the metrics column to plot.
        title: figure title.

    Returns:
        The PNG path.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.6), dpi=110)
    for label, rows in runs.items():
        pts = [(r["env_steps"], r[key]) for r in rows if r.get(key) is not None]
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, marker="o", markersize=3, label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(key)
    ax.set_title(title)
    return _finish(plt, fig, ax, path)
