"""Batch renormalisation (Ioffe 2017), the normalisation of CrossQ's critics (Bhatt et al. 2024).

Batch normalisation whose training-time output is corrected toward the running statistics:

    x_hat = (x - mu_B) / sigma_B * r + d,   r = clip(sigma_B / sigma, 1 / r_max, r_max),
                                             d = clip((mu_B - mu) / sigma, -d_max, d_max),

with ``r`` and ``d`` treated as constants in the backward pass, ``mu, sigma`` the running
statistics and ``y = gamma x_hat + beta``. At ``r_max = 1, d_max = 0`` this is batch
normalisation; with the clips open the training output equals what evaluation (running
statistics) gives, which is what lets CrossQ use one critic for Q(s, a) and Q(s', a') without
a target network. Running statistics are updated with ``momentum`` (PyTorch's convention:
``mu <- (1 - momentum) mu + momentum mu_B``; CrossQ's 0.99 in Flax's convention is 0.01 here).

The functional form works on a stacked ensemble: ``x`` of shape (K, N, C) with statistics
(K, C) normalises each member over its own batch.
"""

from __future__ import annotations

import torch

#: CrossQ's limits after its warm-up (Bhatt et al. 2024, App. B; Ioffe 2017 Sec. 4).
R_MAX, D_MAX = 3.0, 5.0


def batch_renorm(
    x: torch.Tensor,
    running_mean: torch.Tensor,
    running_var: torch.Tensor,
    weight: torch.Tensor,
    bias: torch.Tensor,
    training: bool,
    momentum: float = 0.01,
    r_max: float = R_MAX,
    d_max: float = D_MAX,
    eps: float = 1e-3,
) -> torch.Tensor:
    """Batch-renormalise ``x`` over its second-to-last axis (the batch).

    Args:
        x: (N, C), or (K, N, C) for K stacked members.
        running_mean, running_var: (C,) or (K, C) buffers, updated in place when training.
        weight, bias: the affine gain and shift, same shape as the statistics.
        training: use (and update) the batch statistics; else the running ones.
        momentum: weight of the batch statistics in the running update.
        r_max, d_max: clip limits of the correction (1 and 0: batch normalisation).
        eps: added to the variances.

    Returns:
        The normalised ``x``, same shape.
    """
    dtype = x.dtype
    x = x.float()  # statistics in float32, also when autocast runs the products in bf16
    if not training:
        x_hat = (x - running_mean.unsqueeze(-2)) * torch.rsqrt(running_var.unsqueeze(-2) + eps)
        return (x_hat * weight.unsqueeze(-2) + bias.unsqueeze(-2)).to(dtype)
    mean = x.mean(dim=-2)
    var = x.var(dim=-2, unbiased=False)
    std = torch.sqrt(var + eps)
    with torch.no_grad():
        running_std = torch.sqrt(running_var + eps)
        r = (std / running_std).clamp(1.0 / r_max, r_max)
        d = ((mean - running_mean) / running_std).clamp(-d_max, d_max)
        n = x.shape[-2]
        running_mean.lerp_(mean, momentum)
        running_var.lerp_(var * n / max(n - 1, 1), momentum)  # unbiased, as BatchNorm keeps it
    x_hat = (x - mean.unsqueeze(-2)) / std.unsqueeze(-2) * r.unsqueeze(-2) + d.unsqueeze(-2)
    return (x_hat * weight.unsqueeze(-2) + bias.unsqueeze(-2)).to(dtype)
