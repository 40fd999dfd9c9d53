"""Batched 2D and 3D MLS-MPM fluid-rigid solver: the public ``Solver``.

Physics (details in docs/sim.md and the module docstrings of materials.py, rigid.py and
emitter.py): MLS-MPM with APIC transfers and quadratic B-splines on a dense grid (Hu et al.
2018); weakly compressible water p = K (1/J - 1) with K = rho0 c^2 (sound speed c, a
per-environment parameter up to ``max_sound_speed``) and optional viscosity; fixed-corotated
jelly; a two-way coupled rigid ball (implicit grid coupling that conserves fluid + ball
momentum); a kinematic tube that is an obstacle and drives a jet emitter with
Ornstein-Uhlenbeck turbulence; per-side open / wall / sticky / bounce boundaries.

Time step: ``dt = cfl * dx / (max_sound_speed + max_speed)`` (the acoustic and velocity CFL
limits together, for the compiled maxima) with ``time_step="fixed"``; with ``"adaptive"`` each
environment sizes its own substeps at every ``run`` from its own wave speed and speed bound
(``step_bounds``), never below ``dt``. A particle that moves more than one cell in a substep,
or any non-finite value, flags its environment, which is then frozen until ``reset_env`` (or
``clear``) while the others go on.

Dimensions: ``SolverConfig(dim=3)`` with a 3-tuple ``domain`` gives the same solver in 3D:
every vector of this API then has three components (y up), the ball is a sphere with an
orientation quaternion and a 3-vector angular velocity, the tube stands at (x, z) on the floor
and tilts about z and x, and the box has the sides front (z = 0) and back (z = depth) too.

Batching: every field has a leading environment axis; all environments advance in the same
kernel launches (on one CPU thread one launch per run, ``run_fused``; otherwise one per
substep); per-environment parameters are field entries, so ``set_params`` never recompiles.

Snapshots (snapshot.py): ``get_state(env)`` / ``set_state(env, state)`` save and restore one
environment exactly, and ``copy_env(src, dst)`` clones one into another inside the device, so
a planner branches the real environment into the other envs of one batched solver.

Determinism: the turbulence uses a counter-based hash of each environment's own seed, the
removal of particles is sorted and Taichi runs without fast math (``init_taichi``), so with one
CPU thread a run is bitwise reproducible and an
environment gives the same result alone or in a batch. With several threads the atomic adds
of P2G sum in a varying order: results agree to rounding level.
"""

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import taichi as ti

from .config import MATERIALS, SolverConfig, lame, validate_param
from .layout import (
    P_BETA,
    P_BFLOOR,
    P_BULK,
    P_EMIT_MAT,
    P_GX,
    P_GY,
    P_GZ,
    P_JET,
    P_JLAM,
    P_JMU,
    P_OUTLET,
    P_TACC,
    P_TALPHA,
    P_TANG,
    P_TOMEGA,
    P_TSPEED,
    P_TURB_A,
    P_TURB_T,
    P_TXMAX,
    P_TXMIN,
    P_TZMAX,
    P_TZMIN,
    P_VISC,
)
from .readers import Readers
from .runtime import require_taichi
from .snapshot import Snapshots
from .stages import Stages

__all__ = ["Solver"]


