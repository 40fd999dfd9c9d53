"""Every command of the README's "Everyday use" block, run as written with small budgets.

The commands are read from README.md itself, so the test follows the README. Each runs as a
console entry point in a subprocess, with its own line's overrides, then small-budget ones
appended (``debug=default`` and the like) and ``outputs/<run>`` replaced by a run the first
command trains. A line whose overrides are elided (``...``) is a pattern, not a command, and
is skipped by name. Nine Taichi compilations take several minutes, so that test is outside
the default suite: ``make test-readme`` (``pytest -m readme``) runs it.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENTRY = {
    "pearl-fluid-train": "train_main",
    "pearl-fluid-test": "test_main",
    "pearl-fluid-render": "render_main",
    "pearl-fluid-play": "play_main",
}


def readme_commands() -> list[list[str]]:
    """The command lines of the README's "Everyday use" block (comments stripped)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Everyday use", 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    lines = [line.split("  #", 1)[0].strip() for line in block.splitlines()]
    return [shlex.split(line) for line in lines if line.startswith("pearl-fluid-")]


def small_budget(argv: list[str], run: Path) -> list[str]:
    """The line's overrides with ``outputs/<run>`` resolved and small budgets appended."""
    entry, args = argv[0], [a.replace("outputs/<run>", str(run)) for a in argv[1:]]
    if entry == "pearl-fluid-train" and not any(a.startswith("train.resume=") for a in args):
        args += ["debug=default", "logger.video=false", "logger.plots=false"]
    elif entry == "pearl-fluid-test":
        args += ["debug=default", "logger.video=false"]
    elif entry == "pearl-fluid-render":
        args += ["render.max_steps=3"]
        if "render.controller=mpc" in args:
            args += ["render.mpc.horizon=2", "render.mpc.candidates=2", "render.mpc.rounds=1"]
    elif entry == "pearl-fluid-play":
        args += ["+play.max_steps=3", "+play.fps=100"]
    return args


def _run(argv: list[str], cwd: Path, run: Path) -> subprocess.CompletedProcess:
    entry = ENTRY[argv[0]]
    code = f"import sys; from pearl_fluid.cli import {entry}; sys.argv[0] = {argv[0]!r}; {entry}()"
    cmd = [sys.executable, "-c", code, *small_budget(argv, run)]
    if argv[0] == "pearl-fluid-play":
        if shutil.which("xvfb-run") is None:
            pytest.skip("pearl-fluid-play needs a display: install xvfb (xvfb-run)")
        cmd = ["xvfb-run", "-a", *cmd]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "disabled"}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


def test_the_readme_lists_the_everyday_commands() -> None:
    commands = readme_commands()
    assert {c[0] for c in commands} == set(ENTRY)
    assert len(commands) >= 8


@pytest.mark.readme
def test_every_everyday_command_runs_as_written(tmp_path: Path) -> None:
    commands = readme_commands()
    first = commands[0]
    assert first[0] == "pearl-fluid-train" and "-m" not in first
    run = tmp_path / "outputs" / "the-run"
    trained = _run([*first, f"run_dir={run}"], tmp_path, run)
    assert trained.returncode == 0, (first, trained.stderr[-3000:])
    ran, skipped = [], []
    for argv in commands[1:]:
        if "..." in argv:
            skipped.append(" ".join(argv))
            continue
        if any(a.startswith("train.resume=") for a in argv):
            copy = tmp_path / "resumed"
            shutil.copytree(run, copy)
            argv = [a.replace("outputs/<run>", str(copy)) for a in argv]
        out = _run(argv, tmp_path, run)
        assert out.returncode == 0, (" ".join(argv), out.stderr[-3000:])
        ran.append(" ".join(argv))
    assert skipped == ["pearl-fluid-train -m ... hydra/launcher=submitit_local"]
    assert len(ran) == len(commands) - 2
