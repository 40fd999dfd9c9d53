"""Benchmark: the full solver against a minimal mpm88-style reference, in the same process.

For each batch size (default 1, 8, 64 environments) the full ``Solver`` runs the default
BallLift scene (tube with turbulent jet, free two-way coupled ball, open sides, random tube
accelerations each 0.04 s control step) from a warmed-up state; then a minimal water-only
MLS-MPM kernel written here (mpm88: clear grid, P2G, grid update with walls, G2P, all in one
kernel per substep) runs the same number of environments, the same number of particles per
environment (the solver's measured mean) and the same grid. Both are timed over the same
number of substeps after a compile/warm-up run.

Printed per batch size: particles per env, particle-substeps per second of each, their ratio,
and the solver's env-steps per second (control steps of 0.04 s simulated, times envs).

With ``--dim 3`` the scene is the 3D box (open sides, bouncing top, the tube's disc jet under
a sphere) and the yardstick is a batched mpm3d-style kernel (Taichi's mpm3d example: one
dimension-generic MLS-MPM water substep with ``ti.grouped`` stencils), again with the solver's
particle count, grid and substeps.

Absolute numbers depend on the machine and its load (the 2-core CI box is shared); the ratio
is measured in the same process, back to back, and is the figure that survives load.

Usage:
    python experiments/bench_solver.py            # 1, 8, 64 envs
    python experiments/bench_solver.py --quick    # short run
    python experiments/bench_solver.py --arch cuda --envs 64 1024 --n-grid 96
    python experiments/bench_solver.py --dim 3 --envs 1 4   # 3D, n_grid 24 by default
"""

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import taichi as ti

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pearl_fluid.sim import Solver, SolverConfig, init_taichi

CONTROL_DT = 0.04  # s, one BallLift control step


@ti.data_oriented
class Mpm88Reference:
    """mpm88 (Taichi's 88-line MLS-MPM water) with an environment axis: the yardstick.

    Args:
        n_envs: environments.
        n_particles: particles per environment (all active).
        grid: (NX, NY) nodes per environment.
        dx: cell size in m.
        dt: substep in s.
        bulk: bulk modulus in Pa (water EOS of mpm88, p = K (1/J - 1)).
        density: kg/m^3.
    """

    def __init__(self, n_envs, n_particles, grid, dx, dt, bulk=2.25e5, density=1000.0):
        self.E, self.N = n_envs, n_particles
        self.NX, self.NY = grid
        self.dx, self.inv_dx, self.dt = dx, 1.0 / dx, dt
        self.p_vol = (dx * 0.5) ** 2
        self.p_mass = density * self.p_vol
        self.bulk = bulk
        self.x = ti.Vector.field(2, ti.f32, (n_envs, n_particles))
        self.v = ti.Vector.field(2, ti.f32, (n_envs, n_particles))
        self.C = ti.Matrix.field(2, 2, ti.f32, (n_envs, n_particles))
        self.J = ti.field(ti.f32, (n_envs, n_particles))
        self.grid_v = ti.Vector.field(2, ti.f32, (n_envs, self.NX, self.NY))
        self.grid_m = ti.field(ti.f32, (n_envs, self.NX, self.NY))

    @ti.kernel
    def init(self):
        for e, p in self.x:
            self.x[e, p] = [
                (0.2 + 0.6 * ti.random()) * self.NX * self.dx,
                (0.1 + 0.6 * ti.random()) * self.NY * self.dx,
            ]
            self.v[e, p] = [0.0, -1.0]
            self.J[e, p] = 1.0

    @ti.kernel
    def substep(self):
        for e, i, j in self.grid_m:
            self.grid_v[e, i, j] = [0.0, 0.0]
            self.grid_m[e, i, j] = 0.0
        for e, p in self.x:
            Xp = self.x[e, p] * self.inv_dx
            base = int(Xp - 0.5)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1) ** 2, 0.5 * (fx - 0.5) ** 2]
            stress = -self.dt * 4 * self.bulk * self.p_vol * (self.J[e, p] - 1) * self.inv_dx**2
            affine = ti.Matrix([[stress, 0], [0, stress]]) + self.p_mass * self.C[e, p]
            for i, j in ti.static(ti.ndrange(3, 3)):
                offset = ti.Vector([i, j])
                dpos = (offset - fx) * self.dx
                weight = w[i].x * w[j].y
                self.grid_v[e, base + offset] += weight * (
                    self.p_mass * self.v[e, p] + affine @ dpos
                )
                self.grid_m[e, base + offset] += weight * self.p_mass
        for e, i, j in self.grid_m:
            if self.grid_m[e, i, j] > 0:
                self.grid_v[e, i, j] /= self.grid_m[e, i, j]
            self.grid_v[e, i, j].y -= self.dt * 9.81
            if i < 3 and self.grid_v[e, i, j].x < 0:
                self.grid_v[e, i, j].x = 0
            if i > self.NX - 3 and self.grid_v[e, i, j].x > 0:
                self.grid_v[e, i, j].x = 0
            if j < 3 and self.grid_v[e, i, j].y < 0:
                self.grid_v[e, i, j].y = 0
            if j > self.NY - 3 and self.grid_v[e, i, j].y > 0:
                self.grid_v[e, i, j].y = 0
        for e, p in self.x:
            Xp = self.x[e, p] * self.inv_dx
            base = int(Xp - 0.5)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector.zero(ti.f32, 2)
            new_C = ti.Matrix.zero(ti.f32, 2, 2)
            for i, j in ti.static(ti.ndrange(3, 3)):
                offset = ti.Vector([i, j])
                dpos = (offset - fx) * self.dx
                weight = w[i].x * w[j].y
                g_v = self.grid_v[e, base + offset]
                new_v += weight * g_v
                new_C += 4 * weight * g_v.outer_product(dpos) * self.inv_dx**2
            self.v[e, p] = new_v
            self.x[e, p] += self.dt * self.v[e, p]
            self.J[e, p] *= 1 + self.dt * new_C.trace()
            self.C[e, p] = new_C


