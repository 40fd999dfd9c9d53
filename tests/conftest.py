"""Shared fixtures: a session-wide Taichi runtime on the CPU and deterministic seeding.

Taichi is initialised lazily by the ``taichi_cpu`` fixture, once per test session (never at
import): tests that need kernels request it, the rest of the suite never starts a runtime. A
test that builds a solver (or a BallLift env) without it fails when run alone: the solver
raises instead of starting Taichi itself. Subprocess scripts call ``init_taichi`` first.
GPU tests carry ``@pytest.mark.gpu`` and are skipped when no CUDA device is present.
"""

from __future__ import annotations

import os
import random

import numpy as np
import pytest

# Offline, quiet wandb for every test that reaches the logger.
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("WANDB_SILENT", "true")


def _cuda_available() -> bool:
    try:
        import torch

        return torch.cuda.is_available()
    except ImportError:  # pragma: no cover - torch is a hard dependency
        return False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # The README's commands (tests/test_readme.py) run only when asked for by marker.
    if "readme" not in (config.getoption("markexpr") or ""):
        skip_readme = pytest.mark.skip(reason="the README commands run with -m readme")
        for item in items:
            if "readme" in item.keywords:
                item.add_marker(skip_readme)
    if _cuda_available():
        return
    skip_gpu = pytest.mark.skip(reason="no CUDA GPU on this machine")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip_gpu)


@pytest.fixture(scope="session")
def taichi_cpu():
    """Initialise Taichi once per session on the CPU (x64) backend and return the module.

    Uses all cores by default; tests that need bitwise determinism ask for a separate
    subprocess with ``cpu_max_num_threads=1`` instead of re-initialising this runtime.
    """
    import taichi as ti

    from pearl_fluid.sim.runtime import init_taichi

    init_taichi("cpu")
    yield ti


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, NumPy and torch (when imported) and return a fresh NumPy generator."""
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 - third-party code may still draw from the legacy global RNG
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:  # pragma: no cover
        pass
    return np.random.default_rng(seed)


# The small networks of the learning half gain nothing from more torch threads, and on a
# shared 2-core machine extra threads only contend (measured: 3x slower under load).
_ONE_TORCH_THREAD_DIRS = ("nets", "data", "algos")


@pytest.fixture(autouse=True)
def _one_torch_thread(request: pytest.FixtureRequest):
    """One torch thread for the tests of ``pearl_fluid.nets``, ``data`` and ``algos``."""
    if request.path.parent.name not in _ONE_TORCH_THREAD_DIRS:
        yield
        return
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator, with Python, NumPy and torch global seeds set as well."""
    return seed_everything(0)
