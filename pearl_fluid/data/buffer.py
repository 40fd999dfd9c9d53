"""Multi-task replay buffer: one preallocated ring buffer per task, typed batches.

Storage is one array per field with a leading task axis, allocated once at construction:
``obs`` and ``next_obs`` (num_tasks, capacity, D) in ``obs_dtype`` (float32 by default,
float16 halves the footprint of image-like observations), ``actions`` (num_tasks, capacity, A)
float32, ``rewards`` (num_tasks, capacity) float32, ``terminals`` (num_tasks, capacity) bool and
``episode_ends`` (num_tasks, capacity) bool (the last transition of an episode: terminated,
truncated by the time limit or cut by the collection budget). The footprint is logged at
construction and available as :attr:`MultiTaskReplayBuffer.nbytes`.

Ring semantics are exact: task ``t`` writes at ``ptr[t]`` and wraps around; once full, each new
transition overwrites the oldest one. An ``add`` of more rows than the capacity keeps the last
``capacity`` rows.

PEARL keeps two of these: the RL buffer (all data of a task, sampled for the SAC losses) and
the encoder buffer (cleared with :meth:`clear` before each new collection, so the context
holds data of the current policy). Sampling follows oyster: uniform with replacement over
a task's stored transitions, both for RL batches and for context (``recent=True`` instead
takes the last ``n`` transitions in order of arrival). Context rows are always one-step
transitions.

n-step batches (``sample(..., n_step=n, discount=gamma)``, ``algo.n_step``) walk forward in the
task's ring from each sampled row ``t`` and return, per row,

    R = sum_{k<m} gamma^k r_{t+k},  s' = s'_{t+m-1},  d = d_{t+m-1},  discount = gamma^m,

where ``m <= n`` stops early at the first episode end (a terminal stops the sum and, through
``d``, the bootstrap; a truncation only the sum) and at the newest stored row (the ring's write
position, which the walk never crosses into older data). With ``n = 1`` this is the stored
transition itself; ``sample`` then returns exactly what it always did.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch

logger = logging.getLogger(__name__)

_FIELDS = ("obs", "actions", "rewards", "next_obs", "terminals", "episode_ends")
MAX_N_STEP = 100  # the largest n of an n-step batch (algo.n_step)


class TransitionBatch(NamedTuple):
    """A batch of transitions from T tasks, B per task (float32 tensors).

    Attributes:
        obs: observations, shape (T, B, D).
        actions: actions, shape (T, B, A).
        rewards: rewards, shape (T, B, 1).
        next_obs: next observations, shape (T, B, D).
        terminals: 1.0 where the episode terminated (not truncated), shape (T, B, 1).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    terminals: torch.Tensor