@ti.data_oriented
class Mpm3dReference:
    """Taichi's mpm3d (dimension-generic MLS-MPM water) with an environment axis: the 3D
    yardstick. Same arguments as ``Mpm88Reference``, ``grid`` with three node counts."""

    def __init__(self, n_envs, n_particles, grid, dx, dt, bulk=2.25e5, density=1000.0):
        self.E, self.N, self.grid = n_envs, n_particles, tuple(grid)
        self.dx, self.inv_dx, self.dt = dx, 1.0 / dx, dt
        self.p_vol = (dx * 0.5) ** 3
        self.p_mass = density * self.p_vol
        self.bulk = bulk
        self.x = ti.Vector.field(3, ti.f32, (n_envs, n_particles))
        self.v = ti.Vector.field(3, ti.f32, (n_envs, n_particles))
        self.C = ti.Matrix.field(3, 3, ti.f32, (n_envs, n_particles))
        self.J = ti.field(ti.f32, (n_envs, n_particles))
        self.grid_v = ti.Vector.field(3, ti.f32, (n_envs, *self.grid))
        self.grid_m = ti.field(ti.f32, (n_envs, *self.grid))

    @ti.kernel
    def init(self):
        for e, p in self.x:
            for d in ti.static(range(3)):
                self.x[e, p][d] = (0.2 + 0.6 * ti.random()) * self.grid[d] * self.dx
            self.v[e, p] = [0.0, -1.0, 0.0]
            self.J[e, p] = 1.0

    @ti.kernel
    def substep(self):
        for I in ti.grouped(self.grid_m):
            self.grid_v[I] = ti.Vector.zero(ti.f32, 3)
            self.grid_m[I] = 0.0
        for e, p in self.x:
            Xp = self.x[e, p] * self.inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1) ** 2, 0.5 * (fx - 0.5) ** 2]
            stress = -self.dt * 4 * self.bulk * self.p_vol * (self.J[e, p] - 1) * self.inv_dx**2
            affine = ti.Matrix.identity(ti.f32, 3) * stress + self.p_mass * self.C[e, p]
            for offset in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                dpos = (offset - fx) * self.dx
                weight = w[offset[0]][0] * w[offset[1]][1] * w[offset[2]][2]
                b = base + offset
                mom = weight * (self.p_mass * self.v[e, p] + affine @ dpos)
                self.grid_v[e, b[0], b[1], b[2]] += mom
                self.grid_m[e, b[0], b[1], b[2]] += weight * self.p_mass
        for I in ti.grouped(self.grid_m):
            if self.grid_m[I] > 0:
                self.grid_v[I] /= self.grid_m[I]
            self.grid_v[I][1] -= self.dt * 9.81
            for d in ti.static(range(3)):
                if I[d + 1] < 3 and self.grid_v[I][d] < 0:
                    self.grid_v[I][d] = 0
                if I[d + 1] > self.grid[d] - 3 and self.grid_v[I][d] > 0:
                    self.grid_v[I][d] = 0
        for e, p in self.x:
            Xp = self.x[e, p] * self.inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector.zero(ti.f32, 3)
            new_C = ti.Matrix.zero(ti.f32, 3, 3)
            for offset in ti.static(ti.grouped(ti.ndrange(3, 3, 3))):
                dpos = (offset - fx) * self.dx
                weight = w[offset[0]][0] * w[offset[1]][1] * w[offset[2]][2]
                b = base + offset
                g_v = self.grid_v[e, b[0], b[1], b[2]]
                new_v += weight * g_v
                new_C += 4 * weight * g_v.outer_product(dpos) * self.inv_dx**2
            self.v[e, p] = new_v
            self.x[e, p] += self.dt * self.v[e, p]
            self.J[e, p] *= 1 + self.dt * new_C.trace()
            self.C[e, p] = new_C


