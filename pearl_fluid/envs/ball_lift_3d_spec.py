"""BallLift in 3D, its specification: the default task, the settings, the state layout.

Pure Python (no solver), like ``ball_lift_spec``, whose task keys, validation and reward it
shares: ``DEFAULT_TASK_3D`` (the 2D defaults with a lighter ball), ``SOLVER_3D`` (the box and
grid of the 3D solver), ``BallLift3DConfig`` (``BallLiftConfig`` with 3D defaults) and the
20 entries of the 3D ``state`` vector (``STATE_NAMES_3D``). Used by
``ball_lift_3d_core.BallLift3DSim`` and by the ``ball_lift_3d`` task family.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from pearl_fluid.envs.ball_lift_spec import DEFAULT_TASK, BallLiftConfig

#: The 3D task's defaults: the 2D ones with a 300 kg/m^3 ball (the lightest of the ranges).
#: The 2D default (1500 kg/m^3) is too heavy for a round jet: held at the target, the default
#: jet (3.5 m/s, 4 cm outlet) pushed it with 3.9 N against its 7.7 N weight; at 300 kg/m^3 it
#: weighs 1.5 N, just within ``ball_lift_3d``'s conservative feasibility estimate.
DEFAULT_TASK_3D: dict[str, Any] = {**DEFAULT_TASK, "ball_density": 300.0}

#: ``SolverConfig`` fields of the 3D env (a ``solver`` override replaces single entries): a
#: 1 m cube, y up, open on its four sides and at the bottom, bouncing at the top, as the 2D
#: box; 32 cells along each side (dx = 3.1 cm, at most the smallest ball radius of the
#: ``ball_lift_3d`` ranges, 4 cm; 24 cells would make dx 4.2 cm); a pool of 8192 particles
#: per env, four times what the strongest jets keep in the box (2081 at most over four
#: 150-step PD episodes on training tasks, 4.5 m/s through 5 cm included).
SOLVER_3D: dict[str, Any] = {
    "dim": 3,
    "domain": (1.0, 1.0, 1.0),
    "n_grid": 32,
    "max_particles": 8192,
    "boundary": {
        "left": "open",
        "right": "open",
        "bottom": "open",
        "top": "bounce",
        "front": "open",
        "back": "open",
    },
}

#: Index and meaning of every entry of the 3D ``state`` observation (``BallLift3D``'s table).
STATE_NAMES_3D = (
    "ball_dx",
    "ball_dy",
    "ball_dz",
    "ball_vx",
    "ball_vy",
    "ball_vz",
    "ball_omega_x",
    "ball_omega_y",
    "ball_omega_z",
    "tube_x",
    "tube_z",
    "tube_vx",
    "tube_vz",
    "tube_tilt_z",
    "tube_tilt_x",
    "tube_tilt_rate_z",
    "tube_tilt_rate_x",
    "target_height",
    "ball_minus_outlet_x",
    "ball_minus_outlet_z",
)
STATE_DIM_3D = len(STATE_NAMES_3D)
RENDER_STYLES_3D = ("water", "speed")  # pearl_fluid.sim.render3d's styles


@dataclass
class BallLift3DConfig(BallLiftConfig):
    """``BallLiftConfig`` for the 3D env: the same fields and meanings, with these changes.

    Attributes:
        field_resolution: (Z, H, W) of the observed velocity field (default 16^3).
        render_style: ``"water"`` or ``"speed"`` (``render3d`` draws no single particles).
        solver: overrides of ``SOLVER_3D`` (and of the other ``SolverConfig`` fields); ``dim``
            stays 3.
    """

    field_resolution: tuple[int, ...] = (16, 16, 16)

    dim: ClassVar[int] = 3
    solver_defaults: ClassVar[dict[str, Any]] = SOLVER_3D

    def validate(self) -> None:
        """``BallLiftConfig.validate`` plus the 3D limits (render style, ``solver.dim``)."""
        if self.render_style not in RENDER_STYLES_3D:
            raise ValueError(
                f"render_style={self.render_style!r} unknown in 3D; allowed 'water', 'speed'"
            )
        super().validate()
        if self.solver.get("dim", 3) != 3:
            raise ValueError(f"solver.dim={self.solver['dim']!r}: the 3D env's solver is 3D")
