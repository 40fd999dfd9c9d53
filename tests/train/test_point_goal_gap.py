"""Learning test on point_goal with a CI-sized budget: the three algorithms, same protocol.

The protocol is the experiment's (K = 8 trajectories, the first 4 with a fresh z ~ prior each,
then z ~ posterior; full-rank encoder precisions, KL weight 0.1). At this budget (10 training
goals, 64 x 2 networks, 2,000 gradient steps, 40 s for the three runs on 2 idle cores) the
oracle (true goal in the observation) clearly beats context-free SAC on held-out goals, and
PEARL, which must infer the goal from its own trajectories, clearly beats SAC too and improves
once it infers z. The
trainer issue's full target (PEARL >= 90 % of the oracle) needs the experiment's budget
(80 goals, 24,000 updates, about 7 min per run) and is measured by
``experiments/point_goal/run_validation.py`` (docs/pearl.md, "Validation"), not here.
"""

from __future__ import annotations

import pytest

from pearl_fluid.config import compose
from pearl_fluid.train.meta_train import meta_train

pytestmark = pytest.mark.slow

BUDGET = (
    "experiment=point_goal",
    "logger.progress=false",
    "logger.plots=false",
    "task.num_train_tasks=10",
    "algo.hidden_sizes=[64,64]",
    "encoder.hidden_sizes=[64,64]",
    "task.num_test_tasks=10",
    "train.num_iterations=16",
    "train.num_train_steps_per_itr=125",
    "train.num_initial_steps=100",
    "train.num_steps_prior=60",
    "train.num_extra_rl_steps_posterior=60",
    "train.eval_every=100",
    "train.checkpoint_every=100",
    "meta_test.num_tasks=10",
    # The experiment's protocol: K = 8 trajectories, the first 4 with a fresh z ~ prior each.
    "meta_test.num_episodes=8",
    "meta_test.num_exp_traj_eval=4",
)


@pytest.fixture(scope="module")
def returns(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """Held-out meta-test of each algorithm after the same 2,000 gradient steps."""
    root = tmp_path_factory.mktemp("gap")
    out = {}
    for algo in ("sac", "sac_oracle", "pearl"):
        summary = meta_train(compose([*BUDGET, f"algo={algo}", f"run_dir={root / algo}"]))
        assert summary["grad_steps"] == 2000
        out[algo] = summary["meta_test"]
    return out


def test_oracle_clearly_beats_context_free_sac_on_held_out_goals(returns: dict) -> None:
    oracle, sac = returns["sac_oracle"]["return_posterior"], returns["sac"]["return_posterior"]
    assert oracle > sac + 2.0, (oracle, sac)
    assert oracle > -16.0  # staying at the origin scores -20


def test_pearl_clearly_beats_context_free_sac_after_inferring_z(returns: dict) -> None:
    pearl = returns["pearl"]
    sac = returns["sac"]["return_posterior"]
    assert pearl["return_posterior"] > sac + 2.0, (pearl["return_posterior"], sac)
    # The gain comes from inference: the first posterior trajectory (k = 5) beats the mean of
    # the four prior-z exploration trajectories.
    by_k = pearl["return_by_episode"]
    assert by_k[4] > sum(by_k[:4]) / 4 + 2.0, by_k


def test_returns_by_episode_follow_the_protocol(returns: dict) -> None:
    for res in returns.values():
        assert len(res["return_by_episode"]) == 8 and res["num_exp_traj_eval"] == 4
    # Without context every trajectory k runs the same deterministic policy from the same
    # start. PEARL's exploration trajectories (k = 1..4) each draw a fresh prior z, and the later
    # ones act on an inferred z instead of a prior sample.
    for algo in ("sac", "sac_oracle"):
        by_k = returns[algo]["return_by_episode"]
        assert max(by_k) - min(by_k) < 1e-4, (algo, by_k)
    by_k = returns["pearl"]["return_by_episode"]
    assert len(set(by_k[:4])) == 4, by_k
    assert by_k[3] != by_k[4], by_k
