"""Benchmark: BallLift env-steps per second, single env vs vector env, obs/render off and on.

For the single env (``BallLift``) and the vector env (``BallLiftVectorEnv``) at 1, 8 and 64
tasks (sampled from the ``ball_lift`` train split), all in ONE process, each env is reset,
advanced ``--warmup`` control steps with random actions (so the jet and the particle count
reach their steady state; this also compiles the kernels), then timed over ``--steps`` steps
in three modes:

- ``state``: observation without the sampled velocity field (``observe_field`` off),
- ``field``: with the 32 x 32 field (the default observation),
- ``field+render``: field, and env 0 rendered to an RGB frame every step.

Printed per row: env-steps per second (all envs of the batch together), that relative to the
single env, ms per ``step()`` call, and the share of the step spent outside the solver's
``run()`` (Python, reading the state, the field, reward, info, rendering): ``1 - solver time /
step time``, where the solver time is the wall time of ``Solver.run`` (its substep kernels and
their launches). Modes are timed in interleaved rounds, so load changes hit them alike.

Targets on the 2-core CPU: the outside share stays under 10 % in the default ``field`` mode,
and the vector env's throughput at 8 tasks, per environment step, is no worse than the single
env's (``vs single`` >= 1). On a GPU: 64 tasks step at least 30x faster in total than one
(``--arch cuda``).

Absolute numbers depend on the machine and its load (the 2-core box is shared by several
processes): compare rows of the same run.

With ``--rev REV`` it compares instead the working tree against another git revision of the
project on the BallLift training preset's settings (a 4-task vector env with the field
observation, one CPU thread): one worker process per side (``experiments/revisions.py``), each
warmed up on the same tasks, seeds and actions, then timed in alternating blocks of
``--steps`` env steps over ``--rounds`` rounds. Printed per side: env-steps/s (median over the
rounds, by wall clock and by the worker's CPU time), substeps per control step, particles per
env, and the ratio to the revision. ``--variants`` adds rows of the working tree with other
settings, to weigh each lever alone (e.g. ``fixed`` = fixed time step, ``unfused`` = one
launch per substep).

Usage:
    python experiments/bench_env.py                 # 1, 8, 64 tasks
    python experiments/bench_env.py --quick         # 1, 8 tasks, few steps
    python experiments/bench_env.py --arch cuda --tasks 1 64 256
    python experiments/bench_env.py --rev 7a214ec --variants fixed unfused fixed+unfused
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

if "--worker" not in sys.argv:  # a --rev worker imports pearl_fluid from its PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

MODES = ("state", "field", "field+render")


def time_env(env, n: int, steps: int, mode: str, rng: np.random.Generator) -> tuple[float, float]:
    """Run ``steps`` steps of ``env`` (single when n == 0, else a vector env of n) in ``mode``.

    Returns:
        (wall seconds, seconds inside ``Solver.run``).
    """
    sim = env.sim
    sim.config.observe_field = mode != "state"  # runtime switch; the obs space is not rebuilt
    render = mode == "field+render"
    shape = (2,) if n == 0 else (n, 2)
    solver0, t0 = sim.timing["solver"], time.perf_counter()
    for _ in range(steps):
        out = env.step(rng.uniform(-1, 1, size=shape))
        if render:
            env.render() if n == 0 else env.render(0)
        done = out[2] | out[3] if n else (out[2] or out[3])
        if np.any(done):
            if n == 0:
                env.reset()
            else:
                for i in np.flatnonzero(done):
                    env.reset_env(int(i))
    return time.perf_counter() - t0, sim.timing["solver"] - solver0


# Working-tree settings that isolate one lever each (BallLiftConfig fields).
VARIANTS = {
    "fixed": {"time_step": "fixed"},
    "unfused": {"solver": {"fuse_substeps": "off"}},
    "fixed+unfused": {"time_step": "fixed", "solver": {"fuse_substeps": "off"}},
}


def worker(args) -> None:
    """One side of ``--rev``: a vector env of ``--tasks`` tasks, timed on request."""
    from revisions import serve, take_stdout

    out = take_stdout()
    try:
        from pearl_fluid.sim.runtime import init_taichi
    except ImportError:  # a revision older than the one Taichi initialisation
        import taichi as ti

        ti.init(arch=ti.cpu, cpu_max_num_threads=1, default_fp=ti.f32, log_level=ti.WARN)
    else:
        init_taichi("cpu", threads=1)
    from pearl_fluid.envs.ball_lift_vector import BallLiftVectorEnv
    from pearl_fluid.tasks import make_task_family

    family = make_task_family("ball_lift")
    cfg = family.config
    for key, value in json.loads(args.worker_config).items():
        setattr(cfg, key, value)
    n = args.tasks[0]
    env = BallLiftVectorEnv(family.sample(n, "train", seed=0), cfg)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def steps(k: int) -> dict:
        solver = env.sim.solver
        t0, c0, s0 = time.perf_counter(), time.process_time(), env.sim.timing["solver"]
        subs = 0.0
        for _ in range(k):
            out = env.step(rng.uniform(-1, 1, size=(n, 2)))
            subs += float(np.mean(getattr(solver, "last_substeps", [0])))
            for i in np.flatnonzero(out[2] | out[3]):
                env.reset_env(int(i))
        return {
            "wall": time.perf_counter() - t0,
            "cpu": time.process_time() - c0,
            "solver": env.sim.timing["solver"] - s0,
            "substeps": subs / k if subs else round(cfg.control_period / solver.dt),
            "particles": float(np.mean(solver.particle_counts())),
        }

    import pearl_fluid

    steps(args.warmup_steps)
    print(f"worker {os.getpid()}: pearl_fluid from {Path(pearl_fluid.__file__).parent}")
    serve(lambda req: steps(int(req["steps"])), out)


def compare(args) -> list[dict]:
    """``--rev``: the working tree (and its ``--variants``) against a git revision."""
    from revisions import REPO, Worker, checkout, short_rev

    base = ["--worker", "--tasks", str(args.tasks[0]), "--warmup-steps", str(args.warmup)]
    sides = {f"rev {args.rev}": (checkout(args.rev), {})}
    sides[f"tree ({short_rev()}+)"] = (REPO, {})
    for name in args.variants:
        sides[f"tree, {name}"] = (REPO, VARIANTS[name])
    print(f"warming up {len(sides)} workers ({args.warmup} steps each) ...", file=sys.stderr)
    workers = {
        name: Worker(__file__, tree, [*base, "--worker-config", json.dumps(cfg)])
        for name, (tree, cfg) in sides.items()
    }
    blocks: dict[str, list[dict]] = {name: [] for name in workers}
    try:
        for r in range(args.rounds):
            for name, w in workers.items():
                blocks[name].append(w.call({"steps": args.steps}))
            print(f"round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    finally:
        for w in workers.values():
            w.close()
    n = args.tasks[0]
    rows = []
    for name, bl in blocks.items():
        rows.append(
            {
                "side": name,
                "env_steps_per_s": float(np.median([n * args.steps / b["wall"] for b in bl])),
                "env_steps_per_cpu_s": float(np.median([n * args.steps / b["cpu"] for b in bl])),
                "substeps": float(np.mean([b["substeps"] for b in bl])),
                "particles": float(np.mean([b["particles"] for b in bl])),
                "outside_share": float(np.mean([1 - b["solver"] / b["wall"] for b in bl])),
            }
        )
    ref = rows[0]
    print(
        f"\nBallLift vector env, {n} tasks, field observation, 1 CPU thread: {args.rounds} "
        f"rounds of {args.steps} steps per side, after {args.warmup} warm-up steps"
    )
    head = (
        f"{'side':24} {'env-steps/s':>11} {'per CPU-s':>9} {'ratio':>6} {'substeps':>8} "
        f"{'particles':>9} {'outside':>7}"
    )
    print(head + "\n" + "-" * len(head))
    for r in rows:
        r["ratio"] = r["env_steps_per_cpu_s"] / ref["env_steps_per_cpu_s"]
        print(
            f"{r['side']:24} {r['env_steps_per_s']:11.1f} {r['env_steps_per_cpu_s']:9.1f} "
            f"{r['ratio']:6.2f} {r['substeps']:8.1f} {r['particles']:9.0f} "
            f"{100 * r['outside_share']:6.1f}%"
        )
    print(
        "\nratio: env-steps per CPU-second over the revision's (the figure that load on other "
        "cores does not skew); substeps: per control step, mean over envs; outside: share of "
        "step() outside Solver.run."
    )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return rows


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", type=int, nargs="+", default=None)
    parser.add_argument("--steps", type=int, default=None, help="timed steps per row")
    parser.add_argument("--warmup", type=int, default=None, help="steps before timing")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--arch", choices=("cpu", "cuda"), default="cpu")
    parser.add_argument("--threads", type=int, default=0, help="CPU threads (0 = all)")
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    parser.add_argument("--rev", default=None, help="compare the working tree against REV")
    parser.add_argument("--variants", nargs="*", default=[], choices=sorted(VARIANTS))
    parser.add_argument("--rounds", type=int, default=5, help="--rev: timed blocks per side")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--worker-config", default="{}", help=argparse.SUPPRESS)
    parser.add_argument("--warmup-steps", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker(args)
    if args.rev:
        args.tasks = args.tasks or [4]
        args.steps = args.steps or 20
        args.warmup = args.warmup if args.warmup is not None else 40
        return compare(args)
    args.tasks = args.tasks or [1, 8, 64]
    if args.quick:
        args.tasks = [t for t in args.tasks if t <= 8] or [1]
    steps = args.steps or (6 if args.quick else 20)
    warmup = args.warmup if args.warmup is not None else (5 if args.quick else 15)

    from pearl_fluid.sim.runtime import init_taichi

    init_taichi(args.arch, threads=args.threads if args.arch == "cpu" else 0)
    from pearl_fluid.envs.ball_lift import BallLift
    from pearl_fluid.envs.ball_lift_vector import BallLiftVectorEnv
    from pearl_fluid.tasks import make_task_family

    family = make_task_family("ball_lift")
    cfg = family.config
    tasks = family.sample(max(args.tasks), "train", seed=0)
    rng = np.random.default_rng(0)
    rows = []
    runs = [("single", 0)] + [("vector", n) for n in args.tasks]
    for kind, n in runs:
        t_build = time.perf_counter()
        if kind == "single":
            env = BallLift(tasks[0], cfg)
            env.reset(seed=0)
            for _ in range(warmup):
                env.step(rng.uniform(-1, 1, size=2))
        else:
            env = BallLiftVectorEnv(tasks[:n], cfg)
            env.reset(seed=0)
            for _ in range(warmup):
                env.step(rng.uniform(-1, 1, size=(n, 2)))
        build = time.perf_counter() - t_build
        # Vector rows at many tasks take long per step: fewer timed steps keep the total.
        k = steps if n <= 8 else max(3, steps // 4)
        # Modes interleaved in rounds, so a change of machine load hits them alike.
        rounds = min(3, k)
        acc = {m: [0.0, 0.0, 0] for m in MODES}
        for j in range(rounds):
            for mode in MODES:
                n_steps = k // rounds + (1 if j < k % rounds else 0)
                wall, solver = time_env(env, n, n_steps, mode, rng)
                acc[mode][0] += wall
                acc[mode][1] += solver
                acc[mode][2] += n_steps
        parts = float(np.mean(env.sim.solver.particle_counts()))
        for mode in MODES:
            wall, solver, n_steps = acc[mode]
            rows.append(
                {
                    "env": kind,
                    "tasks": max(n, 1),
                    "mode": mode,
                    "steps": n_steps,
                    "env_steps_per_s": max(n, 1) * n_steps / wall,
                    "ms_per_step": 1000 * wall / n_steps,
                    "outside_share": 1.0 - solver / wall,
                    "particles_per_env": parts,
                }
            )
        print(f"built + warmed {kind} x{max(n, 1)} in {build:.1f} s", file=sys.stderr, flush=True)
    base = {r["mode"]: r["env_steps_per_s"] for r in rows if r["env"] == "single"}
    vec1 = {
        r["mode"]: r["env_steps_per_s"] for r in rows if r["env"] == "vector" and r["tasks"] == 1
    }
    print(
        f"\nBallLift env benchmark ({args.arch}, control step {cfg.control_period} s, "
        f"field {cfg.field_resolution[0]}x{cfg.field_resolution[1]}, warm-up {warmup} steps)"
    )
    head = (
        f"{'env':7} {'tasks':>5} {'mode':13} {'particles':>9} {'env-steps/s':>11} "
        f"{'vs single':>9} {'ms/step':>8} {'outside':>8} {'x vec1':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        rel = r["env_steps_per_s"] / base[r["mode"]]
        speedup = r["env_steps_per_s"] / vec1[r["mode"]] if r["mode"] in vec1 else float("nan")
        print(
            f"{r['env']:7} {r['tasks']:5d} {r['mode']:13} {r['particles_per_env']:9.0f} "
            f"{r['env_steps_per_s']:11.1f} {rel:9.2f} "
            f"{r['ms_per_step']:8.1f} {100 * r['outside_share']:7.1f}% {speedup:7.2f}"
        )
    print(
        "\nenv-steps/s: environment steps per second, all envs of the batch together; vs single:"
        " that / the single env's (same mode),\ni.e. the per-env-step cost of the single env "
        "over the batch's; outside: share of step() outside Solver.run;\nx vec1: env-steps/s / "
        "the 1-task vector env's; particles: mean active particles per env at the end."
    )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return rows


if __name__ == "__main__":
    main()
