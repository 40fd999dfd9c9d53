"""BallLift reference controllers and MPC ceilings on matched tasks, under both rewards.

Every controller plays the same simulators with the same reset seeds: ``--n-tasks`` tasks of
the ``ball_lift`` train split and as many of the held-out split (``common.task_sets``), one
episode each of ``--steps`` steps, reset seed ``--seed + i`` for task i (train tasks first).
The controllers:

- ``random``, ``constant`` (the best action of a 3 x 3 lattice on the train tasks), ``pd``:
  ``pearl_fluid.envs.controllers``, all tasks in one batched solver;
- ``mpc_fair`` and ``mpc_oracle``: ``pearl_fluid.envs.mpc`` (CEM over exact clones of the
  simulator; ``oracle`` clones share the future turbulence, ``fair`` ones draw their own),
  one task after another in one env with planning envs.

Columns, each under the project's reward (height tolerance 0.1 m) and under the seed's (height
tolerance = the largest reachable error; the velocity term is the same in both): return and %
of the maximum ``(w_c + w_v) * steps``; % of the ``--steps`` steps with the ball centre within
``--band`` of the target (steps lost to an early exit count as outside); % of episodes in
which the ball leaves the box; mean |height error| (m, over the steps the ball is in the box).

The work is split in parts so that two processes share the 2-core machine, and every episode
is written as soon as it ends (a rerun skips the episodes already in ``--out-dir``)::

    python experiments/ball_lift/ceilings.py --part baselines
    python experiments/ball_lift/ceilings.py --part mpc_oracle --video &
    python experiments/ball_lift/ceilings.py --part mpc_fair --video
    python experiments/ball_lift/ceilings.py --part report

``report`` prints the table, writes ``ceilings.json`` (every episode's metrics, the settings,
the wall times) and ``ceilings_height.png`` (ball height vs time, train and held-out task 0)
into ``--figures`` (default ``docs/figures/results/ceilings``).
"""

from __future__ import annotations

import argparse
import json
import math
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
    MPC_SETTINGS,
    init_taichi,
    machine,
    make_family,
    task_sets,
    write_json,
)

BASELINES = ("random", "constant", "pd")
MPC_PARTS = {"mpc_fair": "fair", "mpc_oracle": "oracle"}
ROWS = (*BASELINES, *MPC_PARTS)


def episode_metrics(ep: dict, task: dict, sim: Any, band: float) -> dict[str, Any]:
    """Scores of one episode under both rewards (module docstring)."""
    from pearl_fluid.envs.ball_lift_spec import reward_constants

    cfg = sim.config
    h = np.asarray(ep["heights"], dtype=np.float64)[1:]
    r = np.asarray(ep["rewards"], dtype=np.float64)
    rv = np.asarray(ep["reward_velocity"], dtype=np.float64)
    target = float(task["target_height"])
    left = bool(ep["ball_left_box"])
    n_c, _ = reward_constants(task, sim.domain, sim.ball_floor, None, cfg.reward_speed_tolerance)
    arg = np.clip(math.e - n_c * (h - target) ** 2, 1.0, math.e)
    seed_r = cfg.reward_weight_height * np.log(arg) + rv
    if left and len(seed_r):  # the exit step earns nothing under either reward
        seed_r[-1] = 0.0
    inside = h[:-1] if left else h
    err = np.abs(inside - target)
    return {
        "return": float(r.sum()),
        "return_seed": float(seed_r.sum()),
        "band_fraction": float(np.mean(err <= band)) if len(h) else math.nan,
        "band_fraction_of_horizon": float(np.sum(err <= band) / max(len(h), 1)),
        "left_box": left,
        "mean_abs_error": float(err.mean()) if len(err) else math.nan,
        "steps": len(r),
        "heights": h.round(4).tolist(),
    }


def _store(path: Path, key: str, record: dict) -> None:
    data = json.loads(path.read_text()) if path.exists() else {}
    data[key] = record
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))
    tmp.replace(path)


def run_baselines(args: argparse.Namespace, family: Any, tasks: list, splits: list) -> None:
    """random, constant and pd on every task in one batched solver."""
    from controllers import search_constant

    from pearl_fluid.envs.controllers import ConstantController, PDController, RandomController
    from pearl_fluid.envs.episodes import run_vector_episodes

    out = Path(args.out_dir) / "baselines.json"
    train = [t for t, s in zip(tasks, splits) if s == "train"]
    t0 = time.perf_counter()
    search = search_constant(family, train, 3, 100, args.seed)
    print(f"constant: best {search['best_action'].tolist()} ({time.perf_counter() - t0:.0f} s)")
    venv = family.make_vector_env(tasks)
    make = {
        "random": lambda i: RandomController(seed=args.seed + i),
        "constant": lambda i: ConstantController(action=search["best_action"]),
        "pd": lambda i: PDController(venv, index=i),
    }
    for name in BASELINES:
        t0 = time.perf_counter()
        eps = run_vector_episodes([make[name](i) for i in range(len(tasks))], venv, args.seed,
                                  args.steps)  # fmt: skip
        wall = time.perf_counter() - t0
        for i, ep in enumerate(eps):
            rec = episode_metrics(ep, dict(tasks[i]), venv.sim, args.band)
            rec.update(split=splits[i], task_index=i, seed=args.seed + i, wall_s=wall / len(eps))
            if name == "constant":
                rec["action"] = search["best_action"].tolist()
            _store(out, f"{name}/{i}", rec)
        print(f"  {name}: {wall:.0f} s", flush=True)


