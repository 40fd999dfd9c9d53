"""Batched environments: many tasks stepped together, without autoreset.

``BatchedEnv`` is the interface the trainer uses; ``SyncBatchedEnv`` implements it over a list
of ordinary Gymnasium envs (one per task, stepped one after the other), which serves every
family without a batched simulator (``point_goal``, ``gym``). BallLift has its own subclass
that steps all tasks in one solver launch.

Conventions (all implementations):

- Batched observations lead with the env axis: an ndarray (E, D) for a Box space, a dict of
  arrays (E, ...) for a Dict space.
- NO autoreset. An env whose episode ended (``terminated`` or ``truncated``) must be reset with
  ``reset_env(i)`` (or ``reset()``) before the next ``step``; stepping it earlier raises.
- ``reset(seed=s)`` with an int seeds env i with ``s + i``, with a sequence seeds env i with
  ``s[i]``, with None keeps each env's generator running.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pearl_fluid.envs.actions import validate_batch_actions

Obs = np.ndarray | dict[str, np.ndarray]


def stack_obs(space: spaces.Space, items: Sequence[Any]) -> Obs:
    """Stack single-env observations into a batch (dict of arrays for a Dict space).

    Args:
        space: the single-env observation space.
        items: one observation per env.

    Returns:
        ndarray (E, ...) or dict key -> ndarray (E, ...).
    """
    if isinstance(space, spaces.Dict):
        return {k: np.stack([np.asarray(o[k]) for o in items]) for k in space.spaces}
    return np.stack([np.asarray(o) for o in items])


def seeds_for(seed: int | Sequence[int] | None, num_envs: int) -> list[int | None]:
    """Per-env seeds from the ``reset(seed=...)`` argument (see the module docstring).

    Raises:
        ValueError / TypeError: a sequence of the wrong length, or a non-int seed.
    """
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        return [int(seed) + i for i in range(num_envs)]
    if isinstance(seed, Sequence) and not isinstance(seed, str):
        if len(seed) != num_envs:
            raise ValueError(f"seed sequence must have length num_envs={num_envs}, got {len(seed)}")
        out: list[int | None] = []
        for s in seed:
            if s is not None and (isinstance(s, bool) or not isinstance(s, numbers.Integral)):
                raise TypeError(f"each seed must be an int or None, got {s!r}")
            out.append(None if s is None else int(s))
        return out
    raise TypeError(f"seed must be an int, a sequence of ints, or None, got {seed!r}")


class BatchedEnv:
    """Interface of a batch of ``num_envs`` environments (one task each), no autoreset.

    Attributes:
        num_envs: E, number of environments.
        single_observation_space: observation space of one env.
        single_action_space: action space of one env (Box(-1, 1, (A,)) for the package's envs).
        observation_space / action_space: the batched spaces (leading axis E).
    """

    num_envs: int
    single_observation_space: spaces.Space
    single_action_space: spaces.Space
    #: Numeric ``info`` entries an evaluation sums over each episode and reports per task
    #: (e.g. BallLift's steps within 5 cm of the target); empty = returns only.
    episode_metrics: tuple[str, ...] = ()

    @property
    def observation_space(self) -> spaces.Space:
        return gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)

    @property
    def action_space(self) -> spaces.Space:
        return gym.vector.utils.batch_space(self.single_action_space, self.num_envs)

    def reset(
        self, seed: int | Sequence[int] | None = None, options: dict | None = None
    ) -> tuple[Obs, list[dict]]:
        """Reset every env. Returns (batched obs, list of E info dicts)."""
        raise TypeError(f"{type(self).__name__} must implement reset")

    def reset_env(self, i: int, seed: int | None = None) -> tuple[Any, dict]:
        """Reset env ``i`` only. Returns (its observation, its info)."""
        raise TypeError(f"{type(self).__name__} must implement reset_env")

    def step(self, actions: np.ndarray) -> tuple[Obs, np.ndarray, np.ndarray, np.ndarray, list]:
        """Step every env with ``actions`` (E, A).

        Returns:
            (obs batch, rewards (E,) float64, terminated (E,) bool, truncated (E,) bool,
            list of E info dicts).
        """
        raise TypeError(f"{type(self).__name__} must implement step")

    def set_task(self, i: int, task: Any) -> None:
        """Switch env ``i`` to ``task`` (takes effect at its next reset)."""
        raise TypeError(f"{type(self).__name__} must implement set_task")

    def render(self, i: int = 0) -> np.ndarray:
        """RGB frame uint8 (H, W, 3) of env ``i``."""
        raise TypeError(f"{type(self).__name__} must implement render")

    def close(self) -> None:
        """Release resources (idempotent)."""

    def _check_index(self, i: Any) -> int:
        if isinstance(i, bool) or not isinstance(i, numbers.Integral):
            raise TypeError(f"env index must be an int, got {i!r}")
        if not 0 <= i < self.num_envs:
            raise ValueError(f"env index must be in [0, {self.num_envs - 1}], got {i}")
        return int(i)

    def __enter__(self) -> BatchedEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return self.num_envs


class SyncBatchedEnv(BatchedEnv):
    """``BatchedEnv`` over a list of Gymnasium envs, stepped in turn in this process.

    Args:
        envs: non-empty list of envs with identical observation and action spaces; each should
            have ``set_task(task)`` for ``BatchedEnv.set_task`` to work.
    """

    def __init__(self, envs: Sequence[gym.Env]) -> None:
        if not isinstance(envs, Sequence) or len(envs) == 0:
            raise ValueError(f"envs must be a non-empty sequence of gymnasium envs, got {envs!r}")
        for k, env in enumerate(envs):
            if not isinstance(env, gym.Env):
                raise TypeError(f"envs[{k}] is {type(env).__name__}, not a gymnasium.Env")
        first = envs[0]
        for k, env in enumerate(envs[1:], start=1):
            if env.observation_space != first.observation_space:
                raise ValueError(f"envs[{k}] has a different observation space than envs[0]")
            if env.action_space != first.action_space:
                raise ValueError(f"envs[{k}] has a different action space than envs[0]")
        self.envs = list(envs)
        self.num_envs = len(self.envs)
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.episode_metrics = tuple(getattr(first.unwrapped, "episode_metrics", ()))
        # True once an env's episode ended; cleared by a reset. Stepping a finished env raises.
        self._needs_reset = np.ones(self.num_envs, dtype=bool)
        self._closed = False

    def reset(
        self, seed: int | Sequence[int] | None = None, options: dict | None = None
    ) -> tuple[Obs, list[dict]]:
        """Reset every env; see the module docstring for how ``seed`` is spread."""
        seeds = seeds_for(seed, self.num_envs)
        obs, infos = [], []
        for env, s in zip(self.envs, seeds):
            o, info = env.reset(seed=s, options=options)
            obs.append(o)
            infos.append(info)
        self._needs_reset[:] = False
        return stack_obs(self.single_observation_space, obs), infos

    def reset_env(self, i: int, seed: int | None = None) -> tuple[Any, dict]:
        """Reset env ``i``; returns (its observation, its info)."""
        i = self._check_index(i)
        obs, info = self.envs[i].reset(seed=seeds_for([seed], 1)[0])
        self._needs_reset[i] = False
        return obs, info

    def step(self, actions: np.ndarray) -> tuple[Obs, np.ndarray, np.ndarray, np.ndarray, list]:
        """Step every env with ``actions`` (E, A); see ``BatchedEnv.step``.

        Raises:
            ValueError: wrong shape or non-finite actions (before any env moves).
            RuntimeError: an env whose episode ended was not reset.
        """
        if self._needs_reset.any():
            i = int(np.flatnonzero(self._needs_reset)[0])
            raise RuntimeError(f"env {i} must be reset (reset() or reset_env({i})) before step")
        space = self.single_action_space
        if isinstance(space, spaces.Box):
            # Validate the whole batch first so a bad row leaves every env untouched; each env
            # clips and counts out-of-range entries itself.
            dim = int(np.prod(space.shape))
            validate_batch_actions(actions, self.num_envs, dim, -np.inf, np.inf)
        elif len(actions) != self.num_envs:
            raise ValueError(f"actions must have length num_envs={self.num_envs}")
        obs, infos = [], []
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        for k, env in enumerate(self.envs):
            o, r, term, trunc, info = env.step(actions[k])
            obs.append(o)
            rewards[k] = r
            terminated[k] = term
            truncated[k] = trunc
            infos.append(info)
        self._needs_reset |= terminated | truncated
        return stack_obs(self.single_observation_space, obs), rewards, terminated, truncated, infos

    def set_task(self, i: int, task: Any) -> None:
        """Switch env ``i`` to ``task``; the env must be reset before its next step."""
        i = self._check_index(i)
        self.envs[i].set_task(task)
        self._needs_reset[i] = True

    def render(self, i: int = 0) -> np.ndarray:
        """RGB frame uint8 (H, W, 3) of env ``i``."""
        return self.envs[self._check_index(i)].render()

    def close(self) -> None:
        """Close every env (idempotent)."""
        if not self._closed:
            for env in self.envs:
                env.close()
            self._closed = True


def can_render(env: BatchedEnv) -> bool:
    """Whether env 0 of a batched env draws frames: its class implements ``render(i)`` and,
    for a batch of Gymnasium envs, the first env (unwrapped) implements ``render()``.

    Args:
        env: a batched env.

    Returns:
        False for an env whose ``render`` is the base class's (which only raises).
    """
    if type(env).render is BatchedEnv.render:
        return False
    inner = getattr(env, "envs", None)
    if inner:
        return type(inner[0].unwrapped).render is not gym.Env.render
    return True
