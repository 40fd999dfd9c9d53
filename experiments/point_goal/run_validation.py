"""The point_goal validation of the trainer: PEARL vs multi-task SAC vs the oracle SAC.

Trains each algorithm with ``experiment=point_goal`` (the same budget for all three) over
several training seeds, one run at a time, single-threaded; meta-tests every run on the
held-out goals with PEARL's protocol (``pearl_fluid.train.meta_test``: trajectory 1 with
z ~ prior, then z ~ posterior of all context so far, deterministic actions) over several
evaluation seeds; and prints the table of docs/pearl.md ("Validation"):

- return of trajectory k = 1, 2, 3, K per algorithm (mean over training seeds, evaluation seeds
  and the held-out goals), the k = K mean of every training seed, and its spread;
- the issue's target ("at least 90 % of the oracle") for negative returns in both readings: the
  normalised score (R - R_origin) / (R_oracle - R_origin) >= 0.9, R_origin = -20 (staying at
  the origin for 20 steps at 1 m from the goal), the primary one of the validation (it does not
  move with the SAC temperature, docs/pearl.md), and the cost ratio (PEARL >= oracle / 0.9, at
  most 1/0.9 of the oracle's cost), reported next to it.

Existing run directories (with ``summary.json``) are reused, so a second call only re-tests;
``--figures DIR`` also draws the adaptation plot (return vs k) and the learning curves.

Usage (2-core CPU; a training run of the default experiment takes 3-6 min)::

    OMP_NUM_THREADS=1 .venv/bin/python experiments/point_goal/run_validation.py \
        --root outputs/pg_val --pearl-seeds 0 1 2 --baseline-seeds 0 1 \
        --figures docs/figures/train
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pearl_fluid.config import compose
from pearl_fluid.train.logging import read_metrics
from pearl_fluid.train.meta_test import meta_test
from pearl_fluid.train.meta_train import meta_train
from pearl_fluid.train.plots import adaptation_curve, compare_runs

#: Return of staying at the origin: 20 steps at distance 1 m (radius of the goal circle).
R_ORIGIN = -20.0
ALGOS = ("pearl", "sac", "sac_oracle")


def train(root: Path, algo: str, seed: int, overrides: list[str]) -> dict[str, Any]:
    """Train one run (or reuse a finished one) and return its summary.

    Args:
        root: parent of the run directories (``<root>/<algo>_s<seed>``).
        algo: ``pearl`` | ``sac`` | ``sac_oracle``.
        seed: training seed.
        overrides: extra Hydra overrides (the same for every algorithm).

    Returns:
        ``summary.json`` of the run.
    """
    run_dir = root / f"{algo}_s{seed}"
    if (run_dir / "summary.json").exists():
        return json.loads((run_dir / "summary.json").read_text())
    t0 = time.perf_counter()
    summary = meta_train(
        compose(
            [
                "experiment=point_goal",
                f"algo={algo}",
                f"seed={seed}",
                f"run_dir={run_dir}",
                "logger.progress=false",
                *overrides,
            ]
        )
    )
    print(
        f"trained {algo} seed {seed}: {summary['grad_steps']} grad steps, "
        f"{summary['wall_time_s']:.0f} s in the run, {time.perf_counter() - t0:.0f} s in all",
        flush=True,
    )
    return summary


def evaluate(run_dir: Path, eval_seeds: list[int], k: int) -> np.ndarray:
    """Meta-test a run on the held-out goals once per evaluation seed.

    Args:
        run_dir: the trained run.
        eval_seeds: seeds of the prior z / posterior samples and resets.
        k: trajectories per goal (K).

    Returns:
        Returns, shape (len(eval_seeds), num_goals, K).
    """
    out = []
    for s in eval_seeds:
        mt_dir = run_dir / f"meta_test_k{k}_seed{s}"
        file = mt_dir / "meta_test.json"
        if not file.exists():
            meta_test(
                compose(
                    [
                        "experiment=point_goal",
                        f"checkpoint={run_dir}",
                        f"seed={s}",
                        f"run_dir={mt_dir}",
                        f"meta_test.num_episodes={k}",
                        "logger.plots=false",
                        "logger.video=false",
                    ]
                )
            )
        out.append(json.loads(file.read_text())["returns"])
    return np.asarray(out, dtype=np.float64)


def exploration_trajectories(run_dir: Path, eval_seed: int, k: int) -> int:
    """``num_exp_traj_eval`` of a run's meta-test (written by :func:`evaluate`)."""
    file = run_dir / f"meta_test_k{k}_seed{eval_seed}" / "meta_test.json"
    return int(json.loads(file.read_text())["num_exp_traj_eval"])


