"""Multi-layer perceptrons: a plain MLP and an ensemble MLP with stacked weights.

The ensemble MLP holds ``K`` independent networks of one shape (e.g. the twin Q critics of SAC)
as stacked weights, one (K, in, out) tensor per layer, and evaluates them on one shared input,
member by member with 2-D products (faster on the CPU than one batched product per layer, see
:func:`_ensemble_forward`). The input may be given as column blocks, so that a loss needing the
gradient of only some inputs (the critic loss: only ``z``) does not pay for the others. It can
also run with its parameters detached (``detach_params=True``), so a loss can differentiate
through the network to its *inputs* (SAC's policy loss through the critics) without touching
the network's weights.

:meth:`EnsembleMLP.min_detached` is that detached evaluation followed by the minimum over the
members (SAC's ``min_k Q_k(s, a~)`` in the policy loss); autograd's ``amin`` sends each row's
gradient to the member attaining the minimum (ties share it equally).

Both networks optionally put a LayerNorm (with learned gain and bias) after each hidden linear
layer, before the ReLU (``layer_norm=True``; ``algo.critic_layer_norm`` for the critics).
Without it they hold exactly the parameters and compute exactly the values they always did.
The ensemble can instead batch-renormalise its input and each hidden pre-activation
(``batch_renorm=True``, CrossQ's critics; :mod:`pearl_fluid.nets.batch_renorm`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from pearl_fluid.nets.batch_renorm import batch_renorm as _batch_renorm

#: Half-width of the uniform initialisation of output layers (rlkit/oyster's ``init_w``): small
#: initial outputs keep the first critic targets and policy means near zero.
OUTPUT_INIT_SCALE = 3e-3
#: Weight of a batch's statistics in the running ones (CrossQ's Flax momentum 0.99).
RENORM_MOMENTUM = 0.01


def check_sizes(hidden_sizes: Sequence[int], name: str = "hidden_sizes") -> tuple[int, ...]:
    """Validate a list of hidden layer widths.

    Args:
        hidden_sizes: widths of the hidden layers, each a positive int (may be empty).
        name: the parameter name used in the error message.

    Returns:
        The widths as a tuple of ints.

    Raises:
        TypeError: if it is not a sequence of ints.
        ValueError: if a width is not positive.
    """
    if isinstance(hidden_sizes, (str, bytes)) or not isinstance(hidden_sizes, Sequence):
        raise TypeError(f"{name} must be a sequence of ints, got {type(hidden_sizes).__name__}")
    out = []
    for h in hidden_sizes:
        if isinstance(h, bool) or not isinstance(h, int):
            raise TypeError(f"{name} must hold ints, got {h!r}")
        if h <= 0:
            raise ValueError(f"{name} entries must be >= 1, got {h}")
        out.append(int(h))
    return tuple(out)


def check_dim(value: int, name: str, minimum: int = 1) -> int:
    """Validate an integer dimension ``>= minimum`` and return it as an int."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _member_layers(
    ws: Sequence[torch.Tensor], bs: Sequence[torch.Tensor]
) -> list[list[tuple[torch.Tensor, torch.Tensor]]]:
    """Per member ``k``, its layers as 2-D ``(W_l[k] (in, out), b_l[k] (1, out))`` views."""
    per_layer = [tuple(zip(w.unbind(0), b.unbind(0))) for w, b in zip(ws, bs)]
    return [list(layers) for layers in zip(*per_layer)]


