"""PEARL agent: update metrics, checkpoint round trip (parameters, optimizer, generator,
deterministic actions, the following updates), same seed same updates, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
from pearl_fluid.data.buffer import MultiTaskReplayBuffer

D, A, T = 4, 2, 3
SMALL = {"hidden_sizes": (32, 32), "encoder_hidden_sizes": (32,)}


def _buffer() -> MultiTaskReplayBuffer:
    rng = np.random.default_rng(0)
    buf = MultiTaskReplayBuffer(T, D, A, 200)
    for t in range(T):
        n = 100
        buf.add(
            t,
            rng.normal(size=(n, D)),
            rng.uniform(-1, 1, (n, A)),
            rng.normal(size=n) + t,
            rng.normal(size=(n, D)),
            rng.random(n) < 0.1,
        )
    return buf


def _agent(seed: int = 0, **kw) -> PEARLAgent:
    cfg = AgentConfig(seed=seed, **{**SMALL, **kw})
    return PEARLAgent(D, A, cfg)


def _steps(agent: PEARLAgent, buf: MultiTaskReplayBuffer, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        batch = buf.sample(range(T), 16, rng)
        ctx = (
            buf.sample_context(range(T), 8, rng, include_next_obs=agent.cfg.use_next_obs_in_context)
            if agent.latent_dim
            else None
        )
        out.append(agent.update(batch, ctx))
    return out


def _params(agent: PEARLAgent) -> dict[str, torch.Tensor]:
    out = {f"nets.{k}": v for k, v in agent.nets.state_dict().items()}
    if agent.encoder is not None:
        out.update({f"enc.{k}": v for k, v in agent.encoder.state_dict().items()})
    return out


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"sac_variant": "twin_target_auto_alpha"},
        {"latent_dim": 0},
        {"use_information_bottleneck": False, "use_next_obs_in_context": True},
        {"encoder_precision_rank": 2},
    ],
    ids=["pearl", "auto_alpha", "sac", "deterministic_next_obs", "low_rank_precision"],
)
def test_update_metrics_and_parameters_move(kw: dict) -> None:
    buf = _buffer()
    agent = _agent(**kw)
    before = {k: v.clone() for k, v in _params(agent).items()}
    metrics = _steps(agent, buf, 2, seed=1)[-1]
    assert all(isinstance(v, float) and np.isfinite(v) for v in metrics.values())
    keys = {"losses/qf1", "losses/qf2", "losses/policy", "policy/entropy", "q/mean"}
    keys |= {"losses/alpha", "policy/alpha"} if "sac_variant" in kw else {"losses/vf"}
    if agent.latent_dim:
        keys.add("encoder/z_mean_abs")
        if agent.cfg.use_information_bottleneck:
            keys.add("encoder/kl")
    assert keys <= set(metrics), keys - set(metrics)
    after = _params(agent)
    moved = [k for k in before if not torch.equal(before[k], after[k])]
    online = [k for k in before if "target" not in k]
    assert set(online) <= set(moved)  # every trained tensor (incl. the encoder) changed
    assert agent.num_updates == 2


def test_target_moves_by_polyak_only() -> None:
    agent = _agent(tau=0.5)
    buf = _buffer()
    tgt0 = [p.clone() for p in agent.nets.vf_target.parameters()]
    _steps(agent, buf, 1, seed=0)
    for t0, t1, v in zip(tgt0, agent.nets.vf_target.parameters(), agent.nets.vf.parameters()):
        torch.testing.assert_close(t1, 0.5 * t0 + 0.5 * v)
        assert t1.grad is None


def test_checkpoint_round_trip(tmp_path) -> None:
    buf = _buffer()
    agent = _agent(seed=0)
    _steps(agent, buf, 3, seed=2)
    path = tmp_path / "agent.pt"
    torch.save(agent.state_dict(), path)
    state = torch.load(path, weights_only=True)
    other = _agent(seed=123)
    other.load_state_dict(state)
    a, b = _params(agent), _params(other)
    assert all(torch.equal(a[k], b[k]) for k in a)
    sa, sb = agent.optimizer.state_dict(), other.optimizer.state_dict()
    assert sa["param_groups"] == sb["param_groups"]
    for i, st in sa["state"].items():
        for k, v in st.items():
            assert torch.equal(v, sb["state"][i][k]), (i, k)
    obs = np.random.default_rng(0).normal(size=(5, D))
    z = agent.sample_z(agent.prior(5), deterministic=True)
    np.testing.assert_array_equal(agent.act(obs, z, True), other.act(obs, z, True))
    # The sampling generator travels too: the next updates are identical.
    assert _steps(agent, buf, 2, seed=9) == _steps(other, buf, 2, seed=9)
    assert other.num_updates == agent.num_updates == 5


def test_same_seed_same_updates_different_seed_differs() -> None:
    buf = _buffer()
    m1 = _steps(_agent(seed=4), buf, 3, seed=0)
    m2 = _steps(_agent(seed=4), buf, 3, seed=0)
    m3 = _steps(_agent(seed=5), buf, 3, seed=0)
    assert m1 == m2
    assert m1 != m3


def test_checkpoint_from_other_architecture_is_rejected() -> None:
    state = _agent().state_dict()
    with pytest.raises(ValueError, match="hidden_sizes"):
        PEARLAgent(
            D, A, AgentConfig(hidden_sizes=(16, 16), encoder_hidden_sizes=(32,))
        ).load_state_dict(state)
    with pytest.raises(ValueError, match="latent_dim"):
        _agent(latent_dim=3).load_state_dict(state)
    with pytest.raises(ValueError, match="sac_variant"):
        _agent(sac_variant="twin_target_auto_alpha").load_state_dict(state)
    with pytest.raises(ValueError, match="obs_dim"):
        PEARLAgent(D + 1, A, AgentConfig(**SMALL)).load_state_dict(state)
    with pytest.raises(ValueError, match="missing"):
        _agent().load_state_dict({"nets": {}})
    broken = dict(state, nets={k: v[..., :1] for k, v in state["nets"].items()})
    with pytest.raises(ValueError, match="does not match"):
        _agent().load_state_dict(broken)


def test_act_posterior_and_prior() -> None:
    agent = _agent()
    prior = agent.prior(4)
    assert torch.equal(prior.mean, torch.zeros(4, 5)) and torch.equal(prior.var, torch.ones(4, 5))
    z = agent.sample_z(prior)
    assert z.shape == (4, 5)
    obs = np.zeros((4, D), dtype=np.float32)
    act = agent.act(obs, z)
    assert act.shape == (4, A) and act.dtype == np.float32 and np.abs(act).max() <= 1
    assert agent.act(obs, z[:1], deterministic=True).shape == (4, A)  # one z for all rows
    ctx = _buffer().sample_context([0, 2], 10, np.random.default_rng(0))
    post = agent.infer_posterior(ctx)
    assert post.mean.shape == (2, 5) and not post.mean.requires_grad
    assert torch.equal(agent.sample_z(post, deterministic=True), post.mean)
    assert agent.context_dim == D + A + 1
    assert _agent(use_next_obs_in_context=True).context_dim == 2 * D + A + 1
    det = _agent(use_information_bottleneck=False)
    assert torch.equal(det.prior(2).var, torch.zeros(2, 5))


@pytest.mark.parametrize("variant", ["v_target", "twin_target_auto_alpha", "crossq"])
def test_bfloat16_matmuls_track_the_float32_update(variant: str) -> None:
    # Mixed precision: bf16 products, float32 weights / optimizer / losses. From the same seed
    # and batches the losses of the first updates agree to bf16 rounding, the float32 master
    # weights stay float32 and move by nearly the same steps.
    buf = _buffer()
    a32 = _agent(seed=3, sac_variant=variant)
    a16 = _agent(seed=3, sac_variant=variant, matmul_dtype="bfloat16")
    m32, m16 = _steps(a32, buf, 3, seed=1), _steps(a16, buf, 3, seed=1)
    for r32, r16 in zip(m32, m16):
        assert r32.keys() == r16.keys()
        for key in ("losses/qf1", "losses/policy", "q/mean"):
            assert r16[key] == pytest.approx(r32[key], rel=0.05, abs=0.02), key
    p0, p32, p16 = _params(_agent(seed=3, sac_variant=variant)), _params(a32), _params(a16)
    for name, w in p16.items():
        assert w.dtype == torch.float32, name
        step32, step16 = p32[name] - p0[name], w - p0[name]
        # CrossQ's shifts that feed a batch renormalisation (the input's, and every hidden
        # layer's bias) are subtracted again by it: their gradient is zero up to rounding, and
        # Adam turns rounding into full steps.
        hidden = len(a32.cfg.hidden_sizes)
        cancelled = {"nets.qf.net.renorm_biases.0"} | {
            f"nets.qf.net.biases.{i}" for i in range(hidden)
        }
        if variant == "crossq" and name in cancelled:
            continue
        if step32.abs().max() > 0:
            assert torch.linalg.norm(step16 - step32) < 0.3 * torch.linalg.norm(step32), name


def _inductor_missing() -> str | None:
    """Why ``torch.compile`` (inductor, CPU) cannot run here, or ``None`` when it can."""
    try:
        torch.compile(lambda x: x.sin() + 1, dynamic=False, fullgraph=True)(torch.ones(4))
    except Exception as err:  # no C++ compiler, unsupported platform, ...
        return f"inductor cannot compile on this machine: {type(err).__name__}: {err}"[:300]
    return None


@pytest.mark.slow
@pytest.mark.parametrize(
    "kw", [{}, {"latent_dim": 0, "sac_variant": "twin_target_auto_alpha"}], ids=["pearl", "sac"]
)
def test_compiled_update_matches_eager_and_resumes_exactly(kw: dict, tmp_path) -> None:
    # algo.compile: the same losses and parameters as eager up to float rounding, from the same
    # seed and batches (the noise is drawn outside the graph from the same generator); the
    # checkpoint has the eager agent's keys and a compiled agent resumed from it continues
    # exactly as the one that wrote it.
    reason = _inductor_missing()
    if reason:
        pytest.skip(reason)
    buf = _buffer()
    eager, comp = _agent(seed=3, **kw), _agent(seed=3, compile=True, **kw)
    for m_e, m_c in zip(_steps(eager, buf, 3, seed=1), _steps(comp, buf, 3, seed=1)):
        assert m_e.keys() == m_c.keys()
        for key in m_e:
            assert m_c[key] == pytest.approx(m_e[key], rel=1e-5, abs=1e-5), key
    p_e, p_c = _params(eager), _params(comp)
    assert p_e.keys() == p_c.keys()
    for name in p_e:
        torch.testing.assert_close(p_c[name], p_e[name], rtol=1e-5, atol=1e-5, msg=name)
    assert comp.state_dict()["nets"].keys() == eager.state_dict()["nets"].keys()
    torch.save(comp.state_dict(), tmp_path / "agent.pt")
    resumed = _agent(seed=99, compile=True, **kw)
    resumed.load_state_dict(torch.load(tmp_path / "agent.pt", weights_only=True))
    eager_resumed = _agent(seed=99, **kw)  # a compiled run's checkpoint loads into eager too
    eager_resumed.load_state_dict(torch.load(tmp_path / "agent.pt", weights_only=True))
    after = _steps(comp, buf, 2, seed=9)
    assert _steps(resumed, buf, 2, seed=9) == after
    for m_e, m_c in zip(_steps(eager_resumed, buf, 2, seed=9), after):
        assert m_c == pytest.approx(m_e, rel=1e-5, abs=1e-5)


def test_bad_input() -> None:
    buf = _buffer()
    rng = np.random.default_rng(0)
    agent = _agent()
    batch = buf.sample(range(T), 8, rng)
    ctx = buf.sample_context(range(T), 4, rng)
    with pytest.raises(ValueError, match="matmul_dtype"):
        _agent(matmul_dtype="float16")
    with pytest.raises(TypeError, match="compile must be a bool"):
        _agent(compile="yes")
    with pytest.raises(ValueError, match="context of shape"):
        agent.update(batch, None)
    with pytest.raises(ValueError, match="for a batch of 3 tasks"):
        agent.update(batch, ctx[:2])
    with pytest.raises(ValueError, match="empty"):
        agent.update(batch, ctx[:, :0])
    with pytest.raises(ValueError, match=r"batch\.actions has shape"):
        agent.update(batch._replace(actions=batch.actions[..., :1]), ctx)
    with pytest.raises(TypeError, match="TransitionBatch"):
        agent.update(tuple(batch), ctx)
    with pytest.raises(ValueError, match=r"obs must have shape \(B, 4\)"):
        agent.act(np.zeros((2, D + 1)), agent.prior(2).mean)
    with pytest.raises(ValueError, match="z of shape"):
        agent.act(np.zeros((2, D)), None)
    with pytest.raises(ValueError, match="z must have shape"):
        agent.act(np.zeros((2, D)), torch.zeros(3, 5))
    sac = _agent(latent_dim=0)
    with pytest.raises(ValueError, match="latent_dim=0"):
        sac.infer_posterior(ctx)
    with pytest.raises(ValueError, match="latent_dim=0"):
        sac.update(batch, ctx)
    with pytest.raises(ValueError, match="sac_variant"):
        _agent(sac_variant="sac")
    with pytest.raises(ValueError, match="tau"):
        _agent(tau=0.0)
    with pytest.raises(ValueError, match="latent_dim"):
        _agent(latent_dim=-1)
    with pytest.raises(ValueError, match="prior"):
        agent.prior(0)


def test_bad_shapes_are_refused_after_good_ones() -> None:
    # act() and update() check each new combination of input shapes once: a shape seen and
    # accepted is not checked again, a new one is.
    buf = _buffer()
    rng = np.random.default_rng(0)
    agent = _agent()
    batch = buf.sample(range(T), 8, rng)
    ctx = buf.sample_context(range(T), 4, rng)
    z = agent.prior(2).mean
    for _ in range(2):
        assert agent.act(np.zeros((2, D)), z).shape == (2, A)
        agent.update(batch, ctx)
    assert agent.act(np.zeros((2, D)), z[:1]).shape == (2, A)  # one z for all rows
    with pytest.raises(ValueError, match=r"obs must have shape \(B, 4\)"):
        agent.act(np.zeros((2, D + 1)), z)
    with pytest.raises(ValueError, match="z must have shape"):
        agent.act(np.zeros((3, D)), z)
    with pytest.raises(ValueError, match="z of shape"):
        agent.act(np.zeros((2, D)), None)
    with pytest.raises(ValueError, match=r"batch\.rewards has shape"):
        agent.update(batch._replace(rewards=batch.rewards[..., :0]), ctx)
    with pytest.raises(ValueError, match="for a batch of 3 tasks"):
        agent.update(batch, ctx[:2])
    with pytest.raises(TypeError, match="TransitionBatch"):
        agent.update(tuple(batch), ctx)


@pytest.mark.gpu
def test_cuda_update_and_cpu_reload() -> None:
    buf = _buffer()
    agent = PEARLAgent(D, A, AgentConfig(seed=0, **SMALL), device="cuda")
    rng = np.random.default_rng(0)
    metrics = agent.update(
        buf.sample(range(T), 16, rng, device="cuda"),
        buf.sample_context(range(T), 8, rng, device="cuda"),
    )
    assert all(np.isfinite(v) for v in metrics.values())
    cpu = _agent(seed=1)
    cpu.load_state_dict(agent.state_dict())
    obs = np.zeros((2, D), dtype=np.float32)
    z = cpu.prior(2).mean
    np.testing.assert_allclose(
        agent.act(obs, z.cuda(), True), cpu.act(obs, z, True), rtol=1e-5, atol=1e-6
    )


def test_checkpoint_without_precision_rank_loads_as_diagonal() -> None:
    # Checkpoints written before encoder_precision_rank existed hold no such key.
    state = _agent().state_dict()
    del state["config"]["encoder_precision_rank"]
    _agent(seed=1).load_state_dict(state)
    with pytest.raises(ValueError, match="encoder_precision_rank"):
        _agent(encoder_precision_rank=1).load_state_dict(state)
    # A rank above latent_dim is full rank.
    assert _agent(encoder_precision_rank=9).encoder.precision_rank == AgentConfig().latent_dim
    with pytest.raises(ValueError, match="encoder_precision_rank"):
        _agent(encoder_precision_rank=-1)


def test_low_rank_posterior_samples_follow_its_covariance() -> None:
    agent = _agent(encoder_precision_rank=2)
    ctx = _buffer().sample_context(range(T), 8, np.random.default_rng(0))
    post = agent.infer_posterior(ctx)
    z = torch.stack([agent.sample_z(post) for _ in range(4000)])  # (4000, T, L)
    cov = torch.einsum("ntl,ntm->tlm", z - post.mean, z - post.mean) / len(z)
    torch.testing.assert_close(
        cov, post.scale @ post.scale.mT, atol=0.05 * post.var.max(), rtol=0.1
    )
