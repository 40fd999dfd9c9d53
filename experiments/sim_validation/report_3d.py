"""The 3D validation table: one row per check with its verdict (tolerances of ``reference``).

Each row is (check, reference, measured, tolerance, verdict), as in ``report``; the verdicts
apply the same tolerances the tests assert.
"""

from __future__ import annotations

import math

import numpy as np

from .checks_3d import check_flow_3d, check_tank_3d
from .reference import (
    ANGULAR_3D_TOL,
    COLLISION_WALL_GAP,
    DAM_RAW_TOL,
    DAM_SHIFT_RANGE,
    DAM_SHIFTED_TOL,
    DAM_SPAN_TOL,
    DAM_VZ_TOL,
    FIXED_BALL_TOL,
    HYDRO_COMPRESSION_TOL,
    HYDRO_PROFILE_TOL,
    HYDRO_SLOPE_TOL,
    INCLINED_APEX_TOL,
    INCLINED_CENTRE_TOL,
    JET_AREA_TOL,
    JET_FLUX_TOL,
    JET_HEAD_RANGE,
    JET_RISE_TOL,
    MOMENTUM_3D_TOL,
    archimedes_tol_3d,
)
from .scene_3d import Tank3D
from .scene_3d_flow import Flow3D


def verdict(ok: bool) -> str:
    """The table's verdict word."""
    return "pass" if ok else "FAIL"


def rows_tank_3d(tanks: list[Tank3D]) -> list[tuple[str, ...]]:
    """Table rows of the 3D tanks: hydrostatics, EOS, spheres, mass.

    Args:
        tanks: the measured tanks, coarse to fine.

    Returns:
        Rows (check, reference, measured, tolerance, verdict).
    """
    rows = []
    for t in tanks:
        c = check_tank_3d(t)
        n_h, n_r = round(t.depth / t.dx), c["cells_per_radius"]
        ok = abs(c["slope_ratio"] - 1) <= HYDRO_SLOPE_TOL
        ok = ok and c["profile_max_rel"] <= HYDRO_PROFILE_TOL
        rows.append(
            (
                f"3D hydrostatics, {n_h} cells/H",
                "-dp/dy = rho g, p = rho g (H - y)",
                f"slope {c['slope_ratio']:.3f} rho g, layers within {c['profile_max_rel']:.3f}",
                f"{HYDRO_SLOPE_TOL}, {HYDRO_PROFILE_TOL}",
                verdict(ok),
            )
        )
        ok = abs(c["compression_ratio"] - 1) <= HYDRO_COMPRESSION_TOL
        ok = ok and abs(c["level_gap_dx"]) <= 0.25
        rows.append(
            (
                f"3D EOS compression, {n_h} cells/H",
                "1 - <J> = rho g H / (2K)",
                f"{1 - t.mean_j:.2e} = {c['compression_ratio']:.3f} x predicted; level(J) - "
                f"level(x) = {c['level_gap_dx']:+.2f} dx",
                f"{HYDRO_COMPRESSION_TOL}, 0.25 dx",
                verdict(ok),
            )
        )
        tol = archimedes_tol_3d(n_r)
        ok = bool(np.all(np.abs(c["fraction_error"]) <= tol) and np.all(t.ball_speed < 0.02))
        rows.append(
            (
                f"Archimedes, sphere R = {n_r:.0f} dx",
                "submerged volume fraction = " + ", ".join(f"{r:.1f}" for r in t.ratios),
                ", ".join(f"{f:.3f}" for f in t.fractions)
                + f"; moving at up to {1e3 * t.ball_speed.max():.1f} mm/s",
                f"{tol:.3f} (3 dx / 8R); < 20 mm/s",
                verdict(ok),
            )
        )
        names = ", ".join("half" if f <= 0.5 else "full" for f in t.fixed_submersion)
        rows.append(
            (
                f"fixed sphere, R = {n_r:.0f} dx",
                f"F = rho g V_sub ({names})",
                ", ".join(f"{f:.3f}" for f in t.fixed_force) + " x Archimedes",
                f"{FIXED_BALL_TOL}",
                verdict(bool(np.all(np.abs(t.fixed_force - 1) <= FIXED_BALL_TOL))),
            )
        )
        rows.append(
            (
                f"3D mass, closed tank, R = {n_r:.0f} dx",
                "sum of particle masses constant",
                f"largest relative change {c['mass_change']:.1e}",
                "0 (exact)",
                verdict(c["mass_change"] == 0.0),
            )
        )
    return rows


