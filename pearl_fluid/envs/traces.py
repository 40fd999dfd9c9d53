"""Ball-height traces as figures: one controller's episodes, or several controllers compared.

Matplotlib on the non-interactive Agg backend (no display needed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def plot_height_trace(
    result: Mapping[str, Any] | Sequence[Mapping[str, Any]],
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Plot ball height vs time with the target line (one curve per episode) to a PNG.

    Args:
        result: a ``run_controller`` result, or a list of ``run_episode`` dicts (each with
            ``times``, ``heights``, ``target_height``).
        path: output PNG path.
        title: plot title (default: the controller name and mean return).

    Returns:
        The PNG path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = result["episodes"] if isinstance(result, Mapping) else list(result)
    if not runs:
        raise ValueError("nothing to plot: no episodes")
    if title is None and isinstance(result, Mapping) and "controller" in result:
        title = f"{result['controller']}: return {result['mean_return']:.1f}"
    fig, ax = plt.subplots(figsize=(6.0, 3.2), dpi=100)
    for k, run in enumerate(runs):
        ax.plot(run["times"], run["heights"], lw=1.2, label=f"episode {k}" if k < 5 else None)
    targets = sorted({round(float(r["target_height"]), 6) for r in runs})
    for c in targets:
        ax.axhline(c, color="tab:red", ls="--", lw=1.0)
    ax.plot([], [], color="tab:red", ls="--", label="target height")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("ball height (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_comparison(results: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """One panel per controller result (all its episodes), shared axes, to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(results), 1, figsize=(6.0, 2.2 * len(results)), dpi=100, sharex=True, sharey=True
    )
    axes = np.atleast_1d(axes)
    for ax, res in zip(axes, results):
        for run in res["episodes"]:
            ax.plot(run["times"], run["heights"], lw=1.1)
            ax.axhline(run["target_height"], color="tab:red", ls="--", lw=1.0)
        ax.set_title(f"{res['controller']}: mean return {res['mean_return']:.0f}", fontsize=9)
        ax.set_ylabel("height (m)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return _save(fig, path)


def _save(fig: Any, path: str | Path) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure; return its path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
