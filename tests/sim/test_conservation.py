"""Conservation: mass is exact in a closed box; fluid + ball momentum is conserved in a collision.

Mass: particles never appear or vanish in a box with walls on every side, so the mass (the sum
of the particles' masses, density times rest area) is exact, and no particle leaves the box.

Momentum: in zero gravity, far from the walls, a water block hits a free ball. The implicit
grid coupling (rigid.py) gives the ball exactly the momentum the fluid loses, and APIC
transfers conserve linear momentum, so the total sum_p m_p v_p + M V stays at its initial
value to f32 rounding (relative 1e-4 over a few hundred substeps), while the ball ends up
carrying a large share of it (the collision really happened).
"""

import numpy as np
import pytest

from pearl_fluid.sim import Solver, SolverConfig

BOX = {"left": "wall", "right": "wall", "bottom": "wall", "top": "wall"}


@pytest.fixture(scope="module")
def box(taichi_cpu):
    return Solver(SolverConfig(n_envs=3, boundary=BOX, max_particles=3000, domain=(1.0, 1.0)))


def particle_masses(s: Solver, e: int) -> np.ndarray:
    """(N,) masses of env e's active particles, kg/m (a fluid rect's lattice sets each one)."""
    return s.rho0 * s.vol.to_numpy()[e, : int(s.n_part[e])].astype(np.float64)


def total_momentum(s: Solver, e: int) -> np.ndarray:
    p = s.particles(e)
    b = s.balls()
    fluid = (particle_masses(s, e)[:, None] * p["v"].astype(np.float64)).sum(axis=0)
    return fluid + b["mass"][e] * b["vel"][e] * (1.0 if b["present"][e] else 0.0)


def test_mass_is_exact_in_closed_box(box):
    s = box
    s.clear()
    n0 = s.add_fluid_rect((0.05, 0.05), (0.35, 0.5), env=0)
    n1 = s.add_fluid_rect((0.4, 0.3), (0.7, 0.6), env=1, material="jelly", velocity=(2.0, -1.0))
    s.add_ball((0.8, 0.8), 0.06, 2000.0, env=1)
    mass0 = [particle_masses(s, e).sum() for e in range(3)]
    for _ in range(5):
        s.run(0.05, envs=[0, 1])
        np.testing.assert_array_equal(s.particle_counts(), [n0, n1, 0])
        np.testing.assert_allclose(
            [particle_masses(s, e).sum() for e in range(3)], mass0, rtol=1e-12
        )
        for e in (0, 1):
            x = s.particles(e)["x"]
            assert (x >= 0).all() and (x[:, 0] <= 1.0).all() and (x[:, 1] <= 1.0).all()
    assert not s.nonfinite().any()
    assert (s.dropped_counts() == 0).all()
    # the dam-break column spread along the floor: it moved, it did not just sit there
    assert s.particles(0)["x"][:, 0].max() > 0.5


@pytest.mark.parametrize("coupling", [0.0, 1.0])
def test_zero_gravity_collision_conserves_momentum(box, coupling):
    s = box
    e = 2
    s.reset_env(e)
    s.set_params(e, gravity=(0.0, 0.0), tangential_coupling=coupling)
    s.add_fluid_rect((0.2, 0.35), (0.4, 0.6), env=e, velocity=(2.0, 0.3))
    s.add_ball((0.55, 0.45), 0.07, 400.0, env=e)
    p0 = total_momentum(s, e)
    for _ in range(4):
        s.run(0.03, envs=[e])
        p = total_momentum(s, e)
        np.testing.assert_allclose(p, p0, rtol=0, atol=1e-4 * np.abs(p0).max())
    b = s.balls()
    ball_p = b["mass"][e] * b["vel"][e]
    assert ball_p[0] > 0.05 * p0[0]  # the ball took a real share of the momentum
    assert b["vel"][e][0] > 0.5  # m/s, pushed along by the 2 m/s block
    assert not s.nonfinite()[e]
    # the fluid never entered the ball
    x = s.particles(e)["x"]
    d = np.linalg.norm(x - b["pos"][e], axis=1)
    assert d.min() >= b["radius"][e] * (1 - 1e-4)


def test_jelly_holds_its_shape_where_water_spreads(box):
    """Same block, same box: water collapses over the floor, jelly stands and sags elastically.

    The static sag of a block of height h under its own weight is rho g h^2 (1 - nu^2) / (2 E)
    (plane strain, free sides): 3.6 mm here; allow up to three times that for the oscillation
    left after 0.5 s.
    """
    s = box
    s.clear()
    for e, mat in enumerate(("jelly", "water")):
        s.set_params(e, **SolverConfig().default_params())
        s.add_fluid_rect((0.4, 0.0), (0.6, 0.2), env=e, material=mat)
    top0 = s.particles(0)["x"][:, 1].max()
    s.run(0.5, envs=[0, 1])
    jelly, water = s.particles(0)["x"], s.particles(1)["x"]
    sag = 1000 * 9.81 * 0.2**2 * (1 - 0.3**2) / (2 * 5e4)
    assert np.ptp(jelly[:, 0]) < 0.21
    assert top0 - 3 * sag < jelly[:, 1].max() < top0 + 1e-3
    assert np.ptp(water[:, 0]) > 0.9
    assert not s.nonfinite().any()
