"""MLPs and critics: the stacked-weight ensemble equals separate networks; detached evaluation
routes gradients to the inputs only; bad shapes are rejected."""

from __future__ import annotations

import pytest
import torch
from torch.nn import functional as F

from pearl_fluid.nets.critics import TwinQNetwork, VNetwork
from pearl_fluid.nets.mlp import MLP, EnsembleMLP


def _member_forward(net: EnsembleMLP, k: int, x: torch.Tensor) -> torch.Tensor:
    """Member k evaluated layer by layer as a plain MLP (the reference)."""
    h = x
    n_layers = len(net.weights)
    for i, (w, b) in enumerate(zip(net.weights, net.biases)):
        h = h @ w[k] + b[k]
        if i < n_layers - 1:
            h = F.relu(h)
    return h


@pytest.mark.parametrize("hidden", [(), (7,), (5, 6, 4)])
def test_ensemble_equals_separate_members(hidden: tuple[int, ...]) -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(3, in_dim=4, out_dim=2, hidden_sizes=hidden)
    x = torch.randn(9, 4)
    out = net(x)
    assert out.shape == (3, 9, 2)
    for k in range(3):
        torch.testing.assert_close(out[k], _member_forward(net, k, x))


def test_ensemble_gradients_equal_separate_members() -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(2, in_dim=3, out_dim=1, hidden_sizes=(6, 5))
    x = torch.randn(7, 3, requires_grad=True)
    net(x).pow(2).sum().backward()
    got = [p.grad.clone() for p in net.parameters()] + [x.grad.clone()]
    net.zero_grad()
    x_ref = x.detach().clone().requires_grad_(True)
    sum(_member_forward(net, k, x_ref).pow(2).sum() for k in range(2)).backward()
    want = [p.grad for p in net.parameters()] + [x_ref.grad]
    for g, w in zip(got, want):
        torch.testing.assert_close(g, w)


def test_ensemble_members_are_initialised_independently() -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(2, 3, 1, (8,))
    assert not torch.equal(net.weights[0][0], net.weights[0][1])
    # Output layer: small uniform initialisation, as MLP's.
    assert net.weights[-1].abs().max() <= 3e-3


def test_detached_params_give_input_gradient_only() -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(2, 3, 1, (8, 8))
    x = torch.randn(5, 3, requires_grad=True)
    net(x, detach_params=True).sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
    assert all(p.grad is None for p in net.parameters())
    # The same input gradient as the attached evaluation.
    x2 = x.detach().clone().requires_grad_(True)
    net(x2).sum().backward()
    torch.testing.assert_close(x.grad, x2.grad)


def test_mlp_shapes_and_output_init() -> None:
    torch.manual_seed(0)
    net = MLP(4, 3, (16, 16))
    assert net(torch.randn(2, 5, 4)).shape == (2, 5, 3)
    assert net.out.weight.abs().max() <= 3e-3
    with pytest.raises(ValueError, match="hidden_sizes"):
        MLP(4, 3, (16, 0))
    with pytest.raises(TypeError, match="hidden_sizes"):
        MLP(4, 3, "16")
    with pytest.raises(ValueError, match="in_dim"):
        MLP(0, 3)


def test_twin_q_and_v_shapes_and_latent_input() -> None:
    torch.manual_seed(0)
    q = TwinQNetwork(obs_dim=3, action_dim=2, latent_dim=4, hidden_sizes=(8,))
    v = VNetwork(obs_dim=3, latent_dim=4, hidden_sizes=(8,))
    obs, act, z = torch.randn(6, 3), torch.randn(6, 2), torch.randn(6, 4)
    assert q(obs, act, z).shape == (2, 6, 1)
    assert v(obs, z).shape == (6, 1)
    # z really enters the networks.
    assert not torch.allclose(q(obs, act, z), q(obs, act, z + 1.0))
    with pytest.raises(ValueError, match="TwinQNetwork"):
        q(obs, act[:5], z)
    with pytest.raises(ValueError, match="EnsembleMLP"):
        q(obs, act)  # z missing: wrong input width
    q0 = TwinQNetwork(3, 2, 0, (8,))
    assert q0(obs, act, None).shape == (2, 6, 1)


@pytest.mark.parametrize("hidden", [(), (7,), (5, 6, 4)])
def test_min_detached_gradcheck_and_equals_autograd_amin(hidden: tuple[int, ...]) -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(3, in_dim=4, out_dim=1, hidden_sizes=hidden).double()
    x = torch.randn(9, 4, dtype=torch.float64, requires_grad=True)
    # Against finite differences (float64).
    assert torch.autograd.gradcheck(net.min_detached, (x,))
    # ... and against autograd's amin over the detached evaluation: value and input gradient.
    g = torch.randn(9, 1, dtype=torch.float64)
    out = net.min_detached(x)
    ref = net(x, detach_params=True).amin(dim=0)
    torch.testing.assert_close(out, ref)
    got = torch.autograd.grad(out, x, g, retain_graph=True)[0]
    want = torch.autograd.grad(ref, x, g)[0]
    torch.testing.assert_close(got, want)
    # The weights are constants: no parameter gradient, none accumulated.
    (out * g).sum().backward()
    assert all(p.grad is None for p in net.parameters())


