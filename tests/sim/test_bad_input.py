"""Bad input: a ValueError / TypeError naming the culprit and its allowed range, before any work.

The solver here never runs a substep (no substep kernel is compiled); each failed call must
leave the state exactly as it was.
"""

import math

import numpy as np
import pytest

from pearl_fluid.sim import Solver, SolverConfig


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_envs": 0}, "n_envs"),
        ({"n_envs": 2.5}, "n_envs"),
        ({"domain": (1.0, -1.0)}, "domain"),
        ({"domain": (0.0, 1.0)}, "domain"),
        ({"domain": (1.0,)}, "domain"),
        ({"n_grid": 0}, "n_grid"),
        ({"max_particles": 0}, "max_particles"),
        ({"max_particles": -5}, "max_particles"),
        ({"boundary": {"left": "leaky"}}, "leaky"),
        ({"boundary": {"front": "open"}}, "front"),
        ({"cfl": 0.0}, "cfl"),
        ({"cfl": 2.0}, "cfl"),
        ({"arch": "tpu"}, "arch"),
        ({"sound_speed": 50.0}, "sound_speed"),  # above max_sound_speed = 20
        ({"density": -1.0}, "density"),
        ({"jet_speed": 100.0}, "jet_speed"),
        ({"tube_length": 5.0}, "tube_length"),
        ({"outlet_width": 0.001}, "outlet_width"),  # below one particle spacing
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_config_rejected_before_taichi(kwargs, match):
    cfg = SolverConfig(**kwargs)
    with pytest.raises((ValueError, TypeError), match=match):
        cfg.validate()


@pytest.fixture(scope="module")
def solver(taichi_cpu):
    s = Solver(SolverConfig(n_envs=2, max_particles=500))
    s.add_tube(0.5, env=0)
    s.add_ball((0.5, 0.5), 0.05, 500.0, env=0)
    return s


def snapshot(s: Solver) -> tuple:
    return (
        s.particle_counts().tolist(),
        s.balls()["pos"].tolist(),
        s.tubes()["x"].tolist(),
        [s.get_params(e) for e in range(s.n_envs)],
    )


