"""Scene results to and from one ``.npz`` file (plain arrays, no pickles).

``validate_sim.py --record PATH`` saves the measured 3D scenes this way, and the tests, which
run the script in a one-thread subprocess, load them back into the same dataclasses.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np


def save_record(path: Path, results: dict[str, list[Any]]) -> None:
    """Write lists of scene dataclasses as arrays named ``<group>/<index>/<field>``.

    Dict fields become ``<field>/<key>`` entries; None becomes an empty array.

    Args:
        path: the ``.npz`` file to write.
        results: group name -> list of dataclass instances.
    """
    arrays: dict[str, np.ndarray] = {}
    for group, items in results.items():
        for i, item in enumerate(items):
            for f in dataclasses.fields(item):
                value = getattr(item, f.name)
                key = f"{group}/{i}/{f.name}"
                if isinstance(value, dict):
                    for k, v in value.items():
                        arrays[f"{key}/{k}"] = np.asarray(v)
                else:
                    arrays[key] = np.asarray([] if value is None else value)
    np.savez(path, **arrays)


def load_record(path: Path, classes: dict[str, type]) -> dict[str, list[Any]]:
    """Read what ``save_record`` wrote back into the dataclasses.

    Args:
        path: the ``.npz`` file.
        classes: group name -> the dataclass of its items.

    Returns:
        group name -> list of instances, in their saved order.
    """
    with np.load(path, allow_pickle=False) as data:
        raw = {k: data[k] for k in data.files}
    out: dict[str, list[Any]] = {}
    for group, cls in classes.items():
        items = []
        i = 0
        while any(k.startswith(f"{group}/{i}/") for k in raw):
            fields: dict[str, Any] = {}
            for f in dataclasses.fields(cls):
                key = f"{group}/{i}/{f.name}"
                if key in raw:
                    a = raw[key]
                    fields[f.name] = (
                        None if a.size == 0 and a.ndim == 1 else a.item() if a.ndim == 0 else a
                    )
                else:  # a dict field
                    fields[f.name] = {
                        k[len(key) + 1 :]: raw[k] for k in raw if k.startswith(key + "/")
                    }
            items.append(cls(**fields))
            i += 1
        out[group] = items
    return out
