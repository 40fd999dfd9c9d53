"""Constitutive models: the Kirchhoff stress of water and jelly particles.

MLS-MPM (Hu et al. 2018) scatters the particle stress to the grid as the affine momentum
``-dt * V0 * (4 / dx^2) * tau``, with ``tau = J * sigma`` the Kirchhoff stress. Both models are
``ti.func``s of per-particle state and per-environment constants, so one kernel handles every
material and every environment's constants without recompiling.

Water (weakly compressible, Tait-like with exponent 1):
    p = K (1 / J - 1),  K = rho0 c^2,      sigma = -p I + mu_v (grad v + grad v^T)
so ``tau = K (J - 1) I + J mu_v (C + C^T)``, with ``C`` the APIC affine matrix (the particle's
velocity-gradient estimate). The sound speed is c = sqrt(K / rho0). Water carries no tension:
the volume ratio ``J`` is capped at 1 after each substep (a splashing jet breaks up instead of
clumping), so p >= 0 everywhere.

Jelly (fixed corotated, Stomakhin et al. 2012), F = R S:
    tau = 2 mu (F - R) F^T + lambda (J - 1) J I,   J = det F,
with (mu, lambda) the Lame parameters of Young's modulus E and Poisson ratio nu (in 2D the
plane-strain ones, the same formulas). Both hold in 2D and 3D (D x D matrices).
"""

import taichi as ti

WATER = 0  # material code of water (see config.MATERIALS)
JELLY = 1  # material code of jelly


@ti.func
def water_stress(J: ti.f32, C, bulk: ti.f32, visc: ti.f32):
    """Kirchhoff stress (Pa) of a water particle: volume ratio J (-), affine C (1/s),
    bulk modulus ``bulk`` (Pa), dynamic viscosity ``visc`` (Pa*s)."""
    eye = ti.Matrix.identity(ti.f32, ti.static(C.n))
    return bulk * (J - 1.0) * eye + J * visc * (C + C.transpose())


@ti.func
def jelly_stress(F, mu: ti.f32, lam: ti.f32):
    """Kirchhoff stress (Pa) of a fixed-corotated jelly particle with deformation gradient F
    and Lame parameters ``mu``, ``lam`` (Pa)."""
    R, _S = ti.polar_decompose(F, ti.f32)
    J = F.determinant()
    eye = ti.Matrix.identity(ti.f32, ti.static(F.n))
    return 2.0 * mu * (F - R) @ F.transpose() + lam * (J - 1.0) * J * eye
