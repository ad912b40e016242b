"""``python -m benchmarks train --env ID --algo {sac,tqc,ppo} [--steps N] [--seed S | --seeds 0-4]
[--ray ADDRESS] [--out DIR | --ship [--force]] [--keep {final,best}]``

Trains one SB3 agent with rl-baselines3-zoo (``python -m rl_zoo3.train``, through
``benchmarks/_zoo.py``, which trains on an ID's native vector environment where the yml asks
``n_envs > 1``, docs/vector.md: the hyperparameter file ``benchmarks/hyperparams/<algo>.yml``,
``--gym-packages vsenvs``, its EvalCallback with success rate, HER and sb3-contrib's TQC, a
progress bar) and writes its run folder in
rl-baselines3-zoo's layout (benchmarks/agents.py): the zip (the final model, or with
``--keep best`` the EvalCallback's best by mean eval reward, as rl-zoo3 keeps it; MLP policy),
rl_zoo3's ``config.yml`` and ``args.yml``, ``record.json`` (training env kwargs and wrappers,
hyperparameters, seed, steps, wall time, the learning curve as ``(timesteps, eval success
rate, eval mean reward)`` and the final deterministic success rate on a fixed seed list), the
learning curve's PNG and a model card, and the folder's manifest.

By default into the scratch folder ``results/models`` (``--out DIR`` elsewhere); ``--ship``
writes into ``benchmarks/models``, and refuses to replace a shipped agent without ``--force``.
``--write-manifest`` only rewrites the manifest of ``benchmarks/models`` (after editing a
model card by hand). ``--seeds 0-4`` trains one run per seed, each into ``--out``'s
``seed<k>`` folder. ``--context train`` trains on the plants of the ``"train"`` distribution
(docs/contexts.md), with the evaluations during training drawn from it too, and judges the final
model on the held-out ``"test"`` plants; its run folder is in the models folder's
``context-train/`` (benchmarks/agents.py), which ``--ship`` ships beside the agent trained on
one plant.

``--ray ADDRESS`` runs each training as a Ray task on that cluster (``"local"`` starts one
here) and brings its record and zip back into the models folder: vsenvs, controllers and
benchmarks are uploaded, the worker needs the ``[bench]`` extra (rl_zoo3, SB3, torch), and
the record and the zip's bytes come back through Ray's object store, which unpickles: use a
cluster you trust. The zip itself is checked here (members, keys, tensors) before it is
written, and it is never unpickled.

Training runs under the conditions of the yml entry (fast sensor, shorter episodes, easier
starts, FailurePenalty); the learning curve and the final success rate are measured under
:data:`EVAL_KWARGS`: the registered defaults with the fast sensor, the conditions
``python -m benchmarks compare`` uses.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterable
from importlib.metadata import version
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from tqdm import tqdm

import vsenvs
from benchmarks import integer_at_least, seed_set, without
from benchmarks._ray import ray_map, search_path
from benchmarks.agents import MODELS, SHIPPED_CONTEXTS, ship
from vsenvs import agents

# The library parts live in vsenvs.agents; these names keep loading the zips and yml files
# that named benchmarks.train.* before it existed.
from vsenvs.agents import (  # noqa: F401
    FailurePenalty,
    ScaledObservation,
    ScaledPPOPolicy,
    ScaledSACPolicy,
    ScaledTQCPolicy,
    SuccessBonus,
)
from vsenvs.catalog import DECLARATIONS, episode_success

HYPERPARAMS = Path(__file__).parent / "hyperparams"
#: Where ``train`` writes without ``--ship`` (relative to the working directory).
SCRATCH = Path("results") / "models"
ALGOS = ("ppo", "sac", "tqc")
#: Evaluation conditions per ID, from each declaration's ``train_kwargs`` (vsenvs/catalog.py):
#: the registered defaults with the fast (analytic) sensors; IDs without them train no agent.
EVAL_KWARGS: dict[str, dict[str, Any]] = {
    d.id: dict(d.train_kwargs) for d in DECLARATIONS.values() if d.train_kwargs
}
#: First seed of the final evaluation: episodes use seeds FINAL_SEED, FINAL_SEED + 1, ...
FINAL_SEED = 10_000


def model_dir(env_id: str, algo: str, out: Path = MODELS, context: str | None = None) -> Path:
    """Run folder of the ``algo`` agent of ``env_id`` trained on ``context`` (``None``: the
    registered plant) in the models folder ``out`` (:func:`vsenvs.agents.context_dir`)."""
    return agents.run_dir(out, env_id, algo, context)


def load_agent(env_id: str, algo: str, out: Path = MODELS, context: str | None = None) -> Any:
    """The ``algo`` agent of ``env_id`` trained on ``context`` in ``out`` (SB3 or sb3-contrib
    class), on the CPU,
    checked against the folder's manifest and loaded without unpickling the file.

    It is loaded with an :data:`EVAL_KWARGS` environment, which SB3 needs to rebuild a
    ``HerReplayBuffer`` (agents of the goal variants).
    """
    env = gym.make(env_id, **EVAL_KWARGS[env_id])
    return agents.load_shipped(env_id, algo, env, out, context=context)


def final_evaluation(
    model: Any, env_id: str, seeds: list[int], context: str | None = None
) -> dict[str, Any]:
    """Deterministic episodes of ``model``, one per seed, under :data:`EVAL_KWARGS` (on the
    plants of the distribution ``context`` if given, docs/contexts.md).

    Returns the record's ``final`` entry: per-seed success (on target at the episode's last
    step, :func:`~vsenvs.catalog.episode_success`'s ``"held"``) and return, the
    success rate and the mean return.
    """
    env = gym.make(env_id, **EVAL_KWARGS[env_id], **({"context": context} if context else {}))
    successes, returns = [], []
    for seed in tqdm(seeds, desc="final evaluation", unit="ep"):
        observation, info = env.reset(seed=seed)
        total, done, on_target = 0.0, False, []
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
            on_target.append(bool(info["is_success"]))
        successes.append(episode_success("held", on_target, terminated) is not None)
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
    """The ``rl_zoo3.train`` command line (through ``benchmarks/_zoo.py``) of a training run of
    ``steps`` timesteps."""
    during = {**EVAL_KWARGS[args.env], **({"context": args.context} if args.context else {})}
    eval_kwargs = [f"{k}:{v!r}" for k, v in during.items()]
    command = [
        sys.executable, "-m", "benchmarks._zoo",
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
    if args.context:  # rl_zoo3's --env-kwargs replace the yml's: all of them, plus the context
        train = {**args.yml_env_kwargs, "context": args.context}
        command += ["--env-kwargs", *[f"{k}:{v!r}" for k, v in train.items()]]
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


class _ZooLoader(yaml.SafeLoader):
    """yaml's safe loader, plus the one Python tag rl_zoo3's ``config.yml`` holds: an
    ``OrderedDict`` of ``(key, value)`` pairs, built as a dict."""


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
    lambda loader, node: dict(loader.construct_sequence(node, deep=True)[0]),
)


def _normalizes_observations(normalize: Any) -> bool:
    """Whether an rl_zoo3 ``normalize`` setting (bool, dict or ``"dict(...)"``) normalises
    observations, which needs VecNormalize statistics outside the zip."""
    if isinstance(normalize, str):
        return "norm_obs=False" not in normalize.replace(" ", "")
    if isinstance(normalize, dict):
        return bool(normalize.get("norm_obs", True))
    return bool(normalize)


def main(argv: list[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    args.seeds = args.seeds or (args.seed,)
    if args.write_manifest:
        print(f"wrote {agents.write_manifest(MODELS)}")
        return 0
    if args.env is None or args.algo is None:
        parser.error("--env and --algo are required")
    entries = yaml.safe_load((HYPERPARAMS / f"{args.algo}.yml").read_text())
    if args.env not in entries or args.env not in EVAL_KWARGS:
        parser.error(f"--env: no {args.algo} hyperparameters for {args.env!r}: {sorted(entries)}")
    steps = args.steps or int(entries[args.env]["n_timesteps"])
    if any(":" not in h for h in args.hyperparams or []):
        parser.error(f"--hyperparams: expected KEY:VALUE, got {args.hyperparams}")
    overrides = dict(h.split(":", 1) for h in args.hyperparams or [])
    if _normalizes_observations(overrides.get("normalize", entries[args.env].get("normalize"))):
        parser.error("normalize must keep norm_obs=False: the zip must be the whole policy")
    if args.ship and len(args.seeds) > 1:
        parser.error("--ship takes one seed (the shipped agent): train the others into --out")
    if args.ship and args.context not in SHIPPED_CONTEXTS:
        parser.error(
            f"--ship: the shipped agents are trained on one plant or on the 'train' set, not on "
            f"{args.context!r} (the 'test' plants are the held-out ones): use --out"
        )
    out = MODELS if args.ship else args.out
    shipped = model_dir(args.env, args.algo, out, args.context)
    if args.ship and shipped.exists() and not args.force:
        parser.error(f"{shipped} is a shipped agent: pass --force")
    if args.ray is not None and importlib.util.find_spec("ray") is None:
        parser.error('--ray needs Ray, which is not installed: pip install "vsenvs[ray]"')
    args.yml_env_kwargs = dict(entries[args.env].get("env_kwargs") or {})
    runs = [_one_seed(args, argv, seed, steps) for seed in args.seeds]
    if args.ray is None:
        done: Iterable[tuple[int, tuple[dict, bytes]]] = (
            (n, train_run(r)) for n, r in enumerate(runs)
        )
    else:
        done = ray_map(train_run, runs, args.ray)
    for n, (record, model_bytes) in done:
        agents.load_zip(model_bytes, args.algo, gym.make(args.env, **EVAL_KWARGS[args.env]))
        folder = ship(out if len(runs) == 1 else out / f"seed{runs[n].seed}", record, model_bytes)
        trained, steps_asked, final = record["training_steps"], runs[n].steps, record["final"]
        rounded = (
            f" (asked {steps_asked}: PPO trains whole rollouts)" if trained != steps_asked else ""
        )
        print(
            f"{args.algo} on {args.env}, seed {runs[n].seed}: {trained} steps{rounded} in "
            f"{record['wall_time_s']:.0f} s; final success {final['success_rate']:.0%} over "
            f"{final['episodes']} episodes (mean return {final['mean_return']:.3g}); "
            f"wrote {folder}"
        )
    return 0


def _one_seed(
    args: argparse.Namespace, argv: list[str], seed: int, steps: int
) -> argparse.Namespace:
    """The options of one training run: ``args`` with one seed, its steps and the command that
    reproduces it alone."""
    command = ["python", "-m", "benchmarks", "train", *_reproducible(argv), "--seed", str(seed)]
    return argparse.Namespace(**{**vars(args), "seed": seed, "steps": steps, "command": command})


def train_run(run: argparse.Namespace) -> tuple[dict[str, Any], bytes]:
    """One training run where it is called (here, or as a Ray task): rl_zoo3 in a subprocess,
    then the final evaluation; the training record and the zip's bytes."""
    with tempfile.TemporaryDirectory(prefix="vsenvs-train-") as tmp:
        log_folder = run.log_folder or Path(tmp)
        command = zoo_command(run, run.steps, log_folder)
        start = time.perf_counter()
        environ = {**os.environ, "PYTHONPATH": search_path()}
        # rl_zoo3 prints its progress on stdout: onto this process's fd 2 (standard error),
        # so stdout carries only the result, here and from a Ray worker.
        subprocess.run(command, check=True, cwd=Path(__file__).parents[1], env=environ, stdout=2)
        wall_time = time.perf_counter() - start
        runs = sorted((log_folder / run.algo).glob(f"{agents.zoo_name(run.env)}_*"))
        folder = max(runs, key=lambda p: int(p.name.rsplit("_", 1)[1]))
        config = folder / folder.name.rsplit("_", 1)[0]
        hyperparams = yaml.load((config / "config.yml").read_text(), Loader=_ZooLoader)
        kept = folder / ("best_model.zip" if run.keep == "best" else f"{config.name}.zip")
        model_bytes = kept.read_bytes()
        trained = trained_steps(folder / f"{config.name}.zip")
        curve = learning_curve(folder)
    env = gym.make(run.env, **EVAL_KWARGS[run.env])
    model = agents.load_zip(model_bytes, run.algo, env)
    seeds = list(range(FINAL_SEED, FINAL_SEED + run.final_episodes))
    held_out = "test" if run.context else None  # trained on a set: judged on unseen plants
    final = final_evaluation(model, run.env, seeds, held_out)
    record = {
        "algo": run.algo,
        "env_id": run.env,
        "env_kwargs": hyperparams.pop("env_kwargs", {}),
        "env_wrapper": hyperparams.pop("env_wrapper", None),
        "yml_n_timesteps": hyperparams.pop("n_timesteps"),
        "eval_env_kwargs": EVAL_KWARGS[run.env] | ({"context": held_out} if held_out else {}),
        "hyperparameters": hyperparams,
        "seed": run.seed,
        "training_steps": trained,
        "kept": _kept(run.keep, curve),
        "wall_time_s": round(wall_time, 1),
        "learning_curve": curve,
        "final": final,
        **({"context": {"trained_on": run.context, "final_on": held_out}} if held_out else {}),
        "command": shlex.join(run.command),
        "versions": {p: version(p) for p in ("stable-baselines3", "sb3-contrib", "rl_zoo3")}
        | {"vsenvs": vsenvs.__version__},
    }
    return record, model_bytes


