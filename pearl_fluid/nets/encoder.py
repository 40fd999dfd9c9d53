"""Gaussian context encoder (PEARL): per-transition Gaussian factors, multiplied into a posterior.

Each context transition ``c_n = (s, a, r[, s'])`` is mapped by an MLP to a Gaussian factor
``Psi(z | c_n) = N(mu_n, sigma_n^2)`` (diagonal; ``sigma_n^2 = softplus(.)``, clamped below at
``1e-7``). The posterior is their normalised product (the seed's eq. 7, oyster's
``_product_of_gaussians``)

    sigma^2 = 1 / sum_n (1 / sigma_n^2),        mu = sigma^2 * sum_n (mu_n / sigma_n^2),

which does not depend on the order of the context. The information bottleneck (eq. 8) is
``KL(q(z | c) || N(0, I)) = 1/2 sum_l (sigma_l^2 + mu_l^2 - 1 - log sigma_l^2)``.
The deterministic variant (``use_information_bottleneck=False``, for ablations) outputs only
``mu_n`` and takes ``z = mean_n mu_n`` (variance zero), as oyster does.

**Low-rank precision factors** (``precision_rank = r > 0``, not in oyster): each factor also
outputs ``U_n`` (L x r) and has the precision ``Lambda_n = diag(1 / sigma_n^2) + U_n U_n^T``,
so the product is a full-covariance Gaussian in information form

    Lambda = sum_n Lambda_n,        mu = Lambda^-1 sum_n Lambda_n mu_n.

Why: a diagonal factor can only say "z_l is near mu_nl" for each axis separately. Many tasks
make one transition a *linear constraint* on the task, not a point estimate: on the point robot
``r = -|s - g|`` with ``|g| = 1`` gives ``s . g = (|s|^2 + 1 - r^2) / 2``, a line in goal space
along which a diagonal Gaussian cannot lie unless it happens to be axis-aligned. With rank-r
precisions the product of such factors is least squares on the constraints, so two
transitions from different directions pin the task down (docs/pearl.md, "Encoder precision").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from pearl_fluid.nets.mlp import MLP, check_dim

#: Lower clamp of each factor's variance (oyster's value): keeps 1 / sigma_n^2 finite.
MIN_FACTOR_VARIANCE = 1e-7


class GaussianPosterior(NamedTuple):
    """A Gaussian over the latent task variable, one per task: diagonal, or full when
    ``scale`` is given.

    Attributes:
        mean: shape (T, L).
        var: the marginal variances ``diag(Sigma)``, shape (T, L) (all zeros for the
            deterministic encoder).
        scale: ``None`` (diagonal ``Sigma = diag(var)``) or a square root ``S`` of the full
            covariance, ``Sigma = S S^T``, shape (T, L, L).
        log_det: ``None`` or ``log det Sigma`` per task, shape (T,) (kept because ``S`` comes
            from a Cholesky factor whose log-determinant is exact and cheap).
    """

    mean: torch.Tensor
    var: torch.Tensor
    scale: torch.Tensor | None = None
    log_det: torch.Tensor | None = None

    def rsample(
        self, generator: torch.Generator | None = None, eps: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Reparameterized sample ``z = mean + sqrt(var) * eps`` (``mean + S eps`` when full).

        Args:
            generator: torch generator for ``eps`` (``None``: the global one).
            eps: standard normal noise drawn by the caller, shape (T, L); ``None`` draws it
                from ``generator`` (a compiled update passes it, as a graph takes no generator).

        Returns:
            ``z``, shape (T, L).
        """
        if eps is None:
            eps = torch.randn(
                self.mean.shape, generator=generator, device=self.mean.device, dtype=self.mean.dtype
            )
        if self.scale is not None:
            return self.mean + (self.scale @ eps.unsqueeze(-1)).squeeze(-1)
        return self.mean + self.var.sqrt() * eps

    def kl_to_standard_normal(self) -> torch.Tensor:
        """``KL(N(mean, Sigma) || N(0, I))`` per task.

        Returns:
            Shape (T,).
        """
        return kl_to_standard_normal(self.mean, self.var, self.log_det)