BAD_CALLS = [
    ("add_ball radius below one cell", lambda s: s.add_ball((0.5, 0.5), 0.001, 500.0), "radius"),
    ("add_ball outside", lambda s: s.add_ball((0.99, 0.5), 0.05, 500.0), "outside the domain"),
    ("add_ball below floor", lambda s: s.add_ball((0.5, -0.2), 0.05, 500.0), "outside"),
    ("add_ball zero density", lambda s: s.add_ball((0.5, 0.5), 0.05, 0.0), "density"),
    ("add_ball negative radius", lambda s: s.add_ball((0.5, 0.5), -0.05, 500.0), "radius"),
    ("add_ball nan center", lambda s: s.add_ball((math.nan, 0.5), 0.05, 500.0), "center"),
    ("env out of range", lambda s: s.add_ball((0.5, 0.5), 0.05, 500.0, env=2), "env=2"),
    ("env negative", lambda s: s.particles(-1), "env=-1"),
    ("env not int", lambda s: s.particles(0.5), "env"),
    ("unknown material", lambda s: s.add_fluid_rect((0.1, 0.1), (0.2, 0.2), material="oil"), "oil"),
    ("empty rect", lambda s: s.add_fluid_rect((0.3, 0.1), (0.2, 0.2)), "lo"),
    ("rect outside", lambda s: s.add_fluid_rect((0.1, 0.1), (1.2, 0.2)), "domain"),
    ("capacity", lambda s: s.add_fluid_rect((0.0, 0.0), (1.0, 1.0)), "max_particles"),
    ("unknown param", lambda s: s.set_params(0, sound_sped=10.0), "sound_sped"),
    ("sound speed high", lambda s: s.set_params(0, sound_speed=25.0), "sound_speed"),
    ("sound speed zero", lambda s: s.set_params(0, sound_speed=0.0), "sound_speed"),
    ("viscosity negative", lambda s: s.set_params(0, viscosity=-1.0), "viscosity"),
    ("viscosity above limit", lambda s: s.set_params(0, viscosity=1e6), "viscosity"),
    ("jelly too stiff", lambda s: s.set_params(0, jelly_youngs_modulus=1e9), "jelly"),
    ("poisson", lambda s: s.set_params(0, jelly_poisson_ratio=0.5), "jelly_poisson_ratio"),
    ("emit material", lambda s: s.set_params(0, emit_material="lava"), "lava"),
    ("gravity too strong", lambda s: s.set_params(0, gravity=(0.0, -100.0)), "gravity"),
    ("gravity not pair", lambda s: s.set_params(0, gravity=9.81), "gravity"),
    ("jet speed", lambda s: s.set_params(0, jet_speed=-1.0), "jet_speed"),
    ("turbulence", lambda s: s.set_params(0, turbulence_amplitude=2.0), "turbulence"),
    ("time scale", lambda s: s.set_params(0, turbulence_time_scale=0.0), "time_scale"),
    ("coupling", lambda s: s.set_params(0, tangential_coupling=1.5), "tangential"),
    ("x limits reversed", lambda s: s.set_params(0, tube_x_limits=(0.8, 0.2)), "tube_x"),
    ("angle limit", lambda s: s.set_params(0, tube_angle_limit=2.0), "tube_angle"),
    ("seed", lambda s: s.set_params(0, seed=-3), "seed"),
    ("param type", lambda s: s.set_params(0, sound_speed="fast"), "sound_speed"),
    ("tube outside limits", lambda s: s.add_tube(0.01, env=1), "x="),
    ("tube angle", lambda s: s.add_tube(0.5, angle=1.0, env=1), "angle"),
    ("tube state without tube", lambda s: s.set_tube_state(1, 0.5), "no tube"),
    ("ball state without ball", lambda s: s.set_ball_state(1, (0.5, 0.5)), "no ball"),
    ("control shape", lambda s: s.set_tube_control(np.zeros((3, 2))), "shape"),
    ("control nan", lambda s: s.set_tube_control(np.full((2, 2), np.nan)), "finite"),
    ("run zero", lambda s: s.run(0.0), "duration"),
    ("run nan", lambda s: s.run(math.nan), "duration"),
    ("run env", lambda s: s.run(0.01, envs=[5]), "env=5"),
    ("grid resolution", lambda s: s.sample_velocity_grids((0, 8)), "resolution"),
    ("emitter direction", lambda s: s.add_emitter((0.5, 0.1), (0, 0), 0.05, 2.0), "direction"),
    ("emitter width", lambda s: s.add_emitter((0.5, 0.1), (0, 1), 0.9, 2.0), "outlet_width"),
    ("emitter outside", lambda s: s.add_emitter((1.5, 0.1), (0, 1), 0.05, 2.0), "outside"),
]


@pytest.mark.parametrize(("label", "call", "match"), BAD_CALLS, ids=[c[0] for c in BAD_CALLS])
def test_bad_call_rejected_and_state_unchanged(solver, label, call, match):
    before = snapshot(solver)
    t0 = solver.time
    with pytest.raises((ValueError, TypeError), match=match):
        call(solver)
    assert snapshot(solver) == before
    assert solver.time == t0


def test_messages_state_the_allowed_range(solver):
    with pytest.raises(ValueError, match=r"allowed \[0\.1, 20\]"):
        solver.set_params(0, sound_speed=21.0)
    with pytest.raises(ValueError, match=r"need .* <= x <="):
        solver.add_ball((0.01, 0.5), 0.05, 500.0)


def test_solver_rejects_non_config(taichi_cpu):
    with pytest.raises(TypeError, match="SolverConfig"):
        Solver({"n_envs": 1})


def test_a_solver_that_cannot_fit_memory_is_refused_with_the_estimate(monkeypatch):
    import pearl_fluid.sim.config as sim_config

    monkeypatch.setattr(sim_config, "available_memory", lambda: 4 * 2**30)
    cfg = SolverConfig(max_particles=1 << 22, n_envs=128)  # 32 GiB of particle fields
    assert cfg.memory_bytes() > 30 * 2**30
    with pytest.raises(ValueError, match=r"max_particles=4194304.*32\.\d GiB.*4\.0 GiB"):
        cfg.validate()
    SolverConfig(max_particles=4096, n_envs=4).validate()  # the preset fits


def test_a_very_slow_solver_is_warned_about():
    with pytest.warns(UserWarning, match="n_grid=1024"):
        SolverConfig(n_grid=1024).validate()
    SolverConfig(n_grid=1024, arch="cuda").validate()  # the CPU estimate says nothing of a GPU
