"""Evaluate your own policy beside a classical law, with SB3's ``evaluate_policy``.

Any object with SB3's ``predict(observation, state, episode_start, deterministic)`` is a
policy. Here a naive proportional law on PBVSArm's pose error ``y`` (docs/paper000.md §1.4):
it commands the flange twist ``-k y`` as if the camera sat on the flange, i.e. it ignores the
unknown hand-eye pose, against paper 000's MFPT law, which knows only interval bounds on it::

    python examples/evaluate_your_policy.py --episodes 3
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import controllers
import vsenvs  # noqa: F401  (registers the environments)

ENV_ID = "vsenvs/PBVSArm-v1"


class Proportional:
    """``action = clip(-gain * y, -1, 1)``: the flange twist (normalised) opposite to the error,
    single or batched observations."""

    def __init__(self, gain: float) -> None:
        self.gain = gain

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        action = np.clip(-self.gain * np.asarray(observation), -1.0, 1.0)
        return action.astype(np.float32), None


def main(argv: list[str] | None = None) -> dict[str, tuple[float, float, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--gain", type=float, default=2.0, help="the proportional gain")
    args = parser.parse_args(argv)

    env = Monitor(gym.make(ENV_ID, hand_eye="CAM-b", max_episode_steps=300))
    policies = {
        f"proportional (k={args.gain:g})": Proportional(args.gain),
        "MFPT (eta=0.5)": controllers.PBVSMFPT.from_env(env, eta=0.5),
    }
    results = {}
    for name, policy in policies.items():
        successes: list[bool] = []

        def record(local: dict[str, Any], _: dict[str, Any], out: list[bool] = successes) -> None:
            if local["done"]:  # evaluate_policy's callback sees each step's info
                out.append(bool(local["info"]["is_success"]))

        env.reset(seed=0)  # the same start poses for every policy
        returns, lengths = evaluate_policy(
            policy, env, args.episodes, callback=record, return_episode_rewards=True
        )
        results[name] = (float(np.mean(successes)), float(np.mean(returns)), np.mean(lengths))

    print(f"{ENV_ID} (hand-eye CAM-b), {args.episodes} episodes")
    print("| policy | success | mean return | mean steps |\n| --- | --- | --- | --- |")
    for name, (success, mean, steps) in results.items():
        print(f"| {name} | {success:.0%} | {mean:.2f} | {steps:.0f} |")
    return results


if __name__ == "__main__":
    main()
