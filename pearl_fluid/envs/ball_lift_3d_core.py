"""BallLift in 3D: ``BallLift3DSim``, the 2D env's batched core on the 3D solver.

``BallLift3DSim`` is a ``ball_lift_core.BallLiftSim`` whose solver is 3D (``SOLVER_3D``): the
tasks, the stepping, the reward (eq. 6 with |v|^2 = |v_ball|^2 + |omega|^2 r^2), termination,
shaping and snapshots are the 2D code, sized by the solver's dimension. What the third
dimension changes is here: where the tube and the ball start (spread in x and z), the 20
entries of the ``state`` vector, the (4, Z, H, W) velocity field and the frame, drawn by
``pearl_fluid.sim.render3d``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pearl_fluid.envs.ball_lift_3d_spec import DEFAULT_TASK_3D, STATE_NAMES_3D
from pearl_fluid.envs.ball_lift_core import BallLiftSim

__all__ = ["BallLift3DSim"]


class BallLift3DSim(BallLiftSim):
    """E 3D BallLift environments in one solver (``BallLiftSim`` with a 3D solver).

    Args:
        tasks: one task mapping per environment (missing keys from ``DEFAULT_TASK_3D``).
        config: a ``BallLift3DConfig``.
    """

    default_task = DEFAULT_TASK_3D
    state_names = STATE_NAMES_3D

    def apply_task(self, e: int, task: Mapping[str, Any] | None) -> None:
        """``BallLiftSim.apply_task``; a ball smaller than a grid cell is refused here, before
        the solver would refuse it at the next reset."""
        r = (task or {}).get("ball_radius", self.default_task["ball_radius"])
        dx = float(self.solver_config.dx)
        if isinstance(r, int | float) and not isinstance(r, bool) and r < dx:
            raise ValueError(f"ball_radius={r} m must be >= the grid cell dx={dx:.4g} m")
        super().apply_task(e, task)

    def _place_bodies(self, e: int, rng: np.random.Generator) -> None:
        """The tube upright at the floor's centre +- ``tube_start_spread`` in x and in z, the
        ball above it +- ``ball_start_spread`` in x and z, ``ball_start_gap`` below the top."""
        cfg, t = self.config, self.tasks[e]
        W, H, D = self.domain
        s = self.solver
        spread = cfg.tube_start_spread
        tube = np.array([W / 2, D / 2]) + rng.uniform(-spread, spread, size=2)  # (x, z) m
        s.add_tube((float(tube[0]), float(tube[1])), 0.0, env=e)
        r = t["ball_radius"]
        ball = tube + rng.uniform(-cfg.ball_start_spread, cfg.ball_start_spread, size=2)
        ball_y = max(H - r - cfg.ball_start_gap, t["target_height"])
        s.add_ball((float(ball[0]), ball_y, float(ball[1])), r, t["ball_density"], env=e)

    def _state_vector(
        self, pos: np.ndarray, vel: np.ndarray, omega: np.ndarray, tubes: Mapping[str, Any]
    ) -> np.ndarray:
        """The ``state`` entries (E, 20) float64 before clipping (``STATE_NAMES_3D``), from the
        balls' pos, vel, omega (E, 3) and the solver's 3D ``tubes()`` dict."""
        cfg = self.config
        W, H, D = self.domain
        half = np.array([W / 2, D / 2])  # the floor's centre and half sizes (x, z), m
        tube_pos = np.asarray(tubes["pos"], dtype=np.float64)  # (E, 2) base (x, z)
        outlet = np.asarray(tubes["outlet"], dtype=np.float64)[:, [0, 2]]
        ball_xz = pos[:, [0, 2]]
        parts = [
            (pos[:, 0:1] - W / 2) / (W / 2),
            ((pos[:, 1] - self.target) / H)[:, None],
            (pos[:, 2:3] - D / 2) / (D / 2),
            vel / cfg.velocity_scale,
            omega / cfg.omega_scale,
            (tube_pos - half) / half,
            np.asarray(tubes["vel"], dtype=np.float64) / self.tube_speed_scale,
            np.asarray(tubes["tilt"], dtype=np.float64) / self.tube_angle_scale,
            np.asarray(tubes["tilt_rate"], dtype=np.float64) / self.tube_omega_scale,
            (self.target / H)[:, None],
            (ball_xz - outlet) / half,
        ]
        return np.concatenate(parts, axis=1)

    def sample_field(self) -> np.ndarray:
        """Normalised velocity field (E, 4, Z, H, W) float32: vx, vy, vz / max_speed in
        [-1, 1] and the mass per sample cell / (water density x cell volume) in [0, 1]."""
        Zf, Hf, Wf = self.config.field_resolution
        grids = np.asarray(self.solver.sample_velocity_grids((Zf, Hf, Wf)), dtype=np.float32)
        out = np.empty_like(grids)
        v_scale = float(self.solver_config.max_speed)
        out[:, :3] = np.clip(grids[:, :3] / v_scale, -1.0, 1.0)
        W, H, D = self.domain
        cell_volume = (W / Wf) * (H / Hf) * (D / Zf)  # m^3
        out[:, 3] = np.clip(grids[:, 3] / (self.field_density * cell_volume), 0.0, 1.0)
        return np.nan_to_num(out, nan=0.0)

    def frame(self, e: int, hud: Sequence[str], style: str = "water") -> np.ndarray:
        """RGB frame uint8 (3/4 W, W, 3) of env ``e``, ``render_width`` pixels wide, from
        ``render3d``'s default perspective camera.

        Args:
            e: env index.
            hud: text lines printed at the top left.
            style: ``"water"`` or ``"speed"`` (``pearl_fluid.sim.render3d``).
        """
        from pearl_fluid.sim import MATERIALS
        from pearl_fluid.sim.render3d import render_scene_3d

        s, cfg = self.solver, self.solver_config
        balls, tubes = self._last_read or (s.balls(), s.tubes())
        parts = s.particles(e)
        finite = np.isfinite(parts["x"]).all(1) & np.isfinite(parts["v"]).all(1)
        parts = {k: parts[k][finite] for k in ("x", "v", "material")}
        ball = None
        if np.isfinite(balls["pos"][e]).all() and np.isfinite(balls["orientation"][e]).all():
            ball = {
                "pos": balls["pos"][e],
                "radius": balls["radius"][e],
                "orientation": balls["orientation"][e],
            }
        base = (tubes["pos"][e, 0], 0.0, tubes["pos"][e, 1])
        tube = {
            "base": base,
            "axis": tubes["axis"][e],
            "length": tubes["length"][e],
            "radius": 0.5 * tubes["width"][e],
            "wall": cfg.tube_wall,
        }
        return render_scene_3d(
            self.domain,
            parts,
            ball=ball,
            tube=tube,
            target_height=self.target[e],
            hud=hud,
            floor_height=self.ball_floor,
            width_px=self.config.render_width,
            # Open sides stay undrawn, so a viewer sees water and ball leave through them.
            walls=[side for side in cfg.sides if cfg.boundary.get(side, "wall") != "open"],
            style=style,
            speed_scale=max(self.tasks[e]["jet_speed"], 1e-3),
            jelly_code=MATERIALS["jelly"],
            particle_spacing=cfg.spacing,
        )
