"""BallLift's specification: task parameters, env settings, state layout and the reward.

Pure Python and NumPy (no solver): ``DEFAULT_TASK`` (the physical parameters of one task and
their defaults), ``BallLiftConfig`` (env settings that are not randomized per task), the
``state`` vector layout, task validation, and the seed's reward in closed form. Used by
``ball_lift_core.BallLiftSim`` and by the ``ball_lift`` task family.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np

E_CONST = math.e

#: The physical parameters of one BallLift task and their defaults (SI units).
DEFAULT_TASK: dict[str, Any] = {
    "ball_radius": 0.05,  # m
    "ball_density": 1500.0,  # kg/m^3
    "jet_speed": 3.5,  # m/s, mean outlet speed along the tube axis
    "outlet_width": 0.04,  # m
    "turbulence_amplitude": 0.1,  # -, relative speed fluctuation (and rad of direction)
    "turbulence_time_scale": 0.1,  # s, correlation time of the OU fluctuation
    "target_height": 0.45,  # m, target height of the ball centre
    "gravity": 9.81,  # m/s^2, magnitude (pointing down)
    "sound_speed": 15.0,  # m/s, water bulk modulus K = rho0 c^2
    "viscosity": 1.0e-3,  # Pa*s
    "material": "water",  # "water" | "jelly": what the jet emits
}
TASK_KEYS = tuple(DEFAULT_TASK)

# Index and meaning of every entry of the "state" observation (see BallLift's docstring).
STATE_NAMES = (
    "ball_dx",
    "ball_dy",
    "ball_vx",
    "ball_vy",
    "ball_omega",
    "tube_x",
    "tube_vx",
    "tube_angle",
    "tube_omega",
    "target_height",
    "ball_minus_outlet_x",
)
STATE_DIM = len(STATE_NAMES)
STATE_BOUND = 20.0  # every state entry is clipped into [-20, 20] (physically it stays ~[-3, 3])


@dataclass
class BallLiftConfig:
    """Environment settings (not randomized per task).

    Attributes:
        control_period: simulated time per env step in s (the action holds for that long).
        max_episode_steps: horizon in env steps; ``truncated`` is set there.
        field_resolution: (H, W) of the observed velocity field, independent of ``n_grid``.
        observe_field: include ``"field"`` in the observation (off: ``"state"`` only).
        reward_weight_height: w_c of the height term (-).
        reward_weight_velocity: w_v of the velocity term (-); w_c + w_v bounds the reward.
        reward_height_tolerance: height error in m at which the height term reaches 0
            (n_c = (e - 1) / tol^2). Default 0.1 m, about one ball diameter (0.08 - 0.12 m)
            and below the smallest gap between a resting ball and its target in the default
            ranges (0.115 m), so a ball lying on the net earns no height reward. None = the
            seed's choice, the largest reachable error (a resting ball then earns ~9 of 10).
        reward_speed_tolerance: ball speed in m/s (|v| with the rim speed omega r) at which
            the velocity term reaches 0 (n_v = (e - 1) / tol^2). None (default) = the seed's
            choice, the faster of the jet and a fall across the box.
        reward_shaping_weight: w_s of a potential-based height shaping term added to the
            reward, F = Phi(s') - Phi(s) with Phi = w_s max(0, 1 - |c - c*| / H) (Phi = 0 once
            the ball has left the box or the state is non-finite). It pays every step the
            ball climbs toward its target, where the height term is flat zero beyond the
            tolerance; being a difference of potentials it leaves the optimal policies of the
            undiscounted task unchanged (Ng, Harada and Russell 1999), and an episode's terms
            sum to Phi(last) - Phi(first), so a return moves by at most w_s
            (``info["reward_shaping"]`` holds each term). 0 (default) = off.
        velocity_scale: speed in m/s that maps to 1 in the state vector.
        omega_scale: ball angular speed in rad/s that maps to 1 in the state vector.
        warmup_time: at reset, simulated time in s with the ball held fixed, so the episode
            starts with an established jet (0 = none).
        tube_start_spread: half width in m of the uniform tube start around the centre.
        ball_start_spread: half width in m of the uniform ball start around the tube.
        ball_start_gap: gap in m between the ball top and the domain top at reset.
        ball_floor: height in m of the net that catches the ball (water passes through it):
            a resting ball lies on it, above the tube's outlet, where the jet can lift it
            again. None = tube length + 0.03 m; 0 = the box floor.
        ball_walls: the open sides of the box are walls for the ball (slip; water still
            drains through them). False (default) is the seed's box: the ball is held only
            by the bouncing top and by the net, and a ball whose centre leaves through an
            open side ends the episode (``terminated``, ``info["ball_left_box"]``). True keeps
            the ball in on every side, as release 0.1.0 did; it is not the seed's box, and a
            tilted jet can then pin the ball against a side wall.
        render_width: width of ``render()`` frames (and of the play window) in pixels; 512
            is a size a person watches, the height follows the box's aspect ratio.
        render_style: how ``render()`` draws the fluid: ``"water"`` (a shaded body),
            ``"speed"`` (the body coloured by speed) or ``"particles"`` (the particles).
        time_step: the solver's ``time_step``: ``"adaptive"`` (default): each env sizes its
            substeps at every control step from its own sound speed and a bound on its present
            speeds (``Solver.step_bounds``), so a slow, soft task takes fewer substeps;
            ``"fixed"``: every substep is sized for the solver's compiled maxima (release
            0.1.0's integrator).
        solver: overrides of the solver's ``SolverConfig`` (e.g. ``n_grid``, ``max_particles``,
            ``arch``); ``n_envs``, ``ball_in_box`` and ``time_step`` are set by the env.
    """

    control_period: float = 0.04
    max_episode_steps: int = 250
    field_resolution: tuple[int, int] = (32, 32)
    observe_field: bool = True
    reward_weight_height: float = 10.0
    reward_weight_velocity: float = 1.0
    reward_height_tolerance: float | None = 0.1
    reward_speed_tolerance: float | None = None
    reward_shaping_weight: float = 0.0
    velocity_scale: float = 4.0
    omega_scale: float = 20.0
    warmup_time: float = 0.2
    tube_start_spread: float = 0.05
    ball_start_spread: float = 0.03
    ball_start_gap: float = 0.05
    ball_floor: float | None = None
    ball_walls: bool = False
    render_width: int = 512
    render_style: str = "water"
    time_step: str = "adaptive"
    solver: dict[str, Any] = field(default_factory=dict)

    #: Space dimensions of the env (``field_resolution`` has one size per dimension).
    dim: ClassVar[int] = 2
    #: ``SolverConfig`` fields the env's solver takes unless ``solver`` overrides them (2D:
    #: none, the solver's own defaults are BallLift's; the 3D config sets its box here).
    solver_defaults: ClassVar[Mapping[str, Any]] = {}

    def solver_kwargs(self) -> dict[str, Any]:
        """The ``SolverConfig`` fields of this env: ``solver_defaults`` updated by ``solver``
        (fresh copies; ``n_envs``, ``ball_in_box`` and ``time_step`` are the env's own)."""
        out = {
            k: (dict(v) if isinstance(v, Mapping) else v) for k, v in self.solver_defaults.items()
        }
        out.update(self.solver)
        return out

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field and its allowed range."""
        for name in ("control_period", "velocity_scale", "omega_scale"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        for name in (
            "reward_weight_height",
            "reward_weight_velocity",
            "reward_shaping_weight",
            "warmup_time",
            "tube_start_spread",
            "ball_start_spread",
            "ball_start_gap",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")
        for name in ("reward_height_tolerance", "reward_speed_tolerance"):
            v = getattr(self, name)
            ok = v is None or (
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            )
            if not ok or (v is not None and v <= 0):
                raise ValueError(f"{name} must be None or > 0, got {v!r}")
        f = self.ball_floor
        if f is not None and not (isinstance(f, int | float) and 0 <= f < 0.5):
            raise ValueError(f"ball_floor must be None or in [0, 0.5) m, got {f!r}")
        h = self.max_episode_steps
        if isinstance(h, bool) or not isinstance(h, int) or h < 1:
            raise ValueError(f"max_episode_steps must be an int >= 1, got {h!r}")
        res = tuple(self.field_resolution)
        if len(res) != self.dim or not all(isinstance(r, int) and 4 <= r <= 512 for r in res):
            count = {2: "two", 3: "three"}[self.dim]
            raise ValueError(f"field_resolution must be {count} ints in [4, 512], got {res!r}")
        if not isinstance(self.ball_walls, bool):
            raise TypeError(f"ball_walls must be a bool, got {self.ball_walls!r}")
        if "ball_in_box" in self.solver:
            raise ValueError("solver.ball_in_box is set by the env; use ball_walls instead")
        if "time_step" in self.solver:
            raise ValueError("solver.time_step is set by the env; use time_step instead")
        if self.time_step not in ("fixed", "adaptive"):
            raise ValueError(f"time_step={self.time_step!r} unknown; allowed 'fixed', 'adaptive'")
        if self.render_style not in ("water", "speed", "particles"):
            raise ValueError(
                f"render_style={self.render_style!r} unknown; allowed 'water', 'speed', 'particles'"
            )
        if not isinstance(self.render_width, int) or self.render_width < 16:
            raise ValueError(f"render_width must be an int >= 16, got {self.render_width!r}")
        if not isinstance(self.solver, Mapping):
            raise TypeError(f"solver must be a mapping of SolverConfig fields, got {self.solver!r}")
        if "n_envs" in self.solver:
            raise ValueError("solver.n_envs is set by the env (one per task); remove it")

    def as_dict(self) -> dict[str, Any]:
        """A plain dict copy."""
        return asdict(self)


def make_config(
    config: BallLiftConfig | Mapping[str, Any] | None, cls: type[BallLiftConfig] = BallLiftConfig
) -> BallLiftConfig:
    """A validated ``cls`` (``BallLiftConfig`` or a subclass) from a config of that class, a
    mapping of its fields, or None (the defaults)."""
    if config is None:
        cfg = cls()
    elif isinstance(config, cls) and config.dim == cls.dim:
        cfg = config
    elif isinstance(config, Mapping):
        known = set(cls.__dataclass_fields__)
        bad = sorted(set(config) - known)
        if bad:
            raise ValueError(f"unknown {cls.__name__} fields {bad}; allowed {sorted(known)}")
        cfg = cls(**dict(config))
        cfg.field_resolution = tuple(cfg.field_resolution)
        cfg.solver = dict(cfg.solver)
    else:
        raise TypeError(f"config must be a {cls.__name__} or a mapping, got {config!r}")
    cfg.validate()
    return cfg


def complete_task(
    task: Mapping[str, Any] | None, defaults: Mapping[str, Any] = DEFAULT_TASK
) -> dict[str, Any]:
    """The task's physical parameters with defaults filled in; unknown keys raise.

    Args:
        task: mapping of ``DEFAULT_TASK`` keys (a ``TaskParams`` of ``ball_lift`` works), or
            None for the defaults.
        defaults: the values of missing keys (the same keys as ``DEFAULT_TASK``; the 3D env
            passes its own).

    Raises:
        ValueError: unknown key, or a value out of its basic range (solver limits are checked
            by the solver itself, naming the parameter).
    """
    if task is None:
        return dict(defaults)
    if not isinstance(task, Mapping):
        raise TypeError(f"a BallLift task must be a mapping, got {task!r}")
    bad = sorted(set(task) - set(TASK_KEYS))
    if bad:
        raise ValueError(f"unknown BallLift task parameters {bad}; allowed {list(TASK_KEYS)}")
    out = {**defaults, **dict(task)}
    for key in TASK_KEYS:
        if key == "material":
            if out[key] not in ("water", "jelly"):
                raise ValueError(f"material must be 'water' or 'jelly', got {out[key]!r}")
            continue
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
            raise TypeError(f"task parameter {key} must be a real number, got {v!r}")
        if not math.isfinite(float(v)):
            raise ValueError(f"task parameter {key} must be finite, got {v!r}")
        out[key] = float(v)
    for key in ("ball_radius", "ball_density", "gravity", "target_height"):
        if out[key] <= 0:
            raise ValueError(f"task parameter {key} must be > 0, got {out[key]}")
    return out


def reward_constants(
    task: Mapping[str, Any],
    domain: Sequence[float],
    floor: float = 0.0,
    height_tolerance: float | None = None,
    speed_tolerance: float | None = None,
) -> tuple[float, float]:
    """(n_c in 1/m^2, n_v in s^2/m^2): the sharpness of the two reward logarithms.

    ``n = (e - 1) / tol^2`` maps an error of ``tol`` to ln(1) = 0 (larger errors are clamped
    there). Given tolerances are used as they are. Without them, the seed's choice: the ball
    centre can be anywhere in [floor + r, H - r], so the largest reachable height error is
    ``d_max = max(c* - floor - r, H - r - c*)``, and the largest speed is the faster of the jet
    and a fall over the whole box, ``v_max = max(U, sqrt(2 g (H - 2 r)))``.

    Args:
        task: the task's parameters (``ball_radius``, ``target_height``, ``jet_speed``,
            ``gravity``).
        domain: (W, H) in m.
        floor: height of the ball's floor (net) in m.
        height_tolerance: height error in m where the height term reaches 0 (None = d_max).
        speed_tolerance: speed in m/s where the velocity term reaches 0 (None = v_max).
    """
    r, c_star, H = float(task["ball_radius"]), float(task["target_height"]), float(domain[1])
    if height_tolerance is None:
        height_tolerance = max(c_star - floor - r, H - r - c_star, 1e-6)
    if speed_tolerance is None:
        speed_tolerance = max(
            float(task["jet_speed"]),
            math.sqrt(2.0 * float(task["gravity"]) * max(H - 2 * r, 0.0)),
        )
    for name, tol in (("height_tolerance", height_tolerance), ("speed_tolerance", speed_tolerance)):
        if not (math.isfinite(tol) and tol > 0):
            raise ValueError(f"{name} must be finite and > 0, got {tol!r}")
    return (E_CONST - 1.0) / height_tolerance**2, (E_CONST - 1.0) / speed_tolerance**2


def reward_terms(
    height: np.ndarray,
    target: np.ndarray,
    speed_sq: np.ndarray,
    n_c: np.ndarray,
    n_v: np.ndarray,
    w_c: float,
    w_v: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The seed's reward, per env: (w_c ln(e - n_c |c - c*|^2), w_v ln(e - n_v |v|^2)).

    Each logarithm's argument is clamped to [1, e], so each term is in [0, w] and the sum in
    [0, w_c + w_v].

    Args:
        height: (E,) ball heights c in m.
        target: (E,) target heights c* in m.
        speed_sq: (E,) |v|^2 = vx^2 + vy^2 + (omega r)^2 in m^2/s^2.
        n_c, n_v: (E,) scale constants from ``reward_constants``.
        w_c, w_v: term weights.

    Returns:
        (height term (E,), velocity term (E,)), float64.
    """
    arg_c = np.clip(E_CONST - n_c * (height - target) ** 2, 1.0, E_CONST)
    arg_v = np.clip(E_CONST - n_v * speed_sq, 1.0, E_CONST)
    return w_c * np.log(arg_c), w_v * np.log(arg_v)
