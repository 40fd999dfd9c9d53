"""The 3D validation figure: collapse, still tank, spheres, inclined jet, collision (PNG, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .checks import check_dam_break
from .reference import (
    FIXED_BALL_TOL,
    MARTIN_MOYCE_T_ORIGIN_UNCERTAINTY,
    RHO_WATER,
    load_martin_moyce,
)
from .scene_3d import Tank3D
from .scene_3d_flow import Flow3D


def write_figure_3d(tanks: list[Tank3D], flows: list[Flow3D], out: Path) -> Path:
    """Write validation_3d.png (six panels) into ``out``.

    Args:
        tanks: the measured 3D tanks, coarse to fine.
        flows: the measured 3D flows, coarse to fine (the finest gives the snapshot).
        out: the figure directory (created when missing).

    Returns:
        The path of the PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, axs = plt.subplots(2, 3, figsize=(16, 9))
    T_ref, Z_ref = load_martin_moyce()
    ax = axs[0, 0]
    ax.errorbar(
        T_ref,
        Z_ref,
        xerr=MARTIN_MOYCE_T_ORIGIN_UNCERTAINTY,
        fmt="ko",
        ms=4,
        label="Martin & Moyce 1952 (T origin +- 0.2)",
    )
    for f in flows:
        ax.plot(f.T, f.Z, label=f"3D MLS-MPM, {f.cells_per_a} cells/a")
    f = flows[-1]
    shift = check_dam_break(f, T_ref, Z_ref)["shift"]
    ax.plot(f.T + shift, f.Z, "k--", lw=1, label=f"shifted by {shift:.2f}")
    ax.set(xlabel="T = t sqrt(2g/a)", ylabel="Z = z/a", xlim=(0, 3.6), ylim=(1, 5))
    ax.set_title("Column collapse spanning the channel")
    ax.legend(fontsize=7)

    ax = axs[0, 1]
    for t in tanks:
        scale = RHO_WATER * t.g * t.level  # the floor's hydrostatic pressure, Pa
        label = f"EOS on J, {round(t.depth / t.dx)} cells/H"
        ax.plot(t.p / scale, t.y / t.level, "o-", ms=3, label=label)
    ax.plot([1.0, 0.0], [0.0, 1.0], "k--", label="rho g (H - y)")
    ax.set(xlabel="p / (rho g H)", ylabel="y / H", xlim=(0, 1.05), ylim=(0, 1.05))
    ax.set_title("Still 3D tank (H from the water volume)")
    ax.legend(fontsize=7)

    ax = axs[0, 2]
    for t in tanks:
        ax.plot(t.ratios, t.fractions, "o-", label=f"free sphere, R = {t.radius / t.dx:.0f} dx")
    ax.plot([0, 1], [0, 1], "k--", label="Archimedes")
    for t in tanks:
        n = t.radius / t.dx
        for sub, force in zip(t.fixed_submersion, t.fixed_force, strict=True):
            ax.annotate(
                f"fixed {'half' if sub <= 0.5 else 'full'}, R = {n:.0f} dx: {force:.2f} x",
                (0.05, 0.95 - 0.06 * len(ax.texts)),
                xycoords="axes fraction",
                fontsize=7,
            )
    ax.set(xlabel="sphere density / water density", ylabel="submerged volume fraction")
    ax.set_title(f"Spheres (fixed: force over rho g V_sub, band +-{FIXED_BALL_TOL})")
    ax.legend(fontsize=7, loc="lower right")

    ax = axs[1, 0]
    snap = f.snapshots["inclined"]
    x0, y0 = 0.5 * f.a, f.nozzle_y
    speed = np.linalg.norm(snap[:, 3:6], axis=1)
    art = ax.scatter(snap[:, 0], snap[:, 1], s=0.3, c=speed, cmap="viridis")
    ax.plot(x0 + f.centre_x, y0 + f.centre_ref, "k--", label="ballistic, centre")
    ax.plot(x0 + f.centre_x, y0 + f.centre, "r-", lw=1, label="centreline (mass flux)")
    ax.set(xlabel="x (m)", ylabel="y (m)", xlim=(0, 6 * f.a), ylim=(0, 3 * f.a), aspect="equal")
    ax.set_title(f"Inclined jet {f.angle:.0f} deg, v = {f.speed} m/s (side view)")
    ax.legend(fontsize=7, loc="upper right")
    fig.colorbar(art, ax=ax, label="|v| (m/s)", shrink=0.7)

    ax = axs[1, 1]
    for g in flows:
        n = round(g.width / g.dx)
        ax.plot(g.centre_x, g.mass_flux, "o-", ms=3, label=f"mass / (rho q), {n} cells")
        ax.plot(g.centre_x, g.momentum_flux, "s:", ms=3, label=f"x-momentum / (rho q u), {n}")
    ax.axvline(f.speed**2 * np.sin(2 * np.radians(f.angle)) / (2 * 9.81), color="k", ls=":")
    ax.axhline(1.0, color="k", lw=0.5)
    ax.set(xlabel="x from the nozzle (m)", ylabel="flux / reference", ylim=(0.8, 1.1))
    ax.set_title("Inclined jet: fluxes through planes (apex dotted)")
    ax.legend(fontsize=7)

    ax = axs[1, 2]
    for g in flows:
        t_c = g.collision_t[1:]
        dP = np.linalg.norm(g.momentum[1:] - g.momentum[0], axis=1) / np.linalg.norm(g.momentum[0])
        dL = np.linalg.norm(g.angular[1:] - g.angular[0], axis=1) / np.linalg.norm(g.angular[0])
        L0 = g.angular_no_spin[0]
        dLo = np.linalg.norm(g.angular_no_spin[1:] - L0, axis=1) / np.linalg.norm(L0)
        ax.semilogy(t_c, np.maximum(dP, 1e-12), "o-", label="momentum")
        ax.semilogy(t_c, np.maximum(dL, 1e-12), "s-", label="angular momentum (APIC spin)")
        ax.semilogy(t_c, np.maximum(dLo, 1e-12), "^:", label="angular, without the spin")
        given = 1 - np.linalg.norm(g.ball_momentum, axis=1) / np.linalg.norm(g.ball_momentum[0])
        ax.semilogy(t_c, np.maximum(given[1:], 1e-12), "k--", label="sphere's P given")
    ax.set(xlabel="t (s)", ylabel="relative change")
    ax.set_title("Zero-gravity collision: totals of fluid + sphere")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "validation_3d.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