BOX_3D = {"left": "wall", "right": "wall", "bottom": "wall", "top": "bounce"}
BOX_3D.update(front="wall", back="wall")


def make_scene_3d(n_envs: int, n_grid: int, seed: int = 0):
    """The 3D scene in every env: a closed box with a 0.12 m pool, the upright tube's jet in
    the middle and a sphere above it. (In the open BallLift box a 24-cell grid holds only a
    few hundred jet particles, too few to time the particle stages.)"""
    cfg = SolverConfig(
        dim=3,
        domain=(1.0, 1.0, 1.0),
        n_grid=n_grid,
        n_envs=n_envs,
        seed=seed,
        max_particles=60000,
        boundary=BOX_3D,
    )
    s = Solver(cfg)
    for e in range(n_envs):
        s.set_params(e, outlet_width=0.06)
        s.add_fluid_box((0.0, 0.0, 0.0), (1.0, 0.12, 1.0), env=e)
        s.add_tube((0.5, 0.5), env=e)
        s.add_ball((0.5, 0.55, 0.5), 0.06, 300.0, env=e)
    return s


def make_scene(n_envs: int, n_grid: int, seed: int = 0):
    """The default BallLift scene in every env: tube in the middle, ball above the jet."""
    cfg = SolverConfig(n_envs=n_envs, n_grid=n_grid, seed=seed)
    s = Solver(cfg)
    W, H = cfg.domain
    for e in range(n_envs):
        s.add_tube(0.5 * W, env=e)
        s.add_ball((0.5 * W, 0.55 * H), 0.06, 300.0, env=e)
    return s


