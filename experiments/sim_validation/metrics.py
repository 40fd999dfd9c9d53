"""Measurements of the validation scenes, plain NumPy (no solver, no Taichi).

Front tracking of a collapsing column, EOS pressure and layer profiles, free-surface level,
submerged fraction of a disc or sphere, jet apex, the time-shift fit of a front to a reference,
the momentum balance of a control volume, the fluxes of a jet through vertical planes and the
angular momentum of APIC particles. Most work in 2D and 3D alike (the docstrings say how).
Each is tested on synthetic particle sets with known answers (tests/sim/test_validation_metrics.py
in 2D, tests/sim/test_validation_3d.py in 3D).
"""

from __future__ import annotations

import math

import numpy as np

from .reference import RHO_WATER


def surge_front(
    x: np.ndarray,
    y: np.ndarray,
    particle_area: float,
    a: float,
    wall_x: float,
    floor_y: float,
    layer: float = 0.5,
    window: float = 0.25,
    min_thickness: float = 0.05,
    spacing: float | None = None,
) -> float:
    """Surge-front position z/a of a collapsing column: a resolution-independent definition.

    The front is the largest distance from the back wall at which the water of the bottom layer
    (height ``layer * a`` above the floor), averaged over a sliding window of width
    ``window * a``, is at least ``min_thickness * a`` thick, plus half a particle spacing (a
    particle stands for the square of water around it). Thickness is particle area per window
    width, so the definition depends on physical lengths only (a fraction of a), never on the
    particle count: a lone droplet ahead of the surge does not move it.

    Args:
        x: (N,) particle x positions, m.
        y: (N,) particle y positions, m.
        particle_area: rest area of one particle, m^2 (mass / density per unit depth); for a
            3D slab spanning z, its rest volume over the span (the area it stands for in the
            x-y plane, averaged over z).
        a: column width, m.
        wall_x: x of the back wall (where the column stood), m.
        floor_y: y of the floor, m.
        layer: height of the bottom layer that counts, in units of a.
        window: width of the sliding window, in units of a.
        min_thickness: water thickness that marks the front, in units of a.
        spacing: particle spacing, m; None = sqrt(particle_area), the 2D lattice's (a 3D
            slab's particle_area is not the square of its spacing).

    Returns:
        z / a, the front distance from the back wall over a (0 when no water is on the floor).
    """
    if a <= 0 or particle_area <= 0:
        raise ValueError(f"a and particle_area must be > 0, got a={a}, area={particle_area}")
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    xs = np.sort(x[(y - floor_y) < layer * a] - wall_x)
    if xs.size == 0:
        return 0.0
    width = window * a
    # Window [R - width, R) whose right edge R is the far side of particle i's square: particle
    # centres then sit half a spacing away from both window edges, so a lattice is counted
    # exactly (no one-column-in-or-out bias of (spacing / width) on a thin wedge).
    right = xs + 0.5 * (math.sqrt(particle_area) if spacing is None else spacing)
    first = np.searchsorted(xs, right - width, side="left")
    thickness = (np.arange(xs.size) - first + 1) * particle_area / width
    thick = np.nonzero(thickness >= min_thickness * a)[0]
    if thick.size == 0:
        return 0.0
    return float(right[thick[-1]] / a)


def pressure_from_j(j: np.ndarray, bulk_modulus: float) -> np.ndarray:
    """Pressure of weakly compressible water from the volume ratio, p = K (1/J - 1).

    This is the solver's equation of state (the Cole/Tait law with exponent 1: p = K (rho/rho0
    - 1) with rho/rho0 = 1/J); for |1 - J| << 1 it equals K (1 - J) to first order.

    Args:
        j: (N,) volume ratio J = det F (-).
        bulk_modulus: K = rho0 c^2, Pa.

    Returns:
        (N,) pressure, Pa.
    """
    return bulk_modulus * (1.0 / np.asarray(j, dtype=np.float64) - 1.0)


