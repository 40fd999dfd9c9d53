"""Per-environment snapshots of the solver: ``get_state``, ``set_state`` and ``copy_env``.

An environment's future depends on its particles (position, velocity, APIC matrix,
deformation gradient, volume ratio, rest area, material), its ball, its tube and emitter, its
turbulence generator (seed, draw counter and the Ornstein-Uhlenbeck state), its fault flags,
its commanded tube accelerations and its physical parameters. All of them sit in env-indexed
rows of the solver's fields plus a few host-side copies (the parameter dicts, the seeds, the
control). The grid is not part of the state: every substep clears it before use; neither are
the scratch lists of one substep (``dead``, the contact system), rebuilt each substep before
they are read. Snapshots are taken between runs, when the ball update is committed.

- ``copy_env(src, dst)`` copies one env into another inside the device (one kernel launch,
  no host round trip for the particles), so a planner can branch the real env into clones of
  one batched solver cheaply.
- ``get_state(env)`` returns plain NumPy arrays (active particles only), which
  ``set_state(env, state)`` writes back, into the same or another env, or another solver of
  the same ``max_particles``; ``np.savez`` stores them without pickling.

On the CPU with one thread, a copied or restored env continues bit for bit as the original
would under the same controls (tests/sim/test_snapshot.py).
"""

from collections.abc import Mapping
from typing import Any

import numpy as np
import taichi as ti

STATE_VERSION = 2  # bump when the layout of ``get_state`` changes