def main() -> None:
    """Train, meta-test, print the table (and draw the figures)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, default=Path("outputs/pg_val"), help="run directories")
    p.add_argument("--pearl-seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--baseline-seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--eval-seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--k", type=int, default=8, help="meta-test trajectories per goal")
    p.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    p.add_argument("--figures", type=Path, default=None, help="write the two PNGs here")
    p.add_argument("overrides", nargs="*", help="Hydra overrides for every training run")
    args = p.parse_args()
    torch.set_num_threads(1)
    args.root.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, Any]] = {}
    for algo in args.algos:
        seeds = args.pearl_seeds if algo == "pearl" else args.baseline_seeds
        per_seed, walls, grads, curves = [], [], [], []
        for seed in seeds:
            summary = train(args.root, algo, seed, args.overrides)
            r = evaluate(args.root / f"{algo}_s{seed}", args.eval_seeds, args.k)
            per_seed.append(r.mean(axis=(0, 1)))  # (K,) mean over eval seeds and goals
            walls.append(summary["wall_time_s"])  # inside the run (summary.json)
            grads.append(summary["grad_steps"])
            curves.append(read_metrics(args.root / f"{algo}_s{seed}" / "metrics.csv"))
        by_k = np.asarray(per_seed)  # (seeds, K)
        table[algo] = {
            "num_exp_traj_eval": exploration_trajectories(
                args.root / f"{algo}_s{seeds[0]}", args.eval_seeds[0], args.k
            ),
            "seeds": seeds,
            "by_k": by_k.mean(axis=0),
            "by_k_std": by_k.std(axis=0),
            "final_by_seed": by_k[:, -1],
            "wall_s": walls,
            "grad_steps": grads,
            "curves": curves,
        }
    ks = range(args.k)  # every trajectory k = 1..K
    print(
        f"\nheld-out goals, K = {args.k}, eval seeds {args.eval_seeds}; overrides {args.overrides}"
    )
    print(
        "| algo | " + " | ".join(f"k={k + 1}" for k in ks) + " | k=K by training seed | "
        "spread (std) | grad steps | wall_time_s |"
    )
    print("|---|" + "---|" * (len(ks) + 4))
    for algo, t in table.items():
        cells = " | ".join(f"{t['by_k'][k]:.2f}" for k in ks)
        seeds = ", ".join(f"{v:.2f}" for v in t["final_by_seed"])
        walls = ", ".join(f"{w:.0f}" for w in t["wall_s"])
        print(
            f"| {algo} | {cells} | {seeds} | {t['by_k_std'][-1]:.2f} | "
            f"{t['grad_steps'][0]} | {walls} |"
        )
    if "pearl" in table and "sac_oracle" in table:
        pearl, oracle = table["pearl"]["by_k"][-1], table["sac_oracle"]["by_k"][-1]
        norm = (pearl - R_ORIGIN) / (oracle - R_ORIGIN)
        print(
            f"\nPEARL k=K {pearl:.2f}; oracle {oracle:.2f}; normalised score {norm:.3f} -> "
            f"target (normalised score >= 0.9) {'MET' if norm >= 0.9 else 'NOT met'}; cost "
            f"ratio reading: threshold oracle/0.9 = {oracle / 0.9:.2f} -> "
            f"{'met' if pearl >= oracle / 0.9 else 'not met'} (oracle/pearl {oracle / pearl:.3f})"
        )
        per_seed = (table["pearl"]["final_by_seed"] - R_ORIGIN) / (oracle - R_ORIGIN)
        print("normalised score by PEARL training seed: " + ", ".join(f"{v:.3f}" for v in per_seed))
        if "sac" in table:
            print(f"PEARL - SAC at k=K: {pearl - table['sac']['by_k'][-1]:.2f}")
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        res = {
            f"{a} ({len(t['seeds'])} seeds)": {
                "return_by_episode": t["by_k"].tolist(),
                "return_by_episode_std": t["by_k_std"].tolist(),
                "num_exp_traj_eval": t["num_exp_traj_eval"],
            }
            for a, t in table.items()
        }
        adaptation_curve(
            res,
            args.figures / "point_goal_adaptation.png",
            "point_goal: held-out goals (mean over training seeds)",
        )
        compare_runs(
            {f"{a} seed {s}": c for a, t in table.items() for s, c in zip(t["seeds"], t["curves"])},
            args.figures / "point_goal_learning.png",
            title="point_goal: held-out return during training (k = 3, 1 exploration traj.)",
        )
        print(f"figures in {args.figures}")


if __name__ == "__main__":
    main()
