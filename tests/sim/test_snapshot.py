"""Per-env snapshots: ``copy_env`` and ``get_state``/``set_state`` continue bit for bit.

The exactness runs in a one-thread subprocess (bitwise reproducibility needs one CPU thread;
the session runtime uses every core). Three scenes: the BallLift scene (open sides, a water
jet with turbulence, the ball on a net) over 250 control steps, a jelly jet with a jelly block
and a water block in a walled box, and a restore into a second solver from an ``.npz`` file.
Bad snapshots are refused before anything is written (in the test process).
"""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from pearl_fluid.sim.runtime import init_taichi
    init_taichi("cpu", threads=1)
    from pearl_fluid.sim import Solver, SolverConfig

    WALLS = {"left": "wall", "right": "wall", "bottom": "wall", "top": "wall"}

    def ball_lift_scene(s, e):
        s.set_params(e, seed=7, turbulence_amplitude=0.3, ball_floor=0.15)
        s.add_tube(0.5, 0.1, env=e)
        s.add_ball((0.5, 0.6), 0.05, 600.0, env=e)

    def jelly_scene(s, e):
        s.set_params(e, seed=3, emit_material="jelly", turbulence_amplitude=0.2)
        s.add_tube(0.45, 0.0, env=e)
        s.add_fluid_rect((0.05, 0.05), (0.25, 0.2), env=e, material="jelly")
        s.add_fluid_rect((0.7, 0.05), (0.95, 0.25), env=e)
        s.add_ball((0.5, 0.7), 0.05, 500.0, env=e)

    def check(cfg, scene, warm, steps, tag, out):
        s = Solver(SolverConfig(n_envs=3, max_particles=3000, **cfg))
        # Another solver of the same shape (with walls, an env alone and the same env in a
        # batch agree to rounding level only, see test_solver_determinism).
        other = Solver(SolverConfig(n_envs=3, max_particles=3000, **cfg))
        scene(s, 0)
        rng = np.random.default_rng(0)
        controls = rng.uniform(-20.0, 20.0, (warm + steps, 2))
        for k in range(warm):
            s.set_tube_control(np.repeat(controls[k][None], 3, 0))
            s.run(0.04, envs=[0])
        snap = s.get_state(0)
        s.copy_env(0, 1)
        np.savez(out + f"_{tag}_snap.npz", **snap)
        s.set_state(2, dict(np.load(out + f"_{tag}_snap.npz")))
        other.set_state(1, dict(np.load(out + f"_{tag}_snap.npz")))
        first_diff = -1
        for k in range(warm, warm + steps):
            s.set_tube_control(np.repeat(controls[k][None], 3, 0))
            s.run(0.04)
            other.set_tube_control(np.repeat(controls[k][None], 3, 0))
            other.run(0.04, envs=[1])
            b, o = s.balls()["pos"], other.balls()["pos"]
            same = (b[0] == b[1]).all() and (b[0] == b[2]).all() and (b[0] == o[1]).all()
            if not same and first_diff < 0:
                first_diff = k - warm
        states = [s.get_state(e) for e in range(3)] + [other.get_state(1)]
        res = {f"{tag}_first_diff": np.asarray(first_diff)}
        for i, st in enumerate(states):
            for key in ("particle/x", "particle/v", "particle/C", "particle/F", "particle/J",
                        "env/ball_x", "env/ball_v", "env/ou", "env/counter", "env/tube_x"):
                res[f"{tag}_{i}_{key}"] = st[key]
        return res

    out = sys.argv[1]
    res = {}
    res.update(check({}, ball_lift_scene, 10, 250, "water", out))
    res.update(check({"boundary": WALLS}, jelly_scene, 5, 60, "jelly", out))
    np.savez(out + ".npz", **res)
    """
)

KEYS = ("particle/x", "particle/v", "particle/C", "particle/F", "particle/J", "env/ball_x",
        "env/ball_v", "env/ou", "env/counter", "env/tube_x")  # fmt: skip


@pytest.fixture(scope="module")
def exact_runs(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("snap") / "run")
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, out],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    return dict(np.load(out + ".npz"))


@pytest.mark.parametrize("tag", ["water", "jelly"])
def test_copied_and_restored_envs_continue_bit_for_bit(exact_runs, tag):
    r = exact_runs
    assert int(r[f"{tag}_first_diff"]) == -1, f"first differing step {r[f'{tag}_first_diff']}"
    assert r[f"{tag}_0_particle/x"].shape[0] > 100  # the jet / blocks really are there
    for i in (1, 2, 3):  # copy_env, set_state in the same solver, set_state from a file
        for key in KEYS:
            np.testing.assert_array_equal(
                r[f"{tag}_0_{key}"], r[f"{tag}_{i}_{key}"], err_msg=f"{tag} env {i} {key}"
            )
    assert int(r[f"{tag}_0_env/counter"]) > 0  # the turbulence stream advanced


@pytest.fixture(scope="module")
def solver(taichi_cpu):
    from pearl_fluid.sim import Solver, SolverConfig

    s = Solver(SolverConfig(n_envs=2, max_particles=800))
    s.add_tube(0.5, env=0)
    s.add_ball((0.5, 0.6), 0.05, 600.0, env=0)
    s.run(0.02)
    return s


def test_get_state_holds_the_active_particles_and_parameters(solver):
    st = solver.get_state(0)
    n = int(solver.n_part[0])
    assert n > 0 and st["particle/x"].shape == (n, 2) and st["particle/F"].shape == (n, 2, 2)
    assert float(st["param/jet_speed"]) == solver.get_params(0)["jet_speed"]
    assert str(st["param/emit_material"]) == "water"
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in st.values())


def test_bad_snapshots_are_refused_before_anything_is_written(solver):
    st = solver.get_state(0)
    before = solver.get_state(1)
    bad_cases = {
        "version": ({**st, "version": np.asarray(99)}, "version"),
        "missing": ({k: v for k, v in st.items() if k != "env/ou"}, "missing"),
        "unknown": ({**st, "env/extra": np.zeros(1)}, "unknown"),
        "shape": ({**st, "particle/v": st["particle/v"][:-1]}, "particle/v"),
        "count": ({**st, "env/n_part": np.asarray(3)}, "n_part"),
        "param": ({**st, "param/jet_speed": np.asarray(1e9)}, "jet_speed"),
    }
    for name, (bad, match) in bad_cases.items():
        with pytest.raises((ValueError, TypeError), match=match):
            solver.set_state(1, bad)
        after = solver.get_state(1)
        for key in before:
            np.testing.assert_array_equal(before[key], after[key], err_msg=f"{name}: {key}")
    with pytest.raises(TypeError, match="mapping"):
        solver.set_state(1, [1, 2])
    many = {**st, "particle/x": np.zeros((801, 2), np.float32)}
    with pytest.raises(ValueError, match="max_particles"):
        solver.set_state(1, many)


def test_copy_env_to_itself_is_a_no_op_and_indices_are_checked(solver):
    before = solver.get_state(0)
    solver.copy_env(0, 0)
    after = solver.get_state(0)
    for key in before:
        np.testing.assert_array_equal(before[key], after[key])
    with pytest.raises(ValueError, match="env=5"):
        solver.copy_env(0, 5)


def test_reseed_turbulence_keeps_the_present_fluctuation(solver):
    ou = solver.ou.to_numpy()[0].copy()
    solver.reseed_turbulence(0, 12345)
    assert solver.get_params(0)["seed"] == 12345 and int(solver.counter[0]) == 0
    np.testing.assert_array_equal(solver.ou.to_numpy()[0], ou)
    with pytest.raises(ValueError, match="seed"):
        solver.reseed_turbulence(0, -1)
