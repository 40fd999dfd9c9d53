"""Learning checks: SAC (every variant) solves a small point-reaching task, and the critic loss
alone teaches the context encoder to tell two tasks apart.

The point task: position s in [-2, 2]^2 starts uniform in [-0.5, 0.5]^2, the action a in
[-1, 1]^2 moves it by 0.2 a (m per step), reward -||s' - g|| with the goal g = (1, 1) m,
horizon 10 steps. A uniform random policy returns about -14; the optimum is about -2.8 (a
straight dash to the goal); the stated target is a deterministic-policy return above -6.
"""

from __future__ import annotations

import numpy as np
import pytest

from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
from pearl_fluid.data.buffer import MultiTaskReplayBuffer

HORIZON = 10
STEP = 0.2  # m per unit action
GOAL = np.array([1.0, 1.0])  # m
TARGET_RETURN = -6.0


def _episode(agent, starts, rng, buf=None, random_actions=False, deterministic=False):
    """Run E point envs in lock-step for one episode; store transitions; return (E,) returns."""
    pos = starts.copy()
    ret = np.zeros(len(pos))
    for _ in range(HORIZON):
        if random_actions:
            act = rng.uniform(-1, 1, pos.shape).astype(np.float32)
        else:
            act = agent.act(pos.astype(np.float32), None, deterministic)
        nxt = np.clip(pos + STEP * act, -2.0, 2.0)
        rew = -np.linalg.norm(nxt - GOAL, axis=1)
        if buf is not None:
            buf.add(0, pos, act, rew, nxt, np.zeros(len(pos), dtype=bool))
        ret += rew
        pos = nxt
    return ret


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["v_target", "twin_target_auto_alpha", "crossq"])
def test_sac_learns_point_reaching(variant: str) -> None:
    rng = np.random.default_rng(0)
    cfg = AgentConfig(latent_dim=0, hidden_sizes=(64, 64), sac_variant=variant, seed=0)
    agent = PEARLAgent(2, 2, cfg)
    buf = MultiTaskReplayBuffer(1, 2, 2, capacity_per_task=5000)
    n_envs = 8
    random_return = _episode(agent, rng.uniform(-0.5, 0.5, (n_envs, 2)), rng, buf, True).mean()
    assert random_return < -10.0
    for _ in range(300):  # 300 episodes x 8 envs x 10 steps; one update per lock-step
        _episode(agent, rng.uniform(-0.5, 0.5, (n_envs, 2)), rng, buf)
        for _ in range(HORIZON):
            agent.update(buf.sample([0], 128, rng), None)
    final = _episode(agent, rng.uniform(-0.5, 0.5, (32, 2)), rng, deterministic=True).mean()
    assert final > TARGET_RETURN, f"{variant}: return {final:.2f} <= {TARGET_RETURN}"


def test_critic_loss_trains_encoder_to_separate_tasks() -> None:
    """Two tasks differing only in their reward (+1 vs -1, discount 0): Q = s_r r needs z.

    A z-blind critic cannot do better than predicting 0 (MSE = s_r^2 = 25); with the encoder
    the critic fits both tasks and the posteriors move apart.
    """
    rng = np.random.default_rng(0)
    buf = MultiTaskReplayBuffer(2, 2, 1, capacity_per_task=500)
    for task, reward in enumerate([1.0, -1.0]):
        n = 300
        buf.add(
            task,
            rng.normal(size=(n, 2)),
            rng.uniform(-1, 1, (n, 1)),
            reward + 0.1 * rng.normal(size=n),
            rng.normal(size=(n, 2)),
            np.zeros(n, dtype=bool),
        )

    def train(latent_dim: int) -> tuple[float, PEARLAgent]:
        cfg = AgentConfig(
            latent_dim=latent_dim,
            hidden_sizes=(32, 32),
            encoder_hidden_sizes=(32,),
            discount=0.0,
            seed=0,
        )
        agent = PEARLAgent(2, 1, cfg)
        losses = []
        for _ in range(400):
            ctx = buf.sample_context([0, 1], 16, rng) if latent_dim else None
            losses.append(agent.update(buf.sample([0, 1], 64, rng), ctx)["losses/qf1"])
        return float(np.mean(losses[-20:])), agent

    loss_blind, _ = train(0)
    loss_pearl, agent = train(2)
    assert loss_blind > 20.0  # stuck at the z-blind optimum, 25
    assert loss_pearl < 5.0
    post = agent.infer_posterior(buf.sample_context([0, 1], 16, rng))
    gap = (post.mean[0] - post.mean[1]).norm()
    assert gap > 4.0 * post.var.sqrt().max()  # well separated relative to their widths
