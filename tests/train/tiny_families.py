"""Tiny task families of the kind a user writes, named by ``task._target_`` in the tests.

- :class:`LineGoalFamily`: a point on a line with a hidden goal, whose env has no ``render()``
  (a family the library has never seen: no preset, no video).
- :class:`SimPointGoalFamily`: ``point_goal`` declaring that it needs the simulator, to check
  that the entry points ask the family (``TaskFamily.requires_sim``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pearl_fluid.tasks import TaskFamily, TaskParams
from pearl_fluid.tasks.point_goal import PointGoalFamily


class LineGoalEnv(gym.Env):
    """Point on a line: obs = position (m), action = displacement / 0.2 m, reward = -distance
    to the hidden goal, 10 steps. Implements no ``render()``."""

    def __init__(self, goal: float) -> None:
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(-2.0, 2.0, (1,), dtype=np.float32)
        self.goal = float(goal)
        self.x = 0.0
        self.t = 0

    def set_task(self, task: TaskParams) -> None:
        self.goal = float(task["goal"])

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.x += 0.2 * float(np.clip(np.asarray(action).reshape(-1)[0], -1.0, 1.0))
        self.t += 1
        return np.array([self.x], np.float32), -abs(self.x - self.goal), False, self.t >= 10, {}


class LineGoalFamily(TaskFamily):
    """Goals in [0.2, 1] (train) or [-1, -0.2] (test)."""

    name = "line_goal"
    max_episode_steps = 10
    oracle_dim = 1

    def _sample(self, n: int, split: str, rng: np.random.Generator) -> list[dict[str, Any]]:
        sign = 1.0 if split == "train" else -1.0
        return [{"goal": sign * float(g)} for g in rng.uniform(0.2, 1.0, size=n)]

    def make_env(self, task: TaskParams) -> LineGoalEnv:
        return LineGoalEnv(self.check_task(task)["goal"])

    def oracle_features(self, task: TaskParams) -> np.ndarray:
        return np.array([self.check_task(task)["goal"]], dtype=np.float32)


class SimPointGoalFamily(PointGoalFamily):
    """``point_goal`` that says it steps the Taichi simulator."""

    requires_sim = True
