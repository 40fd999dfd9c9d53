"""A sampling MPC for BallLift (2D and 3D) that plans in exact clones of the real simulator.

The reference ceiling of the task: a controller whose model *is* the simulator. The real
episode runs in env 0 of one batched solver (``BallLift(..., planning_envs=N)``, or
``BallLift3D``); before
every control step the planner copies env 0 into the N scratch envs (``BallLiftSim.copy_env``,
device-side) and scores action sequences there, all clones stepping together in one solver
launch per step.

Optimiser: the cross-entropy method (CEM) over open-loop sequences of ``horizon`` actions.
Round 1 scores the warm start (the previous best plan shifted by one step, its last action
repeated), the PD controller in closed loop (``include_pd``: the clone runs
``PDController`` on its own state, and its executed actions become a sequence like the
others), and Gaussian perturbations of the warm start (each held for ``hold`` steps); later
rounds sample around the mean of the ``elites`` best sequences, with their spread. The first
action of the best sequence seen in any round is executed and its sequence is the next warm
start.

Score: the sum of the env's reward over the horizon plus a terminal value, the last reward
continued with discount ``terminal_discount`` (``r_H * g / (1 - g)``, 19 rewards at 0.95). A
clone whose ball leaves the box (or whose simulation goes non-finite) stops and earns nothing
more, terminal value included: leaving the box forfeits the rest of the episode, and a
horizon of half a second alone would price that at only the few steps it can see.

Two modes, differing only in what the clones know of the future turbulence:

- ``oracle``: the clones run the real env's own turbulence stream (same seed and draw
  counter), so they see the future exactly. An upper bound that no causal controller can
  beat.
- ``fair``: every plan is scored over ``draws`` fresh streams, the same for every candidate
  (common random numbers), each starting from the present fluctuation. What a planner with a
  perfect model but an unknown future can do: a sequence scores the mean over the draws.

In ``oracle`` mode the predicted return of the executed step equals the real reward (the
clones are bitwise copies on the CPU with one thread), which ``last_plan`` lets a test check.

Actions have the env's size A (``sim.n_act``: 2 in 2D; 4 in 3D, the tube's x and z
accelerations and its two tilt accelerations): every sequence is (horizon, A), perturbed
entry by entry, and the PD candidate is the 3D ``PDController`` on a 3D env.

Cost: ``rounds * horizon`` batched control steps of ``1 + candidates * draws`` envs per real
step; see ``MPCController.wall_time_s``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from pearl_fluid.envs.controllers import PDController

MODES = ("oracle", "fair")


@dataclass
class MPCConfig:
    """Settings of the sampling MPC (module docstring).

    Attributes:
        mode: ``"oracle"`` (clones share the future turbulence) or ``"fair"`` (each draws
            its own).
        horizon: planned control steps (0.04 s each by default).
        candidates: action sequences scored per round.
        draws: turbulence draws each sequence is scored over (``fair``; 1 in ``oracle``,
            where every draw would be the same). The env needs ``candidates * draws``
            planning envs.
        rounds: CEM rounds per control step.
        elites: best sequences whose mean and spread seed the next round.
        hold: perturbations are drawn once per ``hold`` steps and held (piecewise-constant
            noise): a sequence then has ``horizon / hold`` free knots instead of
            ``horizon``, which few candidates search far better (temporally correlated
            noise, as iCEM's coloured noise).
        init_std: spread of the first round's perturbations (actions are in [-1, 1]).
        min_std: floor of the spread in later rounds.
        include_pd: score the PD controller in closed loop among the first round's candidates.
        terminal_discount: discount g of the terminal value ``r_H * g / (1 - g)`` (0 = none).
        seed: seed of the perturbations and of the fair mode's turbulence draws.
    """

    mode: str = "oracle"
    horizon: int = 12
    candidates: int = 7
    draws: int = 1
    rounds: int = 2
    elites: int = 2
    hold: int = 1
    init_std: float = 0.5
    min_std: float = 0.05
    include_pd: bool = True
    terminal_discount: float = 0.95
    seed: int = 0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field and its allowed range."""
        if self.mode not in MODES:
            raise ValueError(f"mode={self.mode!r} unknown; allowed {list(MODES)}")
        for name, lo, hi in (
            ("horizon", 1, 1000),
            ("candidates", 1, 256),
            ("draws", 1, 64),
            ("rounds", 1, 100),
            ("elites", 1, 256),
            ("hold", 1, 1000),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}={v!r} out of range; allowed ints in [{lo}, {hi}]")
        if self.elites > self.candidates:
            raise ValueError(f"elites={self.elites} must be <= candidates={self.candidates}")
        if self.mode == "oracle" and self.draws != 1:
            raise ValueError("draws must be 1 in oracle mode (every draw is the real future)")
        for name in ("init_std", "min_std"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v <= 2):
                raise ValueError(f"{name}={v!r} out of range; allowed [0, 2]")
        g = self.terminal_discount
        if not (isinstance(g, int | float) and 0 <= g < 1):
            raise ValueError(f"terminal_discount={g!r} out of range; allowed [0, 1)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {self.seed!r}")

    @property
    def clones(self) -> int:
        """Planning envs needed: ``candidates * draws``."""
        return self.candidates * self.draws


def make_mpc_env(
    task: Mapping[str, Any] | None,
    config: Any = None,
    mpc: MPCConfig | Mapping[str, Any] | None = None,
    env_class: type | None = None,
):
    """A BallLift env with the planning envs that an MPC of settings ``mpc`` needs.

    Args:
        task: task parameters (None = the env's defaults).
        config: the env's settings (a config object or a mapping of its fields).
        mpc: the planner's settings (``MPCConfig`` or a mapping of its fields).
        env_class: ``BallLift`` or ``BallLift3D``; None = ``BallLift3D`` for a
            ``BallLift3DConfig`` (what the ``ball_lift_3d`` family holds), else ``BallLift``.
    """
    from pearl_fluid.envs.ball_lift import BallLift
    from pearl_fluid.envs.ball_lift_3d import BallLift3D, BallLift3DConfig

    cfg = _mpc_config(mpc)
    if env_class is None:
        env_class = BallLift3D if isinstance(config, BallLift3DConfig) else BallLift
    return env_class(task, config, planning_envs=cfg.clones)


class MPCController:
    """Sampling MPC over clones of ``env``'s simulator (module docstring).

    Args:
        env: a ``BallLift`` or ``BallLift3D`` made with ``planning_envs >= candidates *
            draws`` (see ``make_mpc_env``); the controller drives its env 0.
        task: unused (the clones copy env 0's task).
        **settings: ``MPCConfig`` fields, or ``config=MPCConfig(...)``.

    Attributes:
        wall_time_s: planning seconds since the last ``reset``.
        last_plan: after ``act``: ``{"sequence": (H, A), "predicted_rewards": (H,),
            "score": float}`` of the executed plan (the mean over draws in ``fair`` mode).
    """

    def __init__(self, env: Any = None, task: Any = None, **settings: Any) -> None:
        cfg = settings.pop("config", None)
        self.cfg = _mpc_config(cfg if cfg is not None else settings)
        if cfg is not None and settings:
            raise ValueError(f"give config= or MPCConfig fields, not both: {sorted(settings)}")
        sim = getattr(getattr(env, "unwrapped", env), "sim", None)
        if sim is None or not hasattr(sim, "copy_env"):
            raise ValueError("MPCController needs a BallLift env (make_mpc_env builds one)")
        if sim.num_envs - 1 < self.cfg.clones:
            raise ValueError(
                f"MPCController({self.cfg.mode}) needs {self.cfg.clones} planning envs "
                f"(candidates x draws), the env has {sim.num_envs - 1}; build it with "
                f"make_mpc_env(task, config, mpc) or BallLift(..., planning_envs="
                f"{self.cfg.clones})"
            )
        self.env, self.sim = env, sim
        self.clone_ids = list(range(1, 1 + self.cfg.clones))
        self.pd = PDController(env, index=0)
        self.rng = np.random.default_rng(self.cfg.seed)
        self.plan: np.ndarray | None = None
        self.wall_time_s = 0.0
        self.last_plan: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        """Forget the plan; restart the sampler (from ``seed`` mixed with the config's)."""
        self.rng = np.random.default_rng([self.cfg.seed, 0 if seed is None else int(seed)])
        self.plan = None
        self.wall_time_s = 0.0
        self.last_plan = {}

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping | None = None) -> np.ndarray:
        """Plan from the real env's present state; returns the (A,) float32 action."""
        t0 = time.perf_counter()
        cfg, H, A = self.cfg, self.cfg.horizon, self.sim.n_act
        mean = np.zeros((H, A)) if self.plan is None else self.plan
        std = np.full((H, A), cfg.init_std)
        state = np.asarray(obs["state"], dtype=np.float32)
        draw_seeds = self.rng.integers(0, 2**31 - 1, size=cfg.draws)
        best = (-math.inf, None, None)  # score, sequence, predicted rewards
        for r in range(cfg.rounds):
            knots = -(-H // cfg.hold)
            noise = self.rng.standard_normal((cfg.candidates, knots, A))
            noise = np.repeat(noise, cfg.hold, axis=1)[:, :H]
            seqs = mean[None] + std[None] * noise
            seqs[0] = mean
            pd_row = 1 if (r == 0 and cfg.include_pd and cfg.candidates > 1) else None
            # float32, as the env receives an executed action: the clones then see exactly it
            seqs = np.clip(seqs, -1.0, 1.0).astype(np.float32).astype(np.float64)
            scores, rewards, seqs = self._score(seqs, pd_row, state, draw_seeds)
            k = int(np.argmax(scores))
            if scores[k] > best[0]:
                best = (float(scores[k]), seqs[k].copy(), rewards[k].copy())
            elite = seqs[np.argsort(scores)[::-1][: cfg.elites]]
            mean = elite.mean(0)
            std = np.maximum(elite.std(0), cfg.min_std)
        score, seq, predicted = best
        self.plan = np.concatenate([seq[1:], seq[-1:]], 0)
        self.last_plan = {"sequence": seq, "predicted_rewards": predicted, "score": score}
        self.wall_time_s += time.perf_counter() - t0
        return seq[0].astype(np.float32)

    def _score(
        self, seqs: np.ndarray, pd_row: int | None, state: np.ndarray, draw_seeds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll every candidate out in its clones; (scores (C,), rewards (C, H), seqs)."""
        cfg, sim = self.cfg, self.sim
        C, D, H = cfg.candidates, cfg.draws, cfg.horizon
        ids = self.clone_ids
        for j, e in enumerate(ids):
            sim.copy_env(0, e)
            if cfg.mode == "fair":
                sim.solver.reseed_turbulence(e, int(draw_seeds[j % D]))
        seqs = seqs.copy()
        rewards = np.zeros((len(ids), H))
        alive = np.ones(len(ids), dtype=bool)
        states = np.repeat(state[None], len(ids), 0)
        actions = np.zeros((sim.num_envs, sim.n_act))
        for h in range(H):
            for j, e in enumerate(ids):
                c = j // D
                if c == pd_row:
                    seqs[c, h] = self.pd.act({"state": states[j]})
                actions[e] = seqs[c, h]
            live = [e for j, e in enumerate(ids) if alive[j]]
            if not live:
                break
            sim.run(actions, live)
            out = sim.observe(with_field=False)
            for j, e in enumerate(ids):
                if alive[j]:
                    rewards[j, h] = out["reward"][e]
                    states[j] = out["state"][e]
                    if out["ball_left_box"][e] or out["nonfinite"][e]:
                        alive[j] = False
        g = cfg.terminal_discount
        per_clone = rewards.sum(1) + alive * rewards[:, -1] * (g / (1.0 - g))
        scores = per_clone.reshape(C, D).mean(1)
        return scores, rewards.reshape(C, D, H).mean(1), seqs

    def summary(self) -> dict[str, Any]:
        """The settings and the planning time (for result files)."""
        return {**asdict(self.cfg), "wall_time_s": self.wall_time_s}


def _mpc_config(mpc: MPCConfig | Mapping[str, Any] | None) -> MPCConfig:
    if mpc is None:
        cfg = MPCConfig()
    elif isinstance(mpc, MPCConfig):
        cfg = mpc
    elif isinstance(mpc, Mapping):
        known = set(MPCConfig.__dataclass_fields__)
        bad = sorted(set(mpc) - known)
        if bad:
            raise ValueError(f"unknown MPC settings {bad}; allowed {sorted(known)}")
        cfg = MPCConfig(**dict(mpc))
    else:
        raise TypeError(f"mpc must be an MPCConfig or a mapping, got {mpc!r}")
    cfg.validate()
    return cfg
