"""The stages of one MLS-MPM substep, as ``ti.func`` methods of the solver's field container.

``Stages`` owns every Taichi field (each with an environment axis) and the bodies of the
substep stages; ``substep_body`` composes them, in order, into one substep, which
``substep_kernel`` launches once per substep and ``run_fused`` loops over in one launch:

1. ``env_begin``   per env: tube kinematics, emitter (OU turbulence, new particles), ball gravity
2. ``clear_grid``  per node
3. ``p2g``         per particle: APIC momentum + stress (MLS-MPM) scattered with quadratic B-splines
4. ``grid_update`` per node: momentum -> velocity, gravity, tube obstacle, walls, ball contacts
5. ``ball_solve``  per env: implicit 3x3 solve for the ball's new velocity (rigid.py)
6. ``ball_apply``  per node: project the contact nodes onto the ball's new rigid velocity
7. ``ball_move``   per env: Newton-Euler update of the ball, collisions with walls and tube
8. ``g2p``         per particle: gather velocity and C, advect, update J / F, boundaries,
                   non-finite detection, removal through open sides
9. ``compact``     per env: fill the holes of removed particles (the active set stays compact)

Particles of environment e occupy slots ``0 .. n_part[e] - 1`` of row e; the particle loops run
over ``n_envs * max_e n_part[e]`` indices only. An environment is *live* when it is selected
by the current ``run`` and not flagged; every stage skips the others, so a flagged environment
is frozen in the state that produced the flag.
"""

import taichi as ti

from .config import GHOST, SolverConfig
from .emitter import axis, normal_pair, ou_step
from .materials import WATER, jelly_stress, water_stress
from .rigid import ball_normal, box_sdf, contact_projector, rigid_jacobian

vec2 = ti.math.vec2
mat2 = ti.math.mat2

# Columns of the per-environment parameter table ``prm`` (float32, SI units).
P_GX, P_GY = 0, 1  # gravity, m/s^2
P_BULK = 2  # water bulk modulus K = rho0 c^2, Pa
P_VISC = 3  # water dynamic viscosity, Pa*s
P_JMU, P_JLAM = 4, 5  # jelly Lame parameters, Pa
P_EMIT_MAT = 6  # material code of emitted particles
P_JET = 7  # jet speed, m/s
P_OUTLET = 8  # outlet width, m
P_TURB_A, P_TURB_T = 9, 10  # turbulence amplitude (-), time scale (s)
P_BETA = 11  # tangential coupling (-)
P_TACC, P_TALPHA = 12, 13  # tube acceleration limits, m/s^2 and rad/s^2
P_TSPEED, P_TOMEGA = 14, 15  # tube velocity limits, m/s and rad/s
P_TXMIN, P_TXMAX = 16, 17  # tube position limits, m
P_TANG = 18  # tube angle limit, rad
P_BFLOOR = 19  # height of the net that catches the ball (water passes), m; 0 = none
N_PRM = 20

# Fault flags of an environment.
FLAG_NONFINITE = 1  # a particle or the ball left the finite numbers
FLAG_CFL = 2  # a particle moved more than one cell in one substep (the state is not trustworthy)

OPEN, WALL, STICKY, BOUNCE = 0, 1, 2, 3
SKIN = 0.3  # ball skin in particle spacings (see Stages.__init__)


@ti.func
def _nonfinite(a: ti.f32) -> ti.i32:
    # Exponent bits all set = inf or NaN; a bit test survives fast-math (comparisons may not).
    return ti.cast((ti.bit_cast(a, ti.u32) & ti.u32(0x7F800000)) == ti.u32(0x7F800000), ti.i32)


