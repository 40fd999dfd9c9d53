"""BallLift single env: check_env, spaces, reward maths, bad actions, determinism, render."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pearl_fluid.envs.ball_lift_core import (
    DEFAULT_TASK,
    STATE_DIM,
    complete_task,
    make_config,
    reward_constants,
    reward_terms,
)
from tests.envs.shared import TEST_CONFIG, single_env

INFO_KEYS = {
    "ball_height",
    "reward_height",
    "reward_velocity",
    "nonfinite",
    "ball_left_box",
    "clipped_actions",
}


@pytest.fixture
def env(taichi_cpu):
    e = single_env()
    e.set_task(DEFAULT_TASK)
    return e


def test_reward_terms_hand_computed() -> None:
    task = {**DEFAULT_TASK, "ball_radius": 0.05, "target_height": 0.45, "jet_speed": 3.5}
    n_c, n_v = reward_constants(task, (1.0, 1.0))
    d_max = max(0.45 - 0.05, 1.0 - 0.05 - 0.45)  # 0.5 m above the target is the farthest
    assert n_c == pytest.approx((math.e - 1) / d_max**2)
    v_max = max(3.5, math.sqrt(2 * 9.81 * 0.9))
    assert n_v == pytest.approx((math.e - 1) / v_max**2)
    h = np.array([0.45, 0.95, 0.70, -1.0])
    sq = np.array([0.0, v_max**2, 1.0, 100.0])
    rc, rv = reward_terms(h, np.full(4, 0.45), sq, np.full(4, n_c), np.full(4, n_v), 10.0, 1.0)
    np.testing.assert_allclose(rc[:2], [10.0, 0.0], atol=1e-12)  # at target / farthest
    assert rc[2] == pytest.approx(10 * math.log(math.e - n_c * 0.25**2))
    assert rv[2] == pytest.approx(math.log(math.e - n_v))
    assert rc[3] == 0.0 and rv[3] == 0.0  # clamped beyond the extremes
    np.testing.assert_allclose(rv[:2], [1.0, 0.0], atol=1e-12)


def test_reward_tolerances_set_the_sharpness(env) -> None:
    """A tolerance maps that error (speed) to 0; the default 0.1 m pays a resting ball nothing
    for height, where the seed's d_max paid it most of w_c."""
    task = {**DEFAULT_TASK, "ball_radius": 0.05, "target_height": 0.45}
    n_c, n_v = reward_constants(task, (1.0, 1.0), 0.15, 0.1, 2.0)
    assert n_c == pytest.approx((math.e - 1) / 0.1**2)
    assert n_v == pytest.approx((math.e - 1) / 2.0**2)
    h = np.array([0.45, 0.40, 0.35, 0.20])  # at target, 5 cm, 10 cm, resting on the net
    rc, rv = reward_terms(h, np.full(4, 0.45), np.array([0.0, 1.0, 4.0, 0.0]), n_c, n_v, 10, 1)
    np.testing.assert_allclose(rc, [10.0, 10 * math.log(math.e - (math.e - 1) / 4), 0.0, 0.0])
    np.testing.assert_allclose(rv, [1.0, math.log(math.e - (math.e - 1) / 4), 0.0, 1.0])
    seed_nc, _ = reward_constants(task, (1.0, 1.0), 0.15)  # the seed's: d_max = 0.5 m
    rest = reward_terms(h[3:], np.array([0.45]), np.zeros(1), seed_nc, n_v, 10, 1)[0]
    assert rest[0] > 8.0  # 8.3 of 10: what made the seed's task trivial
    # The env uses its config's tolerance (default 0.1 m; speed: the seed's v_max).
    assert make_config(None).reward_height_tolerance == 0.1
    assert env.sim.n_c[0] == pytest.approx((math.e - 1) / 0.1**2)
    v_max = max(DEFAULT_TASK["jet_speed"], math.sqrt(2 * 9.81 * (1 - 2 * 0.05)))
    assert env.sim.n_v[0] == pytest.approx((math.e - 1) / v_max**2)
    for bad in (0.0, -0.1, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match="reward_height_tolerance"):
            make_config({"reward_height_tolerance": bad})
    with pytest.raises(ValueError, match="reward_speed_tolerance"):
        make_config({"reward_speed_tolerance": -1.0})
    with pytest.raises(ValueError, match="height_tolerance"):
        reward_constants(task, (1.0, 1.0), 0.15, height_tolerance=0.0)


def test_config_and_task_validation() -> None:
    with pytest.raises(ValueError, match="control_period"):
        make_config({"control_period": 0.0})
    with pytest.raises(ValueError, match="unknown BallLiftConfig"):
        make_config({"horizon": 3})
    with pytest.raises(ValueError, match="n_envs"):
        make_config({"solver": {"n_envs": 2}})
    with pytest.raises(ValueError, match="unknown BallLift task parameters"):
        complete_task({"ball_size": 0.1})
    with pytest.raises(ValueError, match="material"):
        complete_task({"material": "honey"})
    with pytest.raises(ValueError, match="ball_radius"):
        complete_task({"ball_radius": -0.1})


