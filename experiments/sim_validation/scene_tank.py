"""Tank scene: hydrostatics of a still tank and Archimedes' principle on balls, in one batch."""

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
    water_level,
)
from .reference import RHO_WATER
from .scenes import WALLS, cpu_solver


@dataclass
class Tank:
    """A still tank (env 0) and floating balls (envs 1..) after settling.

    Attributes:
        depth: initial water depth H0, m.
        bulk_modulus: K = rho0 c^2, Pa.
        g: gravity, m/s^2.
        y: (B,) centres of the horizontal layers of the pressure profile, m.
        p: (B,) time-averaged mean EOS pressure in each layer, Pa.
        level: free-surface height of the still tank from area * J, m.
        level_geometric: mean height of the topmost particle of each column plus half a
            spacing (the surface as the particle positions show it), m.
        mean_j: time-averaged mean J of the still tank (-).
        ratios: (M,) density ratios of the floating balls.
        fractions: (M,) time-averaged submerged area fractions.
        release_y: (M,) the floating balls' starting (Archimedes) centre heights, m.
        fixed_centres: (Q,) centre heights of the fixed balls, m.
        fixed_force: (Q,) their time-averaged vertical fluid force over Archimedes' rho g A_sub
            (A_sub from the measured level) (-).
        ball_speed: (M,) mean |velocity| of each ball over the averaging window, m/s.
        radius: ball radius, m.
        dx: cell size, m.
        seconds: wall time of the run (excluding compilation), s.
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
    release_y: np.ndarray
    fixed_centres: np.ndarray
    fixed_force: np.ndarray
    ball_speed: np.ndarray
    radius: float
    dx: float
    seconds: float


def run_tank(
    cells_per_depth: int = 16,
    ratios: tuple[float, ...] = (0.3, 0.5, 0.7),
    fixed_submersion: tuple[float, ...] = (0.5, 1.5),
    depth: float = 0.1,
    width: float = 0.25,
    radius: float = 0.025,
    sound_speed: float = 10.0,
    viscosity: float = 1.0e-3,
    settle: float = 1.0,
    average: float = 0.5,
    samples: int = 20,
    ramp: float = 0.3,
    g: float = 9.81,
) -> Tank:
    """Hydrostatics (env 0: a still tank) and Archimedes (the other envs: balls) at once.

    Every env is a wall box width x 2 depth filled to ``depth``. Envs 1..M hold a free ball
    of radius ``radius`` and density ``ratios[k-1] * rho0``, started at rest at its Archimedes
    depth (water fills the tank around the disc: ``_fill_around_disc``). Envs
    M+1.. hold a fixed ball whose lowest point is ``fixed_submersion * 2 radius`` below the
    surface (0.5 = half submerged, > 1 = fully); its measured force is compared with
    Archimedes' rho g A_sub directly, which isolates the coupling from the ball dynamics.

    The water starts uncompressed (J = 1), so switching gravity on at once would ring the
    tank's acoustic mode (period 4 H / c = 40 ms) with the full hydrostatic amplitude, which
    hardly decays; gravity is therefore ramped up linearly over the first ``ramp`` s (a
    quasi-static load, changed through ``set_params`` between runs). After ``settle`` s the
    pressure profile, level and submerged fractions are averaged over ``samples`` snapshots
    spread over ``average`` s, at a spacing that is not a multiple of that period.
    c = 10 m/s = 10 sqrt(g H): the compression rho g H / K is 1 %.

    Args:
        cells_per_depth: grid cells across the depth (the grid has that times width/depth
            cells along x).
        ratios: ball density over water density, each in (0, 1).
        fixed_submersion: depths of the fixed balls' lowest points below the surface, in
            units of the diameter.
        depth: initial water depth H0, m.
        width: tank width, m.
        radius: ball radius, m.
        sound_speed: water sound speed c, m/s.
        viscosity: water dynamic viscosity, Pa*s.
        settle: simulated time before measuring, s.
        average: simulated time over which the measurements are averaged, s.
        samples: snapshots in the averaging window.
        ramp: time over which gravity is ramped from 0 to g, s (< settle).
        g: gravity, m/s^2.

    Returns:
        The measured tank.
    """
    n_free = len(ratios)
    n_envs = 1 + n_free + len(fixed_submersion)
    dx = depth / cells_per_depth
    solver = cpu_solver(
        domain=(width, 2.0 * depth),
        n_grid=round(max(width, 2.0 * depth) / dx),  # cells along the longer side
        max_particles=int(1.2 * width * depth / (0.25 * dx * dx)) + 64,
        n_envs=n_envs,
        boundary=WALLS,
        gravity=(0.0, -g),
        sound_speed=sound_speed,
        max_sound_speed=sound_speed,
        viscosity=viscosity,
        max_speed=2.0,
    )
    solver.add_fluid_rect((0.0, 0.0), (width, depth), env=0)
    xb = 0.5 * width
    # centre = surface + R - submerged depth (the depth fraction h / 2R of Archimedes)
    release = [depth + radius - 2.0 * radius * equilibrium_depth_fraction(r) for r in ratios]
    fixed_centres = [depth + radius - 2.0 * radius * f for f in fixed_submersion]
    for k, yb in enumerate(release + fixed_centres, start=1):
        _fill_around_disc(solver, k, width, depth, (xb, yb), radius)
        if k <= n_free:
            solver.add_ball((xb, yb), radius, ratios[k - 1] * RHO_WATER, env=k)
        else:
            solver.add_ball((xb, yb), radius, RHO_WATER, env=k)
            solver.set_ball_fixed(k, True)
    area, K = solver.spacing**2, RHO_WATER * sound_speed**2
    start = time.perf_counter()
    if not 0.0 <= ramp < settle:
        raise ValueError(f"ramp={ramp} must be in [0, settle={settle}) s")
    n_ramp = 15
    for i in range(n_ramp if ramp > 0 else 0):
        for e in range(n_envs):
            solver.set_params(e, gravity=(0.0, -g * (i + 0.5) / n_ramp))
        solver.run(ramp / n_ramp)
    for e in range(n_envs):
        solver.set_params(e, gravity=(0.0, -g))
    solver.run(settle - ramp)
    n_bins = max(4, cells_per_depth // 2)
    profiles, levels, geo, js, fracs, speeds, fixed = [], [], [], [], [], [], []
    for _ in range(samples):
        solver.run(average / samples)
        still = solver.particles(0)
        x, y, J = still["x"][:, 0], still["x"][:, 1], still["J"]
        level = water_level(x, J, area, 0.0, width, 0.0)
        levels.append(level)
        js.append(float(J.mean()))
        geo.append(_geometric_level(x, y, solver.spacing))
        # layers from the floor to one cell below the surface (the surface layer is partly
        # empty and its J is capped at 1 by the solver's no-tension rule)
        centres, p = binned_profile(y, pressure_from_j(J, K), 0.0, level - dx, n_bins)
        profiles.append(p)
        balls = solver.balls()
        row_f, row_v, row_fix = [], [], []
        for k in range(1, n_envs):
            pk = solver.particles(k)
            xk, Jk = pk["x"][:, 0], pk["J"]
            cx, cy = balls["pos"][k]
            # level from strips clear of the ball on both sides (area * J per strip width)
            lo, hi = cx - radius - 2.0 * dx, cx + radius + 2.0 * dx
            strips = [(2.0 * dx, lo), (hi, width - 2.0 * dx)]  # clear of the walls too
            levels_k = [water_level(xk, Jk, area, a0, a1, 0.0) for a0, a1 in strips if a1 > a0]
            frac = submerged_fraction(cy, radius, float(np.mean(levels_k)))
            if k <= n_free:
                row_f.append(frac)
                row_v.append(float(np.hypot(*balls["vel"][k])))
            else:
                archimedes = RHO_WATER * g * math.pi * radius**2 * frac
                row_fix.append(balls["force"][k][1] / archimedes)
        fracs.append(row_f)
        speeds.append(row_v)
        fixed.append(row_fix)
    if solver.nonfinite().any():
        raise RuntimeError(f"tank went non-finite: {solver.nonfinite()}")
    return Tank(
        depth,
        K,
        g,
        centres,
        np.nanmean(np.array(profiles), axis=0),
        float(np.mean(levels)),
        float(np.mean(geo)),
        float(np.mean(js)),
        np.array(ratios),
        np.mean(np.array(fracs), axis=0),
        np.array(release),
        np.array(fixed_centres),
        np.mean(np.array(fixed), axis=0),
        np.mean(np.array(speeds), axis=0),
        radius,
        dx,
        time.perf_counter() - start,
    )


def _fill_around_disc(
    solver, env: int, width: float, depth: float, centre: tuple[float, float], radius: float
) -> None:
    """Fill the tank [0, width] x [0, depth] with water everywhere outside a disc.

    Columns one particle spacing wide cross the disc's span, each filled below and above the
    disc, so the water starts at rest around the ball with no gap to fill (a gap would make
    the water flow, and flowing water that expands keeps J = 1 under the no-tension cap).
    """
    s = solver.spacing
    xb, yb = centre
    n_cols = math.ceil(2.0 * radius / s)
    x_lo = xb - 0.5 * n_cols * s
    solver.add_fluid_rect((0.0, 0.0), (x_lo, depth), env=env)
    solver.add_fluid_rect((x_lo + n_cols * s, 0.0), (width, depth), env=env)
    for i in range(n_cols):
        x0 = x_lo + i * s
        xc = x0 + 0.5 * s
        half = math.sqrt(max(radius**2 - (xc - xb) ** 2, 0.0))
        if yb - half > 0.5 * s:
            solver.add_fluid_rect((x0, 0.0), (x0 + s, yb - half), env=env)
        if depth - (yb + half) > 0.5 * s:
            solver.add_fluid_rect((x0, yb + half), (x0 + s, depth), env=env)


def _geometric_level(x: np.ndarray, y: np.ndarray, spacing: float) -> float:
    """Mean over particle columns (width = spacing) of the top particle height + spacing/2."""
    cols = np.floor(x / spacing).astype(np.int64)
    cols -= cols.min()
    top = np.full(cols.max() + 1, -np.inf)
    np.maximum.at(top, cols, y)
    top = top[np.isfinite(top)]
    return float(np.mean(top) + 0.5 * spacing)
