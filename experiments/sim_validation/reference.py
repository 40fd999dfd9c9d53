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
