"""The observation adapter: an env's observation as the flat float32 vector the agent sees.

- ``Box`` observations are flattened;
- ``Dict`` observations (BallLift: ``"state"`` and ``"field"``) become
  ``concat(vector entries, encode(field / scale))``, where ``encode`` is the conv auto-encoder
  of the RL core, trained once on fields from the initial collection and then frozen
  (``ae.enabled=false`` drops the field instead). ``ae.mode=conv`` follows the field's rank:
  a (C, H, W) field gets the 2D model, a (C, D, H, W) field the 3D one (``ae=conv3d`` sets
  sizes for 16^3 fields); ``scale`` is per channel. ``ae.mode=pool`` (the raw-field ablation,
  (C, H, W) fields) replaces ``encode`` by :func:`pool_field`: the scaled field averaged over
  blocks to an ``ae.pool_shape`` grid and flattened; ``scale`` still comes from the initial
  collection;
- ``algo=sac_oracle`` appends ``family.oracle_features(task)``.

``ObsAdapter`` carries its own state dict (the auto-encoder's weights, the field scale), which
checkpoints save beside the agent's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from pearl_fluid.nets.autoencoder import ConvAutoEncoder, check_resolution

FIELD_KEY = "field"  # Dict-observation entry encoded by the auto-encoder
AE_MODES = ("conv", "pool")  # ae.mode: auto-encoder latent | block-averaged raw field
AE_ARCH_KEYS = ("latent_dim", "base_channels", "max_channels")  # ae.* sizes of the model


def pool_field(field: np.ndarray, shape: Sequence[int]) -> np.ndarray:
    """Average-pool fields over non-overlapping blocks to a ``shape`` grid and flatten.

    Args:
        field: (N, C, H, W) fields (any units; the pooled values keep them).
        shape: (rows, cols) of the grid; each must divide H resp. W.

    Returns:
        (N, C * rows * cols) float32, channel-major (``pooled.reshape(N, C, rows, cols)``
        is the grid); cell (i, j) is the mean over rows ``i*H/rows .. (i+1)*H/rows - 1`` and
        columns ``j*W/cols .. (j+1)*W/cols - 1``.

    Raises:
        ValueError: not a 4-d batch, or a grid that does not divide the field.
    """
    f = np.asarray(field, dtype=np.float32)
    if f.ndim != 4:
        raise ValueError(f"field must be (N, C, H, W), got shape {f.shape}")
    n, c, h, w = f.shape
    rows, cols = check_pool_shape(shape, (c, h, w))
    blocks = f.reshape(n, c, rows, h // rows, cols, w // cols)
    return blocks.mean(axis=(3, 5), dtype=np.float64).astype(np.float32).reshape(n, -1)


def check_pool_shape(shape: Sequence[int], field_shape: Sequence[int]) -> tuple[int, int]:
    """Validate ``ae.pool_shape`` against a (C, H, W) field; returns (rows, cols).

    Raises:
        ValueError: not two integers >= 1 that divide H and W.
    """
    vals = list(shape)
    _, h, w = (int(s) for s in field_shape)
    if (
        len(vals) != 2
        or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in vals)
        or min(vals) < 1
        or h % vals[0]
        or w % vals[1]
    ):
        raise ValueError(
            f"ae.pool_shape must be [rows, cols], integers >= 1 dividing the field's "
            f"{h} x {w} cells, got {vals}"
        )
    return int(vals[0]), int(vals[1])


class ObsAdapter:
    """Flat agent observation from an env observation (see the module docstring).

    Args:
        space: the single-env observation space (Box or Dict).
        oracle_dim: P, width of the appended oracle features (0 = none).
        ae_cfg: the ``ae`` config section (Dict observations with a field only).
        device: torch device of the auto-encoder.

    Raises:
        ValueError: an unknown ``ae.mode``, or a field that mode cannot take (its rank, a
            side too small for the auto-encoder, a pool grid that does not divide it).
    """

    def __init__(
        self,
        space: spaces.Space,
        oracle_dim: int = 0,
        ae_cfg: Mapping[str, Any] | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        self.oracle_dim = int(oracle_dim)
        self.device = torch.device(device)
        self.ae = None
        self.ae_trained = False
        self.field_scale: np.ndarray | None = None
        self.ae_cfg = dict(ae_cfg or {})
        self.mode = str(self.ae_cfg.get("mode", "conv"))
        if self.mode not in AE_MODES:
            raise ValueError(f"ae.mode must be one of {AE_MODES}, got {self.mode!r}")
        self.pool_shape: tuple[int, int] | None = None
        if isinstance(space, spaces.Box):
            self.vector_keys: list[str] = []
            self.base_dim = int(np.prod(space.shape))
            self.field_shape: tuple[int, ...] | None = None
        elif isinstance(space, spaces.Dict):
            self.vector_keys = sorted(k for k in space.spaces if k != FIELD_KEY)
            for k in self.vector_keys:
                if not isinstance(space[k], spaces.Box):
                    raise TypeError(f"Dict observation entry {k!r} must be a Box, got {space[k]}")
            self.base_dim = sum(int(np.prod(space[k].shape)) for k in self.vector_keys)
            self.field_shape = None
            if FIELD_KEY in space.spaces and self.ae_cfg.get("enabled", True):
                self.field_shape = tuple(int(s) for s in space[FIELD_KEY].shape)
                self._check_field()
                if self.mode == "pool":
                    self.pool_shape = check_pool_shape(
                        self.ae_cfg.get("pool_shape", (4, 4)), self.field_shape
                    )
                    self.base_dim += self.field_shape[0] * self.pool_shape[0] * self.pool_shape[1]
                else:
                    self.base_dim += int(self.ae_cfg.get("latent_dim", 16))
        else:
            raise TypeError(f"observation space must be Box or Dict, got {type(space).__name__}")
        self.dim = self.base_dim + self.oracle_dim

    def _check_field(self) -> None:
        """Reject a field the configured mode cannot take, before any collection."""
        shape = self.field_shape
        if len(shape) not in (3, 4):
            raise ValueError(f"field must be (C, H, W) or (C, D, H, W), got shape {shape}")
        if self.mode == "pool" and len(shape) != 3:
            raise ValueError(
                f"ae.mode=pool pools (C, H, W) fields, got a field of shape {shape}; "
                "use ae=conv3d (or ae=conv) for a (C, D, H, W) field"
            )
        if self.mode == "conv":
            try:
                check_resolution(shape[1:])
            except ValueError as err:
                raise ValueError(f"ae.mode=conv on a field of shape {shape}: {err}") from None

    def _per_channel(self, scale: np.ndarray) -> np.ndarray:
        """The (C,) field scale shaped to broadcast over (N, C, *spatial)."""
        return scale.reshape(1, -1, *[1] * (len(self.field_shape) - 1))  # type: ignore[arg-type]

    @property
    def needs_ae(self) -> bool:
        """True while a field must be encoded but :meth:`fit` has not run yet.

        (``mode=pool`` too: its per-channel scale comes from the initial collection.)
        """
        return self.field_shape is not None and not self.ae_trained

    def _build_ae(self) -> torch.nn.Module:
        c, *resolution = self.field_shape  # type: ignore[misc]
        sizes = {k: int(self.ae_cfg[k]) for k in AE_ARCH_KEYS if k in self.ae_cfg}
        model = ConvAutoEncoder(in_channels=c, resolution=resolution, **sizes)
        return model.to(self.device)

    def fit(self, fields: np.ndarray, generator: np.random.Generator) -> dict[str, float]:
        """Train the field auto-encoder once, then freeze it (``mode=pool``: the scale only).

        Args:
            fields: (N, C, H, W) or (N, C, D, H, W) sampled velocity fields (velocity
                components in m/s, then mass).
            generator: NumPy generator (shuffling, held-out split).

        Returns:
            The auto-encoder's training metrics (train / validation MSE); ``mode=pool``:
            ``ae/n_fields``, the number of fields the scale was measured on.
        """
        fields = np.asarray(fields, dtype=np.float32)
        # Per-channel scale so velocity (m/s) and mass (kg/m) channels weigh alike in the MSE.
        per_channel = (0, *range(2, fields.ndim))  # every axis but the channel one
        self.field_scale = (fields.std(axis=per_channel) + 1e-6).astype(np.float32)
        if self.mode == "pool":
            self.ae_trained = True
            return {"ae/n_fields": float(len(fields))}
        from pearl_fluid.algos.ae_train import AETrainConfig, train_autoencoder

        known = {f.name for f in dataclasses.fields(AETrainConfig)}
        kwargs = {k: v for k, v in self.ae_cfg.items() if k in known}
        self.ae = self._build_ae()
        metrics = train_autoencoder(
            self.ae,
            fields / self._per_channel(self.field_scale),
            AETrainConfig(**kwargs),
            generator,
        )
        self.ae.eval()
        for p in self.ae.parameters():
            p.requires_grad_(False)
        self.ae_trained = True
        return {f"ae/{k}": float(v) for k, v in metrics.items() if np.isscalar(v)}

    def __call__(self, obs: Any, oracle: np.ndarray | None = None) -> np.ndarray:
        """Adapt a batch of observations.

        Args:
            obs: (E, ...) array for Box spaces, dict of (E, ...) arrays for Dict spaces.
            oracle: (E, P) oracle features (required when ``oracle_dim > 0``).

        Returns:
            float32 array of shape (E, dim).
        """
        if isinstance(obs, Mapping):
            n = len(next(iter(obs.values())))
            parts = [np.asarray(obs[k], dtype=np.float32).reshape(n, -1) for k in self.vector_keys]
            if self.field_shape is not None:
                if not self.ae_trained:
                    raise RuntimeError("the field auto-encoder is not trained yet")
                field = np.asarray(obs[FIELD_KEY], dtype=np.float32)
                field = field / self._per_channel(self.field_scale)
                if self.pool_shape is not None:
                    parts.append(pool_field(field, self.pool_shape))
                else:
                    with torch.no_grad():
                        latent = self.ae.encode(torch.from_numpy(field).to(self.device))
                    parts.append(latent.cpu().numpy().astype(np.float32))
        else:
            arr = np.asarray(obs, dtype=np.float32)
            n = arr.shape[0]
            parts = [arr.reshape(n, -1)]
        if self.oracle_dim:
            if oracle is None:
                raise ValueError("oracle features are required (algo=sac_oracle)")
            parts.append(np.asarray(oracle, dtype=np.float32).reshape(n, self.oracle_dim))
        return np.concatenate(parts, axis=1)

    def single(self, obs: Any, oracle: np.ndarray | None = None) -> np.ndarray:
        """Adapt one env's observation (no batch axis). Returns (dim,) float32."""
        if isinstance(obs, Mapping):
            batched = {k: np.asarray(v)[None] for k, v in obs.items()}
        else:
            batched = np.asarray(obs)[None]
        return self(batched, None if oracle is None else np.asarray(oracle)[None])[0]

    def state_dict(self) -> dict[str, Any]:
        """Auto-encoder weights and field scale (plain tensors / arrays)."""
        return {
            "dim": self.dim,
            "ae_trained": self.ae_trained,
            "field_scale": self.field_scale,
            "ae": None if self.ae is None else self.ae.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore from :meth:`state_dict` (the auto-encoder comes back frozen).

        Raises:
            ValueError: when the saved adapter has another output width.
        """
        if int(state["dim"]) != self.dim:
            raise ValueError(
                f"checkpoint observation width {state['dim']}, config gives {self.dim}"
            )
        self.ae_trained = bool(state["ae_trained"])
        self.field_scale = state["field_scale"]
        if state["ae"] is not None:
            self.ae = self._build_ae()
            self.ae.load_state_dict(state["ae"])
            self.ae.eval()
            for p in self.ae.parameters():
                p.requires_grad_(False)
