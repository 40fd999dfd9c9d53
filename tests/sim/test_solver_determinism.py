"""Determinism and batching: same seed -> same state; env k in a batch == the same env alone.

Guarantees (docs/sim.md): with one CPU thread a run is bitwise reproducible, and an env gives
bitwise the same state whether it runs alone or inside a batch (the turbulence is a hash of
that env's own seed, removals are sorted, Taichi runs without fast math, and adaptive substeps
depend on the env's own state only). With several threads the float atomic adds of P2G
sum in a varying order, so states agree to rounding level over a short run.

The one-thread cases run in a subprocess (the session runtime uses every core), concurrently
with the multi-threaded run of the same scene in the test process.
"""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

SCENE = textwrap.dedent(
    """
    import numpy as np
    from pearl_fluid.sim import Solver, SolverConfig

    def scene(s, e, seed):
        s.reset_env(e)
        s.set_params(e, seed=seed, turbulence_amplitude=0.4, jet_speed=3.5)
        s.add_tube(0.45, angle=0.1, env=e)
        s.add_ball((0.5, 0.45), 0.06, 400.0, env=e)
        s.add_fluid_rect((0.1, 0.0), (0.3, 0.2), env=e)

    def run_batch(batch):
        scene(batch, 1, seed=11)
        scene(batch, 0, seed=5)  # different neighbours in the batch
        batch.reset_env(2)
        batch.add_fluid_rect((0.6, 0.3), (0.9, 0.6), env=2, material="jelly")
        rng = np.random.default_rng(3)
        for _ in range(6):
            batch.set_tube_control(rng.uniform(-20, 20, (3, 2)))
            batch.run(0.02)
        return state(batch, 1)

    def run_single(single):
        scene(single, 0, seed=11)
        rng = np.random.default_rng(3)
        for _ in range(6):
            single.set_tube_control(rng.uniform(-20, 20, (3, 2))[1:2])
            single.run(0.02)
        return state(single, 0)

    def state(s, e):
        p, b = s.particles(e), s.balls()
        return {"x": p["x"], "v": p["v"], "ball": np.concatenate([b["pos"][e], b["vel"][e]])}

    def make(n_envs, time_step="fixed"):
        return Solver(SolverConfig(n_envs=n_envs, max_particles=2000, time_step=time_step))
    """
)

SCRIPT = SCENE + textwrap.dedent(
    """
    import sys
    from pearl_fluid.sim.runtime import init_taichi
    init_taichi("cpu", threads=1)
    batch, single = make(3), make(1)
    res = {}
    for rep in ("a", "b"):  # the second repetition starts again from reset envs
        for name, st in (("batch", run_batch(batch)), ("single", run_single(single))):
            for k, v in st.items():
                res[f"{rep}_{name}_{k}"] = v
    batch, single = make(3, "adaptive"), make(1, "adaptive")
    for name, st in (("batch", run_batch(batch)), ("single", run_single(single))):
        for k, v in st.items():
            res[f"adaptive_{name}_{k}"] = v
    np.savez(sys.argv[1], **res)
    """
)


@pytest.fixture(scope="module")
def runs(taichi_cpu, tmp_path_factory):
    """1-thread subprocess (two repetitions, batch and single) + a multi-thread batch here."""
    path = tmp_path_factory.mktemp("det") / "t1.npz"
    job = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    ns: dict = {}
    exec(SCENE, ns)  # the same scene code, in this (multi-threaded) runtime
    multi = ns["run_batch"](ns["make"](3))
    log, _ = job.communicate(timeout=300)
    assert job.returncode == 0, log[-3000:]
    return dict(np.load(path)), multi


def test_one_thread_is_bitwise_reproducible(runs):
    r, _ = runs
    for name in ("batch", "single"):
        for k in ("x", "v", "ball"):
            np.testing.assert_array_equal(r[f"a_{name}_{k}"], r[f"b_{name}_{k}"], err_msg=k)
    assert r["a_batch_x"].shape[0] > 100


def test_batched_env_equals_single_env_bitwise_on_one_thread(runs):
    r, _ = runs
    for k in ("x", "v", "ball"):
        np.testing.assert_array_equal(r[f"a_batch_{k}"], r[f"a_single_{k}"], err_msg=k)


def test_adaptive_steps_keep_batched_equal_to_single(runs):
    """Each env sizes its own substeps, so its neighbours in a batch do not change them."""
    r, _ = runs
    for k in ("x", "v", "ball"):
        np.testing.assert_array_equal(r[f"adaptive_batch_{k}"], r[f"adaptive_single_{k}"], k)
    assert r["adaptive_batch_x"].shape[0] > 100


def test_several_threads_agree_to_rounding_level(runs):
    r, multi = runs
    assert multi["x"].shape == r["a_single_x"].shape
    np.testing.assert_allclose(multi["x"], r["a_single_x"], atol=1e-4)  # m
    np.testing.assert_allclose(multi["ball"], r["a_single_ball"], atol=1e-3)


GPU_SCRIPT = SCENE + textwrap.dedent(
    """
    import sys
    from pearl_fluid.sim.runtime import init_taichi
    init_taichi("cuda")
    st = run_batch(make(3))
    np.savez(sys.argv[1], **st)
    """
)


@pytest.mark.gpu
def test_cuda_agrees_with_cpu_to_rounding_level(runs, tmp_path):
    """The same scene on CUDA (a subprocess) matches the one-thread CPU run."""
    r, _ = runs
    path = tmp_path / "gpu.npz"
    out = subprocess.run(
        [sys.executable, "-c", GPU_SCRIPT, str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    g = dict(np.load(path))
    assert g["x"].shape == r["a_single_x"].shape
    np.testing.assert_allclose(g["x"], r["a_single_x"], atol=1e-3)
    np.testing.assert_allclose(g["ball"], r["a_single_ball"], atol=1e-2)
