"""Contract of ``pearl_fluid.sim.Solver``: readers' shapes, parameters, freezing, tube, emitter.

One solver (3 envs, the BallLift default boundaries) serves the whole module: each Solver
instance costs a kernel compilation, so tests reset the envs they use instead.
"""

import math

import numpy as np
import pytest

from pearl_fluid.sim import BOUNDARIES, MATERIALS, PARAMS, Solver, SolverConfig
from pearl_fluid.sim.readers import Readers
from pearl_fluid.sim.stages import Stages

E = 3


def compiled_kernels() -> int:
    """Number of compiled kernel instances of the solver classes (all instances)."""
    total = 0
    for cls in (Solver, Stages, Readers):
        for attr in vars(cls).values():
            primal = getattr(attr, "_primal", None)
            if primal is not None:
                total += len(primal.compiled_kernels)
    return total


@pytest.fixture(scope="module")
def solver(taichi_cpu):
    s = Solver(SolverConfig(n_envs=E, max_particles=3000))
    for e in range(E):
        s.add_tube(0.5, env=e)
        s.add_ball((0.5, 0.55), 0.06, 300.0, env=e)
    s.run(0.04)  # compile once
    return s


@pytest.fixture
def fresh(solver):
    for e in range(E):
        solver.reset_env(e)
        solver.set_params(e, **SolverConfig().default_params(), seed=e)
    solver.set_tube_control(np.zeros((E, 2)))
    return solver


def test_names_exported():
    assert MATERIALS == {"water": 0, "jelly": 1}
    assert set(BOUNDARIES) == {"open", "wall", "sticky", "bounce"}
    assert "sound_speed" in PARAMS and "tube_angle_limit" in PARAMS


def test_default_config_is_ball_lift_and_fast_dt():
    cfg = SolverConfig()
    assert cfg.boundary == {"left": "open", "right": "open", "bottom": "open", "top": "bounce"}
    assert cfg.dt == pytest.approx(cfg.cfl * cfg.dx / (cfg.max_sound_speed + cfg.max_speed))
    # a 0.04 s control step must stay around a hundred substeps on the CPU default
    assert 0.04 / cfg.dt < 150


def test_batched_readers_shapes(fresh):
    s = fresh
    for e in range(E):
        s.add_tube(0.5, env=e)
        s.add_ball((0.5, 0.55), 0.06, 300.0, env=e)
    s.run(0.08)
    b = s.balls()
    assert b["pos"].shape == (E, 2) and b["vel"].shape == (E, 2) and b["force"].shape == (E, 2)
    for k in ("angle", "omega", "radius", "mass", "torque"):
        assert b[k].shape == (E,), k
    np.testing.assert_allclose(b["radius"], 0.06, rtol=1e-6)
    np.testing.assert_allclose(b["mass"], 300.0 * math.pi * 0.06**2, rtol=1e-5)
    t = s.tubes()
    for k in ("x", "vx", "angle", "omega", "length", "width"):
        assert t[k].shape == (E,), k
    assert t["outlet"].shape == (E, 2)
    np.testing.assert_allclose(t["outlet"][:, 1], s.cfg.tube_length, rtol=1e-6)
    g = s.sample_velocity_grids((12, 10))
    assert g.shape == (E, 3, 12, 10) and g.dtype == np.float32
    counts = s.particle_counts()
    assert counts.shape == (E,) and (counts > 0).all()
    # binned mass equals the particles' own masses exactly
    masses = [s.particles(e)["mass"].sum() for e in range(E)]
    np.testing.assert_allclose(g[:, 2].sum(axis=(1, 2)), masses, rtol=1e-5)
    assert s.nonfinite().shape == (E,) and s.nonfinite().dtype == bool
    assert s.dropped_counts().shape == (E,)
    p = s.particles(1)
    n = counts[1]
    assert p["x"].shape == (n, 2) and p["v"].shape == (n, 2)
    assert p["material"].shape == (n,) and p["J"].shape == (n,)
    assert set(np.unique(p["material"])) <= set(MATERIALS.values())
    one = s.ball(2)
    assert one["pos"].shape == (2,) and isinstance(one["torque"], float)
    tube = s.tube(0)
    assert set(tube) == {"x", "vx", "angle", "omega", "outlet", "length", "width"}
    single = s.sample_velocity_grid((12, 10), env=1)
    np.testing.assert_array_equal(single, g[1])


