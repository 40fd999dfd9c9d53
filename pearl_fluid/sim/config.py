"""Solver configuration, names of materials and boundaries, and per-environment parameters.

``SolverConfig`` fixes everything that shapes the compiled kernels (domain, grid, capacity,
number of environments, boundary kind per side, the CFL maxima that fix ``dt``); its physical
defaults are the BallLift CPU default. The per-environment runtime parameters (``PARAMS``) live
in a Taichi field and can change between runs without recompiling; ``validate_param`` checks
one value against its CFL-safe range and raises a ``ValueError`` naming it.

Nothing here imports Taichi, so the configuration can be built and checked on any machine.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

# Material names -> integer codes stored per particle.
MATERIALS: dict[str, int] = {"water": 0, "jelly": 1}
# Boundary kinds -> integer codes, one per side of the box.
BOUNDARIES: dict[str, int] = {"open": 0, "wall": 1, "sticky": 2, "bounce": 3}
SIDES: tuple[str, ...] = ("left", "right", "bottom", "top")
SIDES_3D: tuple[str, ...] = (*SIDES, "front", "back")  # front: z = 0, back: z = depth


def _ballift_boundary() -> dict[str, str]:
    return {"left": "open", "right": "open", "bottom": "open", "top": "bounce"}


GHOST = 2  # ghost nodes on each side of the domain (index offset of physical node 0)
# Words (4 bytes) of solver memory per particle slot (x D, v D, C D^2, F D^2, J, vol, material
# and the removal list) and per grid node (momentum D, mass), per environment, for D = 2, 3.
WORDS_PER_PARTICLE = {2: 16, 3: 28}
WORDS_PER_NODE = {2: 3, 3: 4}
# A solver whose substeps each touch more than this many grid nodes and particle slots is
# warned about as very slow (~1 s per simulated 0.04 s on one CPU core at ~1e8 per second).
SLOW_WORK_PER_STEP = 1e8
TIME_STEPS = ("fixed", "adaptive")
FUSE_SUBSTEPS = ("auto", "on", "off")


@dataclass
class SolverConfig:
    """Compile-time shape of a solver and the default per-environment physics.

    Attributes:
        domain: (width, height) of the box in m; in 3D (width, height, depth), y up.
        dim: 2 or 3, the number of space dimensions (``len(domain)`` must match). Every
            vector of the API (positions, velocities, gravity, boundaries) has ``dim``
            components; 2D and 3D run the same kernels (stages.py).
        n_grid: grid cells along the longer side; the cell size is ``dx = max(domain) / n_grid``.
        max_particles: particle capacity per environment (a fixed pool, never grows).
        n_envs: number of independent environments simulated in the same kernels.
        gravity: default gravitational acceleration (gx, gy[, gz]) in m/s^2; None = 9.81 down.
        boundary: kind of each side (``left/right/bottom/top``, in 3D also ``front/back``,
            the sides z = 0 and z = depth; sides not given are walls): ``open`` (particles that
            leave are removed and returned to the free pool), ``wall`` (no penetration, slip),
            ``sticky`` (no-slip) or ``bounce`` (the normal velocity is reflected).
        density: rest density of water and jelly in kg/m^3.
        sound_speed: default water sound speed c in m/s (bulk modulus K = density * c^2).
        viscosity: default dynamic viscosity of water in Pa*s.
        jelly_youngs_modulus: default Young's modulus of jelly in Pa.
        jelly_poisson_ratio: default Poisson ratio of jelly (-).
        max_sound_speed: largest sound speed any environment may use, in m/s (fixes ``dt``).
        max_speed: largest material speed the time step is sized for, in m/s (fixes ``dt``).
        max_gravity: largest allowed |gx| and |gy| in m/s^2.
        cfl: Courant number of the combined acoustic + velocity CFL limit (-).
        time_step: ``"fixed"`` (default): every substep is ``dt``, sized for the compiled
            maxima. ``"adaptive"``: at the start of each ``run`` every environment sizes its
            own substep from its own wave speed and a bound on its present material speed
            (``Solver.step_bounds``), never smaller than ``dt``; environments of one batch
            then take different numbers of substeps per run.
        fuse_substeps: ``"auto"`` (default): on a CPU backend with one thread a run's substeps
            go into one kernel launch (``Solver.run_fused``), otherwise one launch each;
            ``"on"`` / ``"off"`` force either. Results are the same bit for bit.
        particles_per_cell: particles per cell along each axis when seeding and emitting.
        ball_in_box: the ball stays in the box on every side, open ones included (they are
            walls for the ball, slip; open to the water only). False (default, the seed's
            box): an open side lets the ball out as it lets the water out; a ball that has
            left stays where it crossed, at rest, and ``ball_outside`` says which have.
        tube_length: length of the kinematic nozzle in m.
        tube_wall: wall thickness of the nozzle in m (its width is outlet + 2 walls).
        jet_speed, outlet_width, turbulence_amplitude, turbulence_time_scale,
        tangential_coupling, tube_max_accel, tube_max_alpha, tube_max_speed, tube_max_omega,
        tube_x_limits, tube_z_limits, tube_angle_limit: defaults of the per-environment
            parameters of the same name (see ``PARAMS``); ``None`` limits mean 15 % to 85 % of
            the width (depth); ``tube_z_limits`` exists in 3D only.
        arch: the backend this solver expects: ``"auto"`` (default) takes whichever Taichi
            runs, ``"cpu"`` or ``"cuda"`` must be the running one (``Solver`` raises
            otherwise; ``init_taichi`` chooses it). ``validate``'s memory estimate assumes the CPU
            unless ``"cuda"``.
        seed: base seed; environment e gets turbulence seed ``seed + e`` unless set.
    """

    domain: tuple[float, ...] = (1.0, 1.0)
    n_grid: int = 48
    max_particles: int = 4096
    n_envs: int = 1
    gravity: tuple[float, ...] | None = None
    boundary: Mapping[str, str] = field(default_factory=_ballift_boundary)
    density: float = 1000.0
    sound_speed: float = 15.0
    viscosity: float = 1.0e-3
    jelly_youngs_modulus: float = 5.0e4
    jelly_poisson_ratio: float = 0.3
    max_sound_speed: float = 20.0
    max_speed: float = 8.0
    max_gravity: float = 30.0
    cfl: float = 0.5
    time_step: str = "fixed"
    fuse_substeps: str = "auto"
    particles_per_cell: int = 2
    ball_in_box: bool = False
    tube_length: float = 0.12
    tube_wall: float = 0.01
    jet_speed: float = 3.0
    outlet_width: float = 0.04
    turbulence_amplitude: float = 0.1
    turbulence_time_scale: float = 0.1
    tangential_coupling: float = 0.5
    tube_max_accel: float = 20.0
    tube_max_alpha: float = 60.0
    tube_max_speed: float = 1.5
    tube_max_omega: float = 4.0
    tube_x_limits: tuple[float, float] | None = None
    tube_z_limits: tuple[float, float] | None = None
    tube_angle_limit: float = 0.5
    arch: str = "auto"
    seed: int = 0
    dim: int = 2

    # ---- derived quantities -------------------------------------------------------------
    @property
    def dx(self) -> float:
        """Grid cell size in m."""
        return max(self.domain) / self.n_grid

    @property
    def cells(self) -> tuple[int, ...]:
        """Number of cells (nx, ny[, nz]) covering the domain."""
        return tuple(max(1, round(d / self.dx)) for d in self.domain)

    @property
    def sides(self) -> tuple[str, ...]:
        """The box's sides: ``SIDES`` in 2D, ``SIDES_3D`` in 3D."""
        return SIDES_3D if self.dim == 3 else SIDES

    @property
    def spacing(self) -> float:
        """Particle spacing in m (``dx / particles_per_cell``); a particle's rest area (volume)
        is spacing^2 (spacing^3 in 3D)."""
        return self.dx / self.particles_per_cell

    @property
    def dt(self) -> float:
        """Fixed substep in s: ``cfl * dx / (max_sound_speed + max_speed)``.

        The acoustic and velocity CFL limits combined: no signal (sound or material) crosses
        more than ``cfl`` cells in one substep.
        """
        return self.cfl * self.dx / (self.max_sound_speed + self.max_speed)

    @property
    def grid_nodes(self) -> int:
        """Grid nodes per environment, ghosts included."""
        return math.prod(n + 2 * GHOST + 1 for n in self.cells)

    def memory_bytes(self) -> int:
        """Memory of the solver's particle and grid fields in bytes (what dominates)."""
        d = self.dim if self.dim in WORDS_PER_NODE else 2
        words = self.max_particles * WORDS_PER_PARTICLE[d] + self.grid_nodes * WORDS_PER_NODE[d]
        return 4 * self.n_envs * words

    def _check_resources(self) -> None:
        """Refuse a solver that cannot fit this machine's memory, warn about a very slow one."""
        need = self.memory_bytes()
        avail = available_memory()
        if self.arch != "cuda" and avail is not None and need > 0.8 * avail:
            raise ValueError(
                f"max_particles={self.max_particles}, n_grid={self.n_grid} and n_envs="
                f"{self.n_envs} need about {need / 2**30:.1f} GiB of solver fields, more than "
                f"80 % of this machine's available memory ({avail / 2**30:.1f} GiB); lower "
                "max_particles, n_grid or the number of environments"
            )
        substeps = 0.04 / self.dt
        work = self.n_envs * (self.max_particles + self.grid_nodes) * substeps
        if self.arch != "cuda" and work > SLOW_WORK_PER_STEP:
            warnings.warn(
                f"n_grid={self.n_grid}, max_particles={self.max_particles}, n_envs={self.n_envs}:"
                f" {substeps:.0f} substeps per 0.04 s, each over up to "
                f"{self.n_envs * (self.max_particles + self.grid_nodes):.3g} particles and grid "
                f"nodes: about {work:.2g} per 0.04 s control step, which takes seconds on a CPU",
                stacklevel=3,
            )

    @property
    def max_viscosity(self) -> float:
        """Explicit-diffusion limit on viscosity in Pa*s: nu dt / dx^2 <= 1 / (2 D)."""
        if self.dim == 3:
            return self.density * self.dx**2 / (6.0 * self.dt)
        return 0.25 * self.density * self.dx**2 / self.dt

    def validate(self) -> None:
        """Raise ``ValueError``/``TypeError`` naming the first bad field and its allowed range."""
        _int(self.dim, "dim", 2, 3)
        _vector(self.domain, "domain", self.dim, positive=True)
        if self.gravity is not None:
            _vector(self.gravity, "gravity", self.dim)
        _int(self.n_grid, "n_grid", 8, 4096)
        _int(self.max_particles, "max_particles", 1, 1 << 26)
        _int(self.n_envs, "n_envs", 1, 1 << 16)
        _int(self.particles_per_cell, "particles_per_cell", 1, 4)
        if not isinstance(self.boundary, Mapping):
            raise TypeError("boundary must be a mapping of side -> kind")
        for side in self.boundary:
            if side not in self.sides:
                raise ValueError(f"boundary side {side!r} unknown; allowed {list(self.sides)}")
        for side in self.sides:
            kind = self.boundary.get(side, "wall")
            if kind not in BOUNDARIES:
                raise ValueError(
                    f"boundary[{side!r}] = {kind!r} unknown; allowed {list(BOUNDARIES)}"
                )
        for name, lo, hi in (
            ("density", 1.0, 1e5),
            ("max_sound_speed", 0.1, 1e4),
            ("max_speed", 0.01, 1e4),
            ("max_gravity", 0.0, 1e4),
            ("cfl", 1e-3, 1.0),
            ("tube_length", 1e-6, math.inf),
            ("tube_wall", 1e-6, math.inf),
        ):
            _real(getattr(self, name), name, lo, hi)
        if self.tube_length >= self.domain[1]:
            raise ValueError(
                f"tube_length={self.tube_length} must be in (0, domain height={self.domain[1]})"
            )
        if self.time_step not in TIME_STEPS:
            raise ValueError(f"time_step={self.time_step!r} unknown; allowed {list(TIME_STEPS)}")
        if self.fuse_substeps not in FUSE_SUBSTEPS:
            raise ValueError(
                f"fuse_substeps={self.fuse_substeps!r} unknown; allowed {list(FUSE_SUBSTEPS)}"
            )
        if not isinstance(self.ball_in_box, bool):
            raise TypeError(f"ball_in_box must be a bool, got {type(self.ball_in_box).__name__}")
        if self.arch not in ("auto", "cpu", "cuda"):
            raise ValueError(f"arch={self.arch!r} unknown; allowed 'auto', 'cpu', 'cuda'")
        _int(self.seed, "seed", 0, 2**31 - 1)
        defaults = self.default_params()
        for name, value in defaults.items():
            validate_param(self, name, value, defaults)
        self._check_resources()

    def boundary_codes(self) -> tuple[int, ...]:
        """Integer boundary codes for (left, right, bottom, top[, front, back]); missing sides
        are walls."""
        return tuple(BOUNDARIES[self.boundary.get(s, "wall")] for s in self.sides)

    def default_params(self) -> dict[str, Any]:
        """The per-environment parameters every environment starts with."""
        xl = self.tube_x_limits
        if xl is None:
            xl = (0.15 * self.domain[0], 0.85 * self.domain[0])
        g = self.gravity
        if g is None:
            g = (0.0, -9.81, 0.0)[: self.dim]
        out = {
            "gravity": tuple(float(c) for c in g),
            "sound_speed": float(self.sound_speed),
            "viscosity": float(self.viscosity),
            "jelly_youngs_modulus": float(self.jelly_youngs_modulus),
            "jelly_poisson_ratio": float(self.jelly_poisson_ratio),
            "emit_material": "water",
            "jet_speed": float(self.jet_speed),
            "outlet_width": float(self.outlet_width),
            "turbulence_amplitude": float(self.turbulence_amplitude),
            "turbulence_time_scale": float(self.turbulence_time_scale),
            "tangential_coupling": float(self.tangential_coupling),
            "tube_max_accel": float(self.tube_max_accel),
            "tube_max_alpha": float(self.tube_max_alpha),
            "tube_max_speed": float(self.tube_max_speed),
            "tube_max_omega": float(self.tube_max_omega),
            "tube_x_limits": (float(xl[0]), float(xl[1])),
            "tube_angle_limit": float(self.tube_angle_limit),
            "ball_floor": 0.0,  # no net: the ball's floor is the box's bottom side
        }
        if self.dim == 3:
            zl = self.tube_z_limits
            if zl is None:
                zl = (0.15 * self.domain[2], 0.85 * self.domain[2])
            out["tube_z_limits"] = (float(zl[0]), float(zl[1]))
        return out


