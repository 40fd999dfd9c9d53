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

In 3D (``BallLift3D``, actions (4,)) the random controller draws four entries, the constant
one searches a grid over [-1, 1]^4, and the PD controller runs the same two loops on each
horizontal axis: the tube follows the ball in x and in z (the jet's crossing point at the
ball's height from both tilts, the off-centre hit along the ball's horizontal offset from the
box centre), and each tilt keeps the jet nearly upright at ``k_lean`` times the ball's
velocity along its axis, against the drift, as the 2D angle loop does. Its defaults
(``PD_DEFAULTS``) are softer loops and an escape guard that lets a ball heading out through an
open side fall onto the net. It lifts the ball through the target for a few steps after it
falls onto the jet, then loses it to the net or out of the box (a round jet kicks a sphere
sideways off its edge), so it earns about what resting on the net earns, as random and
constant actions do (docs/envs.md, "BallLift in 3D").

Each controller has ``reset(seed)`` and ``act(obs, info) -> (A,) float32`` (A = 2, 4 in 3D);
``CONTROLLERS`` maps names to factories ``factory(env=None, task=None, **kwargs)``.
``run_controller`` plays episodes of a named controller (through ``episodes.py``) and returns
returns, actions and the ball-height traces; ``traces.py`` draws them.
``python -m pearl_fluid.commands controllers --help`` runs them from the command line.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pearl_fluid.envs.episodes import run_episode


def _sim_of(env: Any) -> Any:
    """The ``BallLiftSim`` behind a single or vector BallLift env (None for other envs)."""
    return getattr(getattr(env, "unwrapped", env), "sim", None)


def _scales(env: Any) -> dict[str, float]:
    """Physical scales of BallLift's state vector (from the env, or the defaults); in 3D
    also ``half_d``, half the box's depth."""
    sim = _sim_of(env)
    if sim is None:
        return {"half_w": 0.5, "H": 1.0, "v": 4.0, "tube_v": 1.5, "angle": 0.5, "omega": 4.0,
                "accel": 20.0, "alpha": 60.0, "half_d": 0.5}  # fmt: skip
    out = {
        "half_w": sim.domain[0] / 2,
        "H": sim.domain[1],
        "v": sim.config.velocity_scale,
        "tube_v": sim.tube_speed_scale,
        "angle": sim.tube_angle_scale,
        "omega": sim.tube_omega_scale,
        "accel": float(sim.accel_limits[0, 0]),
        "alpha": float(sim.accel_limits[0, -1]),
    }
    if getattr(sim, "dim", 2) == 3:
        out["half_d"] = sim.domain[2] / 2
    return out


def _action_dim(env: Any) -> int:
    """Action entries of ``env`` (a single or vector env), 2 without an env."""
    if env is None:
        return 2
    space = getattr(env, "single_action_space", None) or getattr(env, "action_space", None)
    shape = getattr(space, "shape", None)
    return int(shape[0]) if shape else 2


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
        self.n = _action_dim(env)

    def reset(self, seed: int | None = None) -> None:
        """Restart the action stream (from ``seed`` if given)."""
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def act(self, obs: Any, info: Mapping | None = None) -> np.ndarray:
        """(A,) float32 in (-1, 1), A the env's action size (2 without an env)."""
        return np.tanh(self.rng.standard_normal(self.n)).astype(np.float32)


