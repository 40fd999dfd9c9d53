"""The Taichi runtime of pearl-fluid: one initialisation for every entry point, test and script.

``init_taichi`` is the only place the project calls ``ti.init``. It fixes what the solver's
guarantees rest on:

- ``fast_math=False``: with fast math, LLVM may reassociate the sums of one substep's serial
  loops (``Solver.run_fused``) differently for different batch sizes, so an env alone and the
  same env in a batch would part at rounding level. Exact IEEE arithmetic keeps them bitwise
  equal on one thread, at no measurable cost (BallLift, 4 envs: 246 vs 248 env-steps per CPU
  second, ``experiments/bench_env.py``).
- ``default_fp=f32`` unless asked otherwise, Taichi's own random seed, quiet logging.
"""

from __future__ import annotations

import taichi as ti

ARCHS = ("auto", "cpu", "cuda")


def taichi_ready() -> bool:
    """Whether a Taichi runtime exists in this process."""
    from taichi.lang import impl

    return impl.get_runtime().prog is not None


def init_taichi(
    arch: str = "auto",
    threads: int = 0,
    seed: int = 0,
    debug: bool = False,
    default_fp: str = "f32",
) -> None:
    """Initialise (or re-initialise) Taichi for pearl-fluid.

    Args:
        arch: ``"auto"`` (CUDA when present, else CPU), ``"cpu"`` or ``"cuda"``.
        threads: CPU worker threads; 0 = Taichi's default (all cores). One thread makes runs
            bitwise reproducible and lets the solver fuse each run's substeps into one launch.
        seed: Taichi's random seed (the solver itself draws from its own counter-based hash).
        debug: Taichi's debug mode (bounds checks; slow).
        default_fp: ``"f32"`` or ``"f64"``.

    Raises:
        ValueError: an unknown ``arch`` or ``default_fp``, or ``threads < 0``.
    """
    if arch not in ARCHS:
        raise ValueError(f"arch={arch!r} unknown; allowed {list(ARCHS)}")
    if default_fp not in ("f32", "f64"):
        raise ValueError(f"default_fp={default_fp!r} unknown; allowed 'f32', 'f64'")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"threads must be an int >= 0, got {threads!r}")
    kwargs = {
        "default_fp": ti.f64 if default_fp == "f64" else ti.f32,
        "random_seed": int(seed),
        "debug": bool(debug),
        "fast_math": False,
        "log_level": ti.WARN,
    }
    if threads:
        kwargs["cpu_max_num_threads"] = threads
    archs = {"auto": [ti.cuda, ti.cpu], "cpu": ti.cpu, "cuda": ti.cuda}
    ti.init(arch=archs[arch], **kwargs)


def ensure_taichi(arch: str = "auto", seed: int = 0) -> None:
    """``init_taichi(arch, seed=seed)`` unless a runtime exists (which is used as it is)."""
    if not taichi_ready():
        init_taichi(arch, seed=seed)
