"""Validate the MLS-MPM solver against experiments and physical laws.

The command line of the validation package ``experiments/sim_validation/`` (its docstring
lists the checks and the modules): runs the scenes, prints the table of measured against
reference with the verdicts, writes the figures ``docs/figures/sim/validation_*.png`` and,
with ``--write-doc``, the table into docs/sim_validation.md (the 3D one between its own
markers)::

    .venv/bin/python experiments/validate_sim.py            # fine grids (minutes on 2 cores)
    .venv/bin/python experiments/validate_sim.py --coarse   # the test grids (seconds)
    .venv/bin/python experiments/validate_sim.py --dim 3    # the 3D validation (minutes)

``tests/sim/test_validation*.py`` import the package and run the scenes on the coarse grids.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:  # the package sits next to this file (also when imported by path)
    sys.path.insert(0, HERE)

from sim_validation.figures import write_figures, write_inclined_figure  # noqa: E402
from sim_validation.report import (  # noqa: E402
    FIGURES,
    REPO,
    ball_table,
    replace_blocks,
    rows_dam,
    rows_inclined,
    rows_jet,
    rows_tank,
    write_doc,
)
from sim_validation.scene_dam import run_dam_break  # noqa: E402
from sim_validation.scene_inclined import run_inclined_jet  # noqa: E402
from sim_validation.scene_jet import run_jet  # noqa: E402
from sim_validation.scene_tank import run_tank  # noqa: E402
from sim_validation.scenes import FINE_GRIDS, TEST_FLOAT, TEST_GRIDS  # noqa: E402


def main(argv: list[str] | None = None) -> list[tuple[str, ...]]:
    """Run every scene, print the table of measured vs reference, write the figures.

    Args:
        argv: command-line arguments (``--coarse``: the test grids only; ``--out DIR``).

    Returns:
        The table rows (check, reference, measured, tolerance, verdict).
    """
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--coarse", action="store_true", help="the test grids only")
    parser.add_argument("--out", type=Path, default=FIGURES, help="figure directory")
    parser.add_argument(
        "--write-doc",
        action="store_true",
        help="also write the table into docs/sim_validation.md (between its markers)",
    )
    parser.add_argument(
        "--time-step",
        choices=("fixed", "adaptive"),
        default="fixed",
        help="the solver's time stepping in every scene (SolverConfig.time_step)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="CPU threads (0 = all; default all in 2D, 1 in 3D, whose determinism check needs it)",
    )
    parser.add_argument(
        "--dim", type=int, choices=(2, 3), default=2, help="the 2D or the 3D validation"
    )
    parser.add_argument(
        "--record", type=Path, default=None, help="3D: also save the measured scenes (.npz)"
    )
    args = parser.parse_args(argv)
    if args.threads is None:
        args.threads = 1 if args.dim == 3 else 0
    sys.path.append(str(REPO))  # after PYTHONPATH, so a pinned checkout of the solver wins
    import subprocess

    import sim_validation.scenes

    from pearl_fluid.sim import init_taichi

    # the solver's last commit when the run starts (others may commit while it runs)
    solver_commit = subprocess.run(
        ["git", "-C", str(REPO), "log", "-1", "--format=%h", "--", "pearl_fluid/sim"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    init_taichi("cpu", threads=args.threads)
    sim_validation.scenes.TIME_STEP = args.time_step
    if args.dim == 3:
        return main_3d(args, argv, solver_commit)
    start = time.perf_counter()
    if args.coarse:  # exactly the tests' scenes
        dams = [run_dam_break(cells_per_a=TEST_GRIDS["dam_cells_per_a"])]
        tanks = [run_tank(**TEST_FLOAT)]
        jets = [run_jet(cells_per_outlet=TEST_GRIDS["jet_cells_per_outlet"])]
        inclined = [run_inclined_jet(cells_per_outlet=TEST_GRIDS["inclined_cells_per_outlet"])]
    else:
        dams = [run_dam_break(cells_per_a=n) for n in FINE_GRIDS["dam_cells_per_a"]]
        tanks = [run_tank(cells_per_depth=n) for n in FINE_GRIDS["tank_cells_per_depth"]]
        jets = [run_jet(cells_per_outlet=n) for n in FINE_GRIDS["jet"]]
        inclined = [run_inclined_jet(cells_per_outlet=n) for n in FINE_GRIDS["inclined"]]
    rows = rows_dam(dams) + rows_tank(tanks) + rows_jet(jets) + rows_inclined(inclined)
    header = ("check", "reference", "measured", "tolerance", "verdict")
    table = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    table += ["| " + " | ".join(row) + " |" for row in rows]
    print("\n".join(table))
    print("\n".join(ball_table(tanks)))
    write_figures(dams, tanks, jets, args.out)
    write_inclined_figure(inclined, args.out)
    seconds = time.perf_counter() - start
    print(f"\nfigures in {args.out}; total {seconds:.0f} s wall")
    if args.write_doc:
        note = _provenance(argv, seconds, solver_commit)
        write_doc(REPO / "docs" / "sim_validation.md", table, ball_table(tanks), note)
    return rows


def main_3d(args, argv: list[str] | None, solver_commit: str) -> list[tuple[str, ...]]:
    """The 3D validation (``--dim 3``): the tank and flow scenes, table, figure, doc block.

    Args:
        args: the parsed command line.
        argv: the raw arguments (for the provenance line).
        solver_commit: the solver's last commit.

    Returns:
        The table rows (check, reference, measured, tolerance, verdict).
    """
    from sim_validation.figures_3d import write_figure_3d
    from sim_validation.record import save_record
    from sim_validation.report_3d import rows_flow_3d, rows_tank_3d
    from sim_validation.scene_3d import run_tank_3d
    from sim_validation.scene_3d_flow import run_flow_3d
    from sim_validation.scenes import FINE_3D, TEST_3D

    start = time.perf_counter()
    if args.coarse:  # exactly the tests' scenes
        tanks = [run_tank_3d(**TEST_3D["tank"])]
        flows = [run_flow_3d(**TEST_3D["flow"])]
    else:
        tanks = [run_tank_3d(**kw) for kw in FINE_3D["tank"]]
        flows = [run_flow_3d(**kw) for kw in FINE_3D["flow"]]
    rows = rows_tank_3d(tanks) + rows_flow_3d(flows)
    header = ("check", "reference", "measured", "tolerance", "verdict")
    table = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    table += ["| " + " | ".join(row) + " |" for row in rows]
    print("\n".join(table))
    if args.record is not None:
        save_record(args.record, {"tank": tanks, "flow": flows})
    write_figure_3d(tanks, flows, args.out)
    seconds = time.perf_counter() - start
    scenes = "; ".join(
        [f"tank R = {t.radius / t.dx:.0f} dx {t.seconds:.0f} s" for t in tanks]
        + [f"flows {f.cells_per_a} cells/a {f.seconds:.0f} s" for f in flows]
    )
    print(f"\nfigure in {args.out}; total {seconds:.0f} s wall ({scenes}, compilation included)")
    if args.write_doc:
        note = _provenance(argv, seconds, solver_commit, threads=args.threads)
        replace_blocks(REPO / "docs" / "sim_validation.md", {"TABLE3D": [*table, "", note]})
    return rows


def _provenance(
    argv: list[str] | None, seconds: float, solver_commit: str, threads: int | None = None
) -> str:
    """The line under a table: its command, wall time and the solver it ran."""
    import pearl_fluid.sim

    sim_dir = Path(pearl_fluid.sim.__file__).resolve().parent
    where = (
        f"the repository's solver at commit {solver_commit}"
        if sim_dir.is_relative_to(REPO)
        else "a pinned copy of the solver (PYTHONPATH)"
    )
    command = " ".join(["experiments/validate_sim.py", *(argv or sys.argv[1:])])
    cpu = "the 2-core CPU" if threads is None else f"the 2-core CPU ({threads} thread)"
    return f"Produced by `{command}` in {seconds:.0f} s wall on {cpu}, with {where}."


if __name__ == "__main__":
    main()
