"""The reference controllers on sampled ``ball_lift_3d`` tasks: a table of their returns.

    python -m pearl_fluid.tasks.ball_lift_3d_controllers --tasks 4 --steps 250

Samples ``--tasks`` training tasks (task seed 0) and as many held-out test tasks (task seed
1000, the config's ``task.test_seed``), builds one ``BallLift3D`` and plays one episode per
task and controller (reset seed = the task's index): ``pd``, ``random`` and the constant
zero action (the tube stands still, upright). It prints, per controller and split, the mean
return, the mean episode length, how many episodes ended with the ball out of the box, and
the share of steps with the ball within 5 cm of its target, then the env steps per second
after the build (one CPU thread; the resets and their 0.2 s warm-ups included).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from pearl_fluid.envs.controllers import ConstantController, PDController, RandomController
from pearl_fluid.envs.episodes import run_episode
from pearl_fluid.tasks.ball_lift_3d import BallLift3DFamily


def compare(n_tasks: int = 4, steps: int = 250) -> tuple[list[dict[str, Any]], dict[str, float]]:
    """One episode per task, split and controller (module docstring).

    Args:
        n_tasks: tasks per split.
        steps: steps per episode (at most the family's horizon, 250).

    Returns:
        (rows, timing): one row per (controller, split) with ``controller``, ``split``,
        ``returns`` (list), ``lengths`` (list), ``exits`` (int), ``within_5cm`` (share of
        steps); timing ``{"build_s", "episodes_s", "steps"}`` (wall seconds, env steps).
    """
    family = BallLift3DFamily(max_episode_steps=steps)
    splits = {
        "train": family.sample(n_tasks, "train", 0),
        "test": family.sample(n_tasks, "test", 1000),
    }
    t0 = time.perf_counter()
    env = family.make_env(splits["train"][0])
    env.reset(seed=0)  # the first reset compiles the solver's kernels
    t1 = time.perf_counter()
    factories = {
        "pd": lambda k: PDController(env),
        "random": lambda k: RandomController(env, seed=k),
        "zero": lambda k: ConstantController(env, action=np.zeros(4)),
    }
    rows = []
    for name, make in factories.items():
        for split, tasks in splits.items():
            row: dict[str, Any] = {"controller": name, "split": split, "returns": []}
            row.update(lengths=[], exits=0, within_5cm=0.0)
            near = 0
            for k, task in enumerate(tasks):
                env.set_task(task)
                ep = run_episode(make(k), env, seed=k, max_steps=steps)
                row["returns"].append(ep["return"])
                row["lengths"].append(len(ep["rewards"]))
                row["exits"] += int(ep["ball_left_box"])
                near += int(np.sum(np.abs(ep["heights"][1:] - task["target_height"]) < 0.05))
            row["within_5cm"] = near / max(sum(row["lengths"]), 1)
            rows.append(row)
    t2 = time.perf_counter()
    n_steps = float(sum(sum(r["lengths"]) for r in rows))
    return rows, {"build_s": t1 - t0, "episodes_s": t2 - t1, "steps": n_steps}


def main(argv: list[str] | None = None) -> None:
    """Print the table (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", type=int, default=4, help="tasks per split")
    parser.add_argument("--steps", type=int, default=250, help="steps per episode")
    args = parser.parse_args(argv)
    from pearl_fluid.sim.runtime import init_taichi

    init_taichi("cpu", threads=1)
    rows, timing = compare(args.tasks, args.steps)
    print(f"| controller | split | mean return (of {11 * args.steps}) | mean length | exits "
          "| within 5 cm |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['controller']} | {r['split']} | {np.mean(r['returns']):.1f} | "
            f"{np.mean(r['lengths']):.0f} | {r['exits']}/{len(r['returns'])} | "
            f"{100 * r['within_5cm']:.1f} % |"
        )
    n, wall = timing["steps"], timing["episodes_s"]
    print(
        f"build and first reset {timing['build_s']:.0f} s; {n:.0f} env steps in {wall:.0f} s: "
        f"{n / wall:.1f} steps/s"
    )


if __name__ == "__main__":
    main()
