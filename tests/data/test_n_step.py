"""n-step batches of the replay buffer: exact discounted sums, bootstrap states, terminals and
discounts from hand-built episodes, with truncations, terminals, ring wrap-around, the newest
row, per-task separation, one-step batches unchanged, and old states without episode ends."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pearl_fluid.data.buffer import MultiTaskReplayBuffer, NStepBatch, TransitionBatch

D, A = 2, 1


def _episode(start: int, rewards: list[float], terminal: bool) -> tuple[np.ndarray, ...]:
    """One episode of global indices start, start+1, ...: obs = i, next_obs = i + 0.5 (so a
    bootstrap state names the row it comes from), the given rewards, a terminal at the end
    only if ``terminal``."""
    n = len(rewards)
    i = np.arange(start, start + n, dtype=np.float32)
    obs = np.repeat(i[:, None], D, axis=1)
    act = -i[:, None]
    term = np.zeros(n, dtype=bool)
    term[-1] = terminal
    return obs, act, np.asarray(rewards, np.float32), obs + 0.5, term


def _by_row(batch: NStepBatch) -> dict[float, tuple[float, float, float, float]]:
    """Sampled rows keyed by their obs index: (return, bootstrap index + 0.5, d, discount)."""
    out = {}
    for t in range(batch.obs.shape[0]):
        for b in range(batch.obs.shape[1]):
            key = float(batch.obs[t, b, 0])
            row = (
                float(batch.rewards[t, b, 0]),
                float(batch.next_obs[t, b, 0]),
                float(batch.terminals[t, b, 0]),
                float(batch.discounts[t, b, 0]),
            )
            assert out.setdefault(key, row) == row  # the same row always gives the same target
    return out


def _check(got: dict, expected: dict) -> None:
    assert set(got) == set(expected), (sorted(got), sorted(expected))
    for key, (ret, nxt, d, disc) in expected.items():
        g = got[key]
        assert g[0] == pytest.approx(ret, rel=1e-6), (key, g, expected[key])
        assert g[1:] == (nxt, d, pytest.approx(disc, rel=1e-6)), (key, g, expected[key])


def test_truncated_and_terminated_episodes_give_the_hand_computed_targets() -> None:
    buf = MultiTaskReplayBuffer(1, D, A, capacity_per_task=10)
    buf.add(0, *_episode(0, [1, 2, 3, 4], terminal=False))  # time limit: bootstrap from 3.5
    buf.add(0, *_episode(4, [10, 20, 30], terminal=True))  # terminal: no bootstrap
    batch = buf.sample([0], 400, np.random.default_rng(0), n_step=3, discount=0.5)
    assert isinstance(batch, NStepBatch)
    _check(
        _by_row(batch),
        {
            0: (1 + 0.5 * 2 + 0.25 * 3, 2.5, 0, 0.125),
            1: (2 + 0.5 * 3 + 0.25 * 4, 3.5, 0, 0.125),
            2: (3 + 0.5 * 4, 3.5, 0, 0.25),  # the sum stops at the truncation, bootstraps
            3: (4, 3.5, 0, 0.5),
            4: (10 + 0.5 * 20 + 0.25 * 30, 6.5, 1, 0.125),
            5: (20 + 0.5 * 30, 6.5, 1, 0.25),
            6: (30, 6.5, 1, 0.5),
        },
    )


def test_explicit_episode_ends_and_a_terminal_inside_one_add() -> None:
    buf = MultiTaskReplayBuffer(1, D, A, capacity_per_task=8)
    obs, act, rew, nxt, term = _episode(0, [1, 1, 1, 1, 1, 1], terminal=False)
    term[1] = True  # terminal at row 1 ends its episode even without an episode_ends flag
    ends = np.zeros(6, dtype=bool)
    ends[3] = True  # a truncation at row 3; rows 4, 5 are an episode still running
    buf.add(0, obs, act, rew, nxt, term, episode_ends=ends)
    assert buf.episode_ends[0, :6].tolist() == [False, True, False, True, False, False]
    batch = buf.sample([0], 300, np.random.default_rng(1), n_step=4, discount=0.9)
    _check(
        _by_row(batch),
        {
            0: (1.9, 1.5, 1, 0.81),
            1: (1, 1.5, 1, 0.9),
            2: (1.9, 3.5, 0, 0.81),
            3: (1, 3.5, 0, 0.9),
            4: (1.9, 5.5, 0, 0.81),  # stops at the newest row
            5: (1, 5.5, 0, 0.9),
        },
    )


def test_ring_wraparound_and_the_newest_row() -> None:
    # Capacity 5: global rows 0..6 written, 2..6 kept at physical [5, 6, 2, 3, 4], ptr 2.
    buf = MultiTaskReplayBuffer(1, D, A, capacity_per_task=5)
    buf.add(0, *_episode(0, [0, 0, 7], terminal=False))  # 2 is the end of a truncated episode
    buf.add(0, *_episode(3, [1, 2, 4, 8], terminal=False))
    assert buf.obs[0, :, 0].tolist() == [5, 6, 2, 3, 4] and buf._ptr[0] == 2
    batch = buf.sample([0], 300, np.random.default_rng(2), n_step=3, discount=0.5)
    _check(
        _by_row(batch),
        {
            2: (7, 2.5, 0, 0.5),
            3: (1 + 0.5 * 2 + 0.25 * 4, 5.5, 0, 0.125),
            4: (2 + 0.5 * 4 + 0.25 * 8, 6.5, 0, 0.125),  # crosses physical 4 -> 0
            5: (4 + 0.5 * 8, 6.5, 0, 0.25),
            6: (8, 6.5, 0, 0.5),
        },
    )
    # An episode still being written: the walk stops at the newest row and never wraps into
    # the oldest data.
    stream = MultiTaskReplayBuffer(1, D, A, capacity_per_task=4)
    stream.add(0, *_episode(0, [1, 2, 3, 4, 5, 6], False), episode_ends=np.zeros(6, bool))
    batch = stream.sample([0], 200, np.random.default_rng(3), n_step=3, discount=0.5)
    _check(
        _by_row(batch),
        {
            2: (3 + 0.5 * 4 + 0.25 * 5, 4.5, 0, 0.125),
            3: (4 + 0.5 * 5 + 0.25 * 6, 5.5, 0, 0.125),
            4: (5 + 0.5 * 6, 5.5, 0, 0.25),
            5: (6, 5.5, 0, 0.5),
        },
    )


def test_tasks_are_walked_separately() -> None:
    buf = MultiTaskReplayBuffer(3, D, A, capacity_per_task=6)
    buf.add(0, *_episode(0, [1, 1, 1, 1], terminal=False))
    buf.add(1, *_episode(100, [5], terminal=True))  # task 1: ptr 1, a terminal at row 0
    buf.add(1, *_episode(101, [6, 7], terminal=False))
    buf.add(2, *_episode(200, [2, 2, 2, 2, 2, 2, 2, 2], terminal=False))  # wrapped, ptr 2
    batch = buf.sample([1, 0, 2, 1], 200, np.random.default_rng(4), n_step=2, discount=0.5)
    assert _by_row(NStepBatch(*(x[[1]] for x in batch))).keys() == {0, 1, 2, 3}
    assert _by_row(NStepBatch(*(x[[2]] for x in batch))).keys() == set(range(202, 208))
    _check(
        _by_row(NStepBatch(*(x[[0, 3]] for x in batch))),
        {100: (5, 100.5, 1, 0.5), 101: (6 + 3.5, 102.5, 0, 0.25), 102: (7, 102.5, 0, 0.5)},
    )
    _check(
        _by_row(NStepBatch(*(x[[0, 1, 3]] for x in batch))),
        {
            100: (5, 100.5, 1, 0.5),
            101: (9.5, 102.5, 0, 0.25),
            102: (7, 102.5, 0, 0.5),
            0: (1.5, 1.5, 0, 0.25),
            1: (1.5, 2.5, 0, 0.25),
            2: (1.5, 3.5, 0, 0.25),
            3: (1, 3.5, 0, 0.5),
        },
    )


def _reference(buf: MultiTaskReplayBuffer, task: int, n: int, gamma: float) -> dict:
    """Brute force over the task's rows in arrival order (oldest first)."""
    size = buf.size(task)
    order = (buf._ptr[task] - size + np.arange(size)) % buf.capacity
    out = {}
    for j in range(size):
        ret, k = 0.0, 0
        while True:
            row = order[j + k]
            ret += gamma**k * float(buf.rewards[task, row])
            k += 1
            if buf.episode_ends[task, row] or k == n or j + k == size:
                break
        out[float(buf.obs[task, order[j], 0])] = (
            ret,
            float(buf.next_obs[task, row, 0]),
            float(buf.terminals[task, row]),
            gamma**k,
        )
    return out


