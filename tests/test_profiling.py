"""The parts' profiler hook (vsenvs/profiling.py): what ``benchmarks speed`` times by."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsenvs  # noqa: F401  (registers the IDs)
from vsenvs.profiling import part, profile


def test_a_part_counts_only_inside_a_profile_and_returns_what_it_wraps():
    @part("double")
    def double(x: float) -> float:
        return 2 * x

    assert double(2.0) == 4.0  # outside: nothing collected anywhere
    with profile() as outer:
        with profile() as inner:
            assert double(3.0) == 6.0
        double(1.0)
    assert inner.calls == {"double": 1} and outer.calls == {"double": 2}
    assert outer.total["double"] >= inner.total["double"] >= 0.0
    assert double.__name__ == "double"


def test_blocks_apart_add_up_in_one_profile_and_nothing_between_them():
    @part("tick")
    def tick() -> None:
        pass

    with profile() as first:
        tick()
    tick()  # between the blocks: not collected
    with profile(first) as again:
        tick()
    assert again is first and first.calls == {"tick": 2}


def test_a_part_that_raises_is_counted_and_the_error_passes():
    @part("fails")
    def fails() -> None:
        raise KeyError("x")

    with profile() as collected, pytest.raises(KeyError):
        fails()
    assert collected.calls["fails"] == 1


def test_the_pbvs_step_reports_its_parts():
    env = gym.make("vsenvs/PBVSArm-v1", sensor="keypoints")
    env.reset(seed=0)
    with profile() as collected:
        env.step(np.zeros(6, dtype=np.float32))
    assert {"servo", "physics", "keypoints", "PnP"} <= set(collected.calls)
    assert collected.calls["physics"] >= 1
    assert env.unwrapped.camera_sensor is env.unwrapped.board_camera
    env.close()
