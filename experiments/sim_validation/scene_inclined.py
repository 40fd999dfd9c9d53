"""Inclined free jets: the upper edge's apex and the centreline against ballistics.

A jet of speed v and width w launched at an angle a above the horizontal: its centreline
follows the ballistic parabola of the nozzle centre, whose apex is v^2 sin^2 a / (2 g) above
the nozzle. Its upper edge does not follow the upper lip's parabola: water is incompressible,
so the jet widens as it slows (width w v / |v|, continuity), to w / cos a at the apex where
only the horizontal speed v cos a is left. The upper edge's apex is therefore about
v^2 sin^2 a / (2 g) + w / (2 cos a) above the nozzle (twice the nozzle's width at 60 degrees),
not v^2 sin^2 a / (2 g) + (w / 2) cos a (rigid translation of the nozzle's cross-section,
which would compress the water to cos^2 a of its volume at the apex). A vertical jet has no
such apex (its width grows without bound as it stops); its head is the fountain of scene_jet.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .metrics import flux_centreline, top_height
from .scene_jet import _bernoulli_fit
from .scenes import JET_BOX, cpu_solver


@dataclass
class InclinedJet:
    """Free jets from ``add_emitter``, one env per launch angle.

    Attributes:
        angles: (A,) launch angles above the horizontal, degrees (90 = vertical).
        speed: jet speed v at the outlet, m/s.
        width: outlet width w, m.
        outlet: (A, 2) nozzle centres, m.
        apex_ballistic: (A,) v^2 sin^2 a / (2 g): the nozzle centre's apex above it, m.
        edge_continuity: (A,) apex_ballistic + w / (2 cos a), the upper edge of a slender
            incompressible jet at the apex (inf when vertical), m.
        edge_rigid: (A,) apex_ballistic + (w / 2) cos a, the upper lip's own parabola, m.
        edge_apex: (A,) measured upper edge: the height of the top 0.5 w s of water above
            the nozzle (the head measure of scene_jet), maximum over the run, m.
        edge_steady: (A,) the same, maximum over the steady window, m.
        centre_x: (K,) column centres of the centreline, m from the nozzle.
        centre: (A, K) measured centreline height above the nozzle (mass-flux centroid per
            column, averaged over the steady window; NaN where no jet), m.
        centre_ref: (A, K) the ballistic parabola at centre_x, m.
        centre_apex: (A,) highest point of the measured centreline, m.
        centre_dev_rise: (A,) max abs(centre - centre_ref) from the nozzle to the apex, m.
        centre_dev_fall: (A,) the same from the apex down to the nozzle's height, m.
        apex_thickness: (A,) water thickness in the column of the centreline's apex, m.
        rise_bernoulli: (A,) vertical jets: zero of the fit v_y^2 = v^2 - 2 g' h (scene_jet),
            m; NaN for inclined ones.
        snapshots: per env, (N, 4) x, y (m) and vx, vy (m/s) at the end of the run.
        dx: cell size, m.
        seconds: wall time of the run (excluding compilation), s.
    """

    angles: np.ndarray
    speed: float
    width: float
    outlet: np.ndarray
    apex_ballistic: np.ndarray
    edge_continuity: np.ndarray
    edge_rigid: np.ndarray
    edge_apex: np.ndarray
    edge_steady: np.ndarray
    centre_x: np.ndarray
    centre: np.ndarray
    centre_ref: np.ndarray
    centre_apex: np.ndarray
    centre_dev_rise: np.ndarray
    centre_dev_fall: np.ndarray
    apex_thickness: np.ndarray
    rise_bernoulli: np.ndarray
    snapshots: list[np.ndarray]
    dx: float
    seconds: float


def run_inclined_jet(
    cells_per_outlet: int = 3,
    angles: tuple[float, ...] = (60.0, 90.0),
    speed: float = 2.0,
    width: float = 0.03,
    sound_speed: float = 20.0,
    steady: tuple[float, float] = (0.45, 0.6),
    g: float = 9.81,
) -> InclinedJet:
    """Free jets at several launch angles in one batch, no turbulence, c = 10 v (Mach 0.1).

    The box (0.5 m x 0.32 m) is open on every side; the nozzle sits 0.06 m above the floor,
    at x = 0.06 m for an inclined jet and mid-box for a vertical one. The 60 degree jet
    reaches its apex after v sin a / g = 0.18 s and leaves the box through the floor after
    ~0.4 s, so from ``steady[0]`` on every column of it carries the steady jet; the
    centreline and the steady edge are measured from then until ``steady[1]``.

    Args:
        cells_per_outlet: grid cells across the outlet width.
        angles: launch angles above the horizontal, degrees, in (0, 90].
        speed: jet speed v, m/s.
        width: outlet width w, m.
        sound_speed: water sound speed, m/s.
        steady: (start, end) of the steady window, s; the run ends at its end.
        g: gravity, m/s^2.

    Returns:
        The measured jets.
    """
    dx = width / cells_per_outlet
    domain = (0.5, 0.32)
    y0 = 0.06
    t_end = steady[1]
    solver = cpu_solver(
        domain=domain,
        n_grid=round(domain[0] / dx),
        max_particles=int(1.2 * speed * width * t_end / (0.25 * dx * dx)) + 64,
        n_envs=len(angles),
        boundary=JET_BOX,
        gravity=(0.0, -g),
        sound_speed=sound_speed,
        max_sound_speed=sound_speed,
        max_speed=2.0 * speed,
        jet_speed=speed,
        outlet_width=width,
        turbulence_amplitude=0.0,
    )
    rad = np.radians(np.asarray(angles, dtype=np.float64))
    vertical = np.isclose(rad, 0.5 * math.pi)
    outlet = np.array([(0.5 * domain[0] if v else 0.06, y0) for v in vertical])
    for e, (a, p) in enumerate(zip(rad, outlet, strict=True)):
        solver.add_emitter(tuple(p), (math.cos(a), math.sin(a)), width, speed, env=e)
    area = solver.spacing**2
    u0, w0 = speed * np.cos(rad), speed * np.sin(rad)
    apex = w0**2 / (2.0 * g)
    with np.errstate(divide="ignore"):
        edge_cont = np.where(vertical, math.inf, apex + 0.5 * width / np.cos(rad))
    edge_rigid = apex + 0.5 * width * np.cos(rad)
    # columns of two cells from the nozzle to where the 60 degree jet is back at its height
    x_rel = np.arange(0.0, 0.44, 2 * dx)
    centre_x = 0.5 * (x_rel[1:] + x_rel[:-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = centre_x[None, :] / u0[:, None]
        centre_ref = np.where(vertical[:, None], np.nan, w0[:, None] * tau - 0.5 * g * tau**2)
    edge = np.full(len(angles), -math.inf)
    edge_steady = np.full(len(angles), -math.inf)
    sums = np.zeros((len(angles), centre_x.size))
    counts = np.zeros((len(angles), centre_x.size))
    bern = [None] * len(angles)
    start = time.perf_counter()
    while solver.time < t_end - 1e-9:
        solver.run(0.01)
        in_window = solver.time >= steady[0] - 1e-9
        for e in range(len(angles)):
            p = solver.particles(e)
            x, y = p["x"][:, 0].astype(np.float64), p["x"][:, 1].astype(np.float64)
            h = top_height(y, area, 0.5 * width * solver.spacing) - y0
            edge[e] = max(edge[e], h)
            if vertical[e] and bern[e] is None and h > 0.6 * apex[e]:
                bern[e] = _bernoulli_fit(p, y0, h + y0, outlet[e, 0], width)
            if in_window:
                edge_steady[e] = max(edge_steady[e], h)
                if not vertical[e]:
                    c, _ = flux_centreline(x - outlet[e, 0], y - y0, p["v"][:, 0], area, x_rel)
                    ok = np.isfinite(c)
                    sums[e, ok] += c[ok]
                    counts[e, ok] += 1
    if solver.nonfinite().any():
        raise RuntimeError(f"inclined jet went non-finite: {solver.nonfinite()}")
    with np.errstate(invalid="ignore"):
        centre = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    x_apex = u0 * w0 / g  # m from the nozzle
    c_apex = np.full(len(angles), math.nan)
    dev_rise = np.full(len(angles), math.nan)
    dev_fall = np.full(len(angles), math.nan)
    thick = np.full(len(angles), math.nan)
    for e in np.flatnonzero(~vertical):
        dev = np.abs(centre[e] - centre_ref[e])
        rise = (centre_x > 2 * dx) & (centre_x <= x_apex[e])
        fall = (centre_x > x_apex[e]) & (centre_ref[e] >= 0.0)
        dev_rise[e], dev_fall[e] = np.nanmax(dev[rise]), np.nanmax(dev[fall])
        k = int(np.nanargmax(centre[e]))
        c_apex[e] = centre[e, k]
        last = solver.particles(e)
        # the apex column's thickness from the last snapshot (steady by then)
        _, th = flux_centreline(
            last["x"][:, 0] - outlet[e, 0], last["x"][:, 1] - y0, last["v"][:, 0], area, x_rel
        )
        thick[e] = th[k]
    rise_b = np.array([b[0] if b is not None else math.nan for b in bern])
    snaps = []
    for e in range(len(angles)):
        p = solver.particles(e)
        snaps.append(np.concatenate([p["x"], p["v"]], axis=1))
    return InclinedJet(
        np.asarray(angles, dtype=np.float64),
        speed,
        width,
        outlet,
        apex,
        edge_cont,
        edge_rigid,
        edge,
        edge_steady,
        centre_x,
        centre,
        centre_ref,
        c_apex,
        dev_rise,
        dev_fall,
        thick,
        rise_b,
        snaps,
        dx,
        time.perf_counter() - start,
    )
