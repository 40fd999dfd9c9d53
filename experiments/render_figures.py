"""The rendering figures of docs/envs.md and the README, regenerated from the simulator.

Writes into ``--out`` (default ``docs/figures/envs/``):

- ``ball_lift_frame.png``: train task 0 of ``ball_lift`` after 12 control steps (0.48 s)
  under the PD controller, reset seed 0, at the training resolution (n_grid 48) and the
  default 512-px frame (the README's figure).
- ``ball_lift_resolution.png``: the same task, seed and controller after ``--steps`` control
  steps at the training resolution (left) and at the ``display`` preset
  (``conf/experiment/display.yaml``, right), both drawn 512 px wide.
- ``ball_lift_styles.png``: the display-resolution frame of the previous figure in the three
  fluid styles, ``water``, ``speed`` and ``particles``.

The two resolutions are two simulations: the jet is turbulent, so after the same simulated
time their water and ball differ in detail, not in kind.

Usage:
    python experiments/render_figures.py               # about 1 min on one thread
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def run_pd(solver: dict, steps: int, width: int):
    """A BallLift env on train task 0, advanced ``steps`` PD steps from reset seed 0."""
    from pearl_fluid.envs.controllers import PDController
    from pearl_fluid.tasks import make_task_family

    family = make_task_family({"name": "ball_lift", "solver": solver, "render_width": width})
    env = family.make_env(family.sample(1, "train", 0)[0])
    controller = PDController(env)
    obs, info = env.reset(seed=0)
    reward = 0.0
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(controller.act(obs, info))
        if term or trunc:
            raise RuntimeError(f"the episode ended before step {steps}; pick fewer --steps")
    return env, float(reward)


def frames(env, reward: float, label: str, styles) -> list:
    """Frames of ``env`` in ``styles``, its HUD plus a line naming the solver resolution."""
    from pearl_fluid.envs.ball_lift_core import hud_lines

    hud = [*hud_lines(env.sim, 0, reward), label]
    return [env.sim.frame(0, hud, style=s) for s in styles]


def side_by_side(images, gap: int = 8):
    """Images (H, W, 3) of one height in a row, separated by ``gap`` dark pixel columns."""
    import numpy as np

    sep = np.full((images[0].shape[0], gap, 3), 8, dtype=np.uint8)
    parts = []
    for i, img in enumerate(images):
        parts += [sep, img] if i else [img]
    return np.concatenate(parts, axis=1)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "figures" / "envs"))
    parser.add_argument("--steps", type=int, default=16, help="control steps of the comparison")
    parser.add_argument("--width", type=int, default=512, help="frame width in px")
    parser.add_argument("--threads", type=int, default=1, help="Taichi threads, 0 = all")
    args = parser.parse_args(argv)
    if args.threads:
        os.environ["OPENBLAS_NUM_THREADS"] = str(args.threads)

    import imageio.v3 as iio
    from omegaconf import OmegaConf

    from pearl_fluid.sim.runtime import init_taichi

    init_taichi("cpu", threads=args.threads or 0)
    display = OmegaConf.to_container(
        OmegaConf.load(ROOT / "conf" / "experiment" / "display.yaml").sim.solver
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = {}

    env, reward = run_pd({}, 12, args.width)
    written["frame"] = out / "ball_lift_frame.png"
    iio.imwrite(written["frame"], env.render())
    env.close()

    panels, n_grids = [], []
    for solver in ({}, display):
        env, reward = run_pd(solver, args.steps, args.width)
        n = env.sim.solver_config.n_grid
        n_grids.append(n)
        panels.append(frames(env, reward, f"N_GRID {n}", ("water", "speed", "particles")))
        env.close()
    written["resolution"] = out / "ball_lift_resolution.png"
    iio.imwrite(written["resolution"], side_by_side([p[0] for p in panels]))
    written["styles"] = out / "ball_lift_styles.png"
    iio.imwrite(written["styles"], side_by_side(panels[1]))
    for key, path in written.items():
        print(f"{key:10s} {path}")
    print(f"n_grid {n_grids[0]} vs {n_grids[1]} after {args.steps} steps")
    return written


if __name__ == "__main__":
    main()
