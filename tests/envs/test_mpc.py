"""The sampling MPC: settings, clones of the real env, oracle predictions, fair draws; 3D."""

from __future__ import annotations

import numpy as np
import pytest

from pearl_fluid.envs.ball_lift_spec import make_config
from pearl_fluid.envs.mpc import MPCConfig, MPCController, make_mpc_env

SMALL = {"horizon": 3, "candidates": 2, "elites": 1, "rounds": 2}


@pytest.fixture(scope="module")
def env(taichi_cpu):
    """One BallLift with 4 planning envs (oracle: 2 clones; fair: 2 candidates x 2 draws)."""
    return make_mpc_env(None, {"max_episode_steps": 8}, MPCConfig(**SMALL, mode="fair", draws=2))


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"mode": "dream"}, "mode"),
        ({"horizon": 0}, "horizon"),
        ({"candidates": 2, "elites": 3}, "elites"),
        ({"mode": "oracle", "draws": 2}, "draws"),
        ({"terminal_discount": 1.0}, "terminal_discount"),
        ({"init_std": -1.0}, "init_std"),
    ],
)
def test_bad_settings_are_named(settings, match) -> None:
    with pytest.raises(ValueError, match=match):
        MPCConfig(**settings).validate()
    assert MPCConfig(mode="fair", candidates=4, draws=3).clones == 12


def test_an_env_without_enough_planning_envs_is_refused(env) -> None:
    with pytest.raises(ValueError, match="planning envs"):
        MPCController(env, candidates=8, elites=2)
    with pytest.raises(ValueError, match="BallLift"):
        MPCController(object())
    with pytest.raises(ValueError, match="unknown MPC settings"):
        MPCController(env, horizn=3)


def test_oracle_predicts_the_real_reward_and_leaves_the_real_env_alone(env) -> None:
    mpc = MPCController(env, mode="oracle", **SMALL)
    obs, info = env.reset(seed=4)
    mpc.reset(4)
    for _ in range(3):
        before = env.sim.get_state(0)
        action = mpc.act(obs, info)
        after = env.sim.get_state(0)
        for key in before:  # planning never moves env 0
            np.testing.assert_array_equal(before[key], after[key], err_msg=key)
        predicted = mpc.last_plan["predicted_rewards"][0]
        obs, reward, term, _, info = env.step(action)
        # Bitwise on one thread (tests/sim/test_snapshot.py); rounding level on several.
        assert reward == pytest.approx(predicted, rel=1e-3, abs=1e-3)
        assert action.dtype == np.float32 and np.all(np.abs(action) <= 1.0)
        assert mpc.last_plan["sequence"].shape == (SMALL["horizon"], 2)
        if term:
            break
    assert mpc.wall_time_s > 0 and mpc.summary()["mode"] == "oracle"


def test_fair_clones_draw_their_own_turbulence(env) -> None:
    mpc = MPCController(env, mode="fair", draws=2, **SMALL)
    obs, info = env.reset(seed=5)
    mpc.reset(5)
    mpc.act(obs, info)
    seeds = [env.sim.solver.get_params(e)["seed"] for e in range(5)]
    # clones 1, 2 (candidate 0) and 3, 4 (candidate 1) share the two draws, not env 0's stream
    assert seeds[1] == seeds[3] and seeds[2] == seeds[4] and seeds[1] != seeds[2]
    assert seeds[0] not in seeds[1:]
    ou = env.sim.solver.ou.to_numpy()
    assert np.isfinite(ou).all()


# ---- 3D: the same planner on BallLift3D (actions (4,)) ------------------------------------
SMALL_3D = {"horizon": 2, "candidates": 2, "elites": 1, "rounds": 1}


@pytest.fixture(scope="module")
def env3d(taichi_cpu):
    """One BallLift3D with 2 planning envs (built once: a cold build compiles the 3D solver)."""
    from pearl_fluid.envs.ball_lift_3d import BallLift3DConfig

    config = make_config({"max_episode_steps": 4}, BallLift3DConfig)
    return make_mpc_env(None, config, MPCConfig(**SMALL_3D))  # a 3D config: a BallLift3D


def test_oracle_plans_four_entry_actions_in_3d(env3d) -> None:
    from pearl_fluid.envs.ball_lift_3d import BallLift3D

    assert isinstance(env3d, BallLift3D) and env3d.sim.num_envs == 3
    mpc = MPCController(env3d, mode="oracle", **SMALL_3D)
    assert mpc.pd.dim == 3  # the PD candidate is the 3D controller
    obs, info = env3d.reset(seed=2)
    mpc.reset(2)
    for _ in range(2):
        before = env3d.sim.get_state(0)
        action = mpc.act(obs, info)
        after = env3d.sim.get_state(0)
        for key in before:  # planning never moves env 0
            np.testing.assert_array_equal(before[key], after[key], err_msg=key)
        assert action.shape == (4,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        assert mpc.last_plan["sequence"].shape == (SMALL_3D["horizon"], 4)
        predicted = mpc.last_plan["predicted_rewards"][0]
        obs, reward, term, _, info = env3d.step(action)
        assert reward == pytest.approx(predicted, rel=1e-3, abs=1e-3)
        if term:
            break
