"""TaskParams (immutability, id, equality) and TaskFamily.sample argument checking."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from pearl_fluid.tasks import TaskFamily, TaskParams, make_task_family


def test_task_params_is_an_immutable_mapping_with_stable_id() -> None:
    t = TaskParams("fam", {"b": np.float32(0.5), "a": 3, "name": "water", "v": [1, 2.5]})
    assert t.family == "fam"
    assert dict(t) == {"a": 3, "b": 0.5, "name": "water", "v": (1, 2.5)}
    assert type(t["b"]) is float and type(t["a"]) is int
    assert t.as_dict() == dict(t)
    with pytest.raises(TypeError):
        t["a"] = 4  # type: ignore[index]
    # Same content, other insertion order: equal, same hash and id; pickles round-trip.
    u = TaskParams("fam", {"v": (1, 2.5), "name": "water", "a": 3, "b": 0.5})
    assert t == u and hash(t) == hash(u) and t.id == u.id
    assert pickle.loads(pickle.dumps(t)) == t
    # A hard-coded id pins the hash across processes and releases (sha1 of canonical JSON).
    assert TaskParams("fam", {"a": 1}).id == "f2ffb0e67eaf"
    assert TaskParams("fam", {"a": 1}) != TaskParams("other", {"a": 1})
    assert t.replace(a=4)["a"] == 4 and t["a"] == 3
    with pytest.raises(KeyError, match="no parameter 'zz'"):
        t["zz"]


def test_task_params_rejects_bad_values() -> None:
    with pytest.raises(TypeError, match="'x'"):
        TaskParams("fam", {"x": object()})
    with pytest.raises(TypeError, match="family"):
        TaskParams("", {"x": 1})


@pytest.mark.parametrize(
    ("n", "split", "seed", "exc"),
    [
        (0, "train", 0, ValueError),
        (2.0, "train", 0, TypeError),
        (2, "val", 0, ValueError),
        (2, "train", -1, ValueError),
        (2, "train", 1.5, TypeError),
    ],
)
def test_sample_rejects_bad_arguments(n, split, seed, exc) -> None:
    family = make_task_family("point_goal")
    with pytest.raises(exc):
        family.sample(n, split, seed)


def test_family_checks_task_family_name() -> None:
    family = make_task_family("point_goal")
    with pytest.raises(ValueError, match="family 'gym'"):
        family.make_env(TaskParams("gym", {"env_id": "Pendulum-v1"}))
    with pytest.raises(TypeError):
        family.make_env({"goal_x": 1.0, "goal_y": 0.0})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="non-empty"):
        family.make_vector_env([])


def test_base_class_hooks_name_the_missing_method() -> None:
    class Half(TaskFamily):
        name = "half"

    with pytest.raises(TypeError, match="_sample"):
        Half().sample(1, "train", 0)


def test_families_declare_whether_they_need_the_simulator() -> None:
    assert TaskFamily.requires_sim is False
    assert make_task_family("point_goal").requires_sim is False
    assert make_task_family({"name": "gym", "env_id": "Pendulum-v1"}).requires_sim is False
    assert make_task_family("ball_lift").requires_sim is True
