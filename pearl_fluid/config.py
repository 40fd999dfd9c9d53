"""Hydra configuration: dataclass schemas (defaults + types), the ConfigStore, and validation.

The schema is the single source of defaults and types. YAML files under ``conf/`` hold only
deltas, one config group per concern (``sim/``, ``task/``, ``algo/``, ``encoder/``, ``ae/``,
``logger/``, ``experiment/``, ``debug/``). The root schema :class:`Config` is stored in Hydra's
ConfigStore as ``base_config`` and is the first entry of ``conf/config.yaml``'s defaults list,
so every composed config is *structured*: a misspelled key in a YAML file or an override
(``train.num_iteration=5``) fails at compose time with Hydra's ``Key ... is not in struct``
message, and a value of the wrong type (``train.batch_size=abc``) fails with a validation
error. Range checks that types cannot express (negative budgets, unknown algorithm names) are
done by :func:`validate` before any work starts.

Configs are found both in a source checkout (``conf/`` at the repository root) and in a
non-editable install (the wheel ships ``conf/`` as the package data ``pearl_fluid/conf``);
:func:`config_dir` returns whichever exists, and every entry point uses it.

Units: times in seconds (s), everything else is a count or dimensionless unless named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, make_dataclass
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.algos import settings
from pearl_fluid.envs.mpc import MPCConfig

ALGOS = ("pearl", "sac", "sac_oracle")
LOGGER_MODES = ("disabled", "offline", "online")
ARCHS = ("cpu", "cuda", "auto")


@dataclass
class SimConfig:
    """Taichi runtime of the simulator, initialised by the entry points (never at import).

    Only used when the task family needs the simulator (its ``requires_sim`` attribute).
    """

    arch: str = "cpu"  # Taichi backend: "cpu" | "cuda" | "auto" (cuda when present)
    cpu_max_num_threads: int = 0  # CPU worker threads of Taichi; 0 = all cores
    default_fp: str = "f32"  # floating point precision of the kernels: "f32" | "f64"
    debug: bool = False  # Taichi's debug mode (bounds checks; slow)
    # Overrides of the solver's SolverConfig, forwarded to the task family as `solver=...`
    # (e.g. n_grid, max_particles); empty = the family's CPU defaults.
    solver: dict[str, Any] = field(default_factory=dict)


@dataclass
class TaskConfig:
    """Which task family to meta-train on, and how many train / held-out test tasks.

    The family is found by ``name`` (registered) or by ``_target_`` (import path of a factory
    or class, for a user's own family); ``params`` are keyword arguments of the family.
    """

    name: str | None = "point_goal"  # registered family name (None when _target_ is set)
    _target_: str | None = None  # import path of a TaskFamily factory/class
    params: dict[str, Any] = field(default_factory=dict)  # kwargs of the family
    num_train_tasks: int = 40  # size of the fixed training task set
    num_test_tasks: int = 20  # size of the held-out task set (split="test")
    train_seed: int = 0  # seed of family.sample(..., "train"); fixed across run seeds
    test_seed: int = 1000  # seed of family.sample(..., "test")
    max_episode_steps: int | None = None  # horizon override (None = the family's own)


@dataclass
class _Learner:
    """Which learner ``algo`` is (the agent's own settings follow it in :class:`AlgoConfig`)."""

    name: str = "pearl"  # "pearl" | "sac" | "sac_oracle"
    use_context: bool = True  # infer a latent task variable z from context (PEARL)
    oracle: bool = False  # append family.oracle_features(task) to the observation


# The agent's settings are declared once, in pearl_fluid.algos.settings.AgentConfig (default,
# range, doc); the sections below are built from those it reads from ``algo.*`` and
# ``encoder.*``, with the same names, defaults and types.
AlgoConfig = make_dataclass(
    "AlgoConfig",
    settings.schema("algo"),
    bases=(_Learner,),
    namespace={
        "__module__": __name__,
        "__doc__": """The learner: PEARL (soft actor-critic + probabilistic context) or a SAC
    baseline.

    ``algo=sac`` is multi-task SAC without context (latent_dim forced to 0); ``algo=sac_oracle``
    appends the true normalised task parameters (``family.oracle_features``) to every
    observation, an upper reference. After ``name``, ``use_context`` and ``oracle`` come the
    agent's settings read from ``algo.<name>`` (networks, optimisers, losses:
    ``hidden_sizes``, ``tau``, ``kl_lambda``, ``n_step``, ...), with their defaults, ranges and
    docs in ``pearl_fluid.algos.settings.AgentConfig``.
    """,
    },
)

EncoderConfig = make_dataclass(
    "EncoderConfig",
    settings.schema("encoder"),
    namespace={
        "__module__": __name__,
        "__doc__": """PEARL's context encoder q(z | c): per-transition Gaussian factors, product
    of Gaussians.

    The agent's settings read from ``encoder.<name>`` (``latent_dim``, ``hidden_sizes``,
    ``use_information_bottleneck``, ``use_next_obs_in_context``, ``precision_rank``), with
    their defaults, ranges and docs in ``pearl_fluid.algos.settings.AgentConfig``.
    """,
    },
)


@dataclass
class AEConfig:
    """Convolutional auto-encoder of the sampled velocity field (Dict observations only).

    Trained once, on the fields collected during the initial collection, then frozen: the
    observation of the agent is concat(state, encode(field)). ``mode="conv"`` follows the
    field's rank: a (C, H, W) field gets 2D convolutions, a (C, D, H, W) field 3D ones, with
    no setting to match; ``ae=conv3d`` is that same mode with sizes for 16^3 fields.
    ``mode="pool"`` is the raw-field ablation (2D fields): no auto-encoder, the field
    (per-channel scaled as the AE's input) average-pooled to a ``pool_shape`` grid and
    flattened (C x rows x cols numbers); ``enabled=false`` drops the field.
    """

    enabled: bool = True  # False: drop the field, the agent sees the state vector only
    mode: str = "conv"  # "conv": encode(field) (latent_dim numbers) | "pool": pooled raw field
    pool_shape: list[int] = field(default_factory=lambda: [4, 4])  # mode=pool: rows, cols
    latent_dim: int = 16  # size of encode(field)
    base_channels: int = 16  # channels of the first conv stage, doubled per stage
    max_channels: int = 64  # cap on the channels of a conv stage
    max_fields: int = 4096  # at most this many fields (sub-sampled) train the auto-encoder
    epochs: int = 20  # passes over the collected fields
    batch_size: int = 64
    lr: float = 1e-3
    val_fraction: float = 0.1  # held-out share of the fields for the validation MSE


@dataclass
class LoggerConfig:
    """Metrics sinks. ``metrics.csv`` and ``summary.json`` are always written."""

    mode: str = "offline"  # wandb: "disabled" | "offline" (no account/network) | "online"
    project: str = "pearl-fluid"
    entity: str | None = None
    group: str | None = None
    tags: list[str] = field(default_factory=list)
    progress: bool = True  # tqdm bar with env steps/s and ETA
    plots: bool = True  # learning-curve and adaptation PNGs
    video: bool = True  # MP4 of a deterministic evaluation episode at the end
    video_fps: int = 25  # frames per second of the MP4


@dataclass
class TrainConfig:
    """Meta-training schedule (PEARL's knobs, same names; see docs/pearl.md).

    The defaults meta-train a cheap, point-like family (``task=point_goal``, horizon 20) in
    minutes on a CPU: 12,000 gradient steps at meta-batch 8 x 128. oyster's schedule, ten times
    longer with updates tens of times dearer, is ``experiment=oyster``.
    """

    num_iterations: int = 40  # outer iterations of Algorithm 1
    num_initial_steps: int = 200  # env steps per training task before training, z ~ prior
    num_tasks_sample: int = 5  # training tasks whose data are refreshed per iteration
    num_steps_prior: int = 100  # per sampled task: steps with z ~ prior (RL + encoder buffer)
    num_steps_posterior: int = 0  # per sampled task: steps with z ~ posterior (both buffers)
    num_extra_rl_steps_posterior: int = 100  # per sampled task: z ~ posterior, RL buffer only
    num_train_steps_per_itr: int = 300  # gradient steps per iteration
    meta_batch: int = 8  # tasks per gradient step
    batch_size: int = 128  # RL transitions per task per gradient step
    embedding_batch_size: int = 64  # context transitions per task per gradient step
    update_post_train: int = 1  # trajectories between posterior updates while collecting
    # Posterior collections infer z before their first trajectory too. False = oyster: each
    # collection call starts from the prior and first infers after update_post_train
    # trajectories, so a posterior phase of ONE trajectory (BallLift) never uses the posterior.
    posterior_from_start: bool = False
    replay_buffer_size: int = 50_000  # transitions kept per task (RL and encoder buffers)
    num_envs: int | None = None  # parallel envs of the batched env (None = num_tasks_sample)
    eval_every: int = 5  # iterations between evaluations (and the final iteration)
    num_eval_train_tasks: int = 5  # training tasks evaluated with the adaptation protocol
    num_eval_test_tasks: int = 10  # held-out tasks evaluated with the adaptation protocol
    num_exp_traj_eval: int = 1  # eval: first trajectories with z ~ prior, then posterior
    num_eval_episodes: int = 3  # eval: trajectories per task (k = 1..K)
    checkpoint_every: int = 10  # iterations between checkpoints (and at the end)
    resume: str | None = None  # run directory to continue exactly where it stopped
    torch_threads: int = 1  # torch intra-op threads (the simulator gets the other cores)
    # Collect in a second process, one iteration ahead of the updates: the simulator and the
    # learner each on a core of one run; iteration i's data come from the weights of i - 2
    # instead of i - 1 (pearl_fluid/train/collector.py).
    overlap: bool = False


@dataclass
class MetaTestConfig:
    """Meta-test: PEARL's online adaptation on unseen tasks, no gradient steps."""

    split: str = "test"  # "test" (held-out simulators) | "train"
    num_tasks: int | None = None  # None = task.num_test_tasks
    num_episodes: int = 5  # K trajectories per task; return_by_episode has K entries
    num_exp_traj_eval: int | None = None  # trajectories with z ~ prior (None = train's)
    deterministic: bool = True  # mean action of the policy (z is still sampled)
    seed: int | None = None  # task sampling seed (None = task.test_seed or train_seed)
    # Family kwargs merged over the checkpoint's task.params, e.g. {test_jelly_prob: 1.0} for an
    # unseen-material group; empty = the trained family exactly. Only the sampled tasks change:
    # the agent and its observation adapter come from the checkpoint unchanged.
    task_params: dict[str, Any] = field(default_factory=dict)


@dataclass
class RenderConfig:
    """``pearl-fluid-render``: video of a policy checkpoint or of a reference controller."""

    controller: str | None = None  # name in pearl_fluid.envs.controllers (None = checkpoint)
    split: str = "test"
    task_index: int = 0  # which sampled task to film
    num_episodes: int = 1  # the policy adapts across episodes (first with z ~ prior)
    max_steps: int | None = None  # per episode (None = the family's horizon)
    # Settings of render.controller=mpc (ball_lift only): mode oracle|fair, horizon,
    # candidates, draws, rounds, elites, ... (pearl_fluid.envs.mpc.MPCConfig).
    mpc: MPCConfig = field(default_factory=MPCConfig)


@dataclass
class Config:
    """Root schema, composed from conf/config.yaml (defaults list) plus overrides."""

    seed: int = 0  # seeds numpy, torch, python and environment resets
    device: str = "cpu"  # torch device of the networks ("cpu", "cuda", "cuda:1")
    run_dir: str | None = None  # None = Hydra's output dir (outputs/... or multirun/...)
    checkpoint: str | None = None  # test/render: a run dir or a checkpoint file
    sim: SimConfig = field(default_factory=SimConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    ae: AEConfig = field(default_factory=AEConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    meta_test: MetaTestConfig = field(default_factory=MetaTestConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    play: dict[str, Any] = field(default_factory=dict)  # kwargs of pearl_fluid.envs.play.play


def register_configs() -> ConfigStore:
    """Store the root schema as ``base_config`` in Hydra's ConfigStore (idempotent).

    Returns:
        The ConfigStore instance.
    """
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)
    return cs


register_configs()


def config_dir() -> Path:
    """Directory holding ``config.yaml`` and the config groups.

    Returns:
        The installed ``pearl_fluid/conf`` (wheel), else ``<repo>/conf`` (source checkout).

    Raises:
        FileNotFoundError: when neither location holds ``config.yaml``.
    """
    here = Path(__file__).resolve().parent
    # The installed package's own copy first: in site-packages, a sibling "conf" folder could
    # belong to another distribution.
    for candidate in (here / "conf", here.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(
        f"pearl-fluid configs not found: neither {here.parent / 'conf'} nor {here / 'conf'} "
        "holds config.yaml (is the package installed correctly?)"
    )


def compose(overrides: list[str] | tuple[str, ...] = (), config_name: str = "config") -> DictConfig:
    """Compose the config outside a Hydra app (tests, notebooks), as the CLI would.

    Args:
        overrides: Hydra overrides, e.g. ``["task=point_goal", "train.num_iterations=3"]``.
        config_name: primary config file name (without ``.yaml``).

    Returns:
        The composed, structured config (Hydra's own node removed).
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))


def _check(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ValueError(f"config error: {key}={value!r} is invalid; allowed: {allowed}")


def _check_finite(node: Any, prefix: str) -> None:
    """No setting anywhere (free-form task parameters included) may be inf or NaN: such a
    value cannot train, and would surface much later as NaN actions that name none of it."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key != "hydra":
                _check_finite(value, f"{prefix}{key}.")
    elif isinstance(node, list | tuple):
        for i, value in enumerate(node):
            _check_finite(value, f"{prefix[:-1]}[{i}].")
    elif isinstance(node, float) and not math.isfinite(node):
        _check(False, prefix[:-1], node, "a finite number")


_FREE_FORM = ("sim.solver", "task.params", "meta_test.task_params", "play")


def _check_keys(cfg: DictConfig, schema: DictConfig, prefix: str) -> None:
    for key in cfg:
        full = f"{prefix}{key}"
        if key == "hydra" and not prefix:
            continue
        if key not in schema:
            raise ValueError(
                f"config error: unknown key '{full}' (misspelled?); allowed keys here: "
                + ", ".join(str(k) for k in schema)
            )
        sub, sub_schema = cfg[key], schema[key]
        nested = isinstance(sub, DictConfig) and isinstance(sub_schema, DictConfig)
        if nested and full not in _FREE_FORM:
            _check_keys(sub, sub_schema, full + ".")


def _check_agent_settings(cfg: DictConfig) -> None:
    """The agent's settings (``algo.*``, ``encoder.*``) against their rules in
    ``pearl_fluid.algos.settings``, each named by its config key."""
    values = {}
    for name in settings.SETTINGS:
        key = settings.config_key(name)
        if key is not None:
            value = OmegaConf.select(cfg, key)
            values[name] = list(value) if OmegaConf.is_list(value) else value
    problem = settings.first_problem(values, lambda name: settings.config_key(name) or name)
    if problem is not None:
        name, value, rule, text = problem
        _check(False, settings.config_key(name), value, rule.allowed if rule else text)


def validate(cfg: DictConfig) -> None:
    """Check the ranges and names that types cannot express, before any work starts.

    Args:
        cfg: a composed config (the :class:`Config` schema).

    Raises:
        ValueError: naming the first offending key, its value and the allowed range.
    """
    # `+key=value` overrides bypass Hydra's struct check; compare against the bare schema so a
    # key the schema does not declare fails here (free-form dicts such as task.params excepted).
    _check_keys(cfg, OmegaConf.structured(Config), "")
    _check_finite(OmegaConf.to_container(cfg, resolve=True), "")
    t, tr, mt = cfg.task, cfg.train, cfg.meta_test
    _check(cfg.algo.name in ALGOS, "algo.name", cfg.algo.name, " | ".join(ALGOS))
    _check(cfg.logger.mode in LOGGER_MODES, "logger.mode", cfg.logger.mode, "|".join(LOGGER_MODES))
    _check_agent_settings(cfg)
    _check(cfg.sim.arch in ARCHS, "sim.arch", cfg.sim.arch, " | ".join(ARCHS))
    _check(cfg.sim.default_fp in ("f32", "f64"), "sim.default_fp", cfg.sim.default_fp, "f32|f64")
    _check(
        (t.name is None) != (t._target_ is None),
        "task.name/task._target_",
        (t.name, t._target_),
        "exactly one of the two set",
    )
    _check(cfg.seed >= 0, "seed", cfg.seed, "an integer >= 0")
    positive = {
        "task.num_train_tasks": t.num_train_tasks,
        "task.num_test_tasks": t.num_test_tasks,
        "train.num_tasks_sample": tr.num_tasks_sample,
        "train.meta_batch": tr.meta_batch,
        "train.batch_size": tr.batch_size,
        "train.embedding_batch_size": tr.embedding_batch_size,
        "train.update_post_train": tr.update_post_train,
        "train.replay_buffer_size": tr.replay_buffer_size,
        "train.eval_every": tr.eval_every,
        "train.num_eval_episodes": tr.num_eval_episodes,
        "train.checkpoint_every": tr.checkpoint_every,
        "train.torch_threads": tr.torch_threads,
        "meta_test.num_episodes": mt.num_episodes,
        "ae.latent_dim": cfg.ae.latent_dim,
        "ae.base_channels": cfg.ae.base_channels,
        "ae.max_channels": cfg.ae.max_channels,
        "ae.epochs": cfg.ae.epochs,
        "ae.batch_size": cfg.ae.batch_size,
        "ae.max_fields": cfg.ae.max_fields,
        "logger.video_fps": cfg.logger.video_fps,
        "render.num_episodes": cfg.render.num_episodes,
    }
    for key, value in positive.items():
        _check(value >= 1, key, value, "an integer >= 1")
    non_negative = {
        "train.num_iterations": tr.num_iterations,
        "train.num_initial_steps": tr.num_initial_steps,
        "train.num_steps_prior": tr.num_steps_prior,
        "train.num_steps_posterior": tr.num_steps_posterior,
        "train.num_extra_rl_steps_posterior": tr.num_extra_rl_steps_posterior,
        "train.num_train_steps_per_itr": tr.num_train_steps_per_itr,
        "train.num_eval_train_tasks": tr.num_eval_train_tasks,
        "train.num_eval_test_tasks": tr.num_eval_test_tasks,
        "train.num_exp_traj_eval": tr.num_exp_traj_eval,
        "sim.cpu_max_num_threads": cfg.sim.cpu_max_num_threads,
        "render.task_index": cfg.render.task_index,
    }
    for key, value in non_negative.items():
        _check(value >= 0, key, value, "an integer >= 0")
    optional_positive = {
        "train.num_envs": tr.num_envs,
        "task.max_episode_steps": t.max_episode_steps,
        "meta_test.num_tasks": mt.num_tasks,
        "render.max_steps": cfg.render.max_steps,
    }
    for key, value in optional_positive.items():
        _check(value is None or value >= 1, key, value, "null or an integer >= 1")
    _check(
        mt.num_exp_traj_eval is None or mt.num_exp_traj_eval >= 0,
        "meta_test.num_exp_traj_eval",
        mt.num_exp_traj_eval,
        "null or an integer >= 0",
    )
    _check(
        cfg.encoder.latent_dim >= 1 or not cfg.algo.use_context,
        "encoder.latent_dim",
        cfg.encoder.latent_dim,
        "an integer >= 1 with algo.use_context=true (0 is no context: algo=sac)",
    )
    for key, value in (("meta_test.split", mt.split), ("render.split", cfg.render.split)):
        _check(value in ("train", "test"), key, value, "train | test")
    try:
        MPCConfig(**OmegaConf.to_container(cfg.render.mpc)).validate()
    except ValueError as err:
        raise ValueError(f"render.mpc: {err}") from None
    _check(
        0.0 <= cfg.ae.val_fraction <= 0.9,
        "ae.val_fraction",
        cfg.ae.val_fraction,
        "a number in [0, 0.9]",
    )
    _check(cfg.ae.lr > 0, "ae.lr", cfg.ae.lr, "a number > 0")
    _check(
        cfg.algo.use_context or cfg.algo.name != "pearl",
        "algo.use_context",
        cfg.algo.use_context,
        "true for algo.name=pearl",
    )
    _check(
        cfg.algo.oracle == (cfg.algo.name == "sac_oracle"),
        "algo.oracle",
        cfg.algo.oracle,
        "true exactly for algo.name=sac_oracle",
    )
    if tr.num_train_steps_per_itr > 0 and tr.num_iterations > 0 and tr.num_initial_steps < 1:
        raise ValueError(
            "config error: train.num_initial_steps=0 leaves the replay buffers empty before the "
            "first gradient step; allowed: >= 1 when train.num_train_steps_per_itr > 0"
        )
    if cfg.algo.use_context and tr.num_steps_prior + tr.num_steps_posterior < 1:
        raise ValueError(
            "config error: train.num_steps_prior + train.num_steps_posterior = 0 leaves the "
            "encoder buffer of each sampled task empty (it is cleared before collection); "
            "allowed: a sum >= 1 for algo.name=pearl"
        )


def to_yaml(cfg: DictConfig) -> str:
    """Resolved YAML of a config (what a run directory stores as ``config.yaml``).

    Args:
        cfg: a composed config.

    Returns:
        The YAML text with all interpolations resolved.
    """
    return OmegaConf.to_yaml(cfg, resolve=True)
