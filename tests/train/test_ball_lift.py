"""The fluid task end to end, in-process on the session Taichi runtime, with tiny budgets:
Dict observations through the field auto-encoder, meta-test, and a reference-controller video."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pearl_fluid.config import compose, validate
from pearl_fluid.train import checkpoint as ck
from pearl_fluid.train.meta_train import meta_train
from pearl_fluid.train.render import render

pytestmark = pytest.mark.slow

TINY = (
    "debug=default",
    "task=ball_lift",
    "task.num_train_tasks=2",
    "task.num_test_tasks=1",
    "task.max_episode_steps=8",
    "train.num_initial_steps=16",
    "train.num_steps_prior=8",
    "train.num_extra_rl_steps_posterior=8",
    "train.num_eval_test_tasks=1",
    "meta_test.num_tasks=1",
    "ae.max_fields=16",
    "ae.epochs=2",
)


def test_ball_lift_meta_train_uses_the_frozen_field_autoencoder(taichi_cpu, tmp_path: Path) -> None:
    summary = meta_train(compose([*TINY, f"run_dir={tmp_path / 'run'}"]))
    assert all(math.isfinite(r) for r in summary["meta_test"]["return_by_episode"])
    # BallLift's episode metrics: steps within 5 cm (at most the steps lasted) and the
    # return under the seed's reward, per task and trajectory.
    mt = summary["meta_test"]
    lengths = np.asarray(mt["lengths"])
    within = np.asarray(mt["metrics"]["within_5cm"])
    assert within.shape == lengths.shape == (1, len(mt["return_by_episode"]))
    assert ((within >= 0) & (within <= lengths)).all()
    assert (np.asarray(mt["metrics"]["reward_seed"]) <= 11 * lengths).all()
    assert (tmp_path / "run" / "eval_episode.mp4").stat().st_size > 0
    state = ck.load_checkpoint(tmp_path / "run")
    adapter = state["adapter"]
    assert adapter["ae_trained"] and adapter["ae"] is not None
    # agent obs = 11 state entries + ae.latent_dim (debug: 4)
    assert state["agent"]["obs_dim"] == adapter["dim"] == 11 + 4
    assert np.all(adapter["field_scale"] > 0)
    # field warm-up (8 random steps per task) + the rest of the initial collection + 2 iterations
    assert summary["env_steps"] == 2 * 16 + 2 * 2 * 16


def test_render_a_reference_controller(taichi_cpu, tmp_path: Path) -> None:
    cfg = compose([*TINY, "render.controller=random", "render.max_steps=4", f"run_dir={tmp_path}"])
    out = render(cfg)
    assert Path(out["video_mp4"]).stat().st_size > 0 and len(out["returns"]) == 1
    with pytest.raises(ValueError, match="unknown"):
        render(compose([*TINY, "render.controller=nope", f"run_dir={tmp_path}"]))


def test_render_the_mpc(taichi_cpu, tmp_path: Path) -> None:
    """``render.controller=mpc`` builds the env with its planning envs from ``render.mpc``."""
    over = [*TINY, "render.controller=mpc", "render.max_steps=2", "render.mpc.horizon=2"]
    over += ["render.mpc.candidates=2", "render.mpc.elites=1", f"run_dir={tmp_path}"]
    out = render(compose(over))
    assert Path(out["video_mp4"]).stat().st_size > 0 and math.isfinite(out["returns"][0])
    with pytest.raises(ValueError, match=r"render\.mpc: horizon"):
        validate(compose([*TINY, "render.controller=mpc", "render.mpc.horizon=0"]))
    with pytest.raises(ValueError, match="ball_lift"):
        render(compose(["debug=default", "render.controller=mpc", f"run_dir={tmp_path}"]))


def test_a_starved_particle_pool_is_reported(taichi_cpu, tmp_path: Path) -> None:
    """With a pool far too small for the jet, the run warns and summary.json counts the loss."""
    over = [*TINY, "train.num_iterations=1", "+sim.solver.max_particles=64"]
    with pytest.warns(RuntimeWarning, match="max_particles"):
        summary = meta_train(compose([*over, f"run_dir={tmp_path / 'run'}"]))
    assert summary["dropped_particles"] > 0
