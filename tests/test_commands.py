"""The plain command lines of pearl_fluid.commands (the play window has its own Xvfb test):
the 2D reference controllers, the 3D family with the MPC, a 3D replay, bad arguments."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pearl_fluid.commands import _mpc_settings, controllers_command, main, play_command


def test_controllers_command_writes_traces_and_summaries(tmp_path: Path, taichi_cpu) -> None:
    argv = ["--controller", "pd", "random", "--max-steps", "3", "--out-dir", str(tmp_path)]
    summary = controllers_command(argv)
    assert Path(summary["comparison_png"]).exists() and summary["family"] == "ball_lift"
    for name in ("pd", "random"):
        saved = json.loads((tmp_path / f"{name}_summary.json").read_text())
        assert saved["returns"] == summary["controllers"][name]["returns"]
        assert len(saved["returns"]) == 1 and Path(saved["trace_png"]).exists()


def test_controllers_command_runs_the_3d_family_with_the_mpc(tmp_path: Path, taichi_cpu) -> None:
    """``--family ball_lift_3d``: one BallLift3D with the MPC's planning envs serves every
    controller (a cold build compiles the 3D solver, about a minute on two cores)."""
    argv = ["--family", "ball_lift_3d", "--controller", "pd", "random", "mpc", "--max-steps"]
    argv += ["2", "--mpc", "horizon=2", "candidates=2", "elites=1", "rounds=1"]
    summary = controllers_command([*argv, "--out-dir", str(tmp_path)])
    assert summary["family"] == "ball_lift_3d" and set(summary["task"]) >= {"ball_radius"}
    assert Path(summary["comparison_png"]).exists()
    for name in ("pd", "random", "mpc"):
        entry = summary["controllers"][name]
        assert len(entry["returns"]) == 1 and 0.0 <= entry["returns"][0] <= 2 * 11.0
        assert Path(entry["trace_png"]).stat().st_size > 1000
    assert summary["controllers"]["mpc"]["mpc"]["horizon"] == 2


def test_play_command_replays_a_3d_episode(tmp_path: Path, taichi_cpu) -> None:
    """``play --family ball_lift_3d --replay``: the saved (T, 4) actions into a video (no
    window needed)."""
    npz = tmp_path / "episode.npz"
    actions = np.array([[1, 0, 0, 0], [0, -1, 1, 0]], np.float32)
    np.savez(npz, actions=actions, seed=np.int64(0), task=np.array("null"))
    video = tmp_path / "replay.mp4"
    argv = ["--family", "ball_lift_3d", "--replay", str(npz), "--video", str(video)]
    out = play_command(argv)
    assert out["steps"] == 2 and Path(out["video"]).stat().st_size > 0


def test_mpc_settings_are_typed_and_checked() -> None:
    cfg = _mpc_settings(["horizon=3", "mode=fair", "draws=2", "include_pd=false"])
    assert (cfg.horizon, cfg.mode, cfg.draws, cfg.include_pd) == (3, "fair", 2, False)
    assert _mpc_settings(["init_std=0.25"]).init_std == 0.25
    for pairs, match in (
        (["horizon"], "KEY=VALUE"),
        (["horizn=3"], "unknown MPC setting"),
        (["horizon=x"], "an int"),
        (["include_pd=maybe"], "true or false"),
        (["horizon=0"], "horizon"),
    ):
        with pytest.raises(ValueError, match=match):
            _mpc_settings(pairs)
    with pytest.raises(SystemExit):  # argparse's error, before Taichi starts
        controllers_command(["--mpc", "horizon=0"])


def test_unknown_command_names_the_choices() -> None:
    with pytest.raises(SystemExit, match="play, controllers"):
        main(["dance"])
