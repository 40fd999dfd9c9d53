"""BallLift3D: spaces and check_env, steps, reward at rest, exits, seeding, render, PD.

One env for the whole module (building a 3D solver compiles its kernels, up to a minute on
two cores); every test switches it back to the default task.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pearl_fluid.envs.ball_lift_3d import (
    DEFAULT_TASK_3D,
    STATE_DIM_3D,
    BallLift3D,
    BallLift3DConfig,
)
from pearl_fluid.envs.ball_lift_spec import BallLiftConfig, make_config
from pearl_fluid.envs.controllers import ConstantController, PDController, RandomController

STEPS = 6  # episode length of the module's env


@pytest.fixture(scope="module")
def env3d(taichi_cpu):
    return BallLift3D(config={"max_episode_steps": STEPS})


@pytest.fixture
def env(env3d):
    env3d.set_task(DEFAULT_TASK_3D)
    return env3d


def test_config_validation() -> None:
    assert make_config(None, BallLift3DConfig).field_resolution == (16, 16, 16)
    with pytest.raises(ValueError, match="three ints"):
        make_config({"field_resolution": (32, 32)}, BallLift3DConfig)
    with pytest.raises(ValueError, match="render_style"):
        make_config({"render_style": "particles"}, BallLift3DConfig)
    with pytest.raises(ValueError, match=r"solver\.dim"):
        make_config({"solver": {"dim": 2}}, BallLift3DConfig)
    with pytest.raises(TypeError, match="BallLift3DConfig"):
        make_config(BallLiftConfig(), BallLift3DConfig)  # a 2D config is no 3D one
    with pytest.raises(TypeError, match="BallLiftConfig"):
        make_config(BallLift3DConfig(), BallLiftConfig)  # nor the other way round
    kwargs = BallLift3DConfig(solver={"n_grid": 24}).solver_kwargs()
    assert kwargs["dim"] == 3 and kwargs["n_grid"] == 24 and kwargs["domain"] == (1.0, 1.0, 1.0)


def test_check_env_and_spaces(env) -> None:
    check_env(env)
    assert env.action_space.shape == (4,)
    obs, info = env.reset(seed=0)
    assert obs["field"].shape == (4, 16, 16, 16) and obs["field"].dtype == np.float32
    assert obs["state"].shape == (STATE_DIM_3D,) == (20,)
    assert obs["field"][3].max() > 0  # the warm-up established a jet: there is water
    assert info["ball_height"] > 0.8 and not info["ball_left_box"]
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))  # a 2D action
    with pytest.raises(ValueError, match="ball_radius"):
        env.set_task({**DEFAULT_TASK_3D, "ball_radius": 0.02})  # under one cell (3.1 cm)


def test_steps_rewards_and_truncation(env) -> None:
    env.reset(seed=1)
    for t in range(STEPS):
        obs, r, term, trunc, info = env.step(np.array([0.3, -0.2, 0.1, -0.1], np.float32))
        assert env.observation_space.contains(obs)
        assert 0.0 <= r <= 11.0 and not term
        assert r == pytest.approx(info["reward_height"] + info["reward_velocity"])
        assert trunc == (t == STEPS - 1)
    tube = env.sim.solver.tube(0)
    assert tube["vel"][0] > 0 and tube["vel"][1] < 0  # +x and -z accelerations
    assert tube["tilt"][0] > 0 and tube["tilt"][1] < 0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


def test_reward_at_rest(env) -> None:
    """At rest at the target: 10 + 1; at rest on the net: 0 + 1; spinning so that its rim
    moves at the speed tolerance: the velocity term is 0 (|v| counts omega r)."""
    env.reset(seed=0)
    sim, solver = env.sim, env.sim.solver
    c, r = DEFAULT_TASK_3D["target_height"], DEFAULT_TASK_3D["ball_radius"]
    solver.set_ball_state(0, (0.5, c, 0.5))
    obs = sim.observe(with_field=False)
    assert obs["reward_height"][0] == pytest.approx(10.0)
    assert obs["reward_velocity"][0] == pytest.approx(1.0)
    solver.set_ball_state(0, (0.5, sim.ball_floor + r, 0.5))
    obs = sim.observe(with_field=False)
    assert obs["reward_height"][0] == 0.0 and obs["reward"][0] == pytest.approx(1.0)
    tol_v = math.sqrt((math.e - 1.0) / sim.n_v[0])
    solver.set_ball_state(0, (0.5, c, 0.5), omega=(0.0, 0.0, tol_v / r))
    obs = sim.observe(with_field=False)
    assert obs["reward_velocity"][0] == pytest.approx(0.0, abs=1e-5)
    assert obs["state"][0, 8] == pytest.approx(tol_v / r / sim.config.omega_scale, rel=1e-5)


@pytest.mark.parametrize(
    ("pos", "vel"), [((0.97, 0.5, 0.5), (3.0, 0.0, 0.0)), ((0.5, 0.5, 0.03), (0.0, 0.0, -3.0))]
)
def test_ball_leaving_by_an_open_side_terminates(env, pos, vel) -> None:
    env.reset(seed=0)
    env.sim.solver.set_ball_state(0, pos, vel)
    _, r, term, trunc, info = env.step(np.zeros(4))
    assert term and not trunc and info["ball_left_box"] and r == 0.0
    with pytest.raises(RuntimeError):
        env.step(np.zeros(4))


def test_same_seed_same_episode(env) -> None:
    """Same seed -> same episode (to rounding: several threads sum P2G in varying order)."""
    actions = np.random.default_rng(0).uniform(-1, 1, size=(3, 4))

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs["state"]]
        for a in actions:
            out.append(env.step(a)[0]["state"])
        return np.array(out)

    a, b = episode(7), episode(7)
    np.testing.assert_allclose(a, b, atol=1e-4)
    assert np.abs(a[0] - episode(8)[0]).max() > 1e-3  # another seed: another start


def test_render(env) -> None:
    env.reset(seed=0)
    env.step(np.zeros(4))
    frame = env.render()
    w = env.config.render_width
    assert frame.dtype == np.uint8 and frame.shape == (3 * w // 4, w, 3)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # water, ball, tube, box, HUD


def test_pd_signs_in_3d() -> None:
    """Without an env (default scales): the tube follows the ball in x and z; each tilt turns
    back toward upright."""
    pd = PDController(dim=3)
    state = np.zeros(STATE_DIM_3D, dtype=np.float32)
    state[17] = 0.45  # target / H; the ball at the target (state[1] = 0)
    state[18], state[19] = 0.1, -0.1  # the ball 5 cm right of (+x) and in front of the outlet
    a = pd.act({"state": state})
    assert a.shape == (4,) and a[0] > 0 and a[1] < 0
    state[18:20] = 0.0
    state[13], state[14] = 0.5, -0.5  # both tilts at half their limit, ball at rest
    a = pd.act({"state": state})
    assert a[2] < 0 and a[3] > 0
    with pytest.raises(ValueError, match="3D"):
        PDController(guard_radius=0.3)  # the escape guard is a 3D setting


def test_pd_random_and_constant_run(env) -> None:
    with pytest.raises(ValueError, match="4 finite numbers"):
        ConstantController(env, action=(0.5, 0.0))  # a 2D action
    constant = ConstantController(env, action=(0.5, 0.0, 0.0, -0.5))
    for ctrl in (PDController(env), RandomController(env, seed=0), constant):
        ctrl.reset(0)
        obs, info = env.reset(seed=2)
        for _ in range(3):
            a = ctrl.act(obs, info)
            assert a.shape == (4,) and a.dtype == np.float32 and np.abs(a).max() <= 1.0
            obs, r, term, _, info = env.step(a)
            assert np.isfinite(r) and not term


def test_least_feasible_tasks_hold_the_ball(env) -> None:
    """The two least feasible of 100 sampled tasks: held at the target above the upright
    tube, the ball gets a mean upward jet force above its weight."""
    from pearl_fluid.tasks import make_task_family

    family = make_task_family("ball_lift_3d")
    pool = family.sample(50, "train", seed=0) + family.sample(50, "test", seed=0)
    solver = env.sim.solver
    for task in sorted(pool, key=family.feasibility_margin)[:2]:
        assert family.feasibility_margin(task) < 1.1
        env.set_task(task)
        env.reset(seed=0)
        tube = solver.tube(0)
        solver.set_ball_state(0, (tube["pos"][0], task["target_height"], tube["pos"][1]))
        solver.set_ball_fixed(0, True)
        solver.set_tube_control(np.zeros((env.sim.num_envs, 4)))
        force = []  # the jet's axis wanders (OU turbulence): average over 1 s
        for _ in range(25):
            solver.run(0.04)
            force.append(solver.balls()["force"][0, 1])
        assert np.mean(force) > family.ball_weight(task)