def rows_flow_3d(flows: list[Flow3D]) -> list[tuple[str, ...]]:
    """Table rows of the 3D flows: collapse, jets, collision, mass, determinism.

    Args:
        flows: the measured flows, coarse to fine.

    Returns:
        Rows (check, reference, measured, tolerance, verdict).
    """
    rows = []
    for f in flows:
        c = check_flow_3d(f)
        n_a, n_w = f.cells_per_a, round(f.width / f.dx)
        span = f"{f.span / f.a:.1f} a"
        ok = DAM_SHIFT_RANGE[0] <= c["shift"] <= DAM_SHIFT_RANGE[1]
        ok = ok and c["shifted_max"] <= DAM_SHIFTED_TOL and c["raw_max"] <= DAM_RAW_TOL
        rows.append(
            (
                f"3D column collapse, {n_a} cells/a, span {span}",
                "Martin & Moyce 1952 z/a(T)",
                f"lead {c['shift']:.2f} in T; after it max abs(dZ) {c['shifted_max']:.3f}, "
                f"raw max {c['raw_max']:.2f}",
                f"shift in {DAM_SHIFT_RANGE}, max {DAM_SHIFTED_TOL}, raw {DAM_RAW_TOL}",
                verdict(ok),
            )
        )
        ok = c["span_spread"] <= DAM_SPAN_TOL and c["vz_rms"] <= DAM_VZ_TOL
        rows.append(
            (
                f"3D collapse across the span, {n_a} cells/a",
                "2D flow between slip walls: equal fronts in z, v_z = 0",
                f"4 z-slices' fronts within {c['span_spread']:.3f} a; rms v_z "
                f"{c['vz_rms']:.4f} of rms speed",
                f"{DAM_SPAN_TOL} a, {DAM_VZ_TOL}",
                verdict(ok),
            )
        )
        ok = abs(c["rise_ratio"] - 1) <= JET_RISE_TOL and abs(c["g_ratio"] - 1) <= JET_RISE_TOL
        ok = ok and JET_HEAD_RANGE[0] <= c["head_ratio"] <= JET_HEAD_RANGE[1]
        rows.append(
            (
                f"3D vertical jet, {n_w} cells/outlet",
                f"rise v^2/(2g) = {f.rise_ballistic:.4f} m",
                f"Bernoulli fit {f.rise_bernoulli:.4f} m (g' = {f.bernoulli_g:.2f}); head apex "
                f"{f.head_apex:.4f} m = {c['head_ratio']:.3f} x",
                f"{JET_RISE_TOL}; head in {JET_HEAD_RANGE}",
                verdict(ok),
            )
        )
        ok = abs(c["apex_error"]) <= INCLINED_APEX_TOL and c["centre_dev_w"] <= INCLINED_CENTRE_TOL
        rows.append(
            (
                f"3D inclined jet {f.angle:.0f} deg, {n_w} cells/outlet: centreline",
                f"ballistic, apex v^2 sin^2 a/(2g) = {f.apex_ballistic:.4f} m",
                f"apex {f.centre_apex:.4f} m ({c['apex_error']:+.3f}); max abs(dev) "
                f"{c['centre_dev_w']:.3f} w to the apex",
                f"apex {INCLINED_APEX_TOL}; {INCLINED_CENTRE_TOL} w",
                verdict(ok),
            )
        )
        ok = c["mass_flux_dev"] <= JET_FLUX_TOL and c["momentum_flux_dev"] <= JET_FLUX_TOL
        ok = ok and abs(c["area_ratio"] - 1) <= JET_AREA_TOL
        rows.append(
            (
                f"3D inclined jet {f.angle:.0f} deg, {n_w} cells/outlet: fluxes",
                "mass rho q, x-momentum rho q v cos a; area pi w^2/(4 cos a) at the apex",
                f"within {c['mass_flux_dev']:.3f}, {c['momentum_flux_dev']:.3f} to the apex; "
                f"area {c['area_ratio']:.3f} x",
                f"{JET_FLUX_TOL}; area {JET_AREA_TOL}",
                verdict(ok),
            )
        )
        rows.append(
            (
                f"3D inclined jet {f.angle:.0f} deg, {n_w} cells/outlet: upper edge",
                "(no closed form: the cross-section's shape is free)",
                f"apex {f.edge_apex:.4f} m = {f.edge_apex / f.apex_ballistic:.3f} x the "
                f"centre's (round section {_edge(f, 0.5) / f.apex_ballistic:.3f} x, widened "
                f"in-plane {_edge(f, 1.0) / f.apex_ballistic:.3f} x, rigid lip "
                f"{_edge(f, -1.0) / f.apex_ballistic:.3f} x)",
                "(reported)",
                "-",
            )
        )
        ok = c["momentum_error"] <= MOMENTUM_3D_TOL and c["wall_gap_dx"] > COLLISION_WALL_GAP
        rows.append(
            (
                "zero-g collision: momentum",
                "fluid + sphere momentum conserved (f32 rounding)",
                f"max abs(dP) {c['momentum_error']:.1e} of P0; the sphere gave "
                f"{c['ball_momentum_given']:.0%}; wall gap {c['wall_gap_dx']:.1f} dx",
                f"{MOMENTUM_3D_TOL:.1e}; gap > {COLLISION_WALL_GAP} dx",
                verdict(ok),
            )
        )
        rows.append(
            (
                "zero-g collision: angular momentum",
                "about the centre of mass, APIC affine spin included",
                f"max abs(dL) {c['angular_error']:.1e} of L0 (without the spin "
                f"{c['angular_error_no_spin']:.1e}); the sphere's L changed by "
                f"{c['ball_angular_given']:.0%}",
                f"{ANGULAR_3D_TOL:.0e}",
                verdict(c["angular_error"] <= ANGULAR_3D_TOL),
            )
        )
        ok = c["dam_mass_change"] == 0.0 and c["dam_outside"] == 0.0
        ok = ok and c["jet_mass_error"] <= f.jet_row_mass
        rows.append(
            (
                f"3D mass, closed channel, {n_a} cells/a",
                "collapse: mass constant, none outside; jets: M = rho q t",
                f"collapse change {c['dam_mass_change']:.1e}, {c['dam_outside']:.0f} outside; "
                f"jets within {c['jet_mass_error']:.4f}",
                f"exact; one row ({f.jet_row_mass:.4f})",
                verdict(ok),
            )
        )
        equal = f.replay_equal
        rows.append(
            (
                "determinism, one CPU thread",
                "the collision cleared, rebuilt, rerun alone: bitwise equal",
                "not run (more than one thread)" if equal is None else f"bitwise equal: {equal}",
                "bitwise",
                "-" if equal is None else verdict(bool(equal)),
            )
        )
    return rows


def _edge(f: Flow3D, power: float) -> float:
    """The inclined jet's upper edge at the apex if its section were widened as (cos a)^-p.

    ``power`` 0.5: a round section of the area pi w^2 / (4 cos a) continuity gives it; 1: all
    the widening in the plane of the jet (the 2D slender jet); -1: the nozzle's section
    carried rigidly (the upper lip's own parabola, apex + (w / 2) cos a).
    """
    return f.apex_ballistic + 0.5 * f.width * math.cos(math.radians(f.angle)) ** -power
