"""Task parameters and the task-family base class.

A *task* is one simulator out of a randomized family: its parameters live in an immutable
``TaskParams`` mapping (plus the family's name and a stable id). A ``TaskFamily`` samples tasks
for a seeded ``"train"`` or held-out ``"test"`` split and builds environments for them.

Subclasses implement three small hooks: ``_sample(n, split, rng)`` (plain dicts of parameter
values), ``make_env(task)`` and ``oracle_features(task)``; the base class validates the
arguments of ``sample`` and wraps the dicts into ``TaskParams``.
"""

from __future__ import annotations

import hashlib
import json
import numbers
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from pearl_fluid.envs.vector import BatchedEnv, SyncBatchedEnv

#: The splits every family accepts: "train" for meta-training, "test" for held-out meta-test.
SPLITS = ("train", "test")

ParamValue = float | int | str | tuple


def _normalize_value(key: str, value: Any) -> ParamValue:
    """Turn a parameter value into an immutable, JSON-able Python scalar or tuple."""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, np.ndarray | Sequence):
        return tuple(_normalize_value(key, v) for v in np.asarray(value).tolist())
    raise TypeError(
        f"task parameter {key!r} has type {type(value).__name__}; allowed: float, int, str or a "
        "sequence of those"
    )


class TaskParams(Mapping[str, ParamValue]):
    """Immutable parameters of one task, plus the family it belongs to.

    Values are floats, ints, strings or tuples of those (NumPy scalars and lists are converted
    on construction). Two ``TaskParams`` are equal when family and values are equal; ``id`` is a
    stable hash of both (the same across processes and machines), handy for file names and logs.

    Args:
        family: registered name of the task family, e.g. ``"ball_lift"``.
        params: parameter name -> value.
    """

    __slots__ = ("_family", "_id", "_params")

    def __init__(self, family: str, params: Mapping[str, Any]) -> None:
        if not isinstance(family, str) or not family:
            raise TypeError(f"TaskParams family must be a non-empty str, got {family!r}")
        if not isinstance(params, Mapping):
            raise TypeError(f"TaskParams params must be a mapping, got {type(params).__name__}")
        clean: dict[str, ParamValue] = {}
        for key in sorted(params):
            if not isinstance(key, str):
                raise TypeError(f"task parameter names must be str, got {key!r}")
            clean[key] = _normalize_value(key, params[key])
        self._family = family
        self._params = clean
        payload = json.dumps({"family": family, "params": clean}, sort_keys=True)
        self._id = hashlib.sha1(payload.encode()).hexdigest()[:12]

    @property
    def family(self) -> str:
        """Name of the family that sampled this task."""
        return self._family

    @property
    def id(self) -> str:
        """Stable 12-hex-digit hash of family and parameter values."""
        return self._id

    def as_dict(self) -> dict[str, ParamValue]:
        """A plain (mutable) copy of the parameters, without the family name."""
        return dict(self._params)

    def replace(self, **changes: Any) -> TaskParams:
        """A new ``TaskParams`` of the same family with some values changed or added."""
        return TaskParams(self._family, {**self._params, **changes})

    def __getitem__(self, key: str) -> ParamValue:
        try:
            return self._params[key]
        except KeyError:
            raise KeyError(
                f"task of family {self._family!r} has no parameter {key!r}; "
                f"it has {sorted(self._params)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._params)

    def __len__(self) -> int:
        return len(self._params)

    def __hash__(self) -> int:
        return hash(self._id)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, TaskParams):
            return self._family == other._family and self._params == other._params
        return NotImplemented

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self._params.items())
        return f"TaskParams({self._family!r}, id={self._id}, {body})"

    def __reduce__(self):
        return (TaskParams, (self._family, self._params))


def check_sample_args(n: int, split: str, seed: int) -> None:
    """Validate the arguments of ``TaskFamily.sample``.

    Raises:
        TypeError / ValueError: naming the culprit and the allowed values.
    """
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise TypeError(f"n must be an int >= 1, got {n!r}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be an int >= 0, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")


