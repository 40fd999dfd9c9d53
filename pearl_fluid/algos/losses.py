"""SAC and PEARL losses as pure functions of tensors, each returning ``(loss, metrics)``.

``metrics`` maps a namespaced name to a detached 0-d tensor (converted to floats once per
update by the caller, so no loss forces a device synchronisation). Shapes: N = T * B flattened
transitions, K = number of Q networks (2), L = latent dimension.

The equations (``y`` is the critic target, ``alpha`` the entropy temperature):

- value-target backup (PEARL, the seed's eq. 4):
  ``y = s_r r + gamma (1 - d) V_bar(s', z)``
- twin-target backup (SAC v2):
  ``y = s_r r + gamma (1 - d) (min_k Q_bar_k(s', a') - alpha log pi(a' | s', z))``, ``a' ~ pi``
- critic: ``L_Q = sum_k mean_n (Q_k(s, a, z) - y)^2``
- value: ``L_V = mean_n (V(s, z) - [min_k Q_k(s, a~, z) - alpha log pi(a~ | s, z)])^2``
- policy (eq. 5, the KL to exp(Q)/Z up to a constant):
  ``L_pi = mean_n (alpha log pi(a~ | s, z) - min_k Q_k(s, a~, z))
  + w_mu mean(mu^2) + w_sigma mean(log sigma^2) + w_u mean(sum u^2)``
- temperature: ``L_alpha = -mean_n log(alpha) (log pi(a~ | s, z) + H_target)``
- information bottleneck (eq. 8): ``L_KL = lambda sum_t KL(q(z | c_t) || N(0, I))``

Brackets ``[...]`` and ``y`` are constants (no gradient); ``s_r`` is the reward scale.

With n-step returns (``algo.n_step``) ``r`` is the discounted sum of the next ``m <= n``
rewards, ``s'`` the state ``m`` steps ahead and ``gamma`` becomes the per-row ``gamma^m``
(``discount`` given as an (N, 1) tensor; ``pearl_fluid.data.buffer``).
"""

from __future__ import annotations

import torch

from pearl_fluid.nets.encoder import kl_to_standard_normal

Metrics = dict[str, torch.Tensor]


def value_target_backup(
    rewards: torch.Tensor,
    terminals: torch.Tensor,
    next_v: torch.Tensor,
    discount: float | torch.Tensor,
    reward_scale: float,
) -> torch.Tensor:
    """PEARL's critic target ``s_r r + gamma (1 - d) V_bar(s', z)``.

    Args:
        rewards: shape (N, 1).
        terminals: 1.0 where terminated, shape (N, 1).
        next_v: target-network value of the next state, shape (N, 1).
        discount: ``gamma``, or per row ``gamma^m`` of an n-step batch, shape (N, 1).
        reward_scale: ``s_r``.

    Returns:
        ``y``, shape (N, 1), detached.
    """
    return (reward_scale * rewards + discount * (1.0 - terminals) * next_v).detach()


def twin_target_backup(
    rewards: torch.Tensor,
    terminals: torch.Tensor,
    next_q: torch.Tensor,
    next_log_prob: torch.Tensor,
    alpha: torch.Tensor | float,
    discount: float | torch.Tensor,
    reward_scale: float,
) -> torch.Tensor:
    """SAC v2's target ``s_r r + gamma (1 - d) (min_k Q_bar_k(s', a') - alpha log pi(a'|s'))``.

    Args:
        rewards: shape (N, 1).
        terminals: shape (N, 1).
        next_q: target Q values of the sampled next action, shape (K, N, 1).
        next_log_prob: ``log pi(a' | s')``, shape (N, 1).
        alpha: temperature (scalar).
        discount: ``gamma``, or per row ``gamma^m`` of an n-step batch, shape (N, 1).
        reward_scale: ``s_r``.

    Returns:
        ``y``, shape (N, 1), detached.
    """
    soft_v = next_q.amin(dim=0) - alpha * next_log_prob
    return (reward_scale * rewards + discount * (1.0 - terminals) * soft_v).detach()


def twin_q_loss(q_pred: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, Metrics]:
    """Sum over the K critics of the mean squared error to the common target.

    Args:
        q_pred: shape (K, N, 1).
        target: shape (N, 1) (treated as a constant).

    Returns:
        ``(loss, metrics)`` with ``losses/qf{k}`` per critic, ``q/mean`` and ``q/target_mean``.
    """
    if q_pred.dim() != 3 or q_pred.shape[1:] != target.shape:
        raise ValueError(
            f"twin_q_loss: q_pred {tuple(q_pred.shape)} must be (K, *target.shape), "
            f"target {tuple(target.shape)}"
        )
    per_critic = (q_pred - target.detach()).pow(2).mean(dim=(1, 2))  # (K,)
    metrics = {f"losses/qf{k + 1}": per_critic[k].detach() for k in range(q_pred.shape[0])}
    metrics["q/mean"] = q_pred.detach().mean()
    metrics["q/target_mean"] = target.detach().mean()
    return per_critic.sum(), metrics


