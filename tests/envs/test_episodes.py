"""Episode runners with the env's action size: a toy env of three entries, and BallLift3D.

The 2D runs (single against batched BallLift) are in test_controllers.py. The 3D envs are
built once for the module (a cold build compiles the 3D solver, about a minute per solver on
two cores; a few seconds from Taichi's offline cache).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from pearl_fluid.envs.ball_lift_3d import DEFAULT_TASK_3D, BallLift3D, BallLift3DVectorEnv
from pearl_fluid.envs.controllers import PDController, RandomController
from pearl_fluid.envs.episodes import action_shape, run_episode, run_vector_episodes
from pearl_fluid.envs.traces import plot_comparison, plot_height_trace
from pearl_fluid.envs.vector import SyncBatchedEnv

STEPS = 4  # episode length of the module's 3D envs


class ThreeKnobs(gym.Env):
    """A toy env with actions (3,): the 'ball height' is the sum of the actions so far
    (a Dict observation, as the batched runner expects); its one episode metric is the step's
    action sum."""

    episode_metrics = ("knob_sum",)

    observation_space = spaces.Dict({"state": spaces.Box(-np.inf, np.inf, (1,), np.float32)})
    action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.h = 0.0
        return {"state": np.zeros(1, np.float32)}, {"ball_height": self.h, "knob_sum": 0.0}

    def step(self, action):
        self.h += float(np.sum(action))
        obs = {"state": np.array([self.h], np.float32)}
        return obs, 1.0, False, False, {"ball_height": self.h, "knob_sum": float(np.sum(action))}


class Ramp:
    """Action (k, -k, 2k) / 10 at step k."""

    def reset(self, seed=None):
        self.k = 0

    def act(self, obs, info):
        self.k += 1
        return np.array([self.k, -self.k, 2 * self.k], np.float32) / 10


def test_action_shape_of_single_batched_and_duck_typed_envs() -> None:
    assert action_shape(ThreeKnobs()) == (3,)
    assert action_shape(SyncBatchedEnv([ThreeKnobs(), ThreeKnobs()])) == (3,)
    assert action_shape(object()) == (2,)  # BallLift's, for an env without spaces


def test_runners_keep_every_action_entry_of_the_env() -> None:
    ep = run_episode(Ramp(), ThreeKnobs(), seed=0, max_steps=3)
    assert ep["actions"].shape == (3, 3)
    np.testing.assert_allclose(ep["actions"][:, 2], [0.2, 0.4, 0.6], rtol=1e-6)
    np.testing.assert_allclose(ep["heights"], [0.0, 0.2, 0.6, 1.2], rtol=1e-6)
    venv = SyncBatchedEnv([ThreeKnobs(), ThreeKnobs()])
    eps = run_vector_episodes([Ramp(), Ramp()], venv, seed=0, max_steps=3)
    for e in eps:
        np.testing.assert_array_equal(e["actions"], ep["actions"])
        np.testing.assert_array_equal(e["heights"], ep["heights"])
        # the episode metrics: summed over the steps, the same in both runners
        assert e["metrics"] == pytest.approx(ep["metrics"])
    assert ep["metrics"]["knob_sum"] == pytest.approx(1.2)


@pytest.fixture(scope="module")
def env3d(taichi_cpu):
    return BallLift3D(config={"max_episode_steps": STEPS})


@pytest.fixture(scope="module")
def venv3d(taichi_cpu):
    return BallLift3DVectorEnv([DEFAULT_TASK_3D] * 2, {"max_episode_steps": STEPS})


def test_3d_batch_plays_the_single_envs_episodes(env3d, venv3d, tmp_path: Path) -> None:
    """Env i of a 3D batch, with its own controller and seed, plays the single env's
    episode; actions keep their four entries; the height traces plot."""
    ctrls = [PDController(venv3d, index=0), RandomController(venv3d, seed=3)]
    eps = run_vector_episodes(ctrls, venv3d, seed=[5, 6], render_envs=(1,))
    assert [e["actions"].shape for e in eps] == [(STEPS, 4)] * 2
    assert len(eps[1]["frames"]) == STEPS + 1 and eps[1]["frames"][0].shape == (384, 512, 3)
    singles = [
        run_episode(PDController(env3d), env3d, seed=5),
        run_episode(RandomController(env3d, seed=3), env3d, seed=6),
    ]
    for ep, single in zip(eps, singles):
        assert single["actions"].shape == (STEPS, 4)
        np.testing.assert_allclose(ep["actions"], single["actions"], atol=1e-3)
        np.testing.assert_allclose(ep["heights"], single["heights"], atol=1e-4)
        np.testing.assert_allclose(ep["rewards"], single["rewards"], atol=1e-3)
    assert np.isfinite(eps[0]["heights"]).all() and eps[0]["heights"][0] > 0.8
    assert eps[0]["times"][-1] == pytest.approx(STEPS * 0.04)
    assert set(eps[0]["metrics"]) == set(venv3d.episode_metrics)
    png = plot_height_trace(eps, tmp_path / "trace3d.png", title="3D")
    assert png.stat().st_size > 1000
    results = [
        {"controller": name, "episodes": [e], "mean_return": e["return"]}
        for name, e in zip(("pd", "random"), eps)
    ]
    assert plot_comparison(results, tmp_path / "compare3d.png").stat().st_size > 1000
