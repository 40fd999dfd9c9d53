"""BallLift's batched env: E tasks in one solver, all stepped in ONE ``solver.run`` launch.

Implements ``pearl_fluid.envs.vector.BatchedEnv`` (no autoreset; stepping an env whose episode
ended raises until it is reset). Env i of a batch runs the same code as a single ``BallLift``
(``BallLiftSim``), so for the same task and seed it gives the same episode, up to the solver's
batched-vs-single guarantee. ``set_task(i, task)`` changes runtime fields only (no recompile).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from pearl_fluid.envs.actions import validate_batch_actions
from pearl_fluid.envs.ball_lift_core import (
    EPISODE_METRICS,
    BallLiftConfig,
    BallLiftSim,
    hud_lines,
    make_config,
    make_observation_space,
    single_obs,
    step_info,
)
from pearl_fluid.envs.vector import BatchedEnv, seeds_for


class BallLiftVectorEnv(BatchedEnv):
    """E BallLift environments stepped together.

    Args:
        tasks: one task mapping per environment (``TaskParams`` of ``ball_lift`` work).
        config: a ``BallLiftConfig`` or mapping of its fields, shared by all environments.
    """

    episode_metrics = EPISODE_METRICS
    #: The settings class and the batched simulation behind the env (the 3D env swaps both).
    config_class: ClassVar[type[BallLiftConfig]] = BallLiftConfig
    sim_class: ClassVar[type[BallLiftSim]] = BallLiftSim

    def __init__(
        self,
        tasks: Sequence[Mapping[str, Any] | None],
        config: BallLiftConfig | Mapping[str, Any] | None = None,
    ) -> None:
        if isinstance(tasks, Mapping) or not isinstance(tasks, Sequence) or len(tasks) == 0:
            raise ValueError(f"tasks must be a non-empty sequence of task mappings, got {tasks!r}")
        self.config = make_config(config, self.config_class)
        self.sim = self.sim_class(list(tasks), self.config)
        self.num_envs = self.sim.num_envs
        self.single_observation_space = make_observation_space(
            self.config, len(self.sim.state_names)
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.sim.n_act,), dtype=np.float32)
        self.max_episode_steps = self.config.max_episode_steps
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._needs_reset = np.ones(self.num_envs, dtype=bool)
        self._last_reward = np.zeros(self.num_envs)
        self.clipped_action_count = np.zeros(self.num_envs, dtype=np.int64)

    def _rng(self, e: int, seed: int | None) -> np.random.Generator:
        # Same construction as gymnasium.Env.reset(seed=...), so env e matches a single env.
        if seed is not None or self._rngs[e] is None:
            self._rngs[e], _ = seeding.np_random(seed)
        return self._rngs[e]

    def _reset_envs(self, envs: list[int], seeds: list[int | None]):
        for e, s in zip(envs, seeds):
            self.sim.reset_scene(e, self._rng(e, s))
        self.sim.warmup(envs)
        obs = self.sim.observe()
        self.sim.start_shaping(obs, envs)
        for e in envs:
            self._needs_reset[e] = bool(obs["nonfinite"][e])
            self._last_reward[e] = 0.0
        return obs

    def reset(
        self, seed: int | Sequence[int] | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], list[dict]]:
        """Reset every env (int seed s: env i gets s + i). Returns (obs batch, infos)."""
        envs = list(range(self.num_envs))
        obs = self._reset_envs(envs, seeds_for(seed, self.num_envs))
        batch = {
            k: v for k, v in (("field", obs["field"]), ("state", obs["state"])) if v is not None
        }
        return batch, [step_info(obs, e, self.sim, 0) for e in envs]

    def reset_env(self, i: int, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """Reset env ``i`` only (the others do not move). Returns (its obs, its info)."""
        i = self._check_index(i)
        obs = self._reset_envs([i], seeds_for([seed], 1))
        return single_obs(obs, i), step_info(obs, i, self.sim, 0)

    def step(self, actions: np.ndarray):
        """Step all envs with ``actions`` (E, A) in one solver launch (A = 2; 4 in 3D).

        Returns:
            (obs dict of (E, ...) arrays, rewards (E,), terminated (E,), truncated (E,),
            infos: list of E dicts).

        Raises:
            ValueError: wrong shape or non-finite actions (before anything moves).
            RuntimeError: an env whose episode ended was not reset.
        """
        clipped, counts = validate_batch_actions(actions, self.num_envs, self.sim.n_act)
        if self._needs_reset.any():
            i = int(np.flatnonzero(self._needs_reset)[0])
            raise RuntimeError(f"env {i} must be reset (reset() or reset_env({i})) before step")
        self.clipped_action_count += counts
        envs = list(range(self.num_envs))
        self.sim.run(clipped, envs)
        obs = self.sim.observe()
        self.sim.add_shaping(obs, envs)
        terminated = obs["nonfinite"] | obs["ball_left_box"]
        truncated = (self.sim.steps >= self.config.max_episode_steps) & ~terminated
        self._needs_reset |= terminated | truncated
        self._last_reward = obs["reward"].copy()
        infos = [step_info(obs, e, self.sim, counts[e]) for e in envs]
        batch = {
            k: v for k, v in (("field", obs["field"]), ("state", obs["state"])) if v is not None
        }
        return batch, obs["reward"].astype(np.float64), terminated, truncated, infos

    def set_task(self, i: int, task: Mapping[str, Any]) -> None:
        """Switch env ``i``'s simulator parameters (runtime fields); reset it before stepping."""
        i = self._check_index(i)
        self.sim.apply_task(i, task)
        self._needs_reset[i] = True

    def render(self, i: int = 0) -> np.ndarray:
        """RGB frame uint8 (H, W, 3) of env ``i``."""
        i = self._check_index(i)
        hud = hud_lines(self.sim, i, float(self._last_reward[i]))
        return self.sim.frame(i, hud, style=self.config.render_style)