@ti.data_oriented
class Solver(Stages, Readers, Snapshots):
    """A batch of ``n_envs`` independent 2D or 3D fluid-rigid simulations.

    Taichi must be initialised first (``pearl_fluid.sim.runtime.init_taichi``); the solver
    never starts it by itself, so its backend and threads are always the caller's choice.

    Args:
        config: compile-time shape and default physics (``SolverConfig()`` = BallLift CPU
            default). Validated before anything is allocated.

    Raises:
        ValueError, TypeError: a bad config, naming the field (checked before Taichi is).
        RuntimeError: Taichi is not initialised (the message says to call ``init_taichi``),
            or it runs on another backend than ``config.arch``.

    Attributes:
        dt: the substep sized for the compiled maxima, in s (every substep with fixed steps,
            the shortest with adaptive ones).
        last_substeps: (E,) substeps each env took in the last ``run``.
        time: seconds simulated by ``run`` / ``substep`` so far.
        n_envs: number of environments.
    """

    def __init__(self, config: SolverConfig | None = None) -> None:
        cfg = config if config is not None else SolverConfig()
        if not isinstance(cfg, SolverConfig):
            raise TypeError(f"config must be a SolverConfig, got {type(cfg).__name__}")
        cfg.validate()
        require_taichi(cfg.arch)
        super().__init__(cfg)
        self.n_envs = cfg.n_envs
        self.time = 0.0
        self._params: list[dict[str, Any]] = [cfg.default_params() for _ in range(self.E)]
        self._seeds = np.array([cfg.seed + e for e in range(self.E)], dtype=np.uint32)
        self._prm_np = np.zeros((self.E, self.n_prm), dtype=np.float32)
        self._wave_speed = np.zeros(self.E)  # m/s, per env (_encode)
        self.last_substeps = np.zeros(self.E, dtype=np.int32)  # per env, of the last run
        self._fused = _fuse_substeps(cfg.fuse_substeps)
        for e in range(self.E):
            self._encode(e)
        self._dirty = True
        self._ctrl = np.zeros((self.E, 2 * (self.D - 1)), dtype=np.float32)
        self._ctrl_dirty = True
        self._run_T = np.zeros(self.E)  # duration of each env's last run, s
        self._pbuf = ti.ndarray(ti.f32, shape=(self.P, 2 * self.D + 2))
        self.seed.from_numpy(self._seeds)
        self._k_init()

    # ================================================================== parameters
    def set_params(self, env: int, **params: Any) -> None:
        """Set per-environment runtime parameters (never recompiles).

        Args:
            env: environment index.
            **params: any of ``PARAMS`` (SI units, see config.py) and ``seed`` (int >= 0,
                restarts that env's turbulence sequence).

        Raises:
            ValueError: unknown name or out-of-range value, naming it and the allowed range.
        """
        e = self._env(env)
        new = dict(self._params[e])
        seed = params.pop("seed", None)
        for name, value in params.items():
            new[name] = validate_param(self.cfg, name, value, new)
        # joint limits checked against the final set (E and nu may arrive together)
        validate_param(self.cfg, "jelly_youngs_modulus", new["jelly_youngs_modulus"], new)
        if seed is not None:
            self.reseed_turbulence(e, seed)
            self.ou[e] = [0.0] * self.D  # a restarted stream starts from a calm outlet
        self._params[e] = new
        self._encode(e)
        self._dirty = True

    def reseed_turbulence(self, env: int, seed: int) -> None:
        """Give env ``env`` a new turbulence stream from now on, keeping its present
        fluctuation (the OU state): its future turbulence is a fresh draw, its past stays.
        (``set_params(env, seed=...)`` restarts the stream from a calm outlet instead.)"""
        e = self._env(env)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int, got {type(seed).__name__}")
        if not 0 <= int(seed) < 2**32:
            raise ValueError(f"seed={seed} out of range; allowed [0, 2**32 - 1]")
        self._seeds[e] = int(seed)
        self.seed[e] = int(seed)
        self.counter[e] = 0

    def get_params(self, env: int) -> dict[str, Any]:
        """The environment's parameters (a copy), including its turbulence ``seed``."""
        e = self._env(env)
        out = dict(self._params[e])
        out["seed"] = int(self._seeds[e])
        return out

    def _encode(self, e: int) -> None:
        p, row = self._params[e], self._prm_np[e]
        rho = self.cfg.density
        mu, lam = lame(p["jelly_youngs_modulus"], p["jelly_poisson_ratio"])
        row[P_GX], row[P_GY] = p["gravity"][0], p["gravity"][1]
        row[P_BULK] = rho * p["sound_speed"] ** 2
        row[P_VISC] = p["viscosity"]
        row[P_JMU], row[P_JLAM] = mu, lam
        row[P_EMIT_MAT] = MATERIALS[p["emit_material"]]
        row[P_JET] = p["jet_speed"]
        row[P_OUTLET] = p["outlet_width"]
        row[P_TURB_A] = p["turbulence_amplitude"]
        row[P_TURB_T] = p["turbulence_time_scale"]
        row[P_BETA] = p["tangential_coupling"]
        row[P_TACC] = p["tube_max_accel"]
        row[P_TALPHA] = p["tube_max_alpha"]
        row[P_TSPEED] = p["tube_max_speed"]
        row[P_TOMEGA] = p["tube_max_omega"]
        row[P_TXMIN], row[P_TXMAX] = p["tube_x_limits"]
        if self.D == 3:
            row[P_GZ] = p["gravity"][2]
            row[P_TZMIN], row[P_TZMAX] = p["tube_z_limits"]
        row[P_TANG] = p["tube_angle_limit"]
        row[P_BFLOOR] = p["ball_floor"]
        # the env's fastest wave: water sound speed, or jelly's P-wave speed if faster
        self._wave_speed[e] = max(p["sound_speed"], math.sqrt((lam + 2.0 * mu) / rho))

    # ================================================================== scene building
    def add_fluid_rect(
        self,
        lo: Iterable[float],
        hi: Iterable[float],
        env: int = 0,
        material: str = "water",
        velocity: Iterable[float] | None = None,
    ) -> int:
        """Fill the rectangle (box in 3D) [lo, hi] (m) with water or jelly at rest density.

        The rectangle of sides L_x, L_y is divided into n_x x n_y equal cells,
        n = max(1, round(L / s)) with s = dx / particles_per_cell the particle spacing, and
        one particle sits at the centre of each cell. Each particle carries the cell's area
        (L_x / n_x)(L_y / n_y) as its rest area and density times that as its mass, so the
        block covers exactly [lo, hi] and its mass is exactly density * L_x * L_y (to float32
        rounding) at any size, a block thinner than one spacing included. A fixed particle
        mass density * s^2 cannot do that: the count per side is an integer, so the mass
        would be off by up to s / (2 L) per side (3 % for a 0.1 m square at s = 3.9 mm), and
        a block smaller than s^2 would weigh a whole particle. A cell side is within a factor
        1 +- 1 / (2 n) of s (n >= 2); a side shorter than 1.5 s holds one particle of that
        side's length, so only such thin blocks carry particles much lighter or heavier than
        the emitter's (the nominal ``p_mass = density * s^2``).

        Args:
            lo: lower corner (x, y[, z]) in m, inside the domain.
            hi: upper corner (x, y[, z]) in m, inside the domain, > lo.
            env: environment index.
            material: ``"water"`` or ``"jelly"``.
            velocity: initial velocity (vx, vy[, vz]) in m/s; None = at rest.

        Returns:
            The number of particles added.

        Raises:
            ValueError: bad corners, unknown material, or not enough free capacity.
        """
        e = self._env(env)
        if material not in MATERIALS:
            raise ValueError(f"material={material!r} unknown; allowed {list(MATERIALS)}")
        lo_, hi_ = self._vec(lo, "lo"), self._vec(hi, "hi")
        vel = self._vec((0.0,) * self.D if velocity is None else velocity, "velocity")
        for k, size in enumerate(self.domain):
            if not 0.0 <= lo_[k] < hi_[k] <= size:
                raise ValueError(
                    f"fluid rect lo={tuple(lo_)}, hi={tuple(hi_)}: need 0 <= lo < hi <= "
                    f"domain {self.domain} m on each axis"
                )
        s = self.spacing
        size = hi_ - lo_  # sides L_x, L_y[, L_z], m
        counts = [max(1, round(L / s)) for L in size]
        cell = [L / n for L, n in zip(size, counts, strict=True)]  # cell of one particle, m
        axes = [lo_[k] + (np.arange(counts[k]) + 0.5) * cell[k] for k in range(self.D)]
        xs = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, self.D)
        xs = xs.astype(np.float32)
        n_new = xs.shape[0]
        free = self.P - int(self.n_part[e])
        if n_new > free:
            raise ValueError(
                f"fluid rect needs {n_new} particles but env {e} has {free} free of "
                f"max_particles={self.P}; raise max_particles to >= {self.P - free + n_new}"
            )
        vs = np.broadcast_to(vel.astype(np.float32), xs.shape).copy()
        buf = ti.ndarray(ti.f32, shape=(n_new, 2 * self.D))
        buf.from_numpy(np.concatenate([xs, vs], 1))
        i0 = int(self.n_part[e])
        self._k_append(e, buf, MATERIALS[material], n_new)
        self._k_set_rest_area(e, i0, n_new, math.prod(cell))
        return n_new

    def add_fluid_box(
        self,
        lo: Iterable[float],
        hi: Iterable[float],
        env: int = 0,
        material: str = "water",
        velocity: Iterable[float] | None = None,
    ) -> int:
        """``add_fluid_rect`` under the name a 3D scene reads better with."""
        return self.add_fluid_rect(lo, hi, env=env, material=material, velocity=velocity)

    def add_ball(
        self, center: Iterable[float], radius: float, density: float, env: int = 0
    ) -> None:
        """Place the environment's rigid ball (replacing any previous one), at rest.

        Args:
            center: centre (x, y[, z]) in m; the ball must lie inside the domain.
            radius: radius in m, at least one grid cell (``dx``).
            density: density in kg/m^3, in (0, 1e5]; mass = density * pi * radius^2 (kg/m)
                in 2D, density * 4/3 pi radius^3 (kg) in 3D.
        """
        e = self._env(env)
        c = self._vec(center, "center")
        r = _real(radius, "radius", self.dx, 0.5 * min(self.domain))
        rho = _real(density, "density", 1e-6, 1e5)
        if not all(r <= c[k] <= self.domain[k] - r for k in range(self.D)):
            need = " and ".join(f"{r} <= {'xyz'[k]} <= {self.domain[k] - r}" for k in range(self.D))
            raise ValueError(
                f"ball center={tuple(c)} with radius={r} is outside the domain; need {need} m"
            )
        self.ball_on[e] = 1
        self.ball_fixed[e] = 0
        self.ball_r[e] = r
        self.ball_m[e] = rho * math.pi * r * r if self.D == 2 else rho * 4.0 / 3.0 * math.pi * r**3
        self.set_ball_state(e, c)

    def set_ball_state(
        self,
        env: int,
        pos: Iterable[float],
        vel: Iterable[float] | None = None,
        angle: float = 0.0,
        omega: float | Iterable[float] = 0.0,
        orientation: Iterable[float] | None = None,
    ) -> None:
        """Set the ball's centre (m), velocity (m/s), angle (rad) and angular velocity (rad/s).

        In 3D ``omega`` is a 3-vector (a scalar 0 means at rest), the orientation is the unit
        quaternion ``orientation`` = (w, x, y, z) (None = identity; normalised) and ``angle``
        must stay 0; ``orientation`` is refused in 2D.
        """
        e = self._env(env)
        self._need_ball(e)
        p = self._vec(pos, "pos")
        v = self._vec((0.0,) * self.D if vel is None else vel, "vel")
        self.ball_x[e] = p.tolist()
        self.ball_v[e] = v.tolist()
        if self.D == 2:
            if orientation is not None:
                raise ValueError("orientation is a 3D ball's quaternion; in 2D use angle")
            self.ball_ang[e] = _real(angle, "angle", -1e6, 1e6)
            self.ball_w[e] = _real(omega, "omega", -1e6, 1e6)
            return
        if angle != 0.0:
            raise ValueError("angle is a 2D ball's; in 3D give orientation as a quaternion")
        w = np.zeros(3) if np.isscalar(omega) and omega == 0 else _vecn(omega, "omega", 3)
        q = np.array([1.0, 0.0, 0.0, 0.0]) if orientation is None else None
        if q is None:
            q = _vecn(orientation, "orientation", 4)
            norm = float(np.linalg.norm(q))
            if norm < 1e-9:
                raise ValueError(f"orientation={tuple(q)} must be a non-zero quaternion")
            q = q / norm
        self.ball_w[e] = w.tolist()
        self.ball_q[e] = q.tolist()

    def set_ball_fixed(self, env: int, fixed: bool) -> None:
        """Hold the ball in place (True) or release it; the fluid force is measured either way."""
        e = self._env(env)
        self._need_ball(e)
        self.ball_fixed[e] = int(bool(fixed))

    def add_tube(self, x: Any, angle: Any = 0.0, env: int = 0) -> None:
        """Put the kinematic tube on the floor at x (m), tilted ``angle`` rad from vertical.

        In 3D ``x`` is the base's (x, z) and ``angle`` the tilts (about z, toward -x; about x,
        toward +z), or 0 for upright. The tube drives the environment's emitter (jet params
        from ``set_params``).
        """
        e = self._env(env)
        before = (int(self.tube_on[e]), int(self.emit_on[e]), float(self.emit_travel[e]))
        self.tube_on[e] = 1
        self.emit_on[e] = 1
        self.emit_travel[e] = 0.0
        try:
            self.set_tube_state(e, x, angle=angle)
        except (TypeError, ValueError):  # bad input changes nothing
            self.tube_on[e], self.emit_on[e], self.emit_travel[e] = before
            raise

    def set_tube_state(
        self, env: int, x: Any, vx: Any = 0.0, angle: Any = 0.0, omega: Any = 0.0
    ) -> None:
        """Set the tube's position (m), velocity (m/s), angle (rad), angular velocity (rad/s).

        In 3D each is a pair: (x, z), (vx, vz), the tilts (about z, about x) and their rates;
        a scalar 0 stands for (0, 0).
        """
        e = self._env(env)
        if not int(self.tube_on[e]):
            raise ValueError(f"env {e} has no tube; call add_tube first")
        p = self._params[e]
        vs, ws, lim = p["tube_max_speed"], p["tube_max_omega"], p["tube_angle_limit"]
        if self.D == 2:  # every value checked before any is written
            state = (
                _real(x, "x", *p["tube_x_limits"]),
                _real(vx, "vx", -vs, vs),
                _real(angle, "angle", -lim, lim),
                _real(omega, "omega", -ws, ws),
            )
            self.tube_x[e], self.tube_vx[e], self.tube_ang[e], self.tube_w[e] = state
        else:
            pos = _pair_of(x, "x")
            _real(pos[0], "x", *p["tube_x_limits"])
            _real(pos[1], "z", *p["tube_z_limits"])
            vel = [_real(c, "vx", -vs, vs) for c in _pair_of(vx, "vx")]
            tilt = [_real(c, "angle", -lim, lim) for c in _pair_of(angle, "angle")]
            rate = [_real(c, "omega", -ws, ws) for c in _pair_of(omega, "omega")]
            self.tube_p[e], self.tube_pv[e] = list(pos), vel
            self.tube_t[e], self.tube_tw[e] = tilt, rate
        self._k_place_emitter(e)

    def set_tube_control(self, accel: np.ndarray) -> None:
        """Command the tubes: ``accel`` (n_envs, 2) = (m/s^2, rad/s^2), clamped to the limits
        in every following substep until changed. In 3D (n_envs, 4): the x and z
        accelerations (m/s^2), then the accelerations of the tilts about z and x (rad/s^2)."""
        a = np.asarray(accel, dtype=np.float64)
        k = 2 * (self.D - 1)
        if a.shape != (self.E, k):
            raise ValueError(f"accel must have shape ({self.E}, {k}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("accel must be finite")
        self._ctrl = a.astype(np.float32)
        self._ctrl_dirty = True

    def tube_control(self) -> np.ndarray:
        """The commanded tube accelerations (n_envs, 2) in (m/s^2, rad/s^2), a copy; in 3D
        (n_envs, 4) as ``set_tube_control`` takes them."""
        return self._ctrl.astype(np.float64)

    def add_emitter(
        self,
        position: Iterable[float],
        direction: Iterable[float],
        width: float,
        speed: float,
        env: int = 0,
    ) -> None:
        """A fixed jet source: outlet centre ``position`` (m), ``direction`` (any non-zero
        vector), ``width`` (m; the outlet disc's diameter in 3D) and ``speed`` (m/s); sets the
        env's ``outlet_width`` and ``jet_speed`` parameters. (A tube, when present, drives the
        emitter instead.)"""
        e = self._env(env)
        p = self._vec(position, "position")
        d = self._vec(direction, "direction")
        if not all(0 <= p[k] <= self.domain[k] for k in range(self.D)):
            raise ValueError(f"emitter position={tuple(p)} outside the domain")
        if float(np.linalg.norm(d)) < 1e-12:
            raise ValueError("emitter direction must be a non-zero vector")
        self.set_params(e, outlet_width=width, jet_speed=speed)
        self.emit_on[e] = 1
        self.emit_pos[e] = p.tolist()
        if self.D == 2:
            self.emit_ang[e] = math.atan2(-d[0], d[1])
        else:
            self.emit_dir[e] = (d / np.linalg.norm(d)).tolist()
        self.emit_vel[e] = [0.0] * self.D
        self.emit_travel[e] = 0.0

    def clear(self, env: int | None = None) -> None:
        """Remove particles, ball, tube, emitter and flags of one env (or of all)."""
        envs = range(self.E) if env is None else [self._env(env)]
        for e in envs:
            self._k_clear_env(e)
            self._run_T[e] = 0.0

    def reset_env(self, env: int) -> None:
        """``clear(env)``: an empty environment with its parameters (and seed stream) kept."""
        self.clear(self._env(env))

    # ================================================================== running
    def run(self, duration: float, envs: Iterable[int] | None = None) -> int:
        """Advance by ``duration`` s; only ``envs`` (default all) move.

        ``time_step="fixed"``: ``max(1, round(duration / dt))`` substeps of ``dt`` (``time``
        advances by their sum, within dt/2 of ``duration``). ``"adaptive"``: each env takes
        ``ceil(duration / dt_e)`` equal substeps, where ``dt_e`` is its own CFL limit at the
        start of the run (``step_bounds``), and ends exactly ``duration`` later. Either way the
        count depends only on the env's own state, so an episode replays exactly after a
        reset and an env moves alike alone or in a batch.

        Args:
            duration: seconds to simulate, > 0.
            envs: indices of the environments to advance; the others stay frozen.

        Returns:
            The number of substeps taken (the largest over the envs).
        """
        dur = _real(duration, "duration", 1e-12, 1e6)
        mask = np.zeros(self.E, dtype=np.int32)
        if envs is None:
            mask[:] = 1
        else:
            for e in envs:
                mask[self._env(e)] = 1
        self._start(mask)
        if self.cfg.time_step == "adaptive":
            dt_max = self.step_bounds(dur)
            n_sub = np.maximum(1, np.ceil(dur / dt_max - 1e-6)).astype(np.int32)
            dt_e, T = dur / n_sub, dur
        else:
            n = max(1, round(dur / self.dt))
            n_sub = np.full(self.E, n, dtype=np.int32)
            dt_e, T = np.full(self.E, self.dt), n * self.dt
        n_sub *= mask
        self.last_substeps = n_sub
        n = self._advance(n_sub, dt_e)
        self.time += T
        self._run_T[mask == 1] = T
        return n

    def substep(self) -> None:
        """One substep of ``dt`` of every environment (flagged ones stay frozen)."""
        mask = np.ones(self.E, dtype=np.int32)
        self._start(mask)
        self._advance(mask, np.full(self.E, self.dt))
        self.time += self.dt
        self._run_T[:] = self.dt

    def step_bounds(self, duration: float) -> np.ndarray:
        """The largest stable substep (s) of each env over the next ``duration`` s.

        The acoustic + material CFL limit ``cfl * dx / (c_e + u_e)`` and the explicit-diffusion
        limit ``dx^2 rho / (4 mu_e)``. ``c_e`` is the env's fastest wave (the water's sound
        speed, or the jelly's P-wave speed if faster); ``u_e`` bounds the material speed over
        the run: the fastest particle or ball rim now, or the jet's outlet speed two turbulence
        standard deviations above its present one, plus what gravity and the tube's limits can
        add in ``duration``, capped at ``max_speed``. So ``dt_e >= dt``; a particle that still
        outruns the bound is caught by the CFL fault of every substep.
        """
        self._upload_params()
        u = np.zeros(self.E, dtype=np.float32)
        self._k_speed_bounds(u)
        prm = self._prm_np.astype(np.float64)
        tube = np.minimum(
            duration * (prm[:, P_TACC] + prm[:, P_TALPHA] * self.tube_len),
            2.0 * (prm[:, P_TSPEED] + prm[:, P_TOMEGA] * self.tube_len),
        )
        if self.D == 2:
            g = np.hypot(prm[:, P_GX], prm[:, P_GY])
        else:  # two components clamped one by one: up to sqrt(2) times one's limit
            g = np.sqrt(prm[:, P_GX] ** 2 + prm[:, P_GY] ** 2 + prm[:, P_GZ] ** 2)
            tube = math.sqrt(2.0) * tube
        u = u + duration * g + tube
        u = np.minimum(self.max_speed, u)
        dt_cfl = self.cfg.cfl * self.dx / (self._wave_speed + u)
        dt_visc = 0.25 * self.rho0 * self.dx**2 / np.maximum(prm[:, P_VISC], 1e-12)
        return np.maximum(np.minimum(dt_cfl, dt_visc), self.dt)

    def _advance(self, n_sub: np.ndarray, dt_e: np.ndarray) -> int:
        n_sub = np.ascontiguousarray(n_sub, dtype=np.int32)
        dt_e = np.ascontiguousarray(dt_e, dtype=np.float32)
        n = int(np.max(n_sub))
        if self._fused:
            self.run_fused(n, n_sub, dt_e)
        else:
            self._k_plan(n_sub, dt_e)
            for _ in range(n):
                self.substep_kernel()
        self.finish_kernel()
        return n

    def _upload_params(self) -> None:
        """Host-side parameter changes to the device (when there are any)."""
        if self._dirty:
            self.prm.from_numpy(self._prm_np)
            self._dirty = False

    def _start(self, mask: np.ndarray) -> None:
        """Select the run's envs; the commanded controls travel with the same launch."""
        self._upload_params()
        self._k_begin_run(mask, self._ctrl, int(self._ctrl_dirty))
        self._ctrl_dirty = False

    # ================================================================== validation helpers
    def _env(self, env: Any) -> int:
        if isinstance(env, bool) or not isinstance(env, (int, np.integer)):
            raise TypeError(f"env must be an int, got {type(env).__name__}")
        if not 0 <= int(env) < self.E:
            raise ValueError(f"env={env} out of range; allowed [0, {self.E - 1}]")
        return int(env)

    def _vec(self, value: Any, name: str) -> np.ndarray:
        """A finite vector of this solver's dimension, or a ValueError naming ``name``."""
        return _vecn(value, name, self.D)

    def _need_ball(self, e: int) -> None:
        if not int(self.ball_on[e]):
            raise ValueError(f"env {e} has no ball; call add_ball first")

    # ================================================================== small kernels
    @ti.kernel
    def _k_init(self):
        for e, i in self.F:
            self.F[e, i] = ti.Matrix.identity(ti.f32, self.D)
            self.J[e, i] = 1.0

    @ti.kernel
    def _k_append(self, e: ti.i32, buf: ti.types.ndarray(ti.f32, ndim=2), mat: ti.i32, n: ti.i32):
        n0 = self.n_part[e]
        for k in range(n):
            i = n0 + k
            x, v = self.vzero(), self.vzero()
            for d in ti.static(range(self.D)):
                x[d], v[d] = buf[k, d], buf[k, self.D + d]
            self.x[e, i] = x
            self.v[e, i] = v
            self.C[e, i] = ti.Matrix.zero(ti.f32, self.D, self.D)
            self.F[e, i] = ti.Matrix.identity(ti.f32, self.D)
            self.J[e, i] = 1.0
            self.mat[e, i] = mat
        self.n_part[e] = n0 + n

    @ti.kernel
    def _k_place_emitter(self, e: ti.i32):
        self.tube_axis(e)
        self.place_emitter(e)

    @ti.kernel
    def _k_clear_env(self, e: ti.i32):
        self.n_part[e] = 0
        self.n_dead[e] = 0
        self.dropped[e] = 0
        self.flags[e] = 0
        self.ball_on[e] = 0
        self.ball_fixed[e] = 0
        self.ball_imp[e] = ti.Vector.zero(ti.f32, self.Q)
        self.ball_pending[e] = 0
        self.tube_on[e] = 0
        if ti.static(self.D == 2):
            self.tube_vx[e] = 0.0
            self.tube_w[e] = 0.0
        else:
            self.tube_pv[e] = ti.math.vec2(0.0, 0.0)
            self.tube_tw[e] = ti.math.vec2(0.0, 0.0)
            self.ball_q[e] = ti.math.vec4(1.0, 0.0, 0.0, 0.0)
        self.tube_ctrl[e] = ti.Vector.zero(ti.f32, 2 * (self.D - 1))
        self.emit_on[e] = 0
        self.emit_travel[e] = 0.0
        self.ou[e] = self.vzero()

    @ti.kernel
    def _k_begin_run(
        self,
        mask: ti.types.ndarray(ti.i32, ndim=1),
        ctrl: ti.types.ndarray(ti.f32, ndim=2),
        new_ctrl: ti.i32,
    ):
        for e in range(self.E):
            self.live[e] = mask[e]
            if mask[e] == 1:
                self.ball_imp[e] = ti.Vector.zero(ti.f32, self.Q)
            if new_ctrl:
                c = ti.Vector.zero(ti.f32, 2 * (self.D - 1))
                for k in ti.static(range(2 * (self.D - 1))):
                    c[k] = ctrl[e, k]
                self.tube_ctrl[e] = c

    @ti.kernel
    def _k_plan(
        self, n_sub: ti.types.ndarray(ti.i32, ndim=1), dt: ti.types.ndarray(ti.f32, ndim=1)
    ):
        self.plan(n_sub, dt)

    @ti.kernel
    def _k_speed_bounds(self, out: ti.types.ndarray(ti.f32, ndim=1)):
        """Per env: the fastest particle, ball rim or jet (m/s, see ``step_bounds``)."""
        for e in range(self.E):
            u = 0.0
            if self.ball_on[e]:
                if ti.static(self.D == 2):
                    u = self.ball_v[e].norm() + ti.abs(self.ball_w[e]) * self.ball_r[e]
                else:
                    u = self.ball_v[e].norm() + self.ball_w[e].norm() * self.ball_r[e]
            if self.emit_on[e]:
                amp = self.prm[e, P_TURB_A]
                jet = self.prm[e, P_JET] * (1.0 + amp * (ti.abs(self.ou[e][0]) + 2.0))
                u = ti.max(u, self.emit_vel[e].norm() + jet)
            out[e] = u
        for e, i in ti.ndrange(self.E, self.P):
            if i < self.n_part[e]:
                ti.atomic_max(out[e], self.v[e, i].norm())


def _fuse_substeps(mode: str) -> bool:
    """Whether a run's substeps go into one launch: on one CPU thread unless forced."""
    if mode != "auto":
        return mode == "on"
    from taichi.lang import impl

    cfg = impl.current_cfg()
    return cfg.arch in (ti.x64, ti.arm64) and cfg.cpu_max_num_threads == 1


def _real(value: Any, name: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{name}={value} out of range; allowed [{lo:.6g}, {hi:.6g}]")
    return v


def _vecn(value: Any, name: str, n: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        what = "a finite pair (x, y)" if n == 2 else f"{n} finite numbers"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return a


def _pair_of(value: Any, name: str) -> tuple[float, float]:
    """A 3D tube's pair (x and z parts); a scalar 0 stands for (0, 0)."""
    if np.isscalar(value) and not isinstance(value, (str, bytes)) and value == 0:
        return (0.0, 0.0)
    a = _vecn(value, name, 2)
    return (float(a[0]), float(a[1]))
