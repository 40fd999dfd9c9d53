"""Every hyperparameter of the learner, declared once: default, allowed values, doc, config key.

:class:`AgentConfig` is the one home of the agent's settings. Each field is a :func:`setting`
whose metadata carries its :class:`Rule` (type and range), its doc line, the Hydra key it is
read from (``algo.tau``, ``encoder.hidden_sizes``; ``None`` for a setting the trainer passes
itself) and whether it fixes the shapes of the networks. The other layers derive from it:

- the Hydra schema (``pearl_fluid.config``) builds its ``algo`` and ``encoder`` sections from
  :func:`schema` (same names, defaults and types as here);
- ``pearl_fluid.config.validate`` and :meth:`AgentConfig.validate` both report
  :func:`first_problem`, the first naming the Hydra key (``config error: algo.n_step=0 ...``), the
  second the field (``n_step must be in [1, 100], got 0``);
- the trainer's factory reads a composed config into an ``AgentConfig`` with
  :func:`from_config`, one loop over the fields;
- checkpoints compare :meth:`AgentConfig.architecture`, the fields marked ``architecture``.

This module imports neither torch nor omegaconf: composing and validating a config stays cheap.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

SAC_VARIANTS = ("v_target", "twin_target_auto_alpha", "crossq")  # pearl_fluid.algos.sac
MATMUL_DTYPES = ("float32", "bfloat16")  # matrix-product dtype of the update's forward pass
# Largest n of the n-step critic target. The replay buffer serves n-step batches up to its own
# ``pearl_fluid.data.buffer.MAX_N_STEP``; tests check that the two agree.
MAX_N_STEP = 100


@dataclass(frozen=True)
class Rule:
    """The values one setting allows.

    Attributes:
        kind: ``"int"``, ``"number"`` (int or float), ``"bool"``, ``"choice"`` (one of
            ``choices``) or ``"sizes"`` (a non-empty sequence of ints >= 1).
        lo: lower bound (``None``: none); ``lo_open`` makes it strict.
        hi: upper bound (``None``: none); ``hi_open`` makes it strict.
        choices: the allowed strings of a ``"choice"``.
        optional: ``None`` is allowed too.
    """

    kind: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    optional: bool = False

    def type_ok(self, value: Any) -> bool:
        """Whether ``value`` has the setting's type (``None`` counts where optional)."""
        if value is None:
            return self.optional
        if self.kind == "bool":
            return isinstance(value, bool)
        if isinstance(value, bool):
            return False
        if self.kind == "int":
            return isinstance(value, numbers.Integral)
        if self.kind == "number":
            return isinstance(value, numbers.Real)
        if self.kind == "choice":
            return isinstance(value, str)
        if self.kind == "sizes":
            return (
                isinstance(value, Sequence)
                and not isinstance(value, (str, bytes))
                and all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in value)
            )
        raise ValueError(f"unknown rule kind {self.kind!r}")

    def range_ok(self, value: Any) -> bool:
        """Whether a value of the right type lies in the allowed range."""
        if value is None:
            return True
        if self.kind == "choice":
            return value in self.choices
        if self.kind == "sizes":
            return len(value) >= 1 and all(v >= 1 for v in value)
        if self.kind == "bool":
            return True
        if self.lo is not None and not (value > self.lo if self.lo_open else value >= self.lo):
            return False
        return self.hi is None or (value < self.hi if self.hi_open else value <= self.hi)

    @property
    def type_text(self) -> str:
        """The type, as an error message names it (``"an int"``)."""
        text = {
            "int": "an int",
            "number": "a number",
            "bool": "a bool",
            "choice": "a str",
            "sizes": "a sequence of ints",
        }[self.kind]
        return f"{text} or None" if self.optional else text

    @property
    def range_text(self) -> str:
        """The range, completing "must be ..." (``"in [1, 100]"``, ``"> 0"``)."""
        if self.kind == "choice":
            return f"one of {self.choices}"
        if self.kind == "sizes":
            return "a non-empty sequence of widths >= 1"
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"in {left}{_num(self.lo)}, {_num(self.hi)}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {_num(self.lo)}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {_num(self.hi)}"
        return "any value"

    @property
    def allowed(self) -> str:
        """What a config error lists as allowed (``"an integer in [1, 100]"``)."""
        if self.kind == "choice":
            text = " | ".join(self.choices)
        elif self.kind == "bool":
            text = "true | false"
        elif self.kind == "sizes":
            text = "sizes >= 1 (a non-empty list)"
        else:
            noun = "an integer" if self.kind == "int" else "a number"
            text = noun if self.range_text == "any value" else f"{noun} {self.range_text}"
        return f"null or {text}" if self.optional else text

    def schema_type(self) -> Any:
        """The annotation of the setting in the Hydra schema."""
        base = {"int": int, "number": float, "bool": bool, "choice": str, "sizes": list[int]}
        t = base[self.kind]
        return t | None if self.optional else t

    def coerce(self, value: Any) -> Any:
        """A config value (OmegaConf list, int for a float field) as the plain Python value."""
        if value is None:
            return None
        if self.kind == "sizes":
            return tuple(int(v) for v in value)
        return {"int": int, "number": float, "bool": bool, "choice": str}[self.kind](value)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def integer(lo: int | None = None, hi: int | None = None) -> Rule:
    """An int in ``[lo, hi]``."""
    return Rule("int", lo, hi)


