"""ball_lift family: split disjointness, determinism, feasibility (estimate and simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from pearl_fluid.tasks import make_task_family
from pearl_fluid.tasks.ball_lift import NUMERIC_KEYS, ball_weight


@pytest.fixture(scope="module")
def family():
    return make_task_family("ball_lift")


def test_split_is_disjoint_and_deterministic(family) -> None:
    train = family.sample(300, "train", seed=0)
    test = family.sample(300, "test", seed=0)
    assert train == family.sample(300, "train", seed=0)
    assert train[:7] == family.sample(7, "train", seed=0)
    assert all(family.in_train_region(t) for t in train)
    assert not any(family.in_train_region(t) for t in test)
    assert all(t["material"] == "water" for t in train + test)  # jelly is off by default
    for key in NUMERIC_KEYS:  # every parameter is held out in some test tasks
        lo, hi = family.inner(key)
        assert any(not lo <= t[key] <= hi for t in test), key


def test_jelly_in_the_test_split_when_enabled() -> None:
    family = make_task_family({"name": "ball_lift", "test_jelly_prob": 0.5})
    test = family.sample(200, "test", seed=0)
    n_jelly = sum(t["material"] == "jelly" for t in test)
    assert 0.3 * 200 < n_jelly < 0.7 * 200
    assert not any(family.in_train_region(t) for t in test)
    assert all(t["material"] == "water" for t in family.sample(100, "train", seed=0))


def test_every_task_is_feasible_and_in_range(family) -> None:
    for split in ("train", "test"):
        for t in family.sample(200, split, seed=3):
            assert family.feasible(t) and family.feasibility_margin(t) >= 1.0
            for key in NUMERIC_KEYS:
                lo, hi = family.ranges[key]
                assert lo <= t[key] <= hi


def test_oracle_features(family) -> None:
    tasks = family.sample(50, "test", seed=1)
    feats = np.stack([family.oracle_features(t) for t in tasks])
    assert feats.shape == (50, family.oracle_dim) and feats.dtype == np.float32
    assert np.abs(feats).max() <= 1.0 + 1e-6
    np.testing.assert_array_equal(
        feats[:, -1], [1.0 if t["material"] == "jelly" else -1.0 for t in tasks]
    )


def test_bad_configuration() -> None:
    with pytest.raises(ValueError, match="unknown ball_lift range"):
        make_task_family({"name": "ball_lift", "ranges": {"ball_size": (0, 1)}})
    with pytest.raises(ValueError, match="test_band"):
        make_task_family({"name": "ball_lift", "test_band": 0.7})
    impossible = make_task_family({"name": "ball_lift", "ranges": {"ball_density": (5e4, 6e4)}})
    with pytest.raises(ValueError, match="no feasible"):
        impossible.sample(1, "train", seed=0)


def test_feasibility_confirmed_by_simulation(family, taichi_cpu) -> None:
    """The least feasible sampled tasks: with the ball held at the target above the upright
    tube, the jet's mean vertical force exceeds the ball's weight."""
    from tests.envs.shared import vector_env

    pool = family.sample(100, "train", seed=0) + family.sample(100, "test", seed=0)
    tasks = sorted(pool, key=family.feasibility_margin)[:3]
    venv = vector_env()
    solver = venv.sim.solver
    for e, t in enumerate(tasks):
        venv.set_task(e, t)
        solver.reset_env(e)
        solver.set_params(e, seed=100 + e)  # a fixed turbulence sequence
        solver.add_tube(0.5 * venv.sim.domain[0], 0.0, env=e)
        solver.add_ball(
            (0.5 * venv.sim.domain[0], t["target_height"]),
            t["ball_radius"],
            t["ball_density"],
            env=e,
        )
        solver.set_ball_fixed(e, True)
    solver.set_tube_control(np.zeros((3, 2)))
    solver.run(0.4)  # the jet reaches the ball
    forces = []
    for _ in range(8):
        solver.run(0.1)
        forces.append(solver.balls()["force"][:, 1])
    mean_force = np.mean(forces, axis=0)
    weights = np.array([ball_weight(t) for t in tasks])
    assert (mean_force > weights).all(), (mean_force, weights)


@pytest.mark.parametrize(
    ("ranges", "match"),
    [
        ({"gravity": [0.0, 0.0]}, r"gravity must be > 0 \(a magnitude"),
        ({"gravity": [-10.0, -9.0]}, r"gravity must be > 0"),
        ({"ball_radius": [0.0, 0.05]}, r"ball_radius must be > 0"),
        ({"turbulence_amplitude": [-0.1, 0.1]}, r"turbulence_amplitude must be >= 0"),
    ],
)
def test_degenerate_or_impossible_ranges_name_the_cause(ranges, match) -> None:
    from pearl_fluid.tasks.ball_lift import BallLiftFamily

    with pytest.raises(ValueError, match=match):
        BallLiftFamily(ranges=ranges)
