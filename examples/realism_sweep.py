"""Sweep the sensor's realism (latency, dropout, noise) for one classical law.

Every sensor takes the same realism kwargs (docs/architecture.md): ``latency`` (s, whole control
periods), ``dropout`` (probability that a frame is lost, the last measurement held) and the
sensor's noise (here the cable robot's ``position_noise``, m). Paper 001's MFPT law runs from
the paper's start ``P0`` to ``PT`` in each combination; the table gives the success rate and
the mean steps to success::

    python examples/realism_sweep.py --seeds 2
"""

from __future__ import annotations

import argparse
import itertools

import gymnasium as gym
import numpy as np

import controllers
import vsenvs  # noqa: F401  (registers the environments)

ENV_ID = "vsenvs/CableRobot-v1"
LATENCY = (0.0, 0.1, 0.2)  # s: 0, 1, 2 control periods
DROPOUT = (0.0, 0.1)  # at 0.3, four lost frames in a row (max_lost_frames = 3) end most episodes
NOISE = (0.001, 0.003)  # m per axis


def episode(env: gym.Env, policy: controllers.CableMFPT, seed: int) -> tuple[bool, int]:
    """One episode: (success, steps)."""
    observation, info = env.reset(seed=seed)
    for step in range(1, 10**6):
        action, _ = policy.predict(observation)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return bool(info["is_success"]), step
    raise AssertionError("unreachable: the time limit ends every episode")


def main(argv: list[str] | None = None) -> list[tuple[float, float, float, float, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="episodes per combination")
    parser.add_argument("--gamma", type=float, default=400.0, help="the MFPT loop gain (rad/m)")
    args = parser.parse_args(argv)

    rows = []
    print(f"{ENV_ID}, CableMFPT (gamma={args.gamma:g}), {args.seeds} seeds per row")
    print("| latency (s) | dropout | noise (m) | success | mean steps to success |")
    print("| --- | --- | --- | --- | --- |")
    for latency, dropout, noise in itertools.product(LATENCY, DROPOUT, NOISE):
        env = gym.make(ENV_ID, latency=latency, dropout=dropout, position_noise=noise)
        policy = controllers.CableMFPT.from_env(env, gamma=args.gamma)
        outcomes = [episode(env, policy, seed) for seed in range(args.seeds)]
        env.close()
        success = np.mean([ok for ok, _ in outcomes])
        steps = [n for ok, n in outcomes if ok]
        mean_steps = float(np.mean(steps)) if steps else float("nan")
        rows.append((latency, dropout, noise, float(success), mean_steps))
        print(f"| {latency:g} | {dropout:g} | {noise:g} | {success:.0%} | {mean_steps:.0f} |")
    return rows


if __name__ == "__main__":
    main()
