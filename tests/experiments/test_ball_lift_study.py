"""The study's groups and report: the same simulators for every controller, rliable numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


def _fake_run(root: Path, name: str, algo: str, last: np.ndarray, groups=("inside",)) -> Path:
    """A run directory with study results: ``last`` (repeats, tasks) returns of trajectory K."""
    run = root / name
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text("task:\n  max_episode_steps: 10\n")
    for group in groups:
        for r, row in enumerate(last):
            out = run / "study" / group / f"r{r}"
            out.mkdir(parents=True)
            per_task = [
                {
                    "returns": [0.0, float(v)],
                    "lengths": [10, 10 if v > 20 else 5],
                    "exited": [False, not v > 20],
                    "metrics": {"within_5cm": [0.0, 5.0], "reward_seed": [0.0, 2 * float(v)]},
                }
                for v in row
            ]
            (out / "meta_test.json").write_text(json.dumps({"algo": algo, "per_task": per_task}))
    return run


def test_every_group_and_repeat_is_one_command_and_done_ones_are_skipped(study, tmp_path) -> None:
    run = _fake_run(tmp_path, "pearl_s0", "pearl", np.full((1, 2), 50.0))
    jobs = study.meta_test_commands(run, list(study.GROUPS), 2, 16, 3, "pearl-fluid-test")
    # inside/r0 exists already: 4 groups x 2 repeats - 1
    assert len(jobs) == 7
    outs = {str(out.relative_to(run)) for out, _ in jobs}
    assert "study/inside/r0" not in outs and "study/finer/r1" in outs
    finer = dict(jobs)[run / "study" / "finer" / "r1"]
    assert "+meta_test.task_params.solver.n_grid=96" in finer
    assert "meta_test.split=train" in finer and "meta_test.seed=5000" in finer
    assert "seed=1" in finer and "meta_test.num_tasks=16" in finer
    jelly = dict(jobs)[run / "study" / "jelly" / "r0"]
    assert "+meta_test.task_params.test_jelly_prob=1.0" in jelly
    # inside and finer are the same simulators; only the grid differs
    assert study.GROUPS["inside"][:2] == study.GROUPS["finer"][:2]


def test_report_normalises_averages_repeats_and_pairs_tasks(study, tmp_path) -> None:
    cap = 11.0 * 10
    pearl = [
        _fake_run(tmp_path, f"pearl_s{s}", "pearl", np.array([[55.0, 88.0, 33.0]] * 2) + s)
        for s in range(3)
    ]
    sac = [_fake_run(tmp_path, f"sac_s{s}", "sac", np.array([[11.0, 22.0, 33.0]])) for s in (0, 1)]
    data = study.load_runs(pearl + sac, ["inside"])
    assert study.score_matrix(data["inside"]["pearl"], "last").shape == (3, 3)
    report = study.summarize(data, reps=200)["inside"]
    rows = report["controllers"]
    assert rows["pearl"]["runs"] == 3 and rows["sac"]["runs"] == 2
    assert rows["sac"]["last"][0] == pytest.approx(22.0 / cap)  # IQM of 11, 22, 33 (x2)
    lo, point, hi = rows["pearl"]["last"][1], rows["pearl"]["last"][0], rows["pearl"]["last"][2]
    assert lo <= point <= hi
    assert rows["pearl"]["seed_last"][0] == pytest.approx(2 * point)
    assert rows["sac"]["within"] == pytest.approx(np.mean([1.0, 0.5, 0.5]))  # 5 of 5, 10, 10
    assert rows["sac"]["exited"] == pytest.approx(1 / 3)
    mean_diff = report["paired_pearl_minus"]["sac"][0]
    assert mean_diff == pytest.approx((np.mean([56.0, 89.0, 34.0]) - 22.0) / cap)
    assert "runs: 3 pearl, 2 sac" in report["caption"] and "3 tasks" in report["caption"]


def test_controllers_on_other_task_counts_are_refused(study, tmp_path) -> None:
    a = _fake_run(tmp_path, "a", "pearl", np.ones((1, 3)))
    b = _fake_run(tmp_path, "b", "sac", np.ones((1, 2)))
    with pytest.raises(SystemExit, match="different task counts"):
        study.summarize(study.load_runs([a, b], ["inside"]), reps=50)


def test_scores_files_carry_a_study_across_lost_run_directories(study, tmp_path) -> None:
    runs = [
        _fake_run(tmp_path, f"pearl_s{s}", "pearl", np.array([[55.0, 88.0, 33.0]] * 2) + s)
        for s in range(2)
    ]
    runs.append(_fake_run(tmp_path, "sac_s0", "sac", np.array([[11.0, 22.0, 33.0]])))
    scores = tmp_path / "scores.json"
    study.main(["scores", *map(str, runs[:2]), "--out", str(scores)])
    study.main(["scores", str(runs[2]), "--out", str(scores)])  # a later session adds a run
    study.main(["scores", str(runs[0]), "--out", str(scores)])  # and rewrites one: replaced
    entries = json.loads(scores.read_text())["entries"]
    assert sorted(e["name"] for e in entries) == ["pearl_s0", "pearl_s1", "sac_s0"]
    from_dirs = study.summarize(study.load_runs(runs, ["inside"]), reps=200)
    from_file = study.summarize(study.load_scores([scores], ["inside"]), reps=200)
    for c in ("pearl", "sac"):
        mine, theirs = from_file["inside"]["controllers"][c], from_dirs["inside"]["controllers"][c]
        assert mine["runs"] == theirs["runs"]
        for key in ("last", "first", "seed_last"):
            assert mine[key][0] == pytest.approx(theirs[key][0])  # the IQM itself
        assert (mine["within"], mine["exited"]) == pytest.approx(
            (theirs["within"], theirs["exited"])
        )
    out = tmp_path / "report.json"
    study.main(["report", "--scores", str(scores), "--json", str(out)])
    assert json.loads(out.read_text())["groups"]["inside"]["controllers"]["pearl"]["runs"] == 2


class _Task:
    def __init__(self, k: float) -> None:
        self.k = k

    def as_dict(self) -> dict:
        return {"k": self.k}


def _player(calls: list, fail_at: int | None = None):
    """A fake MPC: the return is 10 x task + seed; raises on call ``fail_at`` (a kill)."""

    def play(task, seed):
        if len(calls) == fail_at:
            raise KeyboardInterrupt
        calls.append((task.k, seed))
        ret = 10.0 * task.k + seed
        return {"return": ret, "rewards": [1.0] * 10, "ball_left_box": task.k > 1,
                "metrics": {"within_5cm": 5.0, "reward_seed": 2 * ret}, "wall_s": 1.0}  # fmt: skip

    return play


def test_an_interrupted_mpc_row_resumes_at_the_next_episode(study, study_controllers, tmp_path):
    tasks = [_Task(0), _Task(1), _Task(2)]
    path = tmp_path / "inside" / "mpc_oracle.json"
    calls: list = []
    with pytest.raises(KeyboardInterrupt):
        study_controllers.run_sequential(path, "mpc_oracle", "inside", tasks, 1,
                                         _player(calls, fail_at=2), log=lambda _: None)  # fmt: skip
    assert not path.exists() and path.with_suffix(".partial").exists()
    # Not read while incomplete; resumed without replaying the two finished episodes.
    assert study_controllers.load_controllers(tmp_path, ["inside"], 110.0) == {}
    study_controllers.run_sequential(path, "mpc_oracle", "inside", tasks, 1, _player(calls),
                                     log=lambda _: None)  # fmt: skip
    assert path.exists() and calls == [(0, 0), (1, 1), (2, 2)]
    # A second repeat extends the row: only its own episodes are played (seeds 100 + i).
    study_controllers.run_sequential(path, "mpc_oracle", "inside", tasks, 2, _player(calls),
                                     log=lambda _: None)  # fmt: skip
    assert calls[3:] == [(0, 100), (1, 101), (2, 102)]
    runs = study_controllers.load_controllers(tmp_path, ["inside"], 110.0)["inside"]["mpc_oracle"]
    assert len(runs) == 2
    np.testing.assert_allclose(runs[1]["last"], [[100 / 110, 111 / 110, 122 / 110]])
    np.testing.assert_allclose(runs[0]["exited"], [[0.0, 0.0, 1.0]])
    np.testing.assert_allclose(runs[0]["within"], [[0.5, 0.5, 0.5]])
    # Other simulators than the kept episodes': refused, nothing overwritten.
    with pytest.raises(SystemExit, match="other simulators"):
        study_controllers.run_sequential(path, "mpc_oracle", "inside", tasks[:2], 1,
                                         _player(calls), log=lambda _: None)  # fmt: skip


def test_the_report_gives_the_share_of_each_ceiling(study, tmp_path) -> None:
    pearl = [_fake_run(tmp_path, f"p{s}", "pearl", np.array([[40.0, 50.0, 60.0]])) for s in (0, 1)]
    data = study.load_runs(pearl, ["inside"])
    mpc = {k: np.array([[1.0, 1.0, 1.0]]) for k in ("last", "first", "seed_last")}
    data["inside"]["mpc_oracle"] = [{**mpc, "within": np.zeros((1, 3)), "exited": np.zeros((1, 3))}]
    report = study.summarize(data, reps=100)["inside"]
    share = report["fraction_of_ceiling"]["mpc_oracle"]["pearl"]
    assert share == pytest.approx(50.0 / 110.0)  # IQM of 40, 50, 60 over the MPC's 1.0
    table = study.summary_table({"inside": report}).splitlines()
    assert table[2].startswith("| inside | PEARL | 2 x 3 | 45.5 % [")  # learners first
    assert table[2].endswith("| 45 % |") and table[3].endswith("| - |")  # the ceiling's own row
