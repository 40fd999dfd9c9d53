"""Benchmark: how fast BallLift plays and renders at the training and the display resolution.

For the training solver (``n_grid`` 48, the CPU default) and the ``display`` preset
(``conf/experiment/display.yaml``: its ``sim.solver`` and ``task.params.render_width``), one
BallLift env on ball_lift train task 0 is reset, advanced ``--warmup`` control steps with the
PD controller (the jet and the particle count reach their steady state; this also compiles
the kernels), then timed over ``--steps`` steps of the play loop: ``env.step``, ``env.render``
and the conversion to the GUI's image, as ``pearl_fluid.envs.play.play`` runs them (without
the window itself, whose ``show`` costs well under a ms).

Printed per row: particles in the box, env steps per second of ``step`` alone, ms per frame of
``render`` in each fluid style, and the play loop's rate (steps per second with the default
``water`` frame every step: what a person at the window sees). A second table times
``render_scene`` alone on the last state of each solver at several frame widths.

A third table times ``render_scene_3d`` (the 3D software renderer) on a synthetic 3D scene:
``--particles3d`` particles at the spacing of a 64-cell box (a pool on the floor, a jet, a jelly
blob), the ball and the tube, at several frame widths (4:3 frames); its first frame, which
builds the cached box layers, is timed apart. ``--only3d`` skips the BallLift rows (no Taichi).

Run on ONE Taichi thread and one BLAS thread by default (``--threads``), as on the shared
2-core machine. Every number is given twice, from the wall clock and from this process's CPU
time: where other jobs share the cores the first is stretched, the second is about what a quiet
machine's wall clock would read. Compare rows of one run.

Usage:
    python experiments/bench_display.py               # about 45 s
    python experiments/bench_display.py --threads 0   # all cores
    python experiments/bench_display.py --only3d      # the 3D renderer alone, a few s
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STYLES = ("water", "speed", "particles")


def clock():
    """(wall, process CPU) seconds as an array: on the shared machine other jobs stretch the
    wall time, the CPU time of this one-thread process is what a quiet machine would take."""
    import numpy as np

    return np.array([time.perf_counter(), time.process_time()])


def display_preset() -> dict:
    """The ``display`` preset's solver overrides and frame width, from its YAML file."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(ROOT / "conf" / "experiment" / "display.yaml")
    return {
        "solver": OmegaConf.to_container(cfg.sim.solver),
        "render_width": int(cfg.task.params.render_width),
    }


def time_play_loop(env, controller, warmup: int, steps: int) -> dict:
    """Warm ``env`` up, then time ``steps`` play-loop steps; returns the row's numbers."""
    import numpy as np

    from pearl_fluid.envs.ball_lift_core import hud_lines
    from pearl_fluid.envs.play import to_gui_image

    obs, info = env.reset(seed=0)
    for _ in range(warmup):
        obs, _, term, trunc, info = env.step(controller.act(obs, info))
        if term or trunc:
            obs, info = env.reset()
    t_step, t_render = [], {s: [] for s in STYLES}
    t_gui, particles = [], []
    for _ in range(steps):
        t0 = clock()
        obs, reward, term, trunc, info = env.step(controller.act(obs, info))
        t_step.append(clock() - t0)
        hud = hud_lines(env.sim, 0, float(reward))
        for style in STYLES:
            t0 = clock()
            frame = env.sim.frame(0, hud, style=style)
            t_render[style].append(clock() - t0)
            if style == "water":
                t0 = clock()
                to_gui_image(frame)
                t_gui.append(clock() - t0)
        particles.append(len(env.sim.solver.particles(0)["x"]))
        if term or trunc:
            obs, info = env.reset()
    # (wall, cpu) -> per-step means and per-frame medians of each clock.
    step = np.mean(t_step, axis=0)
    loop = step + np.mean(t_render["water"], axis=0) + np.mean(t_gui, axis=0)
    return {
        "particles": int(np.mean(particles)),
        "steps_per_s": 1.0 / step,
        "render_ms": {s: 1e3 * np.median(t, axis=0) for s, t in t_render.items()},
        "loop_steps_per_s": 1.0 / loop,
        "frame_shape": frame.shape,
    }


