"""Jet emitter maths: a counter-based random generator and the Ornstein-Uhlenbeck turbulence.

The emitter at a tube outlet (or a free-standing one from ``Solver.add_emitter``) releases rows
of particles across the outlet. One row holds ``n = max(1, round(width / s))`` particles
spaced ``h = width / n`` across the outlet, so it spans the outlet exactly, and is released
each time the jet has advanced by ``s = dx / particles_per_cell``. Each emitted particle
carries the rest area ``s * h`` (its mass is density times that), so the mass flux is
exactly ``density * speed * width`` at any outlet width; particles of the fixed area s^2
would make it a staircase in the width (n s instead of width: up to +-14 % over BallLift's
0.03 - 0.05 m at s = 10.4 mm). The rate is ``speed * n / s`` particles per second. The
outlet velocity is the tube's rigid velocity at the outlet plus the jet speed along the
(perturbed) tube axis.

In 3D the outlet is a disc of diameter ``width``: a row is the square lattice of spacing h
across the jet clipped to the disc (n_disc sites), and each particle carries the volume
``s * (pi width^2 / 4) / n_disc``, so the mass flux is exactly density * speed * pi width^2 / 4.

Turbulence: two independent, unit-variance Ornstein-Uhlenbeck processes xi_1, xi_2 per
environment, advanced exactly each substep,
    xi <- xi * exp(-dt / T) + sqrt(1 - exp(-2 dt / T)) * N(0, 1),
perturb the speed, ``speed * (1 + A xi_1)`` (clamped to [0, max_speed]), and the direction,
``angle + A xi_2`` rad, with A the amplitude and T the time scale. In 3D a third process
turns the direction about a second axis across the jet (``normal_quad`` draws the normals).

Random numbers come from a PCG hash of (seed, substep counter, stream), not from Taichi's
per-thread generator, so the draws of an environment depend only on its own seed and history:
bitwise reproducible and identical whether the environment runs alone or in a batch.
"""

import taichi as ti


@ti.func
def pcg_hash(v: ti.u32) -> ti.u32:
    """One round of the PCG hash (O'Neill 2014 / Jarzynski & Olano 2020) of a 32-bit word.

    The arithmetic is modulo 2^32; it runs in 64-bit integers and is masked explicitly so
    that Taichi's debug mode (which checks integer overflow) sees no overflow.
    """
    mask = ti.u64(0xFFFFFFFF)
    state = (ti.cast(v, ti.u64) * ti.u64(747796405) + ti.u64(2891336453)) & mask
    shift = (state >> ti.u64(28)) + ti.u64(4)
    word = (((state >> shift) ^ state) * ti.u64(277803737)) & mask
    return ti.cast((word >> ti.u64(22)) ^ word, ti.u32)


@ti.func
def uniform01(seed: ti.u32, counter: ti.u32, stream: ti.u32) -> ti.f32:
    """A uniform number in (0, 1) that depends only on (seed, counter, stream)."""
    h = pcg_hash(seed ^ pcg_hash(counter ^ pcg_hash(stream ^ ti.u32(0x9E3779B9))))
    # 24 mantissa bits, shifted by half a step so the value is never exactly 0 (log below).
    return (ti.cast(h >> ti.u32(8), ti.f32) + 0.5) * (1.0 / 16777216.0)


@ti.func
def normal_pair(seed: ti.u32, counter: ti.u32) -> ti.math.vec2:
    """Two independent standard normal numbers (Box-Muller) for (seed, counter)."""
    u1 = uniform01(seed, counter, ti.u32(1))
    u2 = uniform01(seed, counter, ti.u32(2))
    r = ti.sqrt(-2.0 * ti.log(u1))
    return ti.math.vec2(r * ti.cos(6.283185307179586 * u2), r * ti.sin(6.283185307179586 * u2))


@ti.func
def normal_quad(seed: ti.u32, counter: ti.u32) -> ti.math.vec4:
    """Four independent standard normal numbers for (seed, counter): the pair of
    ``normal_pair`` and a second Box-Muller pair from streams 3 and 4 (3D turbulence)."""
    first = normal_pair(seed, counter)
    u1 = uniform01(seed, counter, ti.u32(3))
    u2 = uniform01(seed, counter, ti.u32(4))
    r = ti.sqrt(-2.0 * ti.log(u1))
    c, s = ti.cos(6.283185307179586 * u2), ti.sin(6.283185307179586 * u2)
    return ti.math.vec4(first[0], first[1], r * c, r * s)


@ti.func
def ou_step(xi, noise, dt: ti.f32, tau: ti.f32):
    """Exact update of a unit-variance OU process over dt (s) with time scale tau (s)."""
    a = ti.exp(-dt / tau)
    return xi * a + ti.sqrt(ti.max(1.0 - a * a, 0.0)) * noise


@ti.func
def axis(angle: ti.f32) -> ti.math.vec2:
    """Unit vector of a direction at ``angle`` rad from vertical, counter-clockwise positive."""
    return ti.math.vec2(-ti.sin(angle), ti.cos(angle))


@ti.func
def axis3(tilt_z: ti.f32, tilt_x: ti.f32) -> ti.math.vec3:
    """The vertical turned by ``tilt_z`` rad about z (toward -x, as ``axis`` in 2D), then by
    ``tilt_x`` rad about x (toward +z): R_x(tilt_x) R_z(tilt_z) (0, 1, 0)."""
    c = ti.cos(tilt_z)
    return ti.math.vec3(-ti.sin(tilt_z), c * ti.cos(tilt_x), c * ti.sin(tilt_x))


@ti.func
def tilt_omega(tilt_x: ti.f32, rate_z: ti.f32, rate_x: ti.f32) -> ti.math.vec3:
    """Angular velocity (rad/s) of the rotation R_x(tilt_x) R_z(tilt_z) at tilt rates
    (rate_z, rate_x): rate_x x + rate_z R_x(tilt_x) z."""
    return ti.math.vec3(rate_x, -rate_z * ti.sin(tilt_x), rate_z * ti.cos(tilt_x))