def number(
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    optional: bool = False,
) -> Rule:
    """A real number between ``lo`` and ``hi`` (strict where ``*_open``)."""
    return Rule("number", lo, hi, lo_open, hi_open, optional=optional)


BOOL = Rule("bool")
SIZES = Rule("sizes")
POSITIVE = number(0.0, lo_open=True)
NON_NEGATIVE = number(0.0)


def one_of(*choices: str) -> Rule:
    """One of the given strings."""
    return Rule("choice", choices=tuple(choices))


def setting(
    default: Any, rule: Rule, doc: str, key: str | None = None, architecture: bool = False
) -> Any:
    """A dataclass field of :class:`AgentConfig` with its rule, doc and config key.

    Args:
        default: the default (a list or tuple becomes a tuple, built per instance).
        rule: the allowed values.
        doc: one line on what the setting does, its unit and its origin.
        key: the dotted Hydra key the trainer reads it from; ``None``: not in the config.
        architecture: the setting fixes network shapes (must match on checkpoint loading).

    Returns:
        A ``dataclasses.field``.
    """
    meta = {"rule": rule, "doc": doc, "key": key, "architecture": architecture}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class AgentConfig:
    """Hyperparameters of :class:`pearl_fluid.algos.pearl.PEARLAgent` (and of the ``algo`` and
    ``encoder`` config sections). Defaults are PEARL's published values (oyster's
    ``configs/default.py``) except the network widths, which are sized to train a cheap,
    point-like family in minutes on a CPU (oyster's are ``conf/experiment/oyster.yaml``).
    """

    latent_dim: int = setting(
        5,
        integer(0),
        "size of z (oyster latent_size 5); 0 = no encoder (plain SAC)",
        "encoder.latent_dim",
        architecture=True,
    )
    hidden_sizes: Sequence[int] = setting(
        (128, 128),
        SIZES,
        "hidden widths of the policy, Q and V networks (oyster: 300, 300, 300)",
        "algo.hidden_sizes",
        architecture=True,
    )
    encoder_hidden_sizes: Sequence[int] = setting(
        (128, 128),
        SIZES,
        "hidden widths of the context encoder (oyster: 200, 200, 200)",
        "encoder.hidden_sizes",
        architecture=True,
    )
    discount: float = setting(0.99, number(0.0, 1.0), "gamma, per control step", "algo.discount")
    tau: float = setting(
        0.005,
        number(0.0, 1.0, lo_open=True),
        "Polyak rate of the target networks (oyster soft_target_tau)",
        "algo.tau",
    )
    policy_lr: float = setting(3e-4, POSITIVE, "Adam learning rate of the policy", "algo.policy_lr")
    qf_lr: float = setting(
        3e-4, POSITIVE, "Adam learning rate of the twin Q networks", "algo.qf_lr"
    )
    vf_lr: float = setting(3e-4, POSITIVE, "Adam learning rate of the V network", "algo.vf_lr")
    context_lr: float = setting(
        3e-4, POSITIVE, "Adam learning rate of the context encoder", "algo.context_lr"
    )
    reward_scale: float = setting(
        5.0,
        POSITIVE,
        "s_r multiplying rewards in the critic target (its inverse is the v_target variant's "
        "entropy temperature)",
        "algo.reward_scale",
    )
    kl_lambda: float = setting(
        0.1, NON_NEGATIVE, "weight of KL(q(z|c) || N(0, I)) in the encoder loss", "algo.kl_lambda"
    )
    sac_variant: str = setting(
        "v_target",
        one_of(*SAC_VARIANTS),
        '"v_target" (PEARL: twin Q + V target), "twin_target_auto_alpha" (SAC v2) or "crossq" '
        "(batch-renormalised twin Q, no target networks, auto alpha; Bhatt et al. 2024)",
        "algo.sac_variant",
        architecture=True,
    )
    use_information_bottleneck: bool = setting(
        True,
        BOOL,
        "Gaussian posterior with the KL term (True) or a deterministic z",
        "encoder.use_information_bottleneck",
        architecture=True,
    )
    use_next_obs_in_context: bool = setting(
        False,
        BOOL,
        "context transitions are (s, a, r, s') instead of (s, a, r)",
        "encoder.use_next_obs_in_context",
        architecture=True,
    )
    encoder_precision_rank: int = setting(
        0,
        integer(0),
        "rank r of an extra U U^T term in each encoder factor's precision: 0 = PEARL's diagonal "
        "factors, > 0 a full-covariance posterior (not in oyster), r >= latent_dim full rank",
        "encoder.precision_rank",
        architecture=True,
    )
    policy_mean_reg: float = setting(
        1e-3, NON_NEGATIVE, "weight of mean(mu^2) in the policy loss", "algo.policy_mean_reg"
    )
    policy_std_reg: float = setting(
        1e-3, NON_NEGATIVE, "weight of mean(log sigma^2) in the policy loss", "algo.policy_std_reg"
    )
    policy_pre_activation_reg: float = setting(
        0.0,
        NON_NEGATIVE,
        "weight of mean(sum u^2) (the pre-tanh action) in the policy loss",
        "algo.policy_pre_activation_reg",
    )
    alpha_lr: float = setting(
        3e-4,
        POSITIVE,
        "learning rate of log alpha (twin_target_auto_alpha and crossq; SAC v2 / SB3)",
        "algo.alpha_lr",
    )
    init_alpha: float = setting(
        1.0, POSITIVE, "initial temperature (auto-alpha variants; SB3)", "algo.init_alpha"
    )
    target_entropy: float | None = setting(
        None,
        number(optional=True),
        "entropy target of the auto-alpha variant; None = -action_dim",
        "algo.target_entropy",
    )
    seed: int | None = setting(
        None,
        Rule("int", 0, optional=True),
        "seeds network initialisation and the agent's sampling generator; None draws both "
        "from torch's global generator (the trainer passes the run's seed)",
    )
    matmul_dtype: str = setting(
        "float32",
        one_of(*MATMUL_DTYPES),
        '"bfloat16": the update\'s forward pass under torch.autocast with bf16 matrix products '
        "(float32 weights, optimizer state and losses; docs/algorithms.md, Speed); acting is "
        "float32",
        "algo.matmul_dtype",
    )
    compile: bool = setting(
        False,
        BOOL,
        "torch.compile the update's losses (forward and backward; tens of seconds at the first "
        "update and again per new batch shape; docs/algorithms.md, Update throughput)",
        "algo.compile",
    )
    n_step: int = setting(
        1,
        integer(1, MAX_N_STEP),
        "n of the critic target's n-step returns (1 = one-step, PEARL); the trainer samples its "
        "batches with this n (docs/algorithms.md, Sample-efficiency options)",
        "algo.n_step",
    )
    critic_layer_norm: bool = setting(
        False,
        BOOL,
        "LayerNorm after each hidden linear layer of the Q and V networks (not in oyster)",
        "algo.critic_layer_norm",
        architecture=True,
    )

    def validate(self) -> None:
        """Raise ``TypeError`` (wrong type) or ``ValueError`` (out of range) naming the first
        invalid field."""
        problem = first_problem({n: getattr(self, n) for n in SETTINGS})
        if problem is None:
            return
        name, value, rule, text = problem
        if rule is not None and not rule.type_ok(value):
            raise TypeError(f"{name} must be {rule.type_text}, got {value!r}")
        raise ValueError(f"{name} must be {text}, got {value!r}")

    def architecture(self) -> dict[str, Any]:
        """The shape-defining fields as plain Python values (stored in checkpoints)."""
        out = {}
        for name in ARCHITECTURE_FIELDS:
            v = getattr(self, name)
            out[name] = [int(x) for x in v] if name.endswith("hidden_sizes") else v
        return out


