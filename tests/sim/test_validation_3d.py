"""The 3D solver against physical laws and an experiment, on coarse grids (CI-sized).

Each scene test compares a measurement of experiments/sim_validation/ (``scene_3d``,
``scene_3d_flow``) with an external reference: the hydrostatic law and the equation of state,
Archimedes' principle for spheres, the ballistic rise and path of free jets with continuity,
conservation of momentum and angular momentum in a zero-gravity collision, Martin & Moyce's
(1952) surge front for a column spanning the channel, mass conservation in a closed box and
bitwise reproducibility. The tolerances and their reasons are in
experiments/sim_validation/reference.py and docs/sim_validation.md ("3D").

A 3D solver compiles for about a minute on a CPU and runs cheaply, so the scenes run once, in
``validate_sim.py --dim 3 --coarse`` in a subprocess on one CPU thread (the determinism check
needs it; the test process's Taichi runtime uses every core), which records them for the
tests: two solver compilations in all. The measurement functions that 3D adds are tested first,
on synthetic particle sets with known answers.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.sim.validation_loader import validation_module

ROOT = Path(__file__).resolve().parents[2]

metrics = validation_module("metrics")
reference = validation_module("reference")
record = validation_module("record")
checks_3d = validation_module("checks_3d")
scene_3d = validation_module("scene_3d")
scene_3d_flow = validation_module("scene_3d_flow")
RHO, G = reference.RHO_WATER, 9.81


def _lattice3(lo, hi, s):
    """Particles at the centres of the cubes of side s filling [lo, hi] (3D)."""
    axes = [lo[k] + s * (np.arange(round((hi[k] - lo[k]) / s)) + 0.5) for k in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


# ------------------------------------------------------------------ measurements (synthetic)
@pytest.mark.parametrize(("t", "fraction"), [(0.0, 0.0), (0.25, 0.15625), (0.5, 0.5), (1.0, 1.0)])
def test_submerged_fraction_of_spherical_caps(t, fraction):
    # cap of depth h = 2 R t: pi h^2 (3R - h) / 3 over 4/3 pi R^3; t = 1/4 gives 5/32
    R = 0.02
    f = metrics.submerged_fraction(center_y=R, radius=R, surface_y=2 * R * t, dim=3)
    assert f == pytest.approx(fraction, abs=1e-12)


def test_equilibrium_depth_of_a_sphere_inverts_the_cap_volume():
    for s in (0.3, 0.5, 0.7):
        t = metrics.equilibrium_depth_fraction(s, dim=3)
        assert metrics.submerged_fraction(1.0, 1.0, 2.0 * t, dim=3) == pytest.approx(s, abs=1e-9)
    assert metrics.equilibrium_depth_fraction(0.3, dim=3) != pytest.approx(
        metrics.equilibrium_depth_fraction(0.3), abs=1e-3
    )


def test_water_level_and_top_surface_of_a_flat_3d_pool():
    s, H = 0.002, 0.05
    x = _lattice3((0.0, 0.0, 0.0), (0.06, H, 0.04), s)
    j = np.full(len(x), 0.99)
    vol = np.full(len(x), s**3)
    level = metrics.water_level(x[:, [0, 2]], j, vol, (0.01, 0.0), (0.05, 0.03), 0.0)
    assert level == pytest.approx(H * 0.99, rel=1e-9)
    assert metrics.top_surface_level(x[:, [0, 2]], x[:, 1], s) == pytest.approx(H, abs=1e-12)
    with pytest.raises(ValueError, match="x_hi > x_lo"):
        metrics.water_level(x[:, [0, 2]], j, vol, (0.01, 0.02), (0.05, 0.02), 0.0)


def test_front_of_a_3d_slab_is_its_edge():
    # a slab of width 1.7 a spanning z: each particle stands for s^3 / span in the x-y plane
    a, s, span = 0.05, 0.0025, 0.04
    x = _lattice3((0.0, 0.0, 0.0), (1.7 * a, 0.3 * a, span), s)
    z = metrics.surge_front(x[:, 0], x[:, 1], s**3 / span, a, 0.0, 0.0, spacing=s)
    assert z == pytest.approx(1.7, abs=1e-9)


def test_plane_fluxes_of_a_uniform_jet():
    # a square jet of side w moving at u through columns: mass flux rho w^2 u, momentum u times it
    s, w, u = 0.001, 0.01, 1.5
    x = _lattice3((0.0, 0.0, 0.0), (0.05, w, w), s)
    mass = np.full(len(x), RHO * s**3)
    mf, pf = metrics.plane_fluxes(x[:, 0], np.full(len(x), u), mass, np.linspace(0.0, 0.05, 6))
    np.testing.assert_allclose(mf, RHO * w * w * u, rtol=1e-9)
    np.testing.assert_allclose(pf, RHO * w * w * u * u, rtol=1e-9)


def test_apic_angular_momentum_is_what_the_grid_receives():
    # scatter APIC particles to a quadratic B-spline grid as P2G does and sum x_i x (m_i v_i)
    # over the nodes: the particles' orbital term plus their affine spin gives it exactly
    rng = np.random.default_rng(4)
    dx, n = 0.01, 20
    x = rng.uniform(0.05, 0.15, (n, 3))
    v, C = rng.normal(size=(n, 3)), rng.normal(size=(n, 3, 3)) * 10.0
    m, o = rng.uniform(0.5, 1.5, n), np.array([0.1, 0.05, 0.12])
    L_grid = np.zeros(3)
    for p in range(n):
        X = x[p] / dx
        base = np.floor(X - 0.5)
        fx = X - base
        w = np.stack([0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2])
        for off in np.ndindex(3, 3, 3):
            node = (base + np.array(off)) * dx
            weight = w[off[0], 0] * w[off[1], 1] * w[off[2], 2]
            mom = weight * m[p] * (v[p] + C[p] @ (node - x[p]))
            L_grid += np.cross(node - o, mom)
    L = metrics.apic_angular_momentum(x, v, m, C, dx, o)
    np.testing.assert_allclose(L, L_grid, rtol=1e-10, atol=1e-12)
    orbital = (m[:, None] * np.cross(x - o, v)).sum(0)
    assert np.abs(orbital - L_grid).max() > 1e-4  # the spin term is not negligible here


def test_record_round_trip(tmp_path):
    @dataclasses.dataclass
    class Item:
        a: float
        b: np.ndarray
        c: bool | None
        d: dict

    items = [Item(1.5, np.arange(3.0), None, {"k": np.ones(2)}), Item(2.0, np.eye(2), True, {})]
    record.save_record(tmp_path / "r.npz", {"item": items})
    back = record.load_record(tmp_path / "r.npz", {"item": Item})["item"]
    assert [b.a for b in back] == [1.5, 2.0] and back[0].c is None and back[1].c is True
    np.testing.assert_array_equal(back[1].b, np.eye(2))
    np.testing.assert_array_equal(back[0].d["k"], np.ones(2))


# ------------------------------------------------------------------ the scenes (one subprocess)
@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    out = tmp_path_factory.mktemp("validation3d")
    job = subprocess.run(
        [
            sys.executable,
            str(ROOT / "experiments" / "validate_sim.py"),
            *("--dim", "3", "--coarse", "--threads", "1"),
            *("--out", str(out), "--record", str(out / "rec.npz")),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert job.returncode == 0, job.stderr[-3000:]
    assert (out / "validation_3d.png").is_file()
    classes = {"tank": scene_3d.Tank3D, "flow": scene_3d_flow.Flow3D}
    got = record.load_record(out / "rec.npz", classes)
    return got["tank"][0], got["flow"][0]


@pytest.fixture(scope="module")
def tank(rec):
    return rec[0]


@pytest.fixture(scope="module")
def flow(rec):
    return rec[1]


def test_still_3d_tank_is_hydrostatic_and_follows_the_eos(tank):
    c = checks_3d.check_tank_3d(tank)
    assert abs(c["slope_ratio"] - 1.0) <= reference.HYDRO_SLOPE_TOL, c
    assert c["profile_max_rel"] <= reference.HYDRO_PROFILE_TOL, c
    assert abs(c["compression_ratio"] - 1.0) <= reference.HYDRO_COMPRESSION_TOL, c
    assert abs(c["level_gap_dx"]) <= 0.25, c  # the no-tension cap loses no volume


def test_mass_is_conserved_in_the_closed_boxes(tank, flow):
    assert np.all(tank.mass_change == 0.0)
    assert flow.dam_mass_change == 0.0 and flow.dam_outside == 0
    # the jets' water is what the outlets let out, rho q t, to one emitted row
    np.testing.assert_allclose(flow.jet_mass, 1.0, atol=flow.jet_row_mass)
    assert flow.flags.tolist() == [0, 0, 0, 0]


def test_spheres_start_at_their_archimedes_depth(tank):
    f = [metrics.submerged_fraction(y, tank.radius, tank.depth, 3) for y in tank.release_y]
    np.testing.assert_allclose(f, tank.ratios, atol=1e-9)


def test_sphere_coupling_pushes_up_only(tank):
    # no sideways force on a fixed sphere in still water, and free spheres float, deeper the
    # denser they are
    assert np.all(tank.fixed_side_force < 0.02), tank.fixed_side_force
    assert np.all(np.diff(tank.fractions) > 0) and np.all(tank.fractions < 1.0)


def test_fixed_sphere_feels_archimedes_force(tank):
    # the 2D band; with the disc's skin (0.3 spacings) a sphere felt 0.70 / 0.75 of it here
    # (docs/sim_validation.md, F6), with the sphere's own skin (layout.SKIN_3D) 0.93 / 0.99
    np.testing.assert_allclose(tank.fixed_force, 1.0, atol=reference.FIXED_BALL_TOL)


def test_floating_spheres_stay_at_their_density_ratio(tank):
    # started at their Archimedes depth they stay within the band and nearly still
    assert np.all(tank.ball_speed < 0.02), tank.ball_speed
    tol = reference.archimedes_tol_3d(tank.radius / tank.dx)
    np.testing.assert_allclose(tank.fractions, tank.ratios, atol=tol)


def test_column_collapse_follows_martin_moyce(flow):
    c = checks_3d.check_flow_3d(flow)
    assert reference.DAM_SHIFT_RANGE[0] <= c["shift"] <= reference.DAM_SHIFT_RANGE[1], c
    assert c["shifted_max"] <= reference.DAM_SHIFTED_TOL, c
    assert c["raw_max"] <= reference.DAM_RAW_TOL, c
    assert flow.Z[0] == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.diff(flow.Z) > -0.5 / flow.cells_per_a)


def test_column_collapse_stays_two_dimensional_across_the_span(flow):
    c = checks_3d.check_flow_3d(flow)
    assert c["span_spread"] <= reference.DAM_SPAN_TOL, c
    assert c["vz_rms"] <= reference.DAM_VZ_TOL, c


def test_vertical_3d_jet_rises_to_v2_over_2g(flow):
    c = checks_3d.check_flow_3d(flow)
    assert abs(c["rise_ratio"] - 1.0) <= reference.JET_RISE_TOL, c
    assert abs(c["g_ratio"] - 1.0) <= reference.JET_RISE_TOL, c
    lo, hi = reference.JET_HEAD_RANGE
    assert lo <= c["head_ratio"] <= hi, c


def test_inclined_3d_jet_follows_the_ballistic_parabola(flow):
    c = checks_3d.check_flow_3d(flow)
    assert abs(c["apex_error"]) <= reference.INCLINED_APEX_TOL, c
    assert c["centre_dev_w"] <= reference.INCLINED_CENTRE_TOL, c


def test_inclined_3d_jet_keeps_its_mass_and_momentum_flux_and_widens(flow):
    c = checks_3d.check_flow_3d(flow)
    assert c["mass_flux_dev"] <= reference.JET_FLUX_TOL, c
    assert c["momentum_flux_dev"] <= reference.JET_FLUX_TOL, c
    # continuity: where only v cos a is left the jet's section is 1 / cos a = 2 times the outlet's
    assert abs(c["area_ratio"] - 1.0) <= reference.JET_AREA_TOL, c
    assert flow.apex_area > 1.5  # not the outlet's section carried rigidly along


def test_zero_gravity_collision_conserves_momentum(flow):
    c = checks_3d.check_flow_3d(flow)
    assert c["wall_gap_dx"] > reference.COLLISION_WALL_GAP, c  # no wall took part
    assert c["ball_momentum_given"] > 0.1, c  # the sphere did give the water momentum
    assert c["momentum_error"] <= reference.MOMENTUM_3D_TOL, c


def test_zero_gravity_collision_conserves_angular_momentum(flow):
    c = checks_3d.check_flow_3d(flow)
    assert c["ball_angular_given"] > 0.1, c
    assert c["angular_error"] <= reference.ANGULAR_3D_TOL, c
    # without the particles' affine spin the same sum drifts: the check can tell
    assert c["angular_error_no_spin"] > reference.ANGULAR_3D_TOL, c


def test_one_thread_rerun_is_bitwise_equal(flow):
    assert flow.replay_equal is True


def test_coarse_grids_are_what_the_docs_state(tank, flow):
    assert tank.radius / tank.dx == pytest.approx(3.0)
    assert flow.cells_per_a == 10 and round(flow.width / flow.dx) == 3
    assert math.isfinite(flow.rise_bernoulli)