@pytest.mark.parametrize("n", [2, 5, 100])
def test_random_episodes_match_a_brute_force_walk(n: int) -> None:
    rng = np.random.default_rng(n)
    buf = MultiTaskReplayBuffer(2, D, A, capacity_per_task=23)
    start = [0, 1000]
    for _ in range(12):
        for task in (0, 1):
            length = int(rng.integers(1, 9))
            rewards = rng.normal(size=length).tolist()
            buf.add(task, *_episode(start[task], rewards, bool(rng.random() < 0.4)))
            start[task] += length
    batch = buf.sample([0, 1], 2000, np.random.default_rng(0), n_step=n, discount=0.97)
    for task in (0, 1):
        _check(_by_row(NStepBatch(*(x[[task]] for x in batch))), _reference(buf, task, n, 0.97))


def test_one_step_batches_are_unchanged_and_draws_are_shared() -> None:
    buf = MultiTaskReplayBuffer(2, D, A, capacity_per_task=9)
    for task in (0, 1):
        buf.add(task, *_episode(0, [1.0, 2.0, 3.0, 4.0, 5.0], terminal=True))
        buf.add(task, *_episode(5, [6.0, 7.0, 8.0], terminal=False))
    old = buf.sample([0, 1, 1], 16, np.random.default_rng(5))
    one = buf.sample([0, 1, 1], 16, np.random.default_rng(5), n_step=1, discount=0.9)
    multi = buf.sample([0, 1, 1], 16, np.random.default_rng(5), n_step=3, discount=0.9)
    assert type(old) is type(one) is TransitionBatch
    assert all(torch.equal(a, b) for a, b in zip(old, one))
    # The same rows are drawn for every n: same obs and actions, same generator state after.
    assert torch.equal(multi.obs, old.obs) and torch.equal(multi.actions, old.actions)
    assert multi.discounts.shape == multi.rewards.shape == (3, 16, 1)
    assert multi.discounts.dtype == torch.float32


