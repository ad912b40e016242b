"""Soak run: memory and open files over a long rendered run, with their growth per 10,000 steps.

``python -m benchmarks soak [--steps N]`` steps one environment with a rendered sensor
(``vsenvs/PBVSArm-v1`` with ``sensor="image"`` at 320x256: every step renders and detects the
board) under random actions, resetting whenever an episode ends, and samples the
process's resident memory (``VmRSS`` of ``/proc/self/status``) and its open file descriptors
(``/proc/self/fd``) every ``--every`` steps. A leak shows as a steady growth: the table gives
both at every 10,000 steps and the least-squares growth per 10,000 steps after the first
tenth of the run (the warm-up, when caches and the renderer fill). Writes
``results/soak.png`` (the two curves) and ``results/soak.json``, prints the table. Linux only
(``/proc``).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks import command_parser
from benchmarks._files import save_figure, write_text

#: Steps of one row of the table and of the growth figure.
BLOCK = 10_000
#: The environment soaked: every step renders the eye-in-hand camera and detects the board.
ENV_ID, ENV_KWARGS = "vsenvs/PBVSArm-v1", {"sensor": "image", "image_size": (320, 256)}


def rss_mb() -> float:
    """Resident set size of this process (MB), from ``/proc/self/status``."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def open_fds() -> int:
    """Number of open file descriptors of this process."""
    return len(os.listdir("/proc/self/fd"))


def soak(env: gym.Env, steps: int, every: int, seed: int) -> dict[str, list]:
    """Random-action steps with resets; ``(step, RSS MB, fds)`` sampled every ``every`` steps."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    samples: dict[str, list] = {"step": [0], "rss_mb": [rss_mb()], "fds": [open_fds()]}
    resets = 0
    for step in tqdm(range(1, steps + 1), desc="soak", file=sys.stderr):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
            resets += 1
        if step % every == 0 or step == steps:
            samples["step"].append(step)
            samples["rss_mb"].append(rss_mb())
            samples["fds"].append(open_fds())
    samples["resets"] = [resets]
    return samples


def growth_per_block(steps: np.ndarray, values: np.ndarray) -> float:
    """Least-squares slope of ``values`` over ``steps`` after the warm-up tenth, per
    :data:`BLOCK` steps (0 with fewer than two samples)."""
    keep = steps >= steps[-1] / 10.0
    if keep.sum() < 2:
        return 0.0
    return float(np.polyfit(steps[keep], values[keep], 1)[0] * BLOCK)


def table(samples: dict[str, list]) -> list[str]:
    """Markdown: RSS and fds at every :data:`BLOCK` steps (and the last), then the growth."""
    steps = np.asarray(samples["step"])
    rss, fds = np.asarray(samples["rss_mb"]), np.asarray(samples["fds"])
    marks = [i for i, s in enumerate(steps) if s % BLOCK == 0 or i == len(steps) - 1]
    rows = ["| steps | RSS (MB) | open fds |", "| ---: | ---: | ---: |"]
    rows += [f"| {steps[i]} | {rss[i]:.1f} | {fds[i]} |" for i in marks]
    return [
        *rows,
        "",
        f"| growth per {BLOCK:,} steps (after warm-up) | RSS (MB) | open fds |",
        "| --- | ---: | ---: |",
        f"| least-squares slope | {growth_per_block(steps, rss):+.3f} | "
        f"{growth_per_block(steps, fds.astype(float)):+.3f} |",
    ]


def plot(samples: dict[str, list], path: Path, title: str) -> None:
    """RSS and open fds against steps, one panel each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    top.plot(samples["step"], samples["rss_mb"])
    top.set_ylabel("RSS (MB)")
    bottom.plot(samples["step"], samples["fds"], color="tab:orange")
    bottom.set_ylabel("open file descriptors")
    bottom.set_xlabel("environment steps")
    top.set_title(title, fontsize=9)
    save_figure(fig, path, dpi=120)


def main(argv: list[str]) -> int:
    parser = command_parser("soak", __doc__)
    parser.add_argument("--steps", type=int, default=100_000, help="environment steps")
    parser.add_argument("--every", type=int, default=500, help="steps between samples")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first reset")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.every < 1:
        parser.error("--steps and --every must be positive integers")
    env = gym.make(ENV_ID, **ENV_KWARGS)
    samples = soak(env, args.steps, args.every, args.seed)
    env.close()
    args.out.mkdir(parents=True, exist_ok=True)
    title = f"{ENV_ID} {ENV_KWARGS}: {args.steps:,} steps, {samples['resets'][0]} resets"
    plot(samples, args.out / "soak.png", title.replace(": ", "\n"))
    write_text(args.out / "soak.json", json.dumps({"env": ENV_ID, **samples}, indent=1))
    print(f"## Soak: {title}\n")
    print("\n".join(table(samples)))
    print(f"\nwrote {args.out / 'soak.png'} and {args.out / 'soak.json'}")
    return 0
