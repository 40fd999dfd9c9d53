"""Gaussian context encoder: product of Gaussians against the closed form, invariance to the
order of the context, KL against torch.distributions, the deterministic variant, bad input."""

from __future__ import annotations

import pytest
import torch
from torch.distributions import MultivariateNormal, Normal, kl_divergence

from pearl_fluid.nets.encoder import (
    GaussianContextEncoder,
    GaussianPosterior,
    kl_to_standard_normal,
    product_of_gaussians,
    product_of_low_rank_gaussians,
)


def test_product_of_two_gaussians_closed_form() -> None:
    # N(1, 4) x N(3, 1) -> var = 4*1/(4+1) = 0.8, mean = (1*1 + 3*4)/(4+1) = 2.6
    means = torch.tensor([[[1.0], [3.0]]])
    variances = torch.tensor([[[4.0], [1.0]]])
    mean, var = product_of_gaussians(means, variances)
    torch.testing.assert_close(mean, torch.tensor([[2.6]]))
    torch.testing.assert_close(var, torch.tensor([[0.8]]))


def test_product_of_many_gaussians_matches_precision_weighted_average() -> None:
    torch.manual_seed(0)
    means = torch.randn(3, 10, 4, dtype=torch.float64)
    variances = torch.rand(3, 10, 4, dtype=torch.float64) + 0.1
    mean, var = product_of_gaussians(means, variances)
    prec = 1.0 / variances
    torch.testing.assert_close(var, 1.0 / prec.sum(1))
    torch.testing.assert_close(mean, (means * prec).sum(1) / prec.sum(1))
    # N identical factors: variance divided by N, mean unchanged.
    m, v = product_of_gaussians(means[:, :1].expand(3, 5, 4), variances[:, :1].expand(3, 5, 4))
    torch.testing.assert_close(v, variances[:, 0] / 5)
    torch.testing.assert_close(m, means[:, 0])


def test_kl_matches_torch_distributions() -> None:
    torch.manual_seed(0)
    mean = torch.randn(6, 5, dtype=torch.float64)
    var = torch.rand(6, 5, dtype=torch.float64) + 0.05
    expected = kl_divergence(Normal(mean, var.sqrt()), Normal(0.0, 1.0)).sum(-1)
    torch.testing.assert_close(kl_to_standard_normal(mean, var), expected)
    torch.testing.assert_close(GaussianPosterior(mean, var).kl_to_standard_normal(), expected)
    assert kl_to_standard_normal(torch.zeros(2, 3), torch.ones(2, 3)).abs().max() < 1e-7


@pytest.mark.parametrize("bottleneck", [True, False])
def test_posterior_is_invariant_to_context_order(bottleneck: bool) -> None:
    torch.manual_seed(0)
    enc = GaussianContextEncoder(7, 3, (16, 16), use_information_bottleneck=bottleneck)
    ctx = torch.randn(2, 12, 7)
    post = enc(ctx)
    perm = torch.randperm(12)
    shuffled = enc(ctx[:, perm])
    torch.testing.assert_close(post.mean, shuffled.mean)
    torch.testing.assert_close(post.var, shuffled.var)
    assert post.mean.shape == (2, 3) and post.var.shape == (2, 3)
    # Tasks are independent: changing task 1's context leaves task 0's posterior alone.
    ctx2 = ctx.clone()
    ctx2[1] += 1.0
    torch.testing.assert_close(enc(ctx2).mean[0], post.mean[0])


def test_bottleneck_posterior_is_product_of_factors() -> None:
    torch.manual_seed(0)
    enc = GaussianContextEncoder(5, 2, (8,))
    ctx = torch.randn(3, 4, 5)
    mu, var = enc.factors(ctx)
    assert (var > 0).all()
    post = enc(ctx)
    ref_mean, ref_var = product_of_gaussians(mu, var)
    torch.testing.assert_close(post.mean, ref_mean)
    torch.testing.assert_close(post.var, ref_var)
    # More context -> more certainty (variance never grows when a factor is added).
    assert (enc(ctx[:, :3]).var >= post.var - 1e-7).all()


def test_deterministic_variant_is_mean_embedding() -> None:
    torch.manual_seed(0)
    enc = GaussianContextEncoder(5, 2, (8,), use_information_bottleneck=False)
    ctx = torch.randn(3, 4, 5)
    post = enc(ctx)
    torch.testing.assert_close(post.mean, enc.net(ctx).mean(1))
    assert torch.equal(post.var, torch.zeros(3, 2))
    torch.testing.assert_close(post.rsample(), post.mean)


def test_rsample_is_reparameterized() -> None:
    mean = torch.zeros(2, 3, requires_grad=True)
    var = torch.ones(2, 3, requires_grad=True)
    z = GaussianPosterior(mean, var).rsample(torch.Generator().manual_seed(0))
    z.sum().backward()
    assert mean.grad is not None and var.grad is not None


