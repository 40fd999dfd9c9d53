"""BallLiftVectorEnv: one solver launch for all tasks, equal to the single env per seed."""

from __future__ import annotations

import numpy as np
import pytest

from pearl_fluid.envs.ball_lift_core import DEFAULT_TASK
from tests.envs.shared import TEST_CONFIG, single_env, vector_env

OTHER = {**DEFAULT_TASK, "jet_speed": 4.0, "ball_density": 900.0, "target_height": 0.4}


@pytest.fixture
def venv(taichi_cpu):
    v = vector_env()
    for i in range(v.num_envs):
        v.set_task(i, DEFAULT_TASK)
    return v


def test_each_env_equals_the_single_env(venv, taichi_cpu) -> None:
    single = single_env()
    single.set_task(OTHER)
    venv.set_task(1, OTHER)
    actions = np.random.default_rng(1).uniform(-1.2, 1.2, size=(5, 3, 2))
    obs_v, _ = venv.reset(seed=[11, 5, 12])
    obs_s, _ = single.reset(seed=5)
    np.testing.assert_allclose(obs_v["state"][1], obs_s["state"], atol=1e-5)
    for k in range(5):
        obs_v, rew_v, term_v, trunc_v, infos = venv.step(actions[k])
        obs_s, rew_s, _, trunc_s, info = single.step(actions[k, 1])
        # Rounding-level only: multi-threaded P2G atomics sum in a varying order.
        np.testing.assert_allclose(obs_v["state"][1], obs_s["state"], atol=1e-4)
        np.testing.assert_allclose(obs_v["field"][1], obs_s["field"], atol=1e-4)
        assert rew_v[1] == pytest.approx(rew_s, abs=1e-3)
        assert infos[1]["clipped_actions"] == info["clipped_actions"]
        assert trunc_v[1] == trunc_s and not term_v.any()
    # Envs with other tasks and seeds really differ.
    assert np.abs(obs_v["state"][0] - obs_v["state"][1]).max() > 1e-3


def test_batched_shapes_no_autoreset_and_reset_env(venv) -> None:
    obs, infos = venv.reset(seed=0)
    assert obs["state"].shape == (3, 11) and obs["field"].shape == (3, 3, 32, 32)
    assert len(infos) == 3 and venv.single_observation_space.contains(
        {"field": obs["field"][0], "state": obs["state"][0]}
    )
    for _ in range(TEST_CONFIG["max_episode_steps"]):
        obs, rew, _, trunc, infos = venv.step(np.zeros((3, 2)))
        assert rew.shape == (3,) and ((rew >= 0) & (rew <= 11)).all()
    assert trunc.all()
    with pytest.raises(RuntimeError, match="env 0 must be reset"):
        venv.step(np.zeros((3, 2)))
    venv.reset_env(0, seed=3)
    venv.reset_env(1)
    with pytest.raises(RuntimeError, match="env 2"):
        venv.step(np.zeros((3, 2)))
    # Resetting env 2 alone leaves envs 0 and 1 where they are.
    before = venv.sim.solver.balls()["pos"][:2].copy()
    obs2, info2 = venv.reset_env(2, seed=4)
    np.testing.assert_array_equal(venv.sim.solver.balls()["pos"][:2], before)
    assert obs2["state"].shape == (11,) and not info2["nonfinite"]
    venv.step(np.zeros((3, 2)))


def test_bad_actions_and_render(venv) -> None:
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        venv.step(np.zeros((2, 2)))
    bad = np.zeros((3, 2))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions\[2\]"):
        venv.step(bad)
    _, _, _, _, infos = venv.step(np.array([[2.0, 0.0], [0.0, 0.0], [-3.0, 3.0]]))
    assert [i["clipped_actions"] for i in infos] == [1, 0, 2]
    frame = venv.render(2)
    w = venv.config.render_width
    assert frame.dtype == np.uint8 and frame.shape == (w, w, 3)
    with pytest.raises(ValueError, match="index"):
        venv.render(3)


def test_ball_exit_terminates_only_its_env(venv) -> None:
    """One env's ball leaves through the open right side: that env ends, the others go on."""
    venv.reset(seed=0)
    venv.sim.solver.set_ball_state(1, (0.98, 0.6), (4.0, 0.0))
    _, rew, term, trunc, infos = venv.step(np.zeros((3, 2)))
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert [i["ball_left_box"] for i in infos] == [False, True, False]
    assert rew[1] == 0.0 and rew[0] > 0.0
    with pytest.raises(RuntimeError, match="env 1"):
        venv.step(np.zeros((3, 2)))
    venv.reset_env(1, seed=2)
    _, _, term, _, infos = venv.step(np.zeros((3, 2)))
    assert not term.any() and not infos[1]["ball_left_box"]


def test_copy_env_and_snapshots_carry_task_and_steps(venv) -> None:
    """``BallLiftSim.copy_env`` carries the task and the step count with the solver state."""
    venv.set_task(1, OTHER)
    venv.reset(seed=[1, 2, 3])
    for _ in range(2):
        venv.step(np.full((3, 2), 0.3))
    sim = venv.sim
    sim.copy_env(1, 2)
    assert sim.tasks[2] == sim.tasks[1] and sim.steps[2] == sim.steps[1]
    assert sim.target[2] == sim.target[1] and sim.n_c[2] == sim.n_c[1]
    obs = sim.observe()
    np.testing.assert_array_equal(obs["state"][2], obs["state"][1])
    state = sim.get_state(1)
    sim.set_state(0, state)
    obs = sim.observe()
    np.testing.assert_array_equal(obs["state"][0], obs["state"][1])
    with pytest.raises(ValueError, match="sim/steps"):
        sim.set_state(0, {k: v for k, v in state.items() if k != "sim/steps"})


def test_shaping_per_env_and_reset_env_keeps_the_others(venv) -> None:
    """Each env's shaping term is its own potential difference; resetting one env restarts
    only its potential, and ``copy_env`` carries it."""
    import dataclasses

    plain = venv.sim.config
    venv.sim.config = venv.config = dataclasses.replace(plain, reward_shaping_weight=2.0)
    try:
        sim, H = venv.sim, venv.sim.domain[1]
        _, infos = venv.reset(seed=[4, 5, 6])

        def phi(info):
            return 2.0 * max(0.0, 1.0 - abs(info["ball_height"] - info["target_height"]) / H)

        last = [phi(i) for i in infos]
        _, rew, _, _, infos = venv.step(np.full((3, 2), 0.4))
        for e in range(3):
            assert infos[e]["reward_shaping"] == pytest.approx(phi(infos[e]) - last[e], abs=1e-9)
            assert rew[e] == pytest.approx(
                infos[e]["reward_height"]
                + infos[e]["reward_velocity"]
                + infos[e]["reward_shaping"],
                abs=1e-12,
            )
        held = sim.potential.copy()
        _, info1 = venv.reset_env(1, seed=9)
        assert sim.potential[0] == held[0] and sim.potential[2] == held[2]
        assert sim.potential[1] == pytest.approx(phi(info1))
        sim.copy_env(0, 2)
        assert sim.potential[2] == sim.potential[0]
    finally:
        venv.sim.config = venv.config = plain