# Per-environment runtime parameters: name -> unit (documentation and error messages).
PARAMS: dict[str, str] = {
    "gravity": "(gx, gy[, gz]) m/s^2",
    "sound_speed": "m/s",
    "viscosity": "Pa*s",
    "jelly_youngs_modulus": "Pa",
    "jelly_poisson_ratio": "-",
    "emit_material": "name",
    "jet_speed": "m/s",
    "outlet_width": "m",
    "turbulence_amplitude": "-",
    "turbulence_time_scale": "s",
    "tangential_coupling": "-",
    "tube_max_accel": "m/s^2",
    "tube_max_alpha": "rad/s^2",
    "tube_max_speed": "m/s",
    "tube_max_omega": "rad/s",
    "tube_x_limits": "(xmin, xmax) m",
    "tube_z_limits": "(zmin, zmax) m, 3D only",
    "tube_angle_limit": "rad",
    "ball_floor": "m",
}


def jelly_wave_speed(density: float, youngs: float, poisson: float) -> float:
    """P-wave speed of the jelly in m/s: sqrt((lambda + 2 mu) / rho), plane strain."""
    mu, lam = lame(youngs, poisson)
    return math.sqrt((lam + 2.0 * mu) / density)


def lame(youngs: float, poisson: float) -> tuple[float, float]:
    """Lame parameters (mu, lambda) in Pa from Young's modulus (Pa) and Poisson ratio (-)."""
    mu = youngs / (2.0 * (1.0 + poisson))
    lam = youngs * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson))
    return mu, lam


