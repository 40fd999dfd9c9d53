"""Collection in a second process, one iteration ahead of the updates (``train.overlap``).

Sequentially, iteration ``i`` collects its data ``D_i`` with the weights ``theta_{i-1}`` and then
trains ``theta_{i-1} -> theta_i`` on the buffers holding ``D_i``; one core does both in turn. With
``train.overlap=true`` a collector process (the simulator, on a core of its own) collects
``D_{i+1}`` with ``theta_{i-1}`` while the learner (this process) trains on ``D_i``::

    learner    | ingest D_1 | train U_1 | ingest D_2 | train U_2 | ...
    collector  | D_1 (th_0) | D_2 (th_0)             | D_3 (th_1)             | ...

So the data of iteration ``i`` come from the policy and encoder of iteration ``i - 2``: at most one
iteration staler than sequential collection (``collect/policy_iteration`` in ``metrics.csv``).
Everything else is PEARL's schedule unchanged: the same phases, the same number of env steps and
updates, the encoder buffer of a task cleared and refilled with the new data before the updates
that use it.

The schedule is fixed, not timing-dependent, which keeps a run reproducible and its resume exact:
each request carries the weights it must act with, and the collector's random streams (its NumPy
generator, its agent's torch generator, its global torch and Python states) are its own, reported
after each collection and restored from the checkpoint. A checkpoint at the end of iteration
``i`` holds the request in flight (``theta_{i-1}`` and the streams where ``D_{i+1}`` starts), and
a resume sends it again. After the last iteration the collection in flight is dropped (the
checkpoint keeps its request, so extending the run with ``train.num_iterations`` continues the
same schedule).

The collector builds its own run (family, tasks, env, observation adapter and agent from the
config) with the spawn start method, while the learner does phase 0; it then takes the trained
observation adapter once. It holds an encoder buffer for the posterior of the tasks it collects
on (cleared per task, as the learner's) and no RL buffer of its own.
"""

from __future__ import annotations

import json
import pickle
import random
import socket
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.config import to_yaml
from pearl_fluid.train import checkpoint as ck_io
from pearl_fluid.train.logging import RunLogger
from pearl_fluid.train.rollout import Trajectory

#: Entropy word that separates the collector's random streams from the learner's.
COLLECTOR_STREAM = 0x_C011EC7

#: Seconds to wait for a collector to build its run or to finish a collection before the
#: learner checks that it is still alive (it waits as long as the process lives).
POLL_S = 5.0


@dataclass
class Collected:
    """One iteration's data as the collector hands it over."""

    ids: list[int]
    # (task, obs, actions, rewards, next_obs, terminals, add_to_enc_buffer) in collection order
    records: list[tuple[Any, ...]]
    returns_prior: list[float]
    returns_posterior: list[float]
    counters: dict[str, int]  # env_steps, nonfinite, ball_exits, dropped_particles
    busy_s: float  # the collector's own wall time for this collection
    streams_after: dict[str, Any]  # the collector's random streams at the end
    policy_iteration: int  # the iteration whose weights acted


def initial_streams(seed: int) -> dict[str, Any]:
    """The collector's random streams at the start of a run, derived from ``seed`` and distinct
    from the learner's: in the format of :func:`checkpoint.rng_state`, plus ``agent`` (the
    collector agent's torch generator)."""
    seq = np.random.SeedSequence([int(seed), COLLECTOR_STREAM])
    generator = np.random.default_rng(seq)
    torch_seed, python_seed, agent_seed = (int(x) for x in seq.generate_state(3) % (2**31 - 1))
    return {
        "numpy": json.dumps(generator.bit_generator.state),
        "torch": torch.Generator().manual_seed(torch_seed).get_state(),
        "python": json.dumps(random.Random(python_seed).getstate()),
        "agent": torch.Generator().manual_seed(agent_seed).get_state(),
    }


def _send(conn: Connection, message: tuple[str, Any]) -> None:
    # Plain pickle: Connection.send's pickler would hand torch tensors over as shared memory,
    # which needs a multiprocessing parent; the weights are small enough to copy.
    conn.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))


def _recv(conn: Connection) -> tuple[str, Any]:
    return pickle.loads(conn.recv_bytes())