def time_widths(env, widths, repeats: int) -> dict:
    """Median (wall, cpu) ms of a frame per (style, width) on ``env``'s current state."""
    import numpy as np

    sim = env.sim
    out = {}
    for width in widths:
        sim.config.render_width = width  # read by frame() only; no recompilation
        for style in STYLES:
            ts = []
            for _ in range(repeats):
                t0 = clock()
                sim.frame(0, [], style=style)
                ts.append(clock() - t0)
            out[(style, width)] = 1e3 * np.median(ts, axis=0)
    return out


def scene3d(n_particles: int, seed: int = 0) -> dict:
    """A synthetic 3D BallLift state in a 1 m box: ``render_scene_3d`` keyword arguments.

    Particles at the rest spacing of a 64-cell box: a round pool on the floor holds most of
    them, a jet 5 cm wide rises from the tube to the ball, a jelly blob sits on the pool.
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    s = 1.0 / 64
    n_jet, n_jelly = n_particles // 20, n_particles // 20
    n_pool = n_particles - n_jet - n_jelly
    # The pool: a lattice disc of radius 0.45 m, as deep as the count asks.
    xs = np.arange(s / 2, 1.0, s)
    column = np.stack(np.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    disc = column[np.linalg.norm(column - 0.5, axis=1) < 0.45]
    layers = -(-n_pool // len(disc))
    y = np.repeat((np.arange(layers) + 0.5) * s, len(disc))[:n_pool]
    pool = np.column_stack([np.tile(disc[:, 0], layers)[:n_pool], y,
                            np.tile(disc[:, 1], layers)[:n_pool]])  # fmt: skip
    r, a = 0.025 * np.sqrt(rng.uniform(size=n_jet)), rng.uniform(0, 2 * np.pi, n_jet)
    jet = np.column_stack([0.45 + r * np.cos(a), rng.uniform(0.2, 0.55, n_jet),
                           0.5 + r * np.sin(a)])  # fmt: skip
    jelly = rng.normal(0.0, 0.04, (n_jelly, 3)) + np.array([0.75, layers * s + 0.05, 0.3])
    x = np.concatenate([pool, jet, jelly]).astype(np.float32)
    v = np.zeros_like(x)
    v[n_pool : n_pool + n_jet, 1] = 3.0
    material = np.repeat([0, 0, 1], [n_pool, n_jet, n_jelly])
    turn = 0.4
    return {
        "domain": (1.0, 1.0, 1.0),
        "particles": {"x": x, "v": v, "material": material},
        "ball": {"pos": (0.45, 0.62, 0.5), "radius": 0.07,
                 "orientation": (np.cos(turn), 0.3 * np.sin(turn), 0.9 * np.sin(turn), 0.0)},
        "tube": {"base": (0.45, 0.0, 0.5), "axis": (0.1, 1.0, 0.0), "length": 0.2,
                 "radius": 0.035},
        "target_height": 0.7,
        "hud": ["T 1.24S  H 0.62M", "R 0.81"],
    }  # fmt: skip


def time_render3d(n_particles: int, widths, repeats: int) -> dict:
    """(wall, cpu) ms of ``render_scene_3d`` per (style, width): the first frame (which
    builds the cached box layers) and the median of ``repeats`` frames after it."""
    import numpy as np

    from pearl_fluid.sim.render3d import STYLES as STYLES_3D
    from pearl_fluid.sim.render3d import render_scene_3d

    scene = scene3d(n_particles)
    out = {}
    for width in widths:
        for style in STYLES_3D:
            t0 = clock()
            render_scene_3d(**scene, width_px=width, style=style)
            first = clock() - t0
            ts = []
            for _ in range(repeats):
                t0 = clock()
                render_scene_3d(**scene, width_px=width, style=style)
                ts.append(clock() - t0)
            out[(style, width)] = (1e3 * first, 1e3 * np.median(ts, axis=0))
    return out


def print_render3d(table: dict, n_particles: int, widths, threads) -> None:
    from pearl_fluid.sim.render3d import STYLES as STYLES_3D

    print(f"render_scene_3d ms per frame (wall / CPU; {threads} thread(s)), synthetic scene of "
          f"{n_particles} particles, ball and tube; first frame in brackets")  # fmt: skip
    head = f"{'style':9s} " + " ".join(f"{f'{w}x{round(0.75 * w)}':>22s}" for w in widths)
    print(head)
    print("-" * len(head))
    pair = lambda v: f"{v[0]:5.1f}/{v[1]:5.1f}"  # noqa: E731 - (wall, cpu) cell
    for style in STYLES_3D:
        cells = []
        for w in widths:
            first, median = table[(style, w)]
            cells.append(f"{pair(median)} [{first[0]:5.1f}]")
        print(f"{style:9s} " + " ".join(f"{c:>22s}" for c in cells))


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1, help="Taichi and BLAS threads, 0 = all")
    parser.add_argument("--warmup", type=int, default=25, help="PD steps before timing")
    parser.add_argument("--steps", type=int, default=15, help="timed play-loop steps per row")
    parser.add_argument("--widths", type=int, nargs="+", default=[256, 512, 768])
    parser.add_argument("--repeats", type=int, default=9, help="renders per width and style")
    parser.add_argument("--particles3d", type=int, default=20000, help="3D scene's particles")
    parser.add_argument("--widths3d", type=int, nargs="+", default=[320, 640, 960])
    parser.add_argument("--only3d", action="store_true", help="only the 3D renderer's table")
    args = parser.parse_args(argv)
    if args.threads:
        # Before NumPy is imported: OpenBLAS reads it once, at load time.
        os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = str(args.threads)
    threads = args.threads or "all"
    table3d = time_render3d(args.particles3d, args.widths3d, args.repeats)
    if args.only3d:
        print_render3d(table3d, args.particles3d, args.widths3d, threads)
        return []

    from pearl_fluid.envs.controllers import PDController
    from pearl_fluid.sim.runtime import init_taichi
    from pearl_fluid.tasks import make_task_family

    init_taichi("cpu", threads=args.threads or 0)
    display = display_preset()
    setups = [("training", {"solver": {}, "render_width": 512}), ("display", display)]
    rows, widths = [], {}
    start = time.perf_counter()
    for name, setup in setups:
        family = make_task_family(
            {"name": "ball_lift", "solver": setup["solver"], "render_width": setup["render_width"]}
        )
        env = family.make_env(family.sample(1, "train", 0)[0])
        n_grid = env.sim.solver_config.n_grid
        timed = time_play_loop(env, PDController(env), args.warmup, args.steps)
        rows.append({"preset": name, "n_grid": n_grid, **timed})
        widths[(name, n_grid)] = time_widths(env, args.widths, args.repeats)
        env.close()

    wall = time.perf_counter() - start
    print(f"BallLift play loop (cpu, {threads} thread(s), train task 0, PD controller, "
          f"{args.warmup} warm-up + {args.steps} timed steps; {wall:.0f} s)")  # fmt: skip
    print("Each number: wall / CPU time of this process (steps/s, ms per frame).")
    cols = ("steps/s", "water ms", "speed ms", "dots ms")
    head = (f"{'preset':9s} {'n_grid':>6s} {'frame':>9s} {'particles':>9s} "
            + " ".join(f"{c:>11s}" for c in cols) + f" {'play steps/s':>12s}")  # fmt: skip
    print(head)
    print("-" * len(head))
    pair = lambda v, f: f"{v[0]:{f}}/{v[1]:{f}}"  # noqa: E731 - (wall, cpu) cell
    for r in rows:
        h, w = r["frame_shape"][:2]
        ms = r["render_ms"]
        print(f"{r['preset']:9s} {r['n_grid']:6d} {f'{w}x{h}':>9s} {r['particles']:9d} "
              f"{pair(r['steps_per_s'], '5.1f'):>11s} {pair(ms['water'], '5.1f'):>11s} "
              f"{pair(ms['speed'], '5.1f'):>11s} {pair(ms['particles'], '5.1f'):>11s} "
              f"{pair(r['loop_steps_per_s'], '5.1f'):>12s}")  # fmt: skip
    print()
    print("ms per frame (median, wall / CPU) by frame width, on each solver's last state")
    head = f"{'preset':9s} {'n_grid':>6s} {'style':9s} "
    head += " ".join(f"{w:>11d}" for w in args.widths)
    print(head)
    print("-" * len(head))
    for (name, n_grid), table in widths.items():
        for style in STYLES:
            cells = " ".join(f"{pair(table[(style, w)], '5.1f'):>11s}" for w in args.widths)
            print(f"{name:9s} {n_grid:6d} {style:9s} {cells}")
    print()
    print_render3d(table3d, args.particles3d, args.widths3d, threads)
    return rows


if __name__ == "__main__":
    main()
