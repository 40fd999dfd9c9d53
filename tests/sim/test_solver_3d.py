"""The solver in 3D (``SolverConfig(dim=3)``): conservation, coupling, emitter, open sides,
snapshots and determinism, on one small grid.

Compiling a 3D solver costs tens of seconds on a CPU, running one is cheap, so every scene runs
in one solver of four envs (one compilation), inside one subprocess on one CPU thread (bitwise
reproducible), and the tests check what it recorded. Box: the left side (x = 0) open, the top
bouncing, the front sticky, the others walls. Physics validation against laws and experiments
is in tests/sim/test_validation_3d.py and docs/sim_validation.md.
"""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pearl_fluid.sim import SolverConfig

ROOT = Path(__file__).resolve().parents[2]
RHO = 1000.0

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from pearl_fluid.sim import Solver, SolverConfig
    from pearl_fluid.sim.runtime import init_taichi

    init_taichi("cpu", threads=1)
    bc = {"left": "open", "right": "wall", "bottom": "wall", "top": "bounce",
          "front": "sticky", "back": "wall"}
    cfg = SolverConfig(dim=3, domain=(0.4, 0.4, 0.4), n_grid=16, max_particles=12000,
                       n_envs=4, boundary=bc, time_step="adaptive", seed=3)
    s = Solver(cfg)
    out = {}

    def momentum(e):
        p, b = s.particles(e), s.balls()
        fluid = (p["mass"][:, None] * p["v"]).sum(0)
        return fluid + b["mass"][e] * b["vel"][e]

    def angular_momentum(e):
        p, b = s.particles(e), s.balls()
        L = (p["mass"][:, None] * np.cross(p["x"], p["v"])).sum(0)
        L += b["mass"][e] * np.cross(b["pos"][e], b["vel"][e])
        return L + 0.4 * b["mass"][e] * b["radius"][e] ** 2 * b["omega"][e]

    def build():
        s.clear()
        # 0: water and a jelly cube at rest in the right half, gravity down
        out["n0_water"] = s.add_fluid_box((0.25, 0.0, 0.05), (0.4, 0.1, 0.35), env=0)
        out["n0_jelly"] = s.add_fluid_box((0.1, 0.0, 0.15), (0.18, 0.08, 0.23), env=0,
                                          material="jelly")
        # 1: zero gravity, a spinning ball flies into a water blob
        s.set_params(1, gravity=(0.0, 0.0, 0.0))
        s.add_fluid_box((0.16, 0.16, 0.16), (0.26, 0.26, 0.26), env=1)
        s.add_ball((0.09, 0.2, 0.2), 0.04, 800.0, env=1)
        s.set_ball_state(1, (0.09, 0.2, 0.2), (1.5, 0.1, -0.2), omega=(0.0, 5.0, 3.0))
        # 2: water thrown at the open left side
        s.add_fluid_box((0.05, 0.1, 0.1), (0.15, 0.2, 0.3), env=2, velocity=(-2.0, 0.0, 0.0))
        # 3: an upright tube's jet under a ball
        s.set_params(3, seed=7, jet_speed=3.0, outlet_width=0.05, turbulence_amplitude=0.2)
        s.add_tube((0.2, 0.2), env=3)
        s.add_ball((0.2, 0.3, 0.2), 0.04, 300.0, env=3)

    for rep in ("a", "b"):
        build()
        out[f"{rep}_p1_start"] = momentum(1)
        out[f"{rep}_L1_start"] = angular_momentum(1)
        out[f"{rep}_n2_start"] = s.particle_counts()[2]
        s.set_tube_control(np.array([[0, 0, 0, 0]] * 3 + [[2.0, -1.0, 3.0, -3.0]]))
        for k in range(3):
            s.run(0.02)
        state = s.get_state(3)
        for k in range(3):
            s.run(0.02)
        out[f"{rep}_x3"] = s.particles(3)["x"]
        out[f"{rep}_ball3"] = s.balls()["pos"][3]
        s.set_state(3, state)  # rewind env 3 and replay its last three steps
        for k in range(3):
            s.run(0.02, envs=[3])
        out[f"{rep}_x3_replay"] = s.particles(3)["x"]
        out[f"{rep}_p1_end"] = momentum(1)
        out[f"{rep}_L1_end"] = angular_momentum(1)
        out[f"{rep}_ball1_vel"] = s.balls()["vel"][1]
        out[f"{rep}_ball1_q"] = s.balls()["orientation"][1]
    p0 = s.particles(0)
    out["m0"], out["x0"], out["mat0"] = p0["mass"], p0["x"], p0["material"]
    out["n2_end"] = s.particle_counts()[2]
    out["x2"] = s.particles(2)["x"]
    p3 = s.particles(3)
    out["m3"], out["tube3"] = p3["mass"].sum(), s.tube(3)["pos"]
    out["tilt3"], out["axis3"] = s.tube(3)["tilt"], s.tube(3)["axis"]
    out["ball3_force"] = s.balls()["force"][3]
    out["flags"] = s.fault_flags()
    out["field"] = s.sample_velocity_grids((4, 5, 6))
    # the pool keeps its capacity: a block that fits after the removals is accepted
    out["refill"] = s.add_fluid_box((0.3, 0.2, 0.1), (0.38, 0.3, 0.3), env=2)
    np.savez(sys.argv[1], **out)
    """
)


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim3d") / "rec.npz"
    job = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert job.returncode == 0, job.stderr[-3000:]
    return dict(np.load(path))


def test_no_env_is_flagged(rec):
    assert rec["flags"].tolist() == [0, 0, 0, 0]


def test_mass_is_conserved_in_the_closed_part_of_the_box(rec):
    """Env 0's water and jelly keep every particle and their exact mass (rho * volume)."""
    n = int(rec["n0_water"] + rec["n0_jelly"])
    assert rec["m0"].shape == (n,)
    assert rec["m0"].sum() == pytest.approx(RHO * (0.15 * 0.1 * 0.3 + 0.08**3), rel=1e-5)
    x = rec["x0"]
    assert (x >= 0).all() and (x <= 0.4).all()
    assert set(np.unique(rec["mat0"]).tolist()) == {0, 1}


