"""Plain command lines (argparse, no Hydra) for the human-play window and reference controllers.

They live here, beside ``cli.py``, and not in ``pearl_fluid.envs``, because they pick a task
from a task family (``pearl_fluid.tasks``), and ``envs`` must not import ``tasks``.

Usage::

    python -m pearl_fluid.commands play [--family ball_lift] [--replay episode.npz ...]
    python -m pearl_fluid.commands controllers --controller pd constant random --episodes 2

``--family ball_lift_3d`` picks the 3D BallLift in both (``BallLift3D``: building it compiles
the 3D solver, about a minute on two cores; the play window has the 3D key bindings of
``pearl_fluid.envs.play``). ``controllers --controller mpc`` builds the env with the planning
envs that the MPC's settings (``--mpc KEY=VALUE ...``, ``MPCConfig`` fields) need, and runs
every listed controller on it.

The Hydra apps ``pearl-fluid-play`` and ``pearl-fluid-render render.controller=<name>`` do the
same through the config system.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from pearl_fluid.envs.controllers import CONTROLLERS, run_controller
from pearl_fluid.envs.mpc import MPCConfig, make_mpc_env
from pearl_fluid.envs.play import play, replay_to_video
from pearl_fluid.envs.traces import plot_comparison, plot_height_trace

#: Task families with a tube to steer (``controllers``); ``play`` also takes point_goal.
BALL_LIFT_FAMILIES = ("ball_lift", "ball_lift_3d")


def play_command(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Command line: play one ball_lift, ball_lift_3d (or point_goal) task in a window, or
    replay a file."""
    parser = argparse.ArgumentParser(
        prog="python -m pearl_fluid.commands play", description=play_command.__doc__
    )
    parser.add_argument(
        "--family", default="ball_lift", choices=(*BALL_LIFT_FAMILIES, "point_goal")
    )
    parser.add_argument("--split", choices=("train", "test"), default="train")
    parser.add_argument("--task-index", type=int, default=0)
    parser.add_argument("--task-seed", type=int, default=0, help="seed of family.sample")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the episode")
    parser.add_argument("--max-steps", type=int, default=None, help="stop the episode early")
    parser.add_argument("--max-episode-steps", type=int, default=None, help="family horizon")
    parser.add_argument("--fps", type=float, default=25)
    parser.add_argument("--title", default="pearl-fluid play")
    parser.add_argument("--out-dir", default="outputs/play")
    parser.add_argument("--replay", default=None, help="episode.npz to replay instead of playing")
    parser.add_argument("--video", default=None, help="video path for --replay")
    parser.add_argument("--arch", choices=("cpu", "cuda", "auto"), default="cpu")
    parser.add_argument("--threads", type=int, default=0, help="Taichi CPU threads (0 = all)")
    args = parser.parse_args(argv)
    if args.threads < 0:
        parser.error(f"--threads must be >= 0, got {args.threads}")

    from pearl_fluid.tasks import make_task_family

    spec: dict[str, Any] = {"name": args.family}
    if args.max_episode_steps is not None:
        spec["max_episode_steps"] = args.max_episode_steps
    family = make_task_family(spec)
    if family.requires_sim:
        from pearl_fluid.sim.runtime import ensure_taichi

        ensure_taichi(args.arch, threads=args.threads)
    task = family.sample(args.task_index + 1, args.split, args.task_seed)[args.task_index]
    env = family.make_env(task)
    if args.replay:
        video = args.video or str(Path(args.replay).with_name("replay.mp4"))
        out = replay_to_video(args.replay, env, video)
        out.pop("heights")
    else:
        out = play(env, args.out_dir, args.max_steps, args.fps, args.seed, args.title)
    print(json.dumps(out, indent=2), flush=True)
    return out