def test_check_env_and_spaces(env) -> None:
    check_env(env)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"field", "state"}
    assert obs["field"].shape == (3, 32, 32) and obs["field"].dtype == np.float32
    assert obs["state"].shape == (STATE_DIM,) and obs["state"].dtype == np.float32
    assert set(info) >= INFO_KEYS
    assert obs["field"][2].max() > 0  # the warm-up established a jet: there is water
    assert env.metadata["render_fps"] == 25


def test_episode_rewards_info_and_truncation(env) -> None:
    obs, info = env.reset(seed=1)
    assert info["ball_height"] > 0.8  # the ball starts near the top
    rewards = []
    for t in range(TEST_CONFIG["max_episode_steps"]):
        obs, r, term, trunc, info = env.step(np.array([0.2, -0.1], dtype=np.float32))
        assert env.observation_space.contains(obs)
        assert 0.0 <= r <= 11.0 and not term
        assert r == pytest.approx(info["reward_height"] + info["reward_velocity"])
        assert trunc == (t == TEST_CONFIG["max_episode_steps"] - 1)
        rewards.append(r)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    assert info["time"] == pytest.approx(6 * env.sim.step_duration)
    assert abs(env.sim.step_duration - 0.04) < env.sim.solver.dt


def test_bad_actions(env) -> None:
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.0, np.inf]))
    with pytest.raises(ValueError, match="real"):
        env.step(np.array([0.5 + 0.5j, 0.0]))
    before = env.clipped_action_count
    _, _, _, _, info = env.step(np.array([5.0, -2.0]))
    assert info["clipped_actions"] == 2 and env.clipped_action_count == before + 2
    # The clipped action is the full-scale one: the tube accelerates right, turns clockwise.
    tube = env.sim.solver.tube(0)
    assert tube["vx"] > 0 and tube["omega"] < 0


def test_same_seed_same_episode(env) -> None:
    """Same seed -> same episode (rounding-level: several threads sum P2G atomics in varying
    order; the solver's 1-thread tests check bitwise reproducibility)."""
    actions = np.random.default_rng(0).uniform(-1, 1, size=(5, 2))

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs["state"]]
        for a in actions:
            out.append(env.step(a)[0]["state"])
        return np.array(out)

    a, b = episode(7), episode(7)
    np.testing.assert_allclose(a, b, atol=1e-4)
    c = episode(8)
    assert np.abs(a[0] - c[0]).max() > 1e-3  # another seed: another start


def test_set_task_switches_physics_without_recompiling(env) -> None:
    env.set_task({"jet_speed": 4.2, "material": "jelly", "target_height": 0.5})
    params = env.sim.solver.get_params(0)
    assert params["jet_speed"] == pytest.approx(4.2) and params["emit_material"] == "jelly"
    obs, info = env.reset(seed=0)
    assert info["target_height"] == pytest.approx(0.5)
    assert obs["state"][9] == pytest.approx(0.5)  # target height / H
    env.step(np.zeros(2))
    mats = env.sim.solver.particles(0)["material"]
    assert (mats == 1).all() and len(mats) > 0  # the jet now emits jelly
    with pytest.raises(ValueError, match="target_height"):
        env.set_task({"target_height": 0.99})


def test_nonfinite_terminates(env) -> None:
    env.reset(seed=0)
    # Corrupt the ball's velocity inside the solver (no public setter accepts NaN).
    env.sim.solver.ball_v[0] = (math.nan, math.nan)
    _, r, term, trunc, info = env.step(np.zeros(2))
    assert term and not trunc and info["nonfinite"] and r == 0.0
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2))
    obs, info = env.reset(seed=0)  # reset clears the flag
    assert not info["nonfinite"] and np.isfinite(obs["state"]).all()


def test_render(env) -> None:
    env.reset(seed=0)
    env.step(np.zeros(2))
    frame = env.render()
    w = env.config.render_width
    assert frame.dtype == np.uint8 and frame.shape == (w, w, 3)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # particles, ball, tube, HUD


def test_net_catches_the_ball(env) -> None:
    env.reset(seed=0)
    sim = env.sim
    r = sim.radius[0]
    assert sim.ball_floor == pytest.approx(sim.solver_config.tube_length + 0.03)
    # Falling fast just above the net, away from the sides.
    sim.solver.set_ball_state(0, (0.3, sim.ball_floor + r + 0.01), (0.0, -3.0))
    _, _, term, _, info = env.step(np.zeros(2))
    ball = sim.solver.ball(0)
    assert not term and not info["ball_left_box"]
    assert info["ball_height"] == pytest.approx(sim.ball_floor + r, abs=1e-6)
    assert ball["vel"][1] >= 0.0