def test_jelly_holds_its_shape_where_water_flows(rec):
    """After 0.12 s under gravity the jelly cube (0.08 m) is still a cube to within a
    particle spacing or two, its top at its height; the water slab beside it has moved."""
    x, mat = rec["x0"], rec["mat0"]
    jelly = x[mat == 1]
    extent = jelly.max(0) - jelly.min(0)
    spacing = 0.4 / 16 / 2
    assert np.all(np.abs(extent - (0.08 - spacing)) < 2 * spacing), extent
    assert jelly[:, 1].max() == pytest.approx(0.08 - spacing / 2, abs=spacing)
    water = x[mat == 0]
    assert water[:, 0].min() < 0.25 - spacing  # it spreads toward the open side


def test_zero_gravity_collision_conserves_momentum(rec):
    """Fluid + ball momentum (3 components) is unchanged by the implicit 6-DoF coupling, while
    the ball has given most of its momentum to the blob."""
    p0, p1 = rec["a_p1_start"], rec["a_p1_end"]
    assert np.abs(p1 - p0).max() < 1e-4 * np.abs(p0).max()
    mass_ball = 800.0 * 4.0 / 3.0 * np.pi * 0.04**3
    assert rec["a_ball1_vel"][0] < 0.8 * p0[0] / mass_ball  # the ball slowed in the blob
    # APIC with the rigid coupling keeps angular momentum to discretisation level
    L0, L1 = rec["a_L1_start"], rec["a_L1_end"]
    assert np.abs(L1 - L0).max() < 0.05 * np.abs(L0).max()


def test_the_ball_turns_with_a_unit_quaternion(rec):
    q = rec["a_ball1_q"]
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-5)
    assert abs(q[0]) < 1.0 - 1e-4  # it has turned


def test_open_side_removes_particles_and_the_pool_is_reused(rec):
    assert rec["n2_end"] < rec["a_n2_start"]
    assert (rec["x2"][:, 0] >= 0).all()
    assert rec["refill"] > 0


