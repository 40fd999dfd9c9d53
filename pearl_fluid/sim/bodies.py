"""The solver's bodies: the kinematic tube and its jet emitter, and the two-way coupled ball.

``Bodies`` is a mixin of ``Stages`` (its fields are allocated there): the ``ti.func`` stages
that touch the tube, the emitter and the ball, in 2D and 3D. The maths is in rigid.py
(signed distances, contact Jacobians, the implicit solve) and emitter.py (turbulence); what
differs between the dimensions is chosen at compile time (``ti.static(self.D == 2)``), so a 2D
solver compiles exactly the 2D code.

Tube state. 2D: base x and velocity on the floor, angle from the vertical and its rate; the
command is (x acceleration, angular acceleration). 3D: base (x, z) and velocity on the floor,
two tilts (about z, toward -x as in 2D; about x, toward +z) and their rates; the command is
(x, z accelerations, the two tilt accelerations). Every component is clamped to its
acceleration, rate and position limits on its own.

Ball state. 2D: centre, velocity, angle, angular velocity (scalar). 3D: centre, velocity,
orientation as a unit quaternion (w, x, y, z), angular velocity (3-vector).
"""

import taichi as ti

from .emitter import axis, axis3, normal_pair, normal_quad, ou_step, tilt_omega
from .layout import (
    BOUNCE,
    FLAG_CFL,
    FLAG_NONFINITE,
    OPEN,
    P_BETA,
    P_BFLOOR,
    P_EMIT_MAT,
    P_GX,
    P_GY,
    P_GZ,
    P_JET,
    P_OUTLET,
    P_TACC,
    P_TALPHA,
    P_TANG,
    P_TOMEGA,
    P_TSPEED,
    P_TURB_A,
    P_TURB_T,
    P_TXMAX,
    P_TXMIN,
    P_TZMAX,
    P_TZMIN,
)
from .rigid import (
    ball_normal,
    box_sdf,
    contact_projector,
    cylinder_sdf,
    perpendicular_basis,
    quat_step,
    rigid_jacobian,
    rigid_jacobian_3d,
    solve_spd,
)

vec2 = ti.math.vec2
vec3 = ti.math.vec3


@ti.func
def nonfinite(a: ti.f32) -> ti.i32:
    # Exponent bits all set = inf or NaN; a bit test survives fast-math (comparisons may not).
    return ti.cast((ti.bit_cast(a, ti.u32) & ti.u32(0x7F800000)) == ti.u32(0x7F800000), ti.i32)