@pytest.mark.parametrize("side", ["left", "right"])
def test_ball_leaving_through_an_open_side_ends_the_episode(env, side) -> None:
    """The seed's box: the open sides let the ball out, and that terminates (reward 0)."""
    assert env.sim.solver_config.ball_in_box is False  # the default is the seed's box
    env.reset(seed=0)
    sim = env.sim
    x, vx = (0.02, -4.0) if side == "left" else (0.98, 4.0)
    sim.solver.set_ball_state(0, (x, 0.6), (vx, 0.0))
    _, r, term, trunc, info = env.step(np.zeros(2))
    assert term and not trunc and info["ball_left_box"] and not info["nonfinite"]
    assert r == 0.0 and info["reward_height"] == 0.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    _, info = env.reset(seed=0)
    assert not info["ball_left_box"]
    # A ball moving inward near the side stays in and keeps the episode going.
    sim.solver.set_ball_state(0, (x, 0.6), (-vx, 0.0))
    _, _, term, _, info = env.step(np.zeros(2))
    assert not term and not info["ball_left_box"]


def test_ball_walls_option_keeps_the_ball_in() -> None:
    """``ball_walls=True`` (not the seed's box) reaches the solver as ``ball_in_box``."""
    cfg = make_config({"ball_walls": True})
    assert cfg.ball_walls is True
    with pytest.raises(TypeError, match="ball_walls"):
        make_config({"ball_walls": "yes"})
    with pytest.raises(ValueError, match="ball_walls"):
        make_config({"solver": {"ball_in_box": True}})


def test_render_style_is_a_checked_setting() -> None:
    assert make_config({"render_style": "speed"}).render_style == "speed"
    with pytest.raises(ValueError, match="render_style"):
        make_config({"render_style": "oil"})


def test_time_step_is_the_envs_setting(env) -> None:
    """Adaptive by default: every control step lasts exactly the control period."""
    assert make_config({}).time_step == "adaptive"
    assert env.sim.solver.cfg.time_step == "adaptive"
    assert env.sim.step_duration == env.config.control_period
    env.reset(seed=0)
    env.step(np.zeros(2))
    subs = env.sim.solver.last_substeps
    assert 0 < subs[0] <= round(env.config.control_period / env.sim.solver.dt)
    assert make_config({"time_step": "fixed"}).time_step == "fixed"
    with pytest.raises(ValueError, match="time_step"):
        make_config({"time_step": "variable"})
    with pytest.raises(ValueError, match="time_step"):
        make_config({"solver": {"time_step": "fixed"}})


@pytest.fixture
def shaped_env(env):
    """The shared env with ``reward_shaping_weight = 5`` for one test (restored after)."""
    import dataclasses

    plain = env.sim.config
    env.sim.config = env.config = dataclasses.replace(plain, reward_shaping_weight=5.0)
    yield env
    env.sim.config = env.config = plain


def _potential(env, height: float) -> float:
    H = env.sim.domain[1]
    return 5.0 * max(0.0, 1.0 - abs(height - env.sim.target[0]) / H)


def test_shaping_is_a_difference_of_potentials(shaped_env) -> None:
    """F = Phi(s') - Phi(s) on top of the task reward; an episode's terms telescope."""
    env = shaped_env
    _, info = env.reset(seed=3)
    assert info["reward_shaping"] == 0.0
    first = last = _potential(env, info["ball_height"])
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, info = env.step(np.array([0.5, -0.2]))
        phi = _potential(env, info["ball_height"])
        assert info["reward_shaping"] == pytest.approx(phi - last, abs=1e-9)
        assert r == pytest.approx(
            info["reward_height"] + info["reward_velocity"] + info["reward_shaping"], abs=1e-12
        )
        total, last, done = total + info["reward_shaping"], phi, term or trunc
    assert total == pytest.approx(last - first, abs=1e-9)
    assert abs(total) <= 5.0


def test_leaving_the_box_costs_the_potential(shaped_env) -> None:
    env = shaped_env
    _, info = env.reset(seed=0)
    env.sim.solver.set_ball_state(0, (0.98, 0.6), (4.0, 0.0))
    held = env.sim.potential[0]
    assert held == pytest.approx(_potential(env, info["ball_height"]))
    _, r, term, _, info = env.step(np.zeros(2))
    assert term and info["ball_left_box"]
    assert r == pytest.approx(-held) and held > 0


def test_shaping_off_leaves_the_reward_alone(env) -> None:
    env.reset(seed=1)
    _, r, _, _, info = env.step(np.array([0.3, 0.3]))
    assert info["reward_shaping"] == 0.0
    assert r == info["reward_height"] + info["reward_velocity"]


def test_snapshot_carries_the_potential(shaped_env) -> None:
    env = shaped_env
    env.reset(seed=2)
    env.step(np.zeros(2))
    state = env.sim.get_state(0)
    phi = float(state["sim/potential"])
    assert phi == env.sim.potential[0] and phi > 0
    env.sim.potential[0] = -1.0
    env.sim.set_state(0, state)
    assert env.sim.potential[0] == phi
    del state["sim/potential"]  # a snapshot made before the shaping term existed
    env.sim.set_state(0, state)
    assert env.sim.potential[0] == 0.0