def test_set_params_never_recompiles(fresh):
    s = fresh
    s.add_tube(0.5, env=0)
    s.run(0.01)
    s.sample_velocity_grids((8, 8))
    s.particles(0)
    s.balls()
    before = compiled_kernels()
    s.set_params(
        1,
        sound_speed=11.0,
        viscosity=0.05,
        gravity=(1.0, -4.0),
        emit_material="jelly",
        jelly_youngs_modulus=2e4,
        jelly_poisson_ratio=0.2,
        jet_speed=4.5,
        outlet_width=0.05,
        turbulence_amplitude=0.3,
        tangential_coupling=1.0,
    )
    s.add_tube(0.4, angle=0.2, env=1)
    s.run(0.01)
    s.sample_velocity_grids((8, 8))
    s.particles(1)
    assert compiled_kernels() == before
    p = s.get_params(1)
    assert p["sound_speed"] == 11.0 and p["emit_material"] == "jelly"
    assert p["gravity"] == (1.0, -4.0)
    mats = s.particles(1)["material"]
    assert (mats == MATERIALS["jelly"]).all() and len(mats) > 0


def test_run_subset_freezes_others(fresh):
    s = fresh
    for e in range(E):
        s.add_tube(0.5, env=e)
    s.run(0.04)
    frozen = s.particles(2)
    frozen_ball = s.balls()["pos"][2].copy()
    n = s.run(0.04, envs=[0, 1])
    assert n > 0
    after = s.particles(2)
    np.testing.assert_array_equal(after["x"], frozen["x"])
    np.testing.assert_array_equal(after["v"], frozen["v"])
    np.testing.assert_array_equal(s.balls()["pos"][2], frozen_ball)
    assert s.particle_counts()[0] > frozen["x"].shape[0]


def test_time_counts_substeps_and_runs_repeat(fresh):
    s = fresh
    t0 = s.time
    steps = [s.run(0.04) for _ in range(3)]
    assert len(set(steps)) == 1  # same duration, same substeps: episodes replay exactly
    assert s.time - t0 == pytest.approx(sum(steps) * s.dt)
    assert abs(steps[0] * s.dt - 0.04) <= 0.5 * s.dt


def test_tube_control_is_clamped_to_limits(fresh):
    s = fresh
    for e in range(E):
        s.add_tube(0.5, env=e)
        s.set_params(e, tube_max_speed=0.5, tube_max_omega=2.0, tube_angle_limit=0.3)
    s.set_params(2, tube_x_limits=(0.45, 0.55))
    s.set_tube_control(np.array([[1e3, 1e3], [-1e3, -1e3], [1e3, 0.0]]))
    s.run(0.02)
    t = s.tubes()
    assert abs(t["vx"][0]) <= 0.5 + 1e-6 and abs(t["omega"][0]) <= 2.0 + 1e-6
    assert t["vx"][0] > 0 and t["vx"][1] < 0
    s.run(0.3)
    t = s.tubes()
    assert (np.abs(t["angle"]) <= 0.3 + 1e-6).all()
    assert 0.45 - 1e-6 <= t["x"][2] <= 0.55 + 1e-6
    # the max acceleration bounds the speed gained in a step
    s.set_tube_state(0, 0.5)
    s.set_params(0, tube_max_accel=1.0)
    s.run(0.1)
    assert abs(s.tube(0)["vx"]) <= 1.0 * 0.1 + 2 * s.dt
    # the outlet follows the tube: base + length * (-sin a, cos a)
    tb = s.tube(1)
    expect = np.array([tb["x"], 0.0]) + s.cfg.tube_length * np.array(
        [-math.sin(tb["angle"]), math.cos(tb["angle"])]
    )
    np.testing.assert_allclose(tb["outlet"], expect, atol=1e-5)


def test_emitter_rate_matches_flux(fresh):
    s = fresh
    s.add_emitter((0.5, 0.2), (0.0, 1.0), 0.05, 2.0, env=0)
    s.set_params(0, turbulence_amplitude=0.0, gravity=(0.0, 0.0))
    n = s.run(0.1, envs=[0])
    spacing = s.spacing
    n_row = round(0.05 / spacing)
    rows = math.floor(2.0 * n * s.dt / spacing)
    expected = n_row * rows  # = speed * width / spacing^2 * T, up to one row
    assert abs(int(s.particle_counts()[0]) - expected) <= n_row
    v = s.particles(0)["v"]
    np.testing.assert_allclose(np.median(v[:, 1]), 2.0, rtol=0.05)


def test_turbulence_is_seeded(fresh):
    s = fresh
    for e in range(E):
        s.add_tube(0.5, env=e)
        s.set_params(e, turbulence_amplitude=0.5, seed=7 if e < 2 else 8)
    s.run(0.08)
    a, b, c = (s.particles(e)["v"] for e in range(E))
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, atol=1e-4)  # same seed: same jet
    assert c.shape != a.shape or not np.allclose(a, c, atol=1e-3)


