"""The study's reference controllers and MPC ceilings on the study's simulators.

``study.py controllers --out DIR [--only NAME ...]`` plays, per group of ``study.GROUPS`` and
repeat r, one episode per simulator with reset seed ``100 r + task index`` (the same
simulators and seeds for every controller) and writes ``DIR/<group>/<controller>.json``:

- ``random`` and ``pd`` (``pearl_fluid.envs.controllers``): every simulator of a group in
  one batched env, a few envs per solver;
- ``mpc_oracle`` and ``mpc_fair`` (``pearl_fluid.envs.mpc``, the settings of the ceilings
  table, ``common.MPC_SETTINGS``): one episode at a time, each minutes of CPU. Every finished
  episode is kept at once in ``DIR/<group>/<controller>.partial`` (JSON), so an interrupted
  part resumes at the next episode, and ``<controller>.json`` is written when the group's
  ``repeats x tasks`` episodes are all there. A file written with fewer repeats is extended,
  not replayed.

``load_controllers`` reads the files back as one "run" per repeat, in the layout of
``study.load_runs``.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from experiments.ball_lift.common import MPC_SETTINGS, write_json

BATCHED = ("random", "pd")
MPC = {"mpc_oracle": "oracle", "mpc_fair": "fair"}
#: What ``--only`` may name; the default is the batched controllers (minutes per group): an
#: MPC row costs 3 - 8 CPU-minutes per episode.
ALL = BATCHED + tuple(MPC)


def reset_seed(repeat: int, task_index: int) -> int:
    """The reset seed of every controller's episode on simulator ``task_index``, repeat ``r``."""
    return 100 * repeat + task_index


def episode_row(ep: Mapping[str, Any]) -> dict[str, Any]:
    """What the study keeps of an episode (``run_episode`` / ``run_vector_episodes`` dict)."""
    return {
        "return": ep["return"],
        "length": len(ep["rewards"]),
        "exited": ep["ball_left_box"],
        "metrics": dict(ep["metrics"]),
    }


def run_batched(venv: Any, name: str, tasks: Sequence[Any], repeats: int) -> list[dict]:
    """(repeat, task) rows of a batched controller, the tasks played ``venv.num_envs`` at once."""
    from pearl_fluid.envs.controllers import CONTROLLERS as MAKERS
    from pearl_fluid.envs.episodes import run_vector_episodes

    width = venv.num_envs
    rows = []
    for r in range(repeats):
        for start in range(0, len(tasks), width):
            chunk = list(tasks[start : start + width])
            for i, task in enumerate(chunk + [chunk[-1]] * (width - len(chunk))):
                venv.set_task(i, task)
            # The random controller restarts from each episode's reset seed; the PD controller
            # reads env i of the batch.
            options = [{"index": i} if name == "pd" else {} for i in range(width)]
            ctrls = [MAKERS[name](env=venv, **o) for o in options]
            seeds = [reset_seed(r, start + i) for i in range(width)]
            eps = run_vector_episodes(ctrls, venv, seeds)[: len(chunk)]
            rows += [episode_row(ep) for ep in eps]
    return rows


def write_rows(
    path: Path,
    name: str,
    group: str,
    descr: list[dict],
    repeats: int,
    rows: list[dict],
    settings: Mapping[str, Any] | None = None,
) -> None:
    """A controller's file: its (repeat, task) episode rows on the simulators ``descr``."""
    write_json(path, {"controller": name, "group": group, "repeats": repeats, "tasks": descr,
                      "settings": settings, "episodes": rows})  # fmt: skip