def product_of_gaussians(
    means: torch.Tensor, variances: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised product of N diagonal Gaussian factors per task.

    Args:
        means: factor means, shape (T, N, L).
        variances: factor variances, shape (T, N, L), positive.

    Returns:
        ``(mean, var)`` of the product, each shape (T, L).
    """
    variances = variances.clamp(min=MIN_FACTOR_VARIANCE)
    precision = variances.reciprocal()
    var = precision.sum(dim=1).reciprocal()
    mean = var * (means * precision).sum(dim=1)
    return mean, var


def product_of_low_rank_gaussians(
    means: torch.Tensor, variances: torch.Tensor, factors: torch.Tensor
) -> GaussianPosterior:
    """Normalised product of N Gaussian factors with precisions ``diag(1 / var_n) + U_n U_n^T``.

    Args:
        means: factor means, shape (T, N, L).
        variances: diagonal parts, shape (T, N, L), positive.
        factors: ``U_n``, shape (T, N, L, r).

    Returns:
        The full-covariance posterior (``scale`` = ``C^-T`` for the Cholesky factor ``C`` of the
        summed precision, so ``scale @ scale^T = Lambda^-1``).
    """
    dtype = means.dtype
    # Cholesky and triangular solves in at least float32, also under bf16 autocast.
    work = torch.promote_types(dtype, torch.float32)
    means, factors = means.to(work), factors.to(work)
    inv_var = variances.to(work).clamp(min=MIN_FACTOR_VARIANCE).reciprocal()
    eye = torch.eye(means.shape[-1], device=means.device, dtype=work)
    # sum_n diag(1/var_n) + U_n U_n^T and sum_n Lambda_n mu_n, without forming the N matrices.
    precision = torch.diag_embed(inv_var.sum(1)) + torch.einsum("tnlr,tnmr->tlm", factors, factors)
    eta = (inv_var * means).sum(1) + torch.einsum(
        "tnlr,tnr->tl", factors, torch.einsum("tnlr,tnl->tnr", factors, means)
    )
    chol = torch.linalg.cholesky(precision)
    mean = torch.cholesky_solve(eta.unsqueeze(-1), chol).squeeze(-1)
    scale = torch.linalg.solve_triangular(chol.mT, eye.expand_as(chol), upper=True)
    var = scale.pow(2).sum(-1)
    log_det = -2.0 * torch.diagonal(chol, dim1=-2, dim2=-1).log().sum(-1)
    return GaussianPosterior(mean.to(dtype), var.to(dtype), scale.to(dtype), log_det.to(dtype))


def kl_to_standard_normal(
    mean: torch.Tensor, var: torch.Tensor, log_det: torch.Tensor | None = None
) -> torch.Tensor:
    """``KL(N(mean, Sigma) || N(0, I)) = 1/2 (tr Sigma + |mean|^2 - L - log det Sigma)``.

    Args:
        mean: shape (..., L).
        var: the diagonal of ``Sigma``, shape (..., L), positive.
        log_det: ``log det Sigma``, shape (...); ``None`` = ``Sigma`` is diagonal.

    Returns:
        Shape (...,).
    """
    if log_det is None:
        return 0.5 * (var + mean.pow(2) - 1.0 - var.log()).sum(dim=-1)
    return 0.5 * ((var + mean.pow(2)).sum(dim=-1) - mean.shape[-1] - log_det)


class GaussianContextEncoder(nn.Module):
    """Maps a context (T tasks x N transitions x C features) to a posterior over z.

    Args:
        context_dim: ``C`` = obs_dim + action_dim + 1 (+ obs_dim with next observations).
        latent_dim: ``L``.
        hidden_sizes: widths of the per-transition MLP (PEARL: 200, 200, 200).
        use_information_bottleneck: Gaussian factors and a KL bottleneck (PEARL's default);
            ``False`` = deterministic mean embedding.
        precision_rank: ``r``: 0 = diagonal factors (PEARL); > 0 adds a rank-r term to each
            factor's precision (full-covariance posterior; needs the bottleneck).
    """

    def __init__(
        self,
        context_dim: int,
        latent_dim: int,
        hidden_sizes: Sequence[int],
        use_information_bottleneck: bool = True,
        precision_rank: int = 0,
    ) -> None:
        super().__init__()
        self.context_dim = check_dim(context_dim, "context_dim")
        self.latent_dim = check_dim(latent_dim, "latent_dim")
        self.use_information_bottleneck = bool(use_information_bottleneck)
        if isinstance(precision_rank, bool) or not isinstance(precision_rank, int):
            raise TypeError(f"precision_rank must be an int, got {precision_rank!r}")
        if not 0 <= precision_rank <= self.latent_dim:
            raise ValueError(
                f"precision_rank must be in [0, latent_dim={self.latent_dim}], got {precision_rank}"
            )
        if precision_rank and not self.use_information_bottleneck:
            raise ValueError("precision_rank > 0 needs use_information_bottleneck=True")
        self.precision_rank = precision_rank
        # Per transition: mu (L), pre-softplus variance (L) and U (L x r); mu only without IB.
        heads = 2 + precision_rank if self.use_information_bottleneck else 1
        self.net = MLP(self.context_dim, heads * self.latent_dim, hidden_sizes)

    def _heads(
        self, context: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """One pass of the per-transition MLP, split into its heads.

        Returns:
            ``(means, variances, U)``: (T, N, L), (T, N, L) (zero when deterministic) and
            (T, N, L, r) (``None`` when ``precision_rank`` is 0).
        """
        self._check(context)
        out = self.net(context)
        if not self.use_information_bottleneck:
            return out, torch.zeros_like(out), None
        l, r = self.latent_dim, self.precision_rank
        mu, pre_var, u = out.split((l, l, l * r), dim=-1)
        return mu, F.softplus(pre_var), u.unflatten(-1, (l, r)) if r else None

    def factors(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-transition Gaussian factors (their diagonal part when ``precision_rank > 0``).

        Args:
            context: shape (T, N, C).

        Returns:
            ``(means, variances)``, each (T, N, L) (variances zero when deterministic).
        """
        mu, var, _ = self._heads(context)
        return mu, var

    def low_rank_factors(self, context: torch.Tensor) -> torch.Tensor:
        """The ``U_n`` of each factor's precision (``precision_rank > 0`` only).

        Args:
            context: shape (T, N, C).

        Returns:
            Shape (T, N, L, r).
        """
        if not self.precision_rank:
            raise ValueError("low_rank_factors: this encoder has precision_rank=0")
        return self._heads(context)[2]

    def forward(self, context: torch.Tensor) -> GaussianPosterior:
        """Posterior over z for each task's context.

        Args:
            context: shape (T, N, C), N >= 1.

        Returns:
            :class:`GaussianPosterior` with mean and var of shape (T, L) (and ``scale``,
            ``log_det`` when ``precision_rank > 0``).
        """
        mu, var, u = self._heads(context)
        if not self.use_information_bottleneck:
            mean = mu.mean(dim=1)
            return GaussianPosterior(mean, torch.zeros_like(mean))
        if u is not None:
            return product_of_low_rank_gaussians(mu, var, u)
        return GaussianPosterior(*product_of_gaussians(mu, var))

    def _check(self, context: torch.Tensor) -> None:
        if not isinstance(context, torch.Tensor):
            raise TypeError(f"context must be a torch.Tensor, got {type(context).__name__}")
        if context.dim() != 3 or context.shape[-1] != self.context_dim:
            raise ValueError(
                f"context must have shape (T, N, {self.context_dim}) = (tasks, transitions, "
                f"obs+action+reward[+next_obs]), got {tuple(context.shape)}"
            )
        if context.shape[0] == 0 or context.shape[1] == 0:
            raise ValueError(
                f"context is empty: shape {tuple(context.shape)}; need >= 1 task and >= 1 "
                "transition (use the prior for an empty context)"
            )
