"""Shared core of the BallLift envs: one batched solver, E tasks, observation and reward maths.

``BallLiftSim`` owns a ``pearl_fluid.sim.Solver`` with ``n_envs = E`` and does everything that
the single env (``BallLift``, E = 1) and the vector env (``BallLiftVectorEnv``) have in common:
applying a task's physical parameters (runtime fields, never a recompile), resetting one
environment's scene from a NumPy generator, stepping all active environments in ONE
``solver.run`` call, and turning the solver's batched read-outs into observations and rewards.
The two envs' observation space, ``info`` dict, per-env observation and HUD text are here too
(``make_observation_space``, ``step_info``, ``single_obs``, ``hud_lines``).
Because both envs run exactly this code, env i of a batch sees the same episode as a single
env with the same task and seed (up to the solver's batched-vs-single guarantee).

The class is the 2D env's; what depends on the dimension is in four methods
(``_place_bodies``, ``_state_vector``, ``sample_field``, ``frame``) and the class attributes
``default_task`` and ``state_names``, which ``ball_lift_3d_core.BallLift3DSim`` overrides. The
rest (tasks, stepping, rewards, termination, shaping, snapshots) is one code path, sized by the
solver's dimension (``n_act`` action entries: 2 in 2D, 4 in 3D).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from pearl_fluid.envs.ball_lift_spec import (
    DEFAULT_TASK,
    STATE_BOUND,
    STATE_DIM,
    STATE_NAMES,
    TASK_KEYS,
    BallLiftConfig,
    complete_task,
    make_config,
    reward_constants,
    reward_terms,
)

__all__ = [
    "DEFAULT_TASK",
    "EPISODE_METRICS",
    "STATE_BOUND",
    "STATE_DIM",
    "STATE_NAMES",
    "TASK_KEYS",
    "BallLiftConfig",
    "BallLiftSim",
    "complete_task",
    "make_config",
    "reward_constants",
    "reward_terms",
]


class BallLiftSim:
    """E BallLift environments in one solver (see the module docstring).

    Args:
        tasks: one task mapping per environment (``complete_task`` fills defaults).
        config: environment settings.

    Attributes:
        solver: the ``pearl_fluid.sim.Solver`` (n_envs = E).
        dim: space dimensions of the solver (2 here, 3 in ``BallLift3DSim``).
        n_act: action entries per env (tube accelerations): 2 in 2D, 4 in 3D.
        timing: cumulative wall seconds ``{"solver": ..., "observe": ...}`` (``Solver.run``
            calls, and reading + computing observations and rewards).
    """

    #: Values of the task parameters a task leaves out.
    default_task: Mapping[str, Any] = DEFAULT_TASK
    #: Meaning of each entry of the ``state`` observation.
    state_names: tuple[str, ...] = STATE_NAMES

    def __init__(self, tasks: Sequence[Mapping[str, Any] | None], config: BallLiftConfig) -> None:
        from pearl_fluid.sim import Solver, SolverConfig

        if len(tasks) < 1:
            raise ValueError("BallLiftSim needs at least one task")
        self.config = config
        self.num_envs = len(tasks)
        self.tasks = [complete_task(t, self.default_task) for t in tasks]
        solver_cfg = SolverConfig(
            **config.solver_kwargs(),
            n_envs=self.num_envs,
            ball_in_box=config.ball_walls,
            time_step=config.time_step,
        )
        self.solver = Solver(solver_cfg)
        self.solver_config = solver_cfg
        self.domain = tuple(float(d) for d in solver_cfg.domain)
        self.dim = int(solver_cfg.dim)
        self.n_act = 2 * (self.dim - 1)
        defaults = solver_cfg.default_params()
        # Fixed normalisation scales of the tube entries (from the solver defaults, identical
        # for every task, so the observation never leaks a task parameter through its scale).
        self.tube_speed_scale = float(defaults["tube_max_speed"])
        self.tube_omega_scale = float(defaults["tube_max_omega"])
        self.tube_angle_scale = float(defaults["tube_angle_limit"])
        # Per env: (m/s^2, rad/s^2) in 2D; (m/s^2, m/s^2, rad/s^2, rad/s^2) in 3D.
        self.accel_limits = np.zeros((self.num_envs, self.n_act))
        self.n_c = np.zeros(self.num_envs)
        self.n_v = np.zeros(self.num_envs)
        # The seed's constants (both tolerances at the seed's choice), for reporting only.
        self.seed_n = np.zeros((self.num_envs, 2))
        self.target = np.zeros(self.num_envs)
        self.radius = np.zeros(self.num_envs)
        self.steps = np.zeros(self.num_envs, dtype=np.int64)  # env steps in this episode
        # Shaping potential Phi of each env's last observation in its episode (0 when off).
        self.potential = np.zeros(self.num_envs)
        self.field_density = float(solver_cfg.density)
        floor = config.ball_floor
        self.ball_floor = float(solver_cfg.tube_length + 0.03 if floor is None else floor)  # m
        # Fixed steps: whole substeps per control period (and warm-up), so the solver's run()
        # never carries a remainder and an env step is the same alone or in any batch.
        # Adaptive steps: each run ends exactly after its duration.
        dt = float(self.solver.dt)
        if config.time_step == "fixed":
            self.step_duration = max(1, round(config.control_period / dt)) * dt
            self.warmup_duration = round(config.warmup_time / dt) * dt
        else:
            self.step_duration = float(config.control_period)
            self.warmup_duration = float(config.warmup_time)
        self.timing = {"solver": 0.0, "observe": 0.0}
        # Ball and tube read-outs of the last observe(), reused by frame() (None = stale).
        self._last_read: tuple[dict, dict] | None = None
        for e, task in enumerate(self.tasks):
            self.apply_task(e, task)

    # ---- tasks and resets -----------------------------------------------------------------
    def apply_task(self, e: int, task: Mapping[str, Any] | None) -> None:
        """Set env ``e``'s physical parameters (runtime fields; no recompilation)."""
        t = complete_task(task, self.default_task)
        H = self.domain[1]
        r = t["ball_radius"]
        if not r < 0.25 * min(self.domain):
            raise ValueError(f"ball_radius={r} m must be < {0.25 * min(self.domain)} m")
        lo = self.ball_floor + r
        if not lo < t["target_height"] < H - r:
            raise ValueError(
                f"target_height={t['target_height']} m must be in (ball_floor + ball_radius, "
                f"H - ball_radius) = ({lo:.3g}, {H - r:.3g}) m"
            )
        half_w = 0.5 * t["outlet_width"] + float(self.solver_config.tube_wall)  # m
        # The tube may travel the whole floor, so it can reach a ball resting at a side
        # wall (the solver's default stops it 15 % short of each side).
        limits = {"tube_x_limits": (half_w, self.domain[0] - half_w)}
        if self.dim == 3:
            limits["tube_z_limits"] = (half_w, self.domain[2] - half_w)
        self.solver.set_params(
            e,
            gravity=(0.0, -t["gravity"], 0.0)[: self.dim],
            sound_speed=t["sound_speed"],
            viscosity=t["viscosity"],
            emit_material=t["material"],
            jet_speed=t["jet_speed"],
            outlet_width=t["outlet_width"],
            turbulence_amplitude=t["turbulence_amplitude"],
            turbulence_time_scale=t["turbulence_time_scale"],
            **limits,
            ball_floor=self.ball_floor,
        )
        params = self.solver.get_params(e)
        # One linear limit per horizontal axis, then one angular limit per tilt.
        limit = (params["tube_max_accel"], params["tube_max_alpha"])
        self.accel_limits[e] = np.repeat(limit, self.dim - 1)
        self.tasks[e] = t
        self._last_read = None
        self.n_c[e], self.n_v[e] = reward_constants(
            t,
            self.domain,
            self.ball_floor,
            self.config.reward_height_tolerance,
            self.config.reward_speed_tolerance,
        )
        self.seed_n[e] = reward_constants(t, self.domain, self.ball_floor)
        self.target[e] = t["target_height"]
        self.radius[e] = r

    def reset_scene(self, e: int, rng: np.random.Generator) -> None:
        """Clear env ``e`` and place the tube (floor) and the ball (near the top) from ``rng``."""
        self.solver.reset_env(e)
        self._last_read = None
        self.seed_turbulence(e, int(rng.integers(0, 2**31 - 1)))
        self._place_bodies(e, rng)
        self.steps[e] = 0

    def _place_bodies(self, e: int, rng: np.random.Generator) -> None:
        """The tube upright at the floor's centre and the ball above it near the top, each
        spread uniformly (``tube_start_spread``, ``ball_start_spread``) by ``rng``."""
        cfg, t = self.config, self.tasks[e]
        W, H = self.domain
        s = self.solver
        tube_x = W / 2 + rng.uniform(-cfg.tube_start_spread, cfg.tube_start_spread)
        s.add_tube(tube_x, 0.0, env=e)
        r = t["ball_radius"]
        ball_x = tube_x + rng.uniform(-cfg.ball_start_spread, cfg.ball_start_spread)
        ball_y = max(H - r - cfg.ball_start_gap, t["target_height"])
        s.add_ball((ball_x, ball_y), r, t["ball_density"], env=e)

    # ---- snapshots (planners branch the real env into clones of this batch) -----------
    def copy_env(self, src: int, dst: int) -> None:
        """Make env ``dst`` an exact copy of env ``src``: the solver state (device-side, see
        ``Solver.copy_env``), the task and the episode's step count."""
        self.solver.copy_env(src, dst)
        self._copy_host(src, dst)

    def get_state(self, e: int) -> dict[str, np.ndarray]:
        """Env ``e``'s snapshot: the solver's ``get_state`` plus ``sim/steps`` and the task
        (``task/<name>``), all NumPy arrays."""
        out = self.solver.get_state(e)
        out["sim/steps"] = np.asarray(self.steps[e], dtype=np.int64)
        out["sim/potential"] = np.asarray(self.potential[e], dtype=np.float64)
        for key, value in self.tasks[e].items():
            out[f"task/{key}"] = np.asarray(value)
        return out

    def set_state(self, e: int, state: Mapping[str, Any]) -> None:
        """Restore a ``get_state`` snapshot into env ``e`` (task first, so a bad task is
        refused before the solver is touched)."""
        task = {k[len("task/") :]: v for k, v in state.items() if k.startswith("task/")}
        if "sim/steps" not in state or not task:
            raise ValueError("state lacks sim/steps or task/* entries: not a BallLiftSim snapshot")
        task = {
            k: (str(v) if np.asarray(v).dtype.kind in "US" else float(v)) for k, v in task.items()
        }
        solver_state = {k: v for k, v in state.items() if not k.startswith(("task/", "sim/"))}
        self.solver._check_state(solver_state)
        self.apply_task(e, task)
        self.solver.set_state(e, solver_state)
        self.steps[e] = int(np.asarray(state["sim/steps"]))
        # Snapshots written before shaping existed carry no potential: theirs was 0.
        self.potential[e] = float(np.asarray(state.get("sim/potential", 0.0)))
        self._last_read = None

    def _copy_host(self, src: int, dst: int) -> None:
        self.tasks[dst] = dict(self.tasks[src])
        host = (self.accel_limits, self.n_c, self.n_v, self.target, self.radius, self.steps)
        for arr in (*host, self.seed_n, self.potential):
            arr[dst] = arr[src]
        self._last_read = None

    def seed_turbulence(self, e: int, seed: int) -> None:
        """Reseed env ``e``'s turbulence generator so an episode depends only on its seed."""
        self.solver.set_params(e, seed=seed)

    def warmup(self, envs: Sequence[int]) -> None:
        """Run ``warmup_time`` with the balls of ``envs`` held fixed and the tubes still."""
        if self.warmup_duration <= 0 or not envs:
            return
        s = self.solver
        for e in envs:
            s.set_ball_fixed(e, True)
        s.set_tube_control(np.zeros((self.num_envs, self.n_act)))
        t0 = time.perf_counter()
        s.run(self.warmup_duration, envs=list(envs))
        self.timing["solver"] += time.perf_counter() - t0
        for e in envs:
            s.set_ball_fixed(e, False)

    # ---- stepping ---------------------------------------------------------------------------
    def run(self, actions: np.ndarray, envs: Sequence[int]) -> None:
        """Apply clipped actions (E, n_act) in [-1, 1] to ``envs`` for one control period; the
        other envs keep their commands (a planner's clones never touch the real env)."""
        idx = list(envs)
        accel = self.solver.tube_control()
        a = np.broadcast_to(np.asarray(actions, dtype=np.float64), (self.num_envs, self.n_act))
        accel[idx] = a[idx] * self.accel_limits[idx]
        self.solver.set_tube_control(accel)
        t0 = time.perf_counter()
        self.solver.run(self.step_duration, envs=list(envs))
        self.timing["solver"] += time.perf_counter() - t0
        self.steps[list(envs)] += 1

    def observe(self, with_field: bool = True) -> dict[str, Any]:
        """Batched read-outs, observation pieces and rewards of every env.

        Args:
            with_field: sample the velocity field (when the config observes it); planners
                that need only rewards skip it.

        Returns:
            dict with ``state`` (E, S) float32 (S = ``len(state_names)``, 11 in 2D),
            ``field`` (E, 3, H, W) float32 (3D: (E, 4, Z, H, W)) or None,
            ``height`` (E,), ``reward`` (E,), ``reward_height`` (E,), ``reward_velocity`` (E,),
            ``potential`` (E,) (the shaping potential Phi; ``reward`` is without shaping and
            ``reward_shaping`` (E,) zero until ``add_shaping``),
            ``reward_seed`` (E,) (the reward under the seed's tolerances, for reporting),
            ``height_error`` (E,) (|c - c*| in m, inf when non-finite),
            ``nonfinite`` (E,) bool, ``ball_left_box`` (E,) bool (the centre is outside the
            box: it left through an open side; its reward is 0), ``balls``, ``tubes`` (the
            solver's dicts), ``particles`` (E,) active particle counts, ``dropped`` (E,)
            cumulative dropped emissions.
        """
        t0 = time.perf_counter()
        s, cfg = self.solver, self.config
        read = s.read_envs()
        balls, tubes = read["balls"], read["tubes"]
        nonfinite = read["flags"] != 0
        H = self.domain[1]
        pos = np.asarray(balls["pos"], dtype=np.float64)
        vel = np.asarray(balls["vel"], dtype=np.float64)
        omega = np.asarray(balls["omega"], dtype=np.float64)
        spin = omega.reshape(self.num_envs, -1)  # (E, 1) in 2D, (E, 3) in 3D
        bad = nonfinite | ~np.isfinite(pos).all(1) | ~np.isfinite(vel).all(1)
        bad |= ~np.isfinite(spin).all(1)
        nonfinite |= bad
        state = self._state_vector(pos, vel, omega, tubes)
        state = np.clip(np.nan_to_num(state, nan=0.0), -STATE_BOUND, STATE_BOUND)
        # |v|^2 with the rim speed: vx^2 + vy^2 (+ vz^2) + |omega|^2 r^2.
        speed_sq = (vel**2).sum(1) + ((spin * self.radius[:, None]) ** 2).sum(1)
        r_h, r_v = reward_terms(
            pos[:, 1],
            self.target,
            speed_sq,
            self.n_c,
            self.n_v,
            cfg.reward_weight_height,
            cfg.reward_weight_velocity,
        )
        left = ~nonfinite & s.ball_outside(pos)
        no_reward = nonfinite | left
        r_h = np.where(no_reward, 0.0, np.nan_to_num(r_h))
        r_v = np.where(no_reward, 0.0, np.nan_to_num(r_v))
        seed_h, seed_v = reward_terms(
            pos[:, 1],
            self.target,
            speed_sq,
            self.seed_n[:, 0],
            self.seed_n[:, 1],
            cfg.reward_weight_height,
            cfg.reward_weight_velocity,
        )
        reward_seed = np.where(no_reward, 0.0, np.nan_to_num(seed_h + seed_v))
        error = np.where(nonfinite, np.inf, np.abs(np.nan_to_num(pos[:, 1]) - self.target))
        potential = cfg.reward_shaping_weight * np.clip(1.0 - error / H, 0.0, 1.0)
        potential = np.where(no_reward, 0.0, potential)
        field_obs = self.sample_field() if cfg.observe_field and with_field else None
        self._last_read = (balls, tubes)
        self.timing["observe"] += time.perf_counter() - t0
        return {
            "state": state.astype(np.float32),
            "field": field_obs,
            "height": np.where(nonfinite, 0.0, np.nan_to_num(pos[:, 1])),
            "reward": r_h + r_v,
            "reward_height": r_h,
            "reward_velocity": r_v,
            "potential": potential,
            "reward_shaping": np.zeros(self.num_envs),  # add_shaping fills it after a step
            "reward_seed": reward_seed,
            "height_error": error,
            "nonfinite": nonfinite,
            "ball_left_box": left,
            "balls": balls,
            "tubes": tubes,
            "particles": read["particles"],
            "dropped": read["dropped"],
        }

    def _state_vector(
        self, pos: np.ndarray, vel: np.ndarray, omega: np.ndarray, tubes: Mapping[str, Any]
    ) -> np.ndarray:
        """The ``state`` entries (E, 11) float64 before clipping (``STATE_NAMES``), from the
        balls' pos, vel (E, 2) and omega (E,) and the solver's ``tubes()`` dict."""
        cfg = self.config
        W, H = self.domain
        tube_x = np.asarray(tubes["x"], dtype=np.float64)
        outlet = np.asarray(tubes["outlet"], dtype=np.float64)
        return np.stack(
            [
                (pos[:, 0] - W / 2) / (W / 2),
                (pos[:, 1] - self.target) / H,
                vel[:, 0] / cfg.velocity_scale,
                vel[:, 1] / cfg.velocity_scale,
                omega / cfg.omega_scale,
                (tube_x - W / 2) / (W / 2),
                np.asarray(tubes["vx"], dtype=np.float64) / self.tube_speed_scale,
                np.asarray(tubes["angle"], dtype=np.float64) / self.tube_angle_scale,
                np.asarray(tubes["omega"], dtype=np.float64) / self.tube_omega_scale,
                self.target / H,
                (pos[:, 0] - outlet[:, 0]) / (W / 2),
            ],
            axis=1,
        )

    def start_shaping(self, obs: Mapping[str, Any], envs: Sequence[int]) -> None:
        """Record the potential of the first observation of the episodes of ``envs``."""
        idx = list(envs)
        self.potential[idx] = obs["potential"][idx]

    def add_shaping(self, obs: dict[str, Any], envs: Sequence[int]) -> None:
        """Add the shaping term F = Phi(s') - Phi(s) of the envs that stepped to
        ``obs["reward"]`` and store it as ``obs["reward_shaping"]`` (0 for the others)."""
        idx = list(envs)
        shaping = np.zeros(self.num_envs)
        shaping[idx] = obs["potential"][idx] - self.potential[idx]
        self.potential[idx] = obs["potential"][idx]
        obs["reward"] = obs["reward"] + shaping
        obs["reward_shaping"] = shaping

    def sample_field(self) -> np.ndarray:
        """Normalized velocity field (E, 3, H, W) float32: vx, vy / max_speed in [-1, 1] and
        the mass per sample cell / (water density x cell area) in [0, 1]."""
        Hf, Wf = self.config.field_resolution
        grids = np.asarray(self.solver.sample_velocity_grids((Hf, Wf)), dtype=np.float32)
        out = np.empty_like(grids)
        v_scale = float(self.solver_config.max_speed)
        out[:, :2] = np.clip(grids[:, :2] / v_scale, -1.0, 1.0)
        cell_area = (self.domain[0] / Wf) * (self.domain[1] / Hf)
        out[:, 2] = np.clip(grids[:, 2] / (self.field_density * cell_area), 0.0, 1.0)
        return np.nan_to_num(out, nan=0.0)

    def ball_height(self, e: int) -> float:
        """Env ``e``'s ball height in m (from the last observation when fresh)."""
        balls = self._last_read[0] if self._last_read else self.solver.balls()
        return float(balls["pos"][e, 1])

    def frame(self, e: int, hud: Sequence[str], style: str = "water") -> np.ndarray:
        """RGB frame uint8 (H, W, 3) of env ``e``, ``render_width`` pixels wide.

        Args:
            e: env index.
            hud: text lines printed at the top left.
            style: how the fluid is drawn: ``"water"``, ``"speed"`` or ``"particles"``
                (``pearl_fluid.sim.render``).
        """
        from pearl_fluid.sim import MATERIALS
        from pearl_fluid.sim.render import render_scene

        s, cfg = self.solver, self.solver_config
        balls, tubes = self._last_read or (s.balls(), s.tubes())
        ball = {"pos": balls["pos"][e], "radius": balls["radius"][e], "angle": balls["angle"][e]}
        tube = {k: tubes[k][e] for k in ("x", "angle", "length", "width")}
        return render_scene(
            self.domain,
            s.particles(e),
            ball=ball,
            tube={**tube, "wall": cfg.tube_wall},
            target_height=self.target[e],
            hud=hud,
            width_px=self.config.render_width,
            speed_scale=max(self.tasks[e]["jet_speed"], 1e-3),
            jelly_code=MATERIALS["jelly"],
            floor_height=self.ball_floor,
            style=style,
            particle_spacing=cfg.spacing,
            # Open sides stay undrawn, so a viewer sees water and ball leave through them.
            walls=[side for side, kind in cfg.boundary.items() if kind != "open"],
        )


