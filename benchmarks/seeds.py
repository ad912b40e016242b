"""Agents across training seeds: final success per seed and the interquartile mean over seeds.

One training seed is not a result. For each agent trained on several seeds this prints every
seed's final deterministic success (k/n with its Wilson 95 % interval, over the record's
evaluation episodes) and, across seeds, the interquartile mean of the success rates with a
stratified-bootstrap 95 % interval (rliable, Agarwal et al., "Deep RL at the edge of the
statistical precipice", NeurIPS 2021), per environment and over all of them, for the agents
trained on one plant and, beside them, those trained on the plants of the ``"train"`` set
(``train --context train``, docs/contexts.md). Each row says on which plants its final
evaluation ran, as its record gives it: the nominal plant for an agent trained on one plant,
held-out ``"test"`` plants for one trained on the set. The shipped agent is seed 0; the
records of the other seeds are kept beside the shipped models (their weights are not shipped:
compare runs the shipped seed).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from benchmarks import command_parser
from benchmarks._files import write_text

# benchmarks.agents.MODELS, named here without importing SB3 and torch (``seeds --help``).
MODELS = Path(__file__).parent / "models"
#: The final-evaluation records of the seeds that are not shipped: ``<algo>/<env>-seed<k>.json``
#: (of the agents trained on the ``"train"`` set: in ``context-train/seeds``).
SEED_RECORDS = MODELS / "seeds"
#: The training distributions reported (``None``: one plant), as the tables name them.
TRAINED_ON = {None: "one plant", "train": '"train" set'}


def seed_records(algo: str = "ppo", context: str | None = None) -> dict[str, list[dict]]:
    """env id -> the final evaluations of every seed of ``algo`` trained on ``context``
    (``None``: one plant; ``"train"``: the ``"train"`` set), in the order of their seeds."""
    from vsenvs.agents import context_dir, run_dir

    runs: dict[str, list[dict]] = {}
    for path in sorted((context_dir(MODELS, context) / "seeds" / algo).glob("*.json")):
        record = json.loads(path.read_text())
        if record["env_id"] not in runs:  # the shipped seed's record first
            shipped = run_dir(MODELS, record["env_id"], algo, context) / "record.json"
            runs[record["env_id"]] = [_final(json.loads(shipped.read_text()))]
        runs[record["env_id"]].append(_final(record))
    return {env: sorted(r, key=lambda run: run["seed"]) for env, r in runs.items()}


def _plants(judged_on: set[str | None]) -> str:
    """Where final evaluations ran: the nominal plant, or plants of a distribution."""
    return ", ".join(
        "nominal plant" if c is None else f'"{c}" plants' for c in sorted(judged_on, key=str)
    )


def iqm_table(groups: dict[str, dict[str, list[dict]]], reps: int = 2000) -> str:
    """Markdown: per training distribution (name -> env id -> seeds' final evaluations) and
    seed k/n (Wilson 95 %); per environment, and over the distribution's tasks where it has
    several, the IQM (95 % CI); each row with the plants its final evaluations ran on."""
    from rliable import library, metrics

    from benchmarks._evaluation import wilson_interval

    lines = [
        "| environment | trained on | seed | final evaluation on | final success (Wilson 95 %) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for trained_on, runs in groups.items():
        for env in sorted(runs):
            for r in runs[env]:
                lo, hi = wilson_interval(r["successes"], r["episodes"])
                cell = f"{r['successes']}/{r['episodes']} ({lo:.0%}–{hi:.0%})"
                name, plants = env.removeprefix("vsenvs/"), _plants({r["judged_on"]})
                lines.append(f"| {name} | {trained_on} | {r['seed']} | {plants} | {cell} |")
    lines += [
        "",
        "| environment | trained on | seeds | final evaluation on | IQM of the success rate "
        "(95 % stratified bootstrap) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for trained_on, runs in groups.items():
        envs = sorted(runs)
        n_seeds = min(len(runs[e]) for e in envs)
        scores = np.array([[r["rate"] for r in runs[e][:n_seeds]] for e in envs]).T  # seeds x envs
        columns = {env.removeprefix("vsenvs/"): ([j], [env]) for j, env in enumerate(envs)}
        if len(envs) > 1:  # over the tasks of this training distribution only
            columns[f"all ({len(envs)} tasks)"] = (list(range(len(envs))), envs)
        for name, (index, named) in columns.items():
            with warnings.catch_warnings():  # arch deprecates the RandomState rliable passes on
                warnings.simplefilter("ignore", FutureWarning)
                point, interval = library.get_interval_estimates(
                    {"agent": scores[:, index]},
                    lambda x: np.array([metrics.aggregate_iqm(x)]),
                    reps=reps,
                    random_state=np.random.RandomState(0),
                )
            lo, hi = interval["agent"][:, 0]
            plants = _plants({r["judged_on"] for e in named for r in runs[e][:n_seeds]})
            lines.append(
                f"| {name} | {trained_on} | {n_seeds} | {plants} "
                f"| {point['agent'][0]:.2f} ({lo:.2f}–{hi:.2f}) |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    parser = command_parser("seeds", __doc__)
    parser.add_argument("--algo", default="ppo", help="algorithm whose seeds to report")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    args = parser.parse_args(argv)
    groups = {
        name: runs
        for context, name in TRAINED_ON.items()
        if (runs := seed_records(args.algo, context))
    }
    if not groups:
        parser.error(f"no seed records for {args.algo} in {SEED_RECORDS}")
    # rliable's StratifiedBootstrap draws its indices from numpy's global RNG.
    np.random.seed(0)  # noqa: NPY002
    table = f"## {args.algo.upper()} across training seeds\n\n" + iqm_table(groups)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "seeds.md", table)
    print(table)
    print(f"wrote {args.out / 'seeds.md'}")
    return 0


def _final(record: dict) -> dict:
    """A record's final evaluation: its seed, successes, episodes, success rate and the
    distribution of its plants (``None``: the plant of its kwargs)."""
    final = record["final"]
    successes = int(np.sum(final["successes"]))
    return {
        "seed": record["seed"],
        "successes": successes,
        "episodes": final["episodes"],
        "rate": successes / final["episodes"],
        "judged_on": record["eval_env_kwargs"].get("context"),
    }
