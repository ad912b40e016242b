"""``python -m benchmarks robust``: the worst plant of the context box per policy, and its envelope.

For each policy (default: the classical laws and the shipped SB3 agents of every task with
classical laws, the agents trained on one plant and on the ``"train"`` set alike) a search over
the task's context box (docs/contexts.md) looks for the plant on which one seeded episode takes
longest to reach the tolerance (on a tracking task that holds its target, to reach it for
good): SciPy's ``differential_evolution`` over the box normalised to [-1, 1] (``seed`` =
``--seed``, ``polish=False``), its population and generations set so that at most ``--budget``
episodes run; a counter stops the search at the budget in any case, and the search also ends,
as SciPy's does with ``tol=0``, once the whole population scores the same (e.g. every member
fails: nothing is worse). The objective of a context is the time to tolerance (s) of the
episode ``reset(seed=--seed)`` of ``gym.make(id, context=...)`` with the fast sensor the agents
train on; an episode without success (time limit, or terminated without success; on a tracking
task that holds its target, also one off target at its last step, as ``compare`` judges it)
scores the time limit plus 10 % (:data:`FAIL_PENALTY`), the worst value. The first member of
the initial population is the nominal plant, so the worst case found is at least as slow as
the nominal one. Every context is rounded before it is played, so the printed dict replays the
episode exactly.

Beside the worst case, the envelope of the laws with a guarantee, on the worst episode:

* ``PBVSMFPT`` (paper 000, Remark 1, Eq. (34)): ``|y(t)| <= |y0| exp(-eta mu0^2 t)`` with the
  certified ``mu0`` of the bounds the controller is told, so the tolerance is reached by
  ``t* = ln(|y0| / min(tolerance)) / (eta mu0^2)`` (one period later for the sampled loop);
  inside if the episode succeeded by then.
* ``IBVSLyapunovGain`` (paper 002, Prop. 3) and ``CableMFPT`` (paper 001, Thm. 1):
  ``V = |e|^2`` of the true error never increases; the largest step increase of ``V`` is
  reported, inside if it is at most rounding (1e-9 of ``V``, :data:`ROUNDING`).

The theorems are about a fixed target, so on a task whose target keeps moving
(CableRobotTracking, IBVS3DTracking) no law has an envelope. They also assume what the
simulation may break (measurement noise, intrinsics error, saturation, the sampled loop, ball
dynamics): a worst case outside its envelope is reported as
found, with how many of the searched episodes were outside too, and the worst context is
replayed once more (beyond the budget) with its noise features off (``Declaration.noise_off``),
which tells a noise-made violation from one of the other features. Prints one Markdown table
(stdout only the result; progress on stderr) and writes ``robust.md`` and ``robust.json``
under ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks import command_parser, integer_at_least, without
from benchmarks._files import write_text
from benchmarks._provenance import provenance
from benchmarks.worst_case import FAIL_PENALTY, Episode, Search, env_kwargs, search
from vsenvs.catalog import DECLARATIONS

#: Episodes per policy by default (each search also ends when its population scores the same).
DEFAULT_BUDGET = 40
#: IDs the command searches: every ID with classical policies (the goal variants have none).
SEARCHABLE = tuple(d.id for d in DECLARATIONS.values() if d.policies)


# -- policies ----------------------------------------------------------------------------------
def policies_of(env_id: str, names: list[str] | None) -> dict[str, Callable[[gym.Env], Any]]:
    """``env_id``'s policies named in ``names`` (classical laws of the catalog, or shipped SB3
    agents), or all of them: its classical laws, then its shipped agents."""
    laws = {n: spec.build for n, spec in DECLARATIONS[env_id].policies.items()}
    if names is not None and all(n in laws for n in names):
        return {n: laws[n] for n in names}
    from benchmarks.agents import shipped_agents  # SB3 and torch only when asked for

    every = laws | shipped_agents(env_id)
    return every if names is None else {n: every[n] for n in names if n in every}


# -- output ------------------------------------------------------------------------------------
def _time(episode: Episode) -> str:
    if episode.time_to_tolerance is None:
        return f"FAIL ({episode.outcome})"
    return f"{episode.time_to_tolerance:.2f}"


def table(searches: list[Search], seed: int) -> str:
    """Markdown: one row per searched policy."""
    lines = [
        "| env | policy | episodes | nominal (s) | worst (s) | worst context | envelope "
        "(worst episode) | inside | searched episodes outside | worst, noise off (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in searches:
        worst = s.worst
        if worst.envelope is None:
            envelope, inside, outside = "—", "—", "—"
        else:
            envelope = worst.envelope["text"]
            inside = "inside" if worst.envelope["inside"] else "**OUTSIDE**"
            n = sum(not e.envelope["inside"] for e in s.episodes)
            outside = f"{n}/{len(s.episodes)}"
        quiet = _time(s.quiet) if s.quiet else "—"
        if s.quiet and s.quiet.envelope is not None:
            quiet += ", " + ("inside" if s.quiet.envelope["inside"] else "outside")
        context = "{" + ", ".join(f"{k!r}: {v!r}" for k, v in worst.context.items()) + "}"
        lines.append(
            f"| {s.env_id.removeprefix('vsenvs/')} | {s.policy} | {len(s.episodes)} | "
            f"{_time(s.nominal)} | {_time(worst)} | `{context}` | {envelope} | {inside} | "
            f"{outside} | {quiet} |"
        )
    kwargs = sorted({(s.env_id, repr(env_kwargs(s.env_id))) for s in searches})
    lines += [
        "",
        f"Replay a worst case: `env = gym.make(ID, context=CONTEXT, **KWARGS)`, "
        f"`env.reset(seed={seed})`, the policy from `ID`'s catalog entry or its shipped agent "
        "(`benchmarks.agents.shipped_agents`); KWARGS:",
        "",
        *(f"* {env_id}: `{k}`" for env_id, k in kwargs),
    ]
    return "\n".join(lines) + "\n"


def record(
    searches: list[Search], argv: list[str], args: argparse.Namespace, seconds: float
) -> dict[str, Any]:
    """The JSON record: command, provenance, and per search every episode played."""
    return {
        "command": " ".join(["python -m benchmarks robust", *without(argv, ("--out",))]),
        "seed": args.seed,
        "budget": args.budget,
        "fail_penalty": FAIL_PENALTY,
        "seconds": seconds,
        "provenance": provenance(),
        "searches": [
            {
                "env_id": s.env_id,
                "policy": s.policy,
                "env_kwargs": env_kwargs(s.env_id),
                "episodes": len(s.episodes),
                "seconds": s.seconds,
                "worst": asdict(s.worst),
                "nominal": asdict(s.nominal),
                "worst_noise_off": asdict(s.quiet) if s.quiet else None,
                "played": [asdict(e) for e in s.episodes],
            }
            for s in searches
        ],
    }


def main(argv: list[str]) -> int:
    parser = command_parser("robust", __doc__)
    parser.add_argument(
        "--env",
        nargs="+",
        choices=SEARCHABLE,
        default=None,
        metavar="ID",
        help=f"IDs to search (default: {', '.join(SEARCHABLE)})",
    )
    parser.add_argument(
        "--policy",
        nargs="+",
        default=None,
        metavar="NAME",
        help="policies to search, by their catalog or shipped-agent name (default: every "
        "classical law and shipped agent of each ID)",
    )
    parser.add_argument(
        "--budget",
        type=integer_at_least(5),
        default=DEFAULT_BUDGET,
        help=f"episodes per policy, >= 5 (default {DEFAULT_BUDGET})",
    )
    parser.add_argument(
        "--seed", type=integer_at_least(0), default=0, help="search and episode seed"
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    args = parser.parse_args(argv)
    env_ids = args.env or list(SEARCHABLE)
    plan = {env_id: policies_of(env_id, args.policy) for env_id in env_ids}
    if args.policy is not None:
        found = {n for chosen in plan.values() for n in chosen}
        missing = [n for n in args.policy if n not in found]
        if missing:
            known = sorted({n for e in env_ids for n in DECLARATIONS[e].policies})
            parser.error(
                f"argument --policy: {missing} is no policy of {env_ids}; "
                f"the classical laws are {known}"
            )
    clock = time.perf_counter()
    searches = []
    total = args.budget * sum(len(chosen) for chosen in plan.values())
    with (
        tqdm(total=total, desc="episodes", unit="ep") as bar,
        contextlib.redirect_stdout(sys.stderr),
    ):
        for env_id, chosen in plan.items():
            for name, factory in chosen.items():
                bar.set_postfix_str(f"{env_id.removeprefix('vsenvs/')} {name}")
                searches.append(search(env_id, name, factory, args.budget, args.seed, bar))
    seconds = time.perf_counter() - clock
    text = (
        f"## Worst plant per policy (seed {args.seed}, at most {args.budget} episodes each, "
        f"{seconds:.0f} s)\n\n"
    )
    text += table(searches, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "robust.md", text)
    write_text(
        args.out / "robust.json", json.dumps(record(searches, argv, args, seconds), indent=1)
    )
    print(text)
    print(f"wrote {args.out / 'robust.md'} and {args.out / 'robust.json'}")
    return 0
