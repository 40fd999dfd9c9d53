"""Sample-efficiency options of the agent: n-step critic targets (hand-computed targets for
both SAC variants with a reward scale, one-step equivalence, updates from n-step batches) and
LayerNorm critics (update, checkpoint round trip, architecture checks); CrossQ (no targets,
one pass over s and s', exact resume, the renorm warm-up); config validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pearl_fluid.algos import losses
from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
from pearl_fluid.algos.sac import SACNetworks, sac_losses
from pearl_fluid.data.buffer import MultiTaskReplayBuffer, NStepBatch

D, A, T = 4, 2, 3
SMALL = {"hidden_sizes": (32, 32), "encoder_hidden_sizes": (32,)}
VARIANTS = ["v_target", "twin_target_auto_alpha"]


def _buffer() -> MultiTaskReplayBuffer:
    """Trajectories of 1..30 steps per task, chained obs, some terminal."""
    rng = np.random.default_rng(0)
    buf = MultiTaskReplayBuffer(T, D, A, 150)
    for t in range(T):
        for _ in range(8):
            n = int(rng.integers(1, 31))
            obs = rng.normal(size=(n + 1, D))
            term = np.zeros(n, dtype=bool)
            term[-1] = rng.random() < 0.3
            buf.add(t, obs[:-1], rng.uniform(-1, 1, (n, A)), rng.normal(size=n) + t, obs[1:], term)
    return buf


def _agent(seed: int = 0, **kw) -> PEARLAgent:
    return PEARLAgent(D, A, AgentConfig(seed=seed, **{**SMALL, **kw}))


def _steps(agent: PEARLAgent, buf: MultiTaskReplayBuffer, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        batch = buf.sample(range(T), 16, rng, n_step=agent.cfg.n_step, discount=agent.cfg.discount)
        ctx = buf.sample_context(range(T), 8, rng) if agent.latent_dim else None
        out.append(agent.update(batch, ctx))
    return out


# ------------------------------------------------------------------------------- n-step
@pytest.mark.parametrize("variant", VARIANTS)
def test_n_step_target_is_the_hand_computed_backup(variant: str) -> None:
    torch.manual_seed(0)
    nets = SACNetworks(D, A, 0, (16,), variant)
    n = 5
    obs, next_obs = torch.randn(n, D), torch.randn(n, D)
    actions = torch.rand(n, A) * 2 - 1
    rewards = torch.tensor([[1.0], [2.5], [-1.0], [0.0], [3.0]])  # already the n-step sums
    terminals = torch.tensor([[0.0], [1.0], [0.0], [0.0], [1.0]])
    discounts = torch.tensor([[0.9**3], [0.9**2], [0.9], [0.9**3], [0.9]])
    noise = torch.randn(n, A)
    _, m = sac_losses(
        nets, obs, actions, rewards, next_obs, terminals, None, 0.9, 3.0, -2.0,
        pi_noise=noise, next_pi_noise=noise, discounts=discounts,
    )  # fmt: skip
    with torch.no_grad():
        if variant == "v_target":
            boot = nets.vf_target(next_obs)
        else:
            nxt = nets.policy(next_obs, noise=noise)
            alpha = nets.log_alpha.exp()
            boot = nets.qf_target(next_obs, nxt.action).amin(0) - alpha * nxt.log_prob
    y = 3.0 * rewards + discounts * (1.0 - terminals) * boot
    torch.testing.assert_close(m["q/target_mean"], y.mean())
    # The pure backups take the per-row discount the same way.
    v = torch.randn(n, 1)
    torch.testing.assert_close(
        losses.value_target_backup(rewards, terminals, v, discounts, 3.0),
        3.0 * rewards + discounts * (1.0 - terminals) * v,
    )


@pytest.mark.parametrize("variant", VARIANTS)
def test_discounts_of_gamma_reproduce_the_one_step_update(variant: str) -> None:
    buf = _buffer()
    one, multi = _agent(sac_variant=variant), _agent(sac_variant=variant)
    for i in range(3):
        rng = np.random.default_rng(i)
        batch = buf.sample(range(T), 16, rng)
        ctx = buf.sample_context(range(T), 8, rng)
        as_n_step = NStepBatch(*batch, discounts=torch.full_like(batch.rewards, 0.99))
        m1, m2 = one.update(batch, ctx), multi.update(as_n_step, ctx)
        assert m1.keys() == m2.keys()
        for k in m1:
            assert m2[k] == pytest.approx(m1[k], rel=1e-5, abs=1e-7), k


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("latent_dim", [5, 0])
def test_update_from_n_step_batches_is_finite(variant: str, latent_dim: int) -> None:
    buf = _buffer()
    agent = _agent(sac_variant=variant, latent_dim=latent_dim, n_step=5, reward_scale=2.0)
    metrics = _steps(agent, buf, 3, seed=1)
    assert all(np.isfinite(v) for m in metrics for v in m.values())
    assert agent.num_updates == 3
    batch = buf.sample(range(T), 8, np.random.default_rng(0), n_step=5, discount=0.99)
    ctx = buf.sample_context(range(T), 4, np.random.default_rng(0)) if latent_dim else None
    with pytest.raises(ValueError, match=r"batch\.discounts has shape"):
        agent.update(batch._replace(discounts=batch.discounts[:, :1]), ctx)


# ----------------------------------------------------------------------- LayerNorm critics
@pytest.mark.parametrize("variant", VARIANTS)
def test_layer_norm_critics_update_and_round_trip(variant: str, tmp_path) -> None:
    buf = _buffer()
    agent = _agent(sac_variant=variant, critic_layer_norm=True)
    norm_keys = [k for k in agent.nets.state_dict() if "norm" in k]
    assert norm_keys and not any(k.startswith("policy") for k in norm_keys)
    assert not any("norm" in k for k in _agent(sac_variant=variant).nets.state_dict())
    before = {k: v.clone() for k, v in agent.nets.state_dict().items() if "norm" in k}
    metrics = _steps(agent, buf, 3, seed=2)
    assert all(np.isfinite(v) for m in metrics for v in m.values())
    after = agent.nets.state_dict()
    online = [k for k in before if "target" not in k]
    assert online and all(not torch.equal(before[k], after[k]) for k in online)
    path = tmp_path / "agent.pt"
    torch.save(agent.state_dict(), path)
    other = _agent(seed=9, sac_variant=variant, critic_layer_norm=True)
    other.load_state_dict(torch.load(path, weights_only=True))
    assert _steps(agent, buf, 2, seed=3) == _steps(other, buf, 2, seed=3)
    with pytest.raises(ValueError, match="critic_layer_norm"):
        _agent(sac_variant=variant).load_state_dict(agent.state_dict())


def test_checkpoint_without_the_new_fields_loads_at_their_defaults() -> None:
    state = _agent().state_dict()
    for key in ("n_step", "critic_layer_norm"):
        del state["config"][key]
    _agent().load_state_dict(state)
    with pytest.raises(ValueError, match="critic_layer_norm"):
        _agent(critic_layer_norm=True).load_state_dict(state)


def test_bad_settings_are_named() -> None:
    with pytest.raises(ValueError, match=r"n_step must be in \[1, 100\]"):
        _agent(n_step=0)
    with pytest.raises(ValueError, match=r"n_step must be in \[1, 100\]"):
        _agent(n_step=101)
    with pytest.raises(TypeError, match="n_step must be an int"):
        _agent(n_step=True)
    with pytest.raises(TypeError, match="n_step must be an int"):
        _agent(n_step=2.0)
    with pytest.raises(TypeError, match="critic_layer_norm must be a bool"):
        _agent(critic_layer_norm=1)


# ------------------------------------------------------------------------------- CrossQ
def test_crossq_has_no_target_networks_and_batch_renormalised_critics() -> None:
    nets = SACNetworks(D, A, 0, (16,), "crossq")
    assert nets.qf_target is None and nets.vf is None and nets.vf_target is None
    assert nets.log_alpha is not None and nets.qf.net.batch_renorm
    assert nets.target_pairs() == ([], [])
    with pytest.raises(ValueError, match="crossq"):
        SACNetworks(D, A, 0, (16,), "crossq", critic_layer_norm=True)


def test_crossq_target_is_the_joint_pass_over_s_and_s_next() -> None:
    """Q(s, a) and Q(s', a') come from one pass over the joined batch: the target equals the
    hand-made backup from that pass, and the running statistics moved toward the joined
    batch's (not s's alone)."""
    torch.manual_seed(0)
    nets = SACNetworks(D, A, 0, (16,), "crossq")
    n = 6
    obs, next_obs = torch.randn(n, D), torch.randn(n, D) + 3.0
    actions = torch.rand(n, A) * 2 - 1
    rewards, terminals = torch.randn(n, 1), torch.zeros(n, 1)
    noise = torch.randn(n, A)
    before = nets.qf.net.renorm_mean_0.clone()
    _, m = sac_losses(
        nets, obs, actions, rewards, next_obs, terminals, None, 0.9, 2.0, -2.0,
        pi_noise=noise, next_pi_noise=noise,
    )  # fmt: skip
    moved = nets.qf.net.renorm_mean_0[0, :D] - before[0, :D]  # the observation columns
    torch.testing.assert_close(moved, 0.01 * torch.cat((obs, next_obs)).mean(0))
    for i in (0, 1):  # replay the pass from the initial statistics (the input and one layer)
        nets.qf.net.get_buffer(f"renorm_mean_{i}").zero_()
        nets.qf.net.get_buffer(f"renorm_var_{i}").fill_(1.0)
    with torch.no_grad():
        nxt = nets.policy(next_obs, noise=noise)
        both = nets.qf(torch.cat((obs, next_obs)), torch.cat((actions, nxt.action)))
        y = 2.0 * rewards + 0.9 * (both[:, n:].amin(0) - nets.log_alpha.exp() * nxt.log_prob)
    torch.testing.assert_close(m["q/target_mean"], y.mean())


@pytest.mark.parametrize("latent_dim", [5, 0])
def test_crossq_updates_and_resumes_exactly(latent_dim: int, tmp_path) -> None:
    buf = _buffer()
    agent = _agent(sac_variant="crossq", latent_dim=latent_dim)
    first = _steps(agent, buf, 3, seed=1)
    assert all(np.isfinite(list(m.values())).all() for m in first)
    assert "policy/alpha" in first[0]
    torch.save(agent.state_dict(), tmp_path / "agent.pt")
    again = _agent(sac_variant="crossq", latent_dim=latent_dim, seed=5)
    again.load_state_dict(torch.load(tmp_path / "agent.pt", weights_only=True))
    assert torch.equal(again.nets.qf.net.renorm_var_1, agent.nets.qf.net.renorm_var_1)
    assert _steps(again, buf, 2, seed=2) == _steps(agent, buf, 2, seed=2)


def test_crossq_opens_the_renorm_clips_after_its_warm_up() -> None:
    from pearl_fluid.algos.sac import RENORM_WARMUP_UPDATES, renorm_limits

    assert renorm_limits(0) == (1.0, 0.0) == renorm_limits(RENORM_WARMUP_UPDATES - 1)
    assert renorm_limits(RENORM_WARMUP_UPDATES) == (3.0, 5.0)
    agent = _agent(sac_variant="crossq")
    agent.num_updates = RENORM_WARMUP_UPDATES
    _steps(agent, _buffer(), 1, seed=0)
    assert agent.nets.qf.net.renorm_limits == (3.0, 5.0)
