"""3D tank scene: hydrostatics of a still tank and Archimedes' principle on spheres, in one batch.

The 3D counterpart of ``scene_tank`` on one solver (``SolverConfig(dim=3)``, a closed wall
box): env 0 is a still tank, the next envs hold a free sphere each (density ratios
``ratios``), the last ones a fixed sphere (submersions ``fixed_submersion``). A 3D solver
costs tens of seconds to compile and little to run, so every scene of one grid shares one
solver. The flows of the 3D validation (column collapse, jets, collision) are in
``scene_3d_flow``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .metrics import (
    binned_profile,
    equilibrium_depth_fraction,
    pressure_from_j,
    submerged_fraction,
    top_surface_level,
    water_level,
)
from .reference import RHO_WATER
from .scenes import WALLS_3D, cpu_solver


@dataclass
class Tank3D:
    """A still 3D tank (env 0), free spheres and fixed spheres after settling.

    Attributes:
        depth: initial water depth H0, m.
        bulk_modulus: K = rho0 c^2, Pa.
        g: gravity, m/s^2.
        y: (B,) centres of the horizontal layers of the pressure profile, m.
        p: (B,) time-averaged mean EOS pressure in each layer of the still tank, Pa.
        level: free-surface height of the still tank from volume * J over the floor area, m.
        level_geometric: mean height of the topmost particle of each column plus half a
            spacing, m.
        mean_j: time-averaged mean J of the still tank (-).
        ratios: (M,) density ratios of the free spheres.
        fractions: (M,) time-averaged submerged volume fractions (spherical cap below the
            level measured clear of the sphere).
        ball_speed: (M,) mean |velocity| of each free sphere over the averaging window, m/s.
        fixed_submersion: (Q,) depths of the fixed spheres' lowest points below the surface,
            in diameters.
        fixed_force: (Q,) their time-averaged vertical fluid force over rho g V_sub (V_sub
            from the measured level) (-).
        fixed_side_force: (Q,) the horizontal fluid force's magnitude over rho g V_sub (-).
        mass_change: (E,) relative change of each env's total water mass over the run (-).
        history: (S, 1 + M) time and the free spheres' centre heights over the run, s and m.
        release_y: (M,) the free spheres' starting (Archimedes) centre heights, m.
        radius: sphere radius, m.
        dx: cell size, m.
        n_particles: particles of the still tank.
        seconds: wall time of the run (compilation included), s.
    """

    depth: float
    bulk_modulus: float
    g: float
    y: np.ndarray
    p: np.ndarray
    level: float
    level_geometric: float
    mean_j: float
    ratios: np.ndarray
    fractions: np.ndarray
    ball_speed: np.ndarray
    fixed_submersion: np.ndarray
    fixed_force: np.ndarray
    fixed_side_force: np.ndarray
    mass_change: np.ndarray
    history: np.ndarray
    release_y: np.ndarray
    radius: float
    dx: float
    n_particles: int
    seconds: float


def run_tank_3d(
    cells_per_radius: int = 3,
    ratios: tuple[float, ...] = (0.3, 0.5, 0.7),
    fixed_submersion: tuple[float, ...] | None = None,
    radius: float = 0.025,
    sound_speed: float = 10.0,
    viscosity: float = 1.0e-3,
    settle: float = 0.8,
    average: float = 0.4,
    samples: int = 16,
    ramp: float = 0.3,
    g: float = 9.81,
    clearance_cells: int = 3,
    cover_cells: int = 2,
) -> Tank3D:
    """Hydrostatics (env 0) and Archimedes (the other envs: spheres) in one 3D wall box.

    The box is square, 2R + 6 dx on a side (the sphere clears each wall by 3 cells), filled to
    H0 = 2R + 4 dx, so a fully submerged sphere at mid-depth has 2 dx of water above and below
    (``clearance_cells``, ``cover_cells``).
    The free spheres start at rest at their Archimedes depth with the water placed around
    them (``_fill_around_sphere``); the fixed ones sit with their lowest point
    ``fixed_submersion * 2R`` below the surface (0.5 = half submerged). As in 2D
    (``scene_tank``), gravity is ramped from 0 to g over ``ramp`` s so the tank's acoustic
    mode (period 4 H / c) is not rung; the measurements are averaged over ``samples``
    snapshots in the ``average`` s after ``settle``. c = 10 m/s ~ 11 sqrt(g H): the compression
    rho g H / K is ~0.8 %. Nothing moves faster than a few cm/s, so the time step is sized for
    1 m/s (``max_speed``).

    Args:
        cells_per_radius: grid cells across the sphere radius R.
        ratios: free spheres' density over water density, each in (0, 1).
        fixed_submersion: fixed spheres' lowest points below the surface, in diameters;
            None = half submerged, and fully submerged at mid-depth.
        radius: sphere radius R, m.
        sound_speed: water sound speed c, m/s.
        viscosity: water dynamic viscosity, Pa*s.
        settle: simulated time before measuring, s.
        average: simulated time over which the measurements are averaged, s.
        samples: snapshots in the averaging window.
        ramp: time over which gravity is ramped from 0 to g, s (< settle).
        g: gravity, m/s^2.
        clearance_cells: cells between the sphere and each side wall.
        cover_cells: cells of water above and below a fully submerged sphere at mid-depth.

    Returns:
        The measured tank.
    """
    if not 0.0 <= ramp < settle:
        raise ValueError(f"ramp={ramp} must be in [0, settle={settle}) s")
    start = time.perf_counter()
    dx = radius / cells_per_radius
    if fixed_submersion is None:
        fixed_submersion = (0.5, 1.0 + cover_cells * dx / (2.0 * radius))
    side = 2.0 * radius + 2 * clearance_cells * dx  # floor square, m
    depth = 2.0 * radius + 2 * cover_cells * dx
    n_height = round(depth / dx) + math.ceil(1.5 * cells_per_radius)  # room for a top above
    height = n_height * dx
    n_free = len(ratios)
    n_envs = 1 + n_free + len(fixed_submersion)
    solver = cpu_solver(
        dim=3,
        domain=(side, height, side),
        n_grid=n_height,  # cells along the longest side (y)
        max_particles=int(1.05 * side * side * depth / (0.5 * dx) ** 3) + 64,
        n_envs=n_envs,
        boundary=WALLS_3D,
        gravity=(0.0, -g, 0.0),
        sound_speed=sound_speed,
        max_sound_speed=sound_speed,
        viscosity=viscosity,
        max_speed=1.0,
        tube_length=0.5 * height,
    )
    s = solver.spacing
    solver.add_fluid_box((0.0, 0.0, 0.0), (side, depth, side), env=0)
    n_still = int(solver.particle_counts()[0])
    centre = 0.5 * side
    # centre = surface + R - submerged depth (the depth fraction h / 2R of Archimedes)
    free_y = [depth + radius - 2.0 * radius * equilibrium_depth_fraction(r, 3) for r in ratios]
    fixed_y = [depth + radius - 2.0 * radius * f for f in fixed_submersion]
    for k, yb in enumerate(free_y + fixed_y, start=1):
        _fill_around_sphere(solver, k, side, depth, (centre, yb, centre), radius)
        density = ratios[k - 1] * RHO_WATER if k <= n_free else RHO_WATER
        solver.add_ball((centre, yb, centre), radius, density, env=k)
        solver.set_ball_fixed(k, k > n_free)
    mass0 = np.array([solver.particles(e)["mass"].sum() for e in range(n_envs)])
    K = RHO_WATER * sound_speed**2
    history = []

    def advance(duration: float) -> None:
        solver.run(duration)
        history.append((solver.time, *solver.balls()["pos"][1 : 1 + n_free, 1]))

    n_ramp = 15
    for i in range(n_ramp if ramp > 0 else 0):
        for e in range(n_envs):
            solver.set_params(e, gravity=(0.0, -g * (i + 0.5) / n_ramp, 0.0))
        advance(ramp / n_ramp)
    for e in range(n_envs):
        solver.set_params(e, gravity=(0.0, -g, 0.0))
    n_settle = max(1, round((settle - ramp) / 0.05))
    for _ in range(n_settle):
        advance((settle - ramp) / n_settle)
    # the level of a sphere's env, clear of it: the floor minus a lattice-aligned square
    # (whole particle columns) one cell wider than the sphere on each side
    half = (math.ceil(radius / s) + 2) * s
    clear_area = side * side - (2.0 * half) ** 2
    n_bins = max(4, round(depth / dx) // 2)
    profiles, levels, geo, js, fracs, speeds, forces, sides = [], [], [], [], [], [], [], []
    for _ in range(samples):
        advance(average / samples)
        still = solver.particles(0)
        x, J, vol = still["x"], still["J"], still["mass"] / RHO_WATER
        level = water_level(x[:, [0, 2]], J, vol, (0.0, 0.0), (side, side), 0.0)
        levels.append(level)
        js.append(float(J.mean()))
        geo.append(top_surface_level(x[:, [0, 2]], x[:, 1], s))
        # layers from the floor to one cell below the surface (the surface layer is partly
        # empty and its J is capped at 1 by the solver's no-tension rule)
        centres, p = binned_profile(x[:, 1], pressure_from_j(J, K), 0.0, level - dx, n_bins)
        profiles.append(p)
        balls = solver.balls()
        row_f, row_v, row_fy, row_fs = [], [], [], []
        for k in range(1, n_envs):
            pk = solver.particles(k)
            xk, Jk, vk = pk["x"][:, [0, 2]], pk["J"], pk["mass"] / RHO_WATER
            cx, cy, cz = balls["pos"][k]
            total = water_level(xk, Jk, vk, (0.0, 0.0), (side, side), 0.0) * side * side
            near = water_level(xk, Jk, vk, (cx - half, cz - half), (cx + half, cz + half), 0.0)
            lev = (total - near * (2.0 * half) ** 2) / clear_area
            frac = submerged_fraction(cy, radius, lev, dim=3)
            if k <= n_free:
                row_f.append(frac)
                row_v.append(float(np.linalg.norm(balls["vel"][k])))
            else:
                archimedes = RHO_WATER * g * 4.0 / 3.0 * math.pi * radius**3 * frac
                f = balls["force"][k]
                row_fy.append(f[1] / archimedes)
                row_fs.append(math.hypot(f[0], f[2]) / archimedes)
        fracs.append(row_f)
        speeds.append(row_v)
        forces.append(row_fy)
        sides.append(row_fs)
    if solver.nonfinite().any() or solver.fault_flags().any():
        raise RuntimeError(f"3D tank flagged: {solver.fault_flags()}")
    mass1 = np.array([solver.particles(e)["mass"].sum() for e in range(n_envs)])
    return Tank3D(
        depth=depth,
        bulk_modulus=K,
        g=g,
        y=centres,
        p=np.nanmean(np.array(profiles), axis=0),
        level=float(np.mean(levels)),
        level_geometric=float(np.mean(geo)),
        mean_j=float(np.mean(js)),
        ratios=np.array(ratios),
        fractions=np.mean(np.array(fracs), axis=0).reshape(-1),
        ball_speed=np.mean(np.array(speeds), axis=0).reshape(-1),
        fixed_submersion=np.array(fixed_submersion),
        fixed_force=np.mean(np.array(forces), axis=0).reshape(-1),
        fixed_side_force=np.mean(np.array(sides), axis=0).reshape(-1),
        mass_change=mass1 / mass0 - 1.0,
        history=np.array(history).reshape(len(history), 1 + n_free),
        release_y=np.array(free_y),
        radius=radius,
        dx=dx,
        n_particles=n_still,
        seconds=time.perf_counter() - start,
    )


def _fill_around_sphere(
    solver,
    env: int,
    side: float,
    depth: float,
    centre: tuple[float, float, float],
    radius: float,
) -> None:
    """Fill the tank [0, side]^2 x [0, depth] with water everywhere outside a sphere.

    Square columns one particle spacing wide cross the sphere's footprint, each filled below
    and above the sphere (the chord through the column's centre), so the water starts at
    rest around the sphere with no gap to fill (scene_tank's ``_fill_around_disc`` in 3D);
    four blocks fill the floor around the footprint. The footprint square is placed on the
    lattice of the blocks, so every column boundary is one of theirs.
    """
    s = solver.spacing
    xb, yb, zb = centre
    n_cols = 2 * math.ceil(radius / s)
    lo = (round(xb / s) - n_cols // 2) * s  # lattice-aligned lower corner (x and z), m
    hi = lo + n_cols * s
    blocks = (
        ((0.0, 0.0, 0.0), (lo, depth, side)),
        ((hi, 0.0, 0.0), (side, depth, side)),
        ((lo, 0.0, 0.0), (hi, depth, lo)),
        ((lo, 0.0, hi), (hi, depth, side)),
    )
    for a, b in blocks:
        solver.add_fluid_box(a, b, env=env)
    for i in range(n_cols):
        x0 = lo + i * s
        for k in range(n_cols):
            z0 = lo + k * s
            rho2 = (x0 + 0.5 * s - xb) ** 2 + (z0 + 0.5 * s - zb) ** 2
            chord = math.sqrt(max(radius**2 - rho2, 0.0))
            below, above = min(yb - chord, depth), yb + chord
            if chord == 0.0:  # the column misses the sphere: one full column
                solver.add_fluid_box((x0, 0.0, z0), (x0 + s, depth, z0 + s), env=env)
                continue
            if below > 0.5 * s:
                solver.add_fluid_box((x0, 0.0, z0), (x0 + s, below, z0 + s), env=env)
            if depth - above > 0.5 * s:
                solver.add_fluid_box((x0, above, z0), (x0 + s, depth, z0 + s), env=env)
