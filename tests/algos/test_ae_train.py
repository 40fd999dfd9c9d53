"""Auto-encoder training: the held-out error drops on smooth fields (2D and 3D), the split is
disjoint and seeded, normalisation is fitted, bad input is rejected."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pearl_fluid.algos.ae_train import AETrainConfig, train_autoencoder
from pearl_fluid.nets.autoencoder import ConvAutoEncoder


def _fields(n: int, rng: np.random.Generator, res: int = 16) -> np.ndarray:
    """Smooth random fields: vx, vy ~ sin/cos waves (m/s), mass ~ 3 + wave (kg/m)."""
    x = np.linspace(0, 1, res)
    xx, yy = np.meshgrid(x, x)
    phase = rng.uniform(0, 2 * np.pi, n)[:, None, None]
    amp = rng.uniform(0.5, 2.0, n)[:, None, None]
    out = np.stack(
        [
            amp * np.sin(6 * xx + phase),
            amp * np.cos(5 * yy + phase),
            3 + np.sin(4 * (xx + yy) + phase),
        ],
        axis=1,
    )
    return out.astype(np.float32)


def test_validation_error_decreases_and_normalisation_is_fitted() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    fields = _fields(120, rng)
    model = ConvAutoEncoder(3, (16, 16), latent_dim=4)
    out = train_autoencoder(model, fields, AETrainConfig(epochs=8, batch_size=16, lr=2e-3), rng)
    assert out["n_train"] + out["n_val"] == 120 and out["n_val"] == 12
    assert len(out["val_mse_history"]) == 8
    assert out["val_mse"] < 0.5 * out["val_mse_initial"]
    assert out["train_mse_history"][-1] < out["train_mse_history"][0]
    # Mass channel mean ~3 kg/m was standardised away.
    assert model.input_mean[2].item() == pytest.approx(3.0, abs=0.2)
    assert not model.training


def _fields_3d(n: int, rng: np.random.Generator, res: int = 8) -> np.ndarray:
    """Smooth random (n, 4, res, res, res) fields: vx, vy, vz waves (m/s), mass ~ 3 + wave."""
    s = np.linspace(0, 1, res)
    z, y, x = np.meshgrid(s, s, s, indexing="ij")
    phase = rng.uniform(0, 2 * np.pi, n)[:, None, None, None]
    amp = rng.uniform(0.5, 2.0, n)[:, None, None, None]
    out = np.stack(
        [
            amp * np.sin(6 * x + phase),
            amp * np.cos(5 * y + phase),
            amp * np.sin(4 * z - phase),
            3 + np.sin(4 * (x + y + z) + phase),
        ],
        axis=1,
    )
    return out.astype(np.float32)


def test_3d_fields_train_with_per_channel_normalisation() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    fields = _fields_3d(64, rng)
    model = ConvAutoEncoder(4, (8, 8, 8), latent_dim=4, base_channels=8)
    out = train_autoencoder(model, fields, AETrainConfig(epochs=10, batch_size=8, lr=3e-3), rng)
    assert out["n_train"] + out["n_val"] == 64 and len(out["val_mse_history"]) == 10
    assert out["val_mse"] < 0.5 * out["val_mse_initial"]
    # Statistics over (N, D, H, W) per channel: 4 channels, mass mean ~3 kg.
    assert model.input_mean.shape == (4,)
    assert model.input_mean[3].item() == pytest.approx(3.0, abs=0.2)
    with pytest.raises(ValueError, match=r"\(N, \(4, 8, 8, 8\)\)"):
        train_autoencoder(model, fields[:, :, 0], None, rng)


def test_bad_input() -> None:
    model = ConvAutoEncoder(3, (16, 16), 4)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"\(N, \(3, 16, 16\)\)"):
        train_autoencoder(model, np.zeros((4, 3, 8, 8)), None, rng)
    with pytest.raises(ValueError, match=">= 2 fields"):
        train_autoencoder(model, np.zeros((1, 3, 16, 16)), None, rng)
    bad = np.zeros((4, 3, 16, 16))
    bad[0, 0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        train_autoencoder(model, bad, None, rng)
    with pytest.raises(ValueError, match="val_fraction"):
        train_autoencoder(model, np.zeros((4, 3, 16, 16)), AETrainConfig(val_fraction=1.0), rng)
