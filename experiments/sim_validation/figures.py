"""The validation figures: dam-break front, still tank and floating balls, jets, inclined jets
(PNG, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .checks import check_dam_break
from .reference import MARTIN_MOYCE_T_ORIGIN_UNCERTAINTY, RHO_WATER, load_martin_moyce
from .scene_dam import DamBreak
from .scene_inclined import InclinedJet
from .scene_jet import Jet
from .scene_tank import Tank


def write_figures(dams: list[DamBreak], tanks: list[Tank], jets: list[Jet], out: Path) -> None:
    """Write validation_dam_break.png, validation_tank.png and validation_jet.png.

    Args:
        dams: the simulated fronts, coarse to fine (the finest is also drawn shifted).
        tanks: the measured tanks, coarse to fine.
        jets: the measured jets, coarse to fine (the finest gives the snapshot panel).
        out: the figure directory (created when missing).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    T_ref, Z_ref = load_martin_moyce()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.errorbar(
        T_ref,
        Z_ref,
        xerr=MARTIN_MOYCE_T_ORIGIN_UNCERTAINTY,
        fmt="ko",
        ms=4,
        label="Martin & Moyce 1952 (T origin +- 0.2)",
    )
    for d in dams:
        ax.plot(d.T, d.Z, label=f"MLS-MPM, {d.cells_per_a} cells/a")
    d = dams[-1]
    shift = check_dam_break(d, T_ref, Z_ref)["shift"]
    ax.plot(d.T + shift, d.Z, "k--", lw=1, label=f"finest, shifted by {shift:.2f}")
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = z/a")
    ax.set_xlim(0, 3.6)
    ax.set_ylim(1, 5)
    ax.legend(fontsize=8)
    ax.set_title("Dam break: surge front")
    fig.tight_layout()
    fig.savefig(out / "validation_dam_break.png", dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(1, 2, figsize=(9, 4))
    for t in tanks:
        n = round(t.depth / t.dx)
        axs[0].plot(t.p, t.y, "o-", ms=3, label=f"EOS on J, {n} cells/H")
    t = tanks[-1]
    yy = np.linspace(0, t.level, 20)
    axs[0].plot(RHO_WATER * t.g * (t.level - yy), yy, "k--", label="rho g (H - y)")
    axs[0].set_xlabel("p (Pa)")
    axs[0].set_ylabel("y (m)")
    axs[0].legend(fontsize=8)
    axs[0].set_title("Still tank")
    for t in tanks:
        r_dx = t.radius / t.dx
        axs[1].plot(t.ratios, t.fractions, "o-", label=f"free ball, R = {r_dx:.0f} dx")
    axs[1].plot([0, 1], [0, 1], "k--", label="Archimedes")
    axs[1].set_xlabel("ball density / water density")
    axs[1].set_ylabel("submerged area fraction")
    axs[1].legend(fontsize=8)
    axs[1].set_title("Floating balls")
    fig.tight_layout()
    fig.savefig(out / "validation_tank.png", dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(1, 4, figsize=(17, 3.8), width_ratios=(1, 1, 1, 0.8))
    for j in jets:
        n = round(j.width / j.dx)
        axs[0].plot(j.top[:, 0], j.top[:, 1], label=f"head, {n} cells/outlet")
        axs[1].plot(j.force[:, 0], j.force[:, 1] / j.force_ref, label=f"solver, {n} cells")
        axs[1].plot(j.force[:, 0], j.force[:, 2] / j.force_ref, ":", label=f"box balance, {n}")
        for k, style in ((0, "-"), (1, "--")):
            label = f"weight {j.weights[k]} rho q v_b, {n} cells"
            axs[2].plot(j.heights[:, 0], j.heights[:, 1 + k], style, label=label)
    j = jets[-1]
    axs[0].axhline(j.rise_ballistic, color="k", ls="--", label="v^2 / (2g)")
    axs[0].set_xlabel("t (s)")
    axs[0].set_ylabel("height above outlet (m)")
    axs[0].legend(fontsize=7)
    axs[0].set_title(f"Free jet, v = {j.speed} m/s")
    axs[1].axhline(1.0, color="k", ls="--", label="rho q v_b")
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylabel("F / (rho q v_b)")
    axs[1].set_ylim(0, 1.5)
    axs[1].legend(fontsize=7)
    axs[1].set_title("Jet on a fixed ball")
    axs[2].axhline(j.ball_y0, color="k", ls=":", label="release")
    axs[2].set_xlabel("t (s)")
    axs[2].set_ylabel("ball centre y (m)")
    axs[2].legend(fontsize=7)
    axs[2].set_title("Released at t = 0.1 s")
    snap = j.snapshot
    art = axs[3].scatter(
        snap[:, 0], snap[:, 1], s=0.5, c=snap[:, 3], cmap="coolwarm", vmin=-2, vmax=2
    )
    axs[3].add_patch(plt.Circle((j.axis_x, j.ball_y0), j.radius, fill=False, color="k"))
    axs[3].set_aspect("equal")
    axs[3].set_xlim(0.0, 2.0 * j.axis_x)
    axs[3].set_ylim(0.0, 2.0 * j.axis_x)
    axs[3].set_title(f"Fixed ball, t = {j.force[-1, 0]:.2f} s")
    fig.colorbar(art, ax=axs[3], label="v_y (m/s)")
    fig.tight_layout()
    fig.savefig(out / "validation_jet.png", dpi=110)
    plt.close(fig)


def write_inclined_figure(jets: list[InclinedJet], out: Path) -> None:
    """Write validation_inclined_jet.png: the inclined jet against ballistics, and the vertical.

    Args:
        jets: the measured jets, coarse to fine (the finest gives the snapshots).
        out: the figure directory (created when missing).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    j = jets[-1]
    inclined = [e for e in range(j.angles.size) if np.isfinite(j.edge_continuity[e])]
    vertical = [e for e in range(j.angles.size) if not np.isfinite(j.edge_continuity[e])]
    fig, axs = plt.subplots(1, 3, figsize=(15, 4), width_ratios=(1.6, 1, 0.8))
    for e in inclined:
        x0, y0 = j.outlet[e]
        snap = j.snapshots[e]
        speed = np.hypot(snap[:, 2], snap[:, 3])
        art = axs[0].scatter(snap[:, 0], snap[:, 1], s=0.3, c=speed, cmap="viridis")
        axs[0].plot(x0 + j.centre_x, y0 + j.centre_ref[e], "k--", label="ballistic, centre")
        a = np.radians(j.angles[e])
        lip = 0.5 * j.width * np.array([-np.sin(a), np.cos(a)])  # upper lip from the centre, m
        axs[0].plot(
            x0 + lip[0] + j.centre_x, y0 + lip[1] + j.centre_ref[e], "k:", label="upper lip, rigid"
        )
        axs[0].plot(x0 + j.centre_x, y0 + j.centre[e], "r-", lw=1, label="centreline (flux)")
        axs[0].axhline(y0 + j.edge_continuity[e], color="C1", ls="--", label="continuity edge")
        fig.colorbar(art, ax=axs[0], label="|v| (m/s)")
        for jj in jets:
            n = round(jj.width / jj.dx)
            dev = (jj.centre[e] - jj.centre_ref[e]) / jj.width
            keep = jj.centre_ref[e] >= 0.0
            axs[1].plot(jj.centre_x[keep], dev[keep], label=f"{n} cells/outlet")
        x_apex = j.speed**2 * np.sin(2 * a) / (2 * 9.81)
        axs[1].axvline(x_apex, color="k", ls=":", label="apex")
    axs[0].set_aspect("equal")
    axs[0].set_xlim(0.0, 0.5)
    axs[0].set_ylim(0.0, 0.3)
    axs[0].legend(fontsize=7, loc="upper right")
    axs[0].set_title(f"Inclined jet, {j.angles[inclined[0]]:.0f} deg, v = {j.speed} m/s")
    axs[1].axhline(0.0, color="k", lw=0.5)
    axs[1].set_xlabel("x from the nozzle (m)")
    axs[1].set_ylabel("centreline - ballistic (outlet widths)")
    axs[1].legend(fontsize=7)
    axs[1].set_title("Centreline against the parabola")
    for e in vertical:
        snap = j.snapshots[e]
        art = axs[2].scatter(snap[:, 0], snap[:, 1], s=0.3, c=snap[:, 3], cmap="coolwarm")
        axs[2].axhline(j.outlet[e, 1] + j.apex_ballistic[e], color="k", ls="--", label="v^2/(2g)")
        axs[2].set_xlim(j.outlet[e, 0] - 0.12, j.outlet[e, 0] + 0.12)
        axs[2].set_ylim(0.0, 0.32)
        axs[2].set_aspect("equal")
        axs[2].legend(fontsize=7)
        axs[2].set_title("Vertical jet (emitter), end of run")
        fig.colorbar(art, ax=axs[2], label="v_y (m/s)")
    fig.tight_layout()
    fig.savefig(out / "validation_inclined_jet.png", dpi=110)
    plt.close(fig)
