"""2D stays bit for bit what it was when the solver became dimension-generic.

The solver runs one code path for 2D and 3D (stages.py); the 2D solver must compute exactly
what the last 2D-only solver (commit b16fa34) computed. Four scenes (tube jet with fixed
and adaptive substeps, fused and one launch per substep; walls, sticky and bouncing sides
with jelly, a spinning ball and a free emitter) run on one CPU thread in a subprocess, and
the SHA-256 of every read-out (particles, balls, tubes, the binned velocity field) must
equal the digest recorded with that commit. A change that alters any 2D
float, however slightly, fails here; if it is meant, record the new digests and say why in
the changelog.
"""

import json
import platform
import subprocess
import sys
import textwrap
from importlib.metadata import version
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# Digests recorded with commit b16fa34 (the last 2D-only solver), Taichi 1.7.4 on x86-64.
RECORDED = {
    "jet_fixed": "a10d023ce080ca99558ad7d74586e820ae74d54ca00ffbfe1f434e2996b7fc71",
    "jet_adaptive": "1cb487affd7fbf5637536c4db87b9aac53f0c101baf5aa74b44d0f7b676dbddb",
    "jet_unfused": "a10d023ce080ca99558ad7d74586e820ae74d54ca00ffbfe1f434e2996b7fc71",
    "boxes": "7abef9420c3fb0d76cc0634abb48241bc27efbf8a5d80e22c2a095a93fed094e",
}

SCRIPT = textwrap.dedent(
    """
    import hashlib, json
    import numpy as np
    from pearl_fluid.sim import Solver, SolverConfig
    from pearl_fluid.sim.runtime import init_taichi

    def digest(s, E):
        h = hashlib.sha256()
        for e in range(E):
            p = s.particles(e)
            for k in sorted(p):
                h.update(np.ascontiguousarray(p[k]).tobytes())
        for rd in (s.balls(), s.tubes()):
            for k in sorted(rd):
                h.update(np.ascontiguousarray(rd[k]).tobytes())
        h.update(np.ascontiguousarray(s.sample_velocity_grids((8, 8))).tobytes())
        return h.hexdigest()

    def scene_jet(time_step, fuse):
        cfg = SolverConfig(n_envs=2, max_particles=3000, time_step=time_step, fuse_substeps=fuse)
        s = Solver(cfg)
        for e, seed in ((0, 5), (1, 11)):
            s.set_params(e, seed=seed, turbulence_amplitude=0.4, jet_speed=3.5)
            s.add_tube(0.45 + 0.05 * e, angle=0.1, env=e)
            s.add_ball((0.5, 0.45), 0.06, 400.0, env=e)
            s.add_fluid_rect((0.1, 0.0), (0.3, 0.2), env=e)
        s.set_params(1, emit_material="jelly", viscosity=0.05)
        rng = np.random.default_rng(3)
        for _ in range(8):
            s.set_tube_control(rng.uniform(-20, 20, (2, 2)))
            s.run(0.02)
        return digest(s, 2)

    def scene_boxes():
        bc = {"left": "wall", "right": "sticky", "bottom": "bounce", "top": "wall"}
        s = Solver(SolverConfig(n_envs=2, max_particles=3000, boundary=bc, ball_in_box=True,
                                domain=(1.0, 0.8), n_grid=40, gravity=(1.0, -9.81)))
        s.add_fluid_rect((0.05, 0.05), (0.4, 0.35), env=0)
        s.add_fluid_rect((0.5, 0.1), (0.8, 0.4), env=0, material="jelly", velocity=(-1.0, 0.5))
        s.add_ball((0.6, 0.6), 0.05, 2000.0, env=0)
        s.set_ball_state(0, (0.6, 0.6), (0.5, -1.0), 0.2, 3.0)
        s.add_fluid_rect((0.2, 0.2), (0.7, 0.5), env=1, material="jelly")
        s.add_ball((0.45, 0.65), 0.07, 500.0, env=1)
        s.add_emitter((0.9, 0.5), (-1.0, 0.2), 0.04, 2.5, env=1)
        for _ in range(10):
            s.run(0.02)
        return digest(s, 2)

    init_taichi(arch="cpu", threads=1)
    print(json.dumps({
        "jet_fixed": scene_jet("fixed", "auto"),
        "jet_adaptive": scene_jet("adaptive", "auto"),
        "jet_unfused": scene_jet("fixed", "off"),
        "boxes": scene_boxes(),
    }))
    """
)


@pytest.mark.skipif(
    (version("taichi"), platform.machine()) != ("1.7.4", "x86_64"),
    reason="the digests are recorded for Taichi 1.7.4 on x86-64 (its LLVM code generation)",
)
def test_2d_results_are_bit_identical_to_the_2d_only_solver():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got == RECORDED
