"""Estimate the wall time of a full meta-training run from a timed short run of the same preset.

A short run (``train.num_iterations=2 train.eval_every=2``, everything else as in the preset)
writes per-phase seconds to ``metrics.csv``: ``time/initial_s`` (initial collection on every
training task plus the field auto-encoder, iteration 0), then per iteration
``time/collect_s``, ``time/train_s`` and, on evaluation iterations, ``time/eval_s``; and
``summary.json`` holds the run's total wall time (which adds the final meta-test, checkpoints
and set-up). The full run repeats the same per-iteration work (collection and update costs do
not grow with the buffer, whose samples are fixed-size), so::

    T_full = initial + N * (collect + train) + ceil(N / eval_every) * eval + rest

with ``rest`` = the short run's total minus its timed phases (set-up, final meta-test,
checkpoints), N and eval_every those of the full preset. If the full preset takes ``s`` times
as many gradient steps per iteration as the short run, ``--train-scale s`` scales ``train``
(the update rate does not depend on the step count).

Usage::

    python experiments/ball_lift/budget.py outputs/ball_lift_budget --iterations 25 \
        --eval-every 5 --train-scale 2
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any


def estimate(
    run_dir: str | Path, iterations: int, eval_every: int, train_scale: float = 1.0
) -> dict[str, Any]:
    """The estimate (module docstring) from a short run's ``metrics.csv`` and ``summary.json``.

    Args:
        run_dir: the short run's directory.
        iterations: N of the full preset (>= 1).
        eval_every: evaluation period of the full preset (>= 1).
        train_scale: gradient steps per iteration of the full preset / of the short run.

    Returns:
        dict of the measured phase seconds and ``estimate_s`` / ``estimate_min``.
    """
    if not train_scale > 0:
        raise ValueError(f"train_scale must be > 0, got {train_scale}")
    if iterations < 1 or eval_every < 1:
        raise ValueError(f"iterations and eval_every must be >= 1, got {iterations}, {eval_every}")
    run_dir = Path(run_dir)
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    if not rows:
        raise ValueError(f"{run_dir}/metrics.csv has no rows")

    def col(row: dict, key: str) -> float:
        v = row.get(key, "")
        return float(v) if v not in ("", None) else 0.0

    initial = sum(col(r, "time/initial_s") for r in rows)
    iters = [r for r in rows if col(r, "iteration") >= 1]
    if not iters:
        raise ValueError(f"{run_dir}/metrics.csv has no training iteration")
    collect = sum(col(r, "time/collect_s") for r in iters) / len(iters)
    train = sum(col(r, "time/train_s") for r in iters) / len(iters)
    per_iter = collect + train_scale * train
    evals = [col(r, "time/eval_s") for r in iters if col(r, "time/eval_s") > 0]
    eval_s = sum(evals) / len(evals) if evals else 0.0
    summary = json.loads((run_dir / "summary.json").read_text())
    total = float(summary.get("wall_time_s", 0.0))
    timed = initial + sum(
        col(r, "time/collect_s") + col(r, "time/train_s") + col(r, "time/eval_s") for r in iters
    )
    rest = max(total - timed, 0.0)
    est = initial + iterations * per_iter + math.ceil(iterations / eval_every) * eval_s + rest
    return {
        "short_run_total_s": total,
        "initial_s": initial,
        "per_iteration_s": per_iter,
        "collect_s": collect,
        "train_s": train,
        "train_scale": train_scale,
        "eval_s": eval_s,
        "rest_s": rest,
        "iterations": iterations,
        "eval_every": eval_every,
        "estimate_s": est,
        "estimate_min": est / 60.0,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Print the estimate for a run directory (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--eval-every", type=int, default=10)
    p.add_argument("--train-scale", type=float, default=1.0)
    args = p.parse_args(argv)
    out = estimate(args.run_dir, args.iterations, args.eval_every, args.train_scale)
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
