"""Rigid ball and kinematic tube: signed distances and the implicit grid coupling (2D and 3D).

Ball-fluid coupling (two-way, on the grid). After the grid velocities v_i (with gravity and
the tube and wall conditions) are known, every grid node i inside the ball whose fluid
approaches the ball surface, n_i . (v_i - u_i) < 0, is a contact. With the ball's generalized
velocity q = (V_x, V_y, omega), the rigid velocity at node i (offset r_i from the centre) is
u_i = G_i q with G_i = [[1, 0, -r_y], [0, 1, r_x]]. A contact removes the relative normal
velocity and a fraction beta (``tangential_coupling``) of the relative tangential velocity:

    v_i' = v_i - P_i (v_i - G_i q'),   P_i = n n^T + beta (I - n n^T).

The ball's new velocity q' is solved *implicitly* together with the contacts, so a light ball
in heavy fluid never overshoots (an explicit impulse would for mass ratios below one):

    (M_b + sum_i m_i G_i^T P_i G_i) q' = M_b q + sum_i m_i G_i^T P_i v_i,
    M_b = diag(M, M, I_b),  I_b = M R^2 / 2.

In 3D the generalized velocity is q = (V, omega), six numbers, the rigid velocity at r is
u = V + omega x r, so G = [I | -[r]_x] (3 x 6), and M_b = diag(M, M, M, I_b, I_b, I_b) with
I_b = 2 M R^2 / 5 (a solid sphere: isotropic, so Euler's equations carry no gyroscopic term);
the 6 x 6 system is symmetric positive definite and is solved by Cholesky (``solve_spd``).

Because the same contacts and the same q' are used for the fluid and the ball, the momentum
the fluid loses, sum_i m_i (v_i - v_i'), equals M_b (q' - q) exactly (up to f32 rounding): fluid
+ ball momentum is conserved. The fluid-on-ball force is that impulse divided by dt. A fixed
ball keeps q' = 0 and only measures the impulse.

The tube is kinematic (infinite mass), a rectangle in 2D and a capped cylinder in 3D: grid
nodes inside it lose their approaching relative normal velocity (slip), particles that end up
inside are pushed to its surface, and the ball is pushed out of it and of the walls.
"""

import taichi as ti

vec2 = ti.math.vec2


@ti.func
def box_sdf(p: vec2, center: vec2, ax: vec2, half_w: ti.f32, half_l: ti.f32) -> ti.math.vec3:
    """Signed distance (m) from p to a rectangle and its outward unit normal.

    Args:
        p: query point (m).
        center: rectangle centre (m).
        ax: unit vector along the rectangle's long axis.
        half_w: half width across the axis (m).
        half_l: half length along the axis (m).

    Returns:
        (distance, nx, ny): negative inside.
    """
    perp = vec2(ax.y, -ax.x)
    d = p - center
    u = d.dot(perp)
    w = d.dot(ax)
    qu = ti.abs(u) - half_w
    qw = ti.abs(w) - half_l
    su = 1.0 if u >= 0 else -1.0
    sw = 1.0 if w >= 0 else -1.0
    dist = 0.0
    n = vec2(0.0, 0.0)
    if qu > 0 or qw > 0:
        ou = ti.max(qu, 0.0)
        ow = ti.max(qw, 0.0)
        dist = ti.sqrt(ou * ou + ow * ow)
        n = (ou * su * perp + ow * sw * ax) / ti.max(dist, 1e-12)
    else:
        # inside: the nearest face decides the normal
        if qu > qw:
            dist = qu
            n = su * perp
        else:
            dist = qw
            n = sw * ax
    return ti.math.vec3(dist, n.x, n.y)


@ti.func
def cylinder_sdf(p, center, ax, radius: ti.f32, half_l: ti.f32) -> ti.math.vec4:
    """Signed distance (m) from p to a capped cylinder and its outward unit normal (3D).

    Args:
        p: query point (m), a 3-vector.
        center: cylinder centre (m).
        ax: unit vector along the cylinder's axis.
        radius: radius across the axis (m).
        half_l: half length along the axis (m).

    Returns:
        (distance, nx, ny, nz): negative inside.
    """
    d = p - center
    w = d.dot(ax)
    rad = d - w * ax  # offset across the axis
    r = rad.norm()
    ur = _perpendicular(ax)  # any direction across the axis, for a point on it
    if r > 1e-12:
        ur = rad / r
    qr = r - radius
    qw = ti.abs(w) - half_l
    sw = 1.0 if w >= 0 else -1.0
    dist = 0.0
    n = ti.math.vec3(0.0, 0.0, 0.0)
    if qr > 0 or qw > 0:
        o_r = ti.max(qr, 0.0)
        o_w = ti.max(qw, 0.0)
        dist = ti.sqrt(o_r * o_r + o_w * o_w)
        n = (o_r * ur + o_w * sw * ax) / ti.max(dist, 1e-12)
    else:  # inside: the nearest face decides the normal
        if qr > qw:
            dist = qr
            n = ur
        else:
            dist = qw
            n = sw * ax
    return ti.math.vec4(dist, n.x, n.y, n.z)


