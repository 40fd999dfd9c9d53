"""The Taichi runtime of pearl-fluid: one initialisation for every entry point, test and script.

``init_taichi`` is the only place the project calls ``ti.init``. It fixes what the solver's
guarantees rest on:

- ``fast_math=False``: with fast math, LLVM may reassociate the sums of one substep's serial
  loops (``Solver.run_fused``) differently for different batch sizes, so an env alone and the
  same env in a batch would part at rounding level. Exact IEEE arithmetic keeps them bitwise
  equal on one thread, at no measurable cost (BallLift, 4 envs: 246 vs 248 env-steps per CPU
  second, ``experiments/bench_env.py``).
- ``default_fp=f32`` unless asked otherwise, Taichi's own random seed, quiet logging.

Nothing in the library starts Taichi by itself: ``Solver`` calls ``require_taichi`` and raises
when no runtime exists, so a solver never runs on settings nobody chose. The Hydra entry points
call ``init_taichi`` from the ``sim.*`` settings, the test suite through its ``taichi_cpu``
fixture, scripts at their start. ``ensure_taichi`` is for command functions that may also be
called inside a program that has initialised Taichi already (a test session, a notebook).
"""

from __future__ import annotations

import taichi as ti

ARCHS = ("auto", "cpu", "cuda")

#: What a solver needs first, in the words of its error.
NOT_INITIALISED = (
    "Taichi is not initialised: call pearl_fluid.sim.runtime.init_taichi(arch, threads, seed, "
    "debug, default_fp) before building a Solver or a simulated env (the entry points "
    "pearl-fluid-train, -test, -render and -play do it from the sim.* settings for a task family "
    "whose class sets requires_sim = True; tests request the taichi_cpu fixture)"
)


def taichi_ready() -> bool:
    """Whether a Taichi runtime exists in this process."""
    from taichi.lang import impl

    return impl.get_runtime().prog is not None


def taichi_arch() -> str | None:
    """The backend of the running Taichi runtime: ``"cpu"``, ``"cuda"``, another Taichi arch
    name (``"vulkan"``, ...), or None when Taichi is not initialised."""
    if not taichi_ready():
        return None
    from taichi.lang import impl

    arch = impl.current_cfg().arch
    return "cpu" if arch in (ti.x64, ti.arm64) else arch.name


def require_taichi(arch: str = "auto") -> None:
    """Raise unless a Taichi runtime exists on the backend ``arch`` asks for.

    Args:
        arch: ``"auto"`` accepts any backend; ``"cpu"`` or ``"cuda"`` must be the one running
            (``init_taichi("cuda")`` falls back to the CPU where Taichi finds no GPU).

    Raises:
        RuntimeError: Taichi is not initialised (the message names ``init_taichi``), or it
            runs on another backend than ``arch``.
    """
    running = taichi_arch()
    if running is None:
        raise RuntimeError(NOT_INITIALISED)
    if arch != "auto" and running != arch:
        raise RuntimeError(
            f"arch={arch!r} asked for, but Taichi runs on {running!r}: initialise it with "
            f"pearl_fluid.sim.runtime.init_taichi({arch!r}, ...), or leave arch='auto'"
        )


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


def ensure_taichi(
    arch: str = "auto",
    threads: int = 0,
    seed: int = 0,
    debug: bool = False,
    default_fp: str = "f32",
) -> None:
    """``init_taichi`` with these settings unless a runtime exists, which is then kept.

    For command functions (``pearl_fluid.commands``) that run both as a program's start and
    inside a program that has initialised Taichi already: re-initialising would invalidate
    every field that program built. A kept runtime must run on ``arch`` (``require_taichi``);
    its other settings are its own.

    Args:
        arch, threads, seed, debug, default_fp: as ``init_taichi``.

    Raises:
        ValueError: a bad setting (``init_taichi``).
        RuntimeError: the running runtime is on another backend than ``arch``.
    """
    if taichi_ready():
        require_taichi(arch)
    else:
        init_taichi(arch, threads, seed, debug, default_fp)
