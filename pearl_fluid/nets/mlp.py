"""Multi-layer perceptrons: a plain MLP and an ensemble MLP with stacked weights.

The ensemble MLP evaluates ``K`` independent networks (e.g. the twin Q critics of SAC) with one
batched matrix multiply per layer instead of ``K`` separate modules: on one CPU thread the
matrix work is the same, but the number of Python-level operations (and autograd nodes) is
divided by ``K``, which is what dominates a small-network RL update. It can also run with its
parameters detached (``detach_params=True``), so a loss can differentiate through the network
to its *inputs* (SAC's policy loss through the critics) without touching the network's weights.

:meth:`EnsembleMLP.min_detached` is that detached evaluation followed by the minimum over the
members (SAC's ``min_k Q_k(s, a~)`` in the policy loss) with a hand-written backward: the
gradient of a minimum reaches, row by row, only the member that attains it, so the backward
pass runs each member's layers on its own arg-min rows only. For two critics that halves the
matrix work of the policy loss's critic backward (one 256 x 256 x N product instead of two per
hidden layer), with the same gradient as autograd's ``amin`` (ties share it equally).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.autograd.function import once_differentiable
from torch.nn import functional as F

#: Half-width of the uniform initialisation of output layers (rlkit/oyster's ``init_w``): small
#: initial outputs keep the first critic targets and policy means near zero.
OUTPUT_INIT_SCALE = 3e-3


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


def _relu_backward_(g: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """ReLU's backward from its output ``h``, in place: ``g[h <= 0] = 0`` (autograd's rule)."""
    return torch.ops.aten.threshold_backward.grad_input(g, h, 0, grad_input=g)


class _EnsembleMinFunction(torch.autograd.Function):
    """``min_k f_k(x)`` over the members of a width-1 ensemble, weights held constant.

    Forward as :meth:`EnsembleMLP.forward`. Backward, with ``g`` (N, 1): row ``n`` belongs to
    the members ``k`` with ``f_k(x_n) = min``, each receiving ``g_n / count_n`` (autograd's
    ``amin`` rule); member ``k`` then back-propagates only its rows ``R_k``:
    ``g <- (g W_l^T) * [h_{l-1} > 0]`` on the gathered activations, ``dx[R_k] += g W_1^T``.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, *params: torch.Tensor) -> torch.Tensor:
        ws, bs = params[0::2], params[1::2]
        k = ws[0].shape[0]
        h = torch.baddbmm(bs[0], x.unsqueeze(0).expand(k, -1, -1), ws[0])
        hidden = []
        for w, b in zip(ws[1:], bs[1:]):
            hidden.append(h.relu_())  # in place: the pre-activation is not needed again
            h = torch.baddbmm(b, hidden[-1], w)
        q_min = h.amin(dim=0)
        ctx.save_for_backward(h == q_min, *hidden, *ws)
        return q_min

    @staticmethod
    @once_differentiable
    def backward(ctx, g: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        saved = ctx.saved_tensors
        n_layers = (len(saved) + 1) // 2
        is_min, hidden, ws = saved[0], saved[1:n_layers], saved[n_layers:]
        dx = None
        if ctx.needs_input_grad[0]:
            g = g / is_min.sum(dim=0)  # (N, 1): ties share the gradient equally
            dx = g.new_zeros(g.shape[0], ws[0].shape[1])
            for k in range(ws[0].shape[0]):
                rows = is_min[k, :, 0].nonzero().squeeze(1)
                if rows.numel() == 0:
                    continue
                gk = g.index_select(0, rows)  # (M_k, 1)
                for layer in range(n_layers - 1, 0, -1):
                    w = ws[layer][k]  # (in_l, out_l)
                    # g W^T; for the width-1 output layer an outer product (broadcast multiply).
                    gk = gk * w.t() if w.shape[1] == 1 else torch.mm(gk, w.t())
                    _relu_backward_(gk, hidden[layer - 1][k].index_select(0, rows))
                dx.index_add_(0, rows, torch.mm(gk, ws[0][k].t()))
        return (dx, *([None] * len(ws) * 2))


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
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        hidden_sizes: Sequence[int] = (256, 256),
        output_init_scale: float | None = OUTPUT_INIT_SCALE,
    ) -> None:
        super().__init__()
        self.in_dim = check_dim(in_dim, "in_dim")
        self.out_dim = check_dim(out_dim, "out_dim")
        self.hidden_sizes = check_sizes(hidden_sizes)
        widths = (self.in_dim, *self.hidden_sizes)
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.out = nn.Linear(widths[-1], self.out_dim)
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
        for layer in self.hidden:
            # F.linear, not layer(x): the same op without nn.Module's call overhead. In-place
            # ReLU is safe: linear's backward keeps only its input.
            x = F.relu(F.linear(x, layer.weight, layer.bias), inplace=True)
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
        return F.linear(self.features(x), self.out.weight, self.out.bias).to(x.dtype)