def _ensemble_forward(
    x: torch.Tensor | Sequence[torch.Tensor],
    ws: Sequence[torch.Tensor],
    bs: Sequence[torch.Tensor],
    norms: Sequence[tuple[torch.Tensor, torch.Tensor]] = (),
) -> torch.Tensor:
    """All members on the shared input (N, in): (K, N, out).

    ``norms`` holds, per hidden layer, the LayerNorm gains and biases (K, out_l) applied to
    that layer's pre-activation (empty: no LayerNorm).

    ``x`` is the input, or the input as column blocks ``(x_1, ..., x_m)`` that together make it
    (``in = sum_i in_i``): the first layer is then ``sum_i x_i W_{1,i}`` over the matching row
    blocks of ``W_1``, so the concatenation is never formed and autograd computes an input
    gradient only for the blocks that need one (a critic's ``z`` of 5 columns, not its 34).

    Each member runs as 2-D products (``addmm``; ``addmv`` for a width-1 output layer): on the
    CPU these are faster than the batched ``baddbmm`` over the members, whose degenerate
    width-1 products (the output layer's forward, its weight gradient and its input gradient,
    an outer product) take MKL's slow paths. ``addmv``'s input gradient is an element-wise
    outer product. In-place ReLU is safe: a product's backward keeps its inputs, not its output
    (and LayerNorm's keeps its input and statistics).
    """
    blocks = (x,) if isinstance(x, torch.Tensor) else tuple(x)
    if len(blocks) > 1 and len(ws) == 1:
        blocks = (torch.cat(blocks, dim=-1),)
    widths = [blk.shape[-1] for blk in blocks]
    member_norms = [list(zip(g.unbind(0), beta.unbind(0))) for g, beta in norms]
    outs = []
    for k, layers in enumerate(_member_layers(ws, bs)):
        h = blocks[0]
        for i, (w, b) in enumerate(layers[:-1]):
            if i == 0 and len(blocks) > 1:
                parts = w.split(widths, dim=0)
                h = torch.addmm(b, blocks[-1], parts[-1])
                for blk, part in zip(blocks[-2::-1], parts[-2::-1]):
                    h = torch.addmm(h, blk, part)
            else:
                h = torch.addmm(b, h, w)
            if member_norms:
                gain, shift = member_norms[i][k]
                h = F.layer_norm(h, gain.shape, gain, shift)
            h = h.relu_()
        w, b = layers[-1]
        if w.shape[1] == 1 and h.dtype == w.dtype:  # (autocast does not cover addmv)
            outs.append(torch.addmv(b[0], h, w[:, 0]).unsqueeze(-1))
        else:
            outs.append(torch.addmm(b, h, w))
    return torch.stack(outs)