class ConstantController:
    """The same action every step; ``action=None`` finds the best one by grid search.

    Args:
        env: the env to search on (needed when ``action`` is None).
        task: unused.
        action: the constant action (A,) (A = 2, 4 in 3D), or None to search.
        grid: points per axis of the search grid over [-1, 1] (>= 2; grid^A points).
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
        # The env's action size; without one, a 2D or a 3D action as given.
        n = _action_dim(env) if env is not None else (a.size if a.size in (2, 4) else 2)
        if a.shape != (n,) or not np.isfinite(a).all():
            raise ValueError(f"constant action must be {n} finite numbers, got {action!r}")
        self.action = np.clip(a, -1.0, 1.0)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: Any, info: Mapping | None = None) -> np.ndarray:
        """The constant (A,) float32 action."""
        return self.action.copy()


#: PD defaults that differ between 2D and 3D (the other gains are shared). In 3D the 2D gains
#: overshoot within one 0.04 s control step (kd_x dt = 1.6, kd_a dt = 1.0: the commands
#: alternated sign every step), so the 3D loops are softer; an off-centre hit of at most 5 cm
#: (a round jet's edge kicks the ball sideways), and the escape guard (``guard_radius``).
#: The 3D values come from short sweeps (150 steps) on eight training tasks of
#: ``ball_lift_3d``, task seed 1.
PD_DEFAULTS: dict[int, dict[str, float | None]] = {
    2: {"kp_x": 400.0, "kd_x": 40.0, "kp_a": 150.0, "kd_a": 25.0, "max_offset": None,
        "guard_radius": None},
    3: {"kp_x": 150.0, "kd_x": 20.0, "kp_a": 60.0, "kd_a": 12.0, "max_offset": 0.05,
        "guard_radius": 0.2},
}  # fmt: skip


class PDController:
    """Feedback controller on BallLift's state vector (module docstring).

    Gains given as None take ``PD_DEFAULTS`` for the env's dimension.

    Args:
        env: a BallLift env (its scales and limits convert the normalised state).
        task: unused.
        kp_x: horizontal proportional gain, (m/s^2) per m of ball - outlet offset.
        kd_x: horizontal derivative gain, (m/s^2) per m/s of relative velocity.
        k_off: off-centre jet offset per m of height error above the target (m/m).
        t_d: look-ahead of the height error (s): the error used is dy + t_d * vy.
        base_offset: off-centre offset in m at zero (look-ahead) height error: a jet that
            hits the ball's side lifts it gently, where a centred one launches it upwards.
        max_offset: largest off-centre offset in m (2D default: ball radius + half the outlet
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
        dim: 2 or 3, the env's dimensions (None = the env's; 2 without an env).
        guard_radius: 3D only: when the ball, ``guard_time`` s ahead at its horizontal
            velocity, would be more than this many m from the box centre, the tube returns
            to the centre and lets the ball fall onto the net, instead of carrying it out
            through an open side on the jet.
        guard_time: 3D only: the look-ahead of ``guard_radius`` in s.
    """

    def __init__(
        self,
        env: Any = None,
        task: Any = None,
        kp_x: float | None = None,
        kd_x: float | None = None,
        k_off: float = 30.0,
        t_d: float = 0.3,
        base_offset: float = 0.0,
        max_offset: float | None = None,
        k_lean: float = 0.1,
        k_center: float = 0.0,
        kp_a: float | None = None,
        kd_a: float | None = None,
        max_tilt: float | None = None,
        index: int = 0,
        dim: int | None = None,
        guard_radius: float | None = None,
        guard_time: float = 0.3,
    ) -> None:
        sim = _sim_of(env)
        self.dim = int(getattr(sim, "dim", 2)) if dim is None else dim
        if self.dim not in PD_DEFAULTS:
            raise ValueError(f"dim must be 2 or 3, got {dim!r}")
        if self.dim == 2 and guard_radius is not None:
            raise ValueError("guard_radius is a setting of the 3D PD controller")
        given = {"kp_x": kp_x, "kd_x": kd_x, "kp_a": kp_a, "kd_a": kd_a,
                 "max_offset": max_offset, "guard_radius": guard_radius}  # fmt: skip
        gains = {k: (PD_DEFAULTS[self.dim][k] if v is None else v) for k, v in given.items()}
        self.s = _scales(env)
        self.kp_x, self.kd_x, self.k_off, self.t_d = gains["kp_x"], gains["kd_x"], k_off, t_d
        self.base_offset = float(base_offset)
        self.k_lean, self.k_center = k_lean, k_center
        self.kp_a, self.kd_a = gains["kp_a"], gains["kd_a"]
        self.max_tilt = self.s["angle"] if max_tilt is None else float(max_tilt)
        self.guard_radius, self.guard_time = gains["guard_radius"], float(guard_time)
        self.tube_length = float(sim.solver_config.tube_length) if sim is not None else 0.12
        radius = float(sim.radius[index]) if sim is not None else 0.05
        outlet = float(sim.tasks[index]["outlet_width"]) if sim is not None else 0.04
        # Default: far enough for the spread jet to miss the ball (ball radius + half the
        # outlet + 7 cm; + 2 cm, the first tuning, left the ball caught on the jet's edge).
        reach = radius + 0.5 * outlet + 0.07
        self.max_offset = reach if gains["max_offset"] is None else float(gains["max_offset"])

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray] | np.ndarray, info: Mapping | None = None):
        """(2,) float32 action from the ``state`` observation; (4,) in 3D."""
        st = np.asarray(obs["state"] if isinstance(obs, Mapping) else obs, dtype=np.float64)
        if self.dim == 3:
            return self._act_3d(st)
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

    def _act_3d(self, st: np.ndarray) -> np.ndarray:
        """The 2D laws on the x and z axes of the 3D state (``BallLift3D``'s table)."""
        s = self.s
        half = np.array([s["half_w"], s["half_d"]])
        ball = st[[0, 2]] * half  # (x, z) m from the box centre
        dy, vel = st[1] * s["H"], st[3:6] * s["v"]
        v_h, vy = vel[[0, 2]], vel[1]
        height = dy + st[17] * s["H"]
        tube_v = st[11:13] * s["tube_v"]
        tilt_z, tilt_x = st[13:15] * s["angle"]
        rate = st[15:17] * s["omega"]
        outlet = ball - st[18:20] * half
        # Where the (straight) jet crosses the ball's height, from the axis of both tilts.
        axis = np.array(
            [-math.sin(tilt_z), math.cos(tilt_z) * math.cos(tilt_x),
             math.cos(tilt_z) * math.sin(tilt_x)]
        )  # fmt: skip
        rise = max(height - self.tube_length * axis[1], 0.0)
        jet = outlet + rise * axis[[0, 2]] / axis[1]
        # Off-centre hit as in 2D, along the ball's horizontal offset from the box centre.
        err = dy + self.t_d * vy
        off = float(np.clip(self.base_offset + self.k_off * err, 0.0, self.max_offset))
        dist = float(np.hypot(*ball))
        away = ball / dist if dist > 1e-9 else np.zeros(2)
        jet_ref = ball + off * math.tanh(dist / 0.05) * away
        # A ball on its way out is let fall onto the net (an exit ends the episode).
        ahead = float(np.hypot(*(ball + self.guard_time * v_h)))
        if self.guard_radius is not None and ahead > self.guard_radius:
            jet_ref = np.zeros(2)
        accel = self.kp_x * (jet_ref - jet) + self.kd_x * (v_h - tube_v)
        # Each tilt as the 2D angle: + turns the jet toward - its axis (tilt_z toward -x;
        # -tilt_x toward -z), kept near k_lean * v + k_center * offset, against the drift.
        lean = np.clip(self.k_lean * v_h + self.k_center * ball, -self.max_tilt, self.max_tilt)
        angle = np.array([tilt_z, -tilt_x])
        omega = np.array([rate[0], -rate[1]])
        alpha = self.kp_a * (lean - angle) - self.kd_a * omega
        a = np.concatenate([accel / s["accel"], [alpha[0] / s["alpha"], -alpha[1] / s["alpha"]]])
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
        grid: points per axis (>= 2); grid^A points for A action entries (A = 4 in 3D).
        max_steps: steps per search episode (None = min(horizon, 100)).
        episodes: episodes per grid point (seeds ``seed``, ``seed + 1``, ...).
        seed: first seed.

    Returns:
        ``{"best_action": (A,), "best_return": float, "actions": (G^A, A), "returns": (G^A,)}``.
    """
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
        raise ValueError(f"grid must be an int >= 2, got {grid!r}")
    if max_steps is None:
        max_steps = min(int(getattr(env, "max_episode_steps", 100) or 100), 100)
    axis = np.linspace(-1.0, 1.0, grid)
    cands = np.array(list(itertools.product(axis, repeat=_action_dim(env))), dtype=np.float32)
    scores = np.array(
        [
            np.mean(
                [
                    run_episode(ConstantController(env, action=c), env, seed + k, max_steps)[
                        "return"
                    ]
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
