"""MLS-MPM fluid-rigid solver in Taichi.

Lives here: the data-oriented solver (water and jelly particles, APIC transfers), the two-way
coupled rigid ball, the kinematic tube with its jet emitter, boundaries and rendering helpers.
May import: numpy and taichi only; nothing else of pearl_fluid and never torch. Taichi is
initialised by entry points and test fixtures, never at import time.

Public names: ``SolverConfig``, ``Solver``, ``MATERIALS`` (material name -> code),
``BOUNDARIES`` (boundary kind -> code), ``PARAMS`` (per-environment parameter -> unit),
``init_taichi`` (the one Taichi initialisation of the project; ``Solver`` raises without it),
``taichi_ready``, ``require_taichi`` and ``ensure_taichi`` (init unless a runtime exists, for
command functions also called in-process).
"""

from .config import BOUNDARIES, MATERIALS, PARAMS, SolverConfig
from .runtime import ensure_taichi, init_taichi, require_taichi, taichi_ready
from .solver import Solver

__all__ = [
    "BOUNDARIES",
    "MATERIALS",
    "PARAMS",
    "Solver",
    "SolverConfig",
    "ensure_taichi",
    "init_taichi",
    "require_taichi",
    "taichi_ready",
]
