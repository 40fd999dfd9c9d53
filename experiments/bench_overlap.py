"""Benchmark: wall time per meta-training iteration, collection overlapped with the updates
(``train.overlap=true``: the simulator and the learner each on a core) against one core doing
both in turn (the default), at the same env steps and updates per iteration.

Each run is a real training run of ``experiment=ball_lift_cpu`` (2,000 env steps from 4
simulators and 2,000 PEARL updates per iteration, one Taichi thread and one torch thread per
process) in its own subprocess and a temporary run directory, with what does not belong to
an iteration's steady state turned off or shrunk: no periodic evaluation, plots, video or
logger, a checkpoint only at the end, a 2-epoch auto-encoder and a one-task final meta-test.
An iteration's wall time is the difference of ``time/total_s`` between consecutive rows of
``metrics.csv``; the table gives the median over iterations 2..K (iteration 1 of an overlapped
run waits for its first collection, which nothing overlaps). Runs alternate between the two
modes, the order flipping every round.

The two modes run the same schedule; their data differ (the overlapped run collects with
weights one iteration older, pearl_fluid/train/collector.py), so only the time is compared.
Both cores must be free for the overlapped side to show its gain.

Usage:
    python experiments/bench_overlap.py                   # 1 round, 5 iterations per run
    python experiments/bench_overlap.py --rounds 2 --iterations 6
    python experiments/bench_overlap.py --extra train.num_train_steps_per_itr=1000
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEADY = [
    "experiment=ball_lift_cpu",
    "train.eval_every=100000",
    "train.num_eval_train_tasks=0",
    "train.num_eval_test_tasks=0",
    "train.checkpoint_every=100000",
    "logger.mode=disabled",
    "logger.progress=false",
    "logger.video=false",
    "logger.plots=false",
    "ae.epochs=2",
    "meta_test.num_tasks=1",
    "meta_test.num_episodes=1",
]
# As pearl-fluid-train does: the runtime (seeds, threads, Taichi) first, then the run.
RUN = """import sys
from pearl_fluid.config import compose
from pearl_fluid.train.factories import init_runtime
from pearl_fluid.train.meta_train import meta_train
cfg = compose(sys.argv[1:])
init_runtime(cfg)
meta_train(cfg)
"""


def run_once(overlap: bool, iterations: int, extra: list[str], out: Path) -> dict[str, float]:
    """One training run; returns the medians of its steady iterations."""
    from pearl_fluid.train.logging import read_metrics

    run_dir = out / f"{'overlap' if overlap else 'sequential'}_{time.monotonic_ns()}"
    args = [
        *STEADY,
        f"train.num_iterations={iterations}",
        f"train.overlap={str(overlap).lower()}",
        f"run_dir={run_dir}",
        *extra,
    ]
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", RUN, *args], cwd=ROOT, check=True)
    total = time.perf_counter() - t0
    rows = [r for r in read_metrics(run_dir / "metrics.csv") if int(r["iteration"]) >= 1]
    total_s = [float(r["time/total_s"]) for r in rows]
    wall = [b - a for a, b in itertools.pairwise(total_s)]
    steady = rows[1:]

    def med(key: str) -> float:
        values = [float(r[key]) for r in steady if r.get(key) not in (None, "")]
        return statistics.median(values) if values else float("nan")

    return {
        "iteration_s": statistics.median(wall),
        "collect_s": med("time/collect_s"),
        "train_s": med("time/train_s"),
        "collector_busy_s": med("time/collector_busy_s"),
        "env_steps": float(rows[-1]["env_steps"]) - float(rows[0]["env_steps"]),
        "process_s": total,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=1, help="runs per mode")
    parser.add_argument("--iterations", type=int, default=5, help="iterations per run (>= 3)")
    parser.add_argument("--extra", nargs="*", default=[], help="more config overrides")
    args = parser.parse_args(argv)
    if args.iterations < 3:
        parser.error("--iterations must be >= 3 (iterations 2..K are timed)")
    results: dict[bool, list[dict[str, float]]] = {False: [], True: []}
    with tempfile.TemporaryDirectory(prefix="pearl-fluid-bench-overlap-") as tmp:
        for r in range(args.rounds):
            for overlap in (False, True) if r % 2 == 0 else (True, False):
                res = run_once(overlap, args.iterations, list(args.extra), Path(tmp))
                results[overlap].append(res)
                mode = "overlap" if overlap else "sequential"
                print(f"round {r + 1} {mode}: {res['iteration_s']:.1f} s per iteration", flush=True)
    head = f"{'mode':<22}{'s / iteration':>15}{'collect s':>11}{'train s':>9}{'collector s':>13}"
    print("\n" + head + "\n" + "-" * len(head))
    summary = {}
    for overlap, label in ((False, "sequential (1 core)"), (True, "overlap (2 processes)")):
        rows = results[overlap]
        summary[overlap] = statistics.median(x["iteration_s"] for x in rows)
        cells = [
            statistics.median(x[k] for x in rows)
            for k in ("collect_s", "train_s", "collector_busy_s")
        ]
        busy = "-" if cells[2] != cells[2] else f"{cells[2]:.1f}"
        print(f"{label:<22}{summary[overlap]:>15.1f}{cells[0]:>11.1f}{cells[1]:>9.1f}{busy:>13}")
    print(f"ratio (overlap / sequential): {summary[True] / summary[False]:.2f}x")
    print(
        "(collect s: the sequential run's collection; for the overlapped run the learner's "
        "wait for the data. collector s: the collector process's own collection time.)"
    )


if __name__ == "__main__":
    main()
