"""``python -m benchmarks train --env ID --algo {sac,tqc,ppo} [--steps N] [--seed S] [--out DIR]
[--keep {final,best}]``

Trains one SB3 agent with rl-baselines3-zoo (``python -m rl_zoo3.train``: the hyperparameter
file ``benchmarks/hyperparams/<algo>.yml``, ``--gym-packages vsenvs``, its EvalCallback with
success rate, HER and sb3-contrib's TQC, a progress bar), then ships it: into
``DIR/<ID with "/" replaced by "__">/`` go ``<algo>.zip`` (the final model, or with
``--keep best`` the EvalCallback's best by mean eval reward, as rl-zoo3 keeps it; MLP policy),
``<algo>.json`` (training env kwargs and wrappers, hyperparameters, seed, steps, wall time,
the learning curve as ``(timesteps, eval success rate, eval mean reward)`` and the final
deterministic success rate on a fixed seed list) and ``<algo>.png`` (the learning curve).

Training runs under the conditions of the yml entry (fast sensor, shorter episodes, easier
starts, :class:`FailurePenalty`); the learning curve and the final success rate are measured
under :data:`EVAL_KWARGS`: the registered defaults with the fast sensor, the conditions
``python -m benchmarks compare`` uses.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from sb3_contrib.tqc.policies import TQCPolicy
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import SACPolicy

import vsenvs

HYPERPARAMS = Path(__file__).parent / "hyperparams"
MODELS = Path(__file__).parent / "models"
ALGOS = ("ppo", "sac", "tqc")
#: Evaluation conditions per ID: the registered defaults with the fast (analytic) sensors; the
#: 3-D IBVS task on the ideal Cartesian device of paper 002's simulations. PBVS tracking is
#: evaluated without the displacement on success (random displacements remain), so that
#: ``is_success`` at an episode's end means "on target after the last displacement" rather
#: than "the board moved at the last step".
EVAL_KWARGS: dict[str, dict[str, Any]] = {
    "vsenvs/PBVSArm-v0": {"sensor": "keypoints"},
    "vsenvs/PBVSArmTracking-v0": {"sensor": "keypoints", "displace_on_success": False},
    "vsenvs/IBVS3DTracking-v0": {"robot": "ideal", "sensor": "points"},
    "vsenvs/PBVSArmGoal-v0": {"sensor": "keypoints"},
    "vsenvs/CableRobot-v0": {"sensor": "position"},
    "vsenvs/IBVS3D-v0": {"robot": "ideal", "sensor": "points"},
    "vsenvs/IBVS3DGoal-v0": {"robot": "ideal", "sensor": "points"},
}
#: First seed of the final evaluation: episodes use seeds FINAL_SEED, FINAL_SEED + 1, ...
FINAL_SEED = 10_000


class FailurePenalty(gym.Wrapper):
    """Training only: subtract ``penalty`` from the reward of a step that ends in failure.

    Every vsenvs reward is a negative error, so an episode that ends early by failure
    (leaving the valid region, losing the target, a joint limit) stops the costs and would
    beat servoing; the penalty (same units as the reward) removes that incentive. A time-limit
    truncation and a success are not failures.
    """

    def __init__(self, env: gym.Env, penalty: float = 10.0) -> None:
        if not (np.isfinite(penalty) and penalty >= 0):
            raise ValueError(f"penalty must be finite and >= 0, got {penalty!r}")
        super().__init__(env)
        self.penalty = float(penalty)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated and not info["is_success"]:
            reward -= self.penalty
        return observation, reward, terminated, truncated, info


class SuccessBonus(gym.Wrapper):
    """Training only: add ``bonus`` to the reward of a step that ends within tolerance.

    Near the goal a negative-error reward barely separates "just outside the tolerance" from
    "inside" (on the 3-D IBVS task, 2.2 mm against 1.9 mm per step, against centimetres at the
    start), so an agent may settle just outside it; the bonus (same units as the reward) makes
    the tolerance itself worth reaching. In the tracking variants, which do not end on success,
    it pays every step on target.
    """

    def __init__(self, env: gym.Env, bonus: float = 1.0) -> None:
        if not (np.isfinite(bonus) and bonus >= 0):
            raise ValueError(f"bonus must be finite and >= 0, got {bonus!r}")
        super().__init__(env)
        self.bonus = float(bonus)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if info["is_success"]:
            reward += self.bonus
        return observation, reward, terminated, truncated, info


class ScaledObservation(BaseFeaturesExtractor):
    """Features: the observation flattened (a Dict's entries concatenated) times ``scale``.

    vsenvs observations are errors and features in m and rad, a few cm or mm near the goal;
    scaling them to O(1) inside the policy (rather than by a ``VecNormalize`` wrapper, whose
    statistics live outside the zip) keeps the shipped zip the whole policy.
    """

    def __init__(self, observation_space: gym.Space, scale: float = 10.0) -> None:
        super().__init__(observation_space, get_flattened_obs_dim(observation_space))
        self.scale = float(scale)

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        if isinstance(observations, dict):
            parts = [th.flatten(observations[key], 1) for key in self._observation_space.spaces]
            return self.scale * th.cat(parts, dim=1)
        return self.scale * th.flatten(observations, 1)


class _Scaled:
    """Policy mixin: :class:`ScaledObservation` features (``observation_scale`` kwarg)."""

    def __init__(self, *args: Any, observation_scale: float = 10.0, **kwargs: Any) -> None:
        kwargs["features_extractor_class"] = ScaledObservation
        kwargs["features_extractor_kwargs"] = {"scale": observation_scale}
        super().__init__(*args, **kwargs)


class ScaledPPOPolicy(_Scaled, ActorCriticPolicy):
    """PPO's actor-critic MLP on :class:`ScaledObservation` features (Box or Dict spaces)."""


class ScaledSACPolicy(_Scaled, SACPolicy):
    """SAC's MLPs on :class:`ScaledObservation` features (Box or Dict spaces)."""


class ScaledTQCPolicy(_Scaled, TQCPolicy):
    """TQC's MLPs on :class:`ScaledObservation` features (Box or Dict spaces)."""


def model_dir(env_id: str, out: Path = MODELS) -> Path:
    """Folder of the agents shipped for ``env_id``."""
    return out / env_id.replace("/", "__")


def load_agent(env_id: str, algo: str, out: Path = MODELS) -> Any:
    """The shipped ``algo`` agent of ``env_id`` (SB3 or sb3-contrib class), on the CPU.

    It is loaded with an :data:`EVAL_KWARGS` environment, which SB3 needs to rebuild a
    ``HerReplayBuffer`` (agents of the goal variants).
    """
    from rl_zoo3.utils import ALGOS as ZOO_ALGOS

    env = gym.make(env_id, **EVAL_KWARGS[env_id])
    return ZOO_ALGOS[algo].load(model_dir(env_id, out) / f"{algo}.zip", env=env, device="cpu")


def final_evaluation(model: Any, env_id: str, seeds: list[int]) -> dict[str, Any]:
    """Deterministic episodes of ``model``, one per seed, under :data:`EVAL_KWARGS`.

    Returns the record's ``final`` entry: per-seed success (``info["is_success"]`` at the
    episode's last step) and return, the success rate and the mean return.
    """
    env = gym.make(env_id, **EVAL_KWARGS[env_id])
    successes, returns = [], []
    for seed in seeds:
        observation, info = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        successes.append(bool(info["is_success"]))
        returns.append(total)
    env.close()
    return {
        "deterministic": True,
        "episodes": len(seeds),
        "success_rate": float(np.mean(successes)),
        "mean_return": float(np.mean(returns)),
        "seeds": seeds,
        "successes": successes,
    }


def zoo_command(args: argparse.Namespace, steps: int, log_folder: Path) -> list[str]:
    """The ``rl_zoo3.train`` command line of a training run of ``steps`` timesteps."""
    eval_kwargs = [f"{k}:{v!r}" for k, v in EVAL_KWARGS[args.env].items()]
    command = [
        sys.executable, "-m", "rl_zoo3.train",
        "--algo", args.algo,
        "--env", args.env,
        "--gym-packages", "vsenvs",
        "--conf-file", str(HYPERPARAMS / f"{args.algo}.yml"),
        "--seed", str(args.seed),
        "--log-folder", str(log_folder),
        "--n-timesteps", str(steps),
        "--eval-freq", str(max(steps // args.evals, 1)),
        "--eval-episodes", str(args.eval_episodes),
        "--eval-env-kwargs", *eval_kwargs,
        "--num-threads", "1",
        "--device", "cpu",
        "--progress",
    ]  # fmt: skip
    if args.hyperparams:
        command += ["--hyperparams", *args.hyperparams]
    return command


def learning_curve(run: Path) -> list[tuple[int, float, float]]:
    """``(timesteps, eval success rate, eval mean reward)`` from the EvalCallback's log."""
    log = np.load(run / "evaluations.npz")
    return [
        (int(t), float(np.mean(s)), float(np.mean(r)))
        for t, s, r in zip(log["timesteps"], log["successes"], log["results"], strict=True)
    ]


def plot_curve(record: dict[str, Any], path: Path) -> None:
    """A small PNG of a training record's learning curve (eval success rate and mean reward
    vs timesteps) with its final success rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve, final = np.array(record["learning_curve"]).reshape(-1, 3), record["final"]
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(curve[:, 0] / 1e3, curve[:, 1], "o-", color="tab:blue", label="eval success")
    ax.plot(
        record["training_steps"] / 1e3,
        final["success_rate"],
        "*",
        color="tab:green",
        markersize=12,
        label=f"final ({final['episodes']} episodes)",
    )
    ax.set(xlabel="timesteps (thousands)", ylabel="success rate", ylim=(-0.05, 1.05))
    ax.set_title(f"{record['algo'].upper()} on {record['env_id']}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    twin = ax.twinx()
    twin.plot(curve[:, 0] / 1e3, curve[:, 2], "s--", color="tab:orange")
    twin.set_ylabel("eval mean reward", color="tab:orange")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    entries = yaml.safe_load((HYPERPARAMS / f"{args.algo}.yml").read_text())
    if args.env not in entries or args.env not in EVAL_KWARGS:
        raise ValueError(f"no {args.algo} hyperparameters for {args.env!r}: {sorted(entries)}")
    steps = args.steps or int(entries[args.env]["n_timesteps"])
    if min(steps, args.evals, args.eval_episodes, args.final_episodes) < 1:
        raise ValueError("--steps, --evals, --eval-episodes and --final-episodes must be >= 1")
    with tempfile.TemporaryDirectory(prefix="vsenvs-train-") as tmp:
        log_folder = args.log_folder or Path(tmp)
        command = zoo_command(args, steps, log_folder)
        start = time.perf_counter()
        subprocess.run(command, check=True, cwd=Path(__file__).parents[1])
        wall_time = time.perf_counter() - start
        runs = sorted((log_folder / args.algo).glob(f"{args.env.replace('/', '-')}_*"))
        run = max(runs, key=lambda p: int(p.name.rsplit("_", 1)[1]))
        config = run / run.name.rsplit("_", 1)[0]
        hyperparams = dict(yaml.unsafe_load((config / "config.yml").read_text()))
        folder = model_dir(args.env, args.out)
        folder.mkdir(parents=True, exist_ok=True)
        kept = run / ("best_model.zip" if args.keep == "best" else f"{config.name}.zip")
        (folder / f"{args.algo}.zip").write_bytes(kept.read_bytes())
        curve = learning_curve(run)
    model = load_agent(args.env, args.algo, args.out)
    seeds = list(range(FINAL_SEED, FINAL_SEED + args.final_episodes))
    final = final_evaluation(model, args.env, seeds)
    record = {
        "algo": args.algo,
        "env_id": args.env,
        "env_kwargs": hyperparams.pop("env_kwargs", {}),
        "env_wrapper": hyperparams.pop("env_wrapper", None),
        "yml_n_timesteps": hyperparams.pop("n_timesteps"),
        "eval_env_kwargs": EVAL_KWARGS[args.env],
        "hyperparameters": hyperparams,
        "seed": args.seed,
        "training_steps": steps,
        "kept": _kept(args.keep, curve),
        "wall_time_s": round(wall_time, 1),
        "learning_curve": curve,
        "final": final,
        "command": shlex.join(["python", "-m", "benchmarks", "train", *_reproducible(argv)]),
        "versions": {p: version(p) for p in ("stable-baselines3", "sb3-contrib", "rl_zoo3")}
        | {"vsenvs": vsenvs.__version__},
    }
    (folder / f"{args.algo}.json").write_text(json.dumps(record, indent=1, default=str))
    plot_curve(record, folder / f"{args.algo}.png")
    print(
        f"{args.algo} on {args.env}: {steps} steps in {wall_time:.0f} s; "
        f"final success {final['success_rate']:.0%} over {len(seeds)} episodes "
        f"(mean return {final['mean_return']:.3g}); "
        f"wrote {folder}"
    )
    return 0


def _kept(keep: str, curve: list[tuple[int, float, float]]) -> dict[str, Any]:
    """Which model the zip holds: the final one, or the best evaluation's (its timesteps)."""
    if keep == "final":
        return {"model": "final"}
    best = max(curve, key=lambda point: point[2])  # EvalCallback keeps the first maximum
    return {"model": "best", "timesteps": best[0], "eval_mean_reward": best[2]}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmarks train", description=__doc__)
    parser.add_argument("--env", required=True, help=f"one of {sorted(EVAL_KWARGS)}")
    parser.add_argument("--algo", required=True, choices=ALGOS)
    parser.add_argument("--steps", type=int, default=0, help="timesteps (default: the yml's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=MODELS, help="models folder")
    parser.add_argument("--evals", type=int, default=10, help="evaluations during training")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    parser.add_argument(
        "--final-episodes", type=int, default=50, help="episodes of the final evaluation"
    )
    parser.add_argument(
        "--hyperparams", nargs="+", metavar="KEY:VALUE", help="overrides, as rl_zoo3's"
    )
    parser.add_argument(
        "--keep",
        choices=("final", "best"),
        default="final",
        help="ship the final model or the best evaluation's (default: final)",
    )
    parser.add_argument(
        "--log-folder", type=Path, help="keep rl_zoo3's logs here (default: a temporary folder)"
    )
    return parser


def _reproducible(argv: list[str]) -> list[str]:
    """``argv`` without ``--log-folder DIR`` and ``--out DIR``: where logs and the model went
    does not change the agent."""
    out, args = [], iter(argv)
    for arg in args:
        if arg in ("--log-folder", "--out"):
            next(args, None)
        elif not arg.startswith(("--log-folder=", "--out=")):
            out.append(arg)
    return out
