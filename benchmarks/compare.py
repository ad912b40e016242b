"""The main job: every environment x its policies under one protocol, and yours beside them.

Each policy (the papers' classical laws, a zero-action baseline, the SB3 agents shipped in
benchmarks/models/, and those given with --policy and --agent) plays deterministic episodes
from the same fixed seeds, through SB3's evaluate_policy, on the nominal environment and under
conditions nobody tuned for (another hand-eye pose, other pulley radii, 3x the sensor noise,
one step of latency).

Your policy: --policy NAME=module:callable, where callable(env) returns an object with SB3's
predict(observation, state, episode_start, deterministic) -> (action, state); the module is
imported in every worker, so it must be importable there (on PYTHONPATH or installed). Your
agent: --agent NAME=path.zip, an SB3 zip; its algorithm is read from the zip's data without
unpickling anything. Both run on every environment of the run (--env, or all of the
protocol), under the same seeds and conditions as the built-in policies, in the same table,
JSON and plots.

Written to --out (default results/), each final file replaced atomically: compare.md (the
table, also the only thing on stdout, so "compare > table.md" works), compare.json (episodes,
protocol, package versions, git commit), compare_<env>.png (success vs time, error traces),
with --video videos/<env>_<policy>-episode-0.mp4 (the first nominal episode, rendered, so
slower), and compare_episodes.jsonl, where each job's episodes are appended as it finishes.
Ctrl-C or SIGTERM stops the run within seconds: the finished jobs are written, marked
incomplete.

--ray ADDRESS runs the jobs as Ray tasks (pip install "vsenvs[ray]"). Use only a cluster you
trust: the results come back as pickles, which run code when loaded. Uploaded are the packages
vsenvs, controllers and benchmarks (with the shipped agents) and your policies' modules; an
--agent zip is read from its path on the cluster's nodes.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import os
import re
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import vsenvs
from benchmarks import command_parser
from benchmarks._evaluation import (
    EpisodeResult,
    Job,
    as_dicts,
    iter_jobs,
    wilson_interval,
)
from benchmarks._provenance import provenance
from benchmarks.agents import shipped_agents, zip_agent
from controllers import Policy
from vsenvs import sb3zip
from vsenvs.catalog import DECLARATIONS
from vsenvs.sb3zip import zip_algorithm as zip_algorithm  # the name tests and users know


class ZeroAction(Policy):
    """The do-nothing baseline: zero velocity at every step (shows what the task demands)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(np.ones(env.action_space.shape), _single_shape(env.observation_space))

    def command(self, observation: Any, memory: Any) -> tuple[np.ndarray, Any]:
        return np.zeros_like(self.action_scale), memory


def _single_shape(space: gym.Space) -> tuple[int, ...] | dict[str, tuple[int, ...]]:
    if isinstance(space, gym.spaces.Dict):
        return {k: s.shape for k, s in space.spaces.items()}
    return space.shape


#: env id -> policy name -> factory(env) -> an object with SB3's ``predict``: the classical
#: laws of its declaration (vsenvs/catalog.py), the zero action and the shipped agents. Goal
#: variants run on their task's terms and appear only when agents are shipped for them.
POLICIES: dict[str, dict[str, Callable[[gym.Env], Any]]] = {
    d.id: {**{n: p.build for n, p in d.policies.items()}, "zero action": ZeroAction}
    | shipped_agents(d.id)
    for d in DECLARATIONS.values()
    if d.kind != "goal"
} | {
    d.id: agents
    for d in DECLARATIONS.values()
    if d.kind == "goal"
    if (agents := shipped_agents(d.id))
}

#: The protocols: seeds of the nominal runs and of each robustness condition, environments.
PROTOCOLS = {
    "quick": {
        "nominal": (0, 1),
        "condition": (0,),
        "envs": tuple(env_id for env_id in POLICIES if DECLARATIONS[env_id].quick),
    },
    "default": {"nominal": tuple(range(5)), "condition": (0, 1), "envs": tuple(POLICIES)},
    "full": {"nominal": tuple(range(20)), "condition": tuple(range(10)), "envs": tuple(POLICIES)},
}


