"""The SB3 agents shipped in ``benchmarks/models/`` and users' zips: listing, loading, shipping.

``benchmarks/models/`` is in rl-baselines3-zoo's layout, so ``rl_zoo3.enjoy`` and
``rl_zoo3.record_video`` run its agents::

    <algo>/<env>_1/<env>.zip             the model (env: the ID with "/" as "-")
    <algo>/<env>_1/<env>/config.yml      the training hyperparameters, as rl_zoo3 reads them
    <algo>/<env>_1/<env>/args.yml        the rl_zoo3.train arguments
    <algo>/<env>_1/record.json           the training record (benchmarks/train.py)
    <algo>/<env>_1/learning_curve.png    its learning curve
    <algo>/<env>_1/README.md             the model card
    context-train/<algo>/<env>_1/...     the same, of the agents trained on the "train" set
    context-train/seeds/, seeds/         the final-evaluation records of the unshipped seeds
    manifest.json                        the SHA-256 of every file above

The agents trained on one plant (the registered defaults) are named ``SB3 PPO``, ``SB3 SAC``;
those trained on the plants of the ``"train"`` distribution (``train --context train``,
docs/contexts.md) ``SB3 PPO (trained on set)``; ``rl_zoo3.enjoy -f
benchmarks/models/context-train`` runs them.

Only the zips the manifest lists are loaded, each checked against it first, and without
unpickling anything from it (:func:`vsenvs.agents.load_zip`). Each agent is given as a loader
``load(env) -> model`` (an object with SB3's ``predict``), so a worker process loads it where it
runs. ``python -m benchmarks models --path`` prints the folder (for ``rl_zoo3.enjoy -f``).
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from vsenvs import agents, sb3zip
from vsenvs.catalog import DECLARATIONS

__all__ = [
    "MODELS",
    "SHIPPED_CONTEXTS",
    "models_command",
    "plot_curve",
    "ship",
    "shipped_agents",
    "trained_on",
    "zip_agent",
]

#: The shipped agents' folder (``vsenvs.agents.MODELS``, found from any working directory).
MODELS = agents.MODELS


def zip_agent(path: Path, algo: str) -> Callable[[gym.Env], Any]:
    """A loader of the SB3 zip at ``path`` trained with ``algo`` (``"ppo"``, ``"sac"``, ...),
    loaded without unpickling anything from it. The env is given because SB3 rebuilds a
    ``HerReplayBuffer`` (goal variants) from it."""

    def load(env: gym.Env) -> Any:
        return agents.load_zip(sb3zip.file_bytes(Path(path)), algo, env, name=str(path))

    return load


#: The training distributions of the shipped agents (``None``: the one plant of the
#: registered defaults; docs/contexts.md) and what their names add.
SHIPPED_CONTEXTS: dict[str | None, str] = {None: "", "train": " (trained on set)"}


def _shipped_agent(env_id: str, algo: str, context: str | None) -> Callable[[gym.Env], Any]:
    def load(env: gym.Env) -> Any:
        return agents.load_shipped(env_id, algo, env, MODELS, context=context)

    return load


def shipped_agents(env_id: str) -> dict[str, Callable[[gym.Env], Any]]:
    """SB3 agents trained on ``env_id`` that the manifest of ``benchmarks/models/`` lists
    (name: loader); each loader checks its zip against the manifest.

    Agents of a goal variant (``...Goal-v1``) trained with HER (hyperparams/*.yml) and are
    named so; those trained on the ``"train"`` set end in ``(trained on set)``
    (:data:`SHIPPED_CONTEXTS`).
    """
    her = " + HER" if DECLARATIONS[env_id].kind == "goal" else ""
    zips = {context: agents.shipped_zips(MODELS, env_id, context) for context in SHIPPED_CONTEXTS}
    return {  # each algorithm's agents side by side
        f"SB3 {algo.upper()}{her}{label}": _shipped_agent(env_id, algo, context)
        for algo in sorted({algo for shipped in zips.values() for algo in shipped})
        for context, label in SHIPPED_CONTEXTS.items()
        if algo in zips[context]
    }


def _label(context: str | None) -> str:
    """What an agent's name adds for its training distribution (:data:`SHIPPED_CONTEXTS`)."""
    return SHIPPED_CONTEXTS.get(context, f" (trained on {context!r})")


def trained_on(record: dict[str, Any]) -> str | None:
    """The distribution of plants a training record trained on (``train --context``), or
    ``None`` for the plant of its kwargs."""
    return (record.get("context") or {}).get("trained_on")


def zoo_config(record: dict[str, Any]) -> dict[str, Any]:
    """``config.yml`` of a training record: the hyperparameters as rl_zoo3 saved them.

    Without ``normalize``: the yml entries normalise the reward only (``norm_obs=False``), a
    training matter; observations are scaled inside the policy, so there is no
    ``vecnormalize.pkl`` to ship, and rl_zoo3 would otherwise ask for one.
    """
    config = {k: v for k, v in record["hyperparameters"].items() if k != "normalize"}
    return config | {
        "env_kwargs": record["env_kwargs"],
        "env_wrapper": record["env_wrapper"],
        "n_timesteps": record["yml_n_timesteps"],
    }


def zoo_args(record: dict[str, Any]) -> dict[str, Any]:
    """``args.yml`` of a training record: the ``rl_zoo3.train`` arguments that define the agent
    (``env_kwargs`` is ``None``: the training conditions are the config's)."""
    return {
        "algo": record["algo"],
        "env": record["env_id"],
        "env_kwargs": None,
        "eval_env_kwargs": record["eval_env_kwargs"],
        "gym_packages": ["vsenvs"],
        "n_timesteps": record["training_steps"],
        "seed": record["seed"],
        "device": "cpu",
    }


#: The line length of the project's code (ruff's ``line-length`` in pyproject.toml).
LINE_LENGTH = 100


def _kwargs(kwargs: dict[str, Any]) -> list[str]:
    """``kwargs`` as Python keyword arguments, strings in double quotes (as ruff formats)."""
    return [f"{k}={json.dumps(v) if isinstance(v, str) else repr(v)}" for k, v in kwargs.items()]


def _assignment(target: str, call: str, arguments: list[str]) -> str:
    """``target = call(arguments)`` as ruff formats it: one line if it fits in
    :data:`LINE_LENGTH`, else the arguments on a line of their own, else one per line."""
    line = f"{target} = {call}({', '.join(arguments)})"
    if len(line) <= LINE_LENGTH:
        return line
    if len(inner := "    " + ", ".join(arguments)) <= LINE_LENGTH:
        return f"{target} = {call}(\n{inner}\n)"
    return f"{target} = {call}(\n" + "".join(f"    {a},\n" for a in arguments) + ")"


def model_card(record: dict[str, Any]) -> str:
    """The README.md of a shipped agent (Hugging Face model-card front matter)."""
    env_id, algo, final = record["env_id"], record["algo"], record["final"]
    name = agents.zoo_name(env_id)
    her = " + HER" if "HerReplayBuffer" in str(record["hyperparameters"]) else ""
    wrappers = [next(iter(w)) if isinstance(w, dict) else w for w in record["env_wrapper"] or []]
    hyperparameters = yaml.safe_dump(zoo_config(record), sort_keys=True).rstrip()
    versions = ", ".join(f"{k} {v}" for k, v in record["versions"].items())
    successes = sum(final["successes"])
    context = trained_on(record)
    folder = agents.context_dir(Path("benchmarks/models"), context).as_posix()
    inside = f"{agents.context_dir(Path(), context).as_posix()}/" if context else ""
    judged = record["eval_env_kwargs"].get("context")
    plants = (
        f'\n- **Plants**: trained on plants drawn from the `"{context}"` contexts, one per '
        f'episode (docs/contexts.md), judged on `"{judged}"` plants.'
        if context
        else ""
    )
    # The packaged folder by default; the call of the older cards when trained on one plant.
    load = [f'"{env_id}"', f'"{algo}"', "env", f"context={json.dumps(context)}"]
    if not context:
        load = ['"benchmarks/models"', *load[:3]]
    make = [f'"{env_id}"', *_kwargs(record["eval_env_kwargs"])]
    return f"""---
library_name: stable-baselines3
license: mit
tags: [reinforcement-learning, stable-baselines3, rl-zoo3, {env_id}]
---
# {algo.upper()}{her} on {env_id}{_label(context)}

A {algo.upper()}{her} agent (stable-baselines3 / sb3-contrib) of vsenvs' `{env_id}`: the
{record["kept"]["model"]} model of {record["training_steps"]} training steps \
(seed {record["seed"]}, {record["wall_time_s"]:.0f} s).
{plants}
- **Final success**: {successes}/{final["episodes"]} deterministic episodes
  (seeds {final["seeds"][0]}–{final["seeds"][-1]}, mean return {final["mean_return"]:.3g})
  under the evaluation conditions `{json.dumps(record["eval_env_kwargs"])}`.
- **Training conditions**: `{json.dumps(record["env_kwargs"])}`, training-only reward
  wrappers: {", ".join(wrappers) or "none"}.
- **Command**: `{record["command"]}`; {versions}.
- Files: `{name}.zip` (model), `{name}/config.yml` and `{name}/args.yml` (rl_zoo3),
  `record.json` (training record, learning curve), `learning_curve.png`.

## Hyperparameters

```yaml
{hyperparameters}
```

## Loading

Checked against `benchmarks/models/manifest.json` and without unpickling the file:

```python
import gymnasium as gym
from vsenvs import agents

{_assignment("env", "gym.make", make)}
{_assignment("model", "agents.load_shipped", load)}
```

With SB3 alone (it unpickles the zip's `data`: only for a file you trust), `vsenvs` installed:
`{algo.upper()}.load("{inside}{algo}/{name}_1/{name}.zip", env=env)`. An agent of a goal variant
(`...Goal-v1`, HER) loads only with `env=`, as SB3 requires for a `HerReplayBuffer`.
With rl-baselines3-zoo (`rl_zoo3.record_video` has no `--gym-packages`, so vsenvs is imported
before it; it renders headless, rgb_array through EGL):

```bash
python -m rl_zoo3.enjoy --algo {algo} --env {env_id} --gym-packages vsenvs \\
    -f {folder} --no-render
python -c "import runpy, vsenvs; runpy.run_module('rl_zoo3.record_video', run_name='__main__')" \\
    --algo {algo} --env {env_id} -f {folder} -o videos
```

## License

MIT, as vsenvs.
"""


def plot_curve(record: dict[str, Any], path: Path) -> None:
    """A small PNG of a training record's learning curve (eval success rate and mean reward
    vs timesteps) with its final success rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve, final = np.array(record["learning_curve"]).reshape(-1, 3), record["final"]
    held_out = record["eval_env_kwargs"].get("context")
    judged = f", {held_out!r} plants" if held_out else ""
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(curve[:, 0] / 1e3, curve[:, 1], "o-", color="tab:blue", label="eval success")
    ax.plot(
        record["training_steps"] / 1e3,
        final["success_rate"],
        "*",
        color="tab:green",
        markersize=12,
        label=f"final ({final['episodes']} episodes{judged})",
    )
    ax.set(xlabel="timesteps (thousands)", ylabel="success rate", ylim=(-0.05, 1.05))
    context = trained_on(record)
    ax.set_title(f"{record['algo'].upper()} on {record['env_id']}{_label(context)}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    twin = ax.twinx()
    twin.plot(curve[:, 0] / 1e3, curve[:, 2], "s--", color="tab:orange")
    twin.set_ylabel("eval mean reward", color="tab:orange")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def ship(models: Path, record: dict[str, Any], model: bytes) -> Path:
    """Write an agent's run folder under ``models`` (module docstring: ``model`` is the zip's
    content, the rest comes from the training ``record``; an agent trained on a distribution
    of plants goes to its :func:`vsenvs.agents.context_dir`) and rewrite the manifest of
    ``models``; returns the run folder. An existing run folder of the agent is replaced.
    """
    env_id, algo, context = record["env_id"], record["algo"], trained_on(record)
    folder = agents.run_dir(models, env_id, algo, context)
    if folder.exists():
        shutil.rmtree(folder)
    config = folder / agents.zoo_name(env_id)
    config.mkdir(parents=True)
    agents.model_path(models, env_id, algo, context).write_bytes(model)
    (config / "config.yml").write_text(yaml.safe_dump(zoo_config(record), sort_keys=True))
    (config / "args.yml").write_text(yaml.safe_dump(zoo_args(record), sort_keys=True))
    (folder / "record.json").write_text(json.dumps(record, indent=1, default=str))
    plot_curve(record, folder / "learning_curve.png")
    (folder / "README.md").write_text(model_card(record))
    agents.write_manifest(models)
    return folder


def models_command(argv: list[str]) -> int:
    """``python -m benchmarks models --path``: print the shipped agents' folder, e.g. for
    ``python -m rl_zoo3.enjoy -f "$(python -m benchmarks models --path)"``."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks models", description="The folder of the shipped SB3 agents."
    )
    parser.add_argument("--path", action="store_true", required=True, help="print its path")
    parser.parse_args(argv)
    print(MODELS)
    return 0