class TaskFamily:
    """Base class of a family of tasks (a distribution over simulators).

    Subclasses set ``name`` (class attribute), ``max_episode_steps`` and ``oracle_dim``, and
    implement ``_sample``, ``make_env`` and ``oracle_features``. ``make_vector_env`` defaults to
    a ``SyncBatchedEnv`` over one env per task; a family with a batched simulator overrides it.

    Attributes:
        name: registered family name, stored in every ``TaskParams.family``.
        max_episode_steps: horizon of one episode (transitions), the env truncates there.
        oracle_dim: length P of ``oracle_features(task)``.
        requires_sim: the family's envs step the Taichi simulator (``pearl_fluid.sim``), so
            the entry points initialise Taichi (from the ``sim`` config section) before they
            build an env. False for families of plain NumPy / Gymnasium envs. The entry points
            build the family to ask, before Taichi runs: a family's constructor must not touch
            the simulator (solvers are built in ``make_env`` / ``make_vector_env``).
    """

    name: str = ""
    max_episode_steps: int = 0
    oracle_dim: int = 0
    requires_sim: bool = False

    def sample(self, n: int, split: str = "train", seed: int = 0) -> list[TaskParams]:
        """Draw ``n`` tasks from the train or the held-out test region.

        Deterministic: the same (n, split, seed) always gives the same list, and the first k
        tasks of ``sample(n, ...)`` do not depend on n unless the family documents otherwise.

        Args:
            n: number of tasks, >= 1.
            split: ``"train"`` or ``"test"`` (held-out region, disjoint from train).
            seed: non-negative int seeding the draw.

        Returns:
            ``n`` ``TaskParams`` of this family.
        """
        check_sample_args(n, split, seed)
        # Mix the split into the seed so train and test draws are independent streams.
        rng = np.random.default_rng([int(seed), SPLITS.index(split), 0x7A5C])
        raw = self._sample(int(n), split, rng)
        if len(raw) != n:
            raise RuntimeError(f"{type(self).__name__}._sample returned {len(raw)} tasks, not {n}")
        return [r if isinstance(r, TaskParams) else TaskParams(self.name, r) for r in raw]

    def _sample(self, n: int, split: str, rng: np.random.Generator) -> list[Mapping[str, Any]]:
        """Draw ``n`` parameter dicts for ``split`` from ``rng`` (subclass hook)."""
        raise TypeError(f"{type(self).__name__} must implement _sample(n, split, rng)")

    def make_env(self, task: TaskParams) -> gym.Env:
        """A Gymnasium env simulating ``task`` (it also has ``set_task``)."""
        raise TypeError(f"{type(self).__name__} must implement make_env(task)")

    def make_vector_env(self, tasks: Sequence[TaskParams]) -> BatchedEnv:
        """A batched env with one environment per task (index i simulates ``tasks[i]``).

        Args:
            tasks: non-empty sequence of tasks of this family.

        Returns:
            A ``BatchedEnv`` with ``num_envs == len(tasks)``.
        """
        tasks = self.check_tasks(tasks)
        return SyncBatchedEnv([self.make_env(t) for t in tasks])

    def oracle_features(self, task: TaskParams) -> np.ndarray:
        """Task parameters normalized to about [-1, 1], float32 of shape (oracle_dim,)."""
        raise TypeError(f"{type(self).__name__} must implement oracle_features(task)")

    def check_task(self, task: Any) -> TaskParams:
        """Return ``task`` if it is a ``TaskParams`` of this family, else raise."""
        if not isinstance(task, TaskParams):
            raise TypeError(f"expected a TaskParams of family {self.name!r}, got {task!r}")
        if task.family != self.name:
            raise ValueError(f"task of family {task.family!r} given to family {self.name!r}")
        return task

    def check_tasks(self, tasks: Sequence[TaskParams]) -> list[TaskParams]:
        """Validate a non-empty sequence of tasks of this family and return it as a list."""
        if isinstance(tasks, TaskParams) or not isinstance(tasks, Sequence) or not tasks:
            raise ValueError(f"tasks must be a non-empty sequence of TaskParams, got {tasks!r}")
        return [self.check_task(t) for t in tasks]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
