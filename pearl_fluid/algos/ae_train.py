"""Training of the conv auto-encoder on sampled velocity fields, with a held-out split.

The fields are split once (seeded) into train and validation sets; the model's per-channel
standardisation is fitted on the training split only; Adam minimises the standardised MSE
for ``epochs`` passes over shuffled mini-batches; the validation MSE is measured after every
epoch without gradient. The same routine trains the 2D model on (N, C, H, W) fields and the 3D
one on (N, C, D, H, W) fields: the per-channel statistics reduce over every axis but C.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from pearl_fluid.nets.autoencoder import ConvAutoEncoder


@dataclass
class AETrainConfig:
    """Hyperparameters of :func:`train_autoencoder`.

    Attributes:
        epochs: passes over the training split.
        batch_size: fields per gradient step.
        lr: Adam learning rate.
        weight_decay: Adam L2 weight decay.
        val_fraction: share of the fields held out for validation, in (0, 1).
        normalize: fit the model's per-channel standardisation on the training split.
        device: torch device for training.
    """

    epochs: int = 20
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    val_fraction: float = 0.1
    normalize: bool = True
    device: str = "cpu"

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        if int(self.epochs) < 1:
            raise ValueError(f"epochs must be >= 1, got {self.epochs}")
        if int(self.batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not self.weight_decay >= 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in (0, 1), got {self.val_fraction}")


def _mse(model: ConvAutoEncoder, data: torch.Tensor, batch_size: int) -> float:
    """Mean standardised MSE over ``data`` (weighted by batch size), without gradient."""
    total = 0.0
    with torch.no_grad():
        for i in range(0, data.shape[0], batch_size):
            chunk = data[i : i + batch_size]
            total += float(model.loss(chunk)) * chunk.shape[0]
    return total / data.shape[0]


def train_autoencoder(
    model: ConvAutoEncoder,
    fields: np.ndarray,
    cfg: AETrainConfig | None = None,
    generator: np.random.Generator | None = None,
) -> dict[str, Any]:
    """Fit ``model`` to reconstruct ``fields``.

    Args:
        model: the auto-encoder (trained in place, left in eval mode).
        fields: shape (N, C, *model.resolution), i.e. (N, C, H, W) or (N, C, D, H, W),
            N >= 2.
        cfg: hyperparameters.
        generator: NumPy generator for the split and the shuffling (``None``: seed 0).

    Returns:
        ``{"train_mse", "val_mse"}`` (final, standardised units), the per-epoch histories
        ``"train_mse_history"`` and ``"val_mse_history"``, the initial ``"val_mse_initial"``,
        and ``"n_train"``, ``"n_val"``.
    """
    cfg = AETrainConfig() if cfg is None else cfg
    cfg.validate()
    if not isinstance(model, ConvAutoEncoder):
        raise TypeError(f"model must be a ConvAutoEncoder, got {type(model).__name__}")
    fields = np.asarray(fields)
    want = (model.in_channels, *model.resolution)
    if fields.ndim != 2 + len(model.resolution) or tuple(fields.shape[1:]) != want:
        raise ValueError(f"fields must have shape (N, {want}), got {fields.shape}")
    if fields.shape[0] < 2:
        raise ValueError(f"need >= 2 fields for a train/validation split, got {fields.shape[0]}")
    if not np.all(np.isfinite(fields)):
        raise ValueError("fields hold non-finite values")
    rng = np.random.default_rng(0) if generator is None else generator
    n = fields.shape[0]
    n_val = min(max(1, round(cfg.val_fraction * n)), n - 1)
    perm = rng.permutation(n)
    device = torch.device(cfg.device)
    data = torch.as_tensor(fields, dtype=torch.float32)
    train, val = data[perm[n_val:]].to(device), data[perm[:n_val]].to(device)
    model.to(device)
    if cfg.normalize:
        per_channel = (0, *range(2, train.dim()))  # every axis but the channel one
        std = train.std(dim=per_channel).clamp(min=1e-8)
        model.set_normalization(train.mean(dim=per_channel), std)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    bs = int(cfg.batch_size)
    model.eval()
    val_initial = _mse(model, val, bs)
    train_hist, val_hist = [], []
    for _ in range(int(cfg.epochs)):
        model.train()
        order = torch.as_tensor(rng.permutation(train.shape[0]), device=device)
        total = 0.0
        for i in range(0, train.shape[0], bs):
            batch = train[order[i : i + bs]]
            loss = model.loss(batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * batch.shape[0]
        model.eval()
        train_hist.append(total / train.shape[0])
        val_hist.append(_mse(model, val, bs))
    return {
        "train_mse": train_hist[-1],
        "val_mse": val_hist[-1],
        "val_mse_initial": val_initial,
        "train_mse_history": train_hist,
        "val_mse_history": val_hist,
        "n_train": int(train.shape[0]),
        "n_val": int(n_val),
    }
