"""Reference controllers: behaviour of each, grid search, evaluation, plot and command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pearl_fluid.envs.ball_lift_core import DEFAULT_TASK
from pearl_fluid.envs.controllers import (
    CONTROLLERS,
    ConstantController,
    PDController,
    RandomController,
    grid_search_constant,
    run_controller,
)
from pearl_fluid.envs.episodes import run_episode, run_vector_episodes
from pearl_fluid.envs.traces import plot_height_trace
from tests.envs.shared import single_env, vector_env


@pytest.fixture
def env(taichi_cpu):
    e = single_env()
    e.set_task(DEFAULT_TASK)
    return e


def test_random_controller_is_squashed_normal_and_seeded() -> None:
    c = RandomController(seed=3)
    a = np.array([c.act(None) for _ in range(2000)])
    assert a.dtype == np.float32 and np.abs(a).max() < 1.0
    # tanh(N(0, 1)) has mean 0 and standard deviation ~0.63.
    assert abs(a.mean()) < 0.05 and 0.58 < a.std() < 0.68
    c.reset(3)
    np.testing.assert_array_equal(c.act(None), a[0])


def test_pd_controller_signs() -> None:
    pd = PDController()  # default scales without an env
    state = np.zeros(11, dtype=np.float32)
    state[9] = 0.45  # target height / H; ball at the target (state[1] = 0)
    state[10] = 0.1  # ball 5 cm right of the outlet
    a = pd.act({"state": state})
    assert a[0] > 0  # the tube accelerates towards the ball
    state[10] = 0.0
    state[7] = 0.5  # tube tilted counter-clockwise by half its limit, ball at rest
    assert pd.act({"state": state})[1] < 0  # turns back clockwise
    with pytest.raises(ValueError, match="constant action"):
        ConstantController(action=(np.nan, 0.0))


def test_controllers_run_on_ball_lift(env, tmp_path: Path) -> None:
    assert set(CONTROLLERS) == {"random", "constant", "pd", "mpc"}
    for name, kwargs in (("random", {}), ("pd", {}), ("constant", {"action": (0.3, -0.2)})):
        res = run_controller(name, env, episodes=2, seed=1, max_steps=3, **kwargs)
        assert len(res["returns"]) == 2 and np.isfinite(res["returns"]).all()
        ep = res["episodes"][0]
        assert ep["actions"].shape == (3, 2) and ep["heights"].shape == (4,)
        assert min(ep["rewards"]) >= 0 and max(ep["rewards"]) <= 11
        assert ep["target_height"] == pytest.approx(DEFAULT_TASK["target_height"])
        if name == "constant":
            np.testing.assert_allclose(ep["actions"], [[0.3, -0.2]] * 3, rtol=1e-6)
    png = plot_height_trace(res, tmp_path / "trace.png")
    assert png.stat().st_size > 1000
    with pytest.raises(ValueError, match="unknown controller"):
        run_controller("lqr", env)


def test_grid_search_picks_the_best_scored_action(env) -> None:
    out = grid_search_constant(env, grid=2, max_steps=2, seed=0)
    assert out["actions"].shape == (4, 2) and out["returns"].shape == (4,)
    best = int(np.argmax(out["returns"]))
    np.testing.assert_array_equal(out["best_action"], out["actions"][best])
    c = ConstantController(env, grid=2, search_steps=2)
    np.testing.assert_array_equal(c.act(None), out["best_action"])
    with pytest.raises(ValueError, match="grid"):
        grid_search_constant(env, grid=1)


def test_run_vector_episodes_matches_single_env(env) -> None:
    """Env i of a batch, with its own controller and seed, plays the single env's episode."""
    venv = vector_env()
    for i in range(venv.num_envs):
        venv.set_task(i, DEFAULT_TASK)
    ctrls = [PDController(venv, index=i) for i in range(venv.num_envs)]
    eps = run_vector_episodes(ctrls, venv, seed=[5, 6, 5], max_steps=4, render_envs=(1,))
    assert [e["actions"].shape for e in eps] == [(4, 2)] * 3
    assert len(eps[1]["frames"]) == 5 and eps[1]["frames"][0].shape[2] == 3
    assert "frames" not in eps[0]
    np.testing.assert_allclose(eps[0]["heights"], eps[2]["heights"], atol=1e-4)  # same seed
    single = run_episode(PDController(env), env, seed=6, max_steps=4)
    np.testing.assert_allclose(eps[1]["heights"], single["heights"], atol=1e-4)
    np.testing.assert_allclose(eps[1]["rewards"], single["rewards"], atol=1e-3)
    with pytest.raises(ValueError, match="one controller per env"):
        run_vector_episodes(ctrls[:2], venv, seed=0)
    with pytest.raises(ValueError, match="one seed per env"):
        run_vector_episodes(ctrls, venv, seed=[1, 2])