@ti.data_oriented
class Snapshots:
    """Mixin of ``Solver``: snapshot and copy of one environment (module docstring)."""

    # Particle fields (E, P, ...): their first n_part[e] rows belong to the state.
    _PARTICLE_FIELDS = ("x", "v", "C", "F", "J", "vol", "mat")
    # Per-env fields (E, ...) that belong to the state (the row e of each), in 2D.
    _ENV_FIELDS_2D = (
        "n_part",
        "dropped",
        "seed",
        "counter",
        "flags",
        "ball_on",
        "ball_fixed",
        "ball_x",
        "ball_v",
        "ball_ang",
        "ball_w",
        "ball_r",
        "ball_m",
        "ball_imp",
        "tube_on",
        "tube_x",
        "tube_vx",
        "tube_ang",
        "tube_w",
        "tube_ax",
        "tube_ctrl",
        "emit_on",
        "emit_pos",
        "emit_ang",
        "emit_vel",
        "emit_travel",
        "ou",
    )
    # In 3D the ball's angle is its orientation quaternion and the tube has (x, z) and two
    # tilts (bodies.py); the rest is the same.
    _ENV_FIELDS_3D = (
        *(
            f
            for f in _ENV_FIELDS_2D
            if f not in ("ball_ang", "tube_x", "tube_vx", "tube_ang", "tube_w", "emit_ang")
        ),
        *("ball_q", "tube_p", "tube_pv", "tube_t", "tube_tw", "emit_dir"),
    )

    @property
    def _ENV_FIELDS(self) -> tuple[str, ...]:
        return self._ENV_FIELDS_2D if self.D == 2 else self._ENV_FIELDS_3D

    # ------------------------------------------------------------------ device-side copy
    def copy_env(self, src: int, dst: int) -> None:
        """Make env ``dst`` an exact copy of env ``src`` (state and parameters).

        Args:
            src: environment to copy.
            dst: environment to overwrite (``dst != src``).
        """
        s, d = self._env(src), self._env(dst)
        if s == d:
            return
        self._k_copy_env(s, d)
        self._params[d] = dict(self._params[s])
        self._seeds[d] = self._seeds[s]
        self._prm_np[d] = self._prm_np[s]
        self._ctrl[d] = self._ctrl[s]
        self._run_T[d] = self._run_T[s]

    @ti.kernel
    def _k_copy_env(self, s: ti.i32, d: ti.i32):
        n = self.n_part[s]
        for name in ti.static(self._PARTICLE_FIELDS):
            f = ti.static(getattr(self, name))
            for i in range(n):
                f[d, i] = f[s, i]
        for k in range(self.prm.shape[1]):
            self.prm[d, k] = self.prm[s, k]
        for name in ti.static(self._ENV_FIELDS):
            f = ti.static(getattr(self, name))
            f[d] = f[s]
        self.n_dead[d] = 0
        self.ball_pending[d] = 0
        self.live[d] = 0

    # ------------------------------------------------------------------ host snapshots
    def get_state(self, env: int) -> dict[str, np.ndarray]:
        """Everything that determines env ``env``'s future, as NumPy arrays.

        Returns:
            ``particle/<name>`` (N, ...) for the N active particles, ``env/<name>`` for the
            per-env fields (ball, tube, emitter, turbulence, flags, counters),
            ``param/<name>`` for the physical parameters (``set_params`` names),
            ``run_time`` (duration of the env's last run, s) and ``version``.
        """
        e = self._env(env)
        n = int(self.n_part[e])
        out: dict[str, np.ndarray] = {"version": np.asarray(STATE_VERSION, dtype=np.int64)}
        for name in self._PARTICLE_FIELDS:
            out[f"particle/{name}"] = getattr(self, name).to_numpy()[e, :n].copy()
        for name in self._ENV_FIELDS:
            out[f"env/{name}"] = np.asarray(getattr(self, name).to_numpy()[e]).copy()
        for name, value in self._params[e].items():
            out[f"param/{name}"] = np.asarray(value)
        out["run_time"] = np.asarray(self._run_T[e], dtype=np.float64)
        return out

    def set_state(self, env: int, state: Mapping[str, Any]) -> None:
        """Overwrite env ``env`` with a ``get_state`` snapshot (of any env of a solver with
        the same compile-time shape).

        Raises:
            ValueError: missing or unknown entries, wrong shapes or dtypes, a foreign version,
                more particles than ``max_particles``, or parameters out of range; nothing
                is written then.
        """
        e = self._env(env)
        st = self._check_state(state)
        params = {
            k[len("param/") :]: _param_value(v) for k, v in st.items() if k.startswith("param/")
        }
        # Parameters are validated (a hand-made state with a bad value is refused) before
        # anything changes.
        checked = self._checked_params(params)
        n = int(st["particle/x"].shape[0])
        for name in self._PARTICLE_FIELDS:
            f = getattr(self, name)
            a = f.to_numpy()
            a[e, :n] = st[f"particle/{name}"]
            f.from_numpy(a)
        for name in self._ENV_FIELDS:
            f = getattr(self, name)
            a = f.to_numpy()
            a[e] = st[f"env/{name}"]
            f.from_numpy(a)
        self.n_dead[e] = 0
        self.ball_pending[e] = 0
        self._params[e] = checked
        self._seeds[e] = np.uint32(st["env/seed"])
        self._encode(e)
        self._dirty = True
        self._ctrl[e] = st["env/tube_ctrl"]
        self._run_T[e] = float(st["run_time"])

    def _check_state(self, state: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if not isinstance(state, Mapping):
            raise TypeError(f"state must be a mapping from get_state, got {type(state).__name__}")
        st = {str(k): np.asarray(v) for k, v in state.items()}
        version = st.get("version")
        if version is None or version.shape != () or int(version) != STATE_VERSION:
            raise ValueError(
                f"state version {None if version is None else version.tolist()!r} is not "
                f"{STATE_VERSION}: not a snapshot of this solver's get_state"
            )
        expected = {f"particle/{n}" for n in self._PARTICLE_FIELDS}
        expected |= {f"env/{n}" for n in self._ENV_FIELDS} | {"run_time", "version"}
        expected |= {f"param/{n}" for n in self.cfg.default_params()}
        missing, unknown = sorted(expected - set(st)), sorted(set(st) - expected)
        if missing or unknown:
            raise ValueError(f"state entries missing {missing}, unknown {unknown}")
        n = st["particle/x"].shape[0] if st["particle/x"].ndim else -1
        if not 0 <= n <= self.P:
            raise ValueError(f"state holds {n} particles; this solver's max_particles={self.P}")
        for name in self._PARTICLE_FIELDS:
            want = (n, *getattr(self, name).to_numpy().shape[2:])
            if st[f"particle/{name}"].shape != want:
                raise ValueError(
                    f"state particle/{name} has shape {st[f'particle/{name}'].shape}, need {want}"
                )
        for name in self._ENV_FIELDS:
            want = getattr(self, name).to_numpy().shape[1:]
            if st[f"env/{name}"].shape != want:
                raise ValueError(
                    f"state env/{name} has shape {st[f'env/{name}'].shape}, need {want}"
                )
        for key, a in st.items():
            if a.dtype.kind not in "biuf" and not key.startswith("param/"):
                raise ValueError(f"state {key} has dtype {a.dtype}; numbers only")
        if int(st["env/n_part"]) != n:
            raise ValueError(f"state env/n_part={int(st['env/n_part'])} but {n} particle rows")
        return st

    def _checked_params(self, params: dict[str, Any]) -> dict[str, Any]:
        from .config import validate_param

        new = dict(self.cfg.default_params())
        for name, value in params.items():
            new[name] = validate_param(self.cfg, name, value, {**new, **params})
        return new


def _param_value(a: np.ndarray) -> Any:
    """A parameter as ``set_params`` takes it, from its stored array."""
    if a.dtype.kind in "US":
        return str(a)
    if a.shape == ():
        return float(a)
    return tuple(float(x) for x in a.reshape(-1))
