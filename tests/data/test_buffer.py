"""Multi-task replay buffer: exact contents after wrap-around, per-task isolation, sampling
shapes and dtypes, context layout, state round trip, and clear errors on bad input."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from pearl_fluid.data.buffer import MultiTaskReplayBuffer, TransitionBatch


def _rows(start: int, n: int, d: int = 3, a: int = 2) -> tuple[np.ndarray, ...]:
    """n transitions whose every field encodes its global index i = start .. start+n-1."""
    i = np.arange(start, start + n, dtype=np.float32)
    obs = np.repeat(i[:, None], d, axis=1)
    act = np.repeat(-i[:, None], a, axis=1)
    return obs, act, 10.0 * i, obs + 0.5, (i.astype(int) % 3 == 0)


def _stored(buf: MultiTaskReplayBuffer, task: int) -> list[float]:
    """The transitions of a task in arrival order (oldest first), as their index."""
    n = buf.size(task)
    start = (buf._ptr[task] - n) % buf.capacity
    idx = (start + np.arange(n)) % buf.capacity
    return buf.obs[task, idx, 0].tolist()


def test_ring_wraparound_exact() -> None:
    buf = MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=5)
    buf.add(0, *_rows(0, 3))
    assert buf.size(0) == 3 and _stored(buf, 0) == [0, 1, 2]
    buf.add(0, *_rows(3, 4))  # 7 written, capacity 5: 0 and 1 overwritten
    assert buf.size(0) == 5
    assert _stored(buf, 0) == [2, 3, 4, 5, 6]
    # Physical layout: positions 0, 1 hold 5, 6 (wrapped); 2..4 hold 2..4.
    assert buf.obs[0, :, 0].tolist() == [5, 6, 2, 3, 4]
    assert buf.rewards[0].tolist() == [50, 60, 20, 30, 40]
    assert buf.actions[0, :, 1].tolist() == [-5, -6, -2, -3, -4]
    assert buf.next_obs[0, :, 2].tolist() == [5.5, 6.5, 2.5, 3.5, 4.5]
    assert buf.terminals[0].tolist() == [False, True, False, True, False]


def test_add_more_than_capacity_keeps_last_rows() -> None:
    buf = MultiTaskReplayBuffer(1, 3, 2, capacity_per_task=4)
    buf.add(0, *_rows(0, 2))
    buf.add(0, *_rows(2, 9))  # indices 2..10; only 7..10 survive
    assert _stored(buf, 0) == [7, 8, 9, 10]
    # Identical to adding one by one.
    ref = MultiTaskReplayBuffer(1, 3, 2, capacity_per_task=4)
    for i in range(11):
        ref.add(0, *_rows(i, 1))
    for f in ("obs", "actions", "rewards", "next_obs", "terminals"):
        np.testing.assert_array_equal(getattr(buf, f), getattr(ref, f))
    assert buf._ptr[0] == ref._ptr[0]


def test_per_task_isolation_and_clear() -> None:
    buf = MultiTaskReplayBuffer(3, 3, 2, capacity_per_task=6)
    buf.add(1, *_rows(100, 4))
    assert buf.size(0) == 0 and buf.size(1) == 4 and buf.size(2) == 0
    assert np.all(buf.obs[0] == 0) and np.all(buf.obs[2] == 0)
    batch = buf.sample([1, 1], 50, np.random.default_rng(0))
    assert set(batch.obs[..., 0].flatten().tolist()) <= {100, 101, 102, 103}
    buf.add(2, *_rows(200, 2))
    buf.clear(1)
    assert buf.size(1) == 0 and buf.size(2) == 2
    with pytest.raises(ValueError, match=r"task\(s\) \[1\] hold no transitions"):
        buf.sample([1], 4, np.random.default_rng(0))
    buf.add(1, *_rows(300, 1))
    assert _stored(buf, 1) == [300]
    buf.clear()
    assert [buf.size(t) for t in range(3)] == [0, 0, 0]


def test_sample_shapes_dtypes_and_consistency() -> None:
    buf = MultiTaskReplayBuffer(3, 3, 2, capacity_per_task=10)
    for t in range(3):
        buf.add(t, *_rows(100 * t, 7))
    batch = buf.sample([2, 0], 16, np.random.default_rng(0))
    assert isinstance(batch, TransitionBatch)
    shapes = {k: tuple(v.shape) for k, v in batch._asdict().items()}
    assert shapes == {
        "obs": (2, 16, 3),
        "actions": (2, 16, 2),
        "rewards": (2, 16, 1),
        "next_obs": (2, 16, 3),
        "terminals": (2, 16, 1),
    }
    assert all(v.dtype == torch.float32 for v in batch)
    i = batch.obs[..., 0]
    # Row t of the batch comes from task_ids[t], and fields of one transition stay together.
    assert ((i[0] >= 200) & (i[0] < 207)).all() and ((i[1] >= 0) & (i[1] < 7)).all()
    torch.testing.assert_close(batch.actions[..., 0], -i)
    torch.testing.assert_close(batch.rewards[..., 0], 10 * i)
    torch.testing.assert_close(batch.next_obs[..., 0], i + 0.5)
    torch.testing.assert_close(batch.terminals[..., 0], (i.long() % 3 == 0).float())


def test_sampling_is_seeded_and_covers_the_stored_rows() -> None:
    buf = MultiTaskReplayBuffer(1, 3, 2, capacity_per_task=8)
    buf.add(0, *_rows(0, 5))
    a = buf.sample([0], 400, np.random.default_rng(7)).obs
    b = buf.sample([0], 400, np.random.default_rng(7)).obs
    assert torch.equal(a, b)
    assert set(a[0, :, 0].tolist()) == {0, 1, 2, 3, 4}  # never an unwritten row


def test_context_layout_and_recent() -> None:
    buf = MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=5)
    buf.add(0, *_rows(0, 7))
    buf.add(1, *_rows(50, 2))
    ctx = buf.sample_context([0, 1], 6, np.random.default_rng(0))
    assert ctx.shape == (2, 6, 3 + 2 + 1) and ctx.dtype == torch.float32
    i = ctx[..., 0]
    torch.testing.assert_close(ctx[..., 3], -i)  # [obs, action, reward]
    torch.testing.assert_close(ctx[..., 5], 10 * i)
    with_next = buf.sample_context([0], 4, np.random.default_rng(0), include_next_obs=True)
    assert with_next.shape == (1, 4, 3 + 2 + 1 + 3)
    torch.testing.assert_close(with_next[..., 6], with_next[..., 0] + 0.5)
    recent = buf.sample_context([0], 3, np.random.default_rng(0), recent=True)
    assert recent[0, :, 0].tolist() == [4, 5, 6]  # the last 3, oldest first, across the wrap
    with pytest.raises(ValueError, match="fewer"):
        buf.sample_context([1], 3, np.random.default_rng(0), recent=True)


def test_state_dict_round_trip() -> None:
    buf = MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=5)
    buf.add(0, *_rows(0, 7))
    buf.add(1, *_rows(10, 2))
    state = buf.state_dict()
    assert all(isinstance(v, (np.ndarray, int)) for v in state.values())
    other = MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=5)
    other.load_state_dict(state)
    for f in ("obs", "actions", "rewards", "next_obs", "terminals"):
        np.testing.assert_array_equal(getattr(other, f), getattr(buf, f))
    assert _stored(other, 0) == _stored(buf, 0) and other.size(1) == 2
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    assert torch.equal(buf.sample([0, 1], 8, g1).obs, other.sample([0, 1], 8, g2).obs)
    # The state is a copy: later writes do not change it.
    buf.add(0, *_rows(99, 1))
    assert 99 not in state["obs"][0, :, 0]
    wrong = MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=6)
    with pytest.raises(ValueError, match="capacity_per_task"):
        wrong.load_state_dict(state)
    with pytest.raises(ValueError, match="missing"):
        other.load_state_dict({"obs": state["obs"]})


def test_nbytes_dtypes_and_log(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="pearl_fluid.data.buffer"):
        buf = MultiTaskReplayBuffer(4, 10, 2, capacity_per_task=100, obs_dtype=np.float16)
    # f16 obs x2, f32 actions, f32 r, bool d, bool episode end
    expected = 4 * 100 * (2 * 10 * 2 + 2 * 4 + 4 + 1 + 1)
    assert buf.nbytes == expected
    assert "MiB" in caplog.text
    buf.add(0, *_rows(0, 3, d=10))
    assert buf.sample([0], 2, np.random.default_rng(0)).obs.dtype == torch.float32


def test_bad_input() -> None:
    buf = MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=5)
    obs, act, rew, nxt, term = _rows(0, 4)
    with pytest.raises(ValueError, match="unknown task id 2"):
        buf.add(2, obs, act, rew, nxt, term)
    with pytest.raises(ValueError, match="actions has shape"):
        buf.add(0, obs, act[:, :1], rew, nxt, term)
    with pytest.raises(ValueError, match="rewards has shape"):
        buf.add(0, obs, act, rew[:3], nxt, term)
    with pytest.raises(ValueError, match="obs has shape"):
        buf.add(0, obs[:, :2], act, rew, nxt, term)
    bad = obs.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        buf.add(0, bad, act, rew, nxt, term)
    buf.add(0, obs, act, rew[:, None], nxt, term[:, None])  # (N, 1) rewards are accepted
    with pytest.raises(ValueError, match=r"unknown task id\(s\) \[5\]"):
        buf.sample([0, 5], 4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="non-empty"):
        buf.sample([], 4, np.random.default_rng(0))
    with pytest.raises(TypeError, match="Generator"):
        buf.sample([0], 4, generator=0)
    with pytest.raises(ValueError, match="batch_size"):
        buf.sample([0], 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="capacity_per_task"):
        MultiTaskReplayBuffer(2, 3, 2, capacity_per_task=0)
    with pytest.raises(TypeError, match="floating"):
        MultiTaskReplayBuffer(2, 3, 2, 5, obs_dtype=np.int32)
