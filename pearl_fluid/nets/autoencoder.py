"""Convolutional auto-encoder for sampled velocity fields (the seed's Figure 3), in 2D or 3D.

Input: a field of shape (B, C, H, W) or (B, C, D, H, W) (BallLift: C = 3 channels vx, vy
[m/s] and mass [kg/m per cell]; its 3D variant: C = 4 channels vx, vy, vz [m/s] and mass).
The length of ``resolution`` picks the convolutions: ``(H, W)`` builds ``Conv2d`` /
``ConvTranspose2d``, ``(D, H, W)`` builds ``Conv3d`` / ``ConvTranspose3d``; everything else
is the same code. The encoder is a stack of stride-2 convolutions with kernel 4 on every axis
(each halves every side, rounding down) until the smallest side is at most ``4``, then a
linear map to ``latent_dim``. The decoder mirrors it with transposed convolutions whose
``output_padding`` restores the exact size of every encoder stage on every axis, so any sides
>= 8 work (32x32, 48x80, 16^3, 12x20x9, odd sizes...).

Channels are standardised inside the model (``x_n = (x - mean_c) / std_c`` with buffers set by
:meth:`ConvAutoEncoder.set_normalization`, identity by default), so physical units with very
different scales train together; :meth:`ConvAutoEncoder.forward` returns the reconstruction in
the input's units and :meth:`ConvAutoEncoder.loss` the MSE in standardised units.
"""

from __future__ import annotations

import itertools
import math
import operator
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from pearl_fluid.nets.mlp import check_dim

#: Encoder stages stop once the smallest spatial side is at most this many cells.
MIN_SPATIAL = 4
#: Smallest side a field may have: one stride-2 stage must fit before the stop.
MIN_SIDE = 2 * MIN_SPATIAL
#: Convolution and transposed convolution per number of spatial axes.
CONVS: dict[int, tuple[type[nn.Module], type[nn.Module]]] = {
    2: (nn.Conv2d, nn.ConvTranspose2d),
    3: (nn.Conv3d, nn.ConvTranspose3d),
}


def check_resolution(resolution: Sequence[int]) -> tuple[int, ...]:
    """Validate a field's spatial sides, ``(H, W)`` or ``(D, H, W)``, each >= ``MIN_SIDE``.

    Args:
        resolution: the spatial sides of the field (no channel axis).

    Returns:
        The sides as a tuple of ints.

    Raises:
        ValueError: another number of axes, or a side with too few cells; the message names
            the axis.
        TypeError: a side that is not an integer.
    """
    sides = tuple(resolution)
    if len(sides) not in CONVS:
        raise ValueError(
            f"resolution must be (H, W) or (D, H, W), got {len(sides)} axes: {resolution!r}"
        )
    names = ("H", "W") if len(sides) == 2 else ("D", "H", "W")
    out = []
    for name, side in zip(names, sides):
        if isinstance(side, bool):
            raise TypeError(f"resolution {name} must be an int, got bool")
        try:
            side = operator.index(side)  # int or NumPy integer (a shape's entries)
        except TypeError:
            raise TypeError(
                f"resolution {name} must be an int, got {type(side).__name__}"
            ) from None
        if side < MIN_SIDE:
            raise ValueError(
                f"resolution {name} = {side} in {sides}: each side needs >= {MIN_SIDE} cells "
                f"for one stride-2 encoder stage"
            )
        out.append(side)
    return tuple(out)


