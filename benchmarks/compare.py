"""The main job: every environment x its policies under one protocol, and yours beside them.

Each policy (the papers' classical laws, a zero-action baseline, the SB3 agents shipped in
benchmarks/models/, and those given with --policy and --agent) plays deterministic episodes
from the same fixed seeds, through SB3's evaluate_policy, on the nominal environment, under
conditions nobody tuned for (another hand-eye pose, other pulley radii, 3x the sensor noise,
one step of latency), and on held-out plants: K episodes with context="test", each seed
drawing its own plant from the task's held-out set (docs/contexts.md; K = 4 with --quick, 20
by default, 100 with --full, or --plants K; the zero action, which never moves, has no such
row). Every row reports the success rate with its Wilson 95 %
interval, the median and p90 time to tolerance and the effort. The jobs are those of
benchmarks/protocol.py; the files, of benchmarks/report.py.

Your policy: --policy NAME=module:callable, where callable(env) returns an object with SB3's
predict(observation, state, episode_start, deterministic) -> (action, state); the module is
imported in every worker, so it must be importable there (on PYTHONPATH or installed). Your
agent: --agent NAME=path.zip, an SB3 zip; its algorithm is read from the zip's data without
unpickling anything; an agent whose zip records an image observation runs on the envs made
with obs_type="pixels" (or "state_pixels") at its image size. Both run on every environment
of the run (--env, or all of the protocol), under the same seeds and conditions as the
built-in policies, in the same table, JSON and plots; an agent whose spaces are not an
environment's is refused before the first job, naming both.

Written to --out (default results/), each final file replaced atomically: compare.md (the
table, also the only thing on stdout, so "compare > table.md" works), compare.json (protocol,
package versions, git commit, and the episodes, each with its info["context"], so that
gym.make(id, context={...}) reset with its seed replays a failure's plant), compare_<env>.png
(success vs time, error traces), with --video videos/<env>_<policy>-episode-0.mp4 (the first
nominal episode, rendered, so slower), and compare_episodes.jsonl, where each job's episodes
are appended as it finishes.
Ctrl-C or SIGTERM stops the run within seconds: the finished jobs are written, marked
incomplete. The local workers die with this process, even if it is killed (SIGKILL).

No run destroys another: an --out that holds a previous run's files (compare.md, compare.json
or compare_episodes.jsonl) is refused unless --resume or --overwrite says what to do with it.
--resume skips every job whose episodes (same environment, policy name, condition and seeds)
are in the log, appends the others' and writes the final files from both; --overwrite replaces
the run, but only once its first job has finished: the new log is written beside the old one
and renamed over it then. Until a job of this run has finished, nothing of the previous run
is changed. A log that cannot be written (a full disk) stops the run with a message naming it.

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
import re
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

import vsenvs
from benchmarks import command_parser, seed_set
from benchmarks.agents import zip_agent
from benchmarks.protocol import POLICIES, make_jobs, protocol_of
from benchmarks.report import (
    LOG,
    VIDEOS,
    EpisodeLog,
    LogWriteError,
    logged_episodes,
    previous_run,
    read_log,
    run_logged,
    write_results,
)
from vsenvs import sb3zip
from vsenvs.catalog import DECLARATIONS
from vsenvs.sb3zip import zip_algorithm as zip_algorithm  # the name tests and users know


def _positive_int(text: str) -> int:
    value = int(text) if re.fullmatch(r"[+-]?\d+", text.strip()) else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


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
    algorithm read from the zip, so that a bad file fails before the first job. An agent of
    pixel observations (the zip records an image) runs on envs made with the ``obs_type`` and
    ``pixel_size`` its observation gives (vsenvs.sb3zip.observation_kwargs)."""
    name, path = _named(text)
    try:
        agent = sb3zip.validate(Path(path))
    except sb3zip.AgentFileError as error:
        raise argparse.ArgumentTypeError(str(error)) from error
    observation = sb3zip.observation_kwargs(agent)
    source = {"agent": (str(Path(path).resolve()), agent.algo)}
    return name, source | ({"env_kwargs": observation} if observation else {})


