"""3D flows in one closed channel: a column collapse, free jets, and a zero-gravity collision.

One 3D solver (a wall box 6a long, 3a high and ``span`` deep, a the Martin & Moyce column
width) holds four envs, so the whole set compiles once:

- env 0: the Martin & Moyce (1952) column, a wide and 2a high, spanning the channel from the
  front wall to the back wall (slip walls: the experiment's two-dimensional flow, simulated in
  3D), released at t = 0; its surge front z/a against T = t sqrt(2g/a). Also the closed box's
  mass budget.
- env 1: a vertical free jet from ``add_emitter`` (a disc outlet of diameter w): the rise
  v^2 / (2 g) of its column (energy) and of its head.
- env 2: the same jet launched 60 degrees above the horizontal: its centreline against the
  ballistic parabola, and through vertical planes the mass flux rho q and the x-momentum flux
  rho q v cos a, which a free jet keeps (continuity, and no horizontal force).
- env 3: zero gravity, a sphere fired off-centre into a water cube: total linear and angular
  momentum of fluid and sphere. Afterwards the same env is cleared, rebuilt and run again
  alone: bitwise equal on one CPU thread (determinism, and no dependence on the other envs).

The jets and the collision run after the collapse, with the collapse env frozen, so every env
runs only as long as it needs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .metrics import apic_angular_momentum, flux_centreline, plane_fluxes, surge_front, top_height
from .reference import MARTIN_MOYCE_A, RHO_WATER
from .scenes import WALLS_3D, cpu_solver

DAM, VERTICAL, INCLINED, COLLISION = 0, 1, 2, 3  # the envs


@dataclass
class Flow3D:
    """The measured 3D flows (module docstring); lengths in m, times in s.

    Attributes:
        cells_per_a: grid cells across the column width a.
        a: column width, m.
        span: channel depth (z), m.
        dx: cell size, m.
        T: (S,) dimensionless times t sqrt(2g/a) of the collapse.
        Z: (S,) its surge fronts z/a (the water of the whole span).
        Z_slices: (S, 4) the fronts of four z-slices of the span.
        vz_rms: RMS of the collapse's z velocity over its RMS speed, at its end (-).
        dam_particles: particles of the column.
        dam_mass_change: relative change of the column's mass from start to end (-).
        dam_outside: particles outside the box at the end.
        speed: jet speed v, m/s.
        width: outlet diameter w, m.
        angle: launch angle of the inclined jet above the horizontal, degrees.
        nozzle_y: nozzle height above the floor, m.
        rise_ballistic: v^2 / (2 g), m.
        rise_bernoulli: zero of the fit v_y^2 = v^2 - 2 g' h along the vertical column, m.
        bernoulli_g: g' of that fit, m/s^2.
        head_apex: highest head (top half row of water) of the vertical jet above the nozzle, m.
        head: (S2, 2) time and head height of the vertical jet, s and m.
        apex_ballistic: v^2 sin^2 a / (2 g), the inclined centre's apex above the nozzle, m.
        centre_x: (K,) column centres of the inclined jet, m from the nozzle.
        centre: (K,) its centreline (mass-flux centroid), averaged over the steady window, m.
        centre_ref: (K,) the ballistic parabola there, m.
        centre_apex: highest point of the measured centreline, m.
        centre_dev: max abs(centre - parabola) from 2 cells after the nozzle to the apex, m.
        mass_flux: (K,) mass flux through the columns' planes over rho q (-).
        momentum_flux: (K,) x-momentum flux over rho q v cos a (-).
        apex_area: the jet's cross-section in the apex column over the outlet's pi w^2 / 4 (-).
        edge_apex: upper edge (top half row of water) of the inclined jet above the nozzle, m.
        jet_mass: (2,) water mass of the jet envs at the end over rho q t (-).
        jet_row_mass: one emitted row's mass over rho q t (the resolution of jet_mass) (-).
        collision_t: (S3,) times of the collision's samples, s.
        momentum: (S3, 3) total linear momentum of fluid and sphere, kg m/s.
        angular: (S3, 3) total angular momentum about the initial centre of mass, the APIC
            affine spin included, kg m^2/s.
        angular_no_spin: (S3, 3) the same without the particles' affine spin, kg m^2/s.
        ball_momentum: (S3, 3) the sphere's own momentum, kg m/s.
        ball_angular: (S3, 3) the sphere's own angular momentum about the same point, kg m^2/s.
        wall_gap: smallest distance of any collision particle to a wall over the run, m.
        replay_equal: whether the rerun of the collision was bitwise equal (None: not run,
            the solver had more than one thread).
        flags: (4,) fault flags of the envs at the end.
        seconds: wall time of the scene (compilation included), s.
        phase_seconds: wall time of the collapse (with the compilation) and of the jets, s.
        snapshots: particles (N, 6: x, v) of the collapse at its end and of the jets at theirs.
    """

    cells_per_a: int
    a: float
    span: float
    dx: float
    T: np.ndarray
    Z: np.ndarray
    Z_slices: np.ndarray
    vz_rms: float
    dam_particles: int
    dam_mass_change: float
    dam_outside: int
    speed: float
    width: float
    angle: float
    nozzle_y: float
    rise_ballistic: float
    rise_bernoulli: float
    bernoulli_g: float
    head_apex: float
    head: np.ndarray
    apex_ballistic: float
    centre_x: np.ndarray
    centre: np.ndarray
    centre_ref: np.ndarray
    centre_apex: float
    centre_dev: float
    mass_flux: np.ndarray
    momentum_flux: np.ndarray
    apex_area: float
    edge_apex: float
    jet_mass: np.ndarray
    jet_row_mass: float
    collision_t: np.ndarray
    momentum: np.ndarray
    angular: np.ndarray
    angular_no_spin: np.ndarray
    ball_momentum: np.ndarray
    ball_angular: np.ndarray
    wall_gap: float
    replay_equal: bool | None
    flags: np.ndarray
    seconds: float
    phase_seconds: dict[str, float] = field(default_factory=dict)
    snapshots: dict[str, np.ndarray] = field(default_factory=dict)


def run_flow_3d(
    cells_per_a: int = 10,
    a: float = MARTIN_MOYCE_A,
    span_cells: int = 16,
    speed: float = 1.5,
    width_cells: int = 3,
    angle: float = 60.0,
    sound_speed: float = 20.0,
    viscosity: float = 1.0e-3,
    T_end: float = 3.5,
    dT: float = 0.05,
    jet_time: float = 0.42,
    steady: float = 0.32,
    collision_time: float = 0.07,
    g: float = 9.81,
) -> Flow3D:
    """Run the four flows of the module docstring in one 3D solver.

    The column of the collapse is a = 57.15 mm (the experiment's 2.25 in) at ``cells_per_a``
    cells; the box is 6a x 3a x ``span_cells`` cells (the front stays below 4.7a by T = 3.5).
    c = 20 m/s keeps the surge's Mach number near 0.1 (as in 2D). The jets (v = 1.5 m/s,
    outlet w = ``width_cells`` cells, no turbulence) start a/2 above the floor: the vertical
    one mid-channel at x = 3a, the inclined one at x = a/2, toward +x. The inclined jet's
    tip has returned to the nozzle's height after 2 v sin a / g = 0.26 s and reaches the
    floor at ~0.29 s; from ``steady`` s on its rising leg is steady, and its centreline and
    fluxes are averaged until ``jet_time``. The collision: a sphere of radius 3 cells and
    density 2000 kg/m^3, 2 cells short of a water cube 0.6a on a side, flying at 0.5 m/s along
    x with its centre 0.4 R above the cube's, spinning about y and z.

    Args:
        cells_per_a: grid cells across a.
        a: column width, m.
        span_cells: channel depth in cells (z).
        speed: jet speed v, m/s.
        width_cells: outlet diameter in cells.
        angle: the inclined jet's launch angle above the horizontal, degrees.
        sound_speed: water sound speed, m/s.
        viscosity: water dynamic viscosity, Pa*s.
        T_end: last dimensionless time of the collapse.
        dT: its sampling interval in T.
        jet_time: simulated time of the jets, s.
        steady: start of the inclined jet's steady window, s.
        collision_time: simulated time of the collision, s.
        g: gravity, m/s^2.

    Returns:
        The measured flows.
    """
    start = time.perf_counter()
    dx = a / cells_per_a
    span = span_cells * dx
    width = width_cells * dx
    domain = (6.0 * a, 3.0 * a, span)
    q = math.pi * width**2 / 4.0 * speed  # volume flux of a jet, m^3/s
    s = dx / 2.0  # particle spacing (2 per cell), m
    jet_n = int(1.2 * q * jet_time / s**3) + 64
    dam_n = int(1.02 * a * 2.0 * a * span / s**3) + 64
    solver = cpu_solver(
        dim=3,
        domain=domain,
        n_grid=6 * cells_per_a,
        max_particles=max(jet_n, dam_n),
        n_envs=4,
        boundary=WALLS_3D,
        gravity=(0.0, -g, 0.0),
        sound_speed=sound_speed,
        max_sound_speed=sound_speed,
        viscosity=viscosity,
        max_speed=4.0,
        jet_speed=speed,
        outlet_width=width,
        turbulence_amplitude=0.0,
        tube_length=a,
    )
    # ---- env 0: the column
    n_dam = solver.add_fluid_box((0.0, 0.0, 0.0), (a, 2.0 * a, span), env=DAM)
    dam_mass0 = float(solver.particles(DAM)["mass"].sum())
    t_scale = math.sqrt(2.0 * g / a)  # T = t * t_scale
    Ts, Zs, Zk = [], [], []
    t = 0.0
    for T in np.arange(0.0, T_end + 0.5 * dT, dT):
        if T > 0:
            t += _advance(solver, T / t_scale - t, [DAM])
        p = solver.particles(DAM)
        Ts.append(t * t_scale)
        Zs.append(_front(p, a, span, span))
        Zk.append([_front(p, a, span, span / 4.0, k) for k in range(4)])
    p = solver.particles(DAM)
    vz_rms = float(np.sqrt(np.mean(p["v"][:, 2] ** 2) / np.mean(np.sum(p["v"] ** 2, axis=1))))
    outside = int(np.sum(np.any((p["x"] < 0.0) | (p["x"] > np.array(domain)), axis=1)))
    dam_snapshot = np.concatenate([p["x"], p["v"]], axis=1)
    dam_mass_change = float(p["mass"].sum()) / dam_mass0 - 1.0
    phases = {"collapse": time.perf_counter() - start}  # compilation included
    # ---- envs 1-2: the jets; env 3: the collision
    y0 = 0.5 * a
    rad = math.radians(angle)
    solver.add_emitter((3.0 * a, y0, 0.5 * span), (0.0, 1.0, 0.0), width, speed, env=VERTICAL)
    x0 = 0.5 * a
    d = (math.cos(rad), math.sin(rad), 0.0)
    solver.add_emitter((x0, y0, 0.5 * span), d, width, speed, env=INCLINED)
    collision = _Collision(solver, a, span)
    collision.build()
    rise = speed**2 / (2.0 * g)
    u0, w0 = speed * math.cos(rad), speed * math.sin(rad)
    apex = w0**2 / (2.0 * g)
    x_apex = u0 * w0 / g
    edges = x0 + np.arange(0.0, x_apex + 4.0 * dx, 2.0 * dx)  # columns of 2 cells, m
    centre_x = 0.5 * (edges[1:] + edges[:-1]) - x0
    tau = centre_x / u0
    centre_ref = w0 * tau - 0.5 * g * tau**2
    vol_row = s * math.pi * width**2 / 4.0  # rest volume of one emitted row, m^3
    head, bern, edge = [], None, -math.inf
    sums = np.zeros((3, centre_x.size))  # centreline, mass flux, momentum flux
    counts = np.zeros(centre_x.size)
    area_sum, area_n = np.zeros(centre_x.size), 0
    t_jet = 0.0
    while t_jet < jet_time - 1e-9:
        envs = [VERTICAL, INCLINED] + ([COLLISION] if collision.t < collision_time - 1e-9 else [])
        dt_run = _advance(solver, 0.01, envs)
        t_jet += dt_run
        if COLLISION in envs:
            collision.t += dt_run
            collision.record()
        pv = solver.particles(VERTICAL)
        h = top_height(pv["x"][:, 1], float(pv["mass"].max()) / RHO_WATER, 0.5 * vol_row) - y0
        head.append((t_jet, h))
        if bern is None and h > 0.6 * rise:
            bern = _bernoulli_fit(pv, y0, h, (3.0 * a, 0.5 * span), width)
        pi = solver.particles(INCLINED)
        vol_i = pi["mass"] / RHO_WATER
        edge = max(edge, top_height(pi["x"][:, 1], float(vol_i.max()), 0.5 * vol_row) - y0)
        if t_jet >= steady - 1e-9:
            jet = pi["x"][:, 1] > y0 - 0.5 * width  # clear of the water on the floor
            xj, yj, uj = pi["x"][jet, 0], pi["x"][jet, 1] - y0, pi["v"][jet, 0]
            c, area = flux_centreline(xj, yj, uj, float(vol_i.max()), edges)
            mf, pf = plane_fluxes(xj, uj, pi["mass"][jet], edges)
            ok = np.isfinite(c)
            sums[0, ok] += c[ok]
            sums[1] += mf / (RHO_WATER * q)
            sums[2] += pf / (RHO_WATER * q * u0)
            counts[ok] += 1
            area_sum += area
            area_n += 1
    if solver.fault_flags().any():
        raise RuntimeError(f"3D flows flagged: {solver.fault_flags()}")
    with np.errstate(invalid="ignore"):
        centre = np.where(counts > 0, sums[0] / np.maximum(counts, 1), np.nan)
    rising = (centre_x > 2.0 * dx) & (centre_x <= x_apex)
    k_apex = int(np.nanargmax(centre))
    jet_mass = np.array(
        [solver.particles(e)["mass"].sum() / (RHO_WATER * q * t_jet) for e in (VERTICAL, INCLINED)]
    )
    flags = solver.fault_flags().copy()
    snapshots = {
        "dam": dam_snapshot,
        "inclined": np.concatenate([pi["x"], pi["v"]], axis=1),
        "vertical": np.concatenate([pv["x"], pv["v"]], axis=1),
    }
    phases["jets"] = time.perf_counter() - start - phases["collapse"]
    replay = collision.replay()
    rise_b, g_fit = bern if bern is not None else (math.nan, math.nan)
    return Flow3D(
        cells_per_a=cells_per_a,
        a=a,
        span=span,
        dx=dx,
        T=np.array(Ts),
        Z=np.array(Zs),
        Z_slices=np.array(Zk),
        vz_rms=vz_rms,
        dam_particles=n_dam,
        dam_mass_change=dam_mass_change,
        dam_outside=outside,
        speed=speed,
        width=width,
        angle=angle,
        nozzle_y=y0,
        rise_ballistic=rise,
        rise_bernoulli=rise_b,
        bernoulli_g=g_fit,
        head_apex=float(max(h for _, h in head)),
        head=np.array(head),
        apex_ballistic=apex,
        centre_x=centre_x,
        centre=centre,
        centre_ref=centre_ref,
        centre_apex=float(centre[k_apex]),
        centre_dev=float(np.nanmax(np.abs(centre - centre_ref)[rising])),
        mass_flux=sums[1] / max(area_n, 1),
        momentum_flux=sums[2] / max(area_n, 1),
        apex_area=float(area_sum[k_apex] / max(area_n, 1) / (math.pi * width**2 / 4.0)),
        edge_apex=edge,
        jet_mass=jet_mass,
        jet_row_mass=vol_row / (q * t_jet),
        collision_t=np.array(collision.times),
        momentum=np.array(collision.P),
        angular=np.array(collision.L),
        angular_no_spin=np.array(collision.L_orbital),
        ball_momentum=np.array(collision.P_ball),
        ball_angular=np.array(collision.L_ball),
        wall_gap=collision.wall_gap,
        replay_equal=replay,
        flags=flags,
        seconds=time.perf_counter() - start,
        phase_seconds=phases,
        snapshots=snapshots,
    )


class _Collision:
    """Env 3's zero-gravity collision: build it, record its momenta, replay it alone."""

    def __init__(self, solver, a: float, span: float) -> None:
        self.solver, self.a, self.span = solver, a, span
        self.radius = 3.0 * solver.dx
        self.t = 0.0
        self.times, self.P, self.L, self.L_orbital, self.P_ball = [], [], [], [], []
        self.L_ball: list[np.ndarray] = []
        self.wall_gap = math.inf
        self.runs: list[float] = []  # durations of the runs, for the replay
        self.first: dict[str, np.ndarray] | None = None

    def build(self) -> None:
        s, a, zc = self.solver, self.a, 0.5 * self.span
        s.reset_env(COLLISION)
        s.set_params(COLLISION, gravity=(0.0, 0.0, 0.0))
        h = 0.3 * a  # half side of the water cube, m
        cube = (3.5 * a, 1.5 * a, zc)
        s.add_fluid_box(
            (cube[0] - h, cube[1] - h, zc - h), (cube[0] + h, cube[1] + h, zc + h), env=COLLISION
        )
        R = self.radius
        centre = (cube[0] - h - R - 2.0 * s.dx, cube[1] + 0.4 * R, zc)
        s.add_ball(centre, R, 2000.0, env=COLLISION)
        s.set_ball_state(COLLISION, centre, (0.5, 0.0, 0.0), omega=(0.0, 20.0, -15.0))
        self.origin = None
        self.record()

    def record(self) -> None:
        s = self.solver
        st = s.get_state(COLLISION)
        x, v = st["particle/x"].astype(np.float64), st["particle/v"].astype(np.float64)
        m = RHO_WATER * st["particle/vol"].astype(np.float64)
        b = s.ball(COLLISION)
        M, R = b["mass"], b["radius"]
        if self.origin is None:  # the initial centre of mass of fluid and sphere
            self.origin = ((m[:, None] * x).sum(0) + M * b["pos"]) / (m.sum() + M)
        P_ball = M * b["vel"]
        P = (m[:, None] * v).sum(0) + P_ball
        L_ball = M * np.cross(b["pos"] - self.origin, b["vel"]) + 0.4 * M * R**2 * b["omega"]
        L = apic_angular_momentum(x, v, m, st["particle/C"], s.dx, self.origin) + L_ball
        L_orb = (m[:, None] * np.cross(x - self.origin, v)).sum(0) + L_ball
        self.times.append(self.t)
        self.P.append(P)
        self.L.append(L)
        self.L_orbital.append(L_orb)
        self.P_ball.append(P_ball)
        self.L_ball.append(L_ball)
        gap = min(x.min(), (np.array(s.cfg.domain) - x).min())
        self.wall_gap = min(self.wall_gap, float(gap))
        self.runs.append(self.t)
        self.last = {"x": st["particle/x"], "v": st["particle/v"], "ball": b["pos"]}

    def replay(self) -> bool | None:
        """Clear env 3, build the collision again and rerun it alone, in the same runs.

        Returns:
            Whether its final particles and sphere are bitwise those of the first run; None
            when Taichi runs on more than one CPU thread (no bitwise guarantee then).
        """
        from taichi.lang import impl

        if impl.current_cfg().cpu_max_num_threads != 1:
            return None
        first, runs = self.last, np.diff(self.runs)
        kept = (self.times, self.P, self.L, self.L_orbital, self.P_ball, self.L_ball)
        kept_gap = self.wall_gap
        self.times, self.P, self.L, self.L_orbital, self.P_ball = [], [], [], [], []
        self.L_ball = []
        self.t, self.runs = 0.0, []
        self.build()
        for d in runs:
            self.t += _advance(self.solver, float(d), [COLLISION])
        self.record()
        second = self.last
        self.times, self.P, self.L, self.L_orbital, self.P_ball, self.L_ball = kept
        self.wall_gap = kept_gap
        return all(np.array_equal(first[k], second[k]) for k in first)


