"""What the validation scenes share: a CPU solver factory, boundaries and grid presets.

The scene runners (``scene_dam``, ``scene_tank``, ``scene_jet``, ``scene_inclined``, and in 3D
``scene_3d``, ``scene_3d_flow``) build their scenes through ``cpu_solver`` with the public
``pearl_fluid.sim`` API only; the solver is imported when a scene is built, so importing this
package needs neither Taichi nor the solver.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pearl_fluid.sim import Solver

# the two boundary sets of the scenes: a closed wall box, and a box open on every side
WALLS = {"left": "wall", "right": "wall", "bottom": "wall", "top": "wall"}
JET_BOX = {"left": "open", "right": "open", "bottom": "open", "top": "open"}
WALLS_3D = {**WALLS, "front": "wall", "back": "wall"}  # the closed box of the 3D scenes
# the solver's time stepping in every scene (``validate_sim.py --time-step``)
TIME_STEP = "fixed"


def cpu_solver(**config: object) -> Solver:
    """A Solver on the CPU; Taichi must run on the CPU already (``init_taichi("cpu")``).

    Scenes without a moving tube zero the jet and tube-speed defaults, whose allowed ranges
    scale with ``max_speed``.

    Args:
        **config: ``SolverConfig`` fields (SI units, as that class documents); ``arch``
            defaults to ``"cpu"``, ``time_step`` to ``TIME_STEP``, ``jet_speed``,
            ``tube_max_speed`` and ``tube_max_omega`` to 0.

    Returns:
        The solver, empty.
    """
    from pearl_fluid.sim import Solver, SolverConfig

    config.setdefault("arch", "cpu")
    config.setdefault("time_step", TIME_STEP)
    for name in ("jet_speed", "tube_max_speed", "tube_max_omega"):
        config.setdefault(name, 0.0)
    return Solver(SolverConfig(**config))


# grid presets: the tests' coarse scenes, and the script's resolution sweeps
TEST_GRIDS = {"dam_cells_per_a": 10, "jet_cells_per_outlet": 3, "inclined_cells_per_outlet": 3}
# The test's tank: R = 4 dx (below ~3 cells per radius a ball is not resolved) in a narrower
# tank, so the test stays CI-sized; statics do not depend on the tank width.
TEST_FLOAT = {"cells_per_depth": 16, "width": 0.15, "settle": 1.0, "average": 0.4}
FINE_GRIDS = {
    "dam_cells_per_a": (10, 20, 40),
    "tank_cells_per_depth": (8, 16, 24),
    "jet": (3, 6),
    "inclined": (3, 6),
}
# 3D (scene_3d, scene_3d_flow): a 3D solver compiles for about a minute on this CPU and runs
# cheaply, so each preset is one solver per scene and grid. The tests run TEST_3D (two
# compilations); ``validate_sim.py --dim 3`` runs FINE_3D, whose first tank is the tests'
# (the same compiled solver, a longer settling).
TEST_3D = {
    "tank": {"cells_per_radius": 3, "settle": 0.6, "average": 0.3, "samples": 8},
    "flow": {"cells_per_a": 10},
}
FINE_3D = {
    "tank": (
        {"cells_per_radius": 3},
        {"cells_per_radius": 4},
    ),
    "flow": ({"cells_per_a": 10},),
}