class MLP(nn.Module):
    """A fully connected network ``in_dim -> hidden... -> out_dim`` with ReLU between layers.

    Hidden layers use PyTorch's default (Kaiming-uniform) initialisation, the output layer a
    uniform ``[-3e-3, 3e-3]`` one (``output_init_scale``), as in rlkit and oyster.

    Args:
        in_dim: input width.
        out_dim: output width.
        hidden_sizes: hidden layer widths.
        output_init_scale: half-width of the output layer's uniform initialisation; ``None``
            keeps PyTorch's default.
        layer_norm: a LayerNorm (``norms[l]``, gain 1 and bias 0 at initialisation) after each
            hidden linear layer, before the ReLU.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        hidden_sizes: Sequence[int] = (256, 256),
        output_init_scale: float | None = OUTPUT_INIT_SCALE,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        self.in_dim = check_dim(in_dim, "in_dim")
        self.out_dim = check_dim(out_dim, "out_dim")
        self.hidden_sizes = check_sizes(hidden_sizes)
        widths = (self.in_dim, *self.hidden_sizes)
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.out = nn.Linear(widths[-1], self.out_dim)
        # Not random at initialisation: the other layers draw exactly what they did without it.
        self.norms = (
            nn.ModuleList(nn.LayerNorm(h) for h in self.hidden_sizes) if layer_norm else None
        )
        if output_init_scale is not None:
            nn.init.uniform_(self.out.weight, -output_init_scale, output_init_scale)
            nn.init.uniform_(self.out.bias, -output_init_scale, output_init_scale)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The last hidden layer's activations.

        Args:
            x: input, shape (..., in_dim).

        Returns:
            Shape (..., hidden_sizes[-1]) (the input itself when there are no hidden layers).
        """
        for i, layer in enumerate(self.hidden):
            # F.linear, not layer(x): the same op without nn.Module's call overhead. In-place
            # ReLU is safe: linear's backward keeps only its input (layer_norm's its input and
            # statistics).
            x = F.linear(x, layer.weight, layer.bias)
            if self.norms is not None:
                norm = self.norms[i]
                x = F.layer_norm(x, norm.normalized_shape, norm.weight, norm.bias, norm.eps)
            x = F.relu(x, inplace=True)
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Evaluate the network.

        Args:
            x: input, shape (..., in_dim).

        Returns:
            Output, shape (..., out_dim).
        """
        # Back to the input's dtype: under bf16 autocast the layers run in bf16 but what leaves
        # the network (log probs, losses) is computed in float32; a no-op otherwise.
        h = self.features(x)
        if self.out_dim == 1 and h.dim() == 2 and h.dtype == self.out.weight.dtype:
            # A width-1 head as a matrix-vector product: its input gradient is then an
            # element-wise outer product instead of a rank-1 matrix product (MKL's slow path).
            return torch.addmv(self.out.bias, h, self.out.weight[0]).unsqueeze(-1).to(x.dtype)
        return F.linear(h, self.out.weight, self.out.bias).to(x.dtype)


class EnsembleMLP(nn.Module):
    """``K`` independent MLPs of identical shape evaluated together with stacked weights.

    Layer ``l`` holds ``weight`` of shape (K, in_l, out_l) and ``bias`` (K, 1, out_l); every
    member reads the same input (N, in_dim). Member ``k`` is initialised exactly like a
    :class:`MLP` would be.

    Args:
        num_members: ``K``, the number of networks (2 for twin critics).
        in_dim: input width.
        out_dim: output width of each member.
        hidden_sizes: hidden layer widths.
        output_init_scale: as in :class:`MLP`.
        layer_norm: as in :class:`MLP`, one LayerNorm per member and hidden layer; its gains
            and biases are stacked as ``norm_weights[l]`` and ``norm_biases[l]`` (K, out_l).
        batch_renorm: batch renormalisation of the input and of each hidden pre-activation,
            per member (gains ``renorm_weights[l]``, shifts ``renorm_biases[l]``, running
            statistics in the buffers ``renorm_mean_<l>`` / ``renorm_var_<l>``, l = 0 the
            input). In training mode a forward pass normalises with its batch's statistics
            (corrected within ``renorm_limits`` = (r_max, d_max), (1, 0) = batch norm until
            the owner opens them) and updates the running ones; ``running_stats=True`` (and
            eval mode) uses the running ones. Excludes ``layer_norm``.
    """

    def __init__(
        self,
        num_members: int,
        in_dim: int,
        out_dim: int,
        hidden_sizes: Sequence[int] = (256, 256),
        output_init_scale: float | None = OUTPUT_INIT_SCALE,
        layer_norm: bool = False,
        batch_renorm: bool = False,
    ) -> None:
        super().__init__()
        if layer_norm and batch_renorm:
            raise ValueError("layer_norm and batch_renorm exclude each other; choose one")
        self.num_members = check_dim(num_members, "num_members")
        self.in_dim = check_dim(in_dim, "in_dim")
        self.out_dim = check_dim(out_dim, "out_dim")
        self.hidden_sizes = check_sizes(hidden_sizes)
        widths = (self.in_dim, *self.hidden_sizes, self.out_dim)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        k = self.num_members
        for i, (a, b) in enumerate(itertools.pairwise(widths)):
            w = torch.empty(k, a, b)
            bias = torch.empty(k, 1, b)
            last = i == len(widths) - 2
            for m in range(k):
                if last and output_init_scale is not None:
                    nn.init.uniform_(w[m], -output_init_scale, output_init_scale)
                    nn.init.uniform_(bias[m], -output_init_scale, output_init_scale)
                else:
                    # nn.Linear's default (kaiming_uniform, a=sqrt(5)) is U(+-1/sqrt(in))
                    bound = 1.0 / math.sqrt(a)
                    nn.init.uniform_(w[m], -bound, bound)
                    nn.init.uniform_(bias[m], -bound, bound)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(bias))
        self.layer_norm = bool(layer_norm)
        if self.layer_norm:
            self.norm_weights = nn.ParameterList(
                nn.Parameter(torch.ones(k, h)) for h in self.hidden_sizes
            )
            self.norm_biases = nn.ParameterList(
                nn.Parameter(torch.zeros(k, h)) for h in self.hidden_sizes
            )
        self.batch_renorm = bool(batch_renorm)
        self.renorm_limits = (1.0, 0.0)
        if self.batch_renorm:
            normed = (self.in_dim, *self.hidden_sizes)
            self.renorm_weights = nn.ParameterList(nn.Parameter(torch.ones(k, w)) for w in normed)
            self.renorm_biases = nn.ParameterList(nn.Parameter(torch.zeros(k, w)) for w in normed)
            for i, w in enumerate(normed):
                self.register_buffer(f"renorm_mean_{i}", torch.zeros(k, w))
                self.register_buffer(f"renorm_var_{i}", torch.ones(k, w))

    def forward(
        self,
        x: torch.Tensor | Sequence[torch.Tensor],
        detach_params: bool = False,
        running_stats: bool = False,
    ) -> torch.Tensor:
        """Evaluate all members on the same input.

        Args:
            x: shared input, shape (N, in_dim), or its column blocks ``(x_1, ..., x_m)`` of
                shapes (N, in_i) with ``sum_i in_i = in_dim`` (equal to their concatenation;
                cheaper when only some blocks need a gradient).
            detach_params: use detached weights, so gradients reach ``x`` but no parameter.
            running_stats: batch renormalisation only: normalise with the running statistics
                and leave them unchanged (as in eval mode).

        Returns:
            Outputs of every member, shape (K, N, out_dim).
        """
        blocks = (x,) if isinstance(x, torch.Tensor) else tuple(x)
        n = blocks[0].shape[0] if blocks[0].dim() == 2 else -1
        if any(b.dim() != 2 or b.shape[0] != n for b in blocks) or (
            sum(b.shape[-1] for b in blocks) != self.in_dim
        ):
            shapes = [tuple(b.shape) for b in blocks]
            raise ValueError(
                f"EnsembleMLP expects input of shape (N, {self.in_dim}) (or column blocks of "
                f"one N adding up to it), got {shapes[0] if len(shapes) == 1 else shapes}"
            )
        ws = [w.detach() if detach_params else w for w in self.weights]
        bs = [b.detach() if detach_params else b for b in self.biases]
        if self.batch_renorm:
            x = blocks[0] if len(blocks) == 1 else torch.cat(blocks, dim=-1)
            return self._renorm_forward(x, ws, bs, detach_params, running_stats)
        norms: list[tuple[torch.Tensor, torch.Tensor]] = []
        if self.layer_norm:
            norms = [
                (g.detach(), beta.detach()) if detach_params else (g, beta)
                for g, beta in zip(self.norm_weights, self.norm_biases)
            ]
        out = _ensemble_forward(blocks, ws, bs, norms)
        return out.to(blocks[0].dtype)  # float32 out of a bf16-autocast forward

    def _renorm_forward(
        self,
        x: torch.Tensor,
        ws: Sequence[torch.Tensor],
        bs: Sequence[torch.Tensor],
        detach_params: bool,
        running_stats: bool,
    ) -> torch.Tensor:
        """The batch-renormalised members as batched products: (K, N, out)."""
        training = self.training and not running_stats
        r_max, d_max = self.renorm_limits

        def norm(h: torch.Tensor, i: int) -> torch.Tensor:
            gain, shift = self.renorm_weights[i], self.renorm_biases[i]
            if detach_params:
                gain, shift = gain.detach(), shift.detach()
            mean, var = getattr(self, f"renorm_mean_{i}"), getattr(self, f"renorm_var_{i}")
            return _batch_renorm(h, mean, var, gain, shift, training, RENORM_MOMENTUM, r_max, d_max)

        h = norm(x.unsqueeze(0).expand(self.num_members, -1, -1), 0)
        for i, (w, b) in enumerate(zip(ws[:-1], bs[:-1])):
            h = norm(torch.baddbmm(b, h, w), i + 1).relu()
        return torch.baddbmm(bs[-1], h, ws[-1]).to(x.dtype)

    def min_detached(self, x: torch.Tensor | Sequence[torch.Tensor]) -> torch.Tensor:
        """Minimum over the members with the parameters as constants (gradient to ``x`` only):
        ``self(x, detach_params=True).amin(dim=0)``, SAC's ``min_k Q_k(s, a~)``.

        Args:
            x: shared input, shape (N, in_dim), or its column blocks (see :meth:`forward`).

        Returns:
            ``min_k f_k(x)``, shape (N, 1).

        Raises:
            ValueError: if the members' output width is not 1.
        """
        if self.out_dim != 1:
            raise ValueError(f"min_detached needs out_dim = 1, this ensemble has {self.out_dim}")
        # Batch-renormalised critics are read with their running statistics here, so the
        # policy's batch neither normalises nor shifts them.
        return self(x, detach_params=True, running_stats=True).amin(dim=0)
