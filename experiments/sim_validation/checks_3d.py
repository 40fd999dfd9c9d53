"""Comparisons of the measured 3D scenes with their references (tolerances in ``reference``).

Each function returns the measured quantities as plain floats (and arrays), normalised so a
tolerance applies directly: ratios to the reference, errors in the reference's units.
"""

from __future__ import annotations

import math

import numpy as np

from .checks import check_dam_break, check_hydrostatics
from .reference import load_martin_moyce
from .scene_3d import Tank3D
from .scene_3d_flow import Flow3D


def check_tank_3d(tank: Tank3D) -> dict[str, float | np.ndarray]:
    """The still tank against p = rho g (H - y) and the EOS; the spheres against Archimedes.

    Args:
        tank: the measured 3D tank.

    Returns:
        ``slope_ratio``, ``profile_max_rel``, ``compression_ratio`` (as the 2D
        ``check_hydrostatics``), ``level_gap_dx`` (level from J minus the particles' top
        surface, in cells), ``fraction_error`` (M,) (submerged fraction minus density ratio),
        ``fixed_force`` (Q,) (over rho g V_sub), ``cells_per_radius``, ``mass_change`` (the
        largest relative change of any env's water mass).
    """
    out: dict[str, float | np.ndarray] = dict(check_hydrostatics(tank))
    out["level_gap_dx"] = (tank.level - tank.level_geometric) / tank.dx
    out["fraction_error"] = tank.fractions - tank.ratios
    out["fixed_force"] = tank.fixed_force
    out["cells_per_radius"] = tank.radius / tank.dx
    out["mass_change"] = float(np.abs(tank.mass_change).max())
    return out


def check_flow_3d(flow: Flow3D) -> dict[str, float]:
    """The 3D flows against Martin & Moyce, ballistics, continuity and conservation.

    Args:
        flow: the measured flows.

    Returns:
        Collapse: ``shift``, ``shifted_max``, ``raw_max``, ``shifted_rms`` (as the 2D
        ``check_dam_break``), ``span_spread`` (largest difference of the z-slices' fronts,
        in a), ``vz_rms``. Jets: ``rise_ratio`` and ``g_ratio`` (Bernoulli fit over
        v^2 / (2 g) and g), ``head_ratio``, ``apex_error`` (centreline apex over the ballistic
        one, minus 1), ``centre_dev_w`` (in outlet diameters), ``mass_flux_dev`` and
        ``momentum_flux_dev`` (largest relative deviation from the second column to the apex),
        ``area_ratio`` (apex cross-section over pi w^2 / (4 cos a)). Conservation:
        ``dam_mass_change``, ``dam_outside``, ``jet_mass_error`` (largest over the jets of
        the mass over rho q t, minus 1), ``momentum_error`` and ``angular_error`` (largest
        change over the run relative to the start), ``angular_error_no_spin``,
        ``ball_momentum_given`` (the fraction of its momentum the sphere gave the water),
        ``ball_angular_given`` (the change of the sphere's angular momentum over the total),
        ``wall_gap_dx``.
    """
    T_ref, Z_ref = load_martin_moyce()
    out = dict(check_dam_break(flow, T_ref, Z_ref))
    out["span_spread"] = float(np.max(np.ptp(flow.Z_slices, axis=1)))
    out["vz_rms"] = flow.vz_rms
    g = flow.speed**2 / (2.0 * flow.rise_ballistic)
    out["rise_ratio"] = flow.rise_bernoulli / flow.rise_ballistic
    out["g_ratio"] = flow.bernoulli_g / g
    out["head_ratio"] = flow.head_apex / flow.rise_ballistic
    out["apex_error"] = flow.centre_apex / flow.apex_ballistic - 1.0
    out["centre_dev_w"] = flow.centre_dev / flow.width
    x_apex = flow.speed**2 * math.sin(2.0 * math.radians(flow.angle)) / (2.0 * g)
    cols = (np.arange(flow.centre_x.size) >= 1) & (flow.centre_x <= x_apex)
    out["mass_flux_dev"] = float(np.max(np.abs(flow.mass_flux[cols] - 1.0)))
    out["momentum_flux_dev"] = float(np.max(np.abs(flow.momentum_flux[cols] - 1.0)))
    out["area_ratio"] = flow.apex_area * math.cos(math.radians(flow.angle))
    out["dam_mass_change"] = flow.dam_mass_change
    out["dam_outside"] = float(flow.dam_outside)
    out["jet_mass_error"] = float(np.max(np.abs(flow.jet_mass - 1.0)))
    P0, L0 = flow.momentum[0], flow.angular[0]
    out["momentum_error"] = float(np.max(np.linalg.norm(flow.momentum - P0, axis=1)) / norm(P0))
    out["angular_error"] = float(np.max(np.linalg.norm(flow.angular - L0, axis=1)) / norm(L0))
    drift = np.linalg.norm(flow.angular_no_spin - flow.angular_no_spin[0], axis=1)
    out["angular_error_no_spin"] = float(np.max(drift) / norm(flow.angular_no_spin[0]))
    out["ball_momentum_given"] = 1.0 - norm(flow.ball_momentum[-1]) / norm(flow.ball_momentum[0])
    out["ball_angular_given"] = norm(flow.ball_angular[-1] - flow.ball_angular[0]) / norm(L0)
    out["wall_gap_dx"] = flow.wall_gap / flow.dx
    return out


def norm(v: np.ndarray) -> float:
    """Euclidean norm as a float."""
    return float(np.linalg.norm(v))
