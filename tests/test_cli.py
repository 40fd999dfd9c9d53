"""Entry points in subprocesses with debug budgets: train, test, render, resume, sweeps, errors."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


def _run(entry: str, *args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    code = f"import sys; from pearl_fluid.cli import {entry}; sys.argv[0] = {entry!r}; {entry}()"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "disabled", "CI": "true"}
    env.pop("PEARL_FLUID_DEBUG", None)
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A debug training run through ``pearl-fluid-train``."""
    run = tmp_path_factory.mktemp("cli") / "train"
    proc = _run("train_main", "debug=default", f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"run dir          {run}" in proc.stdout
    for label in ("learning curve", "adaptation plot", "video"):
        assert label in proc.stdout
    return run


def test_train_entry_point_writes_the_run_directory(trained: Path) -> None:
    summary = json.loads((trained / "summary.json").read_text())
    assert summary["run_dir"] == str(trained)
    for key in ("learning_curve_png", "adaptation_png", "video_mp4", "metrics_csv"):
        assert Path(summary[key]).is_file()
    assert (trained / ".hydra" / "config.yaml").is_file()  # Hydra's own record, no chdir


def test_test_and_render_entry_points_use_the_checkpoint(trained: Path, tmp_path: Path) -> None:
    proc = _run(
        "test_main", f"checkpoint={trained}", "debug=default", f"hydra.run.dir={tmp_path / 't'}"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads((tmp_path / "t" / "meta_test.json").read_text())
    assert len(out["return_by_episode"]) == 2 and "protocol" in out
    proc = _run(
        "render_main", f"checkpoint={trained}", "debug=default", f"hydra.run.dir={tmp_path / 'r'}"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (video,) = (tmp_path / "r").glob("*.mp4")
    assert video.stat().st_size > 0


@pytest.mark.parametrize("override", ["task=ball_lift", "algo=sac", "encoder.latent_dim=3"])
def test_test_refuses_overrides_the_checkpoint_would_ignore(
    trained: Path, tmp_path: Path, override: str
) -> None:
    out = tmp_path / "t"
    proc = _run("test_main", f"checkpoint={trained}", override, f"hydra.run.dir={out}")
    assert proc.returncode == 2
    assert override in proc.stderr and "meta_test.task_params" in proc.stderr
    assert not (out / "meta_test.json").exists()


def test_resume_entry_point_needs_only_the_run_dir(trained: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    subprocess.run(["cp", "-r", str(trained), str(run)], check=True)
    proc = _run(
        "train_main", f"train.resume={run}", "train.num_iterations=3", f"hydra.run.dir={tmp_path}/h"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resumed at iteration 2" in proc.stdout
    summary = json.loads((run / "summary.json").read_text())
    assert summary["iterations"] == 3
    proc = _run("train_main", f"train.resume={run}", "algo=sac", f"hydra.run.dir={tmp_path}/h2")
    assert proc.returncode == 2 and "cannot resume" in proc.stderr


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
        (["train.num_iteration=3"], 1, "train.num_iteration"),
        (["algo=nope"], 1, "algo"),
        (["train.num_iterations=-1"], 2, "train.num_iterations=-1"),
        (["train.resume=/does/not/exist"], 2, "no config.yaml"),
    ],
)
def test_bad_input_gives_one_paragraph_and_nonzero_exit(
    tmp_path: Path, args: list[str], code: int, needle: str
) -> None:
    proc = _run("train_main", "debug=default", *args, f"hydra.run.dir={tmp_path / 'x'}")
    assert proc.returncode == code, proc.stderr[-2000:]
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "x" / "metrics.csv").exists()


def test_bad_checkpoints_are_refused_by_test(tmp_path: Path) -> None:
    evil = tmp_path / "evil.pt"
    torch.save({"format": "pearl-fluid-checkpoint", "x": Exception("not a tensor")}, evil)
    proc = _run("test_main", f"checkpoint={evil}", f"hydra.run.dir={tmp_path / 'o'}")
    assert proc.returncode == 2 and "pickled" in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o" / "meta_test.json").exists()


@pytest.mark.parametrize("launcher", ["basic", "submitit_local"])
def test_multirun_sweep(tmp_path: Path, launcher: str) -> None:
    sweep = tmp_path / "sweep"
    seeds = "0,1" if launcher == "basic" else "0"
    proc = _run(
        "train_main",
        "-m",
        f"seed={seeds}",
        "debug=default",
        "logger.video=false",
        f"hydra/launcher={launcher}",
        f"hydra.sweep.dir={sweep}",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summaries = sorted(sweep.glob("*/summary.json"))
    assert len(summaries) == len(seeds.split(","))
    assert {json.loads(p.read_text())["seed"] for p in summaries} == {
        int(s) for s in seeds.split(",")
    }


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run for a GUI window")
def test_play_entry_point_under_a_virtual_display(tmp_path: Path) -> None:
    code = "import sys; from pearl_fluid.cli import play_main; sys.argv[0] = 'p'; play_main()"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "disabled"}
    proc = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-c", code, "+play.max_steps=3", "+play.fps=100",
         f"hydra.run.dir={tmp_path}"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "episode.npz").is_file()


def test_file_errors_end_in_one_paragraph_not_a_traceback(capsys, monkeypatch) -> None:
    from pearl_fluid.cli import _guarded

    monkeypatch.delenv("PEARL_FLUID_DEBUG", raising=False)

    def read_only(cfg):
        raise PermissionError(13, "Permission denied", "/ro/run/config.yaml")

    with pytest.raises(SystemExit) as exit_info:
        _guarded(read_only)(None)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Permission denied" in err and "/ro/run/config.yaml" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(("text", "match"), [("", "empty"), ("seed: [0\n", "not valid YAML")])
def test_resume_of_a_broken_config_yaml_names_the_file(tmp_path: Path, text: str, match: str):
    from pearl_fluid.cli import resume_config
    from pearl_fluid.config import compose

    (tmp_path / "config.yaml").write_text(text)
    cfg = compose([f"train.resume={tmp_path}"])
    with pytest.raises(ValueError, match=match) as info:
        resume_config(cfg, [])
    assert str(tmp_path / "config.yaml") in str(info.value)


def test_no_stray_hydra_stub_after_a_refused_command_or_with_run_dir(tmp_path: Path) -> None:
    """Hydra makes outputs/<date>/<time>/.hydra first; a command that fails validation, or
    writes to run_dir=, leaves no such stub behind."""
    proc = _run("train_main", "debug=default", "train.num_iterations=-1", cwd=tmp_path)
    assert proc.returncode == 2 and "num_iterations" in proc.stderr
    run = tmp_path / "elsewhere"
    proc = _run("train_main", "debug=default", "logger.video=false", f"run_dir={run}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (run / "summary.json").is_file()
    leftovers = list((tmp_path / "outputs").rglob("*")) if (tmp_path / "outputs").exists() else []
    assert not leftovers, leftovers