def test_disc_emitter_flux_and_tube_kinematics(rec):
    """Mass emitted in 0.12 s against rho * U * pi w^2 / 4 (the OU speed fluctuation and
    the first row's delay make it a few per cent short); the tube moved and tilted as
    commanded, and the jet pushes the ball up."""
    expected = RHO * 3.0 * np.pi * 0.05**2 / 4.0 * 0.12
    assert rec["m3"] == pytest.approx(expected, rel=0.08)
    assert rec["tube3"][0] > 0.2 and rec["tube3"][1] < 0.2  # +x and -z accelerations
    tilt = rec["tilt3"]
    assert tilt[0] > 0 and tilt[1] < 0
    axis = rec["axis3"]
    assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-5)
    assert axis[0] < 0 and axis[2] < 0  # tilted toward -x and -z
    assert rec["ball3_force"][1] > 0


def test_snapshot_replays_bitwise(rec):
    np.testing.assert_array_equal(rec["a_x3"], rec["a_x3_replay"])


def test_one_thread_is_bitwise_reproducible(rec):
    for key in ("x3", "ball3", "p1_end", "ball1_q"):
        np.testing.assert_array_equal(rec[f"a_{key}"], rec[f"b_{key}"], err_msg=key)


def test_field_sample_shape(rec):
    assert rec["field"].shape == (4, 4, 4, 5, 6)
    assert rec["field"][1, 3].sum() > 0  # env 1's blob has mass in the grid


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dim": 3, "domain": (1.0, 1.0)}, "domain must have 3 components"),
        ({"dim": 4, "domain": (1.0, 1.0, 1.0, 1.0)}, "dim=4 out of range"),
        ({"dim": 3, "domain": (1.0, 1.0, 1.0), "gravity": (0.0, -9.81)}, "gravity must have 3"),
        ({"boundary": {"front": "open"}}, "boundary side 'front' unknown"),
        ({"dim": 3, "domain": (1.0,) * 3, "boundary": {"back": "glue"}}, "boundary\\['back'\\]"),
        ({"tube_z_limits": (0.1, 0.9)}, "tube_z_limits exists in 3D only"),
        ({"dim": 3, "domain": (1.0,) * 3, "tube_z_limits": (0.5, 2.0)}, "tube_z_limits"),
    ],
)
def test_bad_3d_config_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cfg = SolverConfig(**kwargs)
        cfg.validate()
        if "tube_z_limits" in kwargs:
            from pearl_fluid.sim.config import validate_param

            validate_param(cfg, "tube_z_limits", kwargs["tube_z_limits"], {})


def test_3d_defaults_are_consistent():
    cfg = SolverConfig(dim=3, domain=(0.5, 1.0, 0.5), n_grid=20)
    cfg.validate()
    assert cfg.cells == (10, 20, 10)
    p = cfg.default_params()
    assert p["gravity"] == (0.0, -9.81, 0.0)
    assert p["tube_z_limits"] == pytest.approx((0.075, 0.425))
    assert cfg.sides[-2:] == ("front", "back")
    assert SolverConfig().default_params()["gravity"] == (0.0, -9.81)
    assert "tube_z_limits" not in SolverConfig().default_params()


def test_bad_3d_scene_input_changes_nothing(taichi_cpu):
    from pearl_fluid.sim import Solver

    s = Solver(SolverConfig(dim=3, domain=(0.4, 0.4, 0.4), n_grid=8, max_particles=100))
    with pytest.raises(ValueError, match="center must be 3 finite numbers"):
        s.add_ball((0.2, 0.2), 0.06, 500.0)
    with pytest.raises(ValueError, match="accel must have shape \\(1, 4\\)"):
        s.set_tube_control(np.zeros((1, 2)))
    s.add_tube((0.2, 0.2))
    before = s.tube(0)
    with pytest.raises(ValueError, match="z="):
        s.add_tube((0.2, 0.99))
    after = s.tube(0)
    np.testing.assert_array_equal(before["pos"], after["pos"])
    s.add_ball((0.2, 0.3, 0.2), 0.06, 500.0)
    with pytest.raises(ValueError, match="angle is a 2D ball's"):
        s.set_ball_state(0, (0.2, 0.3, 0.2), angle=0.5)
    with pytest.raises(ValueError, match="non-zero quaternion"):
        s.set_ball_state(0, (0.2, 0.3, 0.2), orientation=(0, 0, 0, 0))
    with pytest.raises(ValueError, match="resolution must be \\(Z, H, W\\)"):
        s.sample_velocity_grids((4, 4))
