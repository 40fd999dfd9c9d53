"""BallLift study, part 5: ball-height traces of trained controllers beside random and PD.

On ONE simulator (task ``--task-index`` of ``family.sample(n, --split, --task-seed)``, by
default the first held-out task of the runs' final meta-test: split ``test``, the checkpoints'
``task.test_seed``), every controller runs one deterministic episode of ``--steps`` steps
from the same reset seed ``--seed``, all in one batched solver:

- ``random`` and ``pd``: the reference controllers of ``experiments/ball_lift/controllers.py``;
- each trained checkpoint (``RUN`` arguments, their latest agent checkpoint; labelled
  ``<variant> s<seed>`` with the variant names of experiments/ball_lift/compare.py, e.g.
  ``pearl-old`` for PEARL trained without ``train.posterior_from_start``): its mean action
  (as the meta-test, ``meta_test.deterministic=true``). PEARL first collects ``--context``
  trajectories on the task as the meta-test protocol does (the first
  ``train.num_exp_traj_eval`` of them each with a fresh z from the prior, the later ones with
  z from the posterior of everything collected so far), then the traced episode uses
  z ~ q(z | all of that context): the "after adaptation" trajectory k = context + 1 of the
  meta-test (with ``--context 2``, K = 3 as in the runs' final meta-test). ``sac`` and
  ``sac_oracle`` have no context and act on the state (and the oracle features) alone.

The rollout helpers are the library's own (``pearl_fluid.train.rollout.run_episodes`` and
``infer_z`` for the context, ``pearl_fluid.train.meta_test.load_for_eval``/``build_agent`` to
restore agent and observation adapter, ``pearl_fluid.envs.episodes.run_vector_episodes`` for
the traced episode). Written to ``--out-dir`` (default ``docs/figures/results``):

- ``trained_height.png``: ball height vs time, one row per controller, with the target line and
  the +-``--band`` band (the seed's Figures 6 to 8);
- ``trained_snapshots.png``: rendered frames at ``--snapshot-times`` (s), one row per
  controller (random and PD included);
- ``trained_<label>.mp4`` per trained controller (the first ``--video-steps`` steps);
- ``trained_traces.json``: the task, seeds, every return, time within the band, the traces,
  command, machine and wall time.

Usage (the figure in docs/results_history.md)::

    python experiments/ball_lift/traces.py <runs>/ball_lift_cpu_{pearl,sac,sac_oracle}_s0

Single-threaded (the runs' own ``sim`` settings: one Taichi thread), bitwise reproducible on
one CPU.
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
ROOT = str(Path(__file__).resolve().parents[2])
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from common import BAND, band_fraction, machine, plot_snapshots, write_json  # noqa: E402
from compare import variant  # noqa: E402


class PolicyController:
    """A trained agent as a controller of ``run_vector_episodes`` (``act(obs, info)``).

    Args:
        agent: the restored learner.
        adapter: its observation adapter (each run trained its own auto-encoder).
        z: (1, L) latent held for the whole episode, or None (no context).
        oracle: (P,) oracle features of the task (``sac_oracle``), or None.
    """

    def __init__(self, agent: Any, adapter: Any, z: Any = None, oracle: Any = None) -> None:
        self.agent, self.adapter, self.z = agent, adapter, z
        self.oracle = None if oracle is None else np.asarray(oracle, dtype=np.float32)

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        """Mean action (2,) in [-1, 1] for one env's raw observation."""
        x = self.adapter.single(obs, self.oracle)[None]
        return self.agent.act(x, self.z, deterministic=True)[0]


def posterior_z(
    family: Any,
    task: Any,
    agent: Any,
    adapter: Any,
    n_context: int,
    num_exp_traj_eval: int,
    horizon: int,
    seed: int,
) -> tuple[Any, list[float]]:
    """PEARL's context on ``task`` as the meta-test collects it, then z ~ q(z | context).

    Args:
        family: the task family.
        task: the simulator.
        agent: the learner (latent_dim > 0).
        adapter: its observation adapter.
        n_context: trajectories collected before the traced one (>= 1).
        num_exp_traj_eval: of those, the first ones with a fresh prior z each.
        horizon: steps per trajectory.
        seed: seeds the reset seeds and the agent's z sampling.

    Returns:
        ((1, L) z for the traced episode, returns of the context trajectories).
    """
    import torch

    from pearl_fluid.train.rollout import infer_z, run_episodes

    use_next = bool(agent.cfg.use_next_obs_in_context)
    agent.generator.manual_seed(int(seed) + 7919)
    rng = np.random.default_rng([int(seed), 0xE7A1])
    env = family.make_vector_env([task])
    context: np.ndarray | None = None
    returns = []
    try:
        with torch.random.fork_rng(devices=[]):
            for k in range(n_context):
                z = infer_z(agent, [context if k >= num_exp_traj_eval else None])
                (tr,) = run_episodes(
                    env,
                    agent,
                    adapter,
                    z,
                    max_steps=[horizon],
                    seeds=rng.integers(0, 2**31 - 1, size=1),
                    deterministic=True,
                )
                returns.append(tr.ret)
                rows = tr.context(use_next)
                context = rows if context is None else np.concatenate([context, rows])
            z = infer_z(agent, [context])
    finally:
        env.close()
    return z, returns


