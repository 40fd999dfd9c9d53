"""``ball_lift_3d``: randomized 3D BallLift simulators with the 2D family's held-out region.

The parameters, their ranges (``ball_lift.DEFAULT_RANGES``, overridable by ``ranges``), the
train / test split, the jelly option, the rejection sampling and the oracle features are the
2D family's (``BallLiftFamily``, whose sampler this class runs). What the third dimension
changes is the feasibility check, because the jet is round and the ball a sphere:

1. the apex limit is the 2D one: ``z <= apex_fraction * U^2 / (2 g)``, z the height of the
   ball's bottom above the outlet;
2. the momentum-flux balance: ``eta * h * rho_w U (pi w^2 / 4) * sqrt(U^2 - 2 g z) >=
   rho_b (4/3) pi r^3 g``: the jet's mass flux through an outlet disc of diameter w times its
   speed at the ball, against the sphere's weight (N), with ``eta = 0.2`` as in 2D and
   ``h = 1 - exp(-r^2 / (2 (a d)^2))`` the share of the time the jet's axis passes within a
   ball radius of the ball's centre, when its direction wanders by a
   (``turbulence_amplitude``, rad) about each axis and d = c* - z_outlet. A thin round jet
   misses a sphere that a 2D sheet would still hit: held at the target above the upright
   tube (default 3D grid, 1.0 - 1.6 s), the simulated jet delivered 0.08 - 0.46 of the ideal
   force (no h) over ten tasks, the least at the largest amplitudes, and 1.6 - 4.6 times the
   estimate with h. The eight least feasible of 200 sampled tasks (estimated margin 1.01 -
   1.03) measured 2.0 - 3.2 times the ball's weight.

A sphere weighs more against a round jet than a disc against a sheet, and the wander counts,
so 7 % of the training draws pass (14 % of the test draws; 85 % in 2D) and the accepted tasks
lean to light balls, calm jets and low targets: medians 520 kg/m^3, amplitude 0.10 and 0.37 m
over the training split, against the drawn 300 - 1200, 0.05 - 0.25 and 0.30 - 0.55. Every
parameter still falls in its held-out bands in some test tasks. The envs are ``BallLift3D`` /
``BallLift3DVectorEnv``; the observed field defaults to 16 x 16 x 16.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from pearl_fluid.envs.ball_lift_3d_spec import BallLift3DConfig
from pearl_fluid.envs.ball_lift_spec import BallLiftConfig
from pearl_fluid.tasks.ball_lift import WATER_DENSITY, BallLiftFamily
from pearl_fluid.tasks.base import TaskParams


def hit_fraction(task: Mapping[str, Any], outlet_height: float) -> float:
    """Share of the time the wandering jet's axis passes within a ball radius of the ball's
    centre: ``1 - exp(-r^2 / (2 s^2))``, s = a (c* - z_outlet) the spread (m) of a direction
    that wanders by a (``turbulence_amplitude``, rad) about each axis across the jet."""
    r, a = float(task["ball_radius"]), float(task["turbulence_amplitude"])
    spread = a * max(float(task["target_height"]) - outlet_height, 0.0)
    return 1.0 if spread <= 0.0 else 1.0 - math.exp(-(r * r) / (2.0 * spread * spread))


def jet_force_estimate_3d(task: Mapping[str, Any], outlet_height: float, eta: float) -> float:
    """Conservative vertical force in N of a round jet on the ball held at the target:
    ``eta * hit_fraction * rho_w U (pi w^2 / 4) sqrt(U^2 - 2 g z)``, z the ball bottom's
    height above the outlet (0 if the jet cannot reach it)."""
    U, w, g = float(task["jet_speed"]), float(task["outlet_width"]), float(task["gravity"])
    z = float(task["target_height"]) - float(task["ball_radius"]) - outlet_height
    u2 = U * U - 2.0 * g * max(z, 0.0)
    if u2 <= 0:
        return 0.0
    area = 0.25 * math.pi * w * w  # m^2, the outlet disc
    flux_force = WATER_DENSITY * U * area * math.sqrt(u2)  # N, all of the jet on the ball
    return eta * hit_fraction(task, outlet_height) * flux_force


def ball_weight_3d(task: Mapping[str, Any]) -> float:
    """Weight of the sphere, rho_b (4/3) pi r^3 g, in N."""
    r = float(task["ball_radius"])
    return float(task["ball_density"]) * 4.0 / 3.0 * math.pi * r**3 * float(task["gravity"])


class BallLift3DFamily(BallLiftFamily):
    """Randomized 3D BallLift simulators (module docstring); the arguments are
    ``BallLiftFamily``'s, with the field's default resolution (Z, H, W) = (16, 16, 16) and
    ``**env`` taking ``BallLift3DConfig`` fields."""

    name = "ball_lift_3d"
    config_class: ClassVar[type[BallLiftConfig]] = BallLift3DConfig

    def __init__(
        self,
        ranges: Mapping[str, Sequence[float]] | None = None,
        *,
        field_resolution: Sequence[int] = (16, 16, 16),
        **kwargs: Any,
    ) -> None:
        super().__init__(ranges, field_resolution=field_resolution, **kwargs)

    def jet_force(self, task: Mapping[str, Any]) -> float:
        """Conservative force of the round jet on the held ball, N (``jet_force_estimate_3d``)."""
        return jet_force_estimate_3d(task, self.outlet_height, self.eta)

    def ball_weight(self, task: Mapping[str, Any]) -> float:
        """The sphere's weight, N (``ball_weight_3d``)."""
        return ball_weight_3d(task)

    def make_env(self, task: TaskParams):
        """A ``BallLift3D`` env (builds its own solver; reuse it with ``set_task``)."""
        from pearl_fluid.envs.ball_lift_3d import BallLift3D

        return BallLift3D(self.check_task(task), self.config)

    def make_vector_env(self, tasks: Sequence[TaskParams]):
        """A ``BallLift3DVectorEnv`` stepping all ``tasks`` in one solver."""
        from pearl_fluid.envs.ball_lift_3d import BallLift3DVectorEnv

        return BallLift3DVectorEnv(self.check_tasks(tasks), self.config)
