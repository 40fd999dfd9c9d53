"""``Solver.add_fluid_rect`` fills a rectangle at the rest density it is given.

The density of a block is its particles' total mass over the rectangle's area as the caller
gave it; the tolerance is 0.5 %. Sizes are chosen so that L / s is not an integer (the case
a fixed particle mass got wrong: a 0.1 m square at n_grid 128 was 3.1 % heavy), plus a layer
thinner than one particle spacing s and a block smaller than one spacing on both sides.
"""

from __future__ import annotations

import numpy as np
import pytest

RHO = 1000.0  # kg/m^3, the SolverConfig default
TOL = 0.005  # relative


def _solver(n_grid: int, **overrides):
    from pearl_fluid.sim import Solver, SolverConfig

    config = dict(
        domain=(1.0, 1.0),
        n_grid=n_grid,
        max_particles=20000,
        gravity=(0.0, 0.0),
        jet_speed=0.0,
        tube_max_speed=0.0,
        tube_max_omega=0.0,
        arch="cpu",
    )
    config.update(overrides)
    return Solver(SolverConfig(**config))


@pytest.fixture(scope="module")
def solvers(taichi_cpu):
    return {n: _solver(n) for n in (48, 128)}


def _mass(solver, env: int = 0) -> np.ndarray:
    """(N,) masses of the env's active particles, kg/m (rest area times rest density)."""
    n = int(solver.n_part[env])
    return solver.rho0 * solver.vol.to_numpy()[env, :n].astype(np.float64)


# (n_grid, lo, hi) in m; s = 10.4 mm at n_grid 48, 3.9 mm at n_grid 128
RECTS = [
    (128, (0.2, 0.2), (0.3, 0.3)),  # the 0.1 m square: 25.6 spacings per side
    (48, (0.2, 0.2), (0.3, 0.3)),  # 9.6 spacings per side
    (128, (0.1, 0.05), (0.4234, 0.1117)),  # 82.8 x 15.8 spacings
    (48, (0.0, 0.0), (1.0, 0.037)),  # a full-width layer 3.55 spacings deep
    (128, (0.5, 0.5), (0.56, 0.5018)),  # a layer thinner than one spacing (0.46 s)
    (128, (0.5, 0.5), (0.5012, 0.5025)),  # smaller than one spacing on both sides
]


@pytest.mark.parametrize(("n_grid", "lo", "hi"), RECTS)
def test_block_has_the_rest_density_it_is_given(solvers, n_grid, lo, hi):
    s = solvers[n_grid]
    s.clear(0)
    n = s.add_fluid_rect(lo, hi)
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])  # as the caller gave it, m^2
    assert _mass(s).sum() / area == pytest.approx(RHO, rel=TOL)
    # what P2G deposits on the grid (the mass the dynamics sees): B-spline weights sum to 1
    s.substep()
    grid_mass = s.grid_m.to_numpy()[0].astype(np.float64).sum()
    assert grid_mass / area == pytest.approx(RHO, rel=TOL)
    # and the block covers the rectangle: particles sit at the centres of n_x x n_y cells
    x = s.particles(0)["x"].astype(np.float64)
    counts = [np.unique(np.round(x[:, k], 6)).size for k in range(2)]
    assert counts[0] * counts[1] == n
    for k in range(2):
        h = (hi[k] - lo[k]) / counts[k]
        assert x[:, k].min() == pytest.approx(lo[k] + 0.5 * h, abs=1e-6)
        assert x[:, k].max() == pytest.approx(hi[k] - 0.5 * h, abs=1e-6)


def test_particles_keep_their_mass_when_others_leave(taichi_cpu):
    """Removal through an open side moves the last particles into the holes (compaction);
    their rest areas must move with them."""
    s = _solver(48, boundary={"left": "open", "right": "wall", "bottom": "wall", "top": "wall"})
    n_a = s.add_fluid_rect((0.0, 0.4), (0.0937, 0.5), velocity=(-2.0, 0.0))  # leaves
    n_b = s.add_fluid_rect((0.5, 0.4), (0.6212, 0.5212))  # stays, appended last
    masses = np.unique(np.round(_mass(s), 9))
    assert masses.size == 2  # two lattices of different cells
    m_a = RHO * 0.0937 * 0.1 / n_a
    m_b = RHO * 0.1212 * 0.1212 / n_b
    s.run(0.03)
    left = int(s.n_part[0])
    assert n_b < left < n_a + n_b  # some of block a left through the open side
    m = _mass(s)
    assert np.sum(np.isclose(m, m_b, rtol=1e-5)) == n_b
    assert np.sum(np.isclose(m, m_a, rtol=1e-5)) == left - n_b