def plot_traces(episodes: dict[str, dict], band: float, title: str, path: Path) -> Path:
    """Height vs time, one row per controller, target line and +-band; returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(episodes)
    fig, axes = plt.subplots(n, 1, figsize=(7.0, 1.6 * n + 0.6), dpi=100, sharex=True,
                             sharey=True, squeeze=False)  # fmt: skip
    for ax, (name, e) in zip(axes[:, 0], episodes.items()):
        c = e["target_height"]
        ax.axhspan(c - band, c + band, color="tab:red", alpha=0.12, lw=0)
        ax.axhline(c, color="tab:red", ls="--", lw=1.0)
        ax.plot(e["times"], e["heights"], lw=1.2, color="tab:blue")
        ax.set_title(
            f"{name}: return {e['return']:.0f}, {100 * e['band_fraction']:.0f} % of the time "
            f"within {100 * band:.0f} cm",
            fontsize=9,
        )
        ax.set_ylabel("height (m)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the traces (module docstring); returns the JSON payload."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", type=Path, nargs="+", help="finished run directories (checkpoints)")
    p.add_argument("--split", default="test", choices=("train", "test"))
    p.add_argument("--task-seed", type=int, default=None, help="default: the run's own seed")
    p.add_argument("--task-index", type=int, default=0)
    p.add_argument("--seed", type=int, default=100, help="reset seed of the traced episode")
    p.add_argument("--eval-seed", type=int, default=0, help="PEARL context: resets and z")
    p.add_argument("--context", type=int, default=2, help="PEARL trajectories before the trace")
    p.add_argument("--steps", type=int, default=250, help="steps per episode (0.04 s each)")
    p.add_argument("--band", type=float, default=BAND, help="band around the target (m)")
    p.add_argument("--video-steps", type=int, default=250, help="steps per MP4 (0 = none)")
    p.add_argument(
        "--snapshot-times",
        type=float,
        nargs="*",
        default=[1.0, 3.0, 5.0, 8.0],
        help="times (s) of the snapshot columns; given with no value: no snapshots",
    )
    p.add_argument("--out-dir", type=Path, default=Path("docs/figures/results"))
    args = p.parse_args(argv)
    if args.steps < 1 or args.context < 1 or args.task_index < 0 or args.video_steps < 0:
        p.error("--steps and --context must be >= 1, --task-index and --video-steps >= 0")
    if not args.band > 0:
        p.error(f"--band must be > 0 m, got {args.band}")
    for d in args.runs:
        if not (d / "checkpoints").is_dir():
            p.error(f"{d} has no checkpoints/ (not a run directory?)")

    from omegaconf import OmegaConf

    from pearl_fluid.config import compose
    from pearl_fluid.envs.controllers import PDController, RandomController
    from pearl_fluid.envs.episodes import run_vector_episodes
    from pearl_fluid.train.factories import init_runtime, oracle_matrix
    from pearl_fluid.train.meta_test import build_agent, load_for_eval

    t_start = time.perf_counter()
    cfg = compose(["logger.mode=disabled"])
    loaded = [load_for_eval(cfg, d, init_taichi=False) for d in args.runs]
    specs = {OmegaConf.to_yaml(run_cfg.task) for _, run_cfg, _ in loaded}
    if len(specs) != 1:
        p.error("the runs were trained on different task families; trace them separately")
    _, cfg0, family = loaded[0]
    init_runtime(cfg0, taichi=True)  # once: ti.init would invalidate envs built before it
    task_seed = args.task_seed
    if task_seed is None:
        task_seed = cfg0.task.test_seed if args.split == "test" else cfg0.task.train_seed
    task = family.sample(args.task_index + 1, args.split, int(task_seed))[args.task_index]
    horizon = min(args.steps, int(cfg0.task.max_episode_steps or family.max_episode_steps))
    duration = horizon * family.config.control_period
    late = [t for t in args.snapshot_times if not 0 <= t <= duration]
    if late:  # before any episode runs
        p.error(f"--snapshot-times {late} lie outside the {duration:g} s episode")

    controllers: dict[str, Any] = {}
    notes: dict[str, Any] = {}
    probe = family.make_vector_env([task])
    agents = []
    for (state, run_cfg, _), d in zip(loaded, args.runs):
        agent, adapter = build_agent(state, run_cfg, family, probe)
        # compare.py's variant names (pearl-old, -kl<lambda>, -it<N>, ...), so a controller
        # carries the same label in the tables and the traces
        label = f"{variant(Path(d), {'algo': run_cfg.algo.name})} s{run_cfg.seed}"
        agents.append((label, run_cfg, agent, adapter, d, int(state["state"]["iteration"])))
    probe.close()
    for label, run_cfg, agent, adapter, d, iteration in agents:
        z, ctx_returns = None, []
        if agent.latent_dim > 0:
            t0 = time.perf_counter()
            z, ctx_returns = posterior_z(
                family,
                task,
                agent,
                adapter,
                args.context,
                int(run_cfg.train.num_exp_traj_eval),
                horizon,
                args.eval_seed,
            )
            print(f"  {label}: context {[round(r) for r in ctx_returns]} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
        oracle = oracle_matrix(family, [task])[0] if run_cfg.algo.oracle else None
        controllers[label] = PolicyController(agent, adapter, z, oracle)
        notes[label] = {
            "run_dir": str(d),
            "iteration": iteration,
            "context_returns": ctx_returns,
            "z": None if z is None else z.cpu().numpy()[0].tolist(),
        }
    names = ["random", "pd", *controllers]
    venv = family.make_vector_env([task] * len(names))
    ctrls = [RandomController(seed=args.seed), PDController(venv, index=1)]
    ctrls += list(controllers.values())
    # frames of every controller for the snapshots, of the trained ones for their MP4s
    if args.snapshot_times:
        render_idx = tuple(range(len(names)))
    else:
        render_idx = tuple(range(2, len(names))) if args.video_steps else ()
    t0 = time.perf_counter()
    eps = run_vector_episodes(ctrls, venv, [args.seed] * len(names), horizon, render_idx)
    venv.close()
    print(f"  traced episode: {time.perf_counter() - t0:.0f} s", flush=True)
    max_return = float(
        (family.config.reward_weight_height + family.config.reward_weight_velocity) * horizon
    )
    episodes = {}
    for name, e in zip(names, eps):
        e["band_fraction"] = band_fraction(e["heights"], e["target_height"], args.band)
        episodes[name] = e
        print(f"{name:<16} return {e['return']:7.1f} ({e['return'] / max_return:6.1%} of max)  "
              f"within {100 * args.band:.0f} cm {e['band_fraction']:6.1%}")  # fmt: skip
    split = "held-out" if args.split == "test" else "train"
    title = (
        f"BallLift {split} task {args.task_index} (task seed {task_seed}), reset seed "
        f"{args.seed}; PEARL after {args.context} context trajectories"
    )
    out = args.out_dir
    png = plot_traces(episodes, args.band, title, out / "trained_height.png")
    snaps = None
    if args.snapshot_times:
        snaps = str(
            plot_snapshots(episodes, out / "trained_snapshots.png", tuple(args.snapshot_times))
        )
    videos = {}
    if args.video_steps:
        from pearl_fluid.envs.video import write_video

        fps = round(1.0 / family.config.control_period)
        for name in controllers:
            clip = episodes[name]["frames"][: args.video_steps + 1]
            stem = name.replace(" ", "_")
            videos[name] = str(write_video(out / f"trained_{stem}.mp4", clip, fps))
    wall = time.perf_counter() - t_start
    payload = {
        "command": "python experiments/ball_lift/traces.py " + " ".join(argv or sys.argv[1:]),
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "args_runs": [str(d) for d in args.runs],
        "machine": machine(),
        "wall_s": round(wall, 1),
        "task": task.as_dict(),
        "task_seed": int(task_seed),
        "max_return": max_return,
        "trained": notes,
        "episodes": {
            name: {
                "return": e["return"],
                "share_of_max": e["return"] / max_return,
                "band_fraction": e["band_fraction"],
                "target_height": e["target_height"],
                "times": e["times"],
                "heights": e["heights"],
                "actions": e["actions"],
            }
            for name, e in episodes.items()
        },
        "figure": str(png),
        "snapshots": snaps,
        "videos": videos,
    }
    payload["args"].pop("runs")
    write_json(out / "trained_traces.json", payload)
    print(f"wrote {png}, {out / 'trained_traces.json'} {list(videos.values())}; wall {wall:.0f} s")
    return payload


if __name__ == "__main__":
    main()