SETTINGS = {f.name: f for f in dataclasses.fields(AgentConfig)}
#: Fields that fix the shapes of the networks (must match when loading a checkpoint).
ARCHITECTURE_FIELDS = tuple(n for n, f in SETTINGS.items() if f.metadata["architecture"])

# Rules that tie two settings: (field, is it fine given all values, what is allowed). The text
# names other fields in braces; each layer fills in its own names for them.
CROSS_RULES: tuple[tuple[str, Callable[[Mapping[str, Any]], bool], str], ...] = (
    (
        "encoder_precision_rank",
        lambda v: not v["encoder_precision_rank"] or bool(v["use_information_bottleneck"]),
        "0 with {use_information_bottleneck}=false (a low-rank precision needs the Gaussian "
        "factors)",
    ),
    (
        "critic_layer_norm",
        lambda v: not (v["critic_layer_norm"] and v["sac_variant"] == "crossq"),
        "false with {sac_variant}=crossq (its critics are batch-renormalised)",
    ),
)


def first_problem(
    values: Mapping[str, Any], name: Callable[[str], str] = str
) -> tuple[str, Any, Rule | None, str] | None:
    """The first setting in ``values`` that breaks its rule (declaration order), if any.

    Args:
        values: field name -> value (fields absent here are not checked; a cross rule is
            checked when all the fields it reads are present).
        name: how a field is named in the texts of the cross rules (the config passes its
            Hydra key).

    Returns:
        ``None`` when all is well, else ``(field, value, rule, allowed)``: ``rule`` is the
        field's own rule (``None`` for a broken cross rule) and ``allowed`` completes
        "must be ...".
    """
    for field_name, f in SETTINGS.items():
        if field_name not in values:
            continue
        rule, value = f.metadata["rule"], values[field_name]
        if not rule.type_ok(value) or not rule.range_ok(value):
            return field_name, value, rule, rule.range_text
    for field_name, ok, text in CROSS_RULES:
        if field_name in values and not ok(values):
            return field_name, values[field_name], None, text.format_map(_Names(name))
    return None


