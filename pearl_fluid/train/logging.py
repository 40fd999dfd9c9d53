"""Run logging: ``metrics.csv`` (a row per iteration), ``summary.json``, wandb, progress bar.

The CSV is always written, rewritten atomically after every row so a killed run leaves a valid
file; on resume the rows past the checkpoint's iteration are dropped (they are recomputed), so a
resumed run never duplicates an iteration. wandb goes through the real client: ``offline`` (the
default) writes a local run under ``<run dir>/wandb`` with no account or network, ``online``
uploads, ``disabled`` skips it. The tqdm bar counts environment steps, so its rate is env
steps/s and its ETA covers the whole planned collection budget.
"""

from __future__ import annotations

import csv
import json
import math
import os
import secrets
import tempfile
from collections.abc import Mapping
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from omegaconf import DictConfig

METRICS = "metrics.csv"
SUMMARY = "summary.json"


def _atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file: a failed write leaves ``path`` as it
    was, removes the temporary, and names the file and the cause."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise OSError(err.errno, f"cannot write {path}: {err.strerror}") from err
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(
            err.errno, f"cannot write {path}: {err.strerror} (the previous {path.name} is kept)"
        ) from err


def _clean(value: Any) -> Any:
    """JSON/CSV-friendly scalar: NaN/inf become None, numpy scalars become Python."""
    if hasattr(value, "item") and not isinstance(value, (list, dict)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | Path, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as indented JSON atomically (non-finite floats become ``null``).

    Args:
        path: destination file.
        data: nested mapping of JSON-able values.

    Returns:
        The written path.
    """

    def convert(obj: Any) -> Any:
        if isinstance(obj, Mapping):
            return {str(k): convert(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [convert(v) for v in obj]
        return _clean(obj)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_text(path, json.dumps(convert(data), indent=2) + "\n")
    return path


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``metrics.csv`` back as rows of numbers (empty cells become ``None``).

    Args:
        path: the CSV file.

    Returns:
        One dict per row.
    """
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            rows.append({k: _number(v) for k, v in row.items()})
    return rows


def _number(text: str | None) -> int | float | None:
    """A CSV cell as written: ints stay ints (so a resumed run rewrites "17", not "17.0")."""
    if text in ("", None):
        return None
    try:
        return int(text)
    except ValueError:
        return float(text)


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Delete the ``*.tmp`` files of atomic writes that a killed run left in ``run_dir``.

    Only call it while holding the run's lock: then no writer of those files is alive.

    Returns:
        The files removed.
    """
    if not run_dir.is_dir():
        return []
    stale = [p for p in (*run_dir.glob("*.tmp"), *run_dir.glob("checkpoints/*.tmp"))]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


LOCK = ".lock"


class RunDirLock:
    """One trainer per run directory: ``run_dir/.lock`` holds the owner's PID.

    A second trainer on the same directory is refused (naming the PID) before it writes
    anything, so the first one's run stays whole. A lock whose process no longer exists (a
    killed run) is stale and taken over.
    """

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / LOCK
        self.held = False

    def acquire(self) -> RunDirLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _lock_owner(self.path)
                if pid is not None and pid != os.getpid() and _alive(pid):
                    raise RuntimeError(
                        f"run directory {self.path.parent} is in use by another trainer "
                        f"(PID {pid}, {self.path}); wait for it or choose another run_dir"
                    ) from None
                self.path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            self.held = True
            return self
        raise RuntimeError(f"could not take the run-directory lock {self.path}")

    def release(self) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


def _lock_owner(path: Path) -> int | None:
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLogger:
    """All metric sinks of one run.

    Args:
        run_dir: the run directory (``metrics.csv`` and ``summary.json`` go there).
        logger_cfg: the ``logger`` config section (mode, project, ..., progress).
        config: the resolved run config (sent to wandb).
        total_steps: planned environment steps (the progress bar's total).
        resume_iteration: when resuming, the checkpoint's last finished iteration: CSV rows
            beyond it are dropped; None starts a fresh CSV.
        initial_steps: env steps already done (resume), the bar's starting point.
        run_id: wandb run id (kept across resumes so the wandb run continues).
    """

    def __init__(
        self,
        run_dir: str | Path,
        logger_cfg: Mapping[str, Any],
        config: Mapping[str, Any],
        total_steps: int,
        resume_iteration: int | None = None,
        initial_steps: int = 0,
        run_id: str | None = None,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.run_dir / METRICS
        self.rows: list[dict[str, Any]] = []
        if resume_iteration is not None and self.csv_path.is_file():
            kept = [
                r
                for r in read_metrics(self.csv_path)
                if (r.get("iteration") or 0) <= resume_iteration
            ]
            self.rows = [{k: v for k, v in r.items() if v is not None} for r in kept]
        self.mode = str(logger_cfg.get("mode", "disabled"))
        self.run_id = run_id
        self._wandb = None
        if self.mode != "disabled":
            self._start_wandb(logger_cfg, config)
        self._bar = None
        if logger_cfg.get("progress", True):
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=max(int(total_steps), 1),
                initial=min(initial_steps, max(int(total_steps), 1)),
                unit="step",
                unit_scale=True,
                dynamic_ncols=True,
                desc="meta-train",
                smoothing=0.1,
            )

    def _start_wandb(self, logger_cfg: Mapping[str, Any], config: Mapping[str, Any]) -> None:
        os.environ["WANDB_DIR"] = str(self.run_dir)
        os.environ.setdefault("WANDB_SILENT", "true")
        import wandb

        if self.run_id is None:
            # wandb run ids are short lowercase alphanumerics; kept across resumes.
            self.run_id = secrets.token_hex(4)
        self._wandb = wandb.init(
            project=logger_cfg.get("project"),
            entity=logger_cfg.get("entity"),
            group=logger_cfg.get("group"),
            tags=list(logger_cfg.get("tags") or []),
            config=dict(config),
            mode=self.mode,
            dir=str(self.run_dir),
            id=self.run_id,
            resume="allow",
            name=self.run_dir.name,
        )

    @property
    def wandb_dir(self) -> Path | None:
        """The local wandb run folder (None when wandb is disabled)."""
        if self._wandb is None:
            return None
        return Path(self._wandb.dir).parent

    def advance(self, env_steps: int, postfix: Mapping[str, Any] | None = None) -> None:
        """Move the progress bar by ``env_steps`` environment steps.

        Args:
            env_steps: steps collected since the last call.
            postfix: short fields shown after the bar (e.g. iteration, return).
        """
        if self._bar is None:
            return
        self._bar.update(env_steps)
        if postfix:
            self._bar.set_postfix({k: _clean(v) for k, v in postfix.items()}, refresh=False)

    def log(self, row: Mapping[str, Any]) -> None:
        """Append one iteration's metrics to the CSV (and wandb).

        Args:
            row: flat mapping of metric name to number; must contain ``iteration``.
        """
        clean = {k: _clean(v) for k, v in row.items()}
        self.rows.append(clean)
        columns: list[str] = []
        for r in self.rows:
            columns.extend(k for k in r if k not in columns)
        lines: list[str] = []

        class _Sink:
            def write(self, s: str) -> None:
                lines.append(s)

        writer = csv.DictWriter(_Sink(), fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
        _atomic_write_text(self.csv_path, "".join(lines))
        if self._wandb is not None:
            self._wandb.log(
                {k: v for k, v in clean.items() if v is not None}, step=int(row["iteration"])
            )

    def summary(self, data: Mapping[str, Any]) -> Path:
        """Write ``summary.json`` (and the wandb run summary).

        Args:
            data: the run's final numbers.

        Returns:
            Path of ``summary.json``.
        """
        if self._wandb is not None:
            for k, v in data.items():
                if isinstance(v, (int, float)):
                    self._wandb.summary[k] = v
        return write_json(self.run_dir / SUMMARY, data)

    def close(self) -> None:
        """Close the bar and finish the wandb run (needed between jobs of a sweep)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None


def resolve_run_dir(cfg: DictConfig) -> Path:
    """The run directory: ``train.resume``, else ``run_dir``, else Hydra's output dir.

    Args:
        cfg: the run config.

    Returns:
        The directory (not created).
    """
    if cfg.train.resume:
        return Path(cfg.train.resume).expanduser()
    if cfg.run_dir:
        return Path(cfg.run_dir).expanduser()
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:  # not inside a Hydra app
        return Path("outputs") / datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
