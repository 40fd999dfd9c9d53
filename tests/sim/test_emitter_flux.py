"""The jet emitter delivers the mass flux density * speed * width at any outlet width.

A row of the emitter holds round(width / s) particles; at widths that are not a multiple of
the particle spacing s a particle of the fixed area s^2 would make the flux n s / width of
the asked one (0.89 at 0.035 m and s = 10.4 mm, 1.14 at 0.0365 m). Each emitted particle
carries the area s * width / n instead, and the row spans the outlet exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

RHO = 1000.0  # kg/m^3, the SolverConfig default


@pytest.fixture(scope="module")
def solver(taichi_cpu):
    from pearl_fluid.sim import Solver, SolverConfig

    return Solver(
        SolverConfig(
            domain=(1.0, 1.0),
            n_grid=48,
            max_particles=4000,
            n_envs=3,
            gravity=(0.0, 0.0),
            turbulence_amplitude=0.0,
            arch="cpu",
        )
    )


def test_emitted_mass_is_density_speed_width_time(solver):
    s = solver
    widths = (0.035, 0.0365, 0.05)  # 3.36, 3.50 and 4.80 spacings
    speed = 2.0
    for e, w in enumerate(widths):
        s.add_emitter((0.5, 0.2), (0.0, 1.0), w, speed, env=e)
    n_sub = s.run(0.1)
    T = n_sub * s.dt
    for e, w in enumerate(widths):
        n = int(s.n_part[e])
        mass = s.rho0 * s.vol.to_numpy()[e, :n].astype(np.float64).sum()
        row = RHO * s.spacing * w  # mass of one row, kg/m
        # rows leave each time the jet has advanced one spacing: the last row may be pending
        assert abs(mass - RHO * speed * w * T) <= row * 1.001, (w, mass, RHO * speed * w * T)
        x = s.particles(e)["x"][:, 0]
        h = w / round(w / s.spacing)  # spacing across the jet, m
        assert np.ptp(x) == pytest.approx(w - h, abs=1e-5)  # the row spans the outlet
