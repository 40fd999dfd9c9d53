"""References and tolerances of the solver validation.

The Martin & Moyce (1952) surge-front table is embedded verbatim so the check runs on a clean
clone; the tolerances of every check (used by the tests and by the script's verdicts) sit here
with the reasons for their size (docs/sim_validation.md discusses each).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

RHO_WATER = 1000.0  # kg/m^3, rest density of water (DESIGN.md)

# Martin & Moyce (1952), Phil. Trans. R. Soc. Lond. A 244:312-324, doi:10.1098/rsta.1952.0006,
# Tables 2 and 6: collapse of a column of width a and height 2a (n^2 = 2), a = 2.25 in.
# Z = z/a (front from the back wall) against T = t sqrt(2g/a). Kept here verbatim (the
# project's shared/data/martin_moyce_1952_front.csv, which lies outside the repository) so the
# check runs on a clean clone; a test compares the two when the shared copy is present.
MARTIN_MOYCE_CSV = """\
T,Z
0.41,1.11
0.84,1.22
1.19,1.44
1.43,1.67
1.63,1.89
1.83,2.11
1.98,2.33
2.20,2.56
2.32,2.78
2.51,3.00
2.65,3.22
2.83,3.44
2.98,3.67
3.11,3.89
3.33,4.11
"""
MARTIN_MOYCE_A = 0.05715  # m, the experiment's column width a (2.25 in)
MARTIN_MOYCE_T_ORIGIN_UNCERTAINTY = 0.2  # in T: the gate release time is uncertain by this


def load_martin_moyce(path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read the surge-front table of Martin & Moyce (1952) for the column of height 2a.

    Args:
        path: a CSV with a ``T,Z`` header and optional ``#`` comment lines; default the copy
            embedded in this module.

    Returns:
        ``(T, Z)``, each (K,) float64: dimensionless time t sqrt(2g/a) and front z/a.
    """
    source = Path(path).read_text() if path is not None else MARTIN_MOYCE_CSV
    lines = [ln for ln in source.splitlines() if ln.strip() and not ln.startswith("#")]
    if lines[0].replace(" ", "") != "T,Z":
        raise ValueError(f"expected the header T,Z in the Martin & Moyce table, got {lines[0]!r}")
    data = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)
    if data.shape[1] != 2:
        raise ValueError(f"expected two columns T,Z in the Martin & Moyce table, got {data.shape}")
    return data[:, 0], data[:, 1]


# Dam break: inviscid slip-wall simulations lead the experiment (gate opening time, floor
# friction and the 0.2-in-T uncertainty of the experiment's time origin): allowed shift of the
# origin 0..0.5 in T; after it, the front within 0.15 a (front-definition ambiguity ~0.05 a,
# reading the 1952 table ~0.05 a, a few particle spacings at 10 cells per a).
DAM_SHIFT_RANGE = (0.0, 0.5)
DAM_SHIFTED_TOL = 0.15
DAM_RAW_TOL = 0.6
# Hydrostatics: weak compressibility and the grid (a layer is ~1/8 of the depth at 8 cells).
HYDRO_SLOPE_TOL = 0.05
HYDRO_PROFILE_TOL = 0.08
HYDRO_COMPRESSION_TOL = 0.10
# Archimedes: the free surface and the fluid-ball interface are each resolved to ~dx/4; the
# submerged depth to ~dx/2 gives a fraction error ~(2/pi)(dx/2)/R ~ 0.08 at R = 4 dx.
ARCHIMEDES_TOL = 0.08
# A fixed ball's force against rho g A_sub: the solver's ball skin is calibrated to ~5 % at
# R = 4 dx, the tank sloshes by a few per cent, and A_sub of the half-submerged ball carries
# the level's uncertainty (dx/8 of level moves it by ~4 % at R = 4 dx).
FIXED_BALL_TOL = 0.12
# Free jet: Mach 0.1 (1 %), emission in rows of one spacing, APIC dissipation: 5 %.
JET_RISE_TOL = 0.05
# The jet head is pushed above v^2/(2g) by the water behind it, which decelerates into it
# (measured: +7..9 %, independent of grid and sound speed); never below the ballistic apex.
JET_HEAD_RANGE = (0.97, 1.15)
# A jet turned by theta pushes with rho q v (1 - cos theta): 1 for a jet leaving sideways,
# 2 for one turned back; water that carries no tension leaves a convex ball early (theta
# ~ 55-65 degrees measured), so the band is 0.4 .. 2.
JET_FORCE_RANGE = (0.4, 2.0)
# The box balance samples fluxes and pressure in bands of 2 cells: ~2 % noise.
JET_CV_TOL = 0.05
# Inclined jet (scene_inclined): the upper edge's apex against a slender incompressible jet,
# v^2 sin^2 a / (2 g) + w / (2 cos a). The slender-jet reference ignores the jet's
# thickness, which at the apex is 0.6 of the radius of curvature u^2 / g of its path at
# 60 degrees (Bernoulli then makes the upper edge slower than the centre, 0.64 against
# 1.0 m/s); measured 0.97-0.98 x, so the band is 0.93 .. 1.03. A jet translated rigidly
# from the nozzle (the upper lip's parabola) would be 0.88 x: outside the band.
INCLINED_EDGE_RANGE = (0.93, 1.03)
# Its centreline (mass-flux centroid of each vertical column) against the nozzle centre's
# parabola, from the nozzle to the apex, in outlet widths w (measured <= 0.05 w, i.e. the
# emission rows of one spacing and the column binning); its apex height within 3 %.
INCLINED_CENTRE_TOL = 0.15
INCLINED_APEX_TOL = 0.03

