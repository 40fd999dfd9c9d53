"""``ball_lift``: randomized BallLift simulators with a held-out test region.

Each task draws the ball (radius, density), the jet (speed, outlet width, turbulence amplitude
and time scale), the target height, gravity, the water's stiffness (sound speed) and
viscosity, and the emitted material, from the ranges below (SI units; all overridable by the
``ranges`` argument, i.e. by config):

| parameter | unit | full range | |
|---|---|---|---|
| ``ball_radius`` | m | 0.04 - 0.06 | |
| ``ball_density`` | kg/m^3 | 300 - 1200 | |
| ``jet_speed`` | m/s | 3.0 - 4.5 | mean outlet speed |
| ``outlet_width`` | m | 0.03 - 0.05 | |
| ``turbulence_amplitude`` | - | 0.05 - 0.25 | relative speed (and rad direction) fluctuation |
| ``turbulence_time_scale`` | s | 0.05 - 0.3 | OU correlation time |
| ``target_height`` | m | 0.30 - 0.55 | of the ball centre |
| ``gravity`` | m/s^2 | 8.0 - 11.5 | magnitude, downward |
| ``sound_speed`` | m/s | 10 - 20 | water bulk modulus K = rho0 c^2 |
| ``viscosity`` | Pa*s | 0 - 0.01 | |
| ``material`` | - | water / jelly | jelly only in the test split, off by default |

Split. Write each numeric range as [lo, hi] and its *inner region* as the middle
``1 - 2 * test_band`` of it (default: the middle 80 %); the two outer bands of width
``test_band * (hi - lo)`` are held out.

- ``train``: every numeric parameter in its inner region, material water.
- ``test``: at least one held-out coordinate: each numeric parameter independently falls in
  an outer band with probability ``test_outer_prob`` (default 0.3), and the material is jelly
  with probability ``test_jelly_prob`` (default 0); if none was held out, one random
  coordinate is. The others come from their inner regions.

So no test task lies in the training region (``in_train_region`` decides), and meta-test sees
simulators whose parameters were never trained on.

Feasibility. Every sampled task must let the jet hold the ball at the target. A draw is kept
only if (rejection sampling, per task, so the first k tasks do not depend on n):

1. the target is well below the jet's ballistic apex: ``z <= apex_fraction * U^2 / (2 g)``,
   with ``z = c* - r - z_outlet`` the height of the ball's bottom above the outlet, and
2. the momentum-flux balance holds: ``eta * rho_w U w * sqrt(U^2 - 2 g z) >= rho_b pi r^2 g``.
   The jet carries the mass flux ``rho_w U w`` (kg/(m s)) at speed ``sqrt(U^2 - 2 g z)`` when
   it reaches the ball; deflected sideways it pushes with their product. ``eta`` (default
   0.2) is the fraction of that ideal force the simulated jet delivers at worst: measured
   with the ball held at the target (``set_ball_fixed``), the ratio was 0.27 - 0.65 over jet
   speeds 3 - 4.5 m/s and heights 0.3 - 0.6 m at the default grid (spreading and turbulence).
   ``tests/tasks/test_ball_lift_family.py`` confirms the balance by simulation for the least
   feasible sampled tasks.

Jelly is experimental, hence ``test_jelly_prob = 0`` by default: the solver emits jelly as one
cohesive elastic body, so a jelly "jet" is a rope that coils and hits the ball only now and
then (measured: a mean force anywhere between 0.2x and 1.7x the weight for the same task over
0.8 s). The momentum-flux check above describes a water jet; sampled jelly tasks (with
``test_jelly_prob > 0``) are checked with it too, but their feasibility is not guaranteed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from pearl_fluid.envs.ball_lift_spec import DEFAULT_TASK, BallLiftConfig, make_config
from pearl_fluid.tasks.base import TaskFamily, TaskParams

#: Full ranges (lo, hi) of the numeric task parameters, SI units (module docstring table).
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "ball_radius": (0.04, 0.06),
    "ball_density": (300.0, 1200.0),
    "jet_speed": (3.0, 4.5),
    "outlet_width": (0.03, 0.05),
    "turbulence_amplitude": (0.05, 0.25),
    "turbulence_time_scale": (0.05, 0.3),
    "target_height": (0.30, 0.55),
    "gravity": (8.0, 11.5),
    "sound_speed": (10.0, 20.0),
    "viscosity": (0.0, 0.01),
}
NUMERIC_KEYS = tuple(DEFAULT_RANGES)
#: What each parameter can physically be (a range must lie inside): (lowest, open at lowest).
#: Gravity is a magnitude (it points down), so it and every size and speed are > 0.
PHYSICAL_LOWER: dict[str, tuple[float, bool]] = {
    "ball_radius": (0.0, True),
    "ball_density": (0.0, True),
    "jet_speed": (0.0, True),
    "outlet_width": (0.0, True),
    "turbulence_amplitude": (0.0, False),
    "turbulence_time_scale": (0.0, True),
    "target_height": (0.0, True),
    "gravity": (0.0, True),
    "sound_speed": (0.0, True),
    "viscosity": (0.0, False),
}
WATER_DENSITY = 1000.0  # kg/m^3, the solver's rest density of water


def jet_force_estimate(task: Mapping[str, Any], outlet_height: float, eta: float) -> float:
    """Conservative vertical jet force on the ball held at the target, in N/m.

    ``eta * rho_w U w sqrt(U^2 - 2 g z)`` with z the ball bottom's height above the outlet
    (0 if the jet cannot reach it).
    """
    U, w, g = float(task["jet_speed"]), float(task["outlet_width"]), float(task["gravity"])
    z = float(task["target_height"]) - float(task["ball_radius"]) - outlet_height
    u2 = U * U - 2.0 * g * max(z, 0.0)
    return eta * WATER_DENSITY * U * w * math.sqrt(u2) if u2 > 0 else 0.0


def ball_weight(task: Mapping[str, Any]) -> float:
    """Weight of the ball per unit depth, rho_b pi r^2 g, in N/m."""
    r = float(task["ball_radius"])
    return float(task["ball_density"]) * math.pi * r * r * float(task["gravity"])


class BallLiftFamily(TaskFamily):
    """Randomized BallLift simulators (tables and split in the module docstring).

    Args:
        ranges: overrides of ``DEFAULT_RANGES`` (name -> (lo, hi)).
        test_band: width of each held-out outer band as a fraction of the range, in (0, 0.5).
        test_outer_prob: probability that a test task draws a parameter from an outer band.
        test_jelly_prob: probability that a test task emits jelly (default 0 = water only;
            experimental, see the module docstring).
        eta: jet-force efficiency of the feasibility check, in (0, 1].
        apex_fraction: largest ball-bottom height above the outlet as a fraction of the
            ballistic apex, in (0, 1].
        max_episode_steps: horizon in env steps.
        control_period: simulated s per env step.
        field_resolution: (H, W) of the observed field.
        observe_field: include ``"field"`` in the observation.
        solver: overrides of the solver's ``SolverConfig`` (from ``sim.solver`` in config).
        **env: other ``BallLiftConfig`` fields (reward weights, warm-up, render width...).
    """

    name = "ball_lift"
    requires_sim = True  # every env steps the MLS-MPM solver
    #: The env settings class (``ball_lift_3d`` swaps it for its 3D one).
    config_class: ClassVar[type[BallLiftConfig]] = BallLiftConfig

    def __init__(
        self,
        ranges: Mapping[str, Sequence[float]] | None = None,
        test_band: float = 0.1,
        test_outer_prob: float = 0.3,
        test_jelly_prob: float = 0.0,
        eta: float = 0.2,
        apex_fraction: float = 0.75,
        max_episode_steps: int = 250,
        control_period: float = 0.04,
        field_resolution: Sequence[int] = (32, 32),
        observe_field: bool = True,
        solver: Mapping[str, Any] | None = None,
        **env: Any,
    ) -> None:
        self.ranges = dict(DEFAULT_RANGES)
        for key, value in dict(ranges or {}).items():
            if key not in DEFAULT_RANGES:
                raise ValueError(f"unknown ball_lift range {key!r}; allowed {list(NUMERIC_KEYS)}")
            lo, hi = (float(v) for v in value)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"range {key}={value!r} must be finite (lo, hi) with lo <= hi")
            bound, strict = PHYSICAL_LOWER[key]
            if lo < bound or (strict and lo <= bound):
                need = ">" if strict else ">="
                why = " (a magnitude; it points down)" if key == "gravity" else ""
                raise ValueError(f"range {key}={[lo, hi]}: {key} must be {need} {bound:g}{why}")
            self.ranges[key] = (lo, hi)
        for name, v, lo, hi in (
            ("test_band", test_band, 1e-6, 0.5 - 1e-6),
            ("test_outer_prob", test_outer_prob, 0.0, 1.0),
            ("test_jelly_prob", test_jelly_prob, 0.0, 1.0),
            ("eta", eta, 1e-6, 1.0),
            ("apex_fraction", apex_fraction, 1e-6, 1.0),
        ):
            if not (isinstance(v, int | float) and lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {v!r}")
        self.test_band = float(test_band)
        self.test_outer_prob = float(test_outer_prob)
        self.test_jelly_prob = float(test_jelly_prob)
        self.eta = float(eta)
        self.apex_fraction = float(apex_fraction)
        self.config: BallLiftConfig = make_config(
            {
                "max_episode_steps": max_episode_steps,
                "control_period": control_period,
                "field_resolution": tuple(field_resolution),
                "observe_field": observe_field,
                "solver": dict(solver or {}),
                **env,
            },
            self.config_class,
        )
        self.max_episode_steps = self.config.max_episode_steps
        self.oracle_dim = len(NUMERIC_KEYS) + 1
        from pearl_fluid.sim.config import SolverConfig

        # The outlet of an upright tube: the tube stands on the floor (y = 0).
        solver_cfg = SolverConfig(**self.config.solver_kwargs())
        self.outlet_height = float(solver_cfg.tube_length)
        self.domain = tuple(float(d) for d in solver_cfg.domain)

    # ---- regions ----------------------------------------------------------------------------
    def inner(self, key: str) -> tuple[float, float]:
        """Inner (training) region of a numeric parameter."""
        lo, hi = self.ranges[key]
        b = self.test_band * (hi - lo)
        return lo + b, hi - b

    def in_train_region(self, task: Mapping[str, Any]) -> bool:
        """True if every numeric parameter is in its inner region and the material is water."""
        if task.get("material", "water") != "water":
            return False
        for key in NUMERIC_KEYS:
            lo, hi = self.inner(key)
            if not lo <= float(task[key]) <= hi:
                return False
        return True

    def feasible(self, task: Mapping[str, Any]) -> bool:
        """The jet can hold the ball at the target (apex limit and momentum-flux balance)."""
        U, g = float(task["jet_speed"]), float(task["gravity"])
        z = float(task["target_height"]) - float(task["ball_radius"]) - self.outlet_height
        if z > self.apex_fraction * U * U / (2.0 * g):
            return False
        r, c = float(task["ball_radius"]), float(task["target_height"])
        if not r < c < self.domain[1] - r:
            return False
        return self.jet_force(task) >= self.ball_weight(task)

    def feasibility_margin(self, task: Mapping[str, Any]) -> float:
        """Estimated jet force / ball weight at the target (>= 1 for a feasible task)."""
        return self.jet_force(task) / self.ball_weight(task)

    def jet_force(self, task: Mapping[str, Any]) -> float:
        """Conservative jet force on the ball held at the target (``jet_force_estimate``)."""
        return jet_force_estimate(task, self.outlet_height, self.eta)

    def ball_weight(self, task: Mapping[str, Any]) -> float:
        """The ball's weight, in the unit of ``jet_force`` (``ball_weight``)."""
        return ball_weight(task)

    # ---- sampling ---------------------------------------------------------------------------
    def _draw(self, split: str, rng: np.random.Generator) -> dict[str, Any]:
        keys = list(NUMERIC_KEYS)
        held = np.zeros(len(keys), dtype=bool)
        jelly = False
        if split == "test":
            held = rng.random(len(keys)) < self.test_outer_prob
            jelly = bool(rng.random() < self.test_jelly_prob)
            if not held.any() and not jelly:
                k = int(rng.integers(len(keys) + (1 if self.test_jelly_prob > 0 else 0)))
                if k == len(keys):
                    jelly = True
                else:
                    held[k] = True
        task: dict[str, Any] = {}
        for k, key in enumerate(keys):
            lo = self.ranges[key][0]
            ilo, ihi = self.inner(key)
            u = rng.random()
            if held[k]:
                # One of the two outer bands, each of width test_band * (hi - lo).
                b = ilo - lo
                task[key] = lo + u * b if rng.random() < 0.5 else ihi + u * b
            else:
                task[key] = ilo + u * (ihi - ilo)
        task["material"] = "jelly" if jelly else "water"
        return task

    def _sample(self, n: int, split: str, rng: np.random.Generator) -> list[dict[str, Any]]:
        out = []
        for _ in range(n):
            for _attempt in range(10_000):
                task = self._draw(split, rng)
                if self.feasible(task):
                    break
            else:
                raise ValueError(
                    f"{self.name} ranges admit (almost) no feasible {split} task: widen jet_speed"
                    " / outlet_width, or lower ball_density / target_height"
                )
            out.append(task)
        return out

    # ---- envs -------------------------------------------------------------------------------
    def make_env(self, task: TaskParams):
        """A ``BallLift`` env (builds its own solver; reuse it with ``set_task``)."""
        from pearl_fluid.envs.ball_lift import BallLift

        return BallLift(self.check_task(task), self.config)

    def make_vector_env(self, tasks: Sequence[TaskParams]):
        """A ``BallLiftVectorEnv`` stepping all ``tasks`` in one solver."""
        from pearl_fluid.envs.ball_lift_vector import BallLiftVectorEnv

        return BallLiftVectorEnv(self.check_tasks(tasks), self.config)

    def oracle_features(self, task: TaskParams) -> np.ndarray:
        """Each numeric parameter mapped from its full range onto [-1, 1], then the material
        (-1 water, +1 jelly): float32 (11,)."""
        task = self.check_task(task)
        feats = []
        for key in NUMERIC_KEYS:
            lo, hi = self.ranges[key]
            feats.append(0.0 if hi == lo else 2.0 * (float(task[key]) - lo) / (hi - lo) - 1.0)
        feats.append(1.0 if task["material"] == "jelly" else -1.0)
        return np.asarray(feats, dtype=np.float32)


assert set(DEFAULT_RANGES) | {"material"} == set(DEFAULT_TASK), "task keys out of sync"
