"""Checkpoint format: round trip, atomic writes, refusal of pickles and foreign files."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from pearl_fluid.train import checkpoint as ck


class _Payload:
    """Pickles to a call of os.system: what a malicious checkpoint would carry."""

    def __reduce__(self):
        return (os.system, ("echo pwned > pwned.txt",))


def test_round_trip_keeps_arrays_tensors_and_numbers(tmp_path: Path) -> None:
    payload = {
        "buf": {"obs": np.arange(12, dtype=np.float16).reshape(3, 4), "ok": np.array([True])},
        "w": torch.randn(2, 3),
        "n": 7,
        "x": 0.5,
        "s": "hi",
        "l": [1, np.int64(2)],
        "opt": {0: {"step": torch.tensor(3.0)}, 1: {}},
        "betas": (0.9, 0.999),
        "none": None,
    }
    path = ck.save_checkpoint(tmp_path / "c" / "last.pt", payload)
    out = ck.load_checkpoint(path)
    assert out["format"] == ck.FORMAT and out["path"] == str(path)
    assert out["buf"]["obs"].dtype == np.float16
    np.testing.assert_array_equal(out["buf"]["obs"], payload["buf"]["obs"])
    assert out["buf"]["ok"].dtype == bool
    assert torch.equal(out["w"], payload["w"])
    assert (out["n"], out["x"], out["s"], out["l"], out["none"]) == (7, 0.5, "hi", [1, 2], None)
    assert set(out["opt"]) == {0, 1} and out["betas"] == (0.9, 0.999)  # optimizer states
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temporary file left


def test_unsupported_object_is_refused_at_save(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="unsupported"):
        ck.save_checkpoint(tmp_path / "c.pt", {"obj": object()})
    assert not list(tmp_path.iterdir())


def test_pickle_payload_is_refused_and_never_executed(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "evil.pt"
    torch.save({"format": ck.FORMAT, "version": 1, "x": _Payload()}, evil)
    with pytest.raises(ck.CheckpointError, match="pickled Python objects"):
        ck.load_checkpoint(evil)
    assert not (tmp_path / "pwned.txt").exists()
    raw = tmp_path / "raw.pkl"
    raw.write_bytes(pickle.dumps(_Payload()))
    with pytest.raises(ck.CheckpointError):
        ck.load_checkpoint(raw)
    assert not (tmp_path / "pwned.txt").exists()


def test_foreign_and_corrupt_files_are_refused(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(ck.CheckpointError, match="not a pearl-fluid checkpoint"):
        ck.load_checkpoint(foreign)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00not a zip" * 10)
    with pytest.raises(ck.CheckpointError):
        ck.load_checkpoint(junk)
    newer = tmp_path / "newer.pt"
    torch.save({"format": ck.FORMAT, "version": ck.VERSION + 1}, newer)
    with pytest.raises(ck.CheckpointError, match="newer"):
        ck.load_checkpoint(newer)


def test_missing_paths_are_reported(tmp_path: Path) -> None:
    with pytest.raises(ck.CheckpointError, match="does not exist"):
        ck.load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(ck.CheckpointError, match="no checkpoint in run directory"):
        ck.resolve_checkpoint(tmp_path)


def test_rng_state_round_trip_continues_the_streams() -> None:
    import random

    g = np.random.default_rng(3)
    g.random(5)
    torch.manual_seed(1)
    state = ck._decode(ck._encode(ck.rng_state(g)))
    expected = (g.random(4), torch.rand(3), random.random())
    g2 = ck.restore_rng(state)
    np.testing.assert_array_equal(g2.random(4), expected[0])
    assert torch.equal(torch.rand(3), expected[1])
    assert random.random() == expected[2]


def test_config_differences_lists_changed_keys_only() -> None:
    saved = {"a": 1, "train": {"lr": 0.1, "resume": None}, "logger": {"mode": "x"}}
    current = {"a": 2, "train": {"lr": 0.1, "resume": "/r"}, "logger": {"mode": "y"}}
    diff = ck.config_differences(saved, current, ignore=("train.resume", "logger."))
    assert diff == ["a: saved=1 current=2"]


@pytest.mark.parametrize(
    ("text", "match"),
    [("a: [1, 2\n", "not valid YAML"), ("", "empty"), ("- 1\n- 2\n", "not a mapping")],
)
def test_a_broken_saved_config_is_named(text: str, match: str) -> None:
    with pytest.raises(ck.CheckpointError, match=rf"runs/x/config\.yaml.*{match}|{match}"):
        ck.parse_saved_config(text, "runs/x/config.yaml")
    assert ck.parse_saved_config("seed: 3\n", "x") == {"seed": 3}


def test_retired_keys_of_old_saved_configs_are_dropped() -> None:
    # task.requires_sim was a config key; the family declares it now (TaskFamily.requires_sim).
    text = "seed: 1\ntask:\n  name: ball_lift\n  requires_sim: true\n"
    assert ck.parse_saved_config(text, "x") == {"seed": 1, "task": {"name": "ball_lift"}}
    assert set(ck.RETIRED_KEYS) == {"task.requires_sim"}


def test_a_checkpoint_without_its_agent_is_refused_by_name(tmp_path: Path) -> None:
    path = ck.save_checkpoint(tmp_path / "last.pt", {"kind": "full", "config": "seed: 0\n"})
    with pytest.raises(ck.CheckpointError, match=r"lacks 'state', 'agent', 'adapter'"):
        ck.load_checkpoint(path)


def test_a_failed_checkpoint_write_names_the_file_and_keeps_the_last(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = ck.save_checkpoint(tmp_path / "last.pt", {"x": torch.ones(2)})
    before = path.read_bytes()

    def full_disk(*args, **kwargs):
        raise RuntimeError("PytorchStreamWriter failed writing file data/0: file write failed")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(OSError, match=r"cannot write checkpoint .*last\.pt.*disk full"):
        ck.save_checkpoint(path, {"x": torch.zeros(2)})
    assert path.read_bytes() == before
    assert not list(tmp_path.glob("*.tmp"))


def test_a_failed_text_write_names_the_file_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from pearl_fluid.train import logging as run_logging

    target = tmp_path / "metrics.csv"
    target.write_text("old\n")

    def no_space(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(run_logging.os, "replace", no_space)
    with pytest.raises(OSError, match=r"cannot write .*metrics\.csv: No space left on device"):
        run_logging._atomic_write_text(target, "new\n")
    assert target.read_text() == "old\n"
    assert not list(tmp_path.glob("*.tmp"))