@ti.data_oriented
class Stages:
    """Fields and substep stages; the public API is ``Solver`` (solver.py)."""

    def __init__(self, cfg: SolverConfig) -> None:
        self.cfg = cfg
        E, P = cfg.n_envs, cfg.max_particles
        self.E, self.P = E, P
        self.nx, self.ny = cfg.cells
        self.NX, self.NY = self.nx + 2 * GHOST + 1, self.ny + 2 * GHOST + 1
        self.width, self.height = float(cfg.domain[0]), float(cfg.domain[1])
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
        # jet's flux a staircase in w.
        self.p_vol = self.spacing**2  # nominal particle area at rest, m^2 (per unit depth)
        self.p_mass = cfg.density * self.p_vol  # nominal particle mass, kg/m
        self.bc = cfg.boundary_codes()  # (left, right, bottom, top)
        self.max_speed = float(cfg.max_speed)
        self.tube_len = float(cfg.tube_length)
        self.tube_wall = float(cfg.tube_wall)
        self.ball_in_box = bool(cfg.ball_in_box)  # open sides are walls for the ball
        # Ball skin: a particle stands for the area spacing^2 around its centre, so centres
        # that touch the ball at R let the fluid overlap it and buoyancy fall short (-16 % at
        # R = 4 dx). Contacts count, and particles are kept, out to R + skin; 0.3 spacing is
        # calibrated on fixed submerged balls (docs/sim.md, "Skin"); the geometric argument
        # alone would say 0.5 spacing, which overshoots by 5-20 %.
        self.skin = SKIN * self.spacing
        f32, i32 = ti.f32, ti.i32
        # ---- particles (E, P) ----
        self.x = ti.Vector.field(2, f32, (E, P))  # position, m
        self.v = ti.Vector.field(2, f32, (E, P))  # velocity, m/s
        self.C = ti.Matrix.field(2, 2, f32, (E, P))  # APIC affine velocity matrix, 1/s
        self.F = ti.Matrix.field(2, 2, f32, (E, P))  # deformation gradient (jelly), -
        self.J = ti.field(f32, (E, P))  # volume ratio, -
        self.vol = ti.field(f32, (E, P))  # rest area, m^2 (mass rho0 * vol, kg/m)
        self.mat = ti.field(i32, (E, P))  # material code
        self.n_part = ti.field(i32, E)  # active particles per env
        self.n_max = ti.field(i32, ())  # max of n_part over live envs (particle loop bound)
        self.n_box = ti.field(i32, ())  # node-square side covering the largest live ball
        self.dead = ti.field(i32, (E, P))  # slots removed in this substep
        self.n_dead = ti.field(i32, E)
        self.dropped = ti.field(i32, E)  # particles not emitted because the pool was full
        # ---- grid (E, NX, NY): node (i, j) sits at ((i - GHOST) dx, (j - GHOST) dx) ----
        self.grid_v = ti.Vector.field(2, f32, (E, self.NX, self.NY))  # momentum, then velocity
        self.grid_m = ti.field(f32, (E, self.NX, self.NY))  # mass, kg/m
        # ---- per-env parameters and flags ----
        self.prm = ti.field(f32, (E, N_PRM))
        self.seed = ti.field(ti.u32, E)  # turbulence seed
        self.counter = ti.field(ti.u32, E)  # substeps drawn from the seed so far
        self.flags = ti.field(i32, E)  # FLAG_* bits
        self.live = ti.field(i32, E)  # 1 = advanced by the current run
        # ---- time stepping of the current run (Solver.run) ----
        self.dt_e = ti.field(f32, E)  # substep of env e, s
        self.n_sub = ti.field(i32, E)  # substeps env e takes in this run
        self.sub_i = ti.field(i32, ())  # substeps of this run taken so far
        # ---- ball ----
        self.ball_on = ti.field(i32, E)
        self.ball_fixed = ti.field(i32, E)
        self.ball_x = ti.Vector.field(2, f32, E)  # centre, m
        self.ball_v = ti.Vector.field(2, f32, E)  # velocity, m/s
        self.ball_ang = ti.field(f32, E)  # angle, rad
        self.ball_w = ti.field(f32, E)  # angular velocity, rad/s
        self.ball_r = ti.field(f32, E)  # radius, m
        self.ball_m = ti.field(f32, E)  # mass, kg/m
        self.ball_A = ti.Matrix.field(3, 3, f32, E)  # contact system matrix (rigid.py)
        self.ball_b = ti.Vector.field(3, f32, E)  # contact system right-hand side
        self.ball_xn = ti.Vector.field(2, f32, E)  # centre after this substep, m
        self.ball_vn = ti.Vector.field(2, f32, E)  # velocity after this substep, m/s
        self.ball_wn = ti.field(f32, E)  # angular velocity after this substep, rad/s
        self.ball_pending = ti.field(i32, E)  # 1 = ball_*n not yet committed
        self.ball_imp = ti.Vector.field(3, f32, E)  # fluid-on-ball impulse this run: N*s/m, N*s
        # ---- tube and emitter ----
        self.tube_on = ti.field(i32, E)
        self.tube_x = ti.field(f32, E)  # base position on the floor, m
        self.tube_vx = ti.field(f32, E)  # m/s
        self.tube_ang = ti.field(f32, E)  # angle from vertical, rad (CCW +)
        self.tube_w = ti.field(f32, E)  # angular velocity, rad/s
        self.tube_ax = ti.Vector.field(2, f32, E)  # unit axis (-sin angle, cos angle)
        self.tube_ctrl = ti.Vector.field(2, f32, E)  # commanded (m/s^2, rad/s^2)
        self.emit_on = ti.field(i32, E)
        self.emit_pos = ti.Vector.field(2, f32, E)  # outlet centre, m
        self.emit_ang = ti.field(f32, E)  # jet direction from vertical, rad
        self.emit_vel = ti.Vector.field(2, f32, E)  # outlet velocity of the nozzle, m/s
        self.emit_travel = ti.field(f32, E)  # jet advance since the last row, m
        self.ou = ti.Vector.field(2, f32, E)  # turbulence state (speed, direction), -
        self.vol.fill(self.p_vol)  # every slot starts as a nominal particle
        self.dt_e.fill(self.dt)

    # ------------------------------------------------------------------ helpers
    @ti.func
    def is_live(self, e):
        # selected by the run, not flagged, and not yet through its own substeps
        return self.live[e] == 1 and self.flags[e] == 0 and self.sub_i[None] < self.n_sub[e]

    @ti.func
    def tube_geometry(self, e):
        """Tube base (m), axis (unit) and half width (m) of env e."""
        base = vec2(self.tube_x[e], 0.0)
        ax = self.tube_ax[e]  # cached axis(angle): no sin/cos per particle and node
        half_w = 0.5 * self.prm[e, P_OUTLET] + self.tube_wall
        return base, ax, half_w

    @ti.func
    def near_tube(self, e, p):
        """Cheap test: p within the tube's bounding circle (most points are not)."""
        base, ax, half_w = self.tube_geometry(e)
        d = p - (base + 0.5 * self.tube_len * ax)
        rb = 0.5 * self.tube_len + half_w
        return self.tube_on[e] == 1 and d.dot(d) < rb * rb

    @ti.func
    def tube_sdf(self, e, p):
        base, ax, half_w = self.tube_geometry(e)
        return box_sdf(p, base + 0.5 * self.tube_len * ax, ax, half_w, 0.5 * self.tube_len)

    @ti.func
    def tube_velocity(self, e, p):
        """Rigid velocity (m/s) of the tube at point p (m): v_base + omega x (p - base)."""
        r = p - vec2(self.tube_x[e], 0.0)
        return vec2(self.tube_vx[e] - self.tube_w[e] * r.y, self.tube_w[e] * r.x)

    @ti.func
    def walls(self, I, v):
        """Boundary condition of grid node I (array index) on velocity v (m/s)."""
        for side in ti.static(range(4)):
            code = ti.static(self.bc[side])
            if ti.static(code != OPEN):
                d = ti.static(side // 2)  # axis 0 = x (left/right), 1 = y (bottom/top)
                lower = ti.static(side % 2 == 0)
                n_cells = ti.static(self.nx if d == 0 else self.ny)
                idx = I[d] - GHOST
                hit = idx <= 0 if ti.static(lower) else idx >= n_cells
                if hit:
                    outward = -v[d] if ti.static(lower) else v[d]
                    if ti.static(code == STICKY):
                        v = vec2(0.0, 0.0)
                    elif outward > 0:
                        if ti.static(code == WALL):
                            v[d] = 0.0
                        else:  # bounce: reflect the normal component
                            v[d] = -v[d]
        return v

    # ------------------------------------------------------------------ 1. per env
    @ti.func
    def env_begin(self, e):
        dt = self.dt_e[e]
        if self.tube_on[e]:
            # Clamped accelerations, then clamped velocities, then position/angle limits.
            a = ti.math.clamp(self.tube_ctrl[e][0], -self.prm[e, P_TACC], self.prm[e, P_TACC])
            al = ti.math.clamp(self.tube_ctrl[e][1], -self.prm[e, P_TALPHA], self.prm[e, P_TALPHA])
            vs, ws = self.prm[e, P_TSPEED], self.prm[e, P_TOMEGA]
            vx = ti.math.clamp(self.tube_vx[e] + a * dt, -vs, vs)
            w = ti.math.clamp(self.tube_w[e] + al * dt, -ws, ws)
            x = self.tube_x[e] + vx * dt
            ang = self.tube_ang[e] + w * dt
            xmin, xmax, alim = self.prm[e, P_TXMIN], self.prm[e, P_TXMAX], self.prm[e, P_TANG]
            if x < xmin or x > xmax:
                x = ti.math.clamp(x, xmin, xmax)
                vx = 0.0
            if ang < -alim or ang > alim:
                ang = ti.math.clamp(ang, -alim, alim)
                w = 0.0
            self.tube_x[e], self.tube_vx[e], self.tube_ang[e], self.tube_w[e] = x, vx, ang, w
            self.tube_ax[e] = axis(ang)
            base, ax, _half_w = self.tube_geometry(e)
            self.emit_pos[e] = base + self.tube_len * ax
            self.emit_ang[e] = ang
            self.emit_vel[e] = self.tube_velocity(e, self.emit_pos[e])
        if self.emit_on[e]:
            self.emit(e)
        if self.ball_on[e]:
            if self.ball_fixed[e]:
                self.ball_v[e] = vec2(0.0, 0.0)
                self.ball_w[e] = 0.0
            else:
                self.ball_v[e] += dt * vec2(self.prm[e, P_GX], self.prm[e, P_GY])
            # side of the node square that covers the ball (ball_apply loops over it)
            ti.atomic_max(
                self.n_box[None],
                2 * ti.cast(ti.ceil((self.ball_r[e] + self.skin) * self.inv_dx), ti.i32) + 4,
            )
            self.ball_A[e] = ti.Matrix.zero(ti.f32, 3, 3)
            self.ball_b[e] = ti.Vector.zero(ti.f32, 3)
        ti.atomic_max(self.n_max[None], self.n_part[e])

    @ti.func
    def emit(self, e):
        """Advance the OU turbulence and release the rows of particles the jet has pushed out."""
        dt, s = self.dt_e[e], self.spacing
        ctr = self.counter[e]
        self.counter[e] = ctr + ti.u32(1)
        xi = ou_step(self.ou[e], normal_pair(self.seed[e], ctr), dt, self.prm[e, P_TURB_T])
        self.ou[e] = xi
        amp = self.prm[e, P_TURB_A]
        speed = ti.math.clamp(self.prm[e, P_JET] * (1.0 + amp * xi[0]), 0.0, self.max_speed)
        d = axis(self.emit_ang[e] + amp * xi[1])
        perp = vec2(d.y, -d.x)
        vel = self.emit_vel[e] + speed * d
        width = self.prm[e, P_OUTLET]
        n_row = ti.max(1, ti.cast(ti.round(width / s), ti.i32))
        h = width / n_row  # spacing across the jet: a row spans the outlet exactly, m
        area = s * h  # rest area of an emitted particle (rows are s apart along the jet), m^2
        mat = ti.cast(self.prm[e, P_EMIT_MAT], ti.i32)
        travel = self.emit_travel[e] + speed * dt
        n = self.n_part[e]
        while travel >= s:
            travel -= s
            for r in range(n_row):
                p = self.emit_pos[e] + (r - 0.5 * (n_row - 1)) * h * perp + travel * d
                inside = 0.0 <= p.x <= self.width and 0.0 <= p.y <= self.height
                if inside:
                    if n < self.P:
                        self.x[e, n] = p
                        self.v[e, n] = vel
                        self.C[e, n] = ti.Matrix.zero(ti.f32, 2, 2)
                        self.F[e, n] = ti.Matrix.identity(ti.f32, 2)
                        self.J[e, n] = 1.0
                        self.vol[e, n] = area
                        self.mat[e, n] = mat
                        n += 1
                    else:
                        self.dropped[e] += 1
        self.n_part[e] = n
        self.emit_travel[e] = travel

    @ti.kernel
    def _k_set_rest_area(self, e: ti.i32, i0: ti.i32, n: ti.i32, area: ti.f32):
        """Rest area (m^2) of the particles i0 .. i0 + n - 1 of env e (scene building)."""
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
        gb = ti.math.clamp(base + GHOST, 0, ti.math.ivec2(self.NX - 3, self.NY - 3))
        return gb, fx, w

    @ti.func
    def p2g(self, e, i):
        xp, vp, Cp = self.x[e, i], self.v[e, i], self.C[e, i]
        gb, fx, w = self.stencil(xp)
        stress = ti.Matrix.zero(ti.f32, 2, 2)
        if self.mat[e, i] == WATER:
            stress = water_stress(self.J[e, i], Cp, self.prm[e, P_BULK], self.prm[e, P_VISC])
        else:
            stress = jelly_stress(self.F[e, i], self.prm[e, P_JMU], self.prm[e, P_JLAM])
        vol = self.vol[e, i]
        mass = self.rho0 * vol
        affine = (-self.dt_e[e] * vol * 4.0 * self.inv_dx**2) * stress + mass * Cp
        mom = mass * vp
        for off in ti.static(ti.grouped(ti.ndrange(3, 3))):
            dpos = (ti.cast(off, ti.f32) - fx) * self.dx
            weight = w[off[0]][0] * w[off[1]][1]
            I = gb + off
            self.grid_v[e, I[0], I[1]] += weight * (mom + affine @ dpos)
            self.grid_m[e, I[0], I[1]] += weight * mass

    # ------------------------------------------------------------------ 4-6. grid
    @ti.func
    def node_pos(self, i, j):
        return vec2((i - GHOST) * self.dx, (j - GHOST) * self.dx)

    @ti.func
    def ball_contact(self, e, p, v):
        """Whether the fluid at node position p with velocity v approaches the ball, and the
        node's offset r from the centre and outward normal n."""
        r = p - self.ball_x[e]
        n = vec2(0.0, 1.0)
        hit = False
        Rs = self.ball_r[e] + self.skin
        if self.ball_on[e] == 1 and r.dot(r) < Rs * Rs:  # cheap test first: most nodes fail
            n = ball_normal(r)
            u = self.ball_v[e] + self.ball_w[e] * vec2(-r.y, r.x)
            hit = (v - u).dot(n) < 0
        return hit, r, n

    @ti.func
    def grid_update(self, e, i, j):
        m = self.grid_m[e, i, j]
        if m > 0:
            v = self.grid_v[e, i, j] / m + self.dt_e[e] * vec2(self.prm[e, P_GX], self.prm[e, P_GY])
            p = self.node_pos(i, j)
            if self.near_tube(e, p):
                sd = self.tube_sdf(e, p)
                if sd[0] < 0:
                    n = vec2(sd[1], sd[2])
                    ut = self.tube_velocity(e, p)
                    vn = (v - ut).dot(n)
                    if vn < 0:
                        v -= vn * n
            v = self.walls(ti.math.ivec2(i, j), v)
            self.grid_v[e, i, j] = v
            hit, r, n = self.ball_contact(e, p, v)
            if hit:
                G = rigid_jacobian(r)
                PG = contact_projector(n, self.prm[e, P_BETA]) @ G
                self.ball_A[e] += m * (G.transpose() @ PG)
                self.ball_b[e] += m * (PG.transpose() @ v)

    @ti.func
    def ball_solve(self, e):
        """Implicit contact solve: (M_b + A) q' = M_b q + b (rigid.py); q' = 0 when fixed."""
        q = ti.math.vec3(self.ball_v[e][0], self.ball_v[e][1], self.ball_w[e])
        if not self.ball_fixed[e]:
            M = self.ball_m[e]
            Ib = 0.5 * M * self.ball_r[e] ** 2
            Mb = ti.Matrix([[M, 0.0, 0.0], [0.0, M, 0.0], [0.0, 0.0, Ib]], ti.f32)
            q = (Mb + self.ball_A[e]).inverse() @ (Mb @ q + self.ball_b[e])
        return q

    @ti.func
    def ball_apply(self, e, i, j, q):
        m = self.grid_m[e, i, j]
        if m > 0:
            v = self.grid_v[e, i, j]
            hit, r, n = self.ball_contact(e, self.node_pos(i, j), v)
            if hit:
                G = rigid_jacobian(r)
                v_new = v - contact_projector(n, self.prm[e, P_BETA]) @ (v - G @ q)
                dp = m * (v - v_new)  # momentum given to the ball, kg*m/s per m
                self.ball_imp[e] += ti.math.vec3(dp[0], dp[1], r[0] * dp[1] - r[1] * dp[0])
                self.grid_v[e, i, j] = self.walls(ti.math.ivec2(i, j), v_new)

    # ------------------------------------------------------------------ 7. ball
    @ti.func
    def ball_move(self, e, q):
        """Newton-Euler step with the solved velocity q; the result waits in ball_*n until
        ``commit_ball`` (other threads still read the old state in this substep)."""
        dt, R = self.dt_e[e], self.ball_r[e]
        v = vec2(q[0], q[1])
        w = q[2]
        x = self.ball_x[e] + dt * v
        if self.tube_on[e]:
            sd = self.tube_sdf(e, x)
            if sd[0] < R:
                n = vec2(sd[1], sd[2])
                x += (R - sd[0]) * n
                vn = (v - self.tube_velocity(e, x - R * n)).dot(n)
                if vn < 0:
                    v -= vn * n
        for side in ti.static(range(4)):
            code = ti.static(self.bc[side])
            if ti.static(code != OPEN or self.ball_in_box):
                d = ti.static(side // 2)
                lower = ti.static(side % 2 == 0)
                hi = ti.static(self.width if d == 0 else self.height)
                pen = R - x[d] if ti.static(lower) else x[d] + R - hi
                if pen > 0:
                    x[d] += pen if ti.static(lower) else -pen
                    outward = -v[d] if ti.static(lower) else v[d]
                    if outward > 0:
                        v[d] = -v[d] if ti.static(code == BOUNCE) else 0.0
        # The net: an obstacle for the ball only (water passes through), checked every
        # substep so a falling ball never sinks through it between control steps. It catches
        # the ball: a ball pressed into it stops (no slip, no spin), as in a hand. A slip
        # contact would let a ball that lands with any sideways speed slide along the net
        # and out through an open side, since nothing else in the seed's box holds it.
        pen_net = self.prm[e, P_BFLOOR] + R - x[1]
        if self.prm[e, P_BFLOOR] > 0 and pen_net > 0:
            x[1] += pen_net
            if v[1] < 0:
                v = vec2(0.0, 0.0)
                w = 0.0
        if self.ball_fixed[e]:
            x = self.ball_x[e]
            v = vec2(0.0, 0.0)
            w = 0.0
        bad = _nonfinite(x[0]) | _nonfinite(x[1]) | _nonfinite(v[0]) | _nonfinite(v[1])
        if bad | _nonfinite(w):
            self.flags[e] |= FLAG_NONFINITE
        elif ti.max(ti.abs(v[0]), ti.abs(v[1]), ti.abs(w) * R) * dt > self.dx:
            # A ball that crosses more than a cell per substep (or whose rim does) has left
            # the regime the contact solve assumes: flag it like such a particle.
            self.flags[e] |= FLAG_CFL
        # A ball whose centre has left by an open side is out of the simulation: it stays
        # where it crossed, at rest (falling on forever would only overflow).
        if x[0] < 0.0 or x[0] > self.width or x[1] < 0.0 or x[1] > self.height:
            v = vec2(0.0, 0.0)
            w = 0.0
        self.ball_xn[e], self.ball_vn[e], self.ball_wn[e] = x, v, w
        self.ball_pending[e] = 1

    @ti.func
    def commit_ball(self, e):
        if self.ball_pending[e]:
            self.ball_x[e], self.ball_v[e], self.ball_w[e] = (
                self.ball_xn[e],
                self.ball_vn[e],
                self.ball_wn[e],
            )
            self.ball_ang[e] += self.dt_e[e] * self.ball_wn[e]
            self.ball_pending[e] = 0

    # ------------------------------------------------------------------ 8. G2P
    @ti.func
    def g2p(self, e, i):
        dt = self.dt_e[e]
        xp = self.x[e, i]
        gb, fx, w = self.stencil(xp)
        new_v = vec2(0.0, 0.0)
        new_C = ti.Matrix.zero(ti.f32, 2, 2)
        for off in ti.static(ti.grouped(ti.ndrange(3, 3))):
            dpos = (ti.cast(off, ti.f32) - fx) * self.dx
            weight = w[off[0]][0] * w[off[1]][1]
            gv = self.grid_v[e, gb[0] + off[0], gb[1] + off[1]]
            new_v += weight * gv
            new_C += (4.0 * self.inv_dx**2 * weight) * gv.outer_product(dpos)
        xn = xp + dt * new_v
        Jn = 1.0
        if self.mat[e, i] == WATER:
            Jn = ti.min(self.J[e, i] * (1.0 + dt * new_C.trace()), 1.0)  # no tension
        else:
            Fn = (ti.Matrix.identity(ti.f32, 2) + dt * new_C) @ self.F[e, i]
            self.F[e, i] = Fn
            Jn = Fn.determinant()
        # Obstacles: a particle that ended inside the tube or the ball goes to its surface
        # (a position fix only; the grid projection already handled the momentum).
        if self.near_tube(e, xn):
            sd = self.tube_sdf(e, xn)
            if sd[0] < 0:
                xn -= sd[0] * vec2(sd[1], sd[2])
        if self.ball_on[e]:
            r = xn - self.ball_xn[e]  # the ball's position at the end of this substep
            Rs = self.ball_r[e] + self.skin
            if r.dot(r) < Rs * Rs:
                xn = self.ball_xn[e] + (self.ball_r[e] + self.skin) * ball_normal(r)
        # Box sides: open -> remove; others -> keep inside (bounce also reflects).
        gone = 0
        for side in ti.static(range(4)):
            code = ti.static(self.bc[side])
            d = ti.static(side // 2)
            lower = ti.static(side % 2 == 0)
            hi = ti.static(self.width if d == 0 else self.height)
            out = xn[d] < 0.0 if ti.static(lower) else xn[d] > hi
            if out:
                if ti.static(code == OPEN):
                    gone = 1
                else:
                    xn[d] = 0.0 if ti.static(lower) else hi
                    if ti.static(code == BOUNCE):
                        new_v[d] = -new_v[d]
        # inf or NaN in any term makes the sum inf or NaN: one bit test instead of five
        if _nonfinite(xn[0] + xn[1] + new_v[0] + new_v[1] + Jn):
            self.flags[e] |= FLAG_NONFINITE
        elif ti.max(ti.abs(new_v[0]), ti.abs(new_v[1])) * dt > self.dx:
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
                    for i, j in ti.ndrange(self.NX, self.NY):
                        self.grid_v[e, i, j] = vec2(0.0, 0.0)
                        self.grid_m[e, i, j] = 0.0
                    for i in range(self.n_part[e]):
                        self.p2g(e, i)
                    for i, j in ti.ndrange(self.NX, self.NY):
                        self.grid_update(e, i, j)
                    if self.ball_on[e]:
                        q = self.ball_solve(e)
                        nb = self.n_box[None]
                        for a, b in ti.ndrange(nb, nb):
                            self.ball_node(e, a, b, nb, q)
                        self.ball_move(e, q)
                    for i in range(self.n_part[e]):
                        self.g2p(e, i)
        else:
            for e, i, j in self.grid_m:  # 1-2: per-env begin (on node 0, 0) + clear grid
                if self.is_live(e):
                    if i == 0 and j == 0:
                        self.begin_env(e)
                    self.grid_v[e, i, j] = vec2(0.0, 0.0)
                    self.grid_m[e, i, j] = 0.0
            for k in range(self.E * self.n_max[None]):  # 3: P2G
                e, i = k // self.n_max[None], k % self.n_max[None]
                if self.is_live(e) and i < self.n_part[e]:
                    self.p2g(e, i)
            for e, i, j in self.grid_m:  # 4: grid update, contact sums
                if self.is_live(e):
                    self.grid_update(e, i, j)
            for k in range(self.E * self.n_box[None] ** 2):  # 5-7: ball solve, apply, move
                # only the nodes of the square around each ball (each node visited once)
                nb = self.n_box[None]
                e, a, b = k // (nb * nb), (k // nb) % nb, k % nb
                if self.is_live(e) and self.ball_on[e]:
                    q = self.ball_solve(e)  # tiny 3x3 solve, repeated per node: no extra pass
                    self.ball_node(e, a, b, nb, q)
                    if a == 0 and b == 0:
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
    def ball_node(self, e, a, b, nb, q):
        """Stage 6 at node (a, b) of the nb x nb square around env e's ball."""
        c = ti.cast(ti.floor(self.ball_x[e] * self.inv_dx), ti.i32) + GHOST - nb // 2
        i, j = c[0] + a, c[1] + b
        if 0 <= i < self.NX and 0 <= j < self.NY:
            self.ball_apply(e, i, j, q)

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