class EnsembleMLP(nn.Module):
    """``K`` independent MLPs of identical shape evaluated together with stacked weights.

    Layer ``l`` holds ``weight`` of shape (K, in_l, out_l) and ``bias`` (K, 1, out_l); the first
    layer broadcasts one shared input (N, in_dim) to all members, every layer is one batched
    ``baddbmm``. Member ``k`` is initialised exactly like a
    :class:`MLP` would be.

    Args:
        num_members: ``K``, the number of networks (2 for twin critics).
        in_dim: input width.
        out_dim: output width of each member.
        hidden_sizes: hidden layer widths.
        output_init_scale: as in :class:`MLP`.
    """

    def __init__(
        self,
        num_members: int,
        in_dim: int,
        out_dim: int,
        hidden_sizes: Sequence[int] = (256, 256),
        output_init_scale: float | None = OUTPUT_INIT_SCALE,
    ) -> None:
        super().__init__()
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

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """Evaluate all members on the same input.

        Args:
            x: shared input, shape (N, in_dim).
            detach_params: use detached weights, so gradients reach ``x`` but no parameter.

        Returns:
            Outputs of every member, shape (K, N, out_dim).
        """
        if x.dim() != 2 or x.shape[-1] != self.in_dim:
            raise ValueError(
                f"EnsembleMLP expects input of shape (N, {self.in_dim}), got {tuple(x.shape)}"
            )
        k = self.num_members
        ws = [w.detach() if detach_params else w for w in self.weights]
        bs = [b.detach() if detach_params else b for b in self.biases]
        # The shared input is broadcast over members (a stride-0 view, no copy) so that every
        # activation is a contiguous (K, N, h) tensor: permuted layouts made the element-wise
        # ops and their backward several times slower on the CPU.
        h = torch.baddbmm(bs[0], x.unsqueeze(0).expand(k, -1, -1), ws[0])
        for w, b in zip(ws[1:], bs[1:]):
            # In-place ReLU is safe (baddbmm's backward does not need its output) and saves
            # one (K, N, h) allocation per layer, measured ~13% of a 256-unit SAC update.
            h = torch.baddbmm(b, h.relu_(), w)
        return h.to(x.dtype)  # float32 out of a bf16-autocast forward (see MLP.forward)

    def min_detached(self, x: torch.Tensor) -> torch.Tensor:
        """Minimum over the members with the parameters as constants (gradient to ``x`` only).

        Equal in value and gradient to ``self(x, detach_params=True).amin(dim=0)``; on the CPU
        the backward runs only the arg-min member of each row (see the module docstring). On
        other devices, and without a graph, it is exactly that expression.

        Args:
            x: shared input, shape (N, in_dim).

        Returns:
            ``min_k f_k(x)``, shape (N, 1).

        Raises:
            ValueError: if the members' output width is not 1.
        """
        if self.out_dim != 1:
            raise ValueError(f"min_detached needs out_dim = 1, this ensemble has {self.out_dim}")
        if x.dim() != 2 or x.shape[-1] != self.in_dim:
            raise ValueError(
                f"EnsembleMLP expects input of shape (N, {self.in_dim}), got {tuple(x.shape)}"
            )
        dense = x.device.type != "cpu" or torch.is_autocast_enabled("cpu")
        if dense or not (torch.is_grad_enabled() and x.requires_grad):
            # The row gathers need the arg-min on the host: on a GPU the dense pass is cheaper;
            # under autocast the hand-written backward would mix bf16 and float32 operands.
            return self(x, detach_params=True).amin(dim=0)
        params = [t.detach() for pair in zip(self.weights, self.biases) for t in pair]
        return _EnsembleMinFunction.apply(x, *params)