class OverlappedCollector:
    """The learner's handle on the collector process (see the module docstring).

    Args:
        cfg: the run config (the collector rebuilds its run from it).
    """

    def __init__(self, cfg: DictConfig) -> None:
        # A fresh interpreter on ``python -m`` rather than multiprocessing's spawn, which
        # re-imports the caller's main script (and would rerun a script without a main guard).
        mine, theirs = socket.socketpair()
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "pearl_fluid.train.collector", str(theirs.fileno())],
            pass_fds=[theirs.fileno()],
        )
        theirs.close()
        self._conn = Connection(mine.detach())
        _send(self._conn, ("config", to_yaml(cfg)))
        self._ready = False
        self._in_flight = False
        # The request in flight, or the one to send first: weights, streams, policy iteration.
        self._pending: dict[str, Any] | None = None
        self._streams = initial_streams(int(cfg.seed))

    # ------------------------------------------------------------------------------ protocol
    def _receive(self, what: str) -> Any:
        """Wait for the collector's next message; raise with its traceback if it failed."""
        while not self._conn.poll(POLL_S):
            if self._proc.poll() is not None:
                raise RuntimeError(
                    f"the collector process (train.overlap) exited with code "
                    f"{self._proc.returncode} while {what}"
                )
        try:
            kind, body = _recv(self._conn)
        except (EOFError, OSError) as err:
            self._proc.wait(timeout=30)
            raise RuntimeError(
                f"the collector process (train.overlap) exited with code "
                f"{self._proc.returncode} while {what}"
            ) from err
        if kind == "error":
            raise RuntimeError(
                f"the collector process (train.overlap) failed while {what}:\n{body}"
            )
        return body

    def start(self, adapter_state: dict[str, Any]) -> None:
        """Hand the trained observation adapter over (once phase 0 is done)."""
        if not self._ready:
            self._receive("building its run")
            self._ready = True
        _send(self._conn, ("adapter", adapter_state))

    def request(self, weights: dict[str, Any], policy_iteration: int) -> None:
        """Start collecting the next iteration's data with ``weights`` (if none is in flight:
        a resumed run sends the saved request first)."""
        if self._in_flight:
            raise RuntimeError("a collection is already in flight")
        if self._pending is None:
            self._pending = {
                "weights": weights,
                "streams": self._streams,
                "policy_iteration": int(policy_iteration),
            }
        _send(self._conn, ("collect", self._pending))
        self._in_flight = True

    def receive(self) -> Collected:
        """The data of the request in flight (waits for it)."""
        if not self._in_flight:
            raise RuntimeError("no collection is in flight")
        got: Collected = self._receive("collecting")
        self._in_flight = False
        self._pending = None
        self._streams = got.streams_after
        return got

    @property
    def in_flight(self) -> bool:
        """A request has been sent and its data not yet received."""
        return self._in_flight

    # ---------------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """What a resume needs: the request in flight (or to send first) and the streams."""
        return {"pending": self._pending, "streams": self._streams}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (before the first request)."""
        if self._in_flight:
            raise RuntimeError("cannot restore a collector with a collection in flight")
        self._pending = state.get("pending")
        self._streams = state["streams"]

    def close(self) -> None:
        """Stop the collector process (a collection in flight is dropped)."""
        if self._proc.poll() is None:
            try:
                if not self._in_flight:
                    _send(self._conn, ("stop", None))
                    self._proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                pass
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._conn.close()


def ingest(run: Any, got: Collected, logger: RunLogger | None) -> None:
    """Store one iteration's data into the learner's buffers, as sequential collection does:
    the tasks' encoder buffers cleared first, then every trajectory in collection order."""
    for t in got.ids:
        run.enc_buffer.clear(t)
    for task, obs, actions, rewards, next_obs, terminals, add_enc in got.records:
        tr = Trajectory(obs, actions, rewards, next_obs, terminals)
        run.store(task, tr, add_enc)
    c = run.counters
    for name, value in got.counters.items():
        setattr(c, name, getattr(c, name) + int(value))
    if logger is not None:
        logger.advance(int(got.counters["env_steps"]), {"itr": c.iteration})


# ---------------------------------------------------------------------- the collector process
def _serve(conn: Connection) -> None:
    """The collector process: build the run, then answer requests until told to stop or until
    the learner is gone (its end of the pipe closed)."""
    try:
        from pearl_fluid.train.factories import init_runtime
        from pearl_fluid.train.run import TrainingRun

        kind, cfg_yaml = _recv(conn)
        cfg = OmegaConf.create(cfg_yaml)
        init_runtime(cfg)
        run = TrainingRun(cfg, rl_buffer=False)
        _send(conn, ("ready", None))
    except (EOFError, OSError):
        return  # the learner is gone
    except BaseException:  # reported to the learner, which raises it
        _send(conn, ("error", traceback.format_exc()))
        return
    while True:
        try:
            kind, body = _recv(conn)
        except (EOFError, OSError):
            return  # the learner is gone
        if kind == "stop":
            return
        try:
            if kind == "adapter":
                run.adapter.load_state_dict(body)
                continue
            _send(conn, ("collected", _collect(run, body)))
        except (BrokenPipeError, OSError):
            return
        except BaseException:  # reported to the learner, which raises it
            _send(conn, ("error", traceback.format_exc()))
            return


def _collect(run: Any, request: dict[str, Any]) -> Collected:
    """One iteration's collection with the request's weights and streams."""
    t0 = time.perf_counter()
    run.agent.load_acting_state(request["weights"])
    streams = request["streams"]
    run.generator = ck_io.restore_rng(streams)
    run.agent.generator.set_state(streams["agent"])
    before = dict(vars(run.counters))
    records: list[tuple[Any, ...]] = []

    def record(task: int, tr: Trajectory, add_to_enc_buffer: bool) -> None:
        data = (tr.obs, tr.actions, tr.rewards, tr.next_obs, tr.terminals)
        records.append((int(task), *data, bool(add_to_enc_buffer)))
        if add_to_enc_buffer:  # the posterior of the tasks being collected reads it
            run.enc_buffer.add(task, *data)

    ids, r_prior, r_post = run.collect_iteration(None, sink=record)
    names = ("env_steps", "nonfinite", "ball_exits", "dropped_particles")
    counters = {k: int(getattr(run.counters, k)) - int(before[k]) for k in names}
    after = ck_io.rng_state(run.generator)
    after["agent"] = run.agent.generator.get_state()
    return Collected(
        ids=[int(t) for t in ids],
        records=records,
        returns_prior=[float(r) for r in r_prior],
        returns_posterior=[float(r) for r in r_post],
        counters=counters,
        busy_s=time.perf_counter() - t0,
        streams_after=after,
        policy_iteration=int(request["policy_iteration"]),
    )


if __name__ == "__main__":
    # Run as the imported module, so that what it pickles names pearl_fluid.train.collector.
    from pearl_fluid.train import collector

    collector._serve(Connection(int(sys.argv[1])))
