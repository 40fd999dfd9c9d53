"""The stages of one MLS-MPM substep, as ``ti.func`` methods of the solver's field container.

``Stages`` owns every Taichi field (each with an environment axis) and the bodies of the
substep stages; ``substep_body`` composes them, in order, into one substep, which
``substep_kernel`` launches once per substep and ``run_fused`` loops over in one launch:

1. ``env_begin``   per env: tube kinematics, emitter (OU turbulence, new particles), ball gravity
2. ``clear_grid``  per node
3. ``p2g``         per particle: APIC momentum + stress (MLS-MPM) scattered with quadratic B-splines
4. ``grid_update`` per node: momentum -> velocity, gravity, tube obstacle, walls, ball contacts
5. ``ball_solve``  per env: implicit solve for the ball's new velocity (rigid.py)
6. ``ball_apply``  per node: project the contact nodes onto the ball's new rigid velocity
7. ``ball_move``   per env: Newton-Euler update of the ball, collisions with walls and tube
8. ``g2p``         per particle: gather velocity and C, advect, update J / F, boundaries,
                   non-finite detection, removal through open sides
9. ``compact``     per env: fill the holes of removed particles (the active set stays compact)

One code path for 2D and 3D (``cfg.dim``): vectors and matrices have D components, the grid
has D node axes, the B-spline stencil 3^D nodes and the box 2 D sides, all fixed at compile
time, as in Taichi's mpm88 / mpm3d examples. The tube, emitter and ball (bodies.py) branch on
the dimension with ``ti.static``, so each solver compiles only its own dimension's code; a 2D
solver runs exactly the operations it ran before 3D existed (tests/sim/test_dim_generic.py).

Particles of environment e occupy slots ``0 .. n_part[e] - 1`` of row e; the particle loops run
over ``n_envs * max_e n_part[e]`` indices only. An environment is *live* when it is selected
by the current ``run`` and not flagged; every stage skips the others, so a flagged environment
is frozen in the state that produced the flag.
"""

import taichi as ti

from .bodies import Bodies, nonfinite
from .config import GHOST, SolverConfig
from .layout import (
    BOUNCE,
    FLAG_CFL,
    FLAG_NONFINITE,
    N_PRM,
    N_PRM_3D,
    OPEN,
    P_BULK,
    P_JLAM,
    P_JMU,
    P_VISC,
    SKIN,
    SKIN_3D,
    STICKY,
    WALL,
)
from .materials import WATER, jelly_stress, water_stress
from .rigid import ball_normal


