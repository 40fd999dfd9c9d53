"""SAC step: every loss reaches only its own network (and the encoder only through the critic
and KL losses), targets get no gradient, Polyak averaging is exact."""

from __future__ import annotations

import pytest
import torch

from pearl_fluid.algos import losses
from pearl_fluid.algos.sac import SACNetworks, polyak_update, sac_losses
from pearl_fluid.nets.encoder import GaussianContextEncoder

D, A, L, T, B, N = 3, 2, 4, 2, 5, 6


def _setup(variant: str):
    torch.manual_seed(0)
    nets = SACNetworks(D, A, L, (16, 16), variant)
    enc = GaussianContextEncoder(D + A + 1, L, (16,))
    post = enc(torch.randn(T, N, D + A + 1))
    z = post.rsample().unsqueeze(1).expand(T, B, L).reshape(T * B, L)
    batch = (
        torch.randn(T * B, D),
        torch.rand(T * B, A) * 2 - 1,
        torch.randn(T * B, 1),
        torch.randn(T * B, D),
        (torch.rand(T * B, 1) < 0.3).float(),
    )
    terms, _ = sac_losses(nets, *batch, z, 0.99, 5.0, -float(A), 1e-3, 1e-3, 0.0)
    terms["kl"], _ = losses.kl_loss(post.mean, post.var, 0.1)
    return nets, enc, terms


def _reached(loss: torch.Tensor, module: torch.nn.Module) -> bool:
    params = [p for p in module.parameters() if p.requires_grad]
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    return any(g is not None and g.abs().sum() > 0 for g in grads)


@pytest.mark.parametrize("variant", ["v_target", "twin_target_auto_alpha"])
def test_gradient_isolation(variant: str) -> None:
    nets, enc, terms = _setup(variant)
    modules = {"policy": nets.policy, "qf": nets.qf, "encoder": enc}
    if variant == "v_target":
        modules["vf"] = nets.vf
        assert set(terms) == {"qf", "policy", "vf", "kl"}
    else:
        assert set(terms) == {"qf", "policy", "alpha", "kl"}
    expected = {
        "qf": {"qf", "encoder"},
        "policy": {"policy"},
        "vf": {"vf"},
        "alpha": set(),
        "kl": {"encoder"},
    }
    for name, loss in terms.items():
        reached = {m for m, mod in modules.items() if _reached(loss, mod)}
        assert reached == expected[name], (name, reached)
    if variant == "twin_target_auto_alpha":
        for name, loss in terms.items():
            g = torch.autograd.grad(loss, [nets.log_alpha], retain_graph=True, allow_unused=True)
            assert (g[0] is not None) == (name == "alpha"), name
    # Targets are frozen and no loss builds a graph through them.
    target = nets.vf_target if variant == "v_target" else nets.qf_target
    assert all(not p.requires_grad for p in target.parameters())
    sum(terms.values()).backward()
    assert all(p.grad is None for p in target.parameters())


def test_polyak_update_exact() -> None:
    target = [torch.tensor([0.0, 10.0]), torch.tensor([[4.0]])]
    online = [torch.tensor([1.0, 0.0]), torch.tensor([[0.0]])]
    polyak_update(target, online, tau=0.25)
    torch.testing.assert_close(target[0], torch.tensor([0.25, 7.5]))
    torch.testing.assert_close(target[1], torch.tensor([[3.0]]))
    polyak_update(target, online, tau=1.0)
    torch.testing.assert_close(target[0], online[0])
    with pytest.raises(ValueError, match="tau"):
        polyak_update(target, online, tau=0.0)
    with pytest.raises(ValueError, match="1 online"):
        polyak_update(target, online[:1], tau=0.5)


def test_targets_start_equal_to_online_networks() -> None:
    for variant in ("v_target", "twin_target_auto_alpha"):
        nets = SACNetworks(D, A, 0, (8,), variant)
        tgt, onl = nets.target_pairs()
        assert all(torch.equal(a, b) for a, b in zip(tgt, onl))
    with pytest.raises(ValueError, match="sac_variant"):
        SACNetworks(D, A, 0, (8,), "td3")
