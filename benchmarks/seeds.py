"""Agents across training seeds: final success per seed and the interquartile mean over seeds.

One training seed is not a result. For each agent trained on several seeds this prints every
seed's final deterministic success (k/n with its Wilson 95 % interval, over the record's
evaluation episodes) and, across seeds, the interquartile mean of the success rates with a
stratified-bootstrap 95 % interval (rliable, Agarwal et al., "Deep RL at the edge of the
statistical precipice", NeurIPS 2021), per environment and over all of them. The shipped
agent is seed 0; the records of the other seeds are kept beside the shipped models (their
weights are not shipped: compare runs the shipped seed).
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
#: The final-evaluation records of the seeds that are not shipped: ``<algo>/<env>-seed<k>.json``.
SEED_RECORDS = MODELS / "seeds"


def seed_records(algo: str = "ppo") -> dict[str, list[dict]]:
    """env id -> the final evaluations of every seed of ``algo`` (shipped seed first)."""
    runs: dict[str, list[dict]] = {}
    for path in sorted((SEED_RECORDS / algo).glob("*.json")):
        record = json.loads(path.read_text())
        shipped = json.loads(_shipped_record(algo, record["env_id"]).read_text())
        runs.setdefault(record["env_id"], [_final(shipped)]).append(_final(record))
    return runs


def iqm_table(runs: dict[str, list[dict]], reps: int = 2000) -> str:
    """Markdown: per seed k/n (Wilson 95 %), per environment and overall the IQM (95 % CI)."""
    from rliable import library, metrics

    from benchmarks._evaluation import wilson_interval

    envs = sorted(runs)
    n_seeds = min(len(runs[e]) for e in envs)
    scores = np.array([[r["rate"] for r in runs[e][:n_seeds]] for e in envs]).T  # seeds x envs
    lines = [
        "| environment | seed | final success (Wilson 95 %) |",
        "| --- | --- | --- |",
    ]
    for env in envs:
        for r in runs[env]:
            lo, hi = wilson_interval(r["successes"], r["episodes"])
            cell = f"{r['successes']}/{r['episodes']} ({lo:.0%}–{hi:.0%})"
            lines.append(f"| {env.removeprefix('vsenvs/')} | {r['seed']} | {cell} |")
    columns = {env.removeprefix("vsenvs/"): scores[:, [j]] for j, env in enumerate(envs)}
    columns["all"] = scores
    lines += ["", "| environment | seeds | IQM of the success rate (95 % stratified bootstrap) |"]
    lines.append("| --- | --- | --- |")
    for name, matrix in columns.items():
        with warnings.catch_warnings():  # arch deprecates the RandomState rliable passes on
            warnings.simplefilter("ignore", FutureWarning)
            point, interval = library.get_interval_estimates(
                {"agent": matrix},
                lambda x: np.array([metrics.aggregate_iqm(x)]),
                reps=reps,
                random_state=np.random.RandomState(0),
            )
        lo, hi = interval["agent"][:, 0]
        lines.append(f"| {name} | {n_seeds} | {point['agent'][0]:.2f} ({lo:.2f}–{hi:.2f}) |")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    parser = command_parser("seeds", __doc__)
    parser.add_argument("--algo", default="ppo", help="algorithm whose seeds to report")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    args = parser.parse_args(argv)
    runs = seed_records(args.algo)
    if not runs:
        parser.error(f"no seed records for {args.algo} in {SEED_RECORDS}")
    # rliable's StratifiedBootstrap draws its indices from numpy's global RNG.
    np.random.seed(0)  # noqa: NPY002
    table = f"## {args.algo.upper()} across training seeds\n\n" + iqm_table(runs)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "seeds.md", table)
    print(table)
    print(f"wrote {args.out / 'seeds.md'}")
    return 0


def _shipped_record(algo: str, env_id: str) -> Path:
    return MODELS / algo / f"{env_id.replace('/', '-')}_1" / "record.json"


def _final(record: dict) -> dict:
    final = record["final"]
    successes = int(np.sum(final["successes"]))
    return {
        "seed": record["seed"],
        "successes": successes,
        "episodes": final["episodes"],
        "rate": successes / final["episodes"],
    }
