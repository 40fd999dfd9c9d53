"""Run a benchmark against another git revision of the project, in the same run.

``checkout(rev)`` makes (or reuses) a detached worktree of ``rev`` outside the work tree;
``Worker`` starts a Python process whose ``pearl_fluid`` is imported from a given source
tree and talks to it over a line protocol (one JSON object per line each way), so a parent
can alternate timed blocks between revisions: a change of machine load then hits every side
alike. The worker script is the caller's own file (the benchmark of the working tree), so it
must only use API that both revisions have.

    tree = checkout("d49224b")
    old = Worker(__file__, tree, ["--worker", "--tasks", "4"])
    new = Worker(__file__, REPO, ["--worker", "--tasks", "4"])
    for _ in range(rounds):
        for w in (old, new):
            rows.append(w.call({"cmd": "run", "steps": 10}))
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def checkout(rev: str) -> Path:
    """A detached worktree of ``rev`` (made once, then reused) in the system's temp dir.

    Raises:
        ValueError: ``rev`` is not a commit of this repository.
    """
    git = ["git", "-C", str(REPO)]
    out = subprocess.run(
        [*git, "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        raise ValueError(f"rev={rev!r} is not a commit of {REPO.name}")
    sha = out.stdout.strip()
    tree = Path(tempfile.gettempdir()) / f"pearl-fluid-rev-{sha[:12]}"
    if not (tree / "pearl_fluid").is_dir():
        subprocess.run([*git, "worktree", "prune"], check=True, capture_output=True)
        subprocess.run(
            [*git, "worktree", "add", "--detach", str(tree), sha], check=True, capture_output=True
        )
    return tree


def short_rev(rev: str = "HEAD") -> str:
    """``git rev-parse --short`` of ``rev`` in this repository."""
    out = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--short", rev],
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip()


class Worker:
    """A benchmark process importing ``pearl_fluid`` from ``tree``.

    Args:
        script: the worker's script (run as ``python script *args``).
        tree: source tree whose ``pearl_fluid`` the worker imports.
        args: the worker's command line; it answers each request line with one JSON line
            (the first line it prints, before any request, is its own JSON greeting).
    """

    def __init__(self, script: str | Path, tree: Path, args: list[str]) -> None:
        env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        self.tree = tree
        self.proc = subprocess.Popen(
            [sys.executable, str(script), *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            text=True,
            bufsize=1,
        )
        self.hello = self._read()

    def call(self, request: dict[str, Any]) -> dict[str, Any]:
        """Send one request, return the worker's answer."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        return self._read()

    def _read(self) -> dict[str, Any]:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            raise RuntimeError(f"benchmark worker on {self.tree} exited with code {code}")
        return json.loads(line)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()  # type: ignore[union-attr]
            self.proc.wait(timeout=30)


def take_stdout():
    """Worker side, first thing: the protocol's stream, with fd 1 sent to stderr.

    Anything else the worker's libraries print (Taichi's banner, from Python or C++) would
    break the protocol, so the real stdout is kept for the answers alone.
    """
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    return out


def serve(handler, out, hello: dict[str, Any] | None = None) -> None:
    """Worker side: greet (``{"pid": ..., **hello}``), then answer each JSON request line with
    ``handler(request)`` until stdin closes."""
    out.write(json.dumps({"pid": os.getpid(), **(hello or {})}) + "\n")
    for line in sys.stdin:
        out.write(json.dumps(handler(json.loads(line))) + "\n")
