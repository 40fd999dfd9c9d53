"""Episode runners for controllers: one env, or one batch of BallLift envs at once.

A controller is anything with ``act(obs, info) -> (A,) float32`` (A the env's action size: 2
for BallLift, 4 for BallLift3D) and, optionally, ``reset(seed)`` (``controllers.py``, the MPC
of ``mpc.py``, a human in ``play.py``).
``run_episode`` plays one episode of a Gymnasium env and returns the return, the actions,
the ball-height trace and, if asked, the frames; ``run_vector_episodes`` plays one episode per
env of a vector env with one controller per env, all envs stepping together.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def action_shape(env: Any) -> tuple[int, ...]:
    """Shape of one action of ``env``: ``single_action_space``'s for a batched env, else
    ``action_space``'s; (2,) when the env has neither (BallLift's, for duck-typed envs)."""
    space = getattr(env, "single_action_space", None)
    if space is None:
        space = getattr(env, "action_space", None)
    shape = getattr(space, "shape", None)
    return (2,) if shape is None else tuple(int(k) for k in shape)


def run_episode(
    controller: Any, env: Any, seed: int, max_steps: int | None = None, render: bool = False
) -> dict:
    """Play one episode with ``controller``.

    Args:
        controller: has ``act(obs, info)`` (and optionally ``reset(seed)``).
        env: a Gymnasium env (BallLift: ``info["ball_height"]`` is traced).
        seed: reset seed.
        max_steps: stop after this many steps (None = until the episode ends).
        render: record ``env.render()`` after the reset and after every step (``frames``).

    Returns:
        dict with ``actions`` (T, A) (A = ``action_shape(env)``: 2, 4 in 3D), ``rewards``
        (T,), ``reward_velocity`` (T,) (the velocity term, NaN for envs without it),
        ``heights`` (T + 1,) m (NaN when the env has no ball), ``times`` (T + 1,) s,
        ``return``, ``target_height``, ``terminated``, ``ball_left_box``, ``metrics`` (the
        env's ``episode_metrics`` info entries summed over the episode, as
        ``run_vector_episodes`` gives them), and with ``render`` ``frames`` (list of (H, W, 3)
        uint8).
    """
    if hasattr(controller, "reset"):
        controller.reset(seed)
    obs, info = env.reset(seed=seed)
    frames = [env.render()] if render else []
    dt = float(getattr(getattr(env, "sim", None), "step_duration", 1.0))
    actions, rewards, heights = [], [], [float(info.get("ball_height", math.nan))]
    reward_v: list[float] = []
    metric_keys = tuple(getattr(getattr(env, "unwrapped", env), "episode_metrics", ()))
    sums = dict.fromkeys(metric_keys, 0.0)
    terminated = left = False
    t = 0
    while max_steps is None or t < max_steps:
        a = controller.act(obs, info)
        obs, r, terminated, truncated, info = env.step(a)
        actions.append(np.asarray(a, dtype=np.float32))
        rewards.append(float(r))
        reward_v.append(float(info.get("reward_velocity", math.nan)))
        heights.append(float(info.get("ball_height", math.nan)))
        left = left or bool(info.get("ball_left_box", False))
        for key in metric_keys:
            sums[key] += float(info[key])
        if render:
            frames.append(env.render())
        t += 1
        if terminated or truncated:
            break
    out = {
        "actions": np.array(actions, dtype=np.float32).reshape(-1, *action_shape(env)),
        "rewards": np.array(rewards),
        "reward_velocity": np.array(reward_v),
        "heights": np.array(heights),
        "times": dt * np.arange(len(heights)),
        "return": float(np.sum(rewards)),
        "target_height": float(info.get("target_height", math.nan)),
        "terminated": bool(terminated),
        "ball_left_box": bool(left),
        "metrics": sums,
    }
    if render:
        out["frames"] = frames
    return out


def run_vector_episodes(
    controllers: Sequence[Any],
    venv: Any,
    seed: int | Sequence[int],
    max_steps: int | None = None,
    render_envs: Sequence[int] = (),
) -> list[dict]:
    """One episode in every environment of a batched env, each with its own controller.

    All environments step together (one solver launch per step for ``BallLiftVectorEnv``), so
    this is the fast way to evaluate a controller on many tasks. Env ``i`` is reset with seed
    ``seed + i`` (the ``BatchedEnv`` convention) or ``seed[i]`` and gives the episode a single
    env with that task and seed gives.

    Args:
        controllers: one controller per environment (``act(obs, info)``, optional
            ``reset(seed)``); length ``venv.num_envs``.
        venv: a ``BatchedEnv`` (BallLift: ``info["ball_height"]`` is traced).
        seed: reset seed of env 0 (env i gets seed + i), or one seed per env.
        max_steps: steps per episode (None = the env's horizon).
        render_envs: environments whose RGB frames are recorded every step (``frames``).

    Returns:
        One ``run_episode``-style dict per environment: ``actions`` (T, A) (A the size of
        ``venv.single_action_space``: 2, 4 in 3D), ``rewards`` (T,),
        ``reward_velocity`` (T,), ``heights`` (T + 1,) m, ``times`` (T + 1,) s, ``return``,
        ``target_height``, ``terminated``, ``ball_left_box``, ``metrics`` (the env's
        ``episode_metrics`` info entries summed over the episode), and for ``render_envs``
        ``frames`` (list of (H, W, 3) uint8); an environment that terminates early stops
        contributing (its arrays end there) while the others go on.
    """
    n = int(venv.num_envs)
    if len(controllers) != n:
        raise ValueError(f"need one controller per env ({n}), got {len(controllers)}")
    horizon = int(getattr(venv, "max_episode_steps", 0) or 0)
    steps = horizon if max_steps is None else min(int(max_steps), horizon or int(max_steps))
    if steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
    seeds = [int(seed) + i for i in range(n)] if np.isscalar(seed) else [int(x) for x in seed]
    if len(seeds) != n:
        raise ValueError(f"need one seed per env ({n}), got {len(seeds)}")
    for c, s in zip(controllers, seeds):
        if hasattr(c, "reset"):
            c.reset(s)
    obs, infos = venv.reset(seed=seeds)
    frames: dict[int, list[np.ndarray]] = {int(i): [venv.render(int(i))] for i in render_envs}
    dt = float(getattr(getattr(venv, "sim", None), "step_duration", 1.0))
    keys = list(obs)
    heights = [[float(info.get("ball_height", math.nan))] for info in infos]
    actions: list[list[np.ndarray]] = [[] for _ in range(n)]
    rewards: list[list[float]] = [[] for _ in range(n)]
    reward_v: list[list[float]] = [[] for _ in range(n)]
    metric_keys = tuple(getattr(venv, "episode_metrics", ()))
    sums = np.zeros((n, len(metric_keys)))
    done = np.zeros(n, dtype=bool)
    terminated = np.zeros(n, dtype=bool)
    left = np.zeros(n, dtype=bool)
    shape = action_shape(venv)
    for _ in range(steps):
        batch = np.zeros((n, *shape), dtype=np.float32)
        for i in np.flatnonzero(~done):
            single = {k: obs[k][i] for k in keys}
            batch[i] = controllers[i].act(single, infos[i])
        if done.any():
            # A finished env cannot step (no autoreset): restart it and ignore what follows.
            for i in np.flatnonzero(done):
                venv.reset_env(int(i), seed=seeds[i])
        obs, r, term, trunc, infos = venv.step(batch)
        for i in np.flatnonzero(~done):
            actions[i].append(batch[i].copy())
            rewards[i].append(float(r[i]))
            reward_v[i].append(float(infos[i].get("reward_velocity", math.nan)))
            heights[i].append(float(infos[i].get("ball_height", math.nan)))
            terminated[i] = bool(term[i])
            left[i] |= bool(infos[i].get("ball_left_box", False))
            for j, key in enumerate(metric_keys):
                sums[i, j] += float(infos[i][key])
            if int(i) in frames:
                frames[int(i)].append(venv.render(int(i)))
        done |= np.asarray(term, dtype=bool) | np.asarray(trunc, dtype=bool)
    out = [
        {
            "actions": np.array(actions[i], dtype=np.float32).reshape(-1, *shape),
            "rewards": np.array(rewards[i]),
            "reward_velocity": np.array(reward_v[i]),
            "heights": np.array(heights[i]),
            "times": dt * np.arange(len(heights[i])),
            "return": float(np.sum(rewards[i])),
            "target_height": float(infos[i].get("target_height", math.nan)),
            "terminated": bool(terminated[i]),
            "ball_left_box": bool(left[i]),
            "metrics": {key: float(sums[i, j]) for j, key in enumerate(metric_keys)},
        }
        for i in range(n)
    ]
    for i, f in frames.items():
        out[i]["frames"] = f
    return out
