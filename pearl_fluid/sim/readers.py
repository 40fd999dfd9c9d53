"""Batched read-outs of the solver (NumPy copies): one kernel launch and one copy each.

``Readers`` is a mixin of ``Solver``: the particle set of one env, the balls and tubes of every
env, the velocity field binned on a fixed grid, fault flags and particle counts. In 3D the
vectors have three components, the ball carries its orientation quaternion and 3-vector
angular velocity and torque, the tube its (x, z) base and two tilts.
"""

from typing import Any, ClassVar

import numpy as np
import taichi as ti


@ti.data_oriented
class Readers:
    """Read-out methods of ``Solver`` (fields and buffers live in ``Stages`` / ``Solver``)."""

    def particles(self, env: int = 0) -> dict[str, np.ndarray]:
        """Active particles of one env: ``x`` (N, D) m, ``v`` (N, D) m/s, ``material`` (N,)
        int codes (``MATERIALS``), ``J`` (N,) volume ratio, ``mass`` (N,) kg/m in 2D, kg in
        3D (rest density times the particle's rest area or volume)."""
        e = self._env(env)
        self._k_read_particles(e, self._pbuf)
        n = int(self.n_part[e])
        a = self._pbuf.to_numpy()[:n]
        D = self.D
        return {
            "x": a[:, 0:D].copy(),
            "v": a[:, D : 2 * D].copy(),
            "material": a[:, 2 * D].astype(np.int32),
            "J": a[:, 2 * D + 1].copy(),
            "mass": self.cfg.density * self.vol.to_numpy()[e, :n].astype(np.float64),
        }

    def read_envs(self) -> dict[str, Any]:
        """``balls()``, ``tubes()``, ``fault_flags()``, ``particle_counts()`` and
        ``dropped_counts()`` of every env from one launch: what an env step reads.

        Returns:
            dict with ``balls``, ``tubes`` (as those methods return them), ``flags``,
            ``particles`` and ``dropped`` (E,) int arrays.
        """
        nb = self._BALL_COLS[self.D]
        f = np.empty((self.E, nb + self._TUBE_COLS[self.D]), dtype=np.float32)
        n = np.empty((self.E, 3), dtype=np.int32)
        self._k_read_envs(f, n)
        return {
            "balls": self._ball_dict(f[:, :nb].astype(np.float64)),
            "tubes": self._tube_dict(f[:, nb:].astype(np.float64)),
            "flags": n[:, 0],
            "particles": n[:, 1],
            "dropped": n[:, 2],
        }

    # Columns of one ball / one tube in the read-out buffers, by dimension (read_ball, read_tube).
    _BALL_COLS: ClassVar[dict[int, int]] = {2: 12, 3: 22}
    _TUBE_COLS: ClassVar[dict[int, int]] = {2: 7, 3: 15}

    def balls(self) -> dict[str, np.ndarray]:
        """Every env's ball (one launch, one copy): pos (E, 2) m, vel (E, 2) m/s, angle (E,)
        rad, omega (E,) rad/s, radius (E,) m, mass (E,) kg/m, force (E, 2) N/m and torque (E,)
        N (fluid on ball, averaged over the last run), present (E,) bool.

        In 3D: pos, vel, force (N) and torque (N m) (E, 3), ``orientation`` (E, 4) unit
        quaternion (w, x, y, z) instead of ``angle``, omega (E, 3) rad/s, mass in kg."""
        a = np.empty((self.E, self._BALL_COLS[self.D]), dtype=np.float32)
        self._k_read_balls(a)
        return self._ball_dict(a.astype(np.float64))

    def _ball_dict(self, a: np.ndarray) -> dict[str, np.ndarray]:
        T = np.where(self._run_T > 0, self._run_T, np.inf)
        if self.D == 3:
            return {
                "pos": a[:, 0:3],
                "vel": a[:, 3:6],
                "orientation": a[:, 6:10],
                "omega": a[:, 10:13],
                "radius": a[:, 13],
                "mass": a[:, 14],
                "force": a[:, 15:18] / T[:, None],
                "torque": a[:, 18:21] / T[:, None],
                "present": a[:, 21] > 0.5,
            }
        return {
            "pos": a[:, 0:2],
            "vel": a[:, 2:4],
            "angle": a[:, 4],
            "omega": a[:, 5],
            "radius": a[:, 6],
            "mass": a[:, 7],
            "force": a[:, 8:10] / T[:, None],
            "torque": a[:, 10] / T,
            "present": a[:, 11] > 0.5,
        }

    def ball(self, env: int = 0) -> dict[str, Any]:
        """One env's ball: pos (2,), vel (2,), angle, omega, mass, radius, force (2,), torque;
        in 3D pos, vel, force, torque, omega (3,), orientation (4,), mass, radius."""
        e = self._env(env)
        self._need_ball(e)
        b = self.balls()
        vectors = (
            ("pos", "vel", "force")
            if self.D == 2
            else ("pos", "vel", "force", "torque", "omega", "orientation")
        )
        out: dict[str, Any] = {k: b[k][e] for k in vectors}
        for k in set(b) - set(vectors) - {"present"}:
            out[k] = float(b[k][e])
        return out

    def tubes(self) -> dict[str, np.ndarray]:
        """Every env's tube: x (E,) m, vx (E,) m/s, angle (E,) rad, omega (E,) rad/s, outlet
        (E, 2) m, length (E,) m, width (E,) m (outer), present (E,) bool.

        In 3D: ``pos`` (E, 2) the base's (x, z), ``vel`` (E, 2), ``tilt`` (E, 2) rad (about z,
        about x) and ``tilt_rate`` (E, 2) rad/s, ``outlet`` and ``axis`` (E, 3), length, width
        (outer diameter), present."""
        a = np.empty((self.E, self._TUBE_COLS[self.D]), dtype=np.float32)
        self._k_read_tubes(a)
        return self._tube_dict(a.astype(np.float64))

    def _tube_dict(self, a: np.ndarray) -> dict[str, np.ndarray]:
        width = np.array([p["outlet_width"] for p in self._params]) + 2 * self.tube_wall
        if self.D == 3:
            return {
                "pos": a[:, 0:2],
                "vel": a[:, 2:4],
                "tilt": a[:, 4:6],
                "tilt_rate": a[:, 6:8],
                "outlet": a[:, 8:11],
                "axis": a[:, 11:14],
                "length": np.full(self.E, self.tube_len),
                "width": width,
                "present": a[:, 14] > 0.5,
            }
        return {
            "x": a[:, 0],
            "vx": a[:, 1],
            "angle": a[:, 2],
            "omega": a[:, 3],
            "outlet": a[:, 4:6],
            "length": np.full(self.E, self.tube_len),
            "width": width,
            "present": a[:, 6] > 0.5,
        }

    def tube(self, env: int = 0) -> dict[str, Any]:
        """One env's tube: x, vx, angle, omega (floats), outlet (2,), length, width (m); in 3D
        pos, vel, tilt, tilt_rate (2,), outlet, axis (3,), length, width."""
        e = self._env(env)
        t = self.tubes()
        if self.D == 3:
            out3: dict[str, Any] = {k: t[k][e] for k in ("pos", "vel", "tilt", "tilt_rate")}
            out3.update(outlet=t["outlet"][e], axis=t["axis"][e])
            out3.update(length=float(t["length"][e]), width=float(t["width"][e]))
            return out3
        out: dict[str, Any] = {k: float(t[k][e]) for k in ("x", "vx", "angle", "omega")}
        out["outlet"] = t["outlet"][e]
        out["length"] = float(t["length"][e])
        out["width"] = float(t["width"][e])
        return out

    def sample_velocity_grids(self, resolution: tuple[int, ...]) -> np.ndarray:
        """Particle velocity and mass binned on a fixed (H, W) grid over the domain.

        Args:
            resolution: (H, W) sample cells; row 0 is the bottom (y = 0), column 0 the left.
                In 3D (Z, H, W): depth cells (z) first, so the last two axes are (y, x) as in
                2D.

        Returns:
            float32 (E, 3, H, W): mean vx, vy (m/s, 0 where empty) and mass (kg/m) per cell;
            in 3D (E, 4, Z, H, W): mean vx, vy, vz and mass (kg).
        """
        names = "(H, W)" if self.D == 2 else "(Z, H, W)"
        try:
            res = tuple(int(r) for r in resolution)
        except (TypeError, ValueError):
            raise ValueError(f"resolution must be {names} ints, got {resolution!r}") from None
        if len(res) != self.D:
            raise ValueError(f"resolution must be {names} ints, got {resolution!r}")
        if not all(1 <= r <= 4096 for r in res):
            raise ValueError(f"resolution={resolution} out of range; each in [1, 4096]")
        if self.D == 3:
            out3 = np.empty((self.E, 4, *res), dtype=np.float32)
            self._k_sample3(out3, *res)
            return out3
        H, W = res
        out = np.empty((self.E, 3, H, W), dtype=np.float32)
        self._k_sample(out, H, W)
        return out

    def sample_velocity_grid(self, resolution: tuple[int, ...], env: int = 0) -> np.ndarray:
        """``sample_velocity_grids(resolution)[env]``: (3, H, W) float32 ((4, Z, H, W) in 3D)."""
        return self.sample_velocity_grids(resolution)[self._env(env)]

    def ball_outside(self, pos: np.ndarray | None = None) -> np.ndarray:
        """(E,) bool: the ball's centre is outside the box. Only an open side lets a ball out,
        and only with ``ball_in_box=False`` (the seed's box); envs without a ball are False.

        Args:
            pos: (E, D) ball centres in m from a fresh ``balls()`` (read again if None).
        """
        b = self.balls() if pos is None else {"pos": pos, "present": None}
        p = np.asarray(b["pos"], dtype=np.float64)
        present = b["present"] if b["present"] is not None else self.ball_on.to_numpy() == 1
        out = np.zeros(p.shape[0], dtype=bool)
        for k, size in enumerate(self.domain):
            out |= (p[:, k] < 0.0) | (p[:, k] > size)
        return out & np.asarray(present, dtype=bool)

    def nonfinite(self) -> np.ndarray:
        """(E,) bool: the env is flagged (non-finite value or CFL violation) and frozen."""
        return self.flags.to_numpy() != 0

    def fault_flags(self) -> np.ndarray:
        """(E,) int: bit 1 = non-finite value, bit 2 = a particle crossed > 1 cell/substep."""
        return self.flags.to_numpy()

    def particle_counts(self) -> np.ndarray:
        """(E,) int: active particles per env."""
        return self.n_part.to_numpy()

    def dropped_counts(self) -> np.ndarray:
        """(E,) int: particles the emitter could not release because the pool was full."""
        return self.dropped.to_numpy()

    # ================================================================== kernels
    @ti.kernel
    def _k_read_particles(self, e: ti.i32, out: ti.types.ndarray(ti.f32, ndim=2)):
        for i in range(self.n_part[e]):
            for d in ti.static(range(self.D)):
                out[i, d] = self.x[e, i][d]
                out[i, self.D + d] = self.v[e, i][d]
            out[i, 2 * self.D] = ti.cast(self.mat[e, i], ti.f32)
            out[i, 2 * self.D + 1] = self.J[e, i]

    @ti.kernel
    def _k_read_envs(
        self, f: ti.types.ndarray(ti.f32, ndim=2), n: ti.types.ndarray(ti.i32, ndim=2)
    ):
        for e in range(self.E):
            self.read_ball(e, f, 0)
            self.read_tube(e, f, ti.static(self._BALL_COLS[self.D]))
            n[e, 0], n[e, 1], n[e, 2] = self.flags[e], self.n_part[e], self.dropped[e]

    @ti.kernel
    def _k_read_balls(self, out: ti.types.ndarray(ti.f32, ndim=2)):
        for e in range(self.E):
            self.read_ball(e, out, 0)

    @ti.kernel
    def _k_read_tubes(self, out: ti.types.ndarray(ti.f32, ndim=2)):
        for e in range(self.E):
            self.read_tube(e, out, 0)

    @ti.func
    def read_ball(self, e, out: ti.template(), c: ti.template()):
        """Env e's ball into columns c .. c + 11 of ``out`` (c .. c + 21 in 3D)."""
        if ti.static(self.D == 3):
            self.read_ball_3d(e, out, c)
        else:
            self.read_ball_2d(e, out, c)

    @ti.func
    def read_ball_3d(self, e, out: ti.template(), c: ti.template()):
        for k in ti.static(range(3)):
            out[e, c + k] = self.ball_x[e][k]
            out[e, c + 3 + k] = self.ball_v[e][k]
            out[e, c + 10 + k] = self.ball_w[e][k]
        for k in ti.static(range(4)):
            out[e, c + 6 + k] = self.ball_q[e][k]
        out[e, c + 13], out[e, c + 14] = self.ball_r[e], self.ball_m[e]
        for k in ti.static(range(6)):
            out[e, c + 15 + k] = self.ball_imp[e][k]
        out[e, c + 21] = ti.cast(self.ball_on[e], ti.f32)

    @ti.func
    def read_ball_2d(self, e, out: ti.template(), c: ti.template()):
        out[e, c + 0], out[e, c + 1] = self.ball_x[e][0], self.ball_x[e][1]
        out[e, c + 2], out[e, c + 3] = self.ball_v[e][0], self.ball_v[e][1]
        out[e, c + 4], out[e, c + 5] = self.ball_ang[e], self.ball_w[e]
        out[e, c + 6], out[e, c + 7] = self.ball_r[e], self.ball_m[e]
        imp = self.ball_imp[e]
        out[e, c + 8], out[e, c + 9], out[e, c + 10] = imp[0], imp[1], imp[2]
        out[e, c + 11] = ti.cast(self.ball_on[e], ti.f32)

    @ti.func
    def read_tube(self, e, out: ti.template(), c: ti.template()):
        """Env e's tube into columns c .. c + 6 of ``out`` (c .. c + 14 in 3D)."""
        if ti.static(self.D == 3):
            self.read_tube_3d(e, out, c)
        else:
            self.read_tube_2d(e, out, c)

    @ti.func
    def read_tube_3d(self, e, out: ti.template(), c: ti.template()):
        for k in ti.static(range(2)):
            out[e, c + k] = self.tube_p[e][k]
            out[e, c + 2 + k] = self.tube_pv[e][k]
            out[e, c + 4 + k] = self.tube_t[e][k]
            out[e, c + 6 + k] = self.tube_tw[e][k]
        base, ax, _half_w = self.tube_geometry(e)
        tip = base + self.tube_len * ax
        for k in ti.static(range(3)):
            out[e, c + 8 + k] = tip[k]
            out[e, c + 11 + k] = ax[k]
        out[e, c + 14] = ti.cast(self.tube_on[e], ti.f32)

    @ti.func
    def read_tube_2d(self, e, out: ti.template(), c: ti.template()):
        out[e, c + 0], out[e, c + 1] = self.tube_x[e], self.tube_vx[e]
        out[e, c + 2], out[e, c + 3] = self.tube_ang[e], self.tube_w[e]
        base, ax, _half_w = self.tube_geometry(e)
        tip = base + self.tube_len * ax
        out[e, c + 4], out[e, c + 5] = tip[0], tip[1]
        out[e, c + 6] = ti.cast(self.tube_on[e], ti.f32)

    @ti.kernel
    def _k_sample(self, out: ti.types.ndarray(ti.f32, ndim=4), H: ti.i32, W: ti.i32):
        for e, c, j, i in ti.ndrange(self.E, 3, H, W):
            out[e, c, j, i] = 0.0
        for e, p in ti.ndrange(self.E, self.P):
            if p < self.n_part[e]:
                xp = self.x[e, p]
                i = ti.math.clamp(ti.cast(ti.floor(xp[0] / self.width * W), ti.i32), 0, W - 1)
                j = ti.math.clamp(ti.cast(ti.floor(xp[1] / self.height * H), ti.i32), 0, H - 1)
                m = self.cfg.density * self.vol[e, p]  # the particle's own mass, kg/m
                out[e, 0, j, i] += m * self.v[e, p][0]
                out[e, 1, j, i] += m * self.v[e, p][1]
                out[e, 2, j, i] += m
        for e, j, i in ti.ndrange(self.E, H, W):
            m = out[e, 2, j, i]
            if m > 0:
                out[e, 0, j, i] /= m
                out[e, 1, j, i] /= m

    @ti.kernel
    def _k_sample3(self, out: ti.types.ndarray(ti.f32, ndim=5), Z: ti.i32, H: ti.i32, W: ti.i32):
        for e, c, k, j, i in ti.ndrange(self.E, 4, Z, H, W):
            out[e, c, k, j, i] = 0.0
        for e, p in ti.ndrange(self.E, self.P):
            if p < self.n_part[e]:
                xp = self.x[e, p]
                i = ti.math.clamp(ti.cast(ti.floor(xp[0] / self.width * W), ti.i32), 0, W - 1)
                j = ti.math.clamp(ti.cast(ti.floor(xp[1] / self.height * H), ti.i32), 0, H - 1)
                k = ti.math.clamp(ti.cast(ti.floor(xp[2] / self.domain[2] * Z), ti.i32), 0, Z - 1)
                m = self.cfg.density * self.vol[e, p]  # the particle's own mass, kg
                for d in ti.static(range(3)):
                    out[e, d, k, j, i] += m * self.v[e, p][d]
                out[e, 3, k, j, i] += m
        for e, k, j, i in ti.ndrange(self.E, Z, H, W):
            m = out[e, 3, k, j, i]
            if m > 0:
                for d in ti.static(range(3)):
                    out[e, d, k, j, i] /= m