def binned_profile(
    y: np.ndarray, values: np.ndarray, lo: float, hi: float, n_bins: int
) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` in horizontal layers between heights ``lo`` and ``hi``.

    Args:
        y: (N,) particle heights, m.
        values: (N,) the per-particle quantity.
        lo: bottom of the first layer, m.
        hi: top of the last layer, m.
        n_bins: number of layers.

    Returns:
        ``(centres, means)``, each (n_bins,); an empty layer gives NaN.
    """
    edges = np.linspace(lo, hi, n_bins + 1)
    idx = np.clip(np.digitize(y, edges) - 1, -1, n_bins)
    inside = (idx >= 0) & (idx < n_bins)
    sums = np.bincount(idx[inside], weights=np.asarray(values)[inside], minlength=n_bins)
    counts = np.bincount(idx[inside], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return 0.5 * (edges[:-1] + edges[1:]), means


def water_level(
    x: np.ndarray,
    j: np.ndarray,
    particle_area: float | np.ndarray,
    x_lo: float | tuple[float, ...],
    x_hi: float | tuple[float, ...],
    floor_y: float,
) -> float:
    """Free-surface height of a still pool from the water area in a vertical strip.

    The level is the floor plus the current water area in the strip (rest area times J per
    particle) over the strip width: resolution independent and exact for a flat surface,
    compression included. In 3D the strip is a vertical prism over a rectangle of the floor,
    the areas are volumes and the width is the rectangle's area.

    Args:
        x: (N,) particle x positions, m; in 3D (N, 2) horizontal positions (x, z).
        j: (N,) volume ratios J (-).
        particle_area: rest area of one particle, m^2, or (N,) per particle (rest volumes,
            m^3, in 3D).
        x_lo: left edge of the strip, m; in 3D the lower corner (x, z) of the rectangle.
        x_hi: right edge of the strip, m; in 3D the upper corner (x, z).
        floor_y: y of the floor, m.

    Returns:
        The surface height y_s, m.
    """
    lo, hi = np.atleast_1d(x_lo).astype(np.float64), np.atleast_1d(x_hi).astype(np.float64)
    if not np.all(hi > lo):
        raise ValueError(f"the strip needs x_hi > x_lo, got [{x_lo}, {x_hi}]")
    xs = np.asarray(x).reshape(len(j), -1)
    inside = np.all((xs >= lo) & (xs < hi), axis=1)
    width = float(np.prod(hi - lo))
    if np.ndim(particle_area) == 0:
        return float(floor_y + particle_area * np.sum(np.asarray(j)[inside]) / width)
    water = np.asarray(particle_area, dtype=np.float64) * np.asarray(j, dtype=np.float64)
    return float(floor_y + np.sum(water[inside]) / width)


def submerged_fraction(center_y: float, radius: float, surface_y: float, dim: int = 2) -> float:
    """Fraction of a disc (sphere) below a horizontal surface.

    2D: the circular segment over pi R^2. 3D: the spherical cap, pi h^2 (3R - h) / 3 over
    4/3 pi R^3, i.e. t^2 (3 - 2t) with t = h / (2R).

    Args:
        center_y: height of the disc (sphere) centre, m.
        radius: radius R, m.
        surface_y: height of the surface, m.
        dim: 2 (disc, area fraction) or 3 (sphere, volume fraction).

    Returns:
        The submerged fraction in [0, 1].
    """
    if radius <= 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    h = min(max(surface_y - (center_y - radius), 0.0), 2.0 * radius)  # submerged depth, m
    if dim == 3:
        t = h / (2.0 * radius)
        return t * t * (3.0 - 2.0 * t)
    segment = radius**2 * math.acos((radius - h) / radius) - (radius - h) * math.sqrt(
        max(2.0 * radius * h - h * h, 0.0)
    )
    return segment / (math.pi * radius**2)


def equilibrium_depth_fraction(density_ratio: float, dim: int = 2) -> float:
    """Depth fraction h / (2R) at which a disc (sphere) of the given density ratio floats.

    Solves submerged_fraction(h) = density_ratio by bisection (the submerged area or volume
    is monotone in h); used to place floating balls near their equilibrium.

    Args:
        density_ratio: ball density over water density, in (0, 1).
        dim: 2 (disc) or 3 (sphere).

    Returns:
        h / (2 R) in (0, 1).
    """
    if not 0.0 < density_ratio < 1.0:
        raise ValueError(f"density_ratio must be in (0, 1), got {density_ratio}")
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if submerged_fraction(1.0, 1.0, 2.0 * mid, dim) < density_ratio:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def top_height(y: np.ndarray, particle_area: float, top_area: float) -> float:
    """Height below which all but the topmost ``top_area`` of water lies (a mass quantile).

    Robust against a few stray particles: the apex of a jet is the height of its top
    ``top_area`` m^2 of water rather than of its single highest particle.

    Args:
        y: (N,) particle heights, m.
        particle_area: rest area of one particle, m^2 (in 3D its rest volume, m^3).
        top_area: water area allowed above the returned height, m^2 (in 3D a volume, m^3).

    Returns:
        The height, m (``-inf`` with no particles).
    """
    if y.size == 0:
        return -math.inf
    k = min(int(top_area / particle_area), y.size - 1)
    return float(np.partition(y, y.size - 1 - k)[y.size - 1 - k])


def control_volume_force(
    x: np.ndarray,
    v: np.ndarray,
    particle_mass: float,
    box: tuple[float, float, float, float],
    band: float,
    g: float,
    j: np.ndarray | None = None,
    bulk_modulus: float = 0.0,
) -> float:
    """Vertical force of the fluid on a body inside a box, from the box's momentum balance.

    For a steady flow through the box, F_y = (inflow - outflow of y-momentum) - (weight of
    the water inside) + (pressure force of the outside water on the box's floor minus that on
    its ceiling); the pressure term matters where the box cuts the decelerating jet below a
    ball, and is taken from the EOS p = K (1/J - 1) when ``j`` is given. The flux of
    y-momentum through each side, the line integral of rho v_y (v . n), is estimated as
    sum_p m v_y (v . n) w(d_p) with a tent weight w(d) = (1 - |d| / band) / band of the
    particle's distance d to the side (unit integral): smooth in d, so a jet emitted in
    regular rows is not aliased by the sampling times.

    Args:
        x: (N, 2) particle positions, m.
        v: (N, 2) particle velocities, m/s.
        particle_mass: mass of one particle, kg/m.
        box: (x0, x1, y0, y1) of the control volume, m.
        band: half width of the tent weight, m (a few particle spacings).
        g: gravity (downward), m/s^2.
        j: (N,) volume ratios J for the pressure term, or None for a free jet (p = 0).
        bulk_modulus: K = rho0 c^2 of the EOS, Pa.

    Returns:
        The vertical force on what the box holds besides water, N/m (up positive).
    """
    x0, x1, y0, y1 = box
    px, py = x[:, 0].astype(np.float64), x[:, 1].astype(np.float64)
    vx, vy = v[:, 0].astype(np.float64), v[:, 1].astype(np.float64)
    in_x = (px > x0) & (px < x1)
    in_y = (py > y0) & (py < y1)
    # pressure times the particle's current area (rest area * J): the line integral of p
    area_p = np.zeros_like(px)
    if j is not None:
        jj = np.asarray(j, dtype=np.float64)
        area_p = bulk_modulus * (1.0 / jj - 1.0) * (particle_mass / RHO_WATER) * jj
    out = 0.0  # outflow of y-momentum, N/m
    push = 0.0  # upward pressure force of the outside water on the box, N/m
    sides = (
        (py, y0, -vy, in_x, 1.0),
        (py, y1, vy, in_x, -1.0),
        (px, x0, -vx, in_y, 0.0),
        (px, x1, vx, in_y, 0.0),
    )
    for pos, at, vn, along, up in sides:
        w = np.where(along, np.maximum(0.0, 1.0 - np.abs(pos - at) / band) / band, 0.0)
        out += particle_mass * float(np.sum(w * vy * vn))
        push += up * float(np.sum(w * area_p))
    weight = particle_mass * g * float(np.count_nonzero(in_x & in_y))
    return -out - weight + push


def best_time_shift(
    T_sim: np.ndarray,
    Z_sim: np.ndarray,
    T_ref: np.ndarray,
    Z_ref: np.ndarray,
    max_shift: float = 1.0,
    step: float = 0.005,
) -> tuple[float, np.ndarray]:
    """The shift tau of the time origin that best matches a simulated front to the reference.

    Minimises the RMS of Z_sim(T_ref - tau) - Z_ref over tau in [-max_shift, max_shift];
    tau > 0 means the simulation is ahead (the experiment started later than its T = 0).

    Args:
        T_sim: (S,) increasing simulated times (-), covering T_ref - tau.
        Z_sim: (S,) simulated fronts z/a.
        T_ref: (K,) reference times.
        Z_ref: (K,) reference fronts.
        max_shift: largest |tau| tried.
        step: resolution of the search.

    Returns:
        ``(tau, residual)``: the best shift and the (K,) residuals Z_sim(T_ref - tau) - Z_ref.
    """
    shifts = np.arange(-max_shift, max_shift + 0.5 * step, step)
    best, best_rms, best_res = 0.0, math.inf, None
    for tau in shifts:
        res = np.interp(T_ref - tau, T_sim, Z_sim) - Z_ref
        rms = float(np.sqrt(np.mean(res**2)))
        if rms < best_rms:
            best, best_rms, best_res = float(tau), rms, res
    return best, best_res


def flux_centreline(
    x: np.ndarray, y: np.ndarray, u: np.ndarray, particle_area: float, edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centreline and thickness of a jet that crosses each vertical line once (u > 0).

    In a column [edges[k], edges[k + 1]) the centreline is the height of the centroid of the
    horizontal mass flux, sum(y u) / sum(u) over the particles moving forward: the line the
    jet's momentum follows, insensitive to slow water on its edges. The thickness is the
    water area in the column over the column's width (the jet's width where it is
    horizontal, at its apex).

    Args:
        x: (N,) particle x, m.
        y: (N,) particle heights, m.
        u: (N,) horizontal velocities, m/s.
        particle_area: rest area of one particle, m^2 (in 3D its rest volume, m^3: the
            thickness is then the jet's cross-section area, m^2).
        edges: (K + 1,) increasing column edges, m.

    Returns:
        ``(centre, thickness)``: (K,) heights in m (NaN in a column without forward flux)
        and (K,) thicknesses in m (cross-section areas in m^2 in 3D).
    """
    k = np.searchsorted(edges, x, side="right") - 1
    inside = (k >= 0) & (k < edges.size - 1)
    n_col = edges.size - 1
    area = np.bincount(k[inside], minlength=n_col) * particle_area
    fwd = inside & (u > 0)
    flux = np.bincount(k[fwd], weights=u[fwd], minlength=n_col)
    moment = np.bincount(k[fwd], weights=u[fwd] * y[fwd], minlength=n_col)
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = np.where(flux > 0, moment / flux, np.nan)
    return centre, area / np.diff(edges)


def top_surface_level(horizontal: np.ndarray, y: np.ndarray, spacing: float) -> float:
    """Mean over particle columns of the top particle's height plus half a spacing.

    The free surface as the particle positions show it (against ``water_level``, which
    reads it from the volume ratios J). Columns are the squares (2D: intervals) of side
    ``spacing`` of the floor that hold a particle.

    Args:
        horizontal: (N,) x positions (2D) or (N, 2) (x, z) positions (3D), m.
        y: (N,) heights, m.
        spacing: particle spacing, m.

    Returns:
        The mean surface height, m.
    """
    cols = np.floor(np.asarray(horizontal).reshape(len(y), -1) / spacing).astype(np.int64)
    _, key = np.unique(cols, axis=0, return_inverse=True)
    key = key.reshape(-1)
    top = np.full(key.max() + 1, -np.inf)
    np.maximum.at(top, key, np.asarray(y, dtype=np.float64))
    return float(np.mean(top) + 0.5 * spacing)


def plane_fluxes(
    x: np.ndarray, u: np.ndarray, mass: np.ndarray, edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mass and momentum flux of a flow through vertical planes, averaged over columns.

    In a column [edges[k], edges[k + 1]) the mass flux through a plane x = const, averaged
    over the planes of the column, is sum(m u) / width; the flux of x-momentum
    sum(m u^2) / width. For a steady free jet (no pressure, no horizontal force) both are
    the same in every column: rho q and rho q u (continuity, and Newton along x).

    Args:
        x: (N,) particle x, m.
        u: (N,) particle x velocities, m/s.
        mass: (N,) particle masses, kg (kg/m in 2D).
        edges: (K + 1,) increasing column edges, m.

    Returns:
        ``(mass_flux, momentum_flux)``, each (K,): kg/s and N (per m in 2D).
    """
    k = np.searchsorted(edges, x, side="right") - 1
    ok = (k >= 0) & (k < edges.size - 1)
    mu = np.asarray(mass, dtype=np.float64)[ok] * np.asarray(u, dtype=np.float64)[ok]
    width = np.diff(edges)
    mass_flux = np.bincount(k[ok], weights=mu, minlength=width.size) / width
    momentum_flux = np.bincount(k[ok], weights=mu * u[ok], minlength=width.size) / width
    return mass_flux, momentum_flux


def apic_angular_momentum(
    x: np.ndarray,
    v: np.ndarray,
    mass: np.ndarray,
    C: np.ndarray,
    dx: float,
    origin: np.ndarray,
) -> np.ndarray:
    """Angular momentum of 3D APIC particles about ``origin``, their affine spin included.

    An APIC particle carries the velocity field v + C (x' - x) over its B-spline support, so
    its angular momentum is m (x - o) x v plus the spin of the affine part,
    m eps_abc D_bd C_cd with the inertia-like D = dx^2 / 4 I of quadratic B-splines
    (Jiang et al. 2015, ACM TOG 34(4):51): m dx^2 / 4 times the axial vector of C - C^T,
    (C_zy - C_yz, C_xz - C_zx, C_yx - C_xy). Transfers to and from the grid conserve this sum,
    not the first term alone.

    Args:
        x: (N, 3) positions, m.
        v: (N, 3) velocities, m/s.
        mass: (N,) masses, kg.
        C: (N, 3, 3) APIC affine matrices, 1/s.
        dx: grid cell size, m.
        origin: (3,) the reference point, m.

    Returns:
        (3,) angular momentum, kg m^2/s.
    """
    m = np.asarray(mass, dtype=np.float64)[:, None]
    r = np.asarray(x, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    orbital = (m * np.cross(r, np.asarray(v, dtype=np.float64))).sum(0)
    c = np.asarray(C, dtype=np.float64)
    axial = np.stack([c[:, 2, 1] - c[:, 1, 2], c[:, 0, 2] - c[:, 2, 0], c[:, 1, 0] - c[:, 0, 1]], 1)
    return orbital + 0.25 * dx * dx * (m * axial).sum(0)
