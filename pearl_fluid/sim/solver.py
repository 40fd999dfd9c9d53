"""Batched 2D MLS-MPM fluid-rigid solver: the public ``Solver``.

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
from .emitter import axis
from .readers import Readers
from .runtime import require_taichi
from .snapshot import Snapshots
from .stages import (
    N_PRM,
    P_BETA,
    P_BFLOOR,
    P_BULK,
    P_EMIT_MAT,
    P_GX,
    P_GY,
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
    P_VISC,
    Stages,
)

__all__ = ["Solver"]


@ti.data_oriented
class Solver(Stages, Readers, Snapshots):
    """A batch of ``n_envs`` independent 2D fluid-rigid simulations.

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
        self._prm_np = np.zeros((self.E, N_PRM), dtype=np.float32)
        self._wave_speed = np.zeros(self.E)  # m/s, per env (_encode)
        self.last_substeps = np.zeros(self.E, dtype=np.int32)  # per env, of the last run
        self._fused = _fuse_substeps(cfg.fuse_substeps)
        for e in range(self.E):
            self._encode(e)
        self._dirty = True
        self._ctrl = np.zeros((self.E, 2), dtype=np.float32)
        self._ctrl_dirty = True
        self._run_T = np.zeros(self.E)  # duration of each env's last run, s
        self._pbuf = ti.ndarray(ti.f32, shape=(self.P, 6))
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
            self.ou[e] = (0.0, 0.0)  # a restarted stream starts from a calm outlet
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
        row[P_GX], row[P_GY] = p["gravity"]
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
        velocity: Iterable[float] = (0.0, 0.0),
    ) -> int:
        """Fill the rectangle [lo, hi] (m) with water or jelly at rest density.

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
            lo: lower-left corner (x, y) in m, inside the domain.
            hi: upper-right corner (x, y) in m, inside the domain, > lo.
            env: environment index.
            material: ``"water"`` or ``"jelly"``.
            velocity: initial velocity (vx, vy) in m/s.

        Returns:
            The number of particles added.

        Raises:
            ValueError: bad corners, unknown material, or not enough free capacity.
        """
        e = self._env(env)
        if material not in MATERIALS:
            raise ValueError(f"material={material!r} unknown; allowed {list(MATERIALS)}")
        lo_, hi_ = _vec2(lo, "lo"), _vec2(hi, "hi")
        vel = _vec2(velocity, "velocity")
        for k, size in enumerate((self.width, self.height)):
            if not 0.0 <= lo_[k] < hi_[k] <= size:
                raise ValueError(
                    f"fluid rect lo={tuple(lo_)}, hi={tuple(hi_)}: need 0 <= lo < hi <= "
                    f"domain {(self.width, self.height)} m on each axis"
                )
        s = self.spacing
        size = hi_ - lo_  # sides L_x, L_y, m
        nxp = max(1, round(size[0] / s))
        nyp = max(1, round(size[1] / s))
        hx, hy = size[0] / nxp, size[1] / nyp  # cell of one particle, m
        gx = lo_[0] + (np.arange(nxp) + 0.5) * hx
        gy = lo_[1] + (np.arange(nyp) + 0.5) * hy
        xs = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2).astype(np.float32)
        n_new = xs.shape[0]
        free = self.P - int(self.n_part[e])
        if n_new > free:
            raise ValueError(
                f"fluid rect needs {n_new} particles but env {e} has {free} free of "
                f"max_particles={self.P}; raise max_particles to >= {self.P - free + n_new}"
            )
        vs = np.broadcast_to(vel.astype(np.float32), xs.shape).copy()
        buf = ti.ndarray(ti.f32, shape=(n_new, 4))
        buf.from_numpy(np.concatenate([xs, vs], 1))
        i0 = int(self.n_part[e])
        self._k_append(e, buf, MATERIALS[material], n_new)
        self._k_set_rest_area(e, i0, n_new, hx * hy)
        return n_new

    def add_ball(
        self, center: Iterable[float], radius: float, density: float, env: int = 0
    ) -> None:
        """Place the environment's rigid ball (replacing any previous one), at rest.

        Args:
            center: centre (x, y) in m; the ball must lie inside the domain.
            radius: radius in m, at least one grid cell (``dx``).
            density: density in kg/m^3, in (0, 1e5]; mass = density * pi * radius^2 (kg/m).
        """
        e = self._env(env)
        c = _vec2(center, "center")
        r = _real(radius, "radius", self.dx, 0.5 * min(self.width, self.height))
        rho = _real(density, "density", 1e-6, 1e5)
        if not (r <= c[0] <= self.width - r and r <= c[1] <= self.height - r):
            raise ValueError(
                f"ball center={tuple(c)} with radius={r} is outside the domain; need "
                f"{r} <= x <= {self.width - r} and {r} <= y <= {self.height - r} m"
            )
        self.ball_on[e] = 1
        self.ball_fixed[e] = 0
        self.ball_r[e] = r
        self.ball_m[e] = rho * math.pi * r * r
        self.set_ball_state(e, c)

    def set_ball_state(
        self,
        env: int,
        pos: Iterable[float],
        vel: Iterable[float] = (0.0, 0.0),
        angle: float = 0.0,
        omega: float = 0.0,
    ) -> None:
        """Set the ball's centre (m), velocity (m/s), angle (rad) and angular velocity (rad/s)."""
        e = self._env(env)
        self._need_ball(e)
        p, v = _vec2(pos, "pos"), _vec2(vel, "vel")
        self.ball_x[e] = p.tolist()
        self.ball_v[e] = v.tolist()
        self.ball_ang[e] = _real(angle, "angle", -1e6, 1e6)
        self.ball_w[e] = _real(omega, "omega", -1e6, 1e6)

    def set_ball_fixed(self, env: int, fixed: bool) -> None:
        """Hold the ball in place (True) or release it; the fluid force is measured either way."""
        e = self._env(env)
        self._need_ball(e)
        self.ball_fixed[e] = int(bool(fixed))

    def add_tube(self, x: float, angle: float = 0.0, env: int = 0) -> None:
        """Put the kinematic tube on the floor at x (m), tilted ``angle`` rad from vertical.

        The tube drives the environment's emitter (jet params from ``set_params``).
        """
        e = self._env(env)
        p = self._params[e]
        xmin, xmax = p["tube_x_limits"]
        xv = _real(x, "x", xmin, xmax)
        lim = p["tube_angle_limit"]
        av = _real(angle, "angle", -lim, lim)
        self.tube_on[e] = 1
        self.emit_on[e] = 1
        self.emit_travel[e] = 0.0
        self.set_tube_state(e, xv, 0.0, av, 0.0)

    def set_tube_state(
        self, env: int, x: float, vx: float = 0.0, angle: float = 0.0, omega: float = 0.0
    ) -> None:
        """Set the tube's position (m), velocity (m/s), angle (rad), angular velocity (rad/s)."""
        e = self._env(env)
        if not int(self.tube_on[e]):
            raise ValueError(f"env {e} has no tube; call add_tube first")
        p = self._params[e]
        self.tube_x[e] = _real(x, "x", *p["tube_x_limits"])
        self.tube_vx[e] = _real(vx, "vx", -p["tube_max_speed"], p["tube_max_speed"])
        lim = p["tube_angle_limit"]
        self.tube_ang[e] = _real(angle, "angle", -lim, lim)
        self.tube_w[e] = _real(omega, "omega", -p["tube_max_omega"], p["tube_max_omega"])
        self._k_place_emitter(e)

    def set_tube_control(self, accel: np.ndarray) -> None:
        """Command the tubes: ``accel`` (n_envs, 2) = (m/s^2, rad/s^2), clamped to the limits
        in every following substep until changed."""
        a = np.asarray(accel, dtype=np.float64)
        if a.shape != (self.E, 2):
            raise ValueError(f"accel must have shape ({self.E}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("accel must be finite")
        self._ctrl = a.astype(np.float32)
        self._ctrl_dirty = True

    def tube_control(self) -> np.ndarray:
        """The commanded tube accelerations (n_envs, 2) in (m/s^2, rad/s^2), a copy."""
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
        vector), ``width`` (m) and ``speed`` (m/s); sets the env's ``outlet_width`` and
        ``jet_speed`` parameters. (A tube, when present, drives the emitter instead.)"""
        e = self._env(env)
        p = _vec2(position, "position")
        d = _vec2(direction, "direction")
        if not (0 <= p[0] <= self.width and 0 <= p[1] <= self.height):
            raise ValueError(f"emitter position={tuple(p)} outside the domain")
        if float(np.hypot(*d)) < 1e-12:
            raise ValueError("emitter direction must be a non-zero vector")
        self.set_params(e, outlet_width=width, jet_speed=speed)
        self.emit_on[e] = 1
        self.emit_pos[e] = p.tolist()
        self.emit_ang[e] = math.atan2(-d[0], d[1])
        self.emit_vel[e] = (0.0, 0.0)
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
        u = u + duration * np.hypot(prm[:, P_GX], prm[:, P_GY]) + tube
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

    def _need_ball(self, e: int) -> None:
        if not int(self.ball_on[e]):
            raise ValueError(f"env {e} has no ball; call add_ball first")

    # ================================================================== small kernels
    @ti.kernel
    def _k_init(self):
        for e, i in self.F:
            self.F[e, i] = ti.Matrix.identity(ti.f32, 2)
            self.J[e, i] = 1.0

    @ti.kernel
    def _k_append(self, e: ti.i32, buf: ti.types.ndarray(ti.f32, ndim=2), mat: ti.i32, n: ti.i32):
        n0 = self.n_part[e]
        for k in range(n):
            i = n0 + k
            self.x[e, i] = ti.math.vec2(buf[k, 0], buf[k, 1])
            self.v[e, i] = ti.math.vec2(buf[k, 2], buf[k, 3])
            self.C[e, i] = ti.Matrix.zero(ti.f32, 2, 2)
            self.F[e, i] = ti.Matrix.identity(ti.f32, 2)
            self.J[e, i] = 1.0
            self.mat[e, i] = mat
        self.n_part[e] = n0 + n

    @ti.kernel
    def _k_place_emitter(self, e: ti.i32):
        self.tube_ax[e] = axis(self.tube_ang[e])
        base, ax, _half_w = self.tube_geometry(e)
        self.emit_pos[e] = base + self.tube_len * ax
        self.emit_ang[e] = self.tube_ang[e]
        self.emit_vel[e] = self.tube_velocity(e, self.emit_pos[e])

    @ti.kernel
    def _k_clear_env(self, e: ti.i32):
        self.n_part[e] = 0
        self.n_dead[e] = 0
        self.dropped[e] = 0
        self.flags[e] = 0
        self.ball_on[e] = 0
        self.ball_fixed[e] = 0
        self.ball_imp[e] = ti.math.vec3(0.0, 0.0, 0.0)
        self.ball_pending[e] = 0
        self.tube_on[e] = 0
        self.tube_vx[e] = 0.0
        self.tube_w[e] = 0.0
        self.tube_ctrl[e] = ti.math.vec2(0.0, 0.0)
        self.emit_on[e] = 0
        self.emit_travel[e] = 0.0
        self.ou[e] = ti.math.vec2(0.0, 0.0)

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
                self.ball_imp[e] = ti.math.vec3(0.0, 0.0, 0.0)
            if new_ctrl:
                self.tube_ctrl[e] = ti.math.vec2(ctrl[e, 0], ctrl[e, 1])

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
                u = self.ball_v[e].norm() + ti.abs(self.ball_w[e]) * self.ball_r[e]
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


def _vec2(value: Any, name: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair of numbers, got {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite pair (x, y), got {value!r}")
    return a