def test_reset_env_clears_state_keeps_params(fresh):
    s = fresh
    s.set_params(1, jet_speed=4.0)
    s.add_tube(0.5, env=1)
    s.add_ball((0.5, 0.6), 0.05, 500.0, env=1)
    s.run(0.04)
    assert s.particle_counts()[1] > 0
    s.reset_env(1)
    assert s.particle_counts()[1] == 0
    assert not s.balls()["present"][1] and not s.tubes()["present"][1]
    assert s.get_params(1)["jet_speed"] == 4.0
    s.run(0.04)
    assert s.particle_counts()[1] == 0  # no emitter any more


def test_fixed_ball_measures_jet_force(fresh):
    s = fresh
    s.add_emitter((0.5, 0.1), (0.0, 1.0), 0.05, 3.0, env=0)
    s.set_params(0, turbulence_amplitude=0.0)
    s.add_ball((0.5, 0.35), 0.06, 500.0, env=0)
    s.set_ball_fixed(0, True)
    s.run(0.3, envs=[0])
    s.run(0.1, envs=[0])
    b = s.ball(0)
    np.testing.assert_array_equal(b["pos"], np.float32([0.5, 0.35]))
    assert b["force"][1] > 0.3 * 1000 * 3.0**2 * 0.05 * 0.5  # pushes up, order rho v^2 w
    assert abs(b["force"][0]) < 0.2 * b["force"][1]


def test_ball_leaves_through_an_open_side(fresh):
    """The seed's box (``ball_in_box=False``, the default): open sides let the ball out."""
    s = fresh
    assert s.cfg.ball_in_box is False
    s.add_ball((0.1, 0.5), 0.05, 800.0, env=0)
    s.set_ball_state(0, (0.1, 0.5), vel=(-3.0, 0.0))
    assert not s.ball_outside()[0]
    s.run(0.1, envs=[0])
    b = s.ball(0)
    assert b["pos"][0] < 0.0 and np.isfinite(b["pos"]).all()
    assert s.ball_outside().tolist() == [True] + [False] * (E - 1)
    assert not s.nonfinite()[0]


def test_ball_in_box_keeps_the_ball_in_across_open_sides(taichi_cpu):
    s = Solver(SolverConfig(n_envs=1, max_particles=64, ball_in_box=True))
    s.add_ball((0.1, 0.5), 0.05, 800.0, env=0)
    s.set_ball_state(0, (0.1, 0.5), vel=(-3.0, 0.0))
    s.run(0.8)
    b = s.ball(0)
    # rests on the (water-open) floor, pushed back from the (water-open) left side
    assert b["pos"][1] == pytest.approx(0.05, abs=1e-4)
    assert b["pos"][0] >= 0.05 - 1e-5
    assert abs(b["vel"][1]) < 1e-3
    assert not s.ball_outside()[0]


def test_ball_rests_on_the_net_which_water_passes(fresh):
    s = fresh
    s.set_params(0, ball_floor=0.3, jet_speed=0.0)
    s.set_params(1, ball_floor=0.3, jet_speed=0.0)
    s.add_ball((0.2, 0.6), 0.05, 800.0, env=0)
    s.set_ball_state(0, (0.2, 0.6), vel=(0.0, -3.0))  # fast: would cross 0.3 m within a step
    s.add_fluid_rect((0.6, 0.5), (0.8, 0.6), env=1)
    s.run(0.3, envs=[0, 1])
    y = s.particles(1)["x"][:, 1]
    assert len(y) > 0 and y.max() < 0.3  # the water fell through the net (not yet out)
    s.run(0.2, envs=[0])
    b = s.ball(0)
    assert b["pos"][1] == pytest.approx(0.35, abs=1e-4)  # net + radius
    assert abs(b["vel"][1]) < 1e-3
    # The net catches: a ball that lands on it sideways stops there instead of sliding.
    s.set_ball_state(0, (0.5, 0.36), vel=(2.0, -1.0), omega=5.0)
    s.run(0.04, envs=[0])
    b = s.ball(0)
    assert b["pos"][1] == pytest.approx(0.35, abs=1e-4)
    assert abs(b["vel"][0]) < 1e-6 and abs(b["omega"]) < 1e-6
    assert b["pos"][0] == pytest.approx(0.5, abs=0.03)
    with pytest.raises(ValueError, match="ball_floor"):
        s.set_params(0, ball_floor=-0.1)


@pytest.mark.parametrize("vel", [(1e30, 1e30), (1e3, 0.0)])
def test_an_absurd_ball_velocity_is_a_fault(fresh, vel):
    s = fresh
    s.add_ball((0.5, 0.5), 0.05, 800.0, env=1)
    s.set_ball_state(1, (0.5, 0.5), vel=vel)
    s.run(0.01, envs=[1])
    assert s.fault_flags()[1] & 2 and s.nonfinite()[1]  # CFL fault, the env frozen
    assert not s.nonfinite()[0]
