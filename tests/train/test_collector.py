"""Collection in a second process (``train.overlap``): the same collection as sequential
given the same weights and streams, a fixed one-iteration lag, reproducible and exactly
resumable runs, and a collector failure that names itself."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest
import torch

from pearl_fluid.config import compose
from pearl_fluid.train import checkpoint as ck
from pearl_fluid.train import collector as col
from pearl_fluid.train.factories import init_runtime
from pearl_fluid.train.logging import read_metrics
from pearl_fluid.train.meta_train import meta_train
from pearl_fluid.train.run import TrainingRun

QUIET = ("logger.video=false", "logger.plots=false")


def _cfg(run_dir: Path, *overrides: str):
    return compose(
        ["debug=default", f"run_dir={run_dir}", "train.overlap=true", *QUIET, *overrides]
    )


def _rows(run_dir: Path) -> list[dict]:
    rows = read_metrics(run_dir / "metrics.csv")
    return [{k: v for k, v in r.items() if not k.startswith(("time/", "rate/"))} for r in rows]


def _same_agent(a: Path, b: Path) -> bool:
    sa = ck.load_checkpoint(a / "checkpoints" / "last.pt")
    sb = ck.load_checkpoint(b / "checkpoints" / "last.pt")
    nets = all(
        torch.equal(t, sb["agent"][part][name])
        for part in ("nets", "encoder")
        for name, t in sa["agent"][part].items()
    )
    bufs = all(
        np.array_equal(v, sb[buf][k])
        for buf in ("rl_buffer", "enc_buffer")
        for k, v in sa[buf].items()
    )
    return nets and bufs


def _buffer_rows(buf, task: int) -> tuple[np.ndarray, ...]:
    n = buf.size(task)
    state = buf.state_dict()
    return tuple(state[k][task, :n] for k in ("obs", "actions", "rewards", "next_obs", "terminals"))


def test_the_collector_collects_what_sequential_collection_would_with_the_same_weights() -> None:
    cfg = compose(["debug=default", *QUIET])
    init_runtime(cfg, taichi=False)
    sequential, remote, learner = (
        TrainingRun(cfg),
        TrainingRun(cfg, rl_buffer=False),
        TrainingRun(cfg),
    )
    assert remote.rl_buffer is None
    weights = sequential.agent.acting_state()
    streams = col.initial_streams(0)
    sequential.generator = ck.restore_rng(streams)
    sequential.agent.generator.set_state(streams["agent"])
    ids, r_prior, r_post = sequential.collect_iteration(None)
    got = col._collect(remote, {"weights": weights, "streams": streams, "policy_iteration": 0})
    assert got.ids == ids and got.returns_prior == r_prior and got.returns_posterior == r_post
    assert got.counters["env_steps"] == sequential.counters.env_steps > 0
    col.ingest(learner, got, None)
    for t in range(len(learner.train_tasks)):
        for buf in ("rl_buffer", "enc_buffer"):
            for mine, theirs in zip(
                _buffer_rows(getattr(learner, buf), t), _buffer_rows(getattr(sequential, buf), t)
            ):
                np.testing.assert_array_equal(mine, theirs)
    # The streams it reports are where the next collection starts.
    assert got.streams_after["numpy"] == ck.rng_state(sequential.generator)["numpy"]


def test_streams_are_the_collectors_own_and_fixed_by_the_seed() -> None:
    a, b, other = col.initial_streams(3), col.initial_streams(3), col.initial_streams(4)
    assert a["numpy"] == b["numpy"] and torch.equal(a["agent"], b["agent"])
    assert a["numpy"] != other["numpy"]
    learner = ck.rng_state(np.random.default_rng(3))
    assert a["numpy"] != learner["numpy"]


def test_an_overlapped_run_lags_one_iteration_and_is_reproducible(tmp_path: Path) -> None:
    for name in ("a", "b"):
        meta_train(_cfg(tmp_path / name, "train.num_iterations=4", "train.eval_every=2"))
    rows = _rows(tmp_path / "a")
    lag = [int(r["collect/policy_iteration"]) for r in rows if int(r["iteration"]) > 0]
    assert lag == [0, 0, 1, 2]  # iteration i acts with the weights after i - 2 iterations
    assert rows == _rows(tmp_path / "b")
    assert _same_agent(tmp_path / "a", tmp_path / "b")
    state = ck.load_checkpoint(tmp_path / "a" / "checkpoints" / "last.pt")
    assert state["collector"]["pending"]["policy_iteration"] == 3  # the request in flight


def test_extending_a_finished_overlapped_run_continues_its_schedule(tmp_path: Path) -> None:
    meta_train(_cfg(tmp_path / "straight", "train.num_iterations=4"))
    meta_train(_cfg(tmp_path / "split", "train.num_iterations=2"))
    resumed = _cfg(tmp_path / "ignored", "train.num_iterations=4")
    resumed.train.resume = str(tmp_path / "split")
    meta_train(resumed)
    assert _same_agent(tmp_path / "straight", tmp_path / "split")
    assert _rows(tmp_path / "straight") == _rows(tmp_path / "split")


def test_a_sequential_run_does_not_resume_overlapped(tmp_path: Path) -> None:
    meta_train(compose(["debug=default", f"run_dir={tmp_path / 'seq'}", *QUIET]))
    resumed = _cfg(tmp_path / "ignored", "train.num_iterations=3")
    resumed.train.resume = str(tmp_path / "seq")
    with pytest.raises(ck.CheckpointError, match=r"train\.overlap"):
        meta_train(resumed)


def test_a_dead_collector_is_named_instead_of_waited_for(tmp_path: Path) -> None:
    handle = col.OverlappedCollector(_cfg(tmp_path / "run"))
    try:
        handle._proc.send_signal(signal.SIGKILL)
        handle._proc.wait(timeout=30)
        with pytest.raises(RuntimeError, match=r"collector process \(train.overlap\)"):
            handle.start({})
    finally:
        handle.close()