# ---- what the single and the vector env share ------------------------------------------
def make_observation_space(config: BallLiftConfig, state_dim: int = STATE_DIM) -> spaces.Dict:
    """The single-env observation space for ``config`` (see the module docstring).

    Args:
        config: the env settings; the field has one velocity channel per dimension and a mass
            channel over ``field_resolution``: (3, H, W) in 2D, (4, Z, H, W) in 3D.
        state_dim: length of the ``state`` vector (``len(sim.state_names)``).
    """
    entries: dict[str, spaces.Space] = {}
    if config.observe_field:
        res = tuple(config.field_resolution)
        entries["field"] = spaces.Box(-1.0, 1.0, (len(res) + 1, *res), dtype=np.float32)
    entries["state"] = spaces.Box(-STATE_BOUND, STATE_BOUND, (state_dim,), dtype=np.float32)
    return spaces.Dict(entries)


#: Height error in m under which a step counts as "within 5 cm" of the target.
WITHIN = 0.05
#: ``info`` entries summed over each evaluated episode (``BatchedEnv.episode_metrics``): the
#: steps within 5 cm of the target, and the return under the seed's reward.
EPISODE_METRICS = ("within_5cm", "reward_seed")


def step_info(obs: Mapping[str, Any], e: int, sim: BallLiftSim, clipped: int) -> dict:
    """The ``info`` dict of env ``e`` after a step or reset."""
    return {
        "ball_height": float(obs["height"][e]),
        "target_height": float(sim.target[e]),
        "reward_height": float(obs["reward_height"][e]),
        "reward_velocity": float(obs["reward_velocity"][e]),
        "reward_shaping": float(obs["reward_shaping"][e]),
        "reward_seed": float(obs["reward_seed"][e]),
        "within_5cm": float(obs["height_error"][e] < WITHIN),
        "nonfinite": bool(obs["nonfinite"][e]),
        "ball_left_box": bool(obs["ball_left_box"][e]),
        "clipped_actions": int(clipped),
        "time": float(sim.steps[e] * sim.step_duration),
        "particles": int(obs["particles"][e]),
        "dropped_particles": int(obs["dropped"][e]),
    }


def single_obs(obs: Mapping[str, Any], e: int) -> dict[str, np.ndarray]:
    """Env ``e``'s observation dict out of the batched pieces."""
    out = {"state": obs["state"][e]}
    if obs["field"] is not None:
        out = {"field": obs["field"][e], **out}
    return out


def hud_lines(sim: BallLiftSim, e: int, reward: float) -> list[str]:
    """HUD text of env ``e``: time, last reward, ball height."""
    t = sim.steps[e] * sim.step_duration
    height = sim.ball_height(e)
    return [f"T {t:5.2f}S  R {reward:5.2f}", f"H {height:5.3f}M  C* {sim.target[e]:4.2f}"]