@ti.func
def _perpendicular(a):
    """A unit vector perpendicular to the unit 3-vector a (continuous near the vertical)."""
    ref = ti.math.vec3(0.0, 0.0, 1.0)
    if ti.abs(a.z) > 0.9:
        ref = ti.math.vec3(1.0, 0.0, 0.0)
    return a.cross(ref).normalized()


@ti.func
def perpendicular_basis(a):
    """Two unit vectors that make a right-handed orthonormal basis with the unit 3-vector a."""
    e1 = _perpendicular(a)
    return e1, a.cross(e1)


@ti.func
def rigid_jacobian(r: vec2) -> ti.types.matrix(2, 3, ti.f32):
    """G(r): maps the generalized velocity (Vx, Vy, omega) to the velocity at offset r (m)."""
    return ti.Matrix([[1.0, 0.0, -r.y], [0.0, 1.0, r.x]], ti.f32)


@ti.func
def rigid_jacobian_3d(r) -> ti.types.matrix(3, 6, ti.f32):
    """G(r) in 3D: maps (V, omega) to the velocity V + omega x r at offset r (m)."""
    return ti.Matrix(
        [
            [1.0, 0.0, 0.0, 0.0, r.z, -r.y],
            [0.0, 1.0, 0.0, -r.z, 0.0, r.x],
            [0.0, 0.0, 1.0, r.y, -r.x, 0.0],
        ],
        ti.f32,
    )


@ti.func
def contact_projector(n, beta: ti.f32):
    """P = n n^T + beta (I - n n^T): the part of the relative velocity a contact removes."""
    nn = n.outer_product(n)
    return nn + beta * (ti.Matrix.identity(ti.f32, ti.static(n.n)) - nn)


@ti.func
def ball_normal(r):
    """Outward unit normal at offset r from the ball centre (up, +y, for r = 0)."""
    d = r.norm()
    out = ti.Vector.unit(ti.static(r.n), 1, ti.f32)
    if d > 1e-9:
        out = r / d
    return out


@ti.func
def solve_spd(A: ti.template(), b: ti.template()):
    """x with A x = b for a small symmetric positive definite A, by Cholesky (A = L L^T).

    Unrolled at compile time (the 6 x 6 ball system in 3D); a general inverse of that size is
    not in Taichi, and Cholesky needs no pivoting for an SPD matrix.
    """
    n = ti.static(A.n)
    L = ti.Matrix.zero(ti.f32, n, n)
    for j in ti.static(range(n)):
        s = A[j, j]
        for k in ti.static(range(j)):
            s -= L[j, k] * L[j, k]
        L[j, j] = ti.sqrt(ti.max(s, 1e-30))
        for i in ti.static(range(j + 1, n)):
            t = A[i, j]
            for k in ti.static(range(j)):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    y = ti.Vector.zero(ti.f32, n)
    for i in ti.static(range(n)):  # L y = b
        t = b[i]
        for k in ti.static(range(i)):
            t -= L[i, k] * y[k]
        y[i] = t / L[i, i]
    x = ti.Vector.zero(ti.f32, n)
    for ii in ti.static(range(n)):  # L^T x = y
        i = ti.static(n - 1 - ii)
        t = y[i]
        for k in ti.static(range(i + 1, n)):
            t -= L[k, i] * x[k]
        x[i] = t / L[i, i]
    return x


@ti.func
def quat_step(q, w, dt: ti.f32):
    """Unit quaternion (w, x, y, z) after turning at angular velocity w (rad/s) for dt (s):
    q + dt/2 (0, w) q, renormalised (first order; exact for the small angles of a substep to
    well below f32 rounding after renormalisation)."""
    dq = (
        0.5
        * dt
        * ti.math.vec4(
            -w.x * q[1] - w.y * q[2] - w.z * q[3],
            w.x * q[0] + w.y * q[3] - w.z * q[2],
            -w.x * q[3] + w.y * q[0] + w.z * q[1],
            w.x * q[2] - w.y * q[1] + w.z * q[0],
        )
    )
    return (q + dq).normalized()