def run_mpc(args: argparse.Namespace, part: str, tasks: list, splits: list) -> None:
    """One MPC mode on every task, one episode after another; each episode stored at once."""
    from pearl_fluid.envs.episodes import run_episode
    from pearl_fluid.envs.mpc import MPCConfig, MPCController, make_mpc_env
    from pearl_fluid.envs.video import write_video

    mode = MPC_PARTS[part]
    cfg = MPCConfig(
        mode=mode,
        horizon=args.horizon,
        candidates=args.candidates if mode == "oracle" else args.fair_candidates,
        draws=args.draws if mode == "fair" else 1,
        rounds=args.rounds,
        elites=args.elites,
        hold=args.hold,
    )
    out = Path(args.out_dir) / f"{part}.json"
    done = json.loads(out.read_text()) if out.exists() else {}
    env = make_mpc_env(tasks[0], {"max_episode_steps": args.steps}, cfg)
    mpc = MPCController(env, config=cfg)
    order = range(len(tasks)) if args.tasks is None else args.tasks
    for i in order:
        task = tasks[i]
        if f"{part}/{i}" in done:
            continue
        env.set_task(task)
        record = args.video and i == 0
        t0 = time.perf_counter()
        ep = run_episode(mpc, env, args.seed + i, args.steps, render=record)
        wall = time.perf_counter() - t0
        if record:
            fps = round(1 / env.sim.step_duration)
            write_video(Path(args.figures) / f"{part}.mp4", ep["frames"], fps)
        rec = episode_metrics(ep, dict(task), env.sim, args.band)
        rec.update(split=splits[i], task_index=i, seed=args.seed + i, wall_s=wall,
                   settings=mpc.summary())  # fmt: skip
        _store(out, f"{part}/{i}", rec)
        print(f"  {part} task {i} ({splits[i]}): return {rec['return']:.0f}, "
              f"band {100 * rec['band_fraction']:.0f} %, left {rec['left_box']}, "
              f"{wall:.0f} s", flush=True)  # fmt: skip


def summarise(records: dict[str, dict], max_return: float) -> list[dict]:
    """Rows per controller and split (means over the tasks)."""
    rows = []
    for name in ROWS:
        for split in ("train", "test"):
            sel = [r for k, r in records.items() if k.split("/")[0] == name and r["split"] == split]
            if not sel:
                continue

            def get(key: str, sel: list = sel) -> np.ndarray:
                return np.array([float(r[key]) for r in sel])

            rows.append(
                {
                    "controller": name,
                    "split": split,
                    "n": len(sel),
                    "return": float(get("return").mean()),
                    "return_std": float(get("return").std()),
                    "share": float(get("return").mean() / max_return),
                    "return_seed": float(get("return_seed").mean()),
                    "share_seed": float(get("return_seed").mean() / max_return),
                    "band": float(get("band_fraction_of_horizon").mean()),
                    "left_box": float(get("left_box").mean()),
                    "mean_abs_error": float(np.nanmean(get("mean_abs_error"))),
                    "wall_s": float(get("wall_s").mean()),
                }
            )
    return rows