def test_min_detached_ties_share_the_gradient_like_amin() -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(2, in_dim=3, out_dim=1, hidden_sizes=(6,)).double()
    with torch.no_grad():  # identical members: every row is a tie
        for w, b in zip(net.weights, net.biases):
            w[1].copy_(w[0])
            b[1].copy_(b[0])
    x = torch.randn(5, 3, dtype=torch.float64, requires_grad=True)
    got = torch.autograd.grad(net.min_detached(x).sum(), x)[0]
    want = torch.autograd.grad(net(x, detach_params=True).amin(dim=0).sum(), x)[0]
    torch.testing.assert_close(got, want)
    single = torch.autograd.grad(_member_forward(net, 0, x).sum(), x)[0]
    torch.testing.assert_close(got, single)  # half from each of two equal members


def test_min_detached_bad_input_and_no_graph() -> None:
    net = EnsembleMLP(2, 3, 2, (4,))
    with pytest.raises(ValueError, match="out_dim = 1"):
        net.min_detached(torch.randn(5, 3))
    net1 = EnsembleMLP(2, 3, 1, (4,))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        net1.min_detached(torch.randn(5, 4))
    x = torch.randn(5, 3)
    with torch.no_grad():
        torch.testing.assert_close(net1.min_detached(x), net1(x).amin(dim=0))
    q = TwinQNetwork(2, 1, 0, (4,))
    obs, act = torch.randn(5, 2), torch.randn(5, 1, requires_grad=True)
    torch.testing.assert_close(q.min_q(obs, act), q(obs, act).amin(dim=0))


@pytest.mark.parametrize("hidden", [(), (7,), (5, 6)])
def test_column_blocks_equal_the_concatenated_input(hidden: tuple[int, ...]) -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(2, in_dim=7, out_dim=1, hidden_sizes=hidden).double()
    a = torch.randn(9, 5, dtype=torch.float64)
    b = torch.randn(9, 2, dtype=torch.float64, requires_grad=True)
    g = torch.randn(2, 9, 1, dtype=torch.float64)
    out = net((a, b))
    ref = net(torch.cat((a, b), dim=-1))
    torch.testing.assert_close(out, ref)
    params = [b, *net.parameters()]
    got = torch.autograd.grad(out, params, g)
    want = torch.autograd.grad(ref, params, g)
    for x, y in zip(got, want):
        torch.testing.assert_close(x, y)
    with pytest.raises(ValueError, match="column blocks"):
        net((a, b[:4]))


def test_twin_q_z_block_matches_the_concatenated_pass() -> None:
    torch.manual_seed(0)
    q = TwinQNetwork(3, 2, 4, (8, 8)).double()
    obs, act = torch.randn(6, 3, dtype=torch.float64), torch.randn(6, 2, dtype=torch.float64)
    z = torch.randn(6, 4, dtype=torch.float64, requires_grad=True)
    out = q(obs, act, z)  # z alone needs a gradient: its own column block
    ref = q.net(torch.cat((obs, act, z), dim=-1))
    torch.testing.assert_close(out, ref)
    params = [z, *q.parameters()]
    for x, y in zip(torch.autograd.grad(out.sum(), params), torch.autograd.grad(ref.sum(), params)):
        torch.testing.assert_close(x, y)


# --------------------------------------------------------------------- LayerNorm critics
def _member_forward_ln(net: EnsembleMLP, k: int, x: torch.Tensor) -> torch.Tensor:
    """Member k with its LayerNorms, layer by layer (the reference)."""
    h = x
    n_layers = len(net.weights)
    for i, (w, b) in enumerate(zip(net.weights, net.biases)):
        h = h @ w[k] + b[k]
        if i < n_layers - 1:
            g, beta = net.norm_weights[i][k], net.norm_biases[i][k]
            h = F.relu(F.layer_norm(h, g.shape, g, beta))
    return h


def test_layer_norm_absent_by_default_and_present_when_asked() -> None:
    torch.manual_seed(0)
    plain = EnsembleMLP(2, 4, 1, (6, 5))
    torch.manual_seed(0)
    normed = EnsembleMLP(2, 4, 1, (6, 5), layer_norm=True)
    assert not any("norm" in k for k in plain.state_dict())
    extra = set(normed.state_dict()) - set(plain.state_dict())
    assert extra == {"norm_weights.0", "norm_weights.1", "norm_biases.0", "norm_biases.1"}
    assert normed.norm_weights[0].shape == (2, 6) and normed.norm_biases[1].shape == (2, 5)
    # LayerNorm parameters are not random: every other tensor is initialised as without them.
    for k, v in plain.state_dict().items():
        assert torch.equal(v, normed.state_dict()[k]), k
    torch.manual_seed(1)
    mlp = MLP(4, 1, (6, 5))
    torch.manual_seed(1)
    mlp_ln = MLP(4, 1, (6, 5), layer_norm=True)
    assert mlp.norms is None and [type(m) for m in mlp_ln.norms] == [torch.nn.LayerNorm] * 2
    assert set(mlp_ln.state_dict()) - set(mlp.state_dict()) == {
        f"norms.{i}.{p}" for i in (0, 1) for p in ("weight", "bias")
    }
    x = torch.randn(8, 4)
    assert not torch.allclose(mlp(x), mlp_ln(x))
    q = TwinQNetwork(3, 2, 4, (6, 6), layer_norm=True)
    v = VNetwork(3, 4, (6, 6), layer_norm=True)
    assert q.net.layer_norm and v.net.norms is not None
    assert (
        not TwinQNetwork(3, 2, 4, (6, 6)).net.layer_norm and VNetwork(3, 4, (6,)).net.norms is None
    )


