"""The validation measurements on synthetic particle sets with known answers.

The scene checks (tests/sim/test_validation.py) are only as good as the measurements they use;
here each measurement of experiments/sim_validation/ meets a configuration whose answer is
known in closed form: a rectangle of particles has its front at its edge, a segment of known
depth has its textbook area, a linear J profile gives back rho g, and so on.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.sim.validation_loader import validation_module

ROOT = Path(__file__).resolve().parents[2]


metrics = validation_module("metrics")
reference = validation_module("reference")


def _lattice(lo, hi, spacing):
    """Particles on a square lattice filling [lo, hi], one per spacing^2 (cell centres)."""
    xs = lo[0] + spacing * (np.arange(round((hi[0] - lo[0]) / spacing)) + 0.5)
    ys = lo[1] + spacing * (np.arange(round((hi[1] - lo[1]) / spacing)) + 0.5)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return gx.ravel(), gy.ravel()


def test_martin_moyce_table_matches_the_shared_copy():
    T, Z = reference.load_martin_moyce()
    assert T.shape == Z.shape == (15,)
    assert np.all(np.diff(T) > 0) and np.all(np.diff(Z) > 0)
    assert (T[0], Z[0], T[-1], Z[-1]) == (0.41, 1.11, 3.33, 4.11)
    shared = ROOT.parent / "shared" / "data" / "martin_moyce_1952_front.csv"
    if shared.is_file():  # the workspace copy the issue cites; absent on a clean clone
        T2, Z2 = reference.load_martin_moyce(shared)
        np.testing.assert_array_equal(T, T2)
        np.testing.assert_array_equal(Z, Z2)


@pytest.mark.parametrize("spacing", [0.0025, 0.00125, 0.000625])
def test_front_of_a_rectangle_is_its_edge_at_any_resolution(spacing):
    a = 0.05
    x, y = _lattice((0.01, 0.0), (0.01 + 1.7 * a, 0.3 * a), spacing)
    z = metrics.surge_front(x, y, spacing**2, a, wall_x=0.01, floor_y=0.0)
    assert z == pytest.approx(1.7, abs=1e-9)


def test_front_ignores_a_lone_droplet_and_the_splash_above_the_layer():
    a, s = 0.05, 0.001
    x, y = _lattice((0.0, 0.0), (2.0 * a, 0.2 * a), s)
    x = np.concatenate([x, [3.0 * a], np.full(200, 2.8 * a)])  # a droplet; a tall sheet
    y = np.concatenate([y, [0.001], np.linspace(0.6 * a, 1.5 * a, 200)])
    assert metrics.surge_front(x, y, s * s, a, 0.0, 0.0) == pytest.approx(2.0, abs=1e-9)


def test_front_of_a_thin_wedge_is_where_it_gets_thick_enough():
    # a wedge h(x) = 0.2a (1 - x/(2a)) on top of nothing: thickness 0.05a at x = 1.5a
    a, s = 0.05, 0.0002
    x, y = _lattice((0.0, 0.0), (2.0 * a, 0.2 * a), s)
    keep = y < 0.2 * a * (1.0 - x / (2.0 * a))
    for window in (0.25, 0.06):  # the window mean of h reaches 0.05a at 1.5a + window/2
        z = metrics.surge_front(x[keep], y[keep], s * s, a, 0.0, 0.0, window=window)
        assert z == pytest.approx(1.5 + window / 2, abs=0.01)


def test_front_without_water_on_the_floor_is_zero():
    assert metrics.surge_front(np.array([0.1]), np.array([1.0]), 1e-6, 0.05, 0.0, 0.0) == 0.0
    with pytest.raises(ValueError, match="a and particle_area"):
        metrics.surge_front(np.zeros(1), np.zeros(1), 1e-6, 0.0, 0.0, 0.0)


def test_pressure_profile_of_an_ideal_hydrostatic_column_gives_rho_g():
    rho, g, K, H = 1000.0, 9.81, 4.0e5, 0.1
    y = np.linspace(0.0, H, 2001)
    j = 1.0 / (1.0 + rho * g * (H - y) / K)  # the EOS inverted for p = rho g (H - y)
    p = metrics.pressure_from_j(j, K)
    centres, means = metrics.binned_profile(y, p, 0.0, H, 10)
    slope = np.polyfit(centres, means, 1)[0]
    assert slope == pytest.approx(-rho * g, rel=1e-6)
    assert metrics.pressure_from_j(np.array([1.0]), K)[0] == 0.0


def test_binned_profile_leaves_empty_layers_nan():
    c, m = metrics.binned_profile(np.array([0.05, 0.06]), np.array([1.0, 3.0]), 0.0, 0.4, 4)
    assert c.tolist() == pytest.approx([0.05, 0.15, 0.25, 0.35])
    assert m[0] == 2.0 and np.isnan(m[1:]).all()


def test_water_level_of_a_flat_pool_with_compression():
    s = 0.001
    x, _ = _lattice((0.0, 0.0), (0.2, 0.08), s)
    j = np.full(x.size, 0.99)
    assert metrics.water_level(x, j, s * s, 0.05, 0.1, 0.0) == pytest.approx(0.08 * 0.99, rel=1e-9)
    with pytest.raises(ValueError, match="x_hi > x_lo"):
        metrics.water_level(x, j, s * s, 0.1, 0.1, 0.0)


@pytest.mark.parametrize(
    ("depth", "fraction"),
    [(0.0, 0.0), (1.0, 0.5), (2.0, 1.0), (3.0, 1.0), (1.0 - math.sqrt(0.5), None)],
)
def test_submerged_fraction_of_circular_segments(depth, fraction):
    R = 1.0
    f = metrics.submerged_fraction(center_y=R, radius=R, surface_y=depth)
    if fraction is None:  # chord at 45 degrees: segment = R^2 (pi/4 - 1/2)
        fraction = (math.pi / 4 - 0.5) / math.pi
    assert f == pytest.approx(fraction, abs=1e-12)


def test_equilibrium_depth_inverts_the_segment_area():
    for s in (0.2, 0.5, 0.8):
        h = metrics.equilibrium_depth_fraction(s)
        assert metrics.submerged_fraction(1.0, 1.0, 2.0 * h) == pytest.approx(s, abs=1e-9)
    assert metrics.equilibrium_depth_fraction(0.5) == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(ValueError, match="density_ratio"):
        metrics.equilibrium_depth_fraction(1.0)


def test_top_height_is_a_mass_quantile_robust_to_strays():
    y = np.concatenate([np.linspace(0.0, 1.0, 1001), [5.0]])  # one stray particle at 5 m
    assert metrics.top_height(y, 1e-4, 5e-4) == pytest.approx(0.996, abs=1e-9)
    assert metrics.top_height(np.array([]), 1e-4, 1e-3) == -math.inf


def test_best_time_shift_recovers_a_known_lead():
    T = np.linspace(0.0, 4.0, 401)
    T_ref, Z_ref = reference.load_martin_moyce()
    Z_sim = np.interp(T + 0.3, T_ref, Z_ref, left=1.0)  # the reference, 0.3 ahead
    shift, residual = metrics.best_time_shift(T, Z_sim, T_ref[1:-1], Z_ref[1:-1])
    assert shift == pytest.approx(0.3, abs=0.006)
    assert np.abs(residual).max() < 0.02


def test_control_volume_force_of_a_jet_stopped_in_the_box():
    # a jet of width w and speed V entering through the floor of the box and ending inside
    # it: with g = 0 the body in the box takes the whole momentum flux rho V^2 w
    s, w, V = 0.001, 0.02, 2.0
    x, y = _lattice((-w / 2, -0.02), (w / 2, 0.01), s)
    pos = np.stack([x, y], 1)
    vel = np.tile([0.0, V], (x.size, 1))
    m = reference.RHO_WATER * s * s
    box = (-0.05, 0.05, 0.0, 0.05)
    f = metrics.control_volume_force(pos, vel, m, box, band=0.004, g=0.0)
    assert f == pytest.approx(reference.RHO_WATER * V**2 * w, rel=0.02)
    # a jet that passes straight through carries its momentum out again: no force
    x, y = _lattice((-w / 2, -0.02), (w / 2, 0.07), s)
    pos, vel = np.stack([x, y], 1), np.tile([0.0, V], (x.size, 1))
    assert (
        abs(metrics.control_volume_force(pos, vel, m, box, 0.004, 0.0))
        < 1e-6 * reference.RHO_WATER * V**2 * w
    )
    # water at rest inside the box: its weight
    x, y = _lattice((-0.01, 0.01), (0.01, 0.03), s)
    pos = np.stack([x, y], 1)
    f = metrics.control_volume_force(pos, np.zeros_like(pos), m, box, 0.004, 9.81)
    assert f == pytest.approx(-reference.RHO_WATER * 9.81 * 0.02 * 0.02, rel=1e-9)


def test_control_volume_force_counts_the_pressure_under_a_resting_column():
    # water at rest from y = -0.02 to the surface at 0.03, hydrostatic J; the box floor at
    # y = 0 cuts it: the pressure on the floor carries the weight inside, no body force left
    s, w, K, g = 0.0005, 0.02, 1.0e5, 9.81
    x, y = _lattice((-w / 2, -0.02), (w / 2, 0.03), s)
    j = 1.0 / (1.0 + reference.RHO_WATER * g * (0.03 - y) / K)
    pos = np.stack([x, y], 1)
    m = reference.RHO_WATER * s * s
    box = (-0.05, 0.05, 0.0, 0.05)
    weight_only = metrics.control_volume_force(pos, np.zeros_like(pos), m, box, 0.004, g)
    assert weight_only == pytest.approx(-reference.RHO_WATER * g * 0.03 * w, rel=1e-9)
    f = metrics.control_volume_force(pos, np.zeros_like(pos), m, box, 0.004, g, j, K)
    assert abs(f) < 0.01 * abs(weight_only)


def test_flux_centreline_of_a_band_with_a_sheared_profile():
    # a horizontal band 0.1 <= y < 0.2 with u growing linearly in y: the flux centroid sits
    # above the geometric middle, at the closed form int y u dy / int u dy
    spacing = 0.001
    x, y = _lattice((0.0, 0.1), (0.04, 0.2), spacing)
    u = y - 0.05  # m/s, from 0.05 to 0.15
    u = np.concatenate([u, [-1.0]])  # one backward particle: not counted in the flux
    x, y = np.concatenate([x, [0.005]]), np.concatenate([y, [0.5]])
    edges = np.array([0.0, 0.01, 0.02, 0.04, 0.05])
    centre, thickness = metrics.flux_centreline(x, y, u, spacing**2, edges)
    lo, hi = 0.1, 0.2
    exact = ((hi**3 - lo**3) / 3 - 0.05 * (hi**2 - lo**2) / 2) / (
        (hi**2 - lo**2) / 2 - 0.05 * (hi - lo)
    )
    np.testing.assert_allclose(centre[:3], exact, atol=1e-5)
    assert np.isnan(centre[3])  # an empty column
    np.testing.assert_allclose(thickness[1:3], 0.1, rtol=1e-9)
    assert thickness[0] == pytest.approx(0.1 + spacing**2 / 0.01, rel=1e-9)  # + the stray
    assert thickness[3] == 0.0
