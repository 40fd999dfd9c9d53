"""experiments/ball_lift/compare.py: the variant names of docs/results_history.md and the
targets check.

The names are what docs/results_history.md, the artefact directories and the traces are keyed
by, and the targets check decides which baselines a PEARL variant is held against, so both are
pinned here on small synthetic run directories (no training).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml


def _run_dir(tmp_path: Path, name: str, algo: str, **changes) -> Path:
    """A run directory holding only the config.yaml keys ``variant`` reads."""
    ref = {"kl_lambda": 0.1, "num_train_steps_per_itr": 500, "num_iterations": 25}
    cfg = {
        "algo": {"name": algo, "kl_lambda": changes.get("kl_lambda", ref["kl_lambda"])},
        "train": {
            "posterior_from_start": changes.get("posterior_from_start", True),
            "num_train_steps_per_itr": changes.get("updates", ref["num_train_steps_per_itr"]),
            "num_iterations": changes.get("iterations", ref["num_iterations"]),
        },
        "ae": changes.get("ae", {"enabled": True, "mode": "conv"}),
    }
    d = tmp_path / name
    d.mkdir()
    (d / "config.yaml").write_text(yaml.safe_dump(cfg))
    return d


@pytest.mark.parametrize(
    ("algo", "changes", "expected"),
    [
        ("pearl", {}, "pearl"),
        ("pearl", {"posterior_from_start": False}, "pearl-old"),
        ("pearl", {"kl_lambda": 1.0}, "pearl-kl1"),
        ("pearl", {"kl_lambda": 1.0, "updates": 2000}, "pearl-kl1-upd2000"),
        ("pearl", {"kl_lambda": 1.0, "iterations": 60}, "pearl-kl1-it60"),
        ("sac", {"kl_lambda": 1.0}, "sac"),  # the KL weight means nothing without z
        ("sac", {"ae": {"enabled": False}}, "sac-state"),
        ("sac", {"ae": {"enabled": True, "mode": "pool"}}, "sac-pool"),
        ("sac_oracle", {"updates": 2000, "iterations": 60}, "sac_oracle-upd2000-it60"),
    ],
)
def test_variant_names_are_relative_to_the_first_preset(tmp_path, compare, algo, changes, expected):
    run = _run_dir(tmp_path, "run", algo, **changes)
    assert compare.variant(run, {"algo": algo}) == expected


def _stat(algo: str, mean: float, std: float | None = None) -> dict:
    return {"algo": algo, "group": "inside", "after_mean": mean, "after_std": std,
            "share_of_max": mean / 2750.0}  # fmt: skip


def test_targets_hold_each_pearl_variant_against_the_baselines_of_its_budget(compare):
    stats = [
        _stat("pearl-kl1-it60", 1045.0),
        _stat("sac", 300.0, 10.0),
        _stat("sac-it60", 1189.0),
        _stat("sac_oracle", 300.0),
        _stat("sac_oracle-it60", 974.0),
    ]
    rows = {r["target"]: r for r in compare.targets(stats, 2750.0, 372.0)}
    assert set(rows) == {
        "pearl-kl1-it60 >= 90 % of the maximum",
        "pearl-kl1-it60 >= 1.5 x random",
        "pearl-kl1-it60 above sac-it60 by more than the seed spread",
        "pearl-kl1-it60 within 10 % of sac_oracle-it60",
    }
    assert not rows["pearl-kl1-it60 >= 90 % of the maximum"]["met"]
    assert rows["pearl-kl1-it60 >= 1.5 x random"]["met"]  # 2.81 x
    # against sac-it60 (1189), not the 25-iteration sac (300) it would beat; one seed each,
    # so there is no spread to hold the gap against: no verdict
    above = rows["pearl-kl1-it60 above sac-it60 by more than the seed spread"]
    assert above["met"] is None and above["value"].startswith("-144")
    assert rows["pearl-kl1-it60 within 10 % of sac_oracle-it60"]["met"]  # 1.07 x


def test_an_ablated_pearl_meets_the_baseline_with_its_observation_where_there_is_one(compare):
    def baselines(stats):
        rows = compare.targets(stats, 2750.0, 372.0)
        return {r["target"].split(" ")[2] for r in rows if " above " in r["target"]}

    pearl = _stat("pearl-kl1-state-upd2000", 1239.0, 270.0)
    plain = [_stat("sac-upd2000", 1094.0, 13.0)]
    assert baselines([pearl, *plain]) == {"sac-upd2000"}  # no state-only sac: the preset's
    state = [*plain, _stat("sac-state-upd2000", 1000.0, 20.0)]
    assert baselines([pearl, *state]) == {"sac-state-upd2000"}


def test_above_sac_needs_a_margin_beyond_the_larger_seed_spread(compare):
    def above(pearl_std, sac_std):
        stats = [_stat("pearl", 1200.0, pearl_std), _stat("sac", 1100.0, sac_std)]
        (row,) = [r for r in compare.targets(stats, 2750.0, 372.0) if "above" in r["target"]]
        return row["met"]

    assert above(50.0, 20.0)  # +100 against a spread of 50
    assert not above(150.0, 20.0)  # inside PEARL's spread
    assert not above(20.0, 150.0)  # inside sac's
    assert above(None, 20.0) is None  # one PEARL seed: no verdict either way


def test_targets_need_the_pearl_variant_and_skip_missing_baselines(compare):
    assert compare.targets([_stat("sac", 900.0)], 2750.0, 372.0) == []
    rows = compare.targets([_stat("pearl", 2600.0)], 2750.0, 372.0)
    assert [r["met"] for r in rows] == [True, True]  # no baselines: only the absolute targets


def test_each_preset_draws_its_own_runs_solid_in_the_family_colours(compare):
    first = compare.variant_styles({"pearl", "pearl-kl1", "sac", "sac_oracle", "sac-state"})
    present = compare.variant_styles(
        {"pearl-kl1-upd2000", "sac-upd2000", "sac_oracle-upd2000", "pearl-kl1-state-upd2000"}
    )
    for styles in (first, present):
        solid = {v: c for v, (c, ls) in styles.items() if ls == "-"}
        assert sorted(solid.values()) == sorted(
            compare.COLORS[a] for a in ("pearl", "sac", "sac_oracle")
        )
        colours = [c for c, _ in styles.values()]
        assert len(set(colours)) == len(colours)  # no two variants alike
    assert first["pearl"] == present["pearl-kl1-upd2000"] == (compare.COLORS["pearl"], "-")
    # The 10x KL weight beside the reference's is a variant, and an AE ablation is never solid.
    assert first["pearl-kl1"][1] == "--"
    assert first["sac-state"][1] == present["pearl-kl1-state-upd2000"][1] == "--"