def value_loss(
    v_pred: torch.Tensor,
    min_q_new: torch.Tensor,
    log_prob: torch.Tensor,
    alpha: torch.Tensor | float = 1.0,
) -> tuple[torch.Tensor, Metrics]:
    """MSE of ``V(s, z)`` to the soft value ``min_k Q_k(s, a~) - alpha log pi(a~ | s)``.

    Args:
        v_pred: shape (N, 1).
        min_q_new: min over critics at a fresh policy action, shape (N, 1).
        log_prob: ``log pi(a~ | s)``, shape (N, 1).
        alpha: temperature (1 in PEARL, whose temperature lives in the reward scale).

    Returns:
        ``(loss, {"losses/vf", "v/mean"})``.
    """
    target = (min_q_new - alpha * log_prob).detach()
    loss = (v_pred - target).pow(2).mean()
    return loss, {"losses/vf": loss.detach(), "v/mean": v_pred.detach().mean()}


def policy_loss(
    log_prob: torch.Tensor,
    min_q_new: torch.Tensor,
    alpha: torch.Tensor | float,
    mean: torch.Tensor,
    log_std: torch.Tensor,
    pre_tanh: torch.Tensor | None = None,
    mean_reg: float = 0.0,
    std_reg: float = 0.0,
    pre_activation_reg: float = 0.0,
) -> tuple[torch.Tensor, Metrics]:
    """Reparameterized SAC policy loss with PEARL's optional regularizers.

    Args:
        log_prob: ``log pi(a~ | s)`` of the reparameterized action, shape (N, 1).
        min_q_new: ``min_k Q_k(s, a~)`` (differentiable in ``a~``), shape (N, 1).
        alpha: temperature.
        mean: pre-squash Gaussian mean, shape (N, A).
        log_std: log standard deviation, shape (N, A).
        pre_tanh: pre-squash sample, shape (N, A) (only needed with ``pre_activation_reg``).
        mean_reg: ``w_mu`` (PEARL: 1e-3).
        std_reg: ``w_sigma`` (PEARL: 1e-3).
        pre_activation_reg: ``w_u`` (PEARL: 0).

    Returns:
        ``(loss, {"losses/policy", "policy/entropy", "policy/log_std_mean"})``; the entropy
        is the Monte-Carlo estimate ``-mean(log pi)``.
    """
    loss = (alpha * log_prob - min_q_new).mean()
    if mean_reg:
        loss = loss + mean_reg * mean.pow(2).mean()
    if std_reg:
        loss = loss + std_reg * log_std.pow(2).mean()
    if pre_activation_reg:
        if pre_tanh is None:
            raise ValueError("policy_loss: pre_activation_reg > 0 needs pre_tanh")
        loss = loss + pre_activation_reg * pre_tanh.pow(2).sum(dim=-1).mean()
    return loss, {
        "losses/policy": loss.detach(),
        "policy/entropy": -log_prob.detach().mean(),
        "policy/log_std_mean": log_std.detach().mean(),
    }


def alpha_loss(
    log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float
) -> tuple[torch.Tensor, Metrics]:
    """Automatic entropy tuning: ``-mean(log alpha * (log pi + H_target))``.

    Args:
        log_alpha: learnable scalar tensor.
        log_prob: ``log pi(a~ | s)``, shape (N, 1) (treated as a constant).
        target_entropy: ``H_target`` (commonly ``-A``).

    Returns:
        ``(loss, {"losses/alpha"})``.
    """
    loss = -(log_alpha * (log_prob.detach() + target_entropy)).mean()
    return loss, {"losses/alpha": loss.detach()}


def kl_loss(
    mean: torch.Tensor, var: torch.Tensor, kl_lambda: float, log_det: torch.Tensor | None = None
) -> tuple[torch.Tensor, Metrics]:
    """Information bottleneck ``lambda sum_t KL(N(mean_t, Sigma_t) || N(0, I))`` (oyster sums
    over the tasks of the meta-batch).

    Args:
        mean: posterior means, shape (T, L).
        var: posterior (marginal) variances, shape (T, L).
        kl_lambda: ``lambda`` (PEARL: 0.1).
        log_det: ``log det Sigma_t``, shape (T,), for a full covariance; ``None`` = diagonal.

    Returns:
        ``(loss, {"encoder/kl"})`` where the metric is the mean KL per task (nats).
    """
    kl = kl_to_standard_normal(mean, var, log_det)  # (T,)
    return kl_lambda * kl.sum(), {"encoder/kl": kl.detach().mean()}