def bench_pair(n_envs: int, warm_steps: int, steps: int, n_grid: int, seed: int = 0, dim: int = 2):
    """Solver and reference, interleaved step by step so that machine load hits both alike.

    Returns:
        dict with the mean particles per env, substeps per control step, and the median
        solver / reference particle-substeps per second and solver seconds per control step.
    """
    s = (make_scene_3d if dim == 3 else make_scene)(n_envs, n_grid, seed)
    cfg = s.cfg
    rng = np.random.default_rng(seed)
    lim = np.repeat([cfg.tube_max_accel, cfg.tube_max_alpha], dim - 1)

    def control():
        s.set_tube_control(rng.uniform(-1, 1, (n_envs, 2 * (dim - 1))) * lim)

    counts = []
    for _ in range(warm_steps):  # compile + fill the domain with the jet
        control()
        s.run(CONTROL_DT)
        counts.append(s.particle_counts().mean())
    n_ref = max(1, round(float(np.mean(counts[len(counts) // 2 :]))))
    if dim == 3:
        ref = Mpm3dReference(n_envs, n_ref, s.N, s.dx, s.dt)
    else:
        ref = Mpm88Reference(n_envs, n_ref, (s.NX, s.NY), s.dx, s.dt)
    ref.init()
    for _ in range(20):  # compile and warm up
        ref.substep()
    ti.sync()
    sol_rate, ref_rate, sol_wall, n_mean = [], [], [], []
    for _ in range(steps):
        control()
        c0 = s.particle_counts()
        t0 = time.perf_counter()
        n = s.run(CONTROL_DT)
        ti.sync()
        t1 = time.perf_counter()
        c1 = s.particle_counts()
        for _ in range(n):
            ref.substep()
        ti.sync()
        t2 = time.perf_counter()
        sol_rate.append(0.5 * (c0.sum() + c1.sum()) * n / (t1 - t0))
        ref_rate.append(n_envs * n_ref * n / (t2 - t1))
        sol_wall.append(t1 - t0)
        n_mean.append(c1.mean())
    if s.nonfinite().any():
        print(f"warning: {int(s.nonfinite().sum())} env(s) flagged during the benchmark")
    return {
        "solver": s,
        "particles": float(np.mean(n_mean)),
        "ref_particles": n_ref,
        "substeps": n,
        "solver_rate": float(np.median(sol_rate)),
        "ref_rate": float(np.median(ref_rate)),
        "ratio": float(np.median(np.array(sol_rate) / np.array(ref_rate))),
        "step_wall": float(np.median(sol_wall)),
    }


def plot(rows, args) -> None:
    """Bar chart of particle-substeps/s, solver vs reference, per batch size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = [str(E) for E, _ in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.bar(x - 0.2, [r["solver_rate"] / 1e6 for _, r in rows], 0.4, label="full solver")
    ref_name = "mpm3d" if args.dim == 3 else "mpm88"
    ax.bar(x + 0.2, [r["ref_rate"] / 1e6 for _, r in rows], 0.4, label=f"{ref_name} reference")
    for k, (_, r) in enumerate(rows):
        ax.text(
            k,
            0.02 + max(r["solver_rate"], r["ref_rate"]) / 1e6,
            f"x{r['ratio']:.2f}",
            ha="center",
            fontsize=8,
        )
    ax.set_xticks(x, envs)
    ax.set_xlabel("environments in the batch")
    ax.set_ylabel("M particle-substeps / s")
    ax.set_title(f"BallLift scene, arch={args.arch}, threads={args.threads or 'all'}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.plot.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.plot)
    print(f"wrote {args.plot}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 8, 64])
    ap.add_argument("--quick", action="store_true", help="short run (fewer steps, 1 and 8 envs)")
    ap.add_argument("--arch", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--threads", type=int, default=0, help="CPU threads (0 = all cores)")
    ap.add_argument("--dim", type=int, choices=[2, 3], default=2)
    ap.add_argument("--n-grid", type=int, default=None, help="default 48 in 2D, 24 in 3D")
    ap.add_argument("--warm", type=int, default=25, help="warm-up control steps (1 s)")
    ap.add_argument("--steps", type=int, default=25, help="timed control steps")
    ap.add_argument("--plot", type=Path, default=None, help="write a PNG bar chart here")
    args = ap.parse_args(argv)
    if args.quick:
        args.envs = [e for e in args.envs if e <= 8] or [1]
        args.warm, args.steps = 10, 5
    if args.n_grid is None:
        args.n_grid = SolverConfig.n_grid if args.dim == 2 else 24
    init_taichi("cuda" if args.arch == "cuda" else "cpu", threads=max(args.threads, 0))
    rows = []
    for E in args.envs:
        r = bench_pair(E, args.warm, args.steps, args.n_grid, dim=args.dim)
        rows.append((E, r))
    s = rows[-1][1]["solver"]
    print(
        f"\narch={args.arch}, threads={args.threads or 'all'}, dt={s.dt:.3e} s, "
        f"{rows[-1][1]['substeps']} substeps per 0.04 s control step, grid "
        f"{'x'.join(map(str, s.cells))} cells ({'x'.join(map(str, s.N))} nodes with ghosts); "
        f"medians over {args.steps} interleaved steps"
    )
    name = "mpm3d" if args.dim == 3 else "mpm88"
    print(
        f"| envs | particles/env | solver p-substeps/s | {name} ref p-substeps/s | ratio "
        "| env-steps/s | ms per control step (all envs) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for E, r in rows:
        print(
            f"| {E} | {r['particles']:.0f} | {r['solver_rate'] / 1e6:.2f} M "
            f"| {r['ref_rate'] / 1e6:.2f} M | {r['ratio']:.2f} | {E / r['step_wall']:.1f} "
            f"| {1000 * r['step_wall']:.1f} |"
        )
    if args.plot is not None:
        plot(rows, args)
    if not all(math.isfinite(r["ratio"]) for _, r in rows):
        raise SystemExit("benchmark produced a non-finite ratio")


if __name__ == "__main__":
    main()