def test_state_without_episode_ends_infers_them() -> None:
    buf = MultiTaskReplayBuffer(2, D, A, capacity_per_task=7)
    rng = np.random.default_rng(6)
    for start in (0, 10, 20, 30):  # trajectories chain next_obs -> obs; a reset between them
        length = int(rng.integers(1, 5))
        obs = rng.normal(size=(length + 1, D)).astype(np.float32)
        term = np.zeros(length, dtype=bool)
        term[-1] = start == 10
        act, rew = rng.normal(size=(length, A)), rng.normal(size=length)
        buf.add(start // 10 % 2, obs[:-1], act, rew, obs[1:], term)
    state = buf.state_dict()
    assert "episode_ends" in state
    del state["episode_ends"]
    other = MultiTaskReplayBuffer(2, D, A, capacity_per_task=7)
    other.load_state_dict(state)
    for task in (0, 1):
        stored = (buf._ptr[task] - buf.size(task) + np.arange(buf.size(task))) % buf.capacity
        np.testing.assert_array_equal(
            other.episode_ends[task, stored], buf.episode_ends[task, stored]
        )


def test_bad_n_step_arguments() -> None:
    buf = MultiTaskReplayBuffer(1, D, A, capacity_per_task=4)
    buf.add(0, *_episode(0, [1.0, 2.0], terminal=False))
    g = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_step"):
        buf.sample([0], 2, g, n_step=0)
    with pytest.raises(ValueError, match="n_step must be <= 100"):
        buf.sample([0], 2, g, n_step=101, discount=0.9)
    with pytest.raises(ValueError, match="discount"):
        buf.sample([0], 2, g, n_step=2)
    with pytest.raises(ValueError, match="episode_ends"):
        buf.add(0, *_episode(2, [1.0, 2.0], False), episode_ends=np.zeros(3, bool))
