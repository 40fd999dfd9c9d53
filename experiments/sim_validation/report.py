"""The validation table: one row per check with its verdict, and the ``--write-doc`` writer.

Each row is (check, reference, measured, tolerance, verdict); the verdicts apply the
tolerances of ``reference``, the same the tests assert.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .checks import check_dam_break, check_hydrostatics
from .reference import (
    ARCHIMEDES_TOL,
    DAM_RAW_TOL,
    DAM_SHIFT_RANGE,
    DAM_SHIFTED_TOL,
    FIXED_BALL_TOL,
    HYDRO_COMPRESSION_TOL,
    HYDRO_PROFILE_TOL,
    HYDRO_SLOPE_TOL,
    INCLINED_APEX_TOL,
    INCLINED_CENTRE_TOL,
    INCLINED_EDGE_RANGE,
    JET_CV_TOL,
    JET_FORCE_RANGE,
    JET_HEAD_RANGE,
    JET_RISE_TOL,
    load_martin_moyce,
)
from .scene_dam import DamBreak
from .scene_inclined import InclinedJet
from .scene_jet import Jet
from .scene_tank import Tank

REPO = Path(__file__).resolve().parents[2]
FIGURES = REPO / "docs" / "figures" / "sim"


def rows_dam(dams: list[DamBreak]) -> list[tuple[str, ...]]:
    """Table rows of the dam breaks: each against Martin & Moyce, then each against the finest.

    Args:
        dams: the simulated fronts, coarse to fine.

    Returns:
        Rows (check, reference, measured, tolerance, verdict).
    """
    T_ref, Z_ref = load_martin_moyce()
    rows = []
    for d in dams:
        c = check_dam_break(d, T_ref, Z_ref)
        ok = (
            DAM_SHIFT_RANGE[0] <= c["shift"] <= DAM_SHIFT_RANGE[1]
            and c["shifted_max"] <= DAM_SHIFTED_TOL
            and c["raw_max"] <= DAM_RAW_TOL
        )
        rows.append(
            (
                f"dam break, {d.cells_per_a} cells/a",
                "Martin & Moyce 1952 z/a(T)",
                f"lead {c['shift']:.2f} in T; after it max abs(dZ) {c['shifted_max']:.3f}, "
                f"raw max {c['raw_max']:.2f}",
                f"shift in {DAM_SHIFT_RANGE}, max {DAM_SHIFTED_TOL}, raw {DAM_RAW_TOL}",
                "pass" if ok else "FAIL",
            )
        )
    if len(dams) > 1:
        fine = np.interp(T_ref, dams[-1].T, dams[-1].Z)
        for d in dams[:-1]:
            change = np.abs(np.interp(T_ref, d.T, d.Z) - fine).max()
            rows.append(
                (
                    f"dam break, {d.cells_per_a} vs {dams[-1].cells_per_a} cells/a",
                    "resolution independence",
                    f"max abs(dZ) {change:.3f}",
                    "(reported)",
                    "-",
                )
            )
    return rows


def ball_table(tanks: list[Tank]) -> list[str]:
    """Markdown rows of the F1 table: R/dx, fixed-ball force ratios, free-ball fractions.

    Args:
        tanks: the measured tanks; those without free balls are left out.

    Returns:
        One Markdown table row per tank.
    """
    return [
        f"| {t.radius / t.dx:.0f} | "
        + " | ".join(f"{f:.3f}" for f in t.fixed_force)
        + " | "
        + " / ".join(f"{f:.3f}" for f in t.fractions)
        + " |"
        for t in tanks
        if t.fractions.size
    ]


def write_doc(doc: Path, table: list[str], ball_rows: list[str], note: str) -> None:
    """Replace the generated blocks of docs/sim_validation.md (between their markers).

    Args:
        doc: the page, with ``<!-- TABLE:BEGIN/END -->`` and ``<!-- F1ROWS:BEGIN/END -->``.
        table: the Markdown lines of the results table.
        ball_rows: the Markdown rows of the F1 table.
        note: the line under the table saying how it was produced.
    """
    replace_blocks(doc, {"TABLE": [*table, "", note], "F1ROWS": ball_rows})


def replace_blocks(doc: Path, blocks: dict[str, list[str]]) -> None:
    """Replace the lines between ``<!-- NAME:BEGIN -->`` and ``<!-- NAME:END -->`` of a page.

    Args:
        doc: the Markdown page.
        blocks: marker name -> the new lines between its markers.

    Raises:
        ValueError: a marker pair is missing (nothing is written then).
    """
    text = doc.read_text()
    for name, lines in blocks.items():
        begin, end = f"<!-- {name}:BEGIN -->", f"<!-- {name}:END -->"
        if begin not in text or end not in text:
            raise ValueError(f"{doc} has no {begin} ... {end} block")
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = head + begin + "\n" + "\n".join(lines) + "\n" + end + tail
    doc.write_text(text)


def rows_tank(tanks: list[Tank]) -> list[tuple[str, ...]]:
    """Table rows of the tanks: hydrostatics, EOS compression, free and fixed balls.

    Args:
        tanks: the measured tanks, coarse to fine.

    Returns:
        Rows (check, reference, measured, tolerance, verdict).
    """
    rows = []
    for t in tanks:
        n = round(t.depth / t.dx)
        c = check_hydrostatics(t)
        ok = abs(c["slope_ratio"] - 1) <= HYDRO_SLOPE_TOL
        ok = ok and c["profile_max_rel"] <= HYDRO_PROFILE_TOL
        rows.append(
            (
                f"hydrostatics, {n} cells/H",
                "-dp/dy = rho g, p = rho g (H - y)",
                f"slope {c['slope_ratio']:.3f} rho g, layers within {c['profile_max_rel']:.3f}",
                f"{HYDRO_SLOPE_TOL}, {HYDRO_PROFILE_TOL}",
                "pass" if ok else "FAIL",
            )
        )
        ok = abs(c["compression_ratio"] - 1) <= HYDRO_COMPRESSION_TOL
        rows.append(
            (
                f"EOS compression, {n} cells/H",
                "1 - <J> = rho g H / (2K)",
                f"{1 - t.mean_j:.2e} = {c['compression_ratio']:.3f} x predicted; level(J) - "
                f"level(x) = {(t.level - t.level_geometric) / t.dx:+.2f} dx",
                f"{HYDRO_COMPRESSION_TOL}, 0.25 dx",
                "pass" if ok and abs(t.level - t.level_geometric) <= 0.25 * t.dx else "FAIL",
            )
        )
        if t.fractions.size == 0:
            continue
        r_dx = t.radius / t.dx
        err = np.abs(t.fractions - t.ratios)
        rows.append(
            (
                f"Archimedes, R = {r_dx:.0f} dx",
                f"submerged fraction = {', '.join(f'{r:.1f}' for r in t.ratios)}",
                ", ".join(f"{f:.3f}" for f in t.fractions),
                f"{ARCHIMEDES_TOL}",
                "pass" if np.all(err <= ARCHIMEDES_TOL) else "FAIL",
            )
        )
        rows.append(
            (
                f"fixed ball, R = {r_dx:.0f} dx",
                "F = rho g A_sub",
                ", ".join(f"{f:.3f}" for f in t.fixed_force) + " x Archimedes",
                f"{FIXED_BALL_TOL}",
                "pass" if np.all(np.abs(t.fixed_force - 1) <= FIXED_BALL_TOL) else "FAIL",
            )
        )
    return rows


def rows_jet(jets: list[Jet]) -> list[tuple[str, ...]]:
    """Table rows of the jets: free-jet rise, force on the fixed ball, hover / fall.

    Args:
        jets: the measured jets, coarse to fine.

    Returns:
        Rows (check, reference, measured, tolerance, verdict).
    """
    rows = []
    for j in jets:
        n = round(j.width / j.dx)
        ok = abs(j.rise_bernoulli / j.rise_ballistic - 1) <= JET_RISE_TOL
        ok = ok and abs(j.bernoulli_g / 9.81 - 1) <= JET_RISE_TOL
        rows.append(
            (
                f"free jet, {n} cells/outlet",
                f"rise v^2/(2g) = {j.rise_ballistic:.4f} m",
                f"Bernoulli fit {j.rise_bernoulli:.4f} m (g' = {j.bernoulli_g:.2f}); head apex "
                f"{j.rise_head:.4f} m = {j.rise_head / j.rise_ballistic:.3f} x",
                f"{JET_RISE_TOL}; head in {JET_HEAD_RANGE}",
                "pass"
                if ok and JET_HEAD_RANGE[0] <= j.rise_head / j.rise_ballistic <= JET_HEAD_RANGE[1]
                else "FAIL",
            )
        )
        ratio = j.force_mean / j.force_ref
        ok = JET_FORCE_RANGE[0] <= ratio <= JET_FORCE_RANGE[1]
        ok = ok and abs(j.force_cv / j.force_mean - 1) <= JET_CV_TOL
        rows.append(
            (
                f"jet on fixed ball, {n} cells/outlet",
                f"rho q v_b = {j.force_ref:.1f} N/m",
                f"{j.force_mean:.1f} N/m = {ratio:.2f} x; box momentum balance {j.force_cv:.1f}",
                f"{JET_FORCE_RANGE}; balance {JET_CV_TOL}",
                "pass" if ok else "FAIL",
            )
        )
        after = j.heights[:, 0] > 0.25
        light, heavy = j.heights[after, 1], j.heights[after, 2]
        ok = light.min() > j.ball_y0 - 0.5 * j.radius and heavy.max() < j.ball_y0 - j.radius
        rows.append(
            (
                f"hover / fall, {n} cells/outlet",
                f"weight {j.weights[0]} / {j.weights[1]} rho q v_b",
                f"light min {light.min() - j.ball_y0:+.4f} m, heavy end "
                f"{heavy[-1] - j.ball_y0:+.4f} m from release",
                "light > -R/2, heavy < -R",
                "pass" if ok else "FAIL",
            )
        )
    return rows


def rows_inclined(jets: list[InclinedJet]) -> list[tuple[str, ...]]:
    """Table rows of the free jets from ``add_emitter``: upper-edge apex and centreline.

    Args:
        jets: the measured jets, coarse to fine.

    Returns:
        Rows (check, reference, measured, tolerance, verdict).
    """
    rows = []
    for j in jets:
        n = round(j.width / j.dx)
        for e, angle in enumerate(j.angles):
            apex, edge = j.apex_ballistic[e], j.edge_apex[e]
            if np.isfinite(j.edge_continuity[e]):
                ratio = edge / j.edge_continuity[e]
                ok = INCLINED_EDGE_RANGE[0] <= ratio <= INCLINED_EDGE_RANGE[1]
                rows.append(
                    (
                        f"inclined jet {angle:.0f} deg, {n} cells/outlet: upper edge",
                        f"v^2 sin^2 a/(2g) + w/(2 cos a) = {j.edge_continuity[e]:.4f} m "
                        f"(rigid lip {j.edge_rigid[e]:.4f})",
                        f"apex {edge:.4f} m = {ratio:.3f} x; {edge / apex:.3f} x the centre's "
                        f"apex; width there {j.apex_thickness[e]:.4f} m (w/cos a "
                        f"{j.width / math.cos(math.radians(angle)):.4f})",
                        f"{INCLINED_EDGE_RANGE}",
                        "pass" if ok else "FAIL",
                    )
                )
                rel = j.centre_apex[e] / apex - 1.0
                dev = j.centre_dev_rise[e] / j.width
                ok = abs(rel) <= INCLINED_APEX_TOL and dev <= INCLINED_CENTRE_TOL
                rows.append(
                    (
                        f"inclined jet {angle:.0f} deg, {n} cells/outlet: centreline",
                        f"ballistic, apex v^2 sin^2 a/(2g) = {apex:.4f} m",
                        f"apex {j.centre_apex[e]:.4f} m ({rel:+.3f}); max abs(dev) {dev:.3f} w "
                        f"to the apex, {j.centre_dev_fall[e] / j.width:.2f} w after it",
                        f"apex {INCLINED_APEX_TOL}; {INCLINED_CENTRE_TOL} w to the apex",
                        "pass" if ok else "FAIL",
                    )
                )
            else:  # vertical: the column's energy and the fountain's head
                ok = abs(j.rise_bernoulli[e] / apex - 1) <= JET_RISE_TOL
                ok = ok and JET_HEAD_RANGE[0] <= edge / apex <= JET_HEAD_RANGE[1]
                rows.append(
                    (
                        f"vertical free jet (emitter), {n} cells/outlet",
                        f"rise v^2/(2g) = {apex:.4f} m",
                        f"Bernoulli fit {j.rise_bernoulli[e]:.4f} m; head apex {edge:.4f} m = "
                        f"{edge / apex:.3f} x, steady {j.edge_steady[e] / apex:.3f} x",
                        f"{JET_RISE_TOL}; head in {JET_HEAD_RANGE}",
                        "pass" if ok else "FAIL",
                    )
                )
    return rows
