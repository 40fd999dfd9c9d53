"""Time stepping of ``Solver.run``: adaptive per-env substeps, fused launches, one reader launch.

``time_step="adaptive"`` sizes each env's substeps from its own wave speed and speed bound,
never below the compiled ``dt``; ``fuse_substeps`` puts a run's substeps into one launch
(the results agree with one launch per substep to rounding level). One adaptive solver of
3 envs serves the module (each Solver instance costs a kernel compilation).
"""

import numpy as np
import pytest

from pearl_fluid.sim import Solver, SolverConfig, init_taichi

E = 3


@pytest.fixture(scope="module")
def adaptive(taichi_cpu):
    s = Solver(SolverConfig(n_envs=E, max_particles=3000, time_step="adaptive"))
    s.run(0.01)  # compile once
    return s


@pytest.fixture
def fresh(adaptive):
    s = adaptive
    for e in range(E):
        s.reset_env(e)
        s.set_params(e, **SolverConfig().default_params(), seed=e)
    s.set_tube_control(np.zeros((E, 2)))
    return s


def test_each_env_steps_on_its_own_sound_speed(fresh):
    s = fresh
    for e, c in enumerate((10.0, 15.0, 20.0)):
        s.set_params(e, sound_speed=c)
        s.add_fluid_rect((0.3, 0.0), (0.7, 0.2), env=e)  # water at rest: the bound is gravity
    bounds = s.step_bounds(0.04)
    t0 = s.time
    n = s.run(0.04)
    subs = s.last_substeps
    assert n == subs.max()
    assert subs[0] < subs[1] < subs[2]  # softer water, longer substeps
    assert (subs <= round(0.04 / s.dt)).all()  # never below the compiled dt
    assert s.time - t0 == pytest.approx(0.04, abs=1e-12)  # each run ends on its duration
    assert (bounds >= s.dt).all()
    np.testing.assert_array_equal(np.ceil(0.04 / bounds - 1e-6), subs)


def test_fast_material_shortens_the_substep(fresh):
    s = fresh
    s.add_fluid_rect((0.3, 0.3), (0.5, 0.5), env=0)
    s.add_fluid_rect((0.3, 0.3), (0.5, 0.5), env=1, velocity=(5.0, 0.0))
    b = s.step_bounds(0.04)
    assert b[1] < b[0]
    s.run(0.04, envs=[0, 1])
    assert s.last_substeps[1] > s.last_substeps[0] and s.last_substeps[2] == 0  # env 2 frozen


def test_a_jet_counts_before_its_particles_exist(fresh):
    """A fresh jet has emitted nothing yet: its outlet speed bounds the first run."""
    s = fresh
    s.set_params(0, jet_speed=4.5, turbulence_amplitude=0.2)
    s.set_params(1, jet_speed=0.0)
    for e in (0, 1):
        s.add_tube(0.5, env=e)
    s.run(0.001)  # places the nozzle
    b = s.step_bounds(0.04)
    assert b[0] < b[1]


def test_adaptive_cfl_fault_is_still_flagged(fresh):
    s = fresh
    s.add_ball((0.5, 0.5), 0.05, 800.0, env=1)
    s.set_ball_state(1, (0.5, 0.5), vel=(1e3, 0.0))
    s.run(0.01, envs=[1])
    assert s.fault_flags()[1] & 2 and not s.nonfinite()[0]


def test_fused_and_unfused_runs_agree(taichi_cpu):
    """One launch per run and one per substep: the same physics, to rounding level."""
    states = []
    for mode in ("on", "off"):
        s = Solver(SolverConfig(n_envs=2, max_particles=3000, fuse_substeps=mode))
        assert s._fused == (mode == "on")
        rng = np.random.default_rng(0)
        for e in range(2):
            s.set_params(e, seed=7 + e, turbulence_amplitude=0.3, jet_speed=3.5)
            s.add_tube(0.5, angle=0.1 * e, env=e)
            s.add_ball((0.5, 0.4), 0.05, 500.0, env=e)
            s.add_fluid_rect((0.1, 0.0), (0.3, 0.15), env=e, material=("water", "jelly")[e])
        for _ in range(8):
            s.set_tube_control(rng.uniform(-10, 10, (2, 2)))
            s.run(0.02)
        states.append((s.particles(1)["x"], s.balls()["pos"]))
    (xa, ba), (xb, bb) = states
    assert xa.shape == xb.shape and xa.shape[0] > 100
    np.testing.assert_allclose(xa, xb, atol=1e-4)
    np.testing.assert_allclose(ba, bb, atol=1e-4)


def test_read_envs_matches_the_single_readers(fresh):
    s = fresh
    for e in range(E):
        s.add_tube(0.45 + 0.05 * e, env=e)
        s.add_ball((0.5, 0.5), 0.05, 400.0, env=e)
    s.run(0.04)
    r = s.read_envs()
    for key, value in s.balls().items():
        np.testing.assert_array_equal(r["balls"][key], value, err_msg=key)
    for key, value in s.tubes().items():
        np.testing.assert_array_equal(r["tubes"][key], value, err_msg=key)
    np.testing.assert_array_equal(r["flags"], s.fault_flags())
    np.testing.assert_array_equal(r["particles"], s.particle_counts())
    np.testing.assert_array_equal(r["dropped"], s.dropped_counts())


@pytest.mark.parametrize(
    ("field", "value"), [("time_step", "cfl"), ("fuse_substeps", True), ("fuse_substeps", "yes")]
)
def test_bad_time_stepping_settings_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        SolverConfig(**{field: value}).validate()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"arch": "tpu"}, "arch"), ({"threads": -1}, "threads"), ({"default_fp": "f16"}, "f16")],
)
def test_init_taichi_names_bad_settings(kwargs, name):
    with pytest.raises(ValueError, match=name):
        init_taichi(**kwargs)  # refused before ti.init: the session runtime stays
