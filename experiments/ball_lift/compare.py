"""Compare finished BallLift meta-training runs: a table and two figures for docs/results.md.

Reads each run directory's ``summary.json`` (its final meta-test on held-out simulators) and
``metrics.csv`` (periodic evaluation), and prints per run: the algorithm and seed, env and
gradient steps, wall time, the held-out meta-test return by trajectory k = 1..K, after
adaptation as a share of the maximum return (11 per step), and the ratio to the random-action
reference (``--random``, the held-out mean of ``experiments/ball_lift/controllers.py``).
``--figures DIR`` draws the held-out evaluation return against env steps for every run
(``meta_learning_curves.png``) and the meta-test return against k (``meta_adaptation.png``).

Usage::

    python experiments/ball_lift/compare.py RUN_DIR [RUN_DIR ...] --figures docs/figures/results
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pearl_fluid.train.logging import read_metrics
from pearl_fluid.train.plots import adaptation_curve, compare_runs

#: The reward's bound per step: w_c + w_v = 10 + 1 (BallLiftConfig defaults).
MAX_REWARD_PER_STEP = 11.0


def load_run(run_dir: Path) -> dict:
    """The summary, config horizon and metrics rows of one finished run."""
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file():
        raise FileNotFoundError(f"{run_dir} has no summary.json (not a finished run?)")
    summary = json.loads(summary_path.read_text())
    if "meta_test" not in summary:
        raise ValueError(f"{summary_path} has no meta_test entry")
    return {"summary": summary, "rows": read_metrics(run_dir / "metrics.csv")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="finished run directories")
    parser.add_argument("--horizon", type=int, default=250, help="steps per episode")
    parser.add_argument(
        "--random", type=float, default=482.0, help="held-out return of random actions"
    )
    parser.add_argument("--figures", type=Path, default=None, help="write the PNGs here")
    args = parser.parse_args()
    runs = {}
    for d in args.runs:
        run = load_run(d)
        s = run["summary"]
        runs[f"{s['algo']} s{s['seed']}"] = run
    max_return = MAX_REWARD_PER_STEP * args.horizon
    header = (
        f"{'run':<16} {'env steps':>9} {'grad steps':>10} {'wall min':>8} "
        f"{'meta-test by k (held-out)':>28} {'% of max':>8} {'x random':>8}"
    )
    print(header)
    print("-" * len(header))
    for label, run in runs.items():
        s, mt = run["summary"], run["summary"]["meta_test"]
        by_k = " / ".join(f"{r:.0f}" for r in mt["return_by_episode"])
        after = mt["return_posterior"]
        print(
            f"{label:<16} {s['env_steps']:>9} {s['grad_steps']:>10} "
            f"{s['wall_time_s'] / 60:>8.1f} {by_k:>28} {after / max_return:>8.1%} "
            f"{after / args.random:>8.2f}"
        )
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        curves = compare_runs(
            {k: r["rows"] for k, r in runs.items()},
            args.figures / "meta_learning_curves.png",
            title="BallLift, held-out simulators, after adaptation",
        )
        adapt = adaptation_curve(
            {k: r["summary"]["meta_test"] for k, r in runs.items()},
            args.figures / "meta_adaptation.png",
            title="BallLift meta-test on held-out simulators",
        )
        print(f"figures: {curves}, {adapt}")


if __name__ == "__main__":
    main()
