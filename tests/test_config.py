"""Every config in conf/ composes and validates; typos, bad types and bad ranges fail early."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf

from pearl_fluid.config import Config, compose, config_dir, to_yaml, validate

CONF = config_dir()
GROUPS = ("sim", "task", "algo", "encoder", "ae", "logger", "experiment", "debug")


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def test_config_dir_is_the_repository_conf() -> None:
    assert Path(__file__).resolve().parents[1] / "conf" == CONF
    assert (CONF / "config.yaml").is_file()


def test_every_group_has_options() -> None:
    for group in GROUPS:
        assert _options(group), f"conf/{group}/ is empty"


@pytest.mark.parametrize(
    "override", [f"{g}={o}" for g in GROUPS for o in _options(g)] + ["experiment=quickstart"]
)
def test_every_group_option_composes_and_validates(override: str) -> None:
    cfg = compose([override])
    validate(cfg)
    # The resolved YAML round-trips into the schema (what a run directory stores).
    OmegaConf.merge(OmegaConf.structured(Config), OmegaConf.create(to_yaml(cfg)))


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_every_experiment_composes_with_debug(experiment: str) -> None:
    validate(compose([f"experiment={experiment}", "debug=default"]))


def test_defaults_are_pearl_on_point_goal_and_baselines_switch_context() -> None:
    cfg = compose()
    assert (cfg.algo.name, cfg.task.name, cfg.logger.mode) == ("pearl", "point_goal", "offline")
    assert compose(["algo=sac"]).algo.use_context is False
    oracle = compose(["algo=sac_oracle"]).algo
    assert oracle.oracle is True and oracle.use_context is False


OYSTER = {
    "algo.hidden_sizes": [300, 300, 300],
    "encoder.hidden_sizes": [200, 200, 200],
    "train.num_iterations": 200,
    "train.num_initial_steps": 2000,
    "train.num_steps_prior": 400,
    "train.num_extra_rl_steps_posterior": 600,
    "train.num_train_steps_per_itr": 1000,
    "train.meta_batch": 16,
    "train.batch_size": 256,
    "train.replay_buffer_size": 1_000_000,
}


def _values(cfg, keys) -> dict:
    out = {}
    for key in keys:
        value = OmegaConf.select(cfg, key)
        out[key] = list(value) if OmegaConf.is_list(value) else value
    return out


def test_oyster_preset_holds_pearls_scale_and_changes_nothing_else() -> None:
    default, oyster = compose([]), compose(["experiment=oyster"])
    assert _values(oyster, OYSTER) == OYSTER
    assert _values(default, OYSTER) != OYSTER  # the schema is sized for a cheap family
    for cfg in (default, oyster):
        for key, value in OYSTER.items():
            OmegaConf.update(cfg, key, value, merge=False)
    assert default == oyster
    # display trains nothing; its training settings are oyster's
    assert _values(compose(["experiment=display"]), OYSTER) == OYSTER


def test_quickstart_targets_ball_lift_on_the_cpu() -> None:
    cfg = compose(["experiment=quickstart"])
    assert cfg.task.name == "ball_lift" and cfg.sim.arch == "cpu"
    assert "requires_sim" not in cfg.task  # the family declares it (TaskFamily.requires_sim)


@pytest.mark.parametrize("launcher", ["basic", "submitit_local", "submitit_slurm", "slurm"])
def test_launchers_compose(launcher: str) -> None:
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose(
            "config", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True
        )
    assert "_target_" in cfg.hydra.launcher
    if launcher == "slurm":
        assert cfg.hydra.launcher.gpus_per_node == 1
        assert "SlurmLauncher" in cfg.hydra.launcher._target_


@pytest.mark.parametrize(
    "override",
    ["train.num_iteration=3", "algo.hiden_sizes=[8]", "logger.mod=offline", "nonsense=1"],
)
def test_misspelled_key_fails_at_compose_time(override: str) -> None:
    with pytest.raises(ConfigCompositionException, match=r"num_iteration|hiden|mod|nonsense"):
        compose([override])


def test_key_added_with_plus_is_caught_by_validate() -> None:
    cfg = compose(["+train.num_iteration=3"])
    with pytest.raises(ValueError, match=r"unknown key 'train\.num_iteration'"):
        validate(cfg)
    validate(compose(["+task.params.radius=2.0"]))  # free-form kwargs of the family are fine


@pytest.mark.parametrize("override", ["algo=sacc", "task=nope", "experiment=missing"])
def test_unknown_group_option_fails(override: str) -> None:
    with pytest.raises(MissingConfigException):
        compose([override])


def test_wrong_type_fails_at_compose_time() -> None:
    with pytest.raises(ConfigCompositionException):
        compose(["train.batch_size=abc"])


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("train.num_iterations=-1", "train.num_iterations"),
        ("train.batch_size=0", "train.batch_size"),
        ("train.update_post_train=0", "train.update_post_train"),
        ("algo.name=ppo", "algo.name"),
        ("logger.mode=cloud", "logger.mode"),
        ("algo.discount=1.5", "algo.discount"),
        ("algo.n_step=0", "algo.n_step"),
        ("algo.n_step=101", "algo.n_step"),
        ("seed=-3", "seed"),
        ("meta_test.split=valid", "meta_test.split"),
        ("train.num_initial_steps=0", "train.num_initial_steps"),
        ("task.name=null", "task.name"),
        ("encoder.precision_rank=-1", "encoder.precision_rank"),
        ("encoder=deterministic encoder.precision_rank=1", "encoder.precision_rank"),
    ],
)
def test_out_of_range_values_name_the_key(override: str, key: str) -> None:
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        validate(compose(override.split()))


def test_agent_settings_have_one_home_that_imports_no_torch() -> None:
    # The schema, the validation and the agent's config all come from algos/settings.py, which
    # composing a config imports; torch stays out.
    code = (
        "import sys\n"
        "from pearl_fluid.config import compose, validate\n"
        "validate(compose([]))\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_schema_sections_are_the_agent_settings() -> None:
    from pearl_fluid.algos import settings
    from pearl_fluid.algos.settings import AgentConfig
    from pearl_fluid.train.factories import agent_config

    schema = OmegaConf.structured(Config)
    for f in dataclasses.fields(AgentConfig):
        key = settings.config_key(f.name)
        if key is None:
            continue
        default = getattr(AgentConfig(), f.name)
        value = OmegaConf.select(schema, key)
        assert (list(value) if OmegaConf.is_list(value) else value) == (
            list(default) if isinstance(default, tuple) else default
        ), key
    # The factory maps every key (no field-by-field copy to fall out of date).
    assert agent_config(compose(["seed=3"])) == AgentConfig(seed=3)
    sac = agent_config(compose(["algo=sac", "encoder.precision_rank=2"]))
    assert sac.latent_dim == 0 and sac.encoder_precision_rank == 0


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("algo.tau=0.0", r"algo\.tau=0\.0 is invalid; allowed: a number in \(0, 1\]"),
        ("algo.alpha_lr=0", r"algo\.alpha_lr=0\.0 is invalid; allowed: a number > 0"),
        ("algo.kl_lambda=-1", r"algo\.kl_lambda=-1\.0 is invalid; allowed: a number >= 0"),
        ("algo.hidden_sizes=[]", r"algo\.hidden_sizes=\[\] is invalid; allowed: sizes >= 1"),
        ("encoder.hidden_sizes=[8,0]", r"encoder\.hidden_sizes=\[8, 0\] is invalid"),
        ("algo.sac_variant=td3", r"allowed: v_target \| twin_target_auto_alpha"),
        ("algo.matmul_dtype=float16", r"algo\.matmul_dtype='float16'.*float32 \| bfloat16"),
        ("encoder.latent_dim=0", r"encoder\.latent_dim=0 is invalid.*algo\.use_context"),
        (
            "encoder.use_information_bottleneck=false encoder.precision_rank=2",
            r"encoder\.precision_rank=2 .*0 with encoder\.use_information_bottleneck=false",
        ),
    ],
)
def test_agent_settings_are_refused_by_their_config_key(override: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        validate(compose(override.split()))


def test_agent_config_names_the_field() -> None:
    from pearl_fluid.algos.settings import AgentConfig

    cases = [
        ({"tau": 0.0}, ValueError, r"tau must be in \(0, 1\], got 0\.0"),
        ({"discount": 1.5}, ValueError, r"discount must be in \[0, 1\]"),
        ({"latent_dim": 2.0}, TypeError, "latent_dim must be an int"),
        ({"hidden_sizes": "64"}, TypeError, "hidden_sizes must be a sequence of ints"),
        ({"encoder_hidden_sizes": ()}, ValueError, "encoder_hidden_sizes must be a non-empty"),
        ({"sac_variant": "td3"}, ValueError, r"sac_variant must be one of \('v_target'"),
        ({"target_entropy": "low"}, TypeError, "target_entropy must be a number or None"),
        (
            {"use_information_bottleneck": False, "encoder_precision_rank": 1},
            ValueError,
            "encoder_precision_rank must be 0 with use_information_bottleneck=false",
        ),
    ]
    for kwargs, error, message in cases:
        with pytest.raises(error, match=message):
            AgentConfig(**kwargs).validate()
    AgentConfig(target_entropy=-2, seed=np.int64(3), hidden_sizes=[np.int64(8)]).validate()


def test_sample_efficiency_options_reach_the_agent_config() -> None:
    from pearl_fluid.algos import pearl, sac, settings
    from pearl_fluid.data import buffer
    from pearl_fluid.train.factories import agent_config

    # The buffer serves n-step batches up to its own limit, the settings allow up to theirs.
    assert settings.MAX_N_STEP == buffer.MAX_N_STEP
    assert sac.SAC_VARIANTS is settings.SAC_VARIANTS
    assert tuple(pearl.AUTOCAST_DTYPES) == settings.MATMUL_DTYPES
    default = agent_config(compose([]))
    assert default.n_step == 1 and default.critic_layer_norm is False
    cfg = compose(["algo.n_step=100", "algo.critic_layer_norm=true"])
    validate(cfg)
    agent = agent_config(cfg)
    assert agent.n_step == 100 and agent.critic_layer_norm is True
    agent.validate()
    with pytest.raises(ConfigCompositionException):
        compose(["algo.critic_layer_norm=maybe"])
    with pytest.raises(ConfigCompositionException):
        compose(["algo.n_step=2.5"])


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("algo.reward_scale=inf", "algo.reward_scale"),
        ("algo.policy_lr=inf", "algo.policy_lr"),
        ("algo.qf_lr=inf", "algo.qf_lr"),
        ("algo.kl_lambda=nan", "algo.kl_lambda"),
        ("+task.params.action_scale=inf", "task.params.action_scale"),
        ("+task.params.ranges.gravity=[1.0,inf]", "task.params.ranges.gravity[1]"),
    ],
)
def test_non_finite_settings_are_refused_by_name(override: str, key: str) -> None:
    with pytest.raises(ValueError, match=f"{key.replace('[', '.').replace(']', '.')}.*finite"):
        validate(compose([override]))


@pytest.mark.parametrize("name", ["play", "render"])
def test_play_and_render_default_to_the_fluid_task(name: str) -> None:
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
        cfg = hydra_compose(config_name=name)
        assert cfg.task.name == "ball_lift"
        assert hydra_compose(config_name=name, overrides=["task=point_goal"]).task.name == (
            "point_goal"
        )
    GlobalHydra.instance().clear()