def validate_param(cfg: SolverConfig, name: str, value: Any, current: Mapping[str, Any]) -> Any:
    """Check one per-environment parameter and return it normalised (floats, tuples).

    Args:
        cfg: the solver configuration (its maxima bound the CFL-safe ranges).
        name: parameter name, one of ``PARAMS``.
        value: the proposed value.
        current: the environment's other parameters (for joint limits such as the jelly wave
            speed, which depends on both Young's modulus and Poisson ratio).

    Returns:
        The value as stored (float, tuple of floats, or material name).

    Raises:
        ValueError: unknown name or a value outside its allowed range (the message names both).
        TypeError: a value of the wrong type.
    """
    if name not in PARAMS:
        raise ValueError(f"unknown solver parameter {name!r}; allowed {sorted(PARAMS)}")
    if name == "gravity":
        g = _vector(value, "gravity", cfg.dim)
        for comp in g:
            if abs(comp) > cfg.max_gravity:
                raise ValueError(
                    f"gravity={g} out of range: each component in "
                    f"[-{cfg.max_gravity}, {cfg.max_gravity}] m/s^2 (max_gravity)"
                )
        return g
    if name == "emit_material":
        if value not in MATERIALS:
            raise ValueError(f"emit_material={value!r} unknown; allowed {list(MATERIALS)}")
        return value
    if name in ("tube_x_limits", "tube_z_limits"):
        axis = 0 if name == "tube_x_limits" else 2
        if axis >= cfg.dim:
            raise ValueError(f"{name} exists in 3D only (dim={cfg.dim})")
        lo, hi = _pair(value, name)
        c = "xz"[axis // 2]
        if not 0.0 <= lo <= hi <= cfg.domain[axis]:
            raise ValueError(
                f"{name}={(lo, hi)} must satisfy 0 <= {c}min <= {c}max <= {cfg.domain[axis]} m"
            )
        return (lo, hi)
    spacing = cfg.spacing
    ranges: dict[str, tuple[float, float]] = {
        "sound_speed": (0.1, cfg.max_sound_speed),
        "viscosity": (0.0, cfg.max_viscosity),
        "jelly_youngs_modulus": (1e-6, math.inf),
        "jelly_poisson_ratio": (0.0, 0.45),
        "jet_speed": (0.0, cfg.max_speed),
        "outlet_width": (spacing, 0.5 * cfg.domain[0]),
        "turbulence_amplitude": (0.0, 1.0),
        "turbulence_time_scale": (1e-6, 1e3),
        "tangential_coupling": (0.0, 1.0),
        "tube_max_accel": (0.0, 1e4),
        "tube_max_alpha": (0.0, 1e5),
        "tube_max_speed": (0.0, 0.5 * cfg.max_speed),
        "tube_max_omega": (0.0, 0.5 * cfg.max_speed / cfg.tube_length),
        "tube_angle_limit": (0.0, 1.4),
        "ball_floor": (0.0, 0.5 * cfg.domain[1]),
    }
    lo, hi = ranges[name]
    v = _real(value, name, lo, hi)
    if name in ("jelly_youngs_modulus", "jelly_poisson_ratio"):
        youngs = v if name == "jelly_youngs_modulus" else float(current["jelly_youngs_modulus"])
        nu = v if name == "jelly_poisson_ratio" else float(current["jelly_poisson_ratio"])
        c = jelly_wave_speed(cfg.density, youngs, nu)
        if c > cfg.max_sound_speed:
            mu, lam = lame(1.0, nu)
            e_max = cfg.density * cfg.max_sound_speed**2 / (lam + 2 * mu)
            raise ValueError(
                f"{name}={v}: jelly wave speed {c:.3g} m/s exceeds max_sound_speed="
                f"{cfg.max_sound_speed} m/s; with poisson ratio {nu} jelly_youngs_modulus must "
                f"be in (0, {e_max:.6g}] Pa"
            )
    return v


def _real(value: Any, name: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np

            if isinstance(value, np.generic) and np.isreal(value):
                value = float(value)
            else:
                raise TypeError
        except TypeError:
            raise TypeError(f"{name} must be a real number, got {type(value).__name__}") from None
    v = float(value)
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{name}={value} out of range; allowed [{lo:.6g}, {hi:.6g}]")
    return v


def _int(value: Any, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            import numpy as np

            if isinstance(value, np.integer):
                value = int(value)
            else:
                raise TypeError
        except TypeError:
            raise TypeError(f"{name} must be an int, got {type(value).__name__}") from None
    if not lo <= value <= hi:
        raise ValueError(f"{name}={value} out of range; allowed [{lo}, {hi}]")
    return int(value)


def _vector(value: Any, name: str, n: int, positive: bool = False) -> tuple[float, ...]:
    try:
        comps = tuple(value)
    except TypeError:
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if len(comps) != n:
        raise ValueError(f"{name} must have {n} components (dim={n}), got {value!r}")
    lo = 1e-9 if positive else -math.inf
    return tuple(_real(c, name, lo, math.inf) for c in comps)


def _pair(value: Any, name: str, positive: bool = False) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair of numbers, got {value!r}") from None
    lo = 1e-9 if positive else -math.inf
    out = (_real(a, name, lo, math.inf), _real(b, name, lo, math.inf))
    return out


def available_memory() -> int | None:
    """This machine's available memory in bytes (Linux ``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None
