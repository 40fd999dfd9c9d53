"""PEARL's online adaptation protocol (``pearl_fluid.train.rollout.adapt``) on point_goal.

Exploration trajectories (k <= num_exp_traj_eval) must each draw a fresh z from the prior, as
oyster does: with one shared z the deterministic policy would repeat the same path from the
same start, and the extra exploration trajectories would carry no new information.
"""

from __future__ import annotations

import numpy as np
import torch

from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
from pearl_fluid.tasks.point_goal import PointGoalFamily
from pearl_fluid.train.obs_adapter import ObsAdapter
from pearl_fluid.train.rollout import adapt


def _adapt(num_exp_traj_eval: int, seed: int = 0) -> np.ndarray:
    family = PointGoalFamily()
    tasks = family.sample(3, "test", 1000)
    env = family.make_vector_env(tasks)
    cfg = AgentConfig(
        hidden_sizes=(16, 16),
        encoder_hidden_sizes=(16, 16),
        use_next_obs_in_context=True,
        seed=seed,
    )
    agent = PEARLAgent(2, 2, cfg)
    adapter = ObsAdapter(env.single_observation_space)
    with torch.random.fork_rng(devices=[]):
        res = adapt(
            env,
            agent,
            adapter,
            tasks,
            num_episodes=4,
            num_exp_traj_eval=num_exp_traj_eval,
            horizon=family.max_episode_steps,
            generator=np.random.default_rng(seed),
            deterministic=True,
        )
    env.close()
    assert res.env_steps == 3 * 4 * family.max_episode_steps
    return res.returns


def test_every_exploration_trajectory_draws_a_fresh_prior_z() -> None:
    returns = _adapt(num_exp_traj_eval=3)
    assert returns.shape == (3, 4) and np.isfinite(returns).all()
    # Deterministic actions and a fixed start: equal returns would mean a repeated z.
    for k in (1, 2):
        assert not np.allclose(returns[:, 0], returns[:, k]), returns


def test_protocol_is_reproducible_for_a_seed() -> None:
    np.testing.assert_array_equal(_adapt(2, seed=3), _adapt(2, seed=3))


def test_a_ball_exit_ends_only_its_trajectory_and_is_counted() -> None:
    """An env that terminates with ``info["ball_left_box"]`` (BallLift's open sides) ends its
    trajectory with a terminal transition and is flagged; the others run their full budget."""
    from pearl_fluid.train.rollout import run_episodes

    family = PointGoalFamily()
    env = family.make_vector_env(family.sample(3, "train", 0))
    step = env.step
    calls = {"n": 0}

    def step_with_an_exit(actions):
        obs, rew, term, trunc, infos = step(actions)
        calls["n"] += 1
        if calls["n"] == 3:  # env 1's ball leaves the box at its third step
            term = term.copy()
            term[1] = True
            infos[1] = {**infos[1], "ball_left_box": True}
            env._needs_reset[1] = True
        return obs, rew, term, trunc, infos

    env.step = step_with_an_exit
    adapter = ObsAdapter(env.single_observation_space)
    trajs = run_episodes(
        env, None, adapter, None, [6, 6, 6], [0, 1, 2], random_actions=np.random.default_rng(0)
    )
    assert [len(t) for t in trajs] == [6, 3, 6]
    assert trajs[1].ball_left_box and trajs[1].terminals[-1]
    assert not trajs[0].ball_left_box and not trajs[2].ball_left_box
    env.close()


def test_episode_metrics_are_summed_per_trajectory() -> None:
    """Info entries an env names in ``episode_metrics`` are summed over each trajectory's
    steps, and ``adapt`` reports them with each trajectory's length and exit flag."""
    family = PointGoalFamily()
    tasks = family.sample(2, "train", 0)
    env = family.make_vector_env(tasks)
    step = env.step

    def step_with_a_metric(actions):
        obs, rew, term, trunc, infos = step(actions)
        return obs, rew, term, trunc, [{**info, "near": 0.5} for info in infos]

    env.step = step_with_a_metric
    env.episode_metrics = ("near",)
    agent = PEARLAgent(2, 2, AgentConfig(hidden_sizes=(8,), encoder_hidden_sizes=(8,), seed=0))
    res = adapt(
        env,
        agent,
        ObsAdapter(env.single_observation_space),
        tasks,
        num_episodes=2,
        num_exp_traj_eval=1,
        horizon=5,
        generator=np.random.default_rng(0),
    )
    env.close()
    np.testing.assert_array_equal(res.lengths, np.full((2, 2), 5))
    assert not res.exited.any()
    np.testing.assert_allclose(res.metrics["near"], np.full((2, 2), 2.5))
