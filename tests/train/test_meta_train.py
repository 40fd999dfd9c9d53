"""Meta-train / meta-test on point_goal with debug budgets: outputs, baselines, exact resume."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pearl_fluid.config import compose
from pearl_fluid.train import checkpoint as ck
from pearl_fluid.train.logging import read_metrics
from pearl_fluid.train.meta_test import meta_test
from pearl_fluid.train.meta_train import meta_train

ROOT = Path(__file__).resolve().parents[2]


def _cfg(run_dir: Path, *overrides: str):
    return compose(["debug=default", f"run_dir={run_dir}", *overrides])


def _deterministic_rows(run_dir: Path) -> list[dict]:
    """metrics.csv without the wall-clock columns."""
    rows = read_metrics(run_dir / "metrics.csv")
    return [{k: v for k, v in r.items() if not k.startswith(("time/", "rate/"))} for r in rows]


def _assert_same_agent(a: Path, b: Path) -> None:
    sa = ck.load_checkpoint(a / "checkpoints" / "last.pt")
    sb = ck.load_checkpoint(b / "checkpoints" / "last.pt")
    for part in ("nets", "encoder"):
        for name, t in sa["agent"][part].items():
            assert torch.equal(t, sb["agent"][part][name]), f"{part}.{name} differs"
    for buf in ("rl_buffer", "enc_buffer"):
        for key, value in sa[buf].items():
            np.testing.assert_array_equal(value, sb[buf][key], err_msg=f"{buf}.{key}")
    assert sa["state"]["env_steps"] == sb["state"]["env_steps"]
    assert sa["state"]["grad_steps"] == sb["state"]["grad_steps"]


def test_debug_run_writes_every_output(tmp_path: Path) -> None:
    run = tmp_path / "run"
    summary = meta_train(_cfg(run))
    for name in (
        "config.yaml",
        "metrics.csv",
        "summary.json",
        "meta_test.json",
        "meta_test_tasks.csv",
        "learning_curve.png",
        "adaptation.png",
        "eval_episode.mp4",
        "checkpoints/last.pt",
        "checkpoints/agent.pt",
    ):
        assert (run / name).is_file() and (run / name).stat().st_size > 0, name
    on_disk = json.loads((run / "summary.json").read_text())
    for key in ("final_train_return", "final_test_return", "meta_test", "env_steps", "grad_steps"):
        assert key in on_disk and key in summary
    assert summary["grad_steps"] == 2 * 5  # num_iterations x num_train_steps_per_itr
    # initial: 4 tasks x 40 steps; per iteration: 2 tasks x (20 prior + 20 extra)
    assert summary["env_steps"] == 4 * 40 + 2 * 2 * 40
    assert len(summary["meta_test"]["return_by_episode"]) == 2
    assert all(math.isfinite(r) for r in summary["meta_test"]["return_by_episode"])
    assert "prior" in summary["meta_test"]["protocol"]
    rows = read_metrics(run / "metrics.csv")
    assert [int(r["iteration"]) for r in rows] == [0, 1, 2]
    assert rows[-1]["losses/qf1"] is not None and rows[-1]["eval/test_return_posterior"] is not None
    assert rows[-1]["time/train_s"] > 0 and rows[-1]["time/collect_s"] > 0


@pytest.mark.parametrize("algo", ["sac", "sac_oracle"])
def test_baselines_run_with_the_same_protocol(tmp_path: Path, algo: str) -> None:
    summary = meta_train(_cfg(tmp_path / algo, f"algo={algo}", "logger.video=false"))
    state = ck.load_checkpoint(tmp_path / algo / "checkpoints" / "agent.pt")
    assert state["agent"]["encoder"] is None  # no context encoder
    dims = {"sac": 2, "sac_oracle": 2 + 2}  # point position (+ normalised goal)
    assert state["agent"]["obs_dim"] == dims[algo]
    assert len(summary["meta_test"]["return_by_episode"]) == 2


def test_meta_test_before_training_returns_finite_numbers(tmp_path: Path) -> None:
    meta_train(_cfg(tmp_path / "run", "train.num_iterations=0", "logger.video=false"))
    out = meta_test(_cfg(tmp_path / "test", f"checkpoint={tmp_path / 'run'}"))
    assert out["iteration"] == 0
    assert len(out["return_by_episode"]) == 2 and len(out["per_task"]) == 2
    assert all(math.isfinite(r) for r in out["return_by_episode"])
    assert (tmp_path / "test" / "meta_test.json").is_file()
    assert (tmp_path / "test" / "adaptation.png").is_file()
    # The same checkpoint meets a changed family (issue 7's unseen-material group works so):
    # meta_test.task_params overrides the trained family's kwargs, here the goal radius.
    for radius in (1.0, 2.5):
        moved = meta_test(
            _cfg(
                tmp_path / f"r{radius}",
                f"checkpoint={tmp_path / 'run'}",
                f"+meta_test.task_params.radius={radius}",
            )
        )
        goals = [
            math.hypot(t["params"]["goal_x"], t["params"]["goal_y"]) for t in moved["per_task"]
        ]
        assert goals == pytest.approx([radius] * 2)
        assert moved["task_params"] == {"radius": radius}


def test_resume_continues_exactly(tmp_path: Path) -> None:
    common = ("logger.video=false", "logger.plots=false", "train.checkpoint_every=1")
    meta_train(_cfg(tmp_path / "straight", "train.num_iterations=3", *common))
    meta_train(_cfg(tmp_path / "split", "train.num_iterations=2", *common))
    resumed = _cfg(tmp_path / "ignored", "train.num_iterations=3", *common)
    resumed.train.resume = str(tmp_path / "split")
    meta_train(resumed)
    _assert_same_agent(tmp_path / "straight", tmp_path / "split")
    assert _deterministic_rows(tmp_path / "straight") == _deterministic_rows(tmp_path / "split")


def test_n_step_and_layer_norm_critics_train_and_resume_exactly(tmp_path: Path) -> None:
    common = (
        "logger.video=false",
        "logger.plots=false",
        "train.checkpoint_every=1",
        "algo.n_step=3",
        "algo.critic_layer_norm=true",
    )
    meta_train(_cfg(tmp_path / "straight", "train.num_iterations=2", *common))
    meta_train(_cfg(tmp_path / "split", "train.num_iterations=1", *common))
    resumed = _cfg(tmp_path / "ignored", "train.num_iterations=2", *common)
    resumed.train.resume = str(tmp_path / "split")
    meta_train(resumed)
    _assert_same_agent(tmp_path / "straight", tmp_path / "split")
    rows = _deterministic_rows(tmp_path / "straight")
    assert rows == _deterministic_rows(tmp_path / "split")
    state = ck.load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")
    assert state["agent"]["config"]["n_step"] == 3
    assert any("norm_weights" in k for k in state["agent"]["nets"])
    assert state["rl_buffer"]["episode_ends"].any()
    losses = [v for r in rows for k, v in r.items() if k.startswith("losses/") and v is not None]
    assert losses and all(math.isfinite(v) for v in losses)


def test_resume_refuses_a_changed_config_and_an_existing_dir(tmp_path: Path) -> None:
    run = tmp_path / "run"
    meta_train(_cfg(run, "train.num_iterations=1", "logger.video=false"))
    before = (run / "checkpoints" / "last.pt").read_bytes()
    bad = _cfg(run, "algo.hidden_sizes=[16]")
    bad.train.resume = str(run)
    with pytest.raises(ck.CheckpointError, match=r"algo\.hidden_sizes"):
        meta_train(bad)
    with pytest.raises(ValueError, match="already holds a run"):
        meta_train(_cfg(run))
    assert (run / "checkpoints" / "last.pt").read_bytes() == before  # nothing overwritten
    with pytest.raises(ck.CheckpointError, match="does not exist"):
        meta_train(_cfg(tmp_path / "x", f"train.resume={tmp_path / 'empty'}"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ck.CheckpointError, match="no checkpoint in run directory"):
        meta_train(_cfg(tmp_path / "x", f"train.resume={tmp_path / 'empty'}"))


def test_resume_bookkeeping_num_iterations_temporaries_and_integer_rows(tmp_path: Path) -> None:
    common = ("logger.video=false", "logger.plots=false")
    run = tmp_path / "run"
    meta_train(_cfg(run, "train.num_iterations=2", *common))
    config_before = (run / "config.yaml").read_text()
    shorter = _cfg(run, "train.num_iterations=1", *common)
    shorter.train.resume = str(run)
    with pytest.raises(ck.CheckpointError, match="already done 2 iterations"):
        meta_train(shorter)
    assert (run / "config.yaml").read_text() == config_before  # not rewritten to 1
    stale = [run / "metrics.csv.x1.tmp", run / "checkpoints" / "last.pt.x2.tmp"]
    for path in stale:
        path.write_bytes(b"")  # what a kill during an atomic write leaves
    longer = _cfg(run, "train.num_iterations=3", *common)
    longer.train.resume = str(run)
    meta_train(longer)
    assert not any(p.exists() for p in stale)
    with open(run / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["iteration"] for r in rows] == ["0", "1", "2", "3"]  # no "1.0" after a resume
    assert rows[1]["env_steps"] == str(int(float(rows[1]["env_steps"])))


KILL_SCRIPT = """
import sys
from pearl_fluid.config import compose
from pearl_fluid.train.meta_train import meta_train
meta_train(compose(sys.argv[1:]))
"""


@pytest.mark.parametrize("overlap", [False, True])
def test_sigkill_mid_iteration_resumes_without_loss_or_duplicates(
    tmp_path: Path, overlap: bool
) -> None:
    overrides = [
        "debug=default",
        f"train.overlap={str(overlap).lower()}",
        "train.num_iterations=4",
        "train.checkpoint_every=2",
        "train.num_train_steps_per_itr=100",
        "logger.video=false",
        "logger.plots=false",
    ]
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, *overrides, f"run_dir={killed}"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    try:
        # Kill once iteration 3 is logged: the checkpoint holds iteration 2, so iteration 3's
        # row is ahead of it and iteration 4 is in flight.
        while time.monotonic() < deadline and proc.poll() is None:
            csv = killed / "metrics.csv"
            if csv.is_file() and any(int(r["iteration"]) == 3 for r in read_metrics(csv)):
                break
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert ck.load_checkpoint(killed)["state"]["iteration"] == 2
    cfg = compose([*overrides, f"train.resume={killed}"])
    meta_train(cfg)
    meta_train(compose([*overrides, f"run_dir={tmp_path / 'straight'}"]))
    assert [int(r["iteration"]) for r in read_metrics(killed / "metrics.csv")] == [0, 1, 2, 3, 4]
    _assert_same_agent(tmp_path / "straight", killed)
    assert _deterministic_rows(tmp_path / "straight") == _deterministic_rows(killed)


@pytest.mark.parametrize("from_start", [False, True])
def test_posterior_collection_of_one_trajectory_uses_the_posterior_only_from_start(
    tmp_path: Path, from_start: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pearl_fluid.train.run import TrainingRun

    cfg = _cfg(tmp_path, f"train.posterior_from_start={from_start}")
    run = TrainingRun(cfg)
    run.initial_collection(None)
    calls = []
    real = run.posterior_z
    monkeypatch.setattr(run, "posterior_z", lambda *a: calls.append(a) or real(*a))
    run.collect([0], run.horizon, True, False, None)  # one trajectory with "z ~ posterior"
    # oyster's schedule starts every collection from the prior: a one-trajectory posterior
    # phase never infers; posterior_from_start infers before the first trajectory.
    assert len(calls) == int(from_start)
    run.collect([0], 2 * run.horizon, True, False, None)
    assert len(calls) == int(from_start) + 1 + int(from_start)


def test_a_run_saved_with_task_requires_sim_resumes_and_evaluates(tmp_path: Path) -> None:
    # Runs written while task.requires_sim was a config key hold it in config.yaml and in each
    # checkpoint's copy; they resume and meta-test as before (the key is dropped on loading).
    run = tmp_path / "run"
    common = ("logger.video=false", "logger.plots=false")
    meta_train(_cfg(run, "train.num_iterations=1", *common))
    text = (run / "config.yaml").read_text().replace("task:\n", "task:\n  requires_sim: false\n")
    assert "requires_sim" in text
    (run / "config.yaml").write_text(text)
    for name in (ck.LAST, ck.AGENT):
        state = ck.load_checkpoint(run / "checkpoints" / name)
        state["config"] = state["config"].replace("task:\n", "task:\n  requires_sim: false\n")
        ck.save_checkpoint(
            run / "checkpoints" / name, {k: v for k, v in state.items() if k != "path"}
        )
    from pearl_fluid.cli import resume_config

    resumed = resume_config(_cfg(tmp_path / "x", f"train.resume={run}"), ["train.num_iterations=2"])
    assert "requires_sim" not in resumed.task
    assert meta_train(resumed)["iterations"] == 2
    out = meta_test(_cfg(tmp_path / "test", f"checkpoint={run}", *common))
    assert all(math.isfinite(r) for r in out["return_by_episode"])


def test_resume_accepts_settings_added_after_the_run_at_their_default() -> None:
    import yaml
    from omegaconf import OmegaConf

    from pearl_fluid.train.meta_train import check_resume

    cfg = compose(["debug=default"])
    saved = OmegaConf.to_container(cfg, resolve=True)
    del saved["train"]["posterior_from_start"], saved["encoder"]["precision_rank"]
    del saved["algo"]["n_step"], saved["algo"]["critic_layer_norm"]
    old = {"config": yaml.safe_dump(saved), "path": "old", "state": {"iteration": 0}}
    check_resume(old, cfg)
    cfg.encoder.precision_rank = 2
    with pytest.raises(ck.CheckpointError, match=r"encoder\.precision_rank"):
        check_resume(old, cfg)
    cfg.encoder.precision_rank = 0
    for key, value in (("n_step", 3), ("critic_layer_norm", True)):
        changed = cfg.copy()
        changed.algo[key] = value
        with pytest.raises(ck.CheckpointError, match=rf"algo\.{key}"):
            check_resume(old, changed)


def test_evaluation_splits_by_the_tasks_taken(tmp_path: Path) -> None:
    """Asking for more train-task evaluations than the family has tasks must not mix held-out
    returns into ``eval/train_*`` (nor drop ``eval/test_*``)."""
    run = tmp_path / "run"
    meta_train(
        _cfg(
            run, "task.num_train_tasks=2", "train.num_eval_train_tasks=5", "train.num_iterations=1"
        )
    )
    row = read_metrics(run / "metrics.csv")[-1]
    assert row["eval/train_return_posterior"] is not None
    assert row["eval/test_return_posterior"] is not None


def test_a_second_trainer_on_a_run_dir_is_refused_and_a_stale_lock_taken_over(
    tmp_path: Path,
) -> None:
    import os

    run = tmp_path / "run"
    run.mkdir()
    (run / ".lock").write_text(f"{os.getppid()}\n")  # a live process owns the directory
    with pytest.raises(RuntimeError, match=f"in use by another trainer \\(PID {os.getppid()}"):
        meta_train(_cfg(run, "train.num_iterations=1"))
    assert sorted(p.name for p in run.iterdir()) == [".lock"]  # nothing written
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (run / ".lock").write_text(f"{dead.pid}\n")  # its process is gone: stale
    meta_train(_cfg(run, "train.num_iterations=1"))
    assert (run / "summary.json").is_file() and not (run / ".lock").exists()


def test_a_run_killed_before_its_first_checkpoint_starts_again_on_resume(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("iteration,env_steps\n0,160\n")  # killed after phase 0
    with pytest.raises(ValueError, match=r"before its first checkpoint.*train\.resume"):
        meta_train(_cfg(run, "train.num_iterations=1"))
    summary = meta_train(_cfg(run, "train.num_iterations=1", f"train.resume={run}"))
    assert summary["iterations"] == 1 and (run / "checkpoints" / "last.pt").is_file()
    kept = list(run.glob("metrics.before-first-checkpoint.*.csv"))
    assert len(kept) == 1 and kept[0].read_text().startswith("iteration,env_steps")


def test_a_non_finite_loss_stops_the_run_by_name_and_keeps_the_checkpoint(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with pytest.raises(FloatingPointError, match=r"non-finite losses/\w+.*checkpoint"):
        meta_train(_cfg(run, "algo.reward_scale=1e30"))
    assert ck.load_checkpoint(run)["state"]["iteration"] == 0  # phase 0's save, intact


def test_a_users_family_without_render_trains_and_skips_the_video(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    # No preset, logger.video on: the final evaluation films nothing and says so in one line.
    run = tmp_path / "run"
    summary = meta_train(
        _cfg(
            run,
            "task.name=null",
            "task._target_=tests.train.tiny_families:LineGoalFamily",
            "logger.video=true",
        )
    )
    assert summary["iterations"] == 2 and "video_mp4" not in summary
    assert not (run / "eval_episode.mp4").exists()
    notes = [line for line in capsys.readouterr().out.splitlines() if "no evaluation video" in line]
    assert notes == [
        "[pearl-fluid] no evaluation video: task family "
        "tests.train.tiny_families:LineGoalFamily its env has no render()"
    ]
    # The meta-test of its checkpoint, video on, skips the film the same way.
    out = meta_test(_cfg(tmp_path / "mt", "logger.video=true"), checkpoint=run)
    assert "video" not in out and not (tmp_path / "mt" / "meta_test_episode.mp4").exists()
