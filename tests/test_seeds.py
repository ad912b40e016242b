"""The across-seeds report: per-seed Wilson intervals and rliable's interquartile mean, for the
agents trained on one plant and those trained on the "train" set."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import seeds


@pytest.mark.parametrize(("context", "judged_on"), [(None, None), ("train", "test")])
def test_every_seed_record_belongs_to_a_shipped_agent_and_seed_zero_comes_first(context, judged_on):
    runs = seeds.seed_records("ppo", context)
    assert {"vsenvs/CableRobot-v1"} <= set(runs)
    for env_id, records in runs.items():
        assert [r["seed"] for r in records] == list(range(len(records))), env_id
        assert all(0 <= r["successes"] <= r["episodes"] for r in records)
        # Trained on one plant: judged on it; trained on the set: on held-out plants.
        assert {r["judged_on"] for r in records} == {judged_on}, env_id
    if context == "train":
        assert len(runs["vsenvs/CableRobot-v1"]) >= 5
    else:
        assert "vsenvs/PBVSArm-v1" in runs


def _runs(successes, judged_on=None):
    return [
        {"seed": k, "successes": s, "episodes": 10, "rate": s / 10, "judged_on": judged_on}
        for k, s in enumerate(successes)
    ]


def test_iqm_of_the_success_rates_with_its_interval_per_training_distribution():
    pytest.importorskip("rliable")
    groups = {
        "one plant": {"a": _runs((10, 0, 10, 10)), "b": _runs((10, 10, 10, 10))},
        "set": {"a": _runs((0, 0, 0, 10, 10), "test")},
    }
    np.random.seed(0)  # noqa: NPY002  (rliable draws its bootstrap indices globally)
    table = seeds.iqm_table(groups, reps=200)
    # The IQM of (1, 0, 1, 1) drops the lowest and the highest quarter: the mean of (1, 1).
    assert "| a | one plant | 4 | nominal plant | 1.00 (" in table
    assert "| a | one plant | 1 | nominal plant | 0/10 (0%–28%) |" in table
    # Of five runs, the 25 %-trimmed mean drops one run at either end: (0, 0, 1) -> 0.33.
    assert '| a | set | 5 | "test" plants | 0.33 (' in table
    assert '| a | set | 3 | "test" plants | 10/10 (72%–100%) |' in table
    # Over the tasks of one distribution only, and only where it has several.
    assert "| all (2 tasks) | one plant | 4 | nominal plant | 1.00 (" in table
    assert "| all" not in table.split("| all (2 tasks) |")[1]


def test_seeds_reports_both_distributions_and_writes_its_table(tmp_path, capsys):
    pytest.importorskip("rliable")
    assert seeds.main(["--out", str(tmp_path)]) == 0
    table = (tmp_path / "seeds.md").read_text()
    assert table in capsys.readouterr().out
    assert '| CableRobot-v1 | "train" set | 5 | "test" plants | ' in table
    assert "| CableRobot-v1 | one plant | 3 | nominal plant | " in table
