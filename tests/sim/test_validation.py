"""The solver against experiments and physical laws, on coarse grids (CI-sized).

Each test compares a measurement of experiments/sim_validation/ with an external reference:
Martin & Moyce's (1952) dam-break front, the hydrostatic law and the equation of state,
Archimedes' principle, the ballistic rise of a free jet, the momentum flux of a jet on a
ball, and the inclined jet against ballistics and continuity. The tolerances (and why they are
what they are) are in docs/sim_validation.md; the script runs the same scenes on finer grids.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.sim.validation_loader import validation_module

ROOT = Path(__file__).resolve().parents[2]


checks = validation_module("checks")
metrics = validation_module("metrics")
reference = validation_module("reference")
scene_dam = validation_module("scene_dam")
scene_jet = validation_module("scene_jet")
scene_inclined = validation_module("scene_inclined")
scene_tank = validation_module("scene_tank")
scenes = validation_module("scenes")
RHO, G = reference.RHO_WATER, 9.81


# ------------------------------------------------------------------------------ dam break
@pytest.fixture(scope="module")
def dam(taichi_cpu):
    return scene_dam.run_dam_break(cells_per_a=scenes.TEST_GRIDS["dam_cells_per_a"])


def test_dam_break_front_follows_martin_moyce(dam):
    T_ref, Z_ref = reference.load_martin_moyce()
    check = checks.check_dam_break(dam, T_ref, Z_ref)
    # the simulated front leads, as inviscid slip-wall solvers do (docs: gate, friction)
    assert reference.DAM_SHIFT_RANGE[0] <= check["shift"] <= reference.DAM_SHIFT_RANGE[1], check
    assert check["shifted_max"] <= reference.DAM_SHIFTED_TOL, check
    assert check["raw_max"] <= reference.DAM_RAW_TOL, check
    # the front starts at the column's edge and only advances (up to a particle spacing)
    assert dam.Z[0] == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.diff(dam.Z) > -0.5 / dam.cells_per_a)


# ------------------------------------------------------------------ hydrostatics, Archimedes
@pytest.fixture(scope="module")
def tank(taichi_cpu):
    # env 0: the still tank; then free balls of density ratio 0.3 / 0.5 / 0.7 and fixed half /
    # fully submerged balls, all in one batch
    return scene_tank.run_tank(
        ratios=(0.3, 0.5, 0.7), fixed_submersion=(0.5, 1.5), **scenes.TEST_FLOAT
    )


def test_still_tank_pressure_is_hydrostatic(tank):
    check = checks.check_hydrostatics(tank)
    assert abs(check["slope_ratio"] - 1.0) <= reference.HYDRO_SLOPE_TOL, check
    assert check["profile_max_rel"] <= reference.HYDRO_PROFILE_TOL, check


def test_still_tank_compression_is_what_the_eos_predicts(tank):
    check = checks.check_hydrostatics(tank)
    # mean of 1 - J over the depth = rho g H / (2 K) for p = K (1/J - 1), p = rho g (H - y)
    assert abs(check["compression_ratio"] - 1.0) <= reference.HYDRO_COMPRESSION_TOL, check
    # the particles' positions agree with their J: the no-tension cap does not lose volume
    assert abs(tank.level - tank.level_geometric) <= 0.25 * tank.dx, check


def test_fixed_ball_feels_archimedes_force(tank):
    assert tank.radius / tank.dx == pytest.approx(4.0)
    np.testing.assert_allclose(tank.fixed_force, 1.0, atol=reference.FIXED_BALL_TOL)


def test_floating_balls_start_at_their_archimedes_depth(tank):
    # the segment below the surface is the density ratio's (the centre is depth + R - h)
    f = [metrics.submerged_fraction(y, tank.radius, tank.depth) for y in tank.release_y]
    np.testing.assert_allclose(f, tank.ratios, atol=1e-9)


def test_floating_balls_settle_at_their_density_ratio(tank):
    assert np.all(tank.ball_speed < 0.02), tank.ball_speed  # settled
    np.testing.assert_allclose(tank.fractions, tank.ratios, atol=reference.ARCHIMEDES_TOL)
    assert np.all(np.diff(tank.fractions) > 0)  # and a denser ball floats deeper


# ------------------------------------------------------------------------------ jets
@pytest.fixture(scope="module")
def jet(taichi_cpu):
    return scene_jet.run_jet(cells_per_outlet=scenes.TEST_GRIDS["jet_cells_per_outlet"])


def test_free_jet_rises_to_v2_over_2g(jet):
    # energy along the rising column: v_y^2 = v^2 - 2 g h reaches zero at v^2 / (2 g)
    assert jet.rise_bernoulli == pytest.approx(jet.rise_ballistic, rel=reference.JET_RISE_TOL)
    assert jet.bernoulli_g == pytest.approx(G, rel=reference.JET_RISE_TOL)
    # the head apex: ballistic, plus the push of the following water (docs), never less
    lo, hi = reference.JET_HEAD_RANGE
    assert lo * jet.rise_ballistic <= jet.rise_head <= hi * jet.rise_ballistic


def test_jet_force_on_a_fixed_ball_is_the_momentum_flux(jet):
    ratio = jet.force_mean / jet.force_ref
    lo, hi = reference.JET_FORCE_RANGE
    assert lo <= ratio <= hi, (jet.force_mean, jet.force_ref)
    # the solver's fluid-on-ball force balances the momentum flowing through a box around it
    assert jet.force_cv == pytest.approx(jet.force_mean, rel=reference.JET_CV_TOL)


def test_light_ball_hovers_and_heavy_ball_falls(jet):
    t, light, heavy = jet.heights[:, 0], jet.heights[:, 1], jet.heights[:, 2]
    after = t > 0.25  # 0.15 s after release
    assert jet.weights[0] * jet.force_ref < jet.force_mean < jet.weights[1] * jet.force_ref
    assert np.all(light[after] > jet.ball_y0 - 0.5 * jet.radius), light
    assert np.all(heavy[after] < jet.ball_y0 - jet.radius), heavy
    # the heavy ball ends up resting on the tube (outlet + radius), not inside it
    assert heavy[-1] == pytest.approx(jet.outlet_y + jet.radius, abs=0.5 * jet.dx)
    assert math.isfinite(jet.force_mean)


# ------------------------------------------------------------------------------ inclined jets
@pytest.fixture(scope="module")
def inclined(taichi_cpu):
    # env 0: 60 degrees above the horizontal; env 1: vertical (free emitters, no tube)
    return scene_inclined.run_inclined_jet(
        cells_per_outlet=scenes.TEST_GRIDS["inclined_cells_per_outlet"], angles=(60.0, 90.0)
    )


def test_inclined_jet_centreline_is_ballistic_to_the_apex(inclined):
    j, w = inclined, inclined.width
    assert j.centre_apex[0] == pytest.approx(j.apex_ballistic[0], rel=reference.INCLINED_APEX_TOL)
    assert j.centre_dev_rise[0] <= reference.INCLINED_CENTRE_TOL * w
    # past the apex the thick jet's slow upper water falls on shorter parabolas: the flux
    # centroid drops below the centre's parabola (docs, section 6), never above it
    after = (j.centre_x > j.speed**2 * math.sin(2 * math.radians(60.0)) / (2 * G)) & (
        j.centre_ref[0] >= 0.0
    )
    assert np.nanmax(j.centre[0, after] - j.centre_ref[0, after]) < 0.1 * w


def test_inclined_jet_upper_edge_is_the_widened_jet_not_the_nozzle_lip(inclined):
    j = inclined
    lo, hi = reference.INCLINED_EDGE_RANGE
    assert lo * j.edge_continuity[0] <= j.edge_apex[0] <= hi * j.edge_continuity[0]
    # the rigid nozzle section's upper lip would stay far below: the widening is real
    assert j.edge_apex[0] > j.edge_rigid[0] + 0.5 * (j.edge_continuity[0] - j.edge_rigid[0])
    # and the jet is as wide as continuity asks where only v cos a is left (w / cos a = 2 w)
    assert j.apex_thickness[0] == pytest.approx(2.0 * j.width, rel=0.15)


def test_vertical_free_jet_rises_to_v2_over_2g(inclined):
    j = inclined
    assert j.rise_bernoulli[1] == pytest.approx(j.apex_ballistic[1], rel=reference.JET_RISE_TOL)
    lo, hi = reference.JET_HEAD_RANGE
    assert lo * j.apex_ballistic[1] <= j.edge_apex[1] <= hi * j.apex_ballistic[1]
