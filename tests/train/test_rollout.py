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
from pearl_fluid.train.factories import ObsAdapter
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