class NStepBatch(NamedTuple):
    """A batch of n-step transitions from T tasks, B per task (float32 tensors): row ``t`` sums
    the ``m <= n`` rewards from ``t`` and bootstraps from the state ``m`` steps ahead (module
    docstring).

    Attributes:
        obs: observations ``s_t``, shape (T, B, D).
        actions: actions ``a_t``, shape (T, B, A).
        rewards: ``sum_{k<m} gamma^k r_{t+k}`` (unscaled), shape (T, B, 1).
        next_obs: ``s'_{t+m-1}``, the state to bootstrap from, shape (T, B, D).
        terminals: 1.0 where ``t+m-1`` terminated (no bootstrap), shape (T, B, 1).
        discounts: the bootstrap discount ``gamma^m``, shape (T, B, 1).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    terminals: torch.Tensor
    discounts: torch.Tensor


def _positive_int(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return int(value)


class MultiTaskReplayBuffer:
    """Per-task ring buffers of transitions.

    Args:
        num_tasks: number of tasks (ids ``0 .. num_tasks - 1``).
        obs_dim: ``D``, flat observation width.
        action_dim: ``A``.
        capacity_per_task: transitions kept per task.
        obs_dtype: storage dtype of observations (a NumPy floating dtype).
    """

    def __init__(
        self,
        num_tasks: int,
        obs_dim: int,
        action_dim: int,
        capacity_per_task: int,
        obs_dtype: np.dtype | type = np.float32,
    ) -> None:
        self.num_tasks = _positive_int(num_tasks, "num_tasks")
        self.obs_dim = _positive_int(obs_dim, "obs_dim")
        self.action_dim = _positive_int(action_dim, "action_dim")
        self.capacity = _positive_int(capacity_per_task, "capacity_per_task")
        self.obs_dtype = np.dtype(obs_dtype)
        if not np.issubdtype(self.obs_dtype, np.floating):
            raise TypeError(f"obs_dtype must be a floating dtype, got {self.obs_dtype}")
        t, c = self.num_tasks, self.capacity
        self.obs = np.zeros((t, c, self.obs_dim), dtype=self.obs_dtype)
        self.next_obs = np.zeros((t, c, self.obs_dim), dtype=self.obs_dtype)
        self.actions = np.zeros((t, c, self.action_dim), dtype=np.float32)
        self.rewards = np.zeros((t, c), dtype=np.float32)
        self.terminals = np.zeros((t, c), dtype=bool)
        self.episode_ends = np.zeros((t, c), dtype=bool)
        self._size = np.zeros(t, dtype=np.int64)  # stored transitions per task
        self._ptr = np.zeros(t, dtype=np.int64)  # next write position per task
        logger.info(
            "MultiTaskReplayBuffer: %d tasks x %d transitions (obs %d %s, action %d): %.1f MiB",
            t,
            c,
            self.obs_dim,
            self.obs_dtype,
            self.action_dim,
            self.nbytes / 2**20,
        )

    # ----------------------------------------------------------------------------- bookkeeping
    @property
    def nbytes(self) -> int:
        """Bytes held by the preallocated arrays."""
        return int(sum(getattr(self, f).nbytes for f in _FIELDS))

    def size(self, task: int) -> int:
        """Number of transitions stored for ``task``."""
        return int(self._size[self._check_task(task)])

    def clear(self, task: int | None = None) -> None:
        """Forget the transitions of ``task`` (all tasks when ``None``); memory is kept."""
        if task is None:
            self._size[:] = 0
            self._ptr[:] = 0
        else:
            t = self._check_task(task)
            self._size[t] = 0
            self._ptr[t] = 0

    def _check_task(self, task: int) -> int:
        if isinstance(task, bool) or not isinstance(task, (int, np.integer)):
            raise TypeError(f"task id must be an int, got {type(task).__name__}")
        if not 0 <= task < self.num_tasks:
            raise ValueError(f"unknown task id {task}: allowed 0 .. {self.num_tasks - 1}")
        return int(task)

    def _check_task_ids(self, task_ids: Sequence[int]) -> np.ndarray:
        ids = np.asarray(task_ids)
        if ids.ndim != 1 or ids.size == 0 or not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"task_ids must be a non-empty 1-D sequence of ints, got {task_ids!r}")
        bad = ids[(ids < 0) | (ids >= self.num_tasks)]
        if bad.size:
            raise ValueError(
                f"unknown task id(s) {bad.tolist()}: allowed 0 .. {self.num_tasks - 1}"
            )
        empty = ids[self._size[ids] == 0]
        if empty.size:
            raise ValueError(f"task(s) {sorted(set(empty.tolist()))} hold no transitions")
        return ids.astype(np.int64)

    # ------------------------------------------------------------------------------- writing
    def add(
        self,
        task: int,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminals: np.ndarray,
        episode_ends: np.ndarray | None = None,
    ) -> None:
        """Append N transitions of one task.

        Args:
            task: task id.
            obs: shape (N, D).
            actions: shape (N, A).
            rewards: shape (N,) (or (N, 1)).
            next_obs: shape (N, D).
            terminals: shape (N,) (or (N, 1)), true where the episode terminated.
            episode_ends: shape (N,) (or (N, 1)), true at the last transition of an episode
                (terminated or truncated); a terminal always ends its episode. ``None``: the
                N rows are one episode (or the end of one), i.e. only the last row ends it,
                which is how the trainer stores a trajectory per call.
        """
        t = self._check_task(task)
        obs = np.asarray(obs)
        n = obs.shape[0] if obs.ndim == 2 else -1
        expected = {
            "obs": (n, self.obs_dim),
            "actions": (n, self.action_dim),
            "rewards": (n,),
            "next_obs": (n, self.obs_dim),
            "terminals": (n,),
            "episode_ends": (n,),
        }
        if episode_ends is None:
            episode_ends = np.zeros(max(n, 0), dtype=bool)
            episode_ends[-1:] = True
        given = {
            "obs": obs,
            "actions": np.asarray(actions),
            "rewards": np.asarray(rewards),
            "next_obs": np.asarray(next_obs),
            "terminals": np.asarray(terminals),
            "episode_ends": np.asarray(episode_ends),
        }
        for key in ("rewards", "terminals", "episode_ends"):
            if given[key].ndim == 2 and given[key].shape[1] == 1:
                given[key] = given[key][:, 0]
        for key, shape in expected.items():
            if n < 0 or given[key].shape != shape:
                raise ValueError(
                    f"add(): {key} has shape {given[key].shape}, expected {shape} "
                    f"(N, D={self.obs_dim}, A={self.action_dim})"
                )
        for key in ("obs", "actions", "rewards", "next_obs"):
            if not np.all(np.isfinite(given[key])):
                raise ValueError(f"add(): {key} holds non-finite values")
        if n == 0:
            return
        if n > self.capacity:  # only the last `capacity` rows survive a full wrap
            given = {k: v[-self.capacity :] for k, v in given.items()}
            self._ptr[t] = (self._ptr[t] + n - self.capacity) % self.capacity
            n = self.capacity
        pos = (self._ptr[t] + np.arange(n)) % self.capacity
        self.obs[t, pos] = given["obs"]
        self.actions[t, pos] = given["actions"]
        self.rewards[t, pos] = given["rewards"]
        self.next_obs[t, pos] = given["next_obs"]
        self.terminals[t, pos] = given["terminals"].astype(bool)
        self.episode_ends[t, pos] = given["episode_ends"].astype(bool) | self.terminals[t, pos]
        self._ptr[t] = (self._ptr[t] + n) % self.capacity
        self._size[t] = min(self._size[t] + n, self.capacity)

    # ------------------------------------------------------------------------------ sampling
    def _indices(
        self, ids: np.ndarray, n: int, generator: np.random.Generator, recent: bool
    ) -> np.ndarray:
        """Row indices (T, n) into each task's ring."""
        sizes = self._size[ids]
        if recent:
            short = ids[sizes < n]
            if short.size:
                raise ValueError(
                    f"recent context of {n} transitions: task(s) {short.tolist()} hold fewer"
                )
            # The last n rows written, oldest first: ptr - n .. ptr - 1 (mod capacity).
            return (self._ptr[ids][:, None] - n + np.arange(n)[None, :]) % self.capacity
        if not isinstance(generator, np.random.Generator):
            raise TypeError(
                f"generator must be a numpy.random.Generator, got {type(generator).__name__}"
            )
        # Uniform with replacement over the stored rows of each task (oyster's random_batch).
        # While a ring is not full its rows are 0 .. size-1; once full, all rows are valid.
        u = generator.random((ids.size, n))
        return (u * sizes[:, None]).astype(np.int64)

    def _flat_rows(self, ids: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Rows of the task-flattened arrays ``(num_tasks * capacity, ...)``, flattened (T * n,):
        one ``np.take`` per field then gathers the whole batch (several times faster than
        indexing with the ``(ids, idx)`` pair)."""
        return (idx + (ids * self.capacity)[:, None]).ravel()

    def _take(self, name: str, rows: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``field[rows]`` of the task-flattened field ``name`` (into ``out`` when given)."""
        arr = getattr(self, name)
        flat = arr.reshape(self.num_tasks * self.capacity, *arr.shape[2:])
        if out is None:
            return np.take(flat, rows, axis=0)
        if flat.dtype == out.dtype:
            return np.take(flat, rows, axis=0, out=out)
        out[...] = np.take(flat, rows, axis=0)
        return out

    def sample(
        self,
        task_ids: Sequence[int],
        batch_size: int,
        generator: np.random.Generator,
        device: str | torch.device = "cpu",
        n_step: int = 1,
        discount: float | None = None,
    ) -> TransitionBatch | NStepBatch:
        """Sample ``batch_size`` transitions from each listed task.

        Args:
            task_ids: T task ids (repeats allowed).
            batch_size: ``B``.
            generator: NumPy generator (the only randomness used; the same draws for every
                ``n_step``).
            device: torch device of the returned tensors.
            n_step: ``n`` of n-step returns (module docstring); 1 = one-step transitions.
            discount: ``gamma`` of the n-step sum (required when ``n_step > 1``).

        Returns:
            A :class:`TransitionBatch` (``n_step = 1``) or :class:`NStepBatch` of float32
            tensors shaped (T, B, ...).
        """
        ids = self._check_task_ids(task_ids)
        b = _positive_int(batch_size, "batch_size")
        n_step = _positive_int(n_step, "n_step")
        if n_step > MAX_N_STEP:
            raise ValueError(f"n_step must be <= {MAX_N_STEP}, got {n_step}")
        if n_step > 1 and (discount is None or not 0.0 <= discount <= 1.0):
            raise ValueError(f"n_step={n_step} needs a discount in [0, 1], got {discount!r}")
        idx = self._indices(ids, b, generator, recent=False)
        rows = self._flat_rows(ids, idx)
        t = ids.size

        def _t(x: np.ndarray, *shape: int) -> torch.Tensor:
            x = x.astype(np.float32, copy=False).reshape(t, b, *shape)
            return torch.from_numpy(x).to(device)

        if n_step == 1:
            return TransitionBatch(
                obs=_t(self._take("obs", rows), self.obs_dim),
                actions=_t(self._take("actions", rows), self.action_dim),
                rewards=_t(self._take("rewards", rows), 1),
                next_obs=_t(self._take("next_obs", rows), self.obs_dim),
                terminals=_t(self._take("terminals", rows), 1),
            )
        returns, last, steps = self._n_step(ids, idx, n_step, float(discount))
        return NStepBatch(
            obs=_t(self._take("obs", rows), self.obs_dim),
            actions=_t(self._take("actions", rows), self.action_dim),
            rewards=_t(returns, 1),
            next_obs=_t(self._take("next_obs", last), self.obs_dim),
            terminals=_t(self._take("terminals", last), 1),
            discounts=_t(float(discount) ** steps.astype(np.float64), 1),
        )

    def _n_step(
        self, ids: np.ndarray, idx: np.ndarray, n_step: int, discount: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The n-step walk from the rows ``idx`` (T, B) of the tasks ``ids`` (module docstring).

        Returns:
            (discounted reward sums (T * B,) float64, flat rows of the last transition summed
            (T * B,), steps summed ``m`` (T * B,) in 1 .. n_step).
        """
        cap = self.capacity
        base = (ids * cap)[:, None]
        newest = ((self._ptr[ids] - 1) % cap)[:, None]  # never walk past it into older data
        flat_r = self.rewards.reshape(-1)
        flat_end = self.episode_ends.reshape(-1)
        returns = np.zeros(idx.shape, dtype=np.float64)
        last = idx.copy()
        steps = np.zeros(idx.shape, dtype=np.int64)
        alive = np.ones(idx.shape, dtype=bool)
        for k in range(n_step):
            pos = (idx + k) % cap
            flat = (pos + base).ravel()
            r = flat_r[flat].reshape(idx.shape).astype(np.float64)
            returns += np.where(alive, discount**k * r, 0.0)
            last = np.where(alive, pos, last)
            steps += alive
            alive &= ~(flat_end[flat].reshape(idx.shape) | (pos == newest))
            if not alive.any():
                break
        return returns.ravel(), (last + base).ravel(), steps.ravel()

    def sample_context(
        self,
        task_ids: Sequence[int],
        n: int,
        generator: np.random.Generator,
        device: str | torch.device = "cpu",
        include_next_obs: bool = False,
        recent: bool = False,
    ) -> torch.Tensor:
        """A context of ``n`` transitions per task for the encoder.

        Features are concatenated in the order ``[obs, action, reward(, next_obs)]`` with the
        raw (unscaled) reward, as in oyster.

        Args:
            task_ids: T task ids.
            n: transitions per task.
            generator: NumPy generator (unused when ``recent``).
            device: torch device of the result.
            include_next_obs: append ``next_obs`` (PEARL's ``use_next_obs_in_context``).
            recent: take the last ``n`` transitions of each task instead of a uniform sample.

        Returns:
            float32 tensor of shape (T, n, D + A + 1 [+ D]).
        """
        ids = self._check_task_ids(task_ids)
        n = _positive_int(n, "n")
        rows = self._flat_rows(ids, self._indices(ids, n, generator, recent=recent))
        d, a = self.obs_dim, self.action_dim
        # Gathered straight into the feature columns of one preallocated array.
        out = np.empty((rows.size, 2 * d + a + 1 if include_next_obs else d + a + 1), np.float32)
        self._take("obs", rows, out[:, :d])
        self._take("actions", rows, out[:, d : d + a])
        self._take("rewards", rows, out[:, d + a])
        if include_next_obs:
            self._take("next_obs", rows, out[:, d + a + 1 :])
        return torch.from_numpy(out.reshape(ids.size, n, -1)).to(device)

    # ---------------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, np.ndarray | int]:
        """Everything needed to restore the buffer, as plain NumPy arrays and ints."""
        state: dict[str, np.ndarray | int] = {f: getattr(self, f).copy() for f in _FIELDS}
        state.update(
            size=self._size.copy(),
            ptr=self._ptr.copy(),
            num_tasks=self.num_tasks,
            obs_dim=self.obs_dim,
            action_dim=self.action_dim,
            capacity_per_task=self.capacity,
        )
        return state

    def load_state_dict(self, state: dict[str, np.ndarray | int]) -> None:
        """Restore from :meth:`state_dict`.

        A state written before ``episode_ends`` was stored gets it inferred: a row ends its
        episode where it terminated, where its ``next_obs`` is not the next row's ``obs`` (the
        trainer's trajectories chain them exactly) and at the newest row.

        Raises:
            ValueError: if the state comes from a buffer of a different shape.
        """
        infer_ends = "episode_ends" not in state
        fields = [f for f in _FIELDS if not (infer_ends and f == "episode_ends")]
        missing = [k for k in (*fields, "size", "ptr") if k not in state]
        if missing:
            raise ValueError(f"buffer state is missing {missing}")
        for key, mine in (
            ("num_tasks", self.num_tasks),
            ("obs_dim", self.obs_dim),
            ("action_dim", self.action_dim),
            ("capacity_per_task", self.capacity),
        ):
            if key in state and int(state[key]) != mine:
                raise ValueError(f"buffer state has {key}={int(state[key])}, this buffer {mine}")
        for f in fields:
            arr = np.asarray(state[f])
            if arr.shape != getattr(self, f).shape:
                raise ValueError(
                    f"buffer state field {f} has shape {arr.shape}, "
                    f"expected {getattr(self, f).shape}"
                )
        size = np.asarray(state["size"], dtype=np.int64)
        ptr = np.asarray(state["ptr"], dtype=np.int64)
        if size.shape != (self.num_tasks,) or ptr.shape != (self.num_tasks,):
            raise ValueError(f"buffer state size/ptr must have shape ({self.num_tasks},)")
        if np.any((size < 0) | (size > self.capacity) | (ptr < 0) | (ptr >= self.capacity)):
            raise ValueError(f"buffer state size/ptr out of range 0 .. {self.capacity}")
        for f in fields:
            getattr(self, f)[...] = np.asarray(state[f])
        self._size[:] = size
        self._ptr[:] = ptr
        if infer_ends:
            self._infer_episode_ends()

    def _infer_episode_ends(self) -> None:
        """``episode_ends`` from terminals, obs continuity and the write position."""
        for t in range(self.num_tasks):  # one task at a time: a copy of one task's obs
            following = np.roll(self.obs[t], -1, axis=0)  # row i + 1 (mod capacity)
            jump = np.any(self.next_obs[t] != following, axis=1)
            self.episode_ends[t] = self.terminals[t] | jump
            if self._size[t]:
                self.episode_ends[t, (self._ptr[t] - 1) % self.capacity] = True
