"""Robustness: random actions across the parameter range, fault flags, no out-of-grid access.

- 10,000 substeps of a BallLift batch (32 cells across) under uniformly random tube
  accelerations, each env with parameters drawn across their whole allowed range (extremes
  included): every value stays finite, every particle inside the box, no env is flagged.
- A forced blow-up in one env flags that env only; it stays frozen while the others go on, and
  ``reset_env`` brings it back.
- Taichi's debug mode (bounds-checked field access) on tiny scenes, in a subprocess because
  the test session's runtime is already initialised without it.
"""

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pearl_fluid.sim import Solver, SolverConfig
from pearl_fluid.sim.config import lame
from pearl_fluid.sim.stages import FLAG_CFL, FLAG_NONFINITE

E = 3
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def solver(taichi_cpu):
    # a coarser grid than the BallLift default keeps 10,000 substeps within the test budget
    return Solver(SolverConfig(n_envs=E, n_grid=32, max_particles=2500))


def random_params(cfg: SolverConfig, rng: np.random.Generator, extreme: str) -> dict:
    """Parameters across the allowed ranges; ``extreme`` = 'low', 'high' or 'random'."""

    def pick(lo, hi):
        if extreme == "low":
            return lo
        if extreme == "high":
            return hi
        return float(rng.uniform(lo, hi))

    nu = pick(0.0, 0.45)
    mu, lam = lame(1.0, nu)
    e_max = cfg.density * cfg.max_sound_speed**2 / (lam + 2 * mu)
    return {
        "gravity": (pick(-5.0, 5.0), -pick(1.0, cfg.max_gravity)),
        "sound_speed": pick(2.0, cfg.max_sound_speed),
        "viscosity": pick(0.0, cfg.max_viscosity),
        "jelly_youngs_modulus": pick(0.02 * e_max, e_max),
        "jelly_poisson_ratio": nu,
        "emit_material": "jelly" if extreme == "high" else "water",
        "jet_speed": pick(0.5, cfg.max_speed),
        "outlet_width": pick(cfg.spacing, 0.1),
        "turbulence_amplitude": pick(0.0, 1.0),
        "turbulence_time_scale": pick(0.01, 1.0),
        "tangential_coupling": pick(0.0, 1.0),
        "tube_max_accel": pick(0.0, 50.0),
        "tube_max_alpha": pick(0.0, 200.0),
        "tube_max_speed": pick(0.0, 0.5 * cfg.max_speed),
        "tube_max_omega": pick(0.0, 0.5 * cfg.max_speed / cfg.tube_length),
        "tube_angle_limit": pick(0.0, 1.0),
    }


def test_random_actions_across_parameter_range(solver):
    s, cfg = solver, solver.cfg
    rng = np.random.default_rng(0)
    s.clear()
    for e, extreme in enumerate(("low", "high", "random")):
        s.set_params(e, **random_params(cfg, rng, extreme))
        s.add_tube(0.5, env=e)
        s.add_ball((0.5, 0.5), float(rng.uniform(0.03, 0.1)), float(rng.uniform(100, 3000)), e)
    substeps = 0
    lim = np.array(
        [[p["tube_max_accel"], p["tube_max_alpha"]] for p in map(s.get_params, range(E))]
    )
    while substeps < 10_000:
        s.set_tube_control(rng.uniform(-1.5, 1.5, (E, 2)) * lim)
        substeps += s.run(0.04)
        if substeps % 2000 < 110:
            _check_state(s)
    _check_state(s)
    assert (s.particle_counts() > 0).any()


def _check_state(s: Solver) -> None:
    assert not s.nonfinite().any(), s.fault_flags()
    for e in range(E):
        p = s.particles(e)
        assert np.isfinite(p["x"]).all() and np.isfinite(p["v"]).all()
        assert (p["x"] >= 0).all() and (p["x"][:, 0] <= s.width).all()
        assert (p["x"][:, 1] <= s.height).all()
        assert len(p["x"]) <= s.P
    b = s.balls()
    assert np.isfinite(b["pos"]).all() and np.isfinite(b["vel"]).all()
    t = s.tubes()
    for e in range(E):
        prm = s.get_params(e)
        assert prm["tube_x_limits"][0] - 1e-5 <= t["x"][e] <= prm["tube_x_limits"][1] + 1e-5
        assert abs(t["angle"][e]) <= prm["tube_angle_limit"] + 1e-5


def test_blow_up_flags_one_env_and_freezes_it(solver):
    s = solver
    s.clear()
    for e in range(E):
        s.set_params(e, **SolverConfig().default_params())
        s.add_tube(0.5, env=e)
    s.run(0.04)
    # env 1: poison one particle (as a diverging material model would)
    s.v[1, 0] = [math.nan, 0.0]
    # env 2: a block far beyond the CFL speed, through the public API
    s.add_fluid_rect((0.3, 0.5), (0.4, 0.6), env=2, velocity=(500.0, 0.0))
    before0 = s.particle_counts()[0]
    s.run(0.04)
    flags = s.fault_flags()
    assert flags[0] == 0
    assert flags[1] & FLAG_NONFINITE
    assert flags[2] & FLAG_CFL
    np.testing.assert_array_equal(s.nonfinite(), [False, True, True])
    frozen = s.particles(1)["x"]
    s.run(0.04)
    np.testing.assert_array_equal(s.particles(1)["x"], frozen)  # frozen
    assert s.particle_counts()[0] != before0  # env 0 went on
    s.reset_env(1)
    s.reset_env(2)
    assert not s.nonfinite().any()
    s.add_tube(0.5, env=1)
    s.run(0.04)
    assert s.particle_counts()[1] > 0 and not s.nonfinite().any()


DEBUG_SCRIPT = textwrap.dedent(
    """
    import numpy as np
    from pearl_fluid.sim.runtime import init_taichi
    init_taichi("cpu", debug=True)
    from pearl_fluid.sim import Solver, SolverConfig
    rng = np.random.default_rng(1)
    # every boundary kind once (one compilation: debug builds are slow)
    mixed = {"left": "wall", "right": "sticky", "bottom": "bounce", "top": "open"}
    for boundary in (mixed,):
        s = Solver(SolverConfig(n_envs=2, n_grid=12, max_particles=100, outlet_width=0.1,
                                boundary=boundary))
        s.set_params(0, tube_angle_limit=1.0, jet_speed=8.0, outlet_width=0.1,
                     turbulence_amplitude=1.0, tube_max_speed=4.0)
        s.add_tube(s.get_params(0)["tube_x_limits"][0], angle=1.0, env=0)
        s.add_ball((0.1, 0.1), 0.09, 200.0, env=0)
        s.add_fluid_rect((0.0, 0.0), (1.0, 0.1), env=1, velocity=(-3.0, -3.0))
        s.add_emitter((0.5, 0.35), (0.0, 1.0), 0.5, 8.0, env=1)  # more than the pool holds
        s.add_ball((0.9, 0.9), 0.09, 5000.0, env=1)
        s.set_ball_state(1, (0.9, 0.9), vel=(5.0, 5.0), omega=50.0)
        for _ in range(12):
            s.set_tube_control(rng.uniform(-1e3, 1e3, (2, 2)))
            s.run(0.03)
        assert not s.nonfinite().any(), s.fault_flags()
        assert s.dropped_counts()[1] > 0, "the pool ran dry in env 1: drops are counted"
        s.sample_velocity_grids((5, 7)); s.particles(0); s.balls(); s.tubes()
    print("DEBUG_OK")
    """
)


def test_no_out_of_bounds_access_in_debug_mode(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", DEBUG_SCRIPT],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "DEBUG_OK" in out.stdout
