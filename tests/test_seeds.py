"""The across-seeds report: per-seed Wilson intervals and rliable's interquartile mean."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import seeds


def test_every_seed_record_belongs_to_a_shipped_agent_and_seed_zero_comes_first():
    runs = seeds.seed_records("ppo")
    assert set(runs) >= {"vsenvs/CableRobot-v1", "vsenvs/PBVSArm-v1"}
    for env_id, records in runs.items():
        assert [r["seed"] for r in records] == list(range(len(records))), env_id
        assert all(0 <= r["successes"] <= r["episodes"] for r in records)


def test_iqm_of_the_success_rates_with_its_interval():
    pytest.importorskip("rliable")
    runs = {
        "a": [
            {"seed": k, "successes": s, "episodes": 10, "rate": s / 10}
            for k, s in enumerate((10, 0, 10, 10))
        ],
    }
    np.random.seed(0)  # noqa: NPY002  (rliable draws its bootstrap indices globally)
    table = seeds.iqm_table(runs, reps=200)
    # The IQM of (1, 0, 1, 1) drops the lowest and the highest quarter: the mean of (1, 1).
    assert "| a | 4 | 1.00 (" in table
    assert "| a | 1 | 0/10 (0%–28%) |" in table