def _encoder_sizes(resolution: tuple[int, ...]) -> list[tuple[int, ...]]:
    """Spatial sizes at the input of each stage and after the last one."""
    sizes = [tuple(resolution)]
    while min(sizes[-1]) > MIN_SPATIAL:
        sizes.append(tuple(s // 2 for s in sizes[-1]))
    return sizes


class ConvAutoEncoder(nn.Module):
    """Conv encoder to a latent vector and a mirrored transposed-conv decoder, 2D or 3D.

    Args:
        in_channels: ``C`` of the field.
        resolution: ``(H, W)`` (2D convolutions) or ``(D, H, W)`` (3D convolutions) of the
            field, each side >= 8.
        latent_dim: size of the code.
        base_channels: channels of the first stage; each further stage doubles it up to
            ``max_channels``.
        max_channels: cap on the channel count.

    Raises:
        ValueError: a resolution with another number of axes or a side under 8 cells, or a
            size below 1.
    """

    def __init__(
        self,
        in_channels: int = 3,
        resolution: Sequence[int] = (32, 32),
        latent_dim: int = 16,
        base_channels: int = 16,
        max_channels: int = 64,
    ) -> None:
        super().__init__()
        self.in_channels = check_dim(in_channels, "in_channels")
        self.latent_dim = check_dim(latent_dim, "latent_dim")
        check_dim(base_channels, "base_channels")
        check_dim(max_channels, "max_channels")
        self.resolution = check_resolution(resolution)
        self.spatial_dims = len(self.resolution)
        conv, deconv = CONVS[self.spatial_dims]
        self.sizes = _encoder_sizes(self.resolution)
        n_stages = len(self.sizes) - 1
        chans = [self.in_channels] + [
            min(base_channels * 2**i, max_channels) for i in range(n_stages)
        ]
        # Module creation order fixes the parameter initialisation under a seed: keep it.
        self.encoder_convs = nn.ModuleList(
            conv(a, b, kernel_size=4, stride=2, padding=1) for a, b in itertools.pairwise(chans)
        )
        self._bottleneck = (chans[-1], *self.sizes[-1])
        flat = chans[-1] * math.prod(self.sizes[-1])
        self.to_latent = nn.Linear(flat, self.latent_dim)
        self.from_latent = nn.Linear(self.latent_dim, flat)
        # Mirror: stage i maps sizes[i+1] -> sizes[i]; output_padding = the rounding lost,
        # per axis (0 for an even side, 1 for an odd one).
        deconvs = []
        for i in reversed(range(n_stages)):
            pad = tuple(o - 2 * s for o, s in zip(self.sizes[i], self.sizes[i + 1]))
            deconvs.append(
                deconv(
                    chans[i + 1], chans[i], kernel_size=4, stride=2, padding=1, output_padding=pad
                )
            )
        self.decoder_convs = nn.ModuleList(deconvs)
        self.register_buffer("input_mean", torch.zeros(self.in_channels))
        self.register_buffer("input_std", torch.ones(self.in_channels))

    def set_normalization(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Set the per-channel standardisation.

        Args:
            mean: per-channel mean in the field's units, shape (C,).
            std: per-channel standard deviation, shape (C,), positive.
        """
        mean = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
        std = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
        if mean.shape != (self.in_channels,) or std.shape != (self.in_channels,):
            raise ValueError(f"mean and std must have shape ({self.in_channels},)")
        if not torch.all(std > 0):
            raise ValueError(f"std must be > 0, got {std.tolist()}")
        self.input_mean.copy_(mean)
        self.input_std.copy_(std)

    def _check(self, x: torch.Tensor) -> None:
        want = (self.in_channels, *self.resolution)
        if x.dim() != 2 + self.spatial_dims or tuple(x.shape[1:]) != want:
            raise ValueError(f"ConvAutoEncoder expects (B, {want}), got {tuple(x.shape)}")

    def _per_channel(self, v: torch.Tensor) -> torch.Tensor:
        """A (C,) buffer shaped to broadcast over (B, C, *spatial)."""
        return v.reshape(-1, *([1] * self.spatial_dims))

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """Standardise channels: (B, C, *spatial) -> (B, C, *spatial)."""
        return (x - self._per_channel(self.input_mean)) / self._per_channel(self.input_std)

    def _encode_normalized(self, xn: torch.Tensor) -> torch.Tensor:
        h = xn
        for conv in self.encoder_convs:
            h = F.relu(conv(h))
        return self.to_latent(h.flatten(1))

    def _decode_normalized(self, code: torch.Tensor) -> torch.Tensor:
        h = self.from_latent(code).reshape(code.shape[0], *self._bottleneck)
        for deconv in self.decoder_convs:  # ReLU between layers, linear output
            h = deconv(F.relu(h))
        return h

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Latent code of a field.

        Args:
            x: field, shape (B, C, H, W) or (B, C, D, H, W) in physical units, matching
                ``in_channels`` and ``resolution``.

        Returns:
            Code, shape (B, latent_dim).
        """
        self._check(x)
        return self._encode_normalized(self.normalize(x))

    def decode(self, code: torch.Tensor) -> torch.Tensor:
        """Field from a code, in physical units: (B, latent_dim) -> (B, C, *resolution)."""
        xn = self._decode_normalized(code)
        return xn * self._per_channel(self.input_std) + self._per_channel(self.input_mean)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Reconstruction of ``x`` (B, C, *resolution), in the same units and shape."""
        return self.decode(self.encode(x))

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        """Mean squared reconstruction error in standardised units (a scalar)."""
        self._check(x)
        xn = self.normalize(x)
        return F.mse_loss(self._decode_normalized(self._encode_normalized(xn)), xn)

    def freeze(self) -> ConvAutoEncoder:
        """Evaluation mode, no gradients: the encode-only path used by a frozen agent encoder.

        Returns:
            ``self``.
        """
        self.eval()
        self.requires_grad_(False)
        return self