def _advance(solver, duration: float, envs: list[int]) -> float:
    """Run ``envs`` for ``duration`` s; the simulated time (fixed steps: whole substeps)."""
    n = solver.run(duration, envs=envs)
    return duration if solver.cfg.time_step == "adaptive" else n * solver.dt


def _front(p: dict[str, np.ndarray], a: float, span: float, slab: float, k: int = 0) -> float:
    """Surge front z/a of the water in the z-slab [k slab, (k + 1) slab) of the channel.

    Each particle stands for its rest volume over the slab depth in the x-y plane, so the
    2D front definition (``surge_front``) reads the slab's mean thickness.
    """
    x = p["x"]
    sel = (x[:, 2] >= k * slab) & (x[:, 2] < (k + 1) * slab)
    vol = float(np.max(p["mass"])) / RHO_WATER
    s = vol ** (1.0 / 3.0)
    return surge_front(x[sel, 0], x[sel, 1], vol / slab, a, wall_x=0.0, floor_y=0.0, spacing=s)


def _bernoulli_fit(
    p: dict[str, np.ndarray],
    nozzle_y: float,
    head: float,
    axis_xz: tuple[float, float],
    width: float,
) -> tuple[float, float]:
    """Fit v_y^2 = v^2 - 2 g' h along the rising column of a vertical 3D jet (as scene_jet).

    Uses the particles within one outlet diameter of the axis, from one diameter above the
    nozzle to 3/4 of the head height.

    Returns:
        ``(rise, g')``: the height where the fit reaches zero, m, and g', m/s^2.
    """
    x, v = p["x"], p["v"]
    h = x[:, 1] - nozzle_y
    r = np.hypot(x[:, 0] - axis_xz[0], x[:, 2] - axis_xz[1])
    sel = (r < width) & (h > width) & (h < 0.75 * head) & (v[:, 1] > 0)
    slope, intercept = np.polyfit(h[sel], v[sel, 1].astype(np.float64) ** 2, 1)
    return float(-intercept / slope), float(-0.5 * slope)