@ti.data_oriented
class Bodies:
    """Tube, emitter and ball stages of ``Stages`` (module docstring)."""

    # ------------------------------------------------------------------ small helpers
    @ti.func
    def vzero(self):
        return ti.Vector.zero(ti.f32, self.D)

    @ti.func
    def gravity(self, e):
        if ti.static(self.D == 2):
            return vec2(self.prm[e, P_GX], self.prm[e, P_GY])
        else:
            return vec3(self.prm[e, P_GX], self.prm[e, P_GY], self.prm[e, P_GZ])

    # ------------------------------------------------------------------ tube geometry
    @ti.func
    def tube_geometry(self, e):
        """Tube base (m), axis (unit) and half width (m; the outer radius in 3D) of env e."""
        base = self.vzero()
        if ti.static(self.D == 2):
            base = vec2(self.tube_x[e], 0.0)
        else:
            base = vec3(self.tube_p[e][0], 0.0, self.tube_p[e][1])
        ax = self.tube_ax[e]  # cached axis: no sin/cos per particle and node
        half_w = 0.5 * self.prm[e, P_OUTLET] + self.tube_wall
        return base, ax, half_w

    @ti.func
    def near_tube(self, e, p):
        """Cheap test: p within the tube's bounding circle (sphere) (most points are not)."""
        base, ax, half_w = self.tube_geometry(e)
        d = p - (base + 0.5 * self.tube_len * ax)
        rb = 0.5 * self.tube_len + half_w
        return self.tube_on[e] == 1 and d.dot(d) < rb * rb

    @ti.func
    def tube_sdf(self, e, p):
        """Signed distance (m) from p to env e's tube and the outward unit normal there."""
        base, ax, half_w = self.tube_geometry(e)
        c = base + 0.5 * self.tube_len * ax
        dist, n = 0.0, self.vzero()
        if ti.static(self.D == 2):
            sd = box_sdf(p, c, ax, half_w, 0.5 * self.tube_len)
            dist, n = sd[0], vec2(sd[1], sd[2])
        else:
            sd = cylinder_sdf(p, c, ax, half_w, 0.5 * self.tube_len)
            dist, n = sd[0], vec3(sd[1], sd[2], sd[3])
        return dist, n

    @ti.func
    def tube_velocity(self, e, p):
        """Rigid velocity (m/s) of the tube at point p (m): v_base + omega x (p - base)."""
        out = self.vzero()
        if ti.static(self.D == 2):
            r = p - vec2(self.tube_x[e], 0.0)
            out = vec2(self.tube_vx[e] - self.tube_w[e] * r.y, self.tube_w[e] * r.x)
        else:
            r = p - vec3(self.tube_p[e][0], 0.0, self.tube_p[e][1])
            tw = self.tube_tw[e]
            om = tilt_omega(self.tube_t[e][1], tw[0], tw[1])
            out = vec3(self.tube_pv[e][0], 0.0, self.tube_pv[e][1]) + om.cross(r)
        return out

    @ti.func
    def place_emitter(self, e):
        """The outlet at the tube's tip: position, direction and the nozzle's velocity."""
        base, ax, _half_w = self.tube_geometry(e)
        self.emit_pos[e] = base + self.tube_len * ax
        if ti.static(self.D == 2):
            self.emit_ang[e] = self.tube_ang[e]
        else:
            self.emit_dir[e] = ax
        self.emit_vel[e] = self.tube_velocity(e, self.emit_pos[e])

    @ti.func
    def tube_axis(self, e):
        if ti.static(self.D == 2):
            self.tube_ax[e] = axis(self.tube_ang[e])
        else:
            self.tube_ax[e] = axis3(self.tube_t[e][0], self.tube_t[e][1])

    # ------------------------------------------------------------------ 1. per env
    @ti.func
    def move_tube(self, e, dt):
        """Clamped accelerations, then clamped velocities, then position / angle limits."""
        acc, alpha = self.prm[e, P_TACC], self.prm[e, P_TALPHA]
        vs, ws = self.prm[e, P_TSPEED], self.prm[e, P_TOMEGA]
        alim = self.prm[e, P_TANG]
        if ti.static(self.D == 2):
            a = ti.math.clamp(self.tube_ctrl[e][0], -acc, acc)
            al = ti.math.clamp(self.tube_ctrl[e][1], -alpha, alpha)
            vx = ti.math.clamp(self.tube_vx[e] + a * dt, -vs, vs)
            w = ti.math.clamp(self.tube_w[e] + al * dt, -ws, ws)
            x = self.tube_x[e] + vx * dt
            ang = self.tube_ang[e] + w * dt
            xmin, xmax = self.prm[e, P_TXMIN], self.prm[e, P_TXMAX]
            if x < xmin or x > xmax:
                x = ti.math.clamp(x, xmin, xmax)
                vx = 0.0
            if ang < -alim or ang > alim:
                ang = ti.math.clamp(ang, -alim, alim)
                w = 0.0
            self.tube_x[e], self.tube_vx[e], self.tube_ang[e], self.tube_w[e] = x, vx, ang, w
        else:
            ctrl = self.tube_ctrl[e]
            pos, vel = self.tube_p[e], self.tube_pv[e]
            tilt, rate = self.tube_t[e], self.tube_tw[e]
            lo = vec2(self.prm[e, P_TXMIN], self.prm[e, P_TZMIN])
            hi = vec2(self.prm[e, P_TXMAX], self.prm[e, P_TZMAX])
            for c in ti.static(range(2)):
                vel[c] = ti.math.clamp(vel[c] + ti.math.clamp(ctrl[c], -acc, acc) * dt, -vs, vs)
                da = ti.math.clamp(ctrl[2 + c], -alpha, alpha)
                rate[c] = ti.math.clamp(rate[c] + da * dt, -ws, ws)
                pos[c] += vel[c] * dt
                tilt[c] += rate[c] * dt
                if pos[c] < lo[c] or pos[c] > hi[c]:
                    pos[c] = ti.math.clamp(pos[c], lo[c], hi[c])
                    vel[c] = 0.0
                if tilt[c] < -alim or tilt[c] > alim:
                    tilt[c] = ti.math.clamp(tilt[c], -alim, alim)
                    rate[c] = 0.0
            self.tube_p[e], self.tube_pv[e], self.tube_t[e], self.tube_tw[e] = pos, vel, tilt, rate
        self.tube_axis(e)
        self.place_emitter(e)

    @ti.func
    def env_begin(self, e):
        dt = self.dt_e[e]
        if self.tube_on[e]:
            self.move_tube(e, dt)
        if self.emit_on[e]:
            self.emit(e)
        if self.ball_on[e]:
            if self.ball_fixed[e]:
                self.ball_v[e] = self.vzero()
                self.ball_w[e] = self.wzero()
            else:
                self.ball_v[e] += dt * self.gravity(e)
            # side of the node square (cube) that covers the ball (ball_apply loops over it)
            ti.atomic_max(
                self.n_box[None],
                2 * ti.cast(ti.ceil((self.ball_r[e] + self.skin) * self.inv_dx), ti.i32) + 4,
            )
            self.ball_A[e] = ti.Matrix.zero(ti.f32, self.Q, self.Q)
            self.ball_b[e] = ti.Vector.zero(ti.f32, self.Q)
        ti.atomic_max(self.n_max[None], self.n_part[e])

    @ti.func
    def emit(self, e):
        """Advance the OU turbulence and release the rows of particles the jet has pushed out."""
        dt, s = self.dt_e[e], self.spacing
        ctr = self.counter[e]
        self.counter[e] = ctr + ti.u32(1)
        amp = self.prm[e, P_TURB_A]
        width = self.prm[e, P_OUTLET]
        mat = ti.cast(self.prm[e, P_EMIT_MAT], ti.i32)
        n = self.n_part[e]  # kept in a local while rows are released (one store at the end)
        n_row = ti.max(1, ti.cast(ti.round(width / s), ti.i32))
        h = width / n_row  # spacing across the jet: a row spans the outlet exactly, m
        if ti.static(self.D == 2):
            xi = ou_step(self.ou[e], normal_pair(self.seed[e], ctr), dt, self.prm[e, P_TURB_T])
            self.ou[e] = xi
            speed = ti.math.clamp(self.prm[e, P_JET] * (1.0 + amp * xi[0]), 0.0, self.max_speed)
            d = axis(self.emit_ang[e] + amp * xi[1])
            perp = vec2(d.y, -d.x)
            area = s * h  # rest area of an emitted particle (rows are s apart along the jet), m^2
            vel = self.emit_vel[e] + speed * d
            travel = self.emit_travel[e] + speed * dt
            while travel >= s:
                travel -= s
                for r in range(n_row):
                    p = self.emit_pos[e] + (r - 0.5 * (n_row - 1)) * h * perp + travel * d
                    n = self.emit_particle(e, n, p, vel, area, mat)
            self.emit_travel[e] = travel
        else:
            noise = normal_quad(self.seed[e], ctr)
            xi = ou_step(self.ou[e], noise.xyz, dt, self.prm[e, P_TURB_T])
            self.ou[e] = xi
            speed = ti.math.clamp(self.prm[e, P_JET] * (1.0 + amp * xi[0]), 0.0, self.max_speed)
            d0 = self.emit_dir[e]
            u1, u2 = perpendicular_basis(d0)
            tilt = amp * (xi[1] * u1 + xi[2] * u2)  # small rotation across the jet, rad
            t = tilt.norm()
            d = d0
            if t > 1e-9:
                d = ti.cos(t) * d0 + ti.sin(t) * (tilt / t)
            e1, e2 = perpendicular_basis(d)
            rad2 = 0.25 * width * width * (1.0 + 1e-6)
            n_disc = 0  # lattice sites inside the outlet disc (depends on width and s only)
            for a, b in ti.ndrange(n_row, n_row):
                oa, ob = (a - 0.5 * (n_row - 1)) * h, (b - 0.5 * (n_row - 1)) * h
                if oa * oa + ob * ob <= rad2:
                    n_disc += 1
            vol = s * (0.25 * 3.141592653589793 * width * width) / n_disc
            vel = self.emit_vel[e] + speed * d
            travel = self.emit_travel[e] + speed * dt
            while travel >= s:
                travel -= s
                for a, b in ti.ndrange(n_row, n_row):
                    oa, ob = (a - 0.5 * (n_row - 1)) * h, (b - 0.5 * (n_row - 1)) * h
                    if oa * oa + ob * ob <= rad2:
                        p = self.emit_pos[e] + oa * e1 + ob * e2 + travel * d
                        n = self.emit_particle(e, n, p, vel, vol, mat)
            self.emit_travel[e] = travel
        self.n_part[e] = n

    @ti.func
    def emit_particle(self, e, n, p, vel, vol, mat):
        """Put a particle of material ``mat`` at p (m) with velocity vel (m/s) and rest volume
        vol into slot n of env e if p is inside the box and the pool has room (else count it
        in ``dropped``); return the next free slot."""
        inside = True
        for d in ti.static(range(self.D)):
            if not (0.0 <= p[d] <= self.domain[d]):
                inside = False
        out = n
        if inside:
            if n < self.P:
                self.x[e, n] = p
                self.v[e, n] = vel
                self.C[e, n] = ti.Matrix.zero(ti.f32, self.D, self.D)
                self.F[e, n] = ti.Matrix.identity(ti.f32, self.D)
                self.J[e, n] = 1.0
                self.vol[e, n] = vol
                self.mat[e, n] = mat
                out = n + 1
            else:
                self.dropped[e] += 1
        return out

    # ------------------------------------------------------------------ 4-6. ball on the grid
    @ti.func
    def wzero(self):
        """A zero angular velocity: a scalar in 2D, a 3-vector in 3D."""
        if ti.static(self.D == 2):
            return 0.0
        else:
            return vec3(0.0, 0.0, 0.0)

    @ti.func
    def ball_rigid_velocity(self, e, r):
        """The ball's velocity (m/s) at offset r (m) from its centre: V + omega x r."""
        u = self.vzero()
        if ti.static(self.D == 2):
            u = self.ball_v[e] + self.ball_w[e] * vec2(-r.y, r.x)
        else:
            u = self.ball_v[e] + self.ball_w[e].cross(r)
        return u

    @ti.func
    def jacobian(self, r):
        if ti.static(self.D == 2):
            return rigid_jacobian(r)
        else:
            return rigid_jacobian_3d(r)

    @ti.func
    def ball_contact(self, e, p, v):
        """Whether the fluid at node position p with velocity v approaches the ball, and the
        node's offset r from the centre and outward normal n."""
        r = p - self.ball_x[e]
        n = ti.Vector.unit(self.D, 1, ti.f32)
        hit = False
        Rs = self.ball_r[e] + self.skin
        if self.ball_on[e] == 1 and r.dot(r) < Rs * Rs:  # cheap test first: most nodes fail
            n = ball_normal(r)
            u = self.ball_rigid_velocity(e, r)
            hit = (v - u).dot(n) < 0
        return hit, r, n

    @ti.func
    def ball_gather(self, e, m, r, n, v):
        """Add a contact node (mass m, offset r, normal n, velocity v) to the ball's system."""
        G = self.jacobian(r)
        PG = contact_projector(n, self.prm[e, P_BETA]) @ G
        self.ball_A[e] += m * (G.transpose() @ PG)
        self.ball_b[e] += m * (PG.transpose() @ v)

    @ti.func
    def ball_solve(self, e):
        """Implicit contact solve: (M_b + A) q' = M_b q + b (rigid.py); q' = 0 when fixed."""
        q = ti.Vector.zero(ti.f32, self.Q)
        if ti.static(self.D == 2):
            q = ti.math.vec3(self.ball_v[e][0], self.ball_v[e][1], self.ball_w[e])
            if not self.ball_fixed[e]:
                M = self.ball_m[e]
                Ib = 0.5 * M * self.ball_r[e] ** 2
                Mb = ti.Matrix([[M, 0.0, 0.0], [0.0, M, 0.0], [0.0, 0.0, Ib]], ti.f32)
                q = (Mb + self.ball_A[e]).inverse() @ (Mb @ q + self.ball_b[e])
        else:
            v, w = self.ball_v[e], self.ball_w[e]
            q = ti.Vector([v[0], v[1], v[2], w[0], w[1], w[2]], ti.f32)
            if not self.ball_fixed[e]:
                M = self.ball_m[e]
                Ib = 0.4 * M * self.ball_r[e] ** 2
                mb = ti.Vector([M, M, M, Ib, Ib, Ib], ti.f32)
                A = self.ball_A[e]
                for k in ti.static(range(6)):
                    A[k, k] += mb[k]
                rhs = mb * q + self.ball_b[e]
                q = solve_spd(A, rhs)
        return q

    @ti.func
    def ball_apply(self, e, I, q):
        """Project contact node I (array index) of env e onto the ball's solved velocity q and
        record the momentum it gives the ball."""
        gi = self.gidx(e, I)
        m = self.grid_m[gi]
        if m > 0:
            v = self.grid_v[gi]
            hit, r, n = self.ball_contact(e, self.node_pos(I), v)
            if hit:
                G = self.jacobian(r)
                v_new = v - contact_projector(n, self.prm[e, P_BETA]) @ (v - G @ q)
                dp = m * (v - v_new)  # momentum given to the ball, kg*m/s (per m in 2D)
                if ti.static(self.D == 2):
                    self.ball_imp[e] += ti.math.vec3(dp[0], dp[1], r[0] * dp[1] - r[1] * dp[0])
                else:
                    L = r.cross(dp)
                    self.ball_imp[e] += ti.Vector([dp[0], dp[1], dp[2], L[0], L[1], L[2]])
                self.grid_v[gi] = self.walls(I, v_new)

    # ------------------------------------------------------------------ 7. ball
    @ti.func
    def ball_move(self, e, q):
        """Newton-Euler step with the solved velocity q; the result waits in ball_*n until
        ``commit_ball`` (other threads still read the old state in this substep)."""
        dt, R = self.dt_e[e], self.ball_r[e]
        v = self.vzero()
        w = self.wzero()
        if ti.static(self.D == 2):
            v = vec2(q[0], q[1])
            w = q[2]
        else:
            v = vec3(q[0], q[1], q[2])
            w = vec3(q[3], q[4], q[5])
        x = self.ball_x[e] + dt * v
        if self.tube_on[e]:
            sd, n = self.tube_sdf(e, x)
            if sd < R:
                x += (R - sd) * n
                vn = (v - self.tube_velocity(e, x - R * n)).dot(n)
                if vn < 0:
                    v -= vn * n
        for side in ti.static(range(2 * self.D)):
            code = ti.static(self.bc[side])
            if ti.static(code != OPEN or self.ball_in_box):
                d = ti.static(side // 2)
                lower = ti.static(side % 2 == 0)
                hi = ti.static(self.domain[d])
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
                v = self.vzero()
                w = self.wzero()
        if self.ball_fixed[e]:
            x = self.ball_x[e]
            v = self.vzero()
            w = self.wzero()
        self.check_ball(e, x, v, w, dt, R)
        # A ball whose centre has left by an open side is out of the simulation: it stays
        # where it crossed, at rest (falling on forever would only overflow).
        out = False
        for d in ti.static(range(self.D)):
            if x[d] < 0.0 or x[d] > self.domain[d]:
                out = True
        if out:
            v = self.vzero()
            w = self.wzero()
        self.ball_xn[e], self.ball_vn[e], self.ball_wn[e] = x, v, w
        self.ball_pending[e] = 1

    @ti.func
    def check_ball(self, e, x, v, w, dt, R):
        """Flag env e when the ball's state is not finite or its rim crosses > 1 cell."""
        if ti.static(self.D == 2):
            bad = nonfinite(x[0]) | nonfinite(x[1]) | nonfinite(v[0]) | nonfinite(v[1])
            if bad | nonfinite(w):
                self.flags[e] |= FLAG_NONFINITE
            elif ti.max(ti.abs(v[0]), ti.abs(v[1]), ti.abs(w) * R) * dt > self.dx:
                # A ball that crosses more than a cell per substep (or whose rim does) has left
                # the regime the contact solve assumes: flag it like such a particle.
                self.flags[e] |= FLAG_CFL
        else:
            if nonfinite(x.sum() + v.sum() + w.sum()):
                self.flags[e] |= FLAG_NONFINITE
            elif ti.max(ti.abs(v).max(), w.norm() * R) * dt > self.dx:
                self.flags[e] |= FLAG_CFL

    @ti.func
    def commit_ball(self, e):
        if self.ball_pending[e]:
            self.ball_x[e], self.ball_v[e], self.ball_w[e] = (
                self.ball_xn[e],
                self.ball_vn[e],
                self.ball_wn[e],
            )
            if ti.static(self.D == 2):
                self.ball_ang[e] += self.dt_e[e] * self.ball_wn[e]
            else:
                self.ball_q[e] = quat_step(self.ball_q[e], self.ball_wn[e], self.dt_e[e])
            self.ball_pending[e] = 0
