"""Train an agent on one set of plants and evaluate it on another (docs/contexts.md).

The cable robot's uncertain parameters (motor places, pulley radii, sensor noise) are drawn at
every reset: ``context="train"`` for training, ``context="test"`` (the same box, another random
stream, so other plants) for evaluation. ``context_visible=True`` appends the normalised
features to the observation, so the agent can adapt to the plant it is given. Paper 001's MFPT
law, told nothing of the plant, is evaluated on the same test plants.

The default budget is tiny, a demonstration that finishes in well under a minute (the shipped
agents train for 2e5 steps with these settings: ``python -m benchmarks train``), so expect the
agent to fail where the law succeeds::

    python examples/train_on_contexts.py --timesteps 2048 --episodes 3
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import controllers
import vsenvs  # noqa: F401  (registers the environments)
from vsenvs.agents import FailurePenalty, ScaledPPOPolicy

ENV_ID = "vsenvs/CableRobot-v1"


def make(context: str, visible: bool, **kwargs: Any) -> gym.Env:
    """The task with the fast sensor and its plant drawn from ``context`` at each reset."""
    return gym.make(ENV_ID, sensor="position", context=context, context_visible=visible, **kwargs)


def evaluate(policy: Any, env: gym.Env, episodes: int, seed: int) -> tuple[float, float]:
    """(success rate, mean final ``|e_true|`` in m) over ``episodes`` seeded episodes."""
    successes, errors = [], []
    for k in range(episodes):
        observation, info = env.reset(seed=seed + k)
        done = False
        while not done:
            action, _ = policy.predict(observation, deterministic=True)
            observation, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes.append(info["is_success"])
        errors.append(np.linalg.norm(info["error_true"]))
    return float(np.mean(successes)), float(np.mean(errors))


def main(argv: list[str] | None = None) -> dict[str, tuple[float, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=2048, help="PPO training steps")
    parser.add_argument("--episodes", type=int, default=3, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    # The shipped agents' training conditions (benchmarks/hyperparams/ppo.yml): random starts,
    # a shorter time limit, a penalty on ending an episode by failure (leaving the region).
    train = FailurePenalty(
        make("train", True, p_start="random", max_episode_steps=200), penalty=30.0
    )
    agent = PPO(
        ScaledPPOPolicy,
        train,
        n_steps=512,
        batch_size=128,
        gamma=0.98,
        policy_kwargs={"observation_scale": 10.0, "log_std_init": -2.0},
        seed=args.seed,
    )
    agent.learn(total_timesteps=args.timesteps)

    seed = 1000  # evaluation episodes: other seeds than training's
    steps = {"max_episode_steps": 400}
    results = {
        f"PPO ({args.timesteps} steps)": evaluate(
            agent, make("test", True, **steps), args.episodes, seed
        ),
        # The law sees the observation without the appended context.
        "CableMFPT (gamma=400)": evaluate(
            controllers.CableMFPT.from_env(make("test", False), gamma=400.0),
            make("test", False, **steps),
            args.episodes,
            seed,
        ),
    }
    print(f"{ENV_ID}, {args.episodes} episodes on context='test' plants")
    print("| policy | success | mean final error (mm) |\n| --- | --- | --- |")
    for name, (success, error) in results.items():
        print(f"| {name} | {success:.0%} | {1e3 * error:.1f} |")
    return results


if __name__ == "__main__":
    main()
