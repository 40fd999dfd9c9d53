"""Fixtures of the experiment-script tests: the scripts of experiments/ball_lift/ as modules
(they are scripts, not a package, so they are loaded from their files)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BALL_LIFT = Path(__file__).resolve().parents[2] / "experiments" / "ball_lift"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"ball_lift_{name}", BALL_LIFT / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def compare():
    """experiments/ball_lift/compare.py."""
    return _load("compare")


@pytest.fixture(scope="session")
def common():
    """experiments/ball_lift/common.py."""
    return _load("common")


@pytest.fixture(scope="session")
def stats():
    """experiments/ball_lift/stats.py (needs rliable, the ``study`` extra)."""
    pytest.importorskip("rliable", reason="rliable is the study extra: pip install -e '.[study]'")
    return _load("stats")


@pytest.fixture(scope="session")
def study():
    """experiments/ball_lift/study.py (needs rliable, the ``study`` extra)."""
    pytest.importorskip("rliable", reason="rliable is the study extra: pip install -e '.[study]'")
    return _load("study")


@pytest.fixture(scope="session")
def curves():
    """experiments/ball_lift/curves.py."""
    return _load("curves")


@pytest.fixture(scope="session")
def study_controllers(study):
    """experiments/ball_lift/study_controllers.py (imported by study.py)."""
    from experiments.ball_lift import study_controllers

    return study_controllers