def controllers_command(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Command line: run reference controllers on a ball_lift or ball_lift_3d task, save
    traces + numbers."""
    parser = argparse.ArgumentParser(
        prog="python -m pearl_fluid.commands controllers", description=controllers_command.__doc__
    )
    parser.add_argument("--family", default="ball_lift", choices=BALL_LIFT_FAMILIES)
    parser.add_argument("--controller", choices=sorted(CONTROLLERS), nargs="+", default=["pd"])
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=None, help="per episode")
    parser.add_argument("--split", choices=("train", "test"), default="train")
    parser.add_argument("--task-index", type=int, default=0)
    parser.add_argument("--task-seed", type=int, default=0, help="seed of family.sample")
    parser.add_argument(
        "--grid", type=int, default=5, help="constant: grid points per axis (grid^4 in 3D)"
    )
    parser.add_argument("--search-steps", type=int, default=None, help="constant: steps/point")
    parser.add_argument(
        "--mpc",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="mpc: MPCConfig settings, e.g. horizon=6 candidates=4 rounds=1",
    )
    parser.add_argument("--out-dir", default="outputs/controllers")
    parser.add_argument("--arch", choices=("cpu", "cuda", "auto"), default="cpu")
    parser.add_argument(
        "--threads", type=int, default=1, help="Taichi CPU threads (0 = all; 1 = repeatable)"
    )
    args = parser.parse_args(argv)
    if args.threads < 0:
        parser.error(f"--threads must be >= 0, got {args.threads}")
    try:
        mpc = _mpc_settings(args.mpc)
    except ValueError as err:
        parser.error(f"--mpc: {err}")

    from pearl_fluid.sim.runtime import ensure_taichi
    from pearl_fluid.tasks import make_task_family

    ensure_taichi(args.arch, threads=args.threads)
    family = make_task_family(args.family)
    task = family.sample(args.task_index + 1, args.split, args.task_seed)[args.task_index]
    if "mpc" in args.controller:
        # One env for every controller: the planning envs never touch the episode's env 0.
        env = make_mpc_env(family.check_task(task), family.config, mpc)
    else:
        env = family.make_env(task)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"family": args.family, "task": task.as_dict(), "controllers": {}}
    results = []
    for name in args.controller:
        kwargs: dict[str, Any] = {}
        if name == "constant":
            kwargs = {"grid": args.grid, "search_steps": args.search_steps}
        elif name == "mpc":
            kwargs = {"config": mpc}
        result = run_controller(name, env, args.episodes, args.seed, args.max_steps, **kwargs)
        results.append(result)
        png = plot_height_trace(result, out / f"{name}_height.png")
        entry = {
            "returns": result["returns"],
            "mean_return": result["mean_return"],
            "trace_png": str(png),
        }
        if "search" in result:
            entry["best_constant_action"] = result["search"]["best_action"].tolist()
        if name == "mpc":
            entry["mpc"] = asdict(mpc)
        summary["controllers"][name] = entry
        (out / f"{name}_summary.json").write_text(json.dumps(entry, indent=2))
    if len(results) > 1:
        summary["comparison_png"] = str(plot_comparison(results, out / "controllers_height.png"))
    print(json.dumps(summary, indent=2))
    return summary


def _mpc_settings(pairs: Sequence[str]) -> MPCConfig:
    """``MPCConfig`` from ``KEY=VALUE`` strings, each value converted to its field's type.

    Raises:
        ValueError: a pair without ``=``, an unknown key, a value of the wrong type, or a
            setting out of its range (``MPCConfig.validate``).
    """
    fields = MPCConfig.__dataclass_fields__
    settings: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep:
            raise ValueError(f"{pair!r} is not KEY=VALUE")
        if key not in fields:
            raise ValueError(f"unknown MPC setting {key!r}; allowed {sorted(fields)}")
        kind = str(fields[key].type)  # annotations are strings here (postponed evaluation)
        if kind == "bool":
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"{key} takes true or false, got {text!r}")
            settings[key] = text.lower() in ("true", "1")
        elif kind in ("int", "float"):
            try:
                settings[key] = int(text) if kind == "int" else float(text)
            except ValueError:
                article = "an" if kind == "int" else "a"
                raise ValueError(f"{key} takes {article} {kind}, got {text!r}") from None
        else:
            settings[key] = text
    cfg = MPCConfig(**settings)
    cfg.validate()
    return cfg


COMMANDS = {"play": play_command, "controllers": controllers_command}


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Dispatch ``python -m pearl_fluid.commands <command> [args]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        names = ", ".join(COMMANDS)
        raise SystemExit(f"usage: python -m pearl_fluid.commands {{{names}}} [--help]")
    return COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    main()
