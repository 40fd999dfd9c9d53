"""Reference controllers for BallLift, their evaluation and the ball-height trace plot.

Three baselines to compare learned policies with (as in the seed's Figures 6 to 8):

- ``random``: a = tanh(N(0, I)), a fresh standard normal draw squashed into [-1, 1] each step.
- ``constant``: the best constant action, found by a grid search over [-1, 1]^2 (each grid
  point scored by its mean return over short episodes).
- ``pd``: a hand-written feedback controller. The tube follows the ball (PD on the horizontal
  offset between the ball and where the jet crosses its height), and the height error sets
  how far off-centre the jet hits: a ball above the target is hit off-centre (less momentum
  flux reaches it), from the side that pushes it towards the box centre; a ball at or below
  the target gets the jet right under it. A second PD loop keeps the tube nearly upright, at
  a small angle ``k_lean * vx`` against the ball's horizontal velocity. Gains were tuned by
  short sweeps (150 steps) on four training tasks of task seed 1, not the evaluation tasks of
  ``experiments/ball_lift/controllers.py``; docs/results_history.md compares it with the others. It
  keeps the ball airborne but does not hold it at the target: the ball swings between the net
  and the top of the box (about 14 % of the time within 5 cm of the target).

Each controller has ``reset(seed)`` and ``act(obs, info) -> (2,) float32``; ``CONTROLLERS``
maps names to factories ``factory(env=None, task=None, **kwargs)``. ``run_controller`` plays
episodes of a named controller (through ``episodes.py``) and returns returns, actions and the
ball-height traces; ``traces.py`` draws them. ``python -m pearl_fluid.commands controllers
--help`` runs them from the command line.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pearl_fluid.envs.episodes import run_episode


def _sim_of(env: Any) -> Any:
    """The ``BallLiftSim`` behind a single or vector BallLift env (None for other envs)."""
    return getattr(getattr(env, "unwrapped", env), "sim", None)


def _scales(env: Any) -> dict[str, float]:
    """Physical scales of BallLift's state vector (from the env, or the defaults)."""
    sim = _sim_of(env)
    if sim is None:
        return {"half_w": 0.5, "H": 1.0, "v": 4.0, "tube_v": 1.5, "angle": 0.5, "omega": 4.0,
                "accel": 20.0, "alpha": 60.0}  # fmt: skip
    return {
        "half_w": sim.domain[0] / 2,
        "H": sim.domain[1],
        "v": sim.config.velocity_scale,
        "tube_v": sim.tube_speed_scale,
        "angle": sim.tube_angle_scale,
        "omega": sim.tube_omega_scale,
        "accel": float(sim.accel_limits[0, 0]),
        "alpha": float(sim.accel_limits[0, 1]),
    }