# ---- 3D (scene_3d, scene_3d_flow): the same laws as in 2D, on the 3D solver. Where a 3D check
# repeats a 2D one it keeps the 2D tolerance above: hydrostatics (HYDRO_*, layers of 2 cells at
# 10-12 cells per depth), a fixed body's force (FIXED_BALL_TOL: for the half-submerged sphere
# dx/8 of level moves V_sub by 3 dx / (16 R), 5 % at R = 4 dx, as the disc's 4 %), the vertical
# jet (JET_RISE_TOL, JET_HEAD_RANGE), the inclined jet's centreline (INCLINED_CENTRE_TOL,
# INCLINED_APEX_TOL) and the collapse (DAM_*: a slab spanning the channel between slip walls
# is the experiment's two-dimensional flow).


def archimedes_tol_3d(cells_per_radius: float) -> float:
    """Tolerance on a floating sphere's submerged volume fraction at R = n dx.

    As in 2D the free surface and the fluid-sphere interface are each resolved to ~dx/4, so
    the submerged depth to ~dx/2; a sphere's volume fraction changes with depth by at most
    3 / (4R) (at its equator), so the fraction is known to 3 dx / (8 R): 0.125 at R = 3 dx,
    0.094 at R = 4 dx.
    """
    return 3.0 / (8.0 * cells_per_radius)


# Across the span of the 3D collapse, the fronts of four z-slices within 0.1 a: two particle
# spacings at 10 cells per a (a slice's front has a quarter of the particles of the whole).
DAM_SPAN_TOL = 0.1
# Its z velocity, which a flow between slip walls does not have: RMS within 5 % of the RMS
# speed (the particle lattice's noise; a real three-dimensional instability would be O(1)).
DAM_VZ_TOL = 0.05
# The inclined jet's fluxes through vertical planes, mass against rho q and x-momentum
# against rho q v cos a: a column of 2 cells holds ~4 emission rows of a jet 3 cells across,
# so one row more or less is ~25 % of a snapshot; the window's ~10 snapshots and the
# columns' mixed phases average it to a few per cent. The first column, which holds the
# nozzle and the rows not yet emitted, is left out.
JET_FLUX_TOL = 0.05
# The jet's cross-section in the column of its apex against continuity, pi w^2 / (4 cos a):
# the 2D check's 15 % on the thickness there.
JET_AREA_TOL = 0.15
# Zero-gravity collision, total linear momentum (fluid + sphere) against its start, relative
# to it. The sphere carries most of it, and every substep recomputes its velocity in float32
# (the 6 x 6 contact solve), rounding its momentum by up to 2^-24 ~ 6e-8: over the run's ~600
# substeps that is sqrt(600) x 6e-8 ~ 1.5e-6 if the roundings are random and at most
# 600 x 6e-8 ~ 3.6e-5 if they all err the same way. A coupling that missed the momentum of
# one contact node per substep would be off by ~1e-2.
MOMENTUM_3D_TOL = 3.6e-5
# Total angular momentum about the centre of mass, the APIC particles' affine spin included
# (metrics.apic_angular_momentum): the transfers conserve it exactly, but a particle that ends
# a substep inside the sphere's skin is moved to its surface, a position fix that changes
# m r x v; within 1e-3 of the start. Without the affine spin the sum drifts by ~1e-2 in the
# same run: the check tells the two apart.
ANGULAR_3D_TOL = 1e-3
# The collision must not touch a wall (no external impulse): no particle nearer a wall than
# 1.5 dx, where its B-spline stencil would reach the wall's nodes.
COLLISION_WALL_GAP = 1.5