@ti.data_oriented
class Stages(Bodies):
    """Fields and substep stages; the public API is ``Solver`` (solver.py)."""

    def __init__(self, cfg: SolverConfig) -> None:
        self.cfg = cfg
        E, P = cfg.n_envs, cfg.max_particles
        D = self.D = int(cfg.dim)
        self.Q = 3 if D == 2 else 6  # generalized velocity of the ball: (V, omega)
        self.E, self.P = E, P
        self.cells = tuple(int(c) for c in cfg.cells)
        self.N = tuple(c + 2 * GHOST + 1 for c in self.cells)  # nodes per axis, ghosts included
        self.nx, self.ny = self.cells[0], self.cells[1]
        self.NX, self.NY = self.N[0], self.N[1]
        self.domain = tuple(float(d) for d in cfg.domain)
        self.width, self.height = self.domain[0], self.domain[1]
        self.dx = float(cfg.dx)
        self.inv_dx = 1.0 / self.dx
        self.dt = float(cfg.dt)
        self.spacing = float(cfg.spacing)
        self.rho0 = float(cfg.density)  # rest density of water and jelly, kg/m^3
        # The nominal particle: one site of the square lattice of spacing s. A particle's own
        # rest area is `vol[e, i]` and its mass rho0 * vol: a fluid rectangle fits its lattice
        # to the rectangle's sides (solver.add_fluid_rect), so its sites are
        # (L_x / n_x) x (L_y / n_y), and the emitter's rows span the outlet width w, so its
        # particles are s x (w / n_row) (emitter.py). A fixed mass rho0 s^2 would make a block
        # up to s / (2 L) heavier or lighter per side (+3.1 % for 0.1 m at s = 3.9 mm) and the
        # jet's flux a staircase in w. (In 3D: volumes, s^3, and the outlet is a disc.)
        self.p_vol = self.spacing**D  # nominal particle area (2D, per unit depth) / volume, m^D
        self.p_mass = cfg.density * self.p_vol  # nominal particle mass, kg/m (2D) or kg
        self.bc = cfg.boundary_codes()  # (left, right, bottom, top[, front, back])
        self.max_speed = float(cfg.max_speed)
        self.tube_len = float(cfg.tube_length)
        self.tube_wall = float(cfg.tube_wall)
        self.ball_in_box = bool(cfg.ball_in_box)  # open sides are walls for the ball
        # Ball skin: a particle stands for the area spacing^2 around its centre, so centres
        # that touch the ball at R let the fluid overlap it and buoyancy fall short (-16 % at
        # R = 4 dx). Contacts count, and particles are kept, out to R + skin; 0.3 spacing is
        # calibrated on fixed submerged balls (docs/sim.md, "Skin"); the geometric argument
        # alone would say 0.5 spacing, which overshoots by 5-20 %. The coupling's loss is a
        # surface effect, larger on a sphere (surface / volume 3 / R, a disc's 2 / R): with
        # the disc's skin a fixed sphere feels 0.69-0.83 of Archimedes at R = 3-4 dx, so 3D
        # has its own skin, 1.25 spacings, calibrated the same way on fixed spheres
        # (docs/sim_validation.md, F6).
        self.skin = (SKIN if D == 2 else SKIN_3D) * self.spacing
        self.n_prm = N_PRM if D == 2 else N_PRM_3D
        f32, i32 = ti.f32, ti.i32
        vec = ti.Vector.field
        # ---- particles (E, P) ----
        self.x = vec(D, f32, (E, P))  # position, m
        self.v = vec(D, f32, (E, P))  # velocity, m/s
        self.C = ti.Matrix.field(D, D, f32, (E, P))  # APIC affine velocity matrix, 1/s
        self.F = ti.Matrix.field(D, D, f32, (E, P))  # deformation gradient (jelly), -
        self.J = ti.field(f32, (E, P))  # volume ratio, -
        self.vol = ti.field(f32, (E, P))  # rest area (volume), m^D (mass rho0 * vol)
        self.mat = ti.field(i32, (E, P))  # material code
        self.n_part = ti.field(i32, E)  # active particles per env
        self.n_max = ti.field(i32, ())  # max of n_part over live envs (particle loop bound)
        self.n_box = ti.field(i32, ())  # node-square side covering the largest live ball
        self.dead = ti.field(i32, (E, P))  # slots removed in this substep
        self.n_dead = ti.field(i32, E)
        self.dropped = ti.field(i32, E)  # particles not emitted because the pool was full
        # ---- grid (E, *N): node I sits at (I - GHOST) dx ----
        self.grid_v = vec(D, f32, (E, *self.N))  # momentum, then velocity
        self.grid_m = ti.field(f32, (E, *self.N))  # mass, kg/m (2D) or kg
        # ---- per-env parameters and flags ----
        self.prm = ti.field(f32, (E, self.n_prm))
        self.seed = ti.field(ti.u32, E)  # turbulence seed
        self.counter = ti.field(ti.u32, E)  # substeps drawn from the seed so far
        self.flags = ti.field(i32, E)  # FLAG_* bits
        self.live = ti.field(i32, E)  # 1 = advanced by the current run
        # ---- time stepping of the current run (Solver.run) ----
        self.dt_e = ti.field(f32, E)  # substep of env e, s
        self.n_sub = ti.field(i32, E)  # substeps env e takes in this run
        self.sub_i = ti.field(i32, ())  # substeps of this run taken so far
        # ---- ball (angular velocity: a scalar in 2D, a 3-vector in 3D) ----
        W = 1 if D == 2 else 3
        self.ball_on = ti.field(i32, E)
        self.ball_fixed = ti.field(i32, E)
        self.ball_x = vec(D, f32, E)  # centre, m
        self.ball_v = vec(D, f32, E)  # velocity, m/s
        self.ball_w = ti.field(f32, E) if W == 1 else vec(3, f32, E)  # angular velocity, rad/s
        self.ball_r = ti.field(f32, E)  # radius, m
        self.ball_m = ti.field(f32, E)  # mass, kg/m (2D) or kg
        self.ball_A = ti.Matrix.field(self.Q, self.Q, f32, E)  # contact system (rigid.py)
        self.ball_b = vec(self.Q, f32, E)  # contact system right-hand side
        self.ball_xn = vec(D, f32, E)  # centre after this substep, m
        self.ball_vn = vec(D, f32, E)  # velocity after this substep, m/s
        self.ball_wn = ti.field(f32, E) if W == 1 else vec(3, f32, E)  # after this substep
        self.ball_pending = ti.field(i32, E)  # 1 = ball_*n not yet committed
        self.ball_imp = vec(self.Q, f32, E)  # fluid-on-ball impulse this run: momentum, L
        # ---- tube and emitter ----
        self.tube_on = ti.field(i32, E)
        self.tube_ax = vec(D, f32, E)  # unit axis
        self.tube_ctrl = vec(2 * (D - 1), f32, E)  # commanded (m/s^2 ..., rad/s^2 ...)
        self.emit_on = ti.field(i32, E)
        self.emit_pos = vec(D, f32, E)  # outlet centre, m
        self.emit_vel = vec(D, f32, E)  # outlet velocity of the nozzle, m/s
        self.emit_travel = ti.field(f32, E)  # jet advance since the last row, m
        self.ou = vec(D, f32, E)  # turbulence state (speed, direction[s]), -
        if D == 2:
            self.ball_ang = ti.field(f32, E)  # angle, rad
            self.tube_x = ti.field(f32, E)  # base position on the floor, m
            self.tube_vx = ti.field(f32, E)  # m/s
            self.tube_ang = ti.field(f32, E)  # angle from vertical, rad (CCW +)
            self.tube_w = ti.field(f32, E)  # angular velocity, rad/s
            self.emit_ang = ti.field(f32, E)  # jet direction from vertical, rad
        else:
            self.ball_q = vec(4, f32, E)  # orientation, unit quaternion (w, x, y, z)
            self.tube_p = vec(2, f32, E)  # base position (x, z) on the floor, m
            self.tube_pv = vec(2, f32, E)  # its velocity, m/s
            self.tube_t = vec(2, f32, E)  # tilts about z and about x, rad
            self.tube_tw = vec(2, f32, E)  # their rates, rad/s
            self.emit_dir = vec(3, f32, E)  # jet direction (unit)
            self.ball_q.fill((1.0, 0.0, 0.0, 0.0))
        self.vol.fill(self.p_vol)  # every slot starts as a nominal particle
        self.dt_e.fill(self.dt)

    # ------------------------------------------------------------------ helpers
    @ti.func
    def is_live(self, e):
        # selected by the run, not flagged, and not yet through its own substeps
        return self.live[e] == 1 and self.flags[e] == 0 and self.sub_i[None] < self.n_sub[e]

    @ti.func
    def gidx(self, e, I):
        """Grid index (e, I) of node I (array index, D ints) of env e."""
        if ti.static(self.D == 2):
            return ti.Vector([e, I[0], I[1]])
        else:
            return ti.Vector([e, I[0], I[1], I[2]])

    @ti.func
    def node_of(self, G):
        """Node index I (D ints) of a grid index G = (e, I)."""
        if ti.static(self.D == 2):
            return ti.Vector([G[1], G[2]])
        else:
            return ti.Vector([G[1], G[2], G[3]])

    @ti.func
    def walls(self, I, v):
        """Boundary condition of grid node I (array index) on velocity v (m/s)."""
        for side in ti.static(range(2 * self.D)):
            code = ti.static(self.bc[side])
            if ti.static(code != OPEN):
                d = ti.static(side // 2)  # axis 0 = x (left/right), 1 = y (bottom/top), 2 = z
                lower = ti.static(side % 2 == 0)
                n_cells = ti.static(self.cells[d])
                idx = I[d] - GHOST
                hit = idx <= 0 if ti.static(lower) else idx >= n_cells
                if hit:
                    outward = -v[d] if ti.static(lower) else v[d]
                    if ti.static(code == STICKY):
                        v = self.vzero()
                    elif outward > 0:
                        if ti.static(code == WALL):
                            v[d] = 0.0
                        else:  # bounce: reflect the normal component
                            v[d] = -v[d]
        return v

    @ti.kernel
    def _k_set_rest_area(self, e: ti.i32, i0: ti.i32, n: ti.i32, area: ti.f32):
        """Rest area (volume, m^D) of the particles i0 .. i0 + n - 1 of env e (scene building)."""
        for k in range(n):
            self.vol[e, i0 + k] = area

    # ------------------------------------------------------------------ 2-3. P2G
    @ti.func
    def stencil(self, xp):
        """Quadratic B-spline stencil of a particle: base node (array index), fx, weights."""
        Xp = xp * self.inv_dx
        base = ti.cast(ti.floor(Xp - 0.5), ti.i32)
        fx = Xp - ti.cast(base, ti.f32)
        w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
        # Live particles are inside the domain, so the clamp is a no-op there; it guarantees
        # no out-of-grid access whatever a particle does.
        gb = ti.math.clamp(base + GHOST, 0, self.stencil_top())
        return gb, fx, w

    @ti.func
    def stencil_top(self):
        """The largest base node of a 3-node stencil, per axis (array index)."""
        if ti.static(self.D == 2):
            return ti.math.ivec2(self.NX - 3, self.NY - 3)
        else:
            return ti.math.ivec3(self.NX - 3, self.NY - 3, self.N[2] - 3)

    @ti.func
    def p2g(self, e, i):
        xp, vp, Cp = self.x[e, i], self.v[e, i], self.C[e, i]
        gb, fx, w = self.stencil(xp)
        stress = ti.Matrix.zero(ti.f32, self.D, self.D)
        if self.mat[e, i] == WATER:
            stress = water_stress(self.J[e, i], Cp, self.prm[e, P_BULK], self.prm[e, P_VISC])
        else:
            stress = jelly_stress(self.F[e, i], self.prm[e, P_JMU], self.prm[e, P_JLAM])
        vol = self.vol[e, i]
        mass = self.rho0 * vol
        affine = (-self.dt_e[e] * vol * 4.0 * self.inv_dx**2) * stress + mass * Cp
        mom = mass * vp
        for off in ti.static(ti.grouped(ti.ndrange(*((3,) * self.D)))):
            dpos = (ti.cast(off, ti.f32) - fx) * self.dx
            weight = w[off[0]][0]  # the product of the per-axis weights
            for d in ti.static(range(1, self.D)):
                weight *= w[off[d]][d]
            gi = self.gidx(e, gb + off)
            self.grid_v[gi] += weight * (mom + affine @ dpos)
            self.grid_m[gi] += weight * mass

    # ------------------------------------------------------------------ 4-6. grid
    @ti.func
    def node_pos(self, I):
        p = self.vzero()
        for d in ti.static(range(self.D)):
            p[d] = (I[d] - GHOST) * self.dx
        return p

    @ti.func
    def grid_update(self, e, I):
        gi = self.gidx(e, I)
        m = self.grid_m[gi]
        if m > 0:
            v = self.grid_v[gi] / m + self.dt_e[e] * self.gravity(e)
            p = self.node_pos(I)
            if self.near_tube(e, p):
                sd, n = self.tube_sdf(e, p)
                if sd < 0:
                    ut = self.tube_velocity(e, p)
                    vn = (v - ut).dot(n)
                    if vn < 0:
                        v -= vn * n
            v = self.walls(I, v)
            self.grid_v[gi] = v
            hit, r, n = self.ball_contact(e, p, v)
            if hit:
                self.ball_gather(e, m, r, n, v)

    # ------------------------------------------------------------------ 8. G2P
    @ti.func
    def g2p(self, e, i):
        dt = self.dt_e[e]
        xp = self.x[e, i]
        gb, fx, w = self.stencil(xp)
        new_v = self.vzero()
        new_C = ti.Matrix.zero(ti.f32, self.D, self.D)
        for off in ti.static(ti.grouped(ti.ndrange(*((3,) * self.D)))):
            dpos = (ti.cast(off, ti.f32) - fx) * self.dx
            weight = w[off[0]][0]  # the product of the per-axis weights
            for d in ti.static(range(1, self.D)):
                weight *= w[off[d]][d]
            gv = self.grid_v[self.gidx(e, gb + off)]
            new_v += weight * gv
            new_C += (4.0 * self.inv_dx**2 * weight) * gv.outer_product(dpos)
        xn = xp + dt * new_v
        Jn = 1.0
        if self.mat[e, i] == WATER:
            Jn = ti.min(self.J[e, i] * (1.0 + dt * new_C.trace()), 1.0)  # no tension
        else:
            Fn = (ti.Matrix.identity(ti.f32, self.D) + dt * new_C) @ self.F[e, i]
            self.F[e, i] = Fn
            Jn = Fn.determinant()
        # Obstacles: a particle that ended inside the tube or the ball goes to its surface
        # (a position fix only; the grid projection already handled the momentum).
        if self.near_tube(e, xn):
            sd, n = self.tube_sdf(e, xn)
            if sd < 0:
                xn -= sd * n
        if self.ball_on[e]:
            r = xn - self.ball_xn[e]  # the ball's position at the end of this substep
            Rs = self.ball_r[e] + self.skin
            if r.dot(r) < Rs * Rs:
                xn = self.ball_xn[e] + (self.ball_r[e] + self.skin) * ball_normal(r)
        # Box sides: open -> remove; others -> keep inside (bounce also reflects).
        gone = 0
        for side in ti.static(range(2 * self.D)):
            code = ti.static(self.bc[side])
            d = ti.static(side // 2)
            lower = ti.static(side % 2 == 0)
            hi = ti.static(self.domain[d])
            out = xn[d] < 0.0 if ti.static(lower) else xn[d] > hi
            if out:
                if ti.static(code == OPEN):
                    gone = 1
                else:
                    xn[d] = 0.0 if ti.static(lower) else hi
                    if ti.static(code == BOUNCE):
                        new_v[d] = -new_v[d]
        # inf or NaN in any term makes the sum inf or NaN: one bit test instead of 2 D + 1
        acc = xn[0]
        for d in ti.static(range(1, self.D)):
            acc += xn[d]
        for d in ti.static(range(self.D)):
            acc += new_v[d]
        if nonfinite(acc + Jn):
            self.flags[e] |= FLAG_NONFINITE
        elif ti.abs(new_v).max() * dt > self.dx:
            self.flags[e] |= FLAG_CFL
        self.x[e, i], self.v[e, i], self.C[e, i], self.J[e, i] = xn, new_v, new_C, Jn
        if gone:
            self.dead[e, ti.atomic_add(self.n_dead[e], 1)] = i

    # ------------------------------------------------------------------ 9. compaction
    @ti.func
    def move_particle(self, e, src, dst):
        self.x[e, dst] = self.x[e, src]
        self.v[e, dst] = self.v[e, src]
        self.C[e, dst] = self.C[e, src]
        self.F[e, dst] = self.F[e, src]
        self.J[e, dst] = self.J[e, src]
        self.vol[e, dst] = self.vol[e, src]
        self.mat[e, dst] = self.mat[e, src]

    @ti.func
    def compact(self, e):
        """Remove this substep's dead slots by moving the last particles into them.

        The dead list is sorted (descending) first, so the result does not depend on the
        order in which threads appended to it: removal is deterministic.
        """
        nd = self.n_dead[e]
        for a in range(1, nd):
            key = self.dead[e, a]
            b = a - 1
            # (Taichi's `and` does not short-circuit: test b >= 0 before reading dead[e, b].)
            while b >= 0:
                if self.dead[e, b] >= key:
                    break
                self.dead[e, b + 1] = self.dead[e, b]
                b -= 1
            self.dead[e, b + 1] = key
        n = self.n_part[e]
        for a in range(nd):
            d = self.dead[e, a]
            if d != n - 1:
                self.move_particle(e, n - 1, d)
            n -= 1
        self.n_part[e] = n
        self.n_dead[e] = 0

    # ------------------------------------------------------------------ the substep
    @ti.func
    def substep_body(self, serial: ti.template()):
        """One MLS-MPM substep of every live environment (stages of the module doc).

        Stages that touch one environment only (compaction, emitter, ball update) ride on the
        first grid node / ball node of that environment, so a substep is five loops, like
        mpm88's four. ``serial=False`` (``substep_kernel``): each is one flat parallel loop
        over all envs. ``serial=True`` (``run_fused``, one CPU thread): each is a loop over
        the live envs with a loop over that env's nodes or particles inside, which skips
        frozen envs whole and needs no index arithmetic per item.
        """
        self.n_max[None] = 0
        self.n_box[None] = 0
        if ti.static(serial):
            for e in range(self.E):
                if self.is_live(e):
                    self.begin_env(e)
                    for I in ti.grouped(ti.ndrange(*self.N)):
                        self.grid_v[self.gidx(e, I)] = self.vzero()
                        self.grid_m[self.gidx(e, I)] = 0.0
                    for i in range(self.n_part[e]):
                        self.p2g(e, i)
                    for I in ti.grouped(ti.ndrange(*self.N)):
                        self.grid_update(e, I)
                    if self.ball_on[e]:
                        q = self.ball_solve(e)
                        nb = self.n_box[None]
                        for A in ti.grouped(ti.ndrange(*((nb,) * self.D))):
                            self.ball_node(e, A, nb, q)
                        self.ball_move(e, q)
                    for i in range(self.n_part[e]):
                        self.g2p(e, i)
        else:
            for G in ti.grouped(self.grid_m):  # 1-2: per-env begin (on node 0) + clear grid
                e = G[0]
                if self.is_live(e):
                    if self.node_of(G).sum() == 0:
                        self.begin_env(e)
                    self.grid_v[G] = self.vzero()
                    self.grid_m[G] = 0.0
            for k in range(self.E * self.n_max[None]):  # 3: P2G
                e, i = k // self.n_max[None], k % self.n_max[None]
                if self.is_live(e) and i < self.n_part[e]:
                    self.p2g(e, i)
            for G in ti.grouped(self.grid_m):  # 4: grid update, contact sums
                if self.is_live(G[0]):
                    self.grid_update(G[0], self.node_of(G))
            nb = self.n_box[None]
            for k in range(self.E * nb**self.D):  # 5-7: ball solve, apply, move
                # only the nodes of the square (cube) around each ball, each visited once
                e = k // nb**self.D
                A = self.box_offset(k, nb)
                if self.is_live(e) and self.ball_on[e]:
                    q = self.ball_solve(e)  # tiny solve, repeated per node: no extra pass
                    self.ball_node(e, A, nb, q)
                    if A.sum() == 0:
                        self.ball_move(e, q)
            for k in range(self.E * self.n_max[None]):  # 8: G2P
                e, i = k // self.n_max[None], k % self.n_max[None]
                if self.is_live(e) and i < self.n_part[e]:
                    self.g2p(e, i)
        self.sub_i[None] += 1

    @ti.func
    def begin_env(self, e):
        """Stage 1 of env e: last substep's removals and ball update, then ``env_begin``."""
        self.compact(e)
        self.commit_ball(e)
        self.env_begin(e)

    @ti.func
    def box_offset(self, k, nb):
        """Offset (D ints) of flat index k in the nb^D box of one env (last axis fastest)."""
        A = ti.Vector.zero(ti.i32, self.D)
        r = k
        for dd in ti.static(range(self.D)):
            d = ti.static(self.D - 1 - dd)
            A[d] = r % nb
            r = r // nb
        return A

    @ti.func
    def ball_node(self, e, A, nb, q):
        """Stage 6 at offset A of the nb^D box of nodes around env e's ball."""
        c = ti.cast(ti.floor(self.ball_x[e] * self.inv_dx), ti.i32) + GHOST - nb // 2
        I = c + A
        inside = True
        for d in ti.static(range(self.D)):
            if not (0 <= I[d] < self.N[d]):
                inside = False
        if inside:
            self.ball_apply(e, I, q)

    @ti.kernel
    def substep_kernel(self):
        """One substep, its five loops parallel (CUDA, several CPU threads)."""
        self.substep_body(False)

    @ti.func
    def plan(self, n_sub: ti.template(), dt: ti.template()):
        """The run's substep count and substep of every env; the run starts at substep 0."""
        for e in range(self.E):
            self.n_sub[e] = n_sub[e]
            self.dt_e[e] = dt[e]
        self.sub_i[None] = 0

    @ti.kernel
    def run_fused(
        self,
        n: ti.i32,
        n_sub: ti.types.ndarray(ti.i32, ndim=1),
        dt: ti.types.ndarray(ti.f32, ndim=1),
    ):
        """``n`` substeps in one launch, each stage a plain loop (one CPU thread).

        On one thread the parallel loops of ``substep_kernel`` buy nothing and cost a task
        dispatch each, and their atomic adds stay atomic; inside one serial loop Taichi
        demotes them to plain adds and the launch is paid once per run. ``n_sub`` and ``dt``
        are the run's plan (``plan``), ``n`` its largest count.
        """
        self.plan(n_sub, dt)
        ti.loop_config(serialize=True)
        for _ in range(n):
            self.substep_body(True)

    @ti.kernel
    def finish_kernel(self):
        """After a run: remove the last substep's dead particles, commit the ball update."""
        for e in range(self.E):
            if self.live[e] == 1:
                self.compact(e)
                self.commit_ball(e)
