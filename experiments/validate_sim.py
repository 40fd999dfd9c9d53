"""Validate the MLS-MPM solver against experiments and physical laws.

The command line of the validation package ``experiments/sim_validation/`` (its docstring
lists the five checks and the modules): runs the scenes, prints the table of measured against
reference with the verdicts, writes the figures ``docs/figures/sim/validation_*.png`` and,
with ``--write-doc``, the table into docs/sim_validation.md::

    .venv/bin/python experiments/validate_sim.py            # fine grids (minutes on 2 cores)
    .venv/bin/python experiments/validate_sim.py --coarse   # the test grids (seconds)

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
    parser.add_argument("--threads", type=int, default=0, help="CPU threads (0 = all)")
    args = parser.parse_args(argv)
    sys.path.append(str(REPO))  # after PYTHONPATH, so a pinned checkout of the solver wins
    import subprocess

    import sim_validation.scenes

    import pearl_fluid.sim
    from pearl_fluid.sim import init_taichi

    # the solver's last commit when the run starts (others may commit while it runs)
    solver_commit = subprocess.run(
        ["git", "-C", str(REPO), "log", "-1", "--format=%h", "--", "pearl_fluid/sim"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    init_taichi("cpu", threads=args.threads)
    sim_validation.scenes.TIME_STEP = args.time_step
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
        sim_dir = Path(pearl_fluid.sim.__file__).resolve().parent
        where = (
            f"the repository's solver at commit {solver_commit}"
            if sim_dir.is_relative_to(REPO)
            else "a pinned copy of the solver (PYTHONPATH)"
        )
        command = " ".join(["experiments/validate_sim.py", *(argv or sys.argv[1:])])
        note = f"Produced by `{command}` in {seconds:.0f} s wall on the 2-core CPU, with {where}."
        write_doc(REPO / "docs" / "sim_validation.md", table, ball_table(tanks), note)
    return rows


if __name__ == "__main__":
    main()