@pytest.mark.parametrize("hidden", [(), (7,), (5, 6, 4)])
def test_layer_norm_ensemble_equals_separate_members(hidden: tuple[int, ...]) -> None:
    torch.manual_seed(0)
    net = EnsembleMLP(3, in_dim=4, out_dim=1, hidden_sizes=hidden, layer_norm=True)
    with torch.no_grad():  # gains and biases away from 1 and 0, different per member
        for g, beta in zip(net.norm_weights, net.norm_biases):
            g.uniform_(0.5, 1.5)
            beta.normal_()
    x = torch.randn(9, 4, requires_grad=True)
    out = net(x)
    assert out.shape == (3, 9, 1)
    for k in range(3):
        torch.testing.assert_close(out[k], _member_forward_ln(net, k, x))
    # Gradients (LayerNorm parameters included) match the reference too.
    out.pow(2).sum().backward()
    got = [p.grad.clone() for p in net.parameters()] + [x.grad.clone()]
    net.zero_grad()
    x_ref = x.detach().clone().requires_grad_(True)
    sum(_member_forward_ln(net, k, x_ref).pow(2).sum() for k in range(3)).backward()
    want = [p.grad for p in net.parameters()] + [x_ref.grad]
    for g, w in zip(got, want):
        torch.testing.assert_close(g, w)
    # Column blocks and the detached minimum go through the same LayerNorms.
    xd = x.detach()
    torch.testing.assert_close(net((xd[:, :3], xd[:, 3:])), net(xd))
    xm = xd.clone().requires_grad_(True)
    net.zero_grad()
    net.min_detached(xm).sum().backward()
    assert xm.grad is not None and all(p.grad is None for p in net.parameters())


def test_layer_norm_makes_the_critics_invariant_to_the_hidden_scale() -> None:
    torch.manual_seed(0)
    q = TwinQNetwork(3, 2, 0, (8, 8), layer_norm=True)
    v = VNetwork(3, 0, (8, 8), layer_norm=True)
    obs, act = torch.randn(6, 3), torch.rand(6, 2) * 2 - 1
    q0, v0 = q(obs, act), v(obs)
    assert q0.shape == (2, 6, 1) and v0.shape == (6, 1)
    with torch.no_grad():  # scale the first hidden layer's pre-activation by 10
        q.net.weights[0].mul_(10.0)
        q.net.biases[0].mul_(10.0)
        v.net.hidden[0].weight.mul_(10.0)
        v.net.hidden[0].bias.mul_(10.0)
    torch.testing.assert_close(q(obs, act), q0, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(v(obs), v0, rtol=1e-4, atol=1e-6)


def test_batch_renorm_ensemble_is_per_member_batch_norm_and_keeps_running_stats() -> None:
    """Limits (1, 0): each member is Linear -> BatchNorm -> ReLU after a BatchNorm of the input;
    training passes update the running statistics, ``running_stats=True`` reads them."""
    torch.manual_seed(0)
    net = EnsembleMLP(2, 3, 1, (8,), batch_renorm=True)
    x = torch.randn(32, 3) * 2 + 1
    out = net(x)
    for k in range(2):
        h = torch.nn.functional.batch_norm(x, None, None, training=True, eps=1e-3)
        h = h @ net.weights[0][k] + net.biases[0][k]
        h = torch.nn.functional.batch_norm(h, None, None, training=True, eps=1e-3).relu()
        torch.testing.assert_close(out[k], h @ net.weights[1][k] + net.biases[1][k])
    moved = net.renorm_mean_0.clone()
    torch.testing.assert_close(moved[0], 0.01 * x.mean(0))
    frozen = net(x, running_stats=True)
    torch.testing.assert_close(net.renorm_mean_0, moved)  # not updated
    assert not torch.allclose(frozen, out)
    assert {"renorm_mean_0", "renorm_var_1"} <= set(net.state_dict())
    with torch.no_grad():
        mins = net.min_detached(x)
    torch.testing.assert_close(net.renorm_mean_0, moved)  # the policy loss leaves them alone
    torch.testing.assert_close(mins, frozen.amin(0))
    with pytest.raises(ValueError, match="exclude each other"):
        EnsembleMLP(2, 3, 1, (8,), layer_norm=True, batch_renorm=True)
