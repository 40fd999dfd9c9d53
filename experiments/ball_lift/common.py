"""Shared set-up of the BallLift study scripts: Taichi init, the task family, the task sets.

Every script of ``experiments/ball_lift/`` evaluates on the same simulators: ``n`` tasks of
the ``ball_lift`` family's ``train`` split and ``n`` of its held-out ``test`` split, both drawn
with ``family.sample(n, split, task_seed)`` (so task i is the same for every ``n > i``).
The scripts run single-threaded by default (the 2-core machine is shared), which also makes
the episodes bitwise reproducible on one CPU.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: The evaluation band: fraction of time the ball centre is within this of the target (m).
BAND = 0.05  # m, one ball radius (0.04 - 0.06 m in the default ranges)

#: The MPC ceilings' settings (``pearl_fluid.envs.mpc.MPCConfig`` fields), shared by
#: ``ceilings.py`` and the study's MPC rows so that both measure the same planner. Per mode:
#: the oracle scores 7 sequences; the fair planner 4, each over 2 turbulence draws (8 clones,
#: about the oracle's cost).
MPC_SETTINGS: dict[str, dict[str, Any]] = {
    "oracle": {"horizon": 12, "candidates": 7, "draws": 1, "rounds": 1, "elites": 2, "hold": 1},
    "fair": {"horizon": 12, "candidates": 4, "draws": 2, "rounds": 1, "elites": 2, "hold": 1},
}


def init_taichi(arch: str = "cpu", threads: int = 1) -> None:
    """Initialise Taichi once (CPU: ``threads`` worker threads; 1 = bitwise reproducible).

    Args:
        arch: ``"cpu"`` or ``"cuda"``.
        threads: CPU worker threads (ignored on CUDA).
    """
    from pearl_fluid.sim.runtime import init_taichi

    if arch not in ("cpu", "cuda"):
        raise ValueError(f"arch must be 'cpu' or 'cuda', got {arch!r}")
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    init_taichi(arch, threads=threads if arch == "cpu" else 0)


def make_family(max_episode_steps: int, **options: Any):
    """The ``ball_lift`` family with the library defaults and the given horizon (steps)."""
    from pearl_fluid.tasks import make_task_family

    return make_task_family(
        {"name": "ball_lift", "max_episode_steps": max_episode_steps, **options}
    )


def task_sets(family: Any, n: int, task_seed: int) -> dict[str, list]:
    """``{"train": n tasks, "test": n held-out tasks}`` drawn with ``task_seed``."""
    if n < 1:
        raise ValueError(f"need n >= 1 tasks per split, got {n}")
    return {split: family.sample(n, split, task_seed) for split in ("train", "test")}


def band_fraction(heights: np.ndarray, target: float, band: float = BAND) -> float:
    """Fraction of the post-reset heights (T + 1,) m with |c - c*| <= band (skips t = 0)."""
    h = np.asarray(heights, dtype=np.float64)[1:]
    return float(np.mean(np.abs(h - target) <= band)) if h.size else float("nan")


def machine() -> str:
    """A one-line description of the machine (CPU count, platform)."""
    return (
        f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPU cores, {platform.system()}"
    )


def write_json(path: str | Path, payload: Mapping[str, Any]) -> Path:
    """Write ``payload`` (plus a UTC time stamp) as indented JSON; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"written_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()), **payload}
    path.write_text(json.dumps(data, indent=2, default=_to_builtin))
    return path


def plot_snapshots(
    rows: Mapping[str, Mapping[str, Any]], path: Path, times: tuple[float, ...] = (1, 3, 5, 8)
) -> Path:
    """Rendered frames at ``times`` (s), one row per episode of ``rows`` (name -> episode with
    ``frames`` and ``times``, as ``run_vector_episodes`` returns it), to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), len(times), figsize=(2.2 * len(times), 2.3 * len(rows)),
                             dpi=100, squeeze=False)  # fmt: skip
    for r, (name, ep) in enumerate(rows.items()):
        dt = float(ep["times"][1] - ep["times"][0]) if len(ep["times"]) > 1 else 1.0
        for c, t in enumerate(times):
            k = min(round(t / dt), len(ep["frames"]) - 1)
            ax = axes[r, c]
            ax.imshow(ep["frames"][k])
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"t = {k * dt:.1f} s", fontsize=9)
            if c == 0:
                ax.set_ylabel(name, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _to_builtin(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if hasattr(x, "as_dict"):
        return x.as_dict()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
