"""BallLift study, part 2: reference controllers on training and held-out simulators.

Evaluates the three reference controllers of ``pearl_fluid.envs.controllers`` on ``--n-tasks``
tasks of the ``ball_lift`` train split and as many of the held-out test split (one episode of
``--steps`` steps per task, reset seed ``--seed + i`` for env i):

- ``random``: a = tanh(N(0, I)) per step;
- ``constant``: ONE action for every task, the best on the TRAIN tasks of a ``--grid`` x
  ``--grid`` lattice over [-1, 1]^2 (each point scored by its mean return over the train tasks
  in ``--search-steps``-step episodes, all points and tasks in one batched solver). A constant
  acceleration drives the tube to its speed, position and angle limits, so the 3 x 3 lattice
  {-1, 0, 1}^2 already holds every qualitatively different constant policy;
- ``pd``: the hand-written feedback controller (its default gains);
- ``pd_issue4``: the same controller with the gains it had before this study (``PD_ISSUE4``),
  to show what the retuning changed.

Printed and written (``--out-dir``, default ``docs/figures/results``): a Markdown table with,
per controller and split, the mean +- std episode return, its share of the maximum return
(``(w_c + w_v) * steps``) and the mean fraction of time the ball centre is within ``--band`` of
the target; ``controllers.json`` (every return and band fraction, the grid-search scores,
seeds, machine, wall time); ``controllers_height.png`` (ball height vs time with the target
line, train and held-out task 0, one row per controller: the seed's Figures 6 to 8); and with
``--video`` one MP4 per controller of train task 0 (``controller_<name>.mp4``, the first
``--video-steps`` steps, default 100 = 4 s, to keep the committed files small) and
``controllers_snapshots.png`` (rendered frames of train task 0 at 1, 3, 5 and 8 s).

Usage (the numbers in docs/results_history.md)::

    python experiments/ball_lift/controllers.py --n-tasks 6 --video

The envs run single-threaded (``--threads 1``): bitwise reproducible on one CPU.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:  # common.py sits next to this file
    sys.path.insert(0, HERE)

from common import (  # noqa: E402
    BAND,
    band_fraction,
    init_taichi,
    machine,
    make_family,
    plot_snapshots,
    task_sets,
    write_json,
)

NAMES = ("random", "constant", "pd", "pd_issue4")

#: The PD gains of issue 4 (before this study), for the before/after comparison: the jet
#: offset saturated at ball radius + half the outlet + 2 cm, and the tube leaned with the drift.
PD_ISSUE4 = {"k_off": 10.0, "k_lean": -0.1, "reach_margin": 0.02}


def search_constant(family: Any, tasks: list, grid: int, steps: int, seed: int) -> dict:
    """Score every action of the ``grid`` x ``grid`` lattice on all ``tasks`` in one batch.

    Returns:
        ``{"actions": (G*G, 2), "mean_returns": (G*G,), "best_action": (2,),
        "best_return": float}`` (returns over ``steps``-step episodes, mean over tasks).
    """
    from pearl_fluid.envs.controllers import ConstantController
    from pearl_fluid.envs.episodes import run_vector_episodes

    axis = np.linspace(-1.0, 1.0, grid)
    cands = np.array([(a, b) for a in axis for b in axis], dtype=np.float32)
    venv = family.make_vector_env([t for _ in cands for t in tasks])
    ctrls = [ConstantController(action=c) for c in cands for _ in tasks]
    # Every grid point sees the same reset seeds on the same tasks (seed + task index).
    seeds = [seed + i for _ in cands for i in range(len(tasks))]
    eps = run_vector_episodes(ctrls, venv, seeds, max_steps=steps)
    venv.close()
    scores = np.array(
        [
            np.mean([e["return"] for e in eps[k * len(tasks) : (k + 1) * len(tasks)]])
            for k in range(len(cands))
        ]
    )
    best = int(np.argmax(scores))
    return {
        "actions": cands,
        "mean_returns": scores,
        "best_action": cands[best],
        "best_return": float(scores[best]),
    }


def evaluate(
    family: Any, sets: dict, best_action: np.ndarray, seed: int, steps: int, video: bool
) -> dict[str, list[dict]]:
    """Run every controller on train + test tasks (one batch); returns name -> episodes."""
    from pearl_fluid.envs.controllers import ConstantController, PDController, RandomController
    from pearl_fluid.envs.episodes import run_vector_episodes

    tasks = sets["train"] + sets["test"]
    venv = family.make_vector_env(tasks)
    n = len(tasks)
    make = {
        "random": lambda i: RandomController(seed=seed + i),
        "constant": lambda i: ConstantController(action=best_action),
        "pd": lambda i: PDController(venv, index=i),
        "pd_issue4": lambda i: PDController(
            venv,
            index=i,
            k_off=PD_ISSUE4["k_off"],
            k_lean=PD_ISSUE4["k_lean"],
            max_offset=tasks[i]["ball_radius"]
            + 0.5 * tasks[i]["outlet_width"]
            + PD_ISSUE4["reach_margin"],
        ),
    }
    out: dict[str, list[dict]] = {}
    for name in NAMES:
        t0 = time.perf_counter()
        eps = run_vector_episodes(
            [make[name](i) for i in range(n)], venv, seed, steps, render_envs=(0,) if video else ()
        )
        print(f"  {name}: {time.perf_counter() - t0:.0f} s", flush=True)
        # Offsets so that a split's episode seeds follow the BatchedEnv convention.
        for i, e in enumerate(eps):
            e["split"] = "train" if i < len(sets["train"]) else "test"
            e["seed"] = seed + i
        out[name] = eps
    return out


def summarise(results: dict[str, list[dict]], max_return: float, band: float) -> list[dict]:
    """Per controller and split: mean/std return, share of the maximum, band fraction."""
    rows = []
    for name, eps in results.items():
        for split in ("train", "test"):
            sel = [e for e in eps if e["split"] == split]
            rets = np.array([e["return"] for e in sel])
            bands = np.array([band_fraction(e["heights"], e["target_height"], band) for e in sel])
            rows.append(
                {
                    "controller": name,
                    "split": split,
                    "n": len(sel),
                    "mean_return": float(rets.mean()),
                    "std_return": float(rets.std()),
                    "share_of_max": float(rets.mean() / max_return),
                    "band_fraction": float(bands.mean()),
                    "returns": rets.tolist(),
                    "band_fractions": bands.tolist(),
                }
            )
    return rows


def markdown_table(rows: list[dict], max_return: float, band: float) -> str:
    """The summary rows as a Markdown table."""
    lines = [
        f"| controller | split | tasks | return (mean +- std) | % of max ({max_return:.0f}) | "
        f"time within {band * 100:.0f} cm |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        split = "held-out" if r["split"] == "test" else "train"
        lines.append(
            f"| {r['controller']} | {split} | {r['n']} | {r['mean_return']:.0f} +- "
            f"{r['std_return']:.0f} | {100 * r['share_of_max']:.1f} % | "
            f"{100 * r['band_fraction']:.1f} % |"
        )
    return "\n".join(lines)


def plot_traces(results: dict[str, list[dict]], path: Path) -> Path:
    """Height vs time with the target, rows = controllers, columns = train / held-out task 0."""
    results = {k: v for k, v in results.items() if k in ("random", "constant", "pd")}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 2, figsize=(8.0, 2.0 * len(results)), dpi=100,
                             sharex=True, sharey=True, squeeze=False)  # fmt: skip
    for row, (name, eps) in enumerate(results.items()):
        for col, split in enumerate(("train", "test")):
            ax = axes[row, col]
            e = next(x for x in eps if x["split"] == split)
            ax.plot(e["times"], e["heights"], lw=1.2, color="tab:blue")
            ax.axhline(e["target_height"], color="tab:red", ls="--", lw=1.0)
            label = "held-out" if split == "test" else "train"
            ax.set_title(f"{name}, {label} task 0: return {e['return']:.0f}", fontsize=9)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel("ball height (m)")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the study (module docstring); returns the JSON payload."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-tasks", type=int, default=6, help="tasks per split")
    p.add_argument("--task-seed", type=int, default=0, help="seed of family.sample")
    p.add_argument("--seed", type=int, default=100, help="reset seed of env 0")
    p.add_argument("--steps", type=int, default=250, help="steps per episode (0.04 s each)")
    p.add_argument("--grid", type=int, default=3, help="constant: lattice points per axis")
    p.add_argument("--search-steps", type=int, default=100, help="constant: steps per score")
    p.add_argument("--band", type=float, default=BAND, help="band around the target (m)")
    p.add_argument("--video", action="store_true", help="one MP4 per controller (train task 0)")
    p.add_argument("--video-steps", type=int, default=100, help="steps per MP4 (small files)")
    p.add_argument("--out-dir", default="docs/figures/results")
    p.add_argument("--arch", default="cpu", choices=("cpu", "cuda"))
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    for name in ("n_tasks", "steps", "search_steps", "grid"):
        if getattr(args, name) < (2 if name == "grid" else 1):
            p.error(f"--{name.replace('_', '-')} is too small: {getattr(args, name)}")
    if not args.band > 0:
        p.error(f"--band must be > 0 m, got {args.band}")

    t_start = time.perf_counter()
    init_taichi(args.arch, args.threads)
    family = make_family(args.steps)
    sets = task_sets(family, args.n_tasks, args.task_seed)
    cfg = family.config
    max_return = (cfg.reward_weight_height + cfg.reward_weight_velocity) * args.steps
    print(f"constant: {args.grid}x{args.grid} grid on {args.n_tasks} train tasks", flush=True)
    t0 = time.perf_counter()
    search = search_constant(family, sets["train"], args.grid, args.search_steps, args.seed)
    print(f"  best {search['best_action'].tolist()} ({time.perf_counter() - t0:.0f} s)")
    print("evaluating", flush=True)
    results = evaluate(family, sets, search["best_action"], args.seed, args.steps, args.video)
    rows = summarise(results, max_return, args.band)
    table = markdown_table(rows, max_return, args.band)
    print(table)
    out = Path(args.out_dir)
    png = plot_traces(results, out / "controllers_height.png")
    videos = {}
    if args.video:
        rows = {k: v[0] for k, v in results.items() if k in ("random", "constant", "pd")}
        snaps = plot_snapshots(rows, out / "controllers_snapshots.png")
        videos["snapshots_png"] = str(snaps)
        from pearl_fluid.envs.video import write_video

        fps = round(1.0 / cfg.control_period)
        for name, eps in results.items():
            if name == "pd_issue4":
                continue
            clip = eps[0]["frames"][: args.video_steps + 1]
            videos[name] = str(write_video(out / f"controller_{name}.mp4", clip, fps))
    wall = time.perf_counter() - t_start
    payload = {
        "command": "python experiments/ball_lift/controllers.py " + " ".join(argv or sys.argv[1:]),
        "args": vars(args),
        "machine": machine(),
        "wall_s": round(wall, 1),
        "max_return": max_return,
        "reward": {
            "height_tolerance_m": cfg.reward_height_tolerance,
            "speed_tolerance_m_s": cfg.reward_speed_tolerance,
            "w_c": cfg.reward_weight_height,
            "w_v": cfg.reward_weight_velocity,
        },
        "tasks": {k: [t.as_dict() for t in v] for k, v in sets.items()},
        "constant_search": search,
        "rows": rows,
        "table": table,
        "figure": str(png),
        "videos": videos,
    }
    write_json(out / "controllers.json", payload)
    print(f"wrote {png}, {out / 'controllers.json'} {list(videos.values())}; wall {wall:.0f} s")
    return payload


if __name__ == "__main__":
    main()
