"""BallLift in 3D: hold a rigid sphere at a target height with a turbulent round water jet.

The seed's box in three dimensions (y up): a 1 m cube (``SOLVER_3D``), open on the left and
right (x), front and back (z) and at the bottom, so water drains and its particles are
recycled, and bouncing at the top. A round tube (a cylinder, its outlet a disc of diameter
``outlet_width``) stands on the floor and ejects water (or jelly) with an Ornstein-Uhlenbeck
fluctuation of speed and of direction about both axes across the jet. The ball is a sphere
(3D Newton-Euler, orientation quaternion) held only by the top and by the net at
``ball_floor`` (default 0.15 m, water passes through it); a ball whose centre leaves through
an open side ends the episode. The agent controls the tube's accelerations along x and z and
the accelerations of its two tilts. Everything not stated here is ``BallLift``'s (module
``ball_lift``): the same settings (``BallLift3DConfig``), task parameters, reward, shaping,
``info`` entries and termination, computed by the same code (``BallLiftSim``).

Action ``Box(-1, 1, (4,))``, scaled to the solver's limits as the 2D action is and held over
one control period (``control_period``, default 0.04 s); accel max = ``tube_max_accel``
(20 m/s^2), alpha max = ``tube_max_alpha`` (60 rad/s^2):

| entry | meaning | scale |
|---|---|---|
| ``a[0]`` | acceleration of the tube along x | accel max |
| ``a[1]`` | acceleration of the tube along z | accel max |
| ``a[2]`` | acceleration of the tilt about z (2D's angle), + tilts the jet to -x | alpha max |
| ``a[3]`` | acceleration of the tilt about x, + tilts the jet to +z | alpha max |

The tube's axis is R_x(tilt_x) R_z(tilt_z) (0, 1, 0) = (-sin tz, cos tz cos tx, cos tz sin tx).
Each component is clamped on its own by the solver: speeds to 1.5 m/s, tilt rates to 4 rad/s,
tilts to +-0.5 rad, the base to its outer radius from each side of the floor. Out-of-range
entries are clipped and counted; NaN, infinite or wrong-shape actions raise ``ValueError``.

Observation ``Dict``:

| key | shape | entry | meaning | scale (value 1 =) |
|---|---|---|---|---|
| ``field`` | (4, Z, H, W) float32 | 0, 1, 2 | fluid vx, vy, vz on a fixed grid | max_speed, 8 m/s |
| | | 3 | fluid mass per sample cell | water density x cell volume |
| ``state`` | (20,) float32 | 0 | ball x - box centre | W / 2 |
| | | 1 | ball height - target height c* | H |
| | | 2 | ball z - box centre | D / 2 |
| | | 3, 4, 5 | ball velocity vx, vy, vz | ``velocity_scale`` (4 m/s) |
| | | 6, 7, 8 | ball angular velocity (x, y, z) | ``omega_scale`` (20 rad/s) |
| | | 9, 10 | tube base x, z - box centre | W / 2, D / 2 |
| | | 11, 12 | tube velocity vx, vz | ``tube_max_speed`` (1.5 m/s) |
| | | 13, 14 | tube tilts about z and x | ``tube_angle_limit`` (0.5 rad) |
| | | 15, 16 | tilt rates | ``tube_max_omega`` (4 rad/s) |
| | | 17 | target height c* | H |
| | | 18, 19 | ball - outlet, x and z | W / 2, D / 2 |

The field (default ``field_resolution`` (Z, H, W) = 16 x 16 x 16) is the solver's
``sample_velocity_grids``: depth (z) first, then rows from the bottom, then columns from the
left; velocities clipped to [-1, 1], mass to [0, 1]. ``observe_field=False`` leaves ``state``.

Reward: eq. 6 of the seed, as in 2D,

    r = w_c ln(e - n_c (c - c*)^2) + w_v ln(e - n_v |v|^2)
    |v|^2 = vx^2 + vy^2 + vz^2 + |omega|^2 r^2

with the same weights (10, 1), tolerances (``reward_height_tolerance`` 0.1 m, speed: the seed's
v_max) and clamps, so r lies in [0, 11]: 11 for a ball at rest at the target, 1 for a ball at
rest on the net (its height error exceeds the tolerance).

| termination | condition |
|---|---|
| ``truncated`` | after ``max_episode_steps`` steps (default 250 = 10 s) |
| ``terminated`` | the ball's centre left by an open side (x or z; ``info["ball_left_box"]``) |
| ``terminated`` | the simulation went non-finite (``info["nonfinite"]``) |

Both terminations pay 0 for their step.

Reset: the tube upright and still at the floor's centre +- ``tube_start_spread`` (5 cm) in x
and z; the ball 5 cm below the top above the tube +- ``ball_start_spread`` (3 cm) in x and z;
then ``warmup_time`` (0.2 s) with the ball held. The same seed gives the same episode.

Task parameters: ``BallLift``'s, defaults ``DEFAULT_TASK_3D`` (the 2D ones with a 300 kg/m^3
ball); ``pearl_fluid.tasks.ball_lift_3d`` samples them. ``render()`` draws the scene with
``pearl_fluid.sim.render3d`` (perspective, ``render_width`` x 3/4 of it).
"""

from __future__ import annotations

from typing import ClassVar

from pearl_fluid.envs.ball_lift import BallLift
from pearl_fluid.envs.ball_lift_3d_core import BallLift3DSim
from pearl_fluid.envs.ball_lift_3d_spec import (
    DEFAULT_TASK_3D,
    SOLVER_3D,
    STATE_DIM_3D,
    STATE_NAMES_3D,
    BallLift3DConfig,
)
from pearl_fluid.envs.ball_lift_core import BallLiftConfig, BallLiftSim
from pearl_fluid.envs.ball_lift_vector import BallLiftVectorEnv

__all__ = [
    "DEFAULT_TASK_3D",
    "SOLVER_3D",
    "STATE_DIM_3D",
    "STATE_NAMES_3D",
    "BallLift3D",
    "BallLift3DConfig",
    "BallLift3DVectorEnv",
]


class BallLift3D(BallLift):
    """The 3D BallLift environment (one task); tables in the module docstring.

    Args:
        task: mapping of task parameters (missing ones from ``DEFAULT_TASK_3D``).
        config: a ``BallLift3DConfig`` or a mapping of its fields (None = defaults).
        render_mode: only ``"rgb_array"``.
        planning_envs: scratch clones in the same solver for a planner (as ``BallLift``).

    Taichi must be initialised first (``pearl_fluid.sim.runtime.init_taichi``). Building the
    env compiles the 3D solver (about a minute on a 2-core CPU); reuse it with ``set_task``.
    """

    config_class: ClassVar[type[BallLiftConfig]] = BallLift3DConfig
    sim_class: ClassVar[type[BallLiftSim]] = BallLift3DSim


class BallLift3DVectorEnv(BallLiftVectorEnv):
    """E 3D BallLift environments stepped together in one solver launch (actions (E, 4)).

    Args:
        tasks: one task mapping per environment.
        config: a ``BallLift3DConfig`` or mapping of its fields, shared by all environments.
    """

    config_class: ClassVar[type[BallLiftConfig]] = BallLift3DConfig
    sim_class: ClassVar[type[BallLiftSim]] = BallLift3DSim