def run_sequential(
    path: Path,
    name: str,
    group: str,
    tasks: Sequence[Any],
    repeats: int,
    play: Callable[[Any, int], Mapping[str, Any]],
    settings: Mapping[str, Any] | None = None,
    log: Callable[[str], None] = print,
) -> None:
    """Play ``repeats x tasks`` episodes one at a time, keeping each at once; write ``path``.

    Args:
        path: ``DIR/<group>/<name>.json``; its ``.partial`` sibling holds finished episodes.
        name, group: the controller and the group (stored in the file).
        tasks: the group's simulators.
        repeats: episodes per simulator.
        play: ``play(task, seed)`` -> one episode (``run_episode``'s dict).
        settings: stored with the file (the planner's settings).
        log: where a line per episode goes.

    Raises:
        SystemExit: ``path`` or its ``.partial`` was played on other simulators (nothing is
            overwritten).
    """
    descr = [t.as_dict() for t in tasks]
    partial = path.with_suffix(".partial")
    for kept_path in (path, partial):
        if kept_path.exists() and json.loads(kept_path.read_text())["tasks"] != descr:
            raise SystemExit(f"{kept_path} was played on other simulators: move it away to replay")
    if path.exists() and json.loads(path.read_text())["repeats"] >= repeats:
        return
    kept = json.loads(partial.read_text()) if partial.exists() else {}
    episodes = kept.get("episodes", {})
    for r in range(repeats):
        for i, task in enumerate(tasks):
            key = f"{r}/{i}"
            if key in episodes:
                continue
            ep = play(task, reset_seed(r, i))
            episodes[key] = {**episode_row(ep), "wall_s": float(ep.get("wall_s", 0.0))}
            write_json(partial, {"tasks": descr, "settings": settings, "episodes": episodes})
            row = episodes[key]
            log(f"[study] {group}/{name} repeat {r} task {i}: return {row['return']:.0f}, "
                f"left {row['exited']}, {row['wall_s']:.0f} s")  # fmt: skip
    rows = [episodes[f"{r}/{i}"] for r in range(repeats) for i in range(len(tasks))]
    write_rows(path, name, group, descr, repeats, rows, settings)


def mpc_player(family: Any, mode: str) -> tuple[Callable[[Any, int], dict], dict[str, Any]]:
    """``play(task, seed)`` for the MPC of ``mode`` on ``family``'s envs, and its settings."""
    from pearl_fluid.envs.episodes import run_episode
    from pearl_fluid.envs.mpc import MPCConfig, MPCController, make_mpc_env

    cfg = MPCConfig(mode=mode, **MPC_SETTINGS[mode])
    env = None
    mpc = None

    def play(task: Any, seed: int) -> dict:
        nonlocal env, mpc
        if env is None:  # one env (and solver) for every episode of the group
            env = make_mpc_env(task, family.config, cfg)
            mpc = MPCController(env, config=cfg)
        env.set_task(task)
        t0 = time.perf_counter()
        ep = run_episode(mpc, env, seed)
        return {**ep, "wall_s": time.perf_counter() - t0}

    return play, asdict(cfg)


def run_controllers(args: Any, groups: Mapping[str, tuple[str, int, dict]]) -> None:
    """The ``controllers`` part of ``study.py`` (module docstring)."""
    from experiments.ball_lift.common import init_taichi, make_family

    init_taichi("cpu", threads=1)
    out_dir = Path(args.out)
    names = list(args.only or BATCHED)
    for group in args.groups:
        split, task_seed, params = groups[group]
        family = make_family(args.horizon, **params)
        tasks = family.sample(args.tasks, split, task_seed)
        todo = [n for n in names if n in MPC or not (out_dir / group / f"{n}.json").exists()]
        if any(n in BATCHED for n in todo):
            # One batched env per group, its tasks switched per chunk (no recompilation).
            venv = family.make_vector_env(tasks[: args.batch])
            for name in (n for n in todo if n in BATCHED):
                rows = run_batched(venv, name, tasks, args.repeats)
                descr = [t.as_dict() for t in tasks]
                write_rows(out_dir / group / f"{name}.json", name, group, descr, args.repeats, rows)
                print(f"[study] {group}/{name}: {len(rows)} episodes", flush=True)
            venv.close()
        for name in (n for n in todo if n in MPC):
            play, settings = mpc_player(family, MPC[name])
            path = out_dir / group / f"{name}.json"
            run_sequential(path, name, group, tasks, args.repeats, play, settings,
                           log=lambda line: print(line, flush=True))  # fmt: skip


def load_controllers(directory: Path, groups: Sequence[str], cap: float) -> dict:
    """group -> controller -> one dict of (1, tasks) arrays per repeat (``study.load_runs``'s
    layout); ``cap`` is the maximum return of an episode, which normalises the returns. A
    ``.partial`` file (an MPC row still being played) is not read."""
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for group in groups:
        for path in sorted((directory / group).glob("*.json")):
            data = json.loads(path.read_text())
            n_tasks = len(data["tasks"])
            eps = np.array(data["episodes"], dtype=object).reshape(data["repeats"], n_tasks)
            for rep in eps:
                ret = np.array([[e["return"] for e in rep]]) / cap
                out[group][data["controller"]].append(
                    {
                        "last": ret,
                        "first": ret,
                        "seed_last": np.array([[e["metrics"]["reward_seed"] for e in rep]]) / cap,
                        "within": np.array(
                            [[e["metrics"]["within_5cm"] / max(e["length"], 1) for e in rep]]
                        ),
                        "exited": np.array([[float(e["exited"]) for e in rep]]),
                    }
                )
    return out
