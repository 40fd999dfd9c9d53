"""Batch renormalisation: batch norm at r_max = 1, d_max = 0; running statistics at eval."""

from __future__ import annotations

import torch

from pearl_fluid.nets.batch_renorm import batch_renorm


def test_closed_clips_are_batch_norm_and_the_running_update_matches_torch() -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(64, 5, generator=g) * 3 + 2
    bn = torch.nn.BatchNorm1d(5, eps=1e-3, momentum=0.01)
    with torch.no_grad():
        bn.weight.uniform_(0.5, 1.5, generator=g)
        bn.bias.uniform_(-1, 1, generator=g)
    mean, var = torch.zeros(5), torch.ones(5)
    out = batch_renorm(x, mean, var, bn.weight, bn.bias, True, 0.01, r_max=1.0, d_max=0.0)
    torch.testing.assert_close(out, bn(x))
    torch.testing.assert_close(mean, bn.running_mean)
    torch.testing.assert_close(var, bn.running_var)
    bn.eval()
    out = batch_renorm(x, mean, var, bn.weight, bn.bias, False)
    torch.testing.assert_close(out, bn(x))


def test_open_clips_give_the_running_statistics_output_and_batch_gradients() -> None:
    """With r and d inside their clips the training output is the evaluation output, while
    the gradient still flows through the batch statistics."""
    g = torch.Generator().manual_seed(1)
    x = (torch.randn(2, 256, 3, generator=g) * 2 + 1).requires_grad_()
    mean, var = torch.full((2, 3), 0.9), torch.full((2, 3), 3.5)  # near the batch's
    w, b = torch.ones(2, 3), torch.zeros(2, 3)
    train = batch_renorm(x, mean.clone(), var.clone(), w, b, True, momentum=0.0)
    evaluation = batch_renorm(x, mean, var, w, b, False)
    torch.testing.assert_close(train, evaluation, atol=1e-4, rtol=1e-4)
    train.sum().backward()
    # d(sum x_hat)/dx through the batch statistics is zero (the mean is subtracted); an eval
    # forward would give gamma / sigma instead.
    torch.testing.assert_close(x.grad, torch.zeros_like(x), atol=1e-5, rtol=0)