def make_jobs(
    protocol: dict[str, Any],
    extra: dict[str, dict[str, Any]] | None = None,
    video: Path | None = None,
) -> list[Job]:
    """One job per environment x policy x condition, on the protocol's seeds.

    ``extra``: users' policies, name -> the :class:`Job` fields that build them (``factory``
    or ``agent``), run on every environment of the protocol. With ``video`` (a folder), each
    nominal job records its first episode there.
    """
    jobs = []
    recorded = {"video": str(video)} if video else {}
    for env_id in protocol["envs"]:
        task = DECLARATIONS[env_id].task
        key, nominal = task.error_key, dict(task.nominal)
        for policy, source in ({name: {} for name in POLICIES[env_id]} | (extra or {})).items():
            seeds = protocol["nominal"]
            jobs.append(
                Job(env_id, policy, seeds, env_kwargs=nominal, error_key=key, **source, **recorded)
            )
            for name, condition in task.conditions.items():
                seeds, kwargs = protocol["condition"], {**nominal, **condition.kwargs}
                jobs.append(
                    Job(env_id, policy, seeds, name, kwargs, condition.wrappers, key, **source)
                )
    return jobs


def markdown_table(results: list[EpisodeResult]) -> str:
    """One row per environment x policy x condition (medians over the episodes)."""
    header = (
        "| environment | policy | condition | success (95 % CI) | time to tol. median / p90 (s) "
        "| final error (m) | effort | path | peak \\|a\\|∞ | mean ‖a‖ | saturated |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    rows = []
    for key, group in _groups(results).items():
        env_id, policy, condition = key
        n, k = len(group), sum(r.success for r in group)
        lo, hi = wilson_interval(k, n)
        times = [r.time_to_tolerance for r in group if r.time_to_tolerance is not None]
        t = f"{np.median(times):.2f} / {np.percentile(times, 90):.2f}" if times else "—"
        med = {f: float(np.median([getattr(r, f) for r in group])) for f in _MEDIANS}
        rows.append(
            f"| {env_id.removeprefix('vsenvs/')} | {policy} | {condition} | {k}/{n} "
            f"({lo:.0%}–{hi:.0%}) | {t} | {med['final_error']:.3g} | {med['effort']:.3g} "
            f"| {med['path_length']:.3g} | {med['peak_speed']:.2f} | {med['mean_speed']:.2f} "
            f"| {med['saturation']:.0%} |"
        )
    legend = (
        "\nSuccess: the tolerance was reached (Wilson 95 % interval). Final error: the env's "
        "translation error (PBVS), e_M (IBVS) or ‖e‖ (cable), in m, or the largest corner error "
        "in px (IBVS2DArm), at the last step. Effort: "
        "Σ‖a‖²·T over the episode, a the normalised action; path: Σ|Δ error| (m); "
        "saturated: fraction of steps with a component at ±1. Medians over episodes.\n"
    )
    return header + "\n".join(rows) + "\n" + legend


_MEDIANS = ("final_error", "effort", "path_length", "peak_speed", "mean_speed", "saturation")


def _groups(results: list[EpisodeResult]) -> dict[tuple[str, str, str], list[EpisodeResult]]:
    groups: dict[tuple[str, str, str], list[EpisodeResult]] = {}
    for r in results:
        groups.setdefault((r.env_id, r.policy, r.condition), []).append(r)
    return groups


def plot(results: list[EpisodeResult], out: Path) -> list[Path]:
    """Per task: success-vs-time curves and one episode's error trace per policy (the agents
    of a goal variant on their task's plot)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    nominal = [r for r in results if r.condition == "nominal"]
    task_of = {r.env_id: DECLARATIONS[r.env_id].task.id for r in nominal}
    for env_id in dict.fromkeys(task_of.values()):
        fig, (ax_s, ax_e) = plt.subplots(1, 2, figsize=(11, 4))
        runs = [r for r in nominal if task_of[r.env_id] == env_id]
        for (_, policy, _), group in _groups(runs).items():
            times = sorted(r.time_to_tolerance for r in group if r.time_to_tolerance is not None)
            period = group[0].control_period
            horizon = max(len(r.trace) for r in group) * period
            ts = np.geomspace(period, horizon, 200)
            ax_s.plot(
                ts, [np.searchsorted(times, t, side="right") / len(group) for t in ts], label=policy
            )
            first = group[0]
            ax_e.semilogy(np.arange(1, len(first.trace) + 1) * period, first.trace, label=policy)
        ax_s.set(
            xscale="log",
            xlabel="time (s)",
            ylabel="fraction at tolerance",
            ylim=(-0.02, 1.02),
            title=f"{env_id}: success vs time",
        )
        ax_e.set(xlabel="time (s)", ylabel="true error (m)", title=f"seed {nominal[0].seed}: error")
        ax_s.legend(fontsize=8)
        ax_e.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"compare_{env_id.removeprefix('vsenvs/')}.png"
        with _atomic(path) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
        plt.close(fig)
        paths.append(path)
    return paths


#: The run's files in the output folder.
LOG, TABLE, EPISODES, VIDEOS = "compare_episodes.jsonl", "compare.md", "compare.json", "videos"


def _positive_int(text: str) -> int:
    value = int(text) if re.fullmatch(r"[+-]?\d+", text.strip()) else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _seeds(text: str) -> tuple[int, ...]:
    """``0-9`` (inclusive) or ``0,3,5``: distinct seeds >= 0."""
    try:
        if re.fullmatch(r"\d+-\d+", text):
            first, last = map(int, text.split("-"))
            seeds = tuple(range(first, last + 1))
        else:
            seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        seeds = ()
    if not seeds or min(seeds) < 0 or len(set(seeds)) < len(seeds):
        raise argparse.ArgumentTypeError(
            f"expected FIRST-LAST or S1,S2,... (distinct, >= 0): {text!r}"
        )
    return seeds


def _named(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value or "|" in name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (no '|' in NAME), got {text!r}")
    return name.strip(), value


def _user_policy(text: str) -> tuple[str, dict[str, Any]]:
    """``NAME=module:callable``, imported here so that a typo fails before the first episode."""
    name, target = _named(text)
    module, sep, attr = target.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=module:callable, got {text!r}")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as error:
        raise argparse.ArgumentTypeError(f"cannot import {target}: {error}") from error
    if not callable(factory):
        raise argparse.ArgumentTypeError(f"{target} is not callable")
    return name, {"factory": target}


def _user_agent(text: str) -> tuple[str, dict[str, Any]]:
    """``NAME=path.zip``: an SB3 zip, validated in full here (vsenvs.sb3zip.validate), its
    algorithm read from the zip, so that a bad file fails before the first job."""
    name, path = _named(text)
    try:
        algo = sb3zip.validate(Path(path)).algo
    except sb3zip.AgentFileError as error:
        raise argparse.ArgumentTypeError(str(error)) from error
    return name, {"agent": (str(Path(path).resolve()), algo)}


def _parser() -> argparse.ArgumentParser:
    parser = command_parser("compare", __doc__)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="CI smoke: fewer envs, 2 seeds")
    mode.add_argument("--full", action="store_true", help="paper-size protocol")
    parser.add_argument(
        "--env",
        action="append",
        choices=tuple(POLICIES),
        metavar="ID",
        help=f"run only this environment (repeatable); one of: {', '.join(POLICIES)}",
    )
    parser.add_argument(
        "--policy",
        action="append",
        type=_user_policy,
        default=[],
        metavar="NAME=module:callable",
        help="add your policy: callable(env) -> object with SB3's predict (repeatable)",
    )
    parser.add_argument(
        "--agent",
        action="append",
        type=_user_agent,
        default=[],
        metavar="NAME=path.zip",
        help="add your SB3 agent (repeatable)",
    )
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument(
        "--seeds", type=_seeds, help="seeds of every run, nominal and conditions: 0-9 or 0,3,5"
    )
    seeds.add_argument(
        "--episodes", type=_positive_int, metavar="N", help="seeds 0..N-1 for every run"
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive_int,
        default=2,
        metavar="N",
        help="local worker processes (default 2)",
    )
    where.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run the jobs as Ray tasks on this (trusted) cluster: 'auto', "
        "'ray://host:10001', or 'local' to start one here",
    )
    parser.add_argument(
        "--video", action="store_true", help="record the first nominal episode of each policy"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), metavar="DIR", help="output folder"
    )
    return parser


def protocol_of(args: argparse.Namespace) -> dict[str, Any]:
    """The protocol the arguments select, with their environments and seeds."""
    protocol = dict(PROTOCOLS["quick" if args.quick else "full" if args.full else "default"])
    if args.env:
        protocol["envs"] = tuple(dict.fromkeys(args.env))
    seeds = args.seeds or (tuple(range(args.episodes)) if args.episodes else None)
    if seeds:
        protocol |= {"nominal": seeds, "condition": seeds}
    return protocol


def _check_output(out: Path) -> None:
    """Raise OSError unless ``out`` is a folder (made if needed) where the run can write."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=out):
        pass
    for name in (LOG, TABLE, EPISODES):
        if (out / name).is_dir():
            raise IsADirectoryError(f"{out / name} is a folder")


@contextlib.contextmanager
def _atomic(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed to it once written: no half-written file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def run_logged(
    jobs: list[Job], log: Path, workers: int, ray_address: str | None
) -> tuple[dict[int, list[EpisodeResult]], Exception | None]:
    """Run ``jobs``, appending each finished job's episodes to the JSON-lines file ``log``.

    Ctrl-C or SIGTERM stops the run (pending jobs cancelled, running ones stopped); a failing
    job stops it too and is returned. Returns the finished jobs' episodes by job index.
    """
    finished: dict[int, list[EpisodeResult]] = {}
    failure = None
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with (
            log.open("w") as file,
            contextlib.closing(iter_jobs(jobs, workers, ray_address)) as done,
        ):
            for n, episodes in done:
                finished[n] = episodes
                file.writelines(json.dumps(e) + "\n" for e in as_dicts(episodes))
                file.flush()
                os.fsync(file.fileno())
    except KeyboardInterrupt:
        pass
    except Exception as error:  # a job failed: what finished is still written
        failure = error
    finally:
        signal.signal(signal.SIGTERM, previous)
    return finished, failure


def write_results(
    out: Path, payload: dict[str, Any], results: list[EpisodeResult], note: str
) -> list[Path]:
    """compare.md (``note`` above the table, also printed), compare.json and the plots,
    each replaced atomically; returns the paths written, videos included."""
    table = note + markdown_table(results)
    print(table)
    paths = [out / TABLE, out / EPISODES]
    with _atomic(paths[0]) as tmp:
        tmp.write_text(table)
    with _atomic(paths[1]) as tmp:
        tmp.write_text(json.dumps(payload | {"episodes": as_dicts(results)}, indent=1))
    return paths + plot(results, out) + sorted((out / VIDEOS).glob("*.mp4"))


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """Every check that can fail before the first episode (argparse errors); the protocol."""
    if args.ray is not None and importlib.util.find_spec("ray") is None:
        parser.error('--ray needs Ray, which is not installed: pip install "vsenvs[ray]"')
    if args.video and importlib.util.find_spec("moviepy") is None:
        parser.error('--video needs moviepy, which is not installed: pip install "vsenvs[video]"')
    protocol = protocol_of(args)
    missing = set(protocol["envs"]) - set(vsenvs.ENV_IDS)
    if missing:
        parser.error(f"environments not registered: {sorted(missing)}")
    names = [name for name, _ in args.policy + args.agent]
    taken = {n for n in names if names.count(n) > 1}
    taken |= {n for n in names for env_id in protocol["envs"] if n in POLICIES[env_id]}
    if taken:
        parser.error(f"policy names given twice or already taken: {sorted(taken)}")
    for name, source in args.agent:  # the file was validated by _user_agent; now on each task
        try:
            for env_id in protocol["envs"]:
                env = gym.make(env_id, **DECLARATIONS[env_id].task.nominal)
                with contextlib.closing(env), contextlib.redirect_stdout(sys.stderr):
                    zip_agent(*source["agent"])(env)  # loaded as its jobs will load it
        except sb3zip.AgentFileError as error:
            parser.error(f"--agent {name}: {error} (run it on its task with --env)")
    try:
        _check_output(args.out)
    except OSError as error:
        parser.error(f"--out {args.out}: cannot write there ({error})")
    return protocol


def main(argv: list[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    protocol = _check(parser, args)
    extra = dict(args.policy + args.agent)
    jobs = make_jobs(protocol, extra, args.out / VIDEOS if args.video else None)
    finished, failure = run_logged(jobs, args.out / LOG, args.workers, args.ray)
    complete = len(finished) == len(jobs)
    note = (
        ""
        if complete
        else f"**Incomplete run** ({'a job failed' if failure else 'interrupted'}): "
        f"{len(finished)} of {len(jobs)} jobs finished; their episodes are in {LOG}.\n\n"
    )
    payload = {
        "complete": complete,
        "jobs": {"finished": len(finished), "total": len(jobs)},
        "provenance": provenance(),
        "protocol": protocol,
        "users": extra,
    }
    results = [r for n in sorted(finished) for r in finished[n]]
    for path in [*write_results(args.out, payload, results, note), args.out / LOG]:
        print(f"wrote {path}")
    if failure is not None:
        raise failure
    return 0 if complete else 130