def test_bad_context() -> None:
    enc = GaussianContextEncoder(5, 2, (8,))
    with pytest.raises(ValueError, match="empty"):
        enc(torch.zeros(2, 0, 5))
    with pytest.raises(ValueError, match=r"\(T, N, 5\)"):
        enc(torch.zeros(2, 3, 4))
    with pytest.raises(ValueError, match=r"\(T, N, 5\)"):
        enc(torch.zeros(3, 5))
    with pytest.raises(TypeError, match=r"torch\.Tensor"):
        enc([[0.0] * 5])


def test_low_rank_product_matches_dense_information_form() -> None:
    torch.manual_seed(0)
    t, n, l, r = 3, 6, 4, 2
    mu = torch.randn(t, n, l, dtype=torch.float64)
    var = torch.rand(t, n, l, dtype=torch.float64) + 0.2
    u = torch.randn(t, n, l, r, dtype=torch.float64)
    post = product_of_low_rank_gaussians(mu, var, u)
    lam = torch.diag_embed(1.0 / var) + u @ u.mT  # (T, N, L, L) factor precisions
    cov = torch.linalg.inv(lam.sum(1))
    mean = (cov @ (lam @ mu.unsqueeze(-1)).sum(1)).squeeze(-1)
    torch.testing.assert_close(post.mean, mean)
    torch.testing.assert_close(post.scale @ post.scale.mT, cov)
    torch.testing.assert_close(post.var, torch.diagonal(cov, dim1=-2, dim2=-1))
    torch.testing.assert_close(post.log_det, torch.logdet(cov))
    prior = MultivariateNormal(
        torch.zeros(l, dtype=torch.float64), torch.eye(l, dtype=torch.float64)
    )
    torch.testing.assert_close(
        post.kl_to_standard_normal(), kl_divergence(MultivariateNormal(mean, cov), prior)
    )
    # U = 0 is PEARL's diagonal product.
    diag = product_of_low_rank_gaussians(mu, var, torch.zeros_like(u))
    ref_mean, ref_var = product_of_gaussians(mu, var)
    torch.testing.assert_close(diag.mean, ref_mean)
    torch.testing.assert_close(diag.var, ref_var)


def test_low_rank_factors_triangulate_linear_constraints() -> None:
    # Two transitions that each fix one linear combination of z (z1 = 1, then z1 + z2 = 3):
    # precise rank-1 precisions along (1, 0) and (1, 1), nearly flat diagonals. The product is
    # the intersection of the two lines, (1, 2), which no product of diagonal factors can
    # express from these one-sided constraints.
    mu = torch.tensor([[[1.0, 0.0], [1.5, 1.5]]], dtype=torch.float64)
    var = torch.full((1, 2, 2), 1e4, dtype=torch.float64)
    u = (
        100.0
        * torch.tensor([[[[1.0], [0.0]], [[1.0], [1.0]]]], dtype=torch.float64)
        / torch.tensor([1.0, 2.0**0.5], dtype=torch.float64).view(1, 2, 1, 1)
    )
    post = product_of_low_rank_gaussians(mu, var, u)
    torch.testing.assert_close(
        post.mean, torch.tensor([[1.0, 2.0]], dtype=torch.float64), atol=1e-3, rtol=0
    )
    assert post.var.max() < 1e-3


def test_low_rank_encoder_is_order_invariant_and_reparameterized() -> None:
    torch.manual_seed(0)
    enc = GaussianContextEncoder(7, 3, (16, 16), precision_rank=2)
    ctx = torch.randn(2, 12, 7)
    post = enc(ctx)
    assert post.scale.shape == (2, 3, 3) and post.log_det.shape == (2,)
    shuffled = enc(ctx[:, torch.randperm(12)])
    torch.testing.assert_close(post.mean, shuffled.mean)
    torch.testing.assert_close(post.scale @ post.scale.mT, shuffled.scale @ shuffled.scale.mT)
    assert enc.low_rank_factors(ctx).shape == (2, 12, 3, 2)
    post.rsample(torch.Generator().manual_seed(0)).sum().backward()
    assert all(p.grad is not None for p in enc.parameters())
    with pytest.raises(ValueError, match="precision_rank"):
        GaussianContextEncoder(7, 3, (8,), precision_rank=4)
    with pytest.raises(ValueError, match="bottleneck"):
        GaussianContextEncoder(7, 3, (8,), use_information_bottleneck=False, precision_rank=1)
    with pytest.raises(TypeError, match="precision_rank"):
        GaussianContextEncoder(7, 3, (8,), precision_rank=1.0)
    with pytest.raises(ValueError, match="precision_rank=0"):
        GaussianContextEncoder(7, 3, (8,)).low_rank_factors(ctx)