def _parser() -> argparse.ArgumentParser:
    parser = command_parser("compare", __doc__)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--quick", action="store_true", help="CI smoke: fewer envs, 2 seeds, 4 held-out plants"
    )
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
        "--seeds",
        type=seed_set,
        help="seeds of every run, nominal, conditions and held-out plants: 0-9 or 0,3,5",
    )
    seeds.add_argument(
        "--episodes", type=_positive_int, metavar="N", help="seeds 0..N-1 for every run"
    )
    parser.add_argument(
        "--plants",
        type=_positive_int,
        metavar="K",
        help="held-out plants: seeds 0..K-1 with context='test' (quick 4, default 20, full 100)",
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
    again = parser.add_mutually_exclusive_group()
    again.add_argument(
        "--resume", action="store_true", help="--out holds a run: skip the jobs in its log"
    )
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="--out holds a run: replace it (once a new job has finished)",
    )
    return parser


def _check(
    parser: argparse.ArgumentParser, args: argparse.Namespace
) -> tuple[dict[str, Any], list[str]]:
    """Every check that can fail before the first episode (argparse errors); the protocol and
    the previous run's files in --out."""
    if args.ray is not None and importlib.util.find_spec("ray") is None:
        parser.error('--ray needs Ray, which is not installed: pip install "vsenvs[ray]"')
    if args.video and importlib.util.find_spec("moviepy") is None:
        parser.error('--video needs moviepy, which is not installed: pip install "vsenvs[video]"')
    protocol = protocol_of(
        args.quick, args.full, args.env, args.seeds or args.episodes, args.plants
    )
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
                kwargs = {**DECLARATIONS[env_id].task.nominal, **source.get("env_kwargs", {})}
                env = gym.make(env_id, **kwargs)
                with contextlib.closing(env), contextlib.redirect_stdout(sys.stderr):
                    zip_agent(*source["agent"])(env)  # loaded as its jobs will load it
        except sb3zip.AgentFileError as error:
            parser.error(f"--agent {name}: {error} (run it on its task with --env)")
    try:
        previous = previous_run(args.out)
    except OSError as error:
        parser.error(f"--out {args.out}: cannot write there ({error})")
    if previous and not (args.resume or args.overwrite):
        parser.error(
            f"--out {args.out} holds a previous run ({', '.join(previous)}): --resume finishes "
            "it, --overwrite replaces it once a new job has finished, or choose another folder"
        )
    return protocol, previous


def main(argv: list[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    protocol, previous = _check(parser, args)
    extra = dict(args.policy + args.agent)
    jobs = make_jobs(protocol, extra, args.out / VIDEOS if args.video else None)
    try:
        logged = read_log(args.out / LOG) if args.resume else {}
        log = EpisodeLog(args.out / LOG, resume=args.resume)
    except (ValueError, LogWriteError) as error:
        parser.error(f"--out {args.out}: {error}")
    finished = {n: e for n, job in enumerate(jobs) if (e := logged_episodes(job, logged))}
    todo = [n for n in range(len(jobs)) if n not in finished]
    with log:
        new, failure = run_logged([jobs[n] for n in todo], log, args.workers, args.ray)
    if isinstance(failure, LogWriteError):
        print(log.stopped(failure, len(todo)), file=sys.stderr)
        return 1
    resumed = len(finished)
    finished |= {todo[k]: episodes for k, episodes in new.items()}
    complete = len(finished) == len(jobs)
    if previous and not new and not complete:
        print(f"no job finished: {args.out} holds the previous run, untouched", file=sys.stderr)
        if failure is not None:
            raise failure
        return 130
    run = {
        "complete": complete,
        "jobs": {"finished": len(finished), "total": len(jobs), "resumed": resumed},
        "protocol": protocol,
        "users": extra,
    }
    results = [r for n in sorted(finished) for r in finished[n]]
    for path in write_results(args.out, results, run, failure):
        print(f"wrote {path}")
    if failure is not None:
        raise failure
    return 0 if complete else 130
