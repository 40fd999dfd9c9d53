"""Registry of task families, and ``make_task_family`` from a name or a (Hydra) config.

A family is registered under a name with a *factory*: a callable returning a ``TaskFamily``
(usually the class itself), or an import path ``"package.module:attr"`` resolved on first use
(so registering costs no import). ``make_task_family`` accepts:

- a registered name: ``make_task_family("point_goal")``;
- a mapping or DictConfig with ``name`` (registered) and keyword arguments for the factory:
  ``{"name": "gym", "env_id": "Pendulum-v1"}``;
- a mapping with ``_target_`` (import path ``"pkg.mod.attr"`` or ``"pkg.mod:attr"`` of a
  factory or class; the other keys are its kwargs), so a user's own family works from a Hydra
  config without touching the library. A ``name`` key alongside ``_target_`` is passed on only
  if the factory takes one; Hydra's own keys (``_recursive_``, ``_convert_``, ...) are dropped;
- a ``TaskFamily`` instance, returned as is.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping
from typing import Any

from pearl_fluid.tasks.base import TaskFamily

Factory = Callable[..., TaskFamily] | str

_REGISTRY: dict[str, Factory] = {}


def register_task_family(name: str, factory: Factory, overwrite: bool = False) -> None:
    """Register ``factory`` under ``name``.

    Args:
        name: family name used in configs (``task=name``).
        factory: callable returning a ``TaskFamily`` (e.g. the class), or an import path
            ``"pkg.module:attr"`` resolved lazily.
        overwrite: allow replacing an existing registration.

    Raises:
        ValueError: ``name`` already registered (and not ``overwrite``), or empty.
        TypeError: ``factory`` neither callable nor an import path.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"task family name must be a non-empty str, got {name!r}")
    if not (callable(factory) or (isinstance(factory, str) and factory)):
        raise TypeError(f"factory for {name!r} must be callable or an import path, got {factory!r}")
    if name in _REGISTRY and not overwrite and _REGISTRY[name] is not factory:
        raise ValueError(f"task family {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = factory


def available_task_families() -> list[str]:
    """Sorted names of the registered task families."""
    return sorted(_REGISTRY)


def import_object(path: str) -> Any:
    """Import ``"pkg.mod:attr"`` or ``"pkg.mod.attr"`` and return the attribute.

    Raises:
        ValueError: the module or attribute does not exist.
    """
    if not isinstance(path, str) or not path:
        raise ValueError(f"import path must be a non-empty str, got {path!r}")
    if ":" in path:
        module_name, _, attr = path.partition(":")
    else:
        module_name, _, attr = path.rpartition(".")
    if not module_name or not attr:
        raise ValueError(f"import path {path!r} must look like 'package.module.attr'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import module {module_name!r} of {path!r}: {exc}") from exc
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module_name!r} has no attribute {attr!r} (from {path!r})")
        obj = getattr(obj, part)
    return obj


def _accepts(factory: Callable[..., Any], key: str) -> bool:
    try:
        params = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):
        return True
    return any(p.name == key or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def _build(factory: Factory, kwargs: dict[str, Any], what: str) -> TaskFamily:
    if isinstance(factory, str):
        factory = import_object(factory)
    if not callable(factory):
        raise TypeError(f"{what} is not callable: {factory!r}")
    try:
        family = factory(**kwargs)
    except TypeError as exc:
        raise TypeError(f"cannot build task family {what} with {sorted(kwargs)}: {exc}") from exc
    if not isinstance(family, TaskFamily):
        raise TypeError(f"{what} returned {type(family).__name__}, not a TaskFamily")
    return family


def _to_plain(cfg: Any) -> dict[str, Any]:
    try:
        from omegaconf import DictConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        DictConfig = ()
    if DictConfig and isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


def make_task_family(name_or_cfg: str | Mapping[str, Any] | TaskFamily) -> TaskFamily:
    """Build a task family from a name, a config mapping or a ``TaskFamily`` (module docstring).

    Args:
        name_or_cfg: registered name, mapping/DictConfig with ``name`` or ``_target_``, or a
            ``TaskFamily``.

    Returns:
        The ``TaskFamily``.

    Raises:
        ValueError: unknown name (listing the registered ones), a mapping with neither
            ``name`` nor ``_target_``, or a bad import path.
        TypeError: wrong argument type, or kwargs the factory does not take.
    """
    if isinstance(name_or_cfg, TaskFamily):
        return name_or_cfg
    if isinstance(name_or_cfg, str):
        cfg: dict[str, Any] = {"name": name_or_cfg}
    elif isinstance(name_or_cfg, Mapping) or hasattr(name_or_cfg, "items"):
        cfg = _to_plain(name_or_cfg)
    else:
        raise TypeError(
            f"make_task_family takes a name, a mapping or a TaskFamily, got {name_or_cfg!r}"
        )
    target = cfg.pop("_target_", None)
    kwargs = {k: v for k, v in cfg.items() if not (k.startswith("_") and k.endswith("_"))}
    if target is not None:
        factory = import_object(target)
        if "name" in kwargs and not _accepts(factory, "name"):
            kwargs.pop("name")
        return _build(factory, kwargs, repr(target))
    name = kwargs.pop("name", None)
    if name is None:
        raise ValueError(f"task config needs 'name' or '_target_', got keys {sorted(cfg)}")
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown task family {name!r}; registered: {available_task_families()} "
            "(or give '_target_' with an import path)"
        )
    return _build(_REGISTRY[name], kwargs, repr(name))


# The 3D fluid family, by import path (nothing is imported until it is made); the package's
# other built-in families are registered in ``pearl_fluid/tasks/__init__.py``.
register_task_family("ball_lift_3d", "pearl_fluid.tasks.ball_lift_3d:BallLift3DFamily")