class RandomController:
    """Random actions: tanh of a standard normal draw per entry and step.

    Args:
        env: unused (for the common factory signature).
        task: unused.
        seed: seed of the action generator.
    """

    def __init__(self, env: Any = None, task: Any = None, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the action stream (from ``seed`` if given)."""
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def act(self, obs: Any, info: Mapping | None = None) -> np.ndarray:
        """(2,) float32 in (-1, 1)."""
        return np.tanh(self.rng.standard_normal(2)).astype(np.float32)


class ConstantController:
    """The same action every step; ``action=None`` finds the best one by grid search.

    Args:
        env: the env to search on (needed when ``action`` is None).
        task: unused.
        action: the constant action (2,), or None to search.
        grid: points per axis of the search grid over [-1, 1] (>= 2).
        search_steps: episode length of each search episode (None = min(horizon, 100)).
        search_episodes: episodes per grid point.
        seed: seed of the first search episode.
    """

    def __init__(
        self,
        env: Any = None,
        task: Any = None,
        action: Sequence[float] | None = None,
        grid: int = 5,
        search_steps: int | None = None,
        search_episodes: int = 1,
        seed: int = 0,
    ) -> None:
        self.search: dict[str, Any] | None = None
        if action is None:
            if env is None:
                raise ValueError("ConstantController needs an env to search or an action")
            self.search = grid_search_constant(
                env, grid=grid, max_steps=search_steps, episodes=search_episodes, seed=seed
            )
            action = self.search["best_action"]
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (2,) or not np.isfinite(a).all():
            raise ValueError(f"constant action must be 2 finite numbers, got {action!r}")
        self.action = np.clip(a, -1.0, 1.0)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: Any, info: Mapping | None = None) -> np.ndarray:
        """The constant (2,) float32 action."""
        return self.action.copy()


class PDController:
    """Feedback controller on BallLift's state vector (module docstring).

    Args:
        env: a BallLift env (its scales and limits convert the normalised state).
        task: unused.
        kp_x: horizontal proportional gain, (m/s^2) per m of ball - outlet offset.
        kd_x: horizontal derivative gain, (m/s^2) per m/s of relative velocity.
        k_off: off-centre jet offset per m of height error above the target (m/m).
        t_d: look-ahead of the height error (s): the error used is dy + t_d * vy.
        base_offset: off-centre offset in m at zero (look-ahead) height error: a jet that
            hits the ball's side lifts it gently, where a centred one launches it upwards.
        max_offset: largest off-centre offset in m (None = ball radius + half the outlet
            width + 7 cm: the jet spreads to about 10 cm at the target heights, so this lets
            it miss the ball entirely).
        k_lean: commanded tube angle per m/s of horizontal ball velocity (rad s/m).
        k_center: commanded tube angle per m of ball offset from the box centre (rad/m):
            positive tilts the jet towards the centre, so its sideways momentum pushes a
            drifting ball back (without it a ball at a side wall sits there on the jet).
        kp_a: angular proportional gain, (rad/s^2) per rad.
        kd_a: angular derivative gain, (rad/s^2) per rad/s.
        max_tilt: largest commanded angle in rad (None = the tube's angle limit).
        index: which environment of a vector env ``env`` this controller drives (its ball
            radius and outlet width set ``max_offset``).
    """

    def __init__(
        self,
        env: Any = None,
        task: Any = None,
        kp_x: float = 400.0,
        kd_x: float = 40.0,
        k_off: float = 30.0,
        t_d: float = 0.3,
        base_offset: float = 0.0,
        max_offset: float | None = None,
        k_lean: float = 0.1,
        k_center: float = 0.0,
        kp_a: float = 150.0,
        kd_a: float = 25.0,
        max_tilt: float | None = None,
        index: int = 0,
    ) -> None:
        self.s = _scales(env)
        self.kp_x, self.kd_x, self.k_off, self.t_d = kp_x, kd_x, k_off, t_d
        self.base_offset = float(base_offset)
        self.k_lean, self.k_center = k_lean, k_center
        self.kp_a, self.kd_a = kp_a, kd_a
        self.max_tilt = self.s["angle"] if max_tilt is None else float(max_tilt)
        sim = _sim_of(env)
        self.tube_length = float(sim.solver_config.tube_length) if sim is not None else 0.12
        radius = float(sim.radius[index]) if sim is not None else 0.05
        outlet = float(sim.tasks[index]["outlet_width"]) if sim is not None else 0.04
        # Default: far enough for the spread jet to miss the ball (ball radius + half the
        # outlet + 7 cm; + 2 cm, the first tuning, left the ball caught on the jet's edge).
        reach = radius + 0.5 * outlet + 0.07
        self.max_offset = reach if max_offset is None else float(max_offset)

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray] | np.ndarray, info: Mapping | None = None):
        """(2,) float32 action from the ``state`` observation."""
        st = np.asarray(obs["state"] if isinstance(obs, Mapping) else obs, dtype=np.float64)
        s = self.s
        ball_x = st[0] * s["half_w"]  # m from the box centre
        dy, vx, vy = st[1] * s["H"], st[2] * s["v"], st[3] * s["v"]
        height = dy + st[9] * s["H"]  # ball height, m
        tube_vx = st[6] * s["tube_v"]
        angle, omega = st[7] * s["angle"], st[8] * s["omega"]
        outlet_x = ball_x - st[10] * s["half_w"]
        # Where the (straight) jet crosses the ball's height: the tilt shifts it sideways.
        rise = max(height - self.tube_length * math.cos(angle), 0.0)
        jet_x = outlet_x - rise * math.tan(angle)
        # Too high -> hit the ball off-centre (less of the jet's momentum flux reaches it),
        # from the side away from the box centre so the sideways push points to the centre;
        # at or below the target -> the jet right under the ball. tanh: no chatter at x = 0.
        err = dy + self.t_d * vy
        off = float(np.clip(self.base_offset + self.k_off * err, 0.0, self.max_offset))
        jet_ref = ball_x + off * math.tanh(ball_x / 0.05)
        accel = self.kp_x * (jet_ref - jet_x) + self.kd_x * (vx - tube_vx)
        # The angle loop keeps the tube nearly upright (a lean with the drift helped in tuning).
        # CCW + tilts the jet to the left (-x): a ball right of the centre gets a positive angle.
        lean = self.k_lean * vx + self.k_center * ball_x
        target_angle = float(np.clip(lean, -self.max_tilt, self.max_tilt))
        alpha = self.kp_a * (target_angle - angle) - self.kd_a * omega
        a = np.array([accel / s["accel"], alpha / s["alpha"]])
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def _mpc(env: Any = None, task: Any = None, **kwargs: Any) -> Any:
    """The sampling MPC (``pearl_fluid.envs.mpc``; its env needs planning envs)."""
    from pearl_fluid.envs.mpc import MPCController

    return MPCController(env=env, task=task, **kwargs)


#: name -> factory(env=None, task=None, **kwargs) of a controller.
CONTROLLERS: dict[str, Callable[..., Any]] = {
    "random": RandomController,
    "constant": ConstantController,
    "pd": PDController,
    "mpc": _mpc,
}


def grid_search_constant(
    env: Any, grid: int = 5, max_steps: int | None = None, episodes: int = 1, seed: int = 0
) -> dict[str, Any]:
    """Score every constant action on a ``grid`` x ``grid`` lattice of [-1, 1]^2.

    Args:
        env: the env to search on.
        grid: points per axis (>= 2).
        max_steps: steps per search episode (None = min(horizon, 100)).
        episodes: episodes per grid point (seeds ``seed``, ``seed + 1``, ...).
        seed: first seed.

    Returns:
        ``{"best_action": (2,), "best_return": float, "actions": (G*G, 2), "returns": (G*G,)}``.
    """
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
        raise ValueError(f"grid must be an int >= 2, got {grid!r}")
    if max_steps is None:
        max_steps = min(int(getattr(env, "max_episode_steps", 100) or 100), 100)
    axis = np.linspace(-1.0, 1.0, grid)
    cands = np.array([(a, b) for a in axis for b in axis], dtype=np.float32)
    scores = np.array(
        [
            np.mean(
                [
                    run_episode(ConstantController(action=c), env, seed + k, max_steps)["return"]
                    for k in range(episodes)
                ]
            )
            for c in cands
        ]
    )
    best = int(np.argmax(scores))
    return {
        "best_action": cands[best],
        "best_return": float(scores[best]),
        "actions": cands,
        "returns": scores,
    }


def run_controller(
    name: str,
    env: Any,
    episodes: int = 1,
    seed: int = 0,
    max_steps: int | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Run the reference controller ``name`` for ``episodes`` episodes.

    Args:
        name: a key of ``CONTROLLERS`` (``random``, ``constant``, ``pd``).
        env: the env (a BallLift for meaningful height traces).
        episodes: number of episodes (seeds ``seed``, ``seed + 1``, ...).
        seed: first seed (also seeds the random controller and the constant search).
        max_steps: per-episode step limit (None = the env's horizon).
        **kwargs: controller options (e.g. ``grid`` for ``constant``, gains for ``pd``).

    Returns:
        dict with ``controller``, ``returns`` (list), ``mean_return``, ``std_return``,
        ``episodes`` (the ``run_episode`` dicts) and, for ``constant``, ``search``.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; available {sorted(CONTROLLERS)}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    if name in ("random", "constant"):
        kwargs.setdefault("seed", seed)
    controller = CONTROLLERS[name](env=env, **kwargs)
    runs = [run_episode(controller, env, seed + k, max_steps) for k in range(episodes)]
    returns = [r["return"] for r in runs]
    out: dict[str, Any] = {
        "controller": name,
        "returns": returns,
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "episodes": runs,
    }
    if getattr(controller, "search", None) is not None:
        out["search"] = controller.search
    return out
