"""Conv auto-encoder, 2D and 3D: shapes for several resolutions, the 2D model unchanged under a
seed (checkpoints keep loading), normalisation round trip, frozen encoder, a falling 3D loss,
bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from pearl_fluid.nets.autoencoder import ConvAutoEncoder


@pytest.mark.parametrize(
    "resolution",
    [(32, 32), (64, 64), (24, 40), (33, 17), (16, 16, 16), (8, 8, 8), (9, 17, 8), (12, 20, 10)],
)
def test_shapes(resolution: tuple[int, ...]) -> None:
    torch.manual_seed(0)
    c = 3 if len(resolution) == 2 else 4
    ae = ConvAutoEncoder(c, resolution, latent_dim=6)
    x = torch.randn(2, c, *resolution)
    assert ae.encode(x).shape == (2, 6)
    assert ae(x).shape == x.shape
    assert ae.decode(torch.randn(3, 6)).shape == (3, c, *resolution)
    assert ae.loss(x).dim() == 0


def test_3d_builds_3d_convolutions_mirrored_per_axis() -> None:
    ae = ConvAutoEncoder(4, (16, 9, 12), latent_dim=8)
    # Every side halves (rounding down) until the smallest is <= 4: 9 -> 4 after one stage.
    assert ae.sizes == [(16, 9, 12), (8, 4, 6)]
    assert all(isinstance(m, nn.Conv3d) for m in ae.encoder_convs)
    assert all(isinstance(m, nn.ConvTranspose3d) for m in ae.decoder_convs)
    # output_padding restores the odd side only.
    assert ae.decoder_convs[0].output_padding == (0, 1, 0)
    assert ae.to_latent.in_features == 16 * 8 * 4 * 6
    sixteen = ConvAutoEncoder(4, (16, 16, 16), latent_dim=32)
    assert sixteen.sizes[-1] == (4, 4, 4) and sixteen._bottleneck == (32, 4, 4, 4)


# Reference of the 2D model before it became dimension-generic: seed 0,
# ConvAutoEncoder(3, (33, 17), latent_dim=6); parameter sums in float64 and the outputs on
# torch.randn(2, 3, 33, 17) from a generator seeded 1.
REF_2D_SHAPES = {
    "input_mean": (3,),
    "input_std": (3,),
    "encoder_convs.0.weight": (16, 3, 4, 4),
    "encoder_convs.0.bias": (16,),
    "encoder_convs.1.weight": (32, 16, 4, 4),
    "encoder_convs.1.bias": (32,),
    "to_latent.weight": (6, 1024),
    "to_latent.bias": (6,),
    "from_latent.weight": (1024, 6),
    "from_latent.bias": (1024,),
    "decoder_convs.0.weight": (32, 16, 4, 4),
    "decoder_convs.0.bias": (16,),
    "decoder_convs.1.weight": (16, 3, 4, 4),
    "decoder_convs.1.bias": (3,),
}
REF_2D_PARAMS = (18.7001119283, 433.809426325, 290773.889152)  # sum, sum of squares, index-weighted
REF_2D_OUTPUT = (133.846187156, 26.3080106299, 0.252932742238)  # sum, sum of squares, code sum


def test_2d_model_matches_the_reference_under_a_seed() -> None:
    torch.manual_seed(0)
    ae = ConvAutoEncoder(3, (33, 17), latent_dim=6)
    assert all(isinstance(m, nn.Conv2d) for m in ae.encoder_convs)
    state = ae.state_dict()
    assert {k: tuple(v.shape) for k, v in state.items()} == REF_2D_SHAPES
    flat = torch.cat([v.double().flatten() for v in state.values()])
    weights = torch.arange(len(flat), dtype=torch.float64)
    got = (flat.sum().item(), (flat**2).sum().item(), (flat * weights).sum().item())
    np.testing.assert_allclose(got, REF_2D_PARAMS, rtol=1e-9)
    x = torch.randn(2, 3, 33, 17, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        y, code = ae(x).double(), ae.encode(x).double()
    got = (y.sum().item(), (y**2).sum().item(), code.sum().item())
    np.testing.assert_allclose(got, REF_2D_OUTPUT, rtol=1e-5)


@pytest.mark.parametrize("resolution", [(16, 16), (8, 10, 12)])
def test_normalization_maps_units_back(resolution: tuple[int, ...]) -> None:
    torch.manual_seed(0)
    ae = ConvAutoEncoder(2, resolution, 4)
    scale = torch.tensor([10.0, 0.1]).reshape(2, *[1] * len(resolution))
    x = torch.randn(3, 2, *resolution) * scale + 5.0
    code = ae.encode(x)
    ae.set_normalization(torch.tensor([5.0, 5.0]), torch.tensor([10.0, 0.1]))
    # Standardised input: encode sees (x - 5) / std; decode returns physical units.
    xn = ae.normalize(x)
    torch.testing.assert_close(xn.mean(), torch.tensor(0.0), atol=0.2, rtol=0)
    torch.testing.assert_close(xn.std(), torch.tensor(1.0), atol=0.2, rtol=0)
    assert not torch.allclose(code, ae.encode(x))
    rec = ae(x)
    torch.testing.assert_close(ae.normalize(rec), ae._decode_normalized(ae._encode_normalized(xn)))
    with pytest.raises(ValueError, match="std"):
        ae.set_normalization(torch.zeros(2), torch.tensor([1.0, 0.0]))


@pytest.mark.parametrize("resolution", [(16, 16), (8, 8, 8)])
def test_freeze_stops_gradients(resolution: tuple[int, ...]) -> None:
    ae = ConvAutoEncoder(3, resolution, 4).freeze()
    assert not ae.training
    assert all(not p.requires_grad for p in ae.parameters())
    assert not ae.encode(torch.randn(1, 3, *resolution)).requires_grad


def _smooth_fields_3d(n: int, res: int, gen: torch.Generator) -> torch.Tensor:
    """(n, 4, res, res, res) waves: vx, vy, vz (m/s) of random phase, mass ~ 3 + wave (kg)."""
    s = torch.linspace(0, 1, res)
    z, y, x = torch.meshgrid(s, s, s, indexing="ij")
    phase = torch.rand(n, 1, 1, 1, generator=gen) * 2 * torch.pi
    amp = 0.5 + 1.5 * torch.rand(n, 1, 1, 1, generator=gen)
    return torch.stack(
        [
            amp * torch.sin(6 * x + phase),
            amp * torch.cos(5 * y + phase),
            amp * torch.sin(4 * z - phase),
            3 + torch.sin(4 * (x + y + z) + phase),
        ],
        dim=1,
    )


def test_3d_loss_decreases_on_smooth_fields() -> None:
    torch.manual_seed(0)
    fields = _smooth_fields_3d(32, 8, torch.Generator().manual_seed(0))
    ae = ConvAutoEncoder(4, (8, 8, 8), latent_dim=4, base_channels=8)
    dims = (0, 2, 3, 4)
    ae.set_normalization(fields.mean(dim=dims), fields.std(dim=dims))
    opt = torch.optim.Adam(ae.parameters(), lr=3e-3)
    with torch.no_grad():
        first = ae.loss(fields).item()
    for _ in range(60):
        loss = ae.loss(fields)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        assert ae.loss(fields).item() < 0.4 * first  # about 0.22 at seeds 0-2


def test_bad_input() -> None:
    ae = ConvAutoEncoder(3, (16, 16), 4)
    with pytest.raises(ValueError, match=r"\(3, 16, 16\)"):
        ae.encode(torch.randn(1, 3, 16, 8))
    with pytest.raises(ValueError, match="resolution"):
        ConvAutoEncoder(3, (4, 16), 4)
    with pytest.raises(ValueError, match="latent_dim"):
        ConvAutoEncoder(3, (16, 16), 0)
    # 3D: the culprit axis is named; rank and channel mismatches name the expected shape.
    with pytest.raises(ValueError, match=r"resolution W = 6 in \(16, 16, 6\).*>= 8 cells"):
        ConvAutoEncoder(4, (16, 16, 6), 4)
    with pytest.raises(ValueError, match=r"\(H, W\) or \(D, H, W\), got 4 axes"):
        ConvAutoEncoder(4, (16, 16, 16, 16), 4)
    with pytest.raises(ValueError, match=r"\(H, W\) or \(D, H, W\), got 1 axes"):
        ConvAutoEncoder(4, (16,), 4)
    with pytest.raises(TypeError, match="resolution D must be an int"):
        ConvAutoEncoder(4, (16.0, 16, 16), 4)
    ae3 = ConvAutoEncoder(4, (8, 8, 8), 4)
    with pytest.raises(ValueError, match=r"\(4, 8, 8, 8\)"):
        ae3.encode(torch.randn(1, 4, 8, 8))
    with pytest.raises(ValueError, match=r"\(4, 8, 8, 8\)"):
        ae3.encode(torch.randn(1, 3, 8, 8, 8))
    # NumPy integers (a field's shape) are sides too.
    assert ConvAutoEncoder(4, np.array([8, 8, 8]), 4).resolution == (8, 8, 8)