class _Names(dict):
    def __init__(self, name: Callable[[str], str]) -> None:
        super().__init__()
        self._name = name

    def __missing__(self, key: str) -> str:
        return self._name(key)


def config_key(field_name: str) -> str | None:
    """The Hydra key of an agent setting (``"encoder_precision_rank"`` ->
    ``"encoder.precision_rank"``), ``None`` for one the trainer passes itself."""
    return SETTINGS[field_name].metadata["key"]


def from_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The agent settings of a composed config, read by their keys and made plain Python.

    Args:
        cfg: the composed config (a DictConfig or nested mapping with ``algo`` and
            ``encoder``).

    Returns:
        field name -> value for every setting with a key (``seed`` is the caller's).
    """
    out = {}
    for field_name, f in SETTINGS.items():
        key = f.metadata["key"]
        if key is None:
            continue
        section, leaf = key.split(".")
        out[field_name] = f.metadata["rule"].coerce(cfg[section][leaf])
    return out


def schema(section: str) -> list[tuple[str, Any, Any]]:
    """The fields of one Hydra schema section, for ``dataclasses.make_dataclass``.

    Args:
        section: ``"algo"`` or ``"encoder"``.

    Returns:
        ``(name, annotation, dataclasses.field)`` per setting read from ``<section>.<name>``,
        with the setting's default (lists for sizes) and its doc in the field's metadata.
    """
    out = []
    for f in SETTINGS.values():
        key = f.metadata["key"]
        if key is None or not key.startswith(section + "."):
            continue
        rule: Rule = f.metadata["rule"]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        meta = {"doc": f.metadata["doc"], "allowed": rule.allowed}
        if isinstance(default, tuple):
            value = list(default)
            spec = field(default_factory=lambda value=value: list(value), metadata=meta)
        else:
            spec = field(default=default, metadata=meta)
        out.append((key.split(".", 1)[1], rule.schema_type(), spec))
    return out
