"""The Taichi runtime: a Solver never starts Taichi itself, and says what to call instead.

The test session initialises Taichi once (the ``taichi_cpu`` fixture), so what happens before
initialisation runs in a fresh subprocess.
"""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pearl_fluid.sim import Solver, SolverConfig, ensure_taichi, taichi_ready
from pearl_fluid.sim.runtime import taichi_arch

ROOT = Path(__file__).resolve().parents[2]

BEFORE_INIT = textwrap.dedent(
    """
    from pearl_fluid.sim import Solver, SolverConfig, ensure_taichi, taichi_ready
    from pearl_fluid.sim.runtime import taichi_arch

    try:
        SolverConfig(n_envs=0).validate()
    except ValueError as exc:  # a bad config is named first, Taichi or not
        assert "n_envs" in str(exc), exc
    try:
        Solver(SolverConfig(n_envs=1, max_particles=64))
    except RuntimeError as exc:
        print("ERROR", exc)
    else:
        raise SystemExit("a Solver was built without Taichi")
    assert not taichi_ready(), "the Solver started Taichi"

    ensure_taichi("cpu", threads=1)  # no runtime yet: initialises with these settings
    from taichi.lang import impl
    assert taichi_arch() == "cpu" and impl.current_cfg().cpu_max_num_threads == 1
    s = Solver(SolverConfig(n_envs=1, max_particles=64, arch="cpu"))
    s.run(0.01)
    print("BUILT", s.time > 0)
    """
)


def test_a_solver_before_init_raises_and_names_init_taichi():
    out = subprocess.run(
        [sys.executable, "-c", BEFORE_INIT], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    error = next(line for line in out.stdout.splitlines() if line.startswith("ERROR"))
    assert "not initialised" in error
    assert "pearl_fluid.sim.runtime.init_taichi(" in error
    assert "sim.*" in error and "taichi_cpu" in error  # where the entry points and tests do it
    assert "BUILT True" in out.stdout


def test_a_solver_on_another_backend_than_asked_raises(taichi_cpu):
    assert taichi_arch() == "cpu"
    with pytest.raises(RuntimeError, match=r"arch='cuda'.*runs on 'cpu'.*init_taichi\('cuda'"):
        Solver(SolverConfig(n_envs=1, max_particles=64, arch="cuda"))
    Solver(SolverConfig(n_envs=1, max_particles=64, arch="cpu"))  # the running one is fine


def test_ensure_taichi_keeps_a_running_runtime(taichi_cpu):
    ti = taichi_cpu
    kept = ti.field(ti.f32, shape=())
    kept[None] = 3.0
    ensure_taichi("cpu", threads=1)  # a runtime exists: nothing is re-initialised
    assert taichi_ready() and kept[None] == 3.0
    with pytest.raises(RuntimeError, match="runs on 'cpu'"):
        ensure_taichi("cuda")  # a kept runtime must be on the backend asked for
    assert kept[None] == 3.0
