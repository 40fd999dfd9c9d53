"""Action validation shared by every env of the package.

The policy's actions live in ``[-1, 1]^A``. Malformed actions are errors (wrong shape, NaN or
infinite entries), out-of-range entries are clipped and counted, so a buggy policy is caught at
once while a slightly overshooting one is tolerated and visible in ``info["clipped_actions"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def validate_action(
    action: Any,
    shape: int | tuple[int, ...],
    low: float | np.ndarray = -1.0,
    high: float | np.ndarray = 1.0,
) -> tuple[np.ndarray, int]:
    """Check one action and clip it into ``[low, high]``.

    Args:
        action: array-like of shape ``shape`` (a (1, A) or scalar input is rejected).
        shape: expected shape; an int A means (A,).
        low: lower bound (scalar or array broadcastable to ``shape``).
        high: upper bound (scalar or array broadcastable to ``shape``).

    Returns:
        (clipped float64 action of shape ``shape``, number of entries that were clipped).

    Raises:
        ValueError: wrong shape, NaN or infinite entries, or a non-numeric dtype.
    """
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    arr = _as_float_array(action, "action")
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {arr.shape}")
    _check_finite(arr, "action")
    clipped = np.clip(arr, low, high)
    return clipped, int(np.count_nonzero(clipped != arr))


def validate_batch_actions(
    actions: Any, num_envs: int, dim: int, low: float = -1.0, high: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Check a batch of actions and clip it into ``[low, high]``.

    Args:
        actions: array-like of shape (num_envs, dim).
        num_envs: expected batch size E.
        dim: expected action dimension A.
        low: lower bound of every entry.
        high: upper bound of every entry.

    Returns:
        (clipped float64 actions (E, A), per-env count of clipped entries (E,) int).

    Raises:
        ValueError: wrong shape, NaN or infinite entries (naming the first bad env).
    """
    arr = _as_float_array(actions, "actions")
    if arr.shape != (num_envs, dim):
        raise ValueError(f"actions must have shape ({num_envs}, {dim}), got {arr.shape}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"actions[{i}] = {arr[i].tolist()} holds NaN or infinite entries")
    clipped = np.clip(arr, low, high)
    return clipped, np.count_nonzero(clipped != arr, axis=1).astype(np.int64)


def _as_float_array(x: Any, what: str) -> np.ndarray:
    if np.iscomplexobj(x):  # numpy would drop the imaginary part with only a warning
        raise ValueError(f"{what} must be real, got complex values {np.asarray(x).tolist()!r}")
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be numeric, got {x!r}") from exc
    return arr


def _check_finite(arr: np.ndarray, what: str) -> None:
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} = {arr.tolist()} holds NaN or infinite entries")
