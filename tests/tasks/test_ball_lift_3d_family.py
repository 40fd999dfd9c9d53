"""ball_lift_3d family: registry, the 2D split and ranges, the 3D feasibility check (no solver;
tests/envs/test_ball_lift_3d.py confirms the least feasible tasks by simulation)."""

from __future__ import annotations

import math

import pytest

from pearl_fluid.envs.ball_lift_3d_spec import DEFAULT_TASK_3D
from pearl_fluid.tasks import TaskParams, make_task_family
from pearl_fluid.tasks.ball_lift import DEFAULT_RANGES, NUMERIC_KEYS
from pearl_fluid.tasks.ball_lift_3d import (
    BallLift3DFamily,
    ball_weight_3d,
    hit_fraction,
    jet_force_estimate_3d,
)


@pytest.fixture(scope="module")
def family() -> BallLift3DFamily:
    return make_task_family("ball_lift_3d")


def test_registered_with_the_3d_settings(family) -> None:
    assert isinstance(family, BallLift3DFamily) and family.name == "ball_lift_3d"
    assert family.requires_sim and family.oracle_dim == 11
    assert family.config.field_resolution == (16, 16, 16)
    assert family.domain == (1.0, 1.0, 1.0) and family.ranges == DEFAULT_RANGES
    custom = make_task_family(
        {"name": "ball_lift_3d", "field_resolution": [8, 8, 8], "solver": {"n_grid": 24}}
    )
    assert custom.config.field_resolution == (8, 8, 8)
    assert custom.config.solver_kwargs()["n_grid"] == 24
    with pytest.raises(ValueError, match="field_resolution"):
        make_task_family({"name": "ball_lift_3d", "field_resolution": [32, 32]})


def test_split_is_the_2d_one_and_every_task_is_feasible(family) -> None:
    train = family.sample(200, "train", seed=0)
    test = family.sample(200, "test", seed=0)
    assert train == family.sample(200, "train", seed=0)
    assert train[:5] == family.sample(5, "train", seed=0)
    assert all(t.family == "ball_lift_3d" for t in train)
    assert all(family.in_train_region(t) for t in train)
    assert not any(family.in_train_region(t) for t in test)
    for key in NUMERIC_KEYS:  # every parameter is held out in some test tasks
        lo, hi = family.inner(key)
        assert any(not lo <= t[key] <= hi for t in test), key
    for t in train + test:
        assert family.feasible(t) and family.feasibility_margin(t) >= 1.0
        for key in NUMERIC_KEYS:
            lo, hi = family.ranges[key]
            assert lo <= t[key] <= hi


def test_feasibility_is_the_round_jet_against_the_sphere(family) -> None:
    task = {**DEFAULT_TASK_3D, "turbulence_amplitude": 0.1}  # 3.5 m/s, 4 cm, c* 0.45 m
    h = 1 - math.exp(-(0.05**2) / (2 * (0.1 * (0.45 - 0.12)) ** 2))  # jet axis within r
    assert hit_fraction(task, 0.12) == pytest.approx(h)
    z = 0.45 - 0.05 - 0.12  # ball bottom above the outlet, m
    flux = 1000.0 * 3.5 * math.pi * 0.02**2  # kg/s through the outlet disc
    assert jet_force_estimate_3d(task, 0.12, 0.2) == pytest.approx(
        0.2 * h * flux * math.sqrt(3.5**2 - 2 * 9.81 * z)
    )
    assert ball_weight_3d(task) == pytest.approx(300.0 * 4 / 3 * math.pi * 0.05**3 * 9.81)
    # The env's default task passes; the 2D default ball (1500 kg/m^3) is too heavy for the
    # round jet, and a jet that wanders more misses the ball too often.
    default = TaskParams("ball_lift_3d", DEFAULT_TASK_3D)
    assert family.feasible(default)
    assert not family.feasible(default.replace(ball_density=1500.0))
    assert not family.feasible(default.replace(turbulence_amplitude=0.2))
