"""Learning curves of BallLift runs against the task's maximum and the ceilings, with the
plateau test of the study.

Reads each run's ``metrics.csv`` (the periodic evaluation: ``eval/test_return_posterior`` on
held-out simulators and ``eval/train_return_posterior`` on training simulators, after
adaptation) and draws both against env steps, one line per run, with the maximum return and
the reference rows of ``ceilings.json`` (best constant action and MPC oracle, inside the
training ranges) as horizontal lines. Prints, per run, the last evaluation and the plateau
test: a run has reached its plateau when the last 20 % of its env steps added less than 3 %
to its held-out return (``plateau``; the return is smoothed over ``--window`` evaluations
first, because one evaluation of 4 held-out tasks is noisy).

Usage::

    python experiments/ball_lift/curves.py <runs>/pearl_s0 <runs>/sac_s0 \\
        --labels "PEARL" "sac" --out docs/figures/results/learning_curves.png
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pearl_fluid.train.logging import read_metrics

MAX_RETURN = 11.0 * 250
CEILINGS = Path(__file__).resolve().parents[2] / "docs/figures/results/ceilings/ceilings.json"


def eval_curve(run: Path, key: str = "eval/test_return_posterior") -> tuple[np.ndarray, ...]:
    """(env steps, returns) of the rows of ``metrics.csv`` that hold ``key``."""
    rows = [r for r in read_metrics(run / "metrics.csv") if r.get(key) not in (None, "")]
    steps = np.array([float(r["env_steps"]) for r in rows])
    values = np.array([float(r[key]) for r in rows])
    return steps, values


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` points (fewer at the start)."""
    c = np.cumsum(np.insert(np.asarray(values, dtype=np.float64), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def plateau(
    steps: np.ndarray, values: np.ndarray, window: int = 3, tail: float = 0.2, gain: float = 0.03
) -> dict[str, float | bool]:
    """The plateau test: did the last ``tail`` of the env steps add less than ``gain`` (a
    fraction) to the smoothed return?

    Returns:
        ``start`` and ``end`` (smoothed returns at the start of the tail and at the end),
        ``relative_gain`` ((end - start) / |start|) and ``plateau``.
    """
    if len(steps) < 2:
        raise ValueError("the plateau test needs at least two evaluations")
    s = smooth(values, window)
    cut = steps[-1] - tail * (steps[-1] - steps[0])
    k = int(np.searchsorted(steps, cut))  # first evaluation inside the tail
    start, end = float(s[max(k - 1, 0)]), float(s[-1])
    rel = (end - start) / max(abs(start), 1e-9)
    return {"start": start, "end": end, "relative_gain": rel, "plateau": rel < gain}


def reference_lines(path: Path = CEILINGS) -> dict[str, float]:
    """Returns of the best constant action and the MPC oracle on the training simulators."""
    if not path.exists():
        return {}
    rows = json.loads(path.read_text())["rows"]
    names = {"constant": "best constant", "mpc_oracle": "MPC oracle"}
    return {
        names[r["controller"]]: float(r["return"])
        for r in rows
        if r["controller"] in names and r["split"] == "train"
    }


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--labels", nargs="+", help="one legend label per run (default: dir name)")
    p.add_argument("--window", type=int, default=3, help="evaluations in the smoothing window")
    p.add_argument("--out", help="PNG of the curves")
    args = p.parse_args(argv)
    runs = [Path(r) for r in args.runs]
    labels = args.labels or [r.name for r in runs]
    if len(labels) != len(runs):
        p.error("give one label per run")
    print(
        "| run | env steps | held-out return | train return | last 20 % of steps added | plateau |"
    )
    print("|---|---|---|---|---|---|")
    curves = {}
    for run, label in zip(runs, labels):
        steps, test = eval_curve(run)
        _, train = eval_curve(run, "eval/train_return_posterior")
        curves[label] = (steps, test, train)
        if len(steps) < 2:
            print(f"| {label} | {int(steps[-1]) if len(steps) else 0} | too few evaluations |||")
            continue
        pl = plateau(steps, test, args.window)
        share = 100 * test[-1] / MAX_RETURN
        print(
            f"| {label} | {int(steps[-1])} | {test[-1]:.0f} ({share:.1f} %) | {train[-1]:.0f} | "
            f"{100 * pl['relative_gain']:+.1f} % | {'yes' if pl['plateau'] else 'no'} |"
        )
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
        for ax, (col, title) in zip(axes, ((1, "held-out simulators"), (2, "training simulators"))):
            for label, curve in curves.items():
                ax.plot(curve[0] / 1000, curve[col], marker=".", label=label)
            ax.axhline(MAX_RETURN, color="k", lw=0.8)
            ax.text(0, MAX_RETURN * 0.97, "maximum", fontsize=7, va="top")
            for name, value in reference_lines().items():
                ax.axhline(value, color="gray", ls="--", lw=0.8)
                ax.text(0, value, name, fontsize=7, va="bottom")
            ax.set_ylim(0, MAX_RETURN * 1.02)
            ax.set_xlabel("env steps (thousands)")
            ax.set_title(title, fontsize=9)
        axes[0].set_ylabel("return after adaptation (project's reward)")
        axes[1].legend(fontsize=7)
        fig.tight_layout()
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.out, dpi=120)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
