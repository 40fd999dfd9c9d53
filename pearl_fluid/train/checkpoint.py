"""Checkpoints: atomic writes, safe loading, RNG capture, config comparison.

A checkpoint is a ``torch.save`` of a nested dict holding only tensors, numbers, strings, lists
and dicts, tagged with ``format = "pearl-fluid-checkpoint"`` and a version. NumPy arrays (replay
buffers) are stored as tensors inside a ``{"__ndarray__": tensor}`` wrapper and come back as
arrays of the same dtype. Loading uses ``torch.load(weights_only=True)``, which refuses any
pickled Python object, and then checks the tag, so a foreign file or a pickle payload is refused
with a clear :class:`CheckpointError` instead of executing anything.

Writes are atomic (temporary file in the same directory, ``fsync``, ``os.replace``): a run
killed with SIGKILL leaves either the previous checkpoint or the new one, never half a file.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import pickle
import random
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

FORMAT = "pearl-fluid-checkpoint"
VERSION = 1
LAST = "last.pt"  # full state for resume (networks, optimisers, buffers, RNG, counters)
AGENT = "agent.pt"  # networks + observation adapter + config only (for test / render)
# What the trainer's checkpoints of each kind hold (``TrainingRun.payload``).
REQUIRED = {
    "agent": ("config", "state", "agent", "adapter"),
    "full": ("config", "state", "agent", "adapter", "rl_buffer", "enc_buffer", "rng"),
}


logger = logging.getLogger(__name__)

#: Keys that saved configs of older runs hold and the schema no longer has, with where their
#: setting lives now. :func:`parse_saved_config` drops them, so such runs still resume and
#: evaluate.
RETIRED_KEYS = {
    "task.requires_sim": "the task family's requires_sim class attribute (TaskFamily)",
}


class CheckpointError(ValueError):
    """A checkpoint is missing, foreign, corrupt or does not fit the current config."""


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        # Keys keep their type: optimizer states are keyed by int parameter index.
        return {(k if isinstance(k, (str, int)) else str(k)): _encode(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(_encode(v) for v in obj)
    if isinstance(obj, list):
        return [_encode(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"checkpoint payload holds an unsupported {type(obj).__name__}")


def _decode(obj: Any) -> Any:
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: _decode(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_decode(v) for v in obj)
    return obj


def save_checkpoint(path: str | Path, payload: Mapping[str, Any]) -> Path:
    """Write ``payload`` atomically to ``path``.

    Args:
        path: destination file; its directory is created.
        payload: nested mapping of tensors, NumPy arrays, numbers, strings, lists, dicts.

    Returns:
        The written path.

    Raises:
        TypeError: when the payload holds another type (it would need pickling to load).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": FORMAT, "version": VERSION, **_encode(dict(payload))}
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(data, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except (OSError, RuntimeError) as err:  # torch's writer reports a full disk as RuntimeError
        Path(tmp).unlink(missing_ok=True)
        raise OSError(
            getattr(err, "errno", None) or errno.EIO,
            f"cannot write checkpoint {path} ({err}); is the disk full or the directory "
            f"read-only? The previous {path.name} is untouched",
        ) from err
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def resolve_checkpoint(path: str | Path, name: str = LAST) -> Path:
    """Find the checkpoint file for a run directory or a file path.

    Args:
        path: a run directory (``<dir>/checkpoints/<name>`` is used) or a checkpoint file.
        name: which file of a run directory (``last.pt`` or ``agent.pt``).

    Returns:
        The checkpoint file.

    Raises:
        CheckpointError: when nothing exists there.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        for candidate in (p / "checkpoints" / name, p / "checkpoints" / LAST, p / name):
            if candidate.is_file():
                return candidate
        raise CheckpointError(
            f"no checkpoint in run directory {p}: expected {p / 'checkpoints' / name} "
            "(was the run started with this directory, and did it finish an iteration?)"
        )
    if not p.is_file():
        raise CheckpointError(f"checkpoint path {p} does not exist")
    return p


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a pearl-fluid checkpoint, refusing anything else.

    Args:
        path: checkpoint file or run directory (see :func:`resolve_checkpoint`).
        map_location: device for the tensors.

    Returns:
        The payload (NumPy arrays restored), with ``"path"`` added.

    Raises:
        CheckpointError: missing file, pickled objects, foreign or corrupt content, newer version.
    """
    file = resolve_checkpoint(path)
    try:
        data = torch.load(file, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as err:
        raise CheckpointError(
            f"refusing to load {file}: it holds pickled Python objects, which a pearl-fluid "
            f"checkpoint never does (loading them could run arbitrary code). Detail: {err}"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError) as err:
        raise CheckpointError(f"{file} is not a readable checkpoint ({err})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{file} is not a pearl-fluid checkpoint (no '{FORMAT}' tag)")
    if int(data.get("version", -1)) > VERSION:
        raise CheckpointError(
            f"{file} has checkpoint version {data['version']}, newer than this library's "
            f"{VERSION}; upgrade pearl-fluid"
        )
    kind = data.get("kind")
    missing = [k for k in REQUIRED.get(kind, ()) if k not in data]
    if missing:
        raise CheckpointError(
            f"{file} lacks {', '.join(repr(k) for k in missing)} (kind={kind!r}): it is damaged "
            "or was not written by pearl-fluid's trainer"
        )
    out = _decode(data)
    out["path"] = str(file)
    return out


def parse_saved_config(text: Any, source: str | Path) -> dict[str, Any]:
    """A run's saved config (``config.yaml``, or a checkpoint's embedded copy) as a dict.

    Keys of :data:`RETIRED_KEYS` are dropped (with an info-level note).

    Raises:
        CheckpointError: naming ``source``, when the text is not YAML, is empty, or is not
            a mapping of settings.
    """
    try:
        data = yaml.safe_load(text) if isinstance(text, str) else None
    except yaml.YAMLError as err:
        detail = " ".join(str(err).split())
        raise CheckpointError(f"the saved config of {source} is not valid YAML: {detail}") from None
    if not isinstance(data, dict) or not data:
        raise CheckpointError(
            f"the saved config of {source} is empty or not a mapping of settings "
            f"(got {type(data).__name__}); restore it from the run's checkpoint or start anew"
        )
    for key, now in RETIRED_KEYS.items():
        section, leaf = key.split(".")
        if isinstance(data.get(section), dict) and leaf in data[section]:
            del data[section][leaf]
            logger.info("saved config of %s: %s is no longer a setting (now %s)", source, key, now)
    return data


def rng_state(generator: np.random.Generator) -> dict[str, Any]:
    """Capture every random state a run uses (NumPy generator, torch, Python).

    Args:
        generator: the run's NumPy generator.

    Returns:
        A checkpoint-safe dict (JSON strings and a uint8 tensor).
    """
    return {
        "numpy": json.dumps(generator.bit_generator.state),
        "torch": torch.get_rng_state(),
        "python": json.dumps(random.getstate()),
    }


def restore_rng(state: Mapping[str, Any]) -> np.random.Generator:
    """Restore the states captured by :func:`rng_state`.

    Args:
        state: the dict from :func:`rng_state` (after a checkpoint round trip).

    Returns:
        A NumPy generator continuing exactly where the saved one stopped.
    """
    np_state = json.loads(state["numpy"])
    generator = np.random.Generator(getattr(np.random, np_state["bit_generator"])())
    generator.bit_generator.state = np_state
    torch.set_rng_state(state["torch"])
    version, internal, gauss = json.loads(state["python"])
    random.setstate((version, tuple(internal), gauss))
    return generator


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten a nested mapping to dotted keys (``{"a": {"b": 1}} -> {"a.b": 1}``)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def config_differences(
    saved: Mapping[str, Any], current: Mapping[str, Any], ignore: tuple[str, ...] = ()
) -> list[str]:
    """List the config keys whose values differ between a checkpoint and the current run.

    Args:
        saved: the checkpoint's resolved config (nested mapping).
        current: the current resolved config.
        ignore: dotted key prefixes allowed to differ (e.g. ``"logger."``).

    Returns:
        Lines ``"key: saved=<v> current=<v>"``, sorted; empty when they agree.
    """
    a, b = flatten(saved), flatten(current)
    lines = []
    for key in sorted(set(a) | set(b)):
        if any(key == p.rstrip(".") or key.startswith(p) for p in ignore):
            continue
        if a.get(key, "<absent>") != b.get(key, "<absent>"):
            lines.append(
                f"{key}: saved={a.get(key, '<absent>')!r} current={b.get(key, '<absent>')!r}"
            )
    return lines
