"""Console entry points: ``pearl-fluid-train``, ``-test``, ``-play``, ``-render``.

Each is a Hydra app over ``conf/config.yaml`` (found by :func:`pearl_fluid.config.config_dir`,
in a checkout or an installed wheel) taking the usual overrides and ``-m`` sweeps::

    pearl-fluid-train experiment=quickstart
    pearl-fluid-train -m seed=0,1,2 algo=pearl,sac hydra/launcher=submitit_local
    pearl-fluid-train train.resume=outputs/2026-01-01/12-00-00_pearl
    pearl-fluid-test checkpoint=outputs/2026-01-01/12-00-00_pearl meta_test.num_episodes=5
    pearl-fluid-render checkpoint=<run dir>          # or render.controller=<name>
    pearl-fluid-play task=ball_lift +play.max_steps=200

Bad input (an unknown option or key is caught by Hydra at compose time; a value out of range,
a missing or foreign checkpoint by our validation) ends with a one-paragraph message on stderr
and exit code 2, before anything is written. ``PEARL_FLUID_DEBUG=1`` shows the traceback.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.config import Config, config_dir, validate

GROUPS = ("sim", "task", "algo", "encoder", "ae", "logger")
GLOBAL_GROUPS = ("experiment", "debug")


def _fail(err: BaseException) -> None:
    if os.environ.get("PEARL_FLUID_DEBUG"):
        raise err
    msg = " ".join(str(err).split())
    print(f"pearl-fluid: error: {msg}", file=sys.stderr, flush=True)
    sys.exit(2)


def _guarded(fn: Callable[[DictConfig], Any]) -> Callable[[DictConfig], Any]:
    """Turn bad-input exceptions into a one-paragraph message and exit code 2."""

    @functools.wraps(fn)
    def wrapper(cfg: DictConfig) -> Any:
        try:
            out = fn(cfg)
        except (ValueError, TypeError, KeyError, OSError) as err:
            # OSError: a file that cannot be read or written (missing, read-only, full disk)
            _remove_hydra_stub(keep=None)
            _fail(err)
        else:
            target = cfg.get("run_dir") or cfg.train.get("resume")
            if target:  # the outputs went there: Hydra's own dir holds only its record
                _remove_hydra_stub(keep=Path(target))
            return out

    return wrapper


def _remove_hydra_stub(keep: Path | None) -> None:
    """Delete Hydra's run directory when it holds nothing but Hydra's own record.

    Hydra makes ``outputs/<date>/<time>/.hydra`` (and a job log) before the command runs; a
    command that failed, or wrote its outputs to ``run_dir=`` / ``train.resume=``, would leave
    that stub behind. Only a single run's directory is touched (never a sweep's), and only if
    everything in it is ``.hydra`` or a ``*.log`` file.
    """
    import shutil

    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    try:
        hc = HydraConfig.get()
    except ValueError:  # not inside a Hydra app
        return
    if hc.mode != RunMode.RUN:
        return
    out = Path(hc.runtime.output_dir)
    if not out.is_dir() or (keep is not None and out.resolve() == keep.expanduser().resolve()):
        return
    if all(p.name == ".hydra" or p.suffix == ".log" for p in out.iterdir()):
        shutil.rmtree(out, ignore_errors=True)
        with contextlib.suppress(OSError):  # the date folder of outputs/<date>/<time>, if empty
            out.parent.rmdir()


def _hydra_main(fn: Callable[[DictConfig], Any], config_name: str = "config") -> Callable[[], Any]:
    return hydra.main(config_path=str(config_dir()), config_name=config_name, version_base="1.3")(
        _guarded(fn)
    )


def _overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    try:
        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


def resume_config(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """The config of a resumed run: its saved ``config.yaml`` plus this call's overrides.

    So ``pearl-fluid-train train.resume=<dir>`` needs none of the original overrides; any
    override given is applied on top (and refused by the resume check if it would change
    training, e.g. ``algo=sac``).

    Args:
        cfg: the config composed for this call.
        overrides: this call's command-line overrides.

    Returns:
        The config to resume with.

    Raises:
        FileNotFoundError: the run directory has no ``config.yaml``.
        ValueError: an ``experiment=``/``debug=`` override (cannot be re-applied to a run).
    """
    run_dir = Path(cfg.train.resume).expanduser()
    saved = run_dir / "config.yaml"
    if not saved.is_file():
        raise FileNotFoundError(
            f"train.resume={run_dir}: no config.yaml there, so it is not a pearl-fluid run "
            "directory (or the run never started)"
        )
    from pearl_fluid.train.checkpoint import parse_saved_config

    saved_cfg = parse_saved_config(saved.read_text(), saved)
    base = OmegaConf.merge(OmegaConf.structured(Config), saved_cfg)
    for ov in overrides:
        key = ov.split("=", 1)[0].lstrip("+~")
        if key.startswith("hydra") or key == "train.resume":
            continue
        if key in GLOBAL_GROUPS:
            raise ValueError(
                f"{key}= cannot be applied when resuming {run_dir}: the run's own config is used; "
                "override single keys instead (e.g. train.num_iterations=...)"
            )
        if key in GROUPS:
            base[key] = cfg[key]
        else:
            OmegaConf.update(base, key, OmegaConf.select(cfg, key), merge=False)
    base.train.resume = str(run_dir)
    return base


def _print_outputs(title: str, out: dict[str, Any]) -> None:
    labels = (
        ("run dir", "run_dir"),
        ("metrics", "metrics_csv"),
        ("learning curve", "learning_curve_png"),
        ("adaptation plot", "adaptation_png"),
        ("video", "video_mp4"),
        ("video", "video"),
        ("per-task rows", "meta_test_tasks_csv"),
        ("per-task rows", "tasks_csv"),
        ("wandb (offline)", "wandb_dir"),
    )
    lines = [f"[pearl-fluid] {title}"]
    for label, key in labels:
        if out.get(key):
            lines.append(f"  {label:<16} {out[key]}")
    print("\n".join(lines), flush=True)


def _train(cfg: DictConfig) -> dict[str, Any]:
    if cfg.train.resume:
        cfg = resume_config(cfg, _overrides())
    validate(cfg)  # before the heavy imports: bad input fails in a second
    from pearl_fluid.train.factories import init_runtime
    from pearl_fluid.train.meta_train import meta_train

    init_runtime(cfg)
    summary = meta_train(cfg)
    mt = summary["meta_test"]
    _print_outputs(
        f"meta-training done: {summary['algo']} on {summary['task']}, "
        f"{summary['env_steps']} env steps, {summary['grad_steps']} grad steps, "
        f"{summary['wall_time_s']:.0f} s; held-out return by trajectory k: "
        + ", ".join(f"{r:.2f}" for r in mt["return_by_episode"]),
        summary | {"summary": str(Path(summary["run_dir"]) / "summary.json")},
    )
    return summary


def _test(cfg: DictConfig) -> dict[str, Any]:
    from pearl_fluid.train.meta_test import check_eval_overrides, meta_test

    check_eval_overrides(_overrides(), "pearl-fluid-test")
    validate(cfg)
    out = meta_test(cfg, init_taichi=True)
    _print_outputs(
        f"meta-test done: {out['algo']} on {out['task']} ({out['split']} tasks), "
        f"return by trajectory k: " + ", ".join(f"{r:.2f}" for r in out["return_by_episode"]),
        out,
    )
    return out


def _render(cfg: DictConfig) -> dict[str, Any]:
    from pearl_fluid.train.meta_test import check_eval_overrides
    from pearl_fluid.train.render import render

    if cfg.checkpoint:
        check_eval_overrides(_overrides(), "pearl-fluid-render checkpoint=...")
    validate(cfg)
    out = render(cfg, init_taichi=True)
    _print_outputs(f"video of {out['source']} written", out)
    return out


def _play(cfg: DictConfig) -> Any:
    """Human control of task ``render.task_index`` of ``render.split`` in a Taichi window;
    the episode (``episode.npz``, height trace PNG) goes to the run directory. ``play.*``
    are further keyword arguments of ``pearl_fluid.envs.play.play`` (max_steps, fps, title)."""
    validate(cfg)
    from pearl_fluid.envs.play import play
    from pearl_fluid.train.factories import init_runtime, make_family
    from pearl_fluid.train.logging import resolve_run_dir

    init_runtime(cfg)
    family = make_family(cfg)
    split = cfg.render.split
    seed = cfg.task.test_seed if split == "test" else cfg.task.train_seed
    tasks = family.sample(cfg.render.task_index + 1, split, int(seed))
    env = family.make_env(tasks[cfg.render.task_index])
    kwargs = {"seed": int(cfg.seed), **OmegaConf.to_container(cfg.play, resolve=True)}
    try:
        out = play(env, out_dir=resolve_run_dir(cfg), **kwargs)
    finally:
        env.close()
    _print_outputs("play episode saved", {"run_dir": str(resolve_run_dir(cfg)), **out})
    return out


train_main = _hydra_main(_train)
test_main = _hydra_main(_test)
# play and render default to ball_lift (conf/play.yaml, conf/render.yaml): the tube, the
# human controls and the reference controllers exist only there.
render_main = _hydra_main(_render, "render")
play_main = _hydra_main(_play, "play")

__all__ = ["play_main", "render_main", "resume_config", "test_main", "train_main"]
