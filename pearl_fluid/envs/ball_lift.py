"""BallLift: hold a rigid ball at a target height with a turbulent water jet.

A tube stands on the floor of a box that is the seed's: open on the left, right and bottom,
so water drains and its particles are recycled, and the top bounces. The ball is held only by
the top and by a net at ``ball_floor`` (default 0.15 m, just above the tube's outlet; water
passes through it), which catches it (a ball that lands on it stops) so the jet can lift it
again. A ball pushed out through an open side is lost and ends the episode.
(``ball_walls=True`` makes the open sides walls for the ball, as release 0.1.0 did; that is
not the seed's box.) The tube ejects water (or jelly) continuously, with an
Ornstein-Uhlenbeck fluctuation of speed and direction at the outlet, so no fixed tube position
and angle keeps the ball at the target: the controller must react. The agent controls the
tube's horizontal and angular acceleration.

Action ``Box(-1, 1, (2,))``, scaled to the solver's limits and held over the substeps of one
control period (``control_period``, default 0.04 s):

| entry | meaning | scale |
|---|---|---|
| ``a[0]`` | horizontal acceleration of the tube, + = right | ``tube_max_accel`` m/s^2 |
| ``a[1]`` | angular acceleration of the tube, + = counter-clockwise | ``tube_max_alpha`` rad/s^2 |

Out-of-range entries are clipped (and counted in ``info["clipped_actions"]``); NaN, infinite
or wrong-shape actions raise ``ValueError``. The tube's speed, angular speed, position and angle
are clamped by the solver (``tube_max_speed``, ``tube_max_omega``, ``tube_angle_limit``); the
tube may travel the whole floor (``tube_x_limits`` = its half width from each side), so it can
reach a ball resting at a side wall.

Observation ``Dict``:

| key | shape | entry | meaning | scale (value 1 =) |
|---|---|---|---|---|
| ``field`` | (3, H, W) float32 | 0, 1 | fluid vx, vy on a fixed H x W grid | max_speed, 8 m/s |
| | | 2 | fluid mass per sample cell | water density x cell area |
| ``state`` | (11,) float32 | 0 | ball x - box centre | W / 2 |
| | | 1 | ball height - target height c* | H |
| | | 2, 3 | ball velocity vx, vy | ``velocity_scale`` (4 m/s) |
| | | 4 | ball angular velocity (CCW +) | ``omega_scale`` (20 rad/s) |
| | | 5 | tube x - box centre | W / 2 |
| | | 6 | tube horizontal velocity | ``tube_max_speed`` (default 1.5 m/s) |
| | | 7 | tube angle from vertical (CCW +) | ``tube_angle_limit`` (default 0.5 rad) |
| | | 8 | tube angular velocity | ``tube_max_omega`` (default 4 rad/s) |
| | | 9 | target height c* | H |
| | | 10 | ball x - outlet x | W / 2 |

The field grid (default 32 x 32) is independent of ``n_grid``; entries are clipped to
[-1, 1] (velocities) and [0, 1] (mass). Its axes follow the solver's ``sample_velocity_grid``
(see docs/sim.md). With ``observe_field=False`` the observation holds only ``state``. The
scales are constants (solver defaults), never task parameters, so they do not leak the task.

Reward (the seed's form), per transition, after the step:

    r = w_c ln(e - n_c (c - c*)^2) + w_v ln(e - n_v |v|^2),   |v|^2 = vx^2 + vy^2 + (omega r)^2

with both arguments clamped to [1, e], so each term lies in [0, w] and r in [0, w_c + w_v]
(defaults w_c = 10, w_v = 1, sum 11). ``n_c = (e - 1) / tol_c^2`` with tol_c =
``reward_height_tolerance`` (default 0.1 m, about a ball diameter, below the gap between a
resting ball and its target, so a ball on the net earns no height reward; None = the seed's
``d_max = max(c* - f - r, H - r - c*)``, the largest reachable height error, f =
``ball_floor``); ``n_v = (e - 1) / tol_v^2`` with tol_v = ``reward_speed_tolerance`` (default
None = the seed's ``v_max = max(jet_speed, sqrt(2 g (H - 2 r)))``). Both terms are in
``info``. With ``reward_shaping_weight`` w_s > 0 the reward also carries
``F = Phi(s') - Phi(s)``, ``Phi = w_s max(0, 1 - |c - c*| / H)``, with Phi = 0 after an exit
or a non-finite state (so leaving the box costs the potential held): a policy-invariant
shaping term whose sum over an episode is Phi(last) - Phi(first), in ``info["reward_shaping"]``.

| termination | condition |
|---|---|
| ``truncated`` | after ``max_episode_steps`` steps (default 250 = 10 s) |
| ``terminated`` | the ball's centre left by an open side (``info["ball_left_box"]``, reward 0) |
| ``terminated`` | the simulation went non-finite (``info["nonfinite"]``, reward 0) |

``info``: ``ball_height`` (m), ``target_height`` (m), ``reward_height``, ``reward_velocity``,
``reward_shaping`` (0 at reset), ``reward_seed`` (the reward under the seed's tolerances,
for reporting), ``within_5cm`` (1.0 when the ball centre is within 5 cm of the target, else
0.0), ``nonfinite`` (bool), ``ball_left_box`` (bool),
``clipped_actions`` (int), ``time`` (s into the episode), ``particles`` (active count),
``dropped_particles`` (emissions lost to a full pool, cumulative).

Reset: the tube stands at the centre +- ``tube_start_spread``, upright and still; the ball
rests near the top (``ball_start_gap`` below it) above the tube +- ``ball_start_spread``; then
``warmup_time`` (0.2 s) runs with the ball held, so the jet is established. The same seed gives
the same episode (the reset draws and the turbulence are seeded from it).

Task parameters (``set_task``; see ``pearl_fluid.tasks.ball_lift`` for the sampled ranges):
``ball_radius`` m, ``ball_density`` kg/m^3, ``jet_speed`` m/s, ``outlet_width`` m,
``turbulence_amplitude`` -, ``turbulence_time_scale`` s, ``target_height`` m, ``gravity`` m/s^2
(magnitude), ``sound_speed`` m/s, ``viscosity`` Pa*s, ``material`` ("water" | "jelly").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pearl_fluid.envs.actions import validate_action
from pearl_fluid.envs.ball_lift_core import (
    DEFAULT_TASK,
    EPISODE_METRICS,
    STATE_NAMES,
    TASK_KEYS,
    BallLiftConfig,
    BallLiftSim,
    hud_lines,
    make_config,
    make_observation_space,
    single_obs,
    step_info,
)

__all__ = [
    "DEFAULT_TASK",
    "STATE_NAMES",
    "TASK_KEYS",
    "BallLift",
    "BallLiftConfig",
]


class BallLift(gym.Env):
    """The BallLift environment (one task); tables in the module docstring.

    Args:
        task: mapping of task parameters (``DEFAULT_TASK`` keys; missing ones take the
            defaults); a ``TaskParams`` of ``ball_lift`` works.
        config: a ``BallLiftConfig`` or a mapping of its fields (None = defaults).
        render_mode: only ``"rgb_array"``.
        planning_envs: extra environments in the same batched solver that the episode never
            steps: scratch clones for a planner (``pearl_fluid.envs.mpc``), which copies the
            real env (env 0) into them with ``sim.copy_env``.

    Taichi must be initialised first (``pearl_fluid.sim.runtime.init_taichi``; the entry points
    do it from ``sim.*``): the solver raises ``RuntimeError`` otherwise.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 25}
    episode_metrics = EPISODE_METRICS
    #: The settings class and the batched simulation behind the env (``BallLift3D`` swaps both).
    config_class: ClassVar[type[BallLiftConfig]] = BallLiftConfig
    sim_class: ClassVar[type[BallLiftSim]] = BallLiftSim

    def __init__(
        self,
        task: Mapping[str, Any] | None = None,
        config: BallLiftConfig | Mapping[str, Any] | None = None,
        render_mode: str = "rgb_array",
        planning_envs: int = 0,
    ) -> None:
        if render_mode != "rgb_array":
            raise ValueError(f"render_mode must be 'rgb_array', got {render_mode!r}")
        if isinstance(planning_envs, bool) or not isinstance(planning_envs, int):
            raise TypeError(f"planning_envs must be an int, got {planning_envs!r}")
        if not 0 <= planning_envs <= 256:
            raise ValueError(f"planning_envs={planning_envs} out of range; allowed [0, 256]")
        self.config = make_config(config, self.config_class)
        self.render_mode = render_mode
        self.sim = self.sim_class([task] * (1 + planning_envs), self.config)
        self.planning_envs = planning_envs
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.sim.step_duration)}
        self.action_space = spaces.Box(-1.0, 1.0, (self.sim.n_act,), dtype=np.float32)
        self.observation_space = make_observation_space(self.config, len(self.sim.state_names))
        self.max_episode_steps = self.config.max_episode_steps
        self.clipped_action_count = 0  # out-of-range action entries clipped so far
        self._done = True
        self._last: dict[str, Any] | None = None
        self._last_reward = 0.0

    @property
    def task(self) -> dict[str, Any]:
        """The current task's parameters (defaults filled in)."""
        return dict(self.sim.tasks[0])

    def set_task(self, task: Mapping[str, Any]) -> None:
        """Switch the simulator's parameters (no recompilation); takes effect at reset."""
        self.sim.apply_task(0, task)
        self._done = True

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict]:
        """Start an episode (see the module docstring). Returns (obs, info)."""
        super().reset(seed=seed)
        if options and "task" in options:
            self.sim.apply_task(0, options["task"])
        self.sim.reset_scene(0, self.np_random)
        self.sim.warmup([0])
        obs = self.sim.observe()
        self.sim.start_shaping(obs, [0])
        self._last, self._last_reward, self._done = obs, 0.0, bool(obs["nonfinite"][0])
        return single_obs(obs, 0), step_info(obs, 0, self.sim, 0)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        """Advance one control period with ``action`` (module docstring)."""
        if self._done:
            raise RuntimeError("BallLift: episode is over (or not started), call reset() first")
        a, n_clipped = validate_action(action, self.sim.n_act)
        self.clipped_action_count += n_clipped
        self.sim.run(a[None, :], [0])
        obs = self.sim.observe()
        self.sim.add_shaping(obs, [0])
        terminated = bool(obs["nonfinite"][0] or obs["ball_left_box"][0])
        truncated = bool(self.sim.steps[0] >= self.config.max_episode_steps) and not terminated
        self._done = terminated or truncated
        self._last, self._last_reward = obs, float(obs["reward"][0])
        return (
            single_obs(obs, 0),
            float(obs["reward"][0]),
            terminated,
            truncated,
            step_info(obs, 0, self.sim, n_clipped),
        )

    def render(self) -> np.ndarray:
        """RGB frame uint8 (H, W, 3): particles by speed, ball, tube, target line, HUD."""
        hud = hud_lines(self.sim, 0, self._last_reward)
        return self.sim.frame(0, hud, style=self.config.render_style)

    def close(self) -> None:
        """Nothing to release (Taichi fields live as long as the runtime)."""