def trained_steps(zip_path: Path) -> int:
    """The timesteps the SB3 model in ``zip_path`` was trained for (its ``num_timesteps``, read
    from the zip's JSON): PPO trains whole rollouts of ``n_steps x n_envs``, so ``--steps 256``
    with the yml's 4 x 512 trains 2048."""
    with zipfile.ZipFile(zip_path) as archive:
        return int(json.loads(archive.read("data"))["num_timesteps"])


def _kept(keep: str, curve: list[tuple[int, float, float]]) -> dict[str, Any]:
    """Which model the zip holds: the final one, or the best evaluation's (its timesteps)."""
    if keep == "final":
        return {"model": "final"}
    best = max(curve, key=lambda point: point[2])  # EvalCallback keeps the first maximum
    return {"model": "best", "timesteps": best[0], "eval_mean_reward": best[2]}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks train",
        description="Train one SB3 agent through rl-baselines3-zoo and write its run folder "
        "(model, rl_zoo3 config, training record, learning curve, model card, manifest).",
    )
    parser.add_argument("--env", help=f"one of {sorted(EVAL_KWARGS)}")
    parser.add_argument("--algo", choices=ALGOS)
    parser.add_argument("--steps", type=integer_at_least(1), help="timesteps (default: the yml's)")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=integer_at_least(0), default=0)
    seeds.add_argument(
        "--seeds",
        type=seed_set,
        help="several training seeds, 0-4 or 0,3: one run each, into --out/seed<k>",
    )
    parser.add_argument(
        "--context",
        choices=("nominal", "train", "test", "extrapolate"),
        help="train on the plants of this distribution (docs/contexts.md; the evaluations "
        "during training draw from it too) and judge the final model on the held-out 'test' "
        "plants",
    )
    parser.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run each training as a Ray task on this cluster ('ray://host:10001', or 'local' "
        'to start one here; pip install "vsenvs[ray]"): the models and records come back here',
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--out", type=Path, default=SCRATCH, help=f"models folder (default: {SCRATCH})"
    )
    where.add_argument(
        "--ship", action="store_true", help="write into the shipped models, benchmarks/models"
    )
    parser.add_argument("--force", action="store_true", help="with --ship: replace the agent")
    parser.add_argument(
        "--write-manifest",
        action="store_true",
        help="only rewrite the manifest of benchmarks/models (SHA-256 of every file) and exit",
    )
    positive = integer_at_least(1)
    parser.add_argument("--evals", type=positive, default=10, help="evaluations during training")
    parser.add_argument(
        "--eval-episodes", type=positive, default=10, help="episodes per evaluation"
    )
    parser.add_argument(
        "--final-episodes", type=positive, default=50, help="episodes of the final evaluation"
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
    """``argv`` without ``--log-folder DIR``, ``--out DIR``, ``--ship``, ``--force``, ``--ray``
    and the seeds: where logs and the model went, and where it ran, do not change the agent
    (:func:`_one_seed` adds the run's own seed)."""
    valued = ("--log-folder", "--out", "--seed", "--seeds", "--ray")
    return without(argv, valued, ("--ship", "--force"))