def markdown(rows: list[dict], max_return: float, band: float) -> str:
    """The rows as a Markdown table."""
    lines = [
        f"| controller | split | tasks | return | % of max ({max_return:.0f}) | seed's reward: "
        f"return | % of max | time within {100 * band:.0f} cm | ball left the box | "
        "mean abs height error | wall s per episode |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        split = "held-out" if r["split"] == "test" else "train"
        lines.append(
            f"| {r['controller']} | {split} | {r['n']} | {r['return']:.0f} +- "
            f"{r['return_std']:.0f} | {100 * r['share']:.1f} % | {r['return_seed']:.0f} | "
            f"{100 * r['share_seed']:.1f} % | {100 * r['band']:.1f} % | "
            f"{100 * r['left_box']:.0f} % | {r['mean_abs_error']:.3f} m | {r['wall_s']:.0f} |"
        )
    return "\n".join(lines)


def plot_traces(records: dict[str, dict], tasks: list, path: Path, dt: float) -> Path:
    """Ball height vs time, rows = controllers, columns = train / held-out task 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in ROWS if any(k.startswith(n + "/") for k in records)]
    fig, axes = plt.subplots(len(names), 2, figsize=(8.0, 1.9 * len(names)), dpi=100,
                             sharex=True, sharey=True, squeeze=False)  # fmt: skip
    for row, name in enumerate(names):
        for col, split in enumerate(("train", "test")):
            ax = axes[row, col]
            keys = [
                k for k, r in records.items() if k.startswith(name + "/") and r["split"] == split
            ]
            if not keys:
                ax.set_visible(False)
                continue
            rec = records[min(keys, key=lambda k: records[k]["task_index"])]
            h = np.asarray(rec["heights"])
            ax.plot(dt * np.arange(1, len(h) + 1), h, lw=1.2, color="tab:blue")
            ax.axhline(tasks[rec["task_index"]]["target_height"], color="tab:red", ls="--", lw=1.0)
            label = "held-out" if split == "test" else "train"
            end = ", ball left the box" if rec["left_box"] else ""
            ax.set_title(f"{name}, {label} task {rec['task_index']}: return "
                         f"{rec['return']:.0f}{end}", fontsize=8)  # fmt: skip
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel("height (m)")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def report(args: argparse.Namespace, family: Any, tasks: list) -> dict:
    """Merge the parts, print the table, write the JSON and the trace figure."""
    records: dict[str, dict] = {}
    for part in ("baselines", *MPC_PARTS):
        path = Path(args.out_dir) / f"{part}.json"
        if path.exists():
            records.update(json.loads(path.read_text()))
    cfg = family.config
    max_return = (cfg.reward_weight_height + cfg.reward_weight_velocity) * args.steps
    rows = summarise(records, max_return)
    table = markdown(rows, max_return, args.band)
    print(table)
    figures = Path(args.figures)
    png = plot_traces(records, tasks, figures / "ceilings_height.png", cfg.control_period)
    payload = {
        # the parts' commands, without the machine's paths (--out-dir / --figures)
        "command": "python experiments/ball_lift/ceilings.py --part "
        + "{baselines,mpc_oracle,mpc_fair,report}",
        "machine": machine(),
        "args": {k: v for k, v in vars(args).items() if k not in ("out_dir", "figures")},
        "max_return": max_return,
        "rows": rows,
        "table": table,
        "episodes": {
            k: {kk: vv for kk, vv in r.items() if kk != "heights"} for k, r in records.items()
        },
        "tasks": [dict(t.as_dict()) for t in tasks],
        "figure": png.name,
    }
    write_json(figures / "ceilings.json", payload)
    return payload


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--part", required=True, choices=("baselines", *MPC_PARTS, "report"))
    p.add_argument("--n-tasks", type=int, default=6, help="tasks per split")
    p.add_argument("--task-seed", type=int, default=0)
    p.add_argument("--seed", type=int, default=100, help="reset seed of task 0")
    p.add_argument("--steps", type=int, default=250)
    p.add_argument("--band", type=float, default=BAND)
    oracle, fair = MPC_SETTINGS["oracle"], MPC_SETTINGS["fair"]
    p.add_argument("--horizon", type=int, default=oracle["horizon"], help="MPC: planned steps")
    p.add_argument("--candidates", type=int, default=oracle["candidates"],
                   help="MPC oracle: sequences per round")  # fmt: skip
    p.add_argument("--fair-candidates", type=int, default=fair["candidates"],
                   help="MPC fair: sequences per round")  # fmt: skip
    p.add_argument("--draws", type=int, default=fair["draws"], help="MPC fair: turbulence draws")
    p.add_argument("--rounds", type=int, default=oracle["rounds"], help="MPC: CEM rounds")
    p.add_argument("--elites", type=int, default=oracle["elites"], help="MPC: CEM elites")
    p.add_argument("--hold", type=int, default=oracle["hold"],
                   help="MPC: steps each perturbation is held")  # fmt: skip
    p.add_argument("--video", action="store_true", help="MPC: MP4 of train task 0")
    p.add_argument(
        "--tasks", type=int, nargs="+", default=None, help="MPC: these task indices, in order"
    )
    p.add_argument("--out-dir", default="outputs/ceilings", help="per-episode records")
    p.add_argument("--figures", default="docs/figures/results/ceilings")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    if args.n_tasks < 1 or args.steps < 1 or not args.band > 0:
        p.error("--n-tasks and --steps must be >= 1 and --band > 0")
    if args.tasks is not None and not all(0 <= i < 2 * args.n_tasks for i in args.tasks):
        p.error(f"--tasks must be indices in [0, {2 * args.n_tasks - 1}] (train tasks first)")
    Path(args.out_dir).mkdir(parents=True, exist_ok=True)
    Path(args.figures).mkdir(parents=True, exist_ok=True)
    init_taichi("cpu", args.threads)
    family = make_family(args.steps)
    sets = task_sets(family, args.n_tasks, args.task_seed)
    tasks = sets["train"] + sets["test"]
    splits = ["train"] * len(sets["train"]) + ["test"] * len(sets["test"])
    if args.part == "baselines":
        run_baselines(args, family, tasks, splits)
    elif args.part == "report":
        report(args, family, tasks)
    else:
        run_mpc(args, args.part, tasks, splits)


if __name__ == "__main__":
    main()
