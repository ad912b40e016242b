"""One evaluation protocol for every policy: SB3's ``evaluate_policy`` with a recording callback.

A :class:`Job` names an environment, its kwargs, a policy and a list of seeds; :func:`run_job`
plays one episode per seed on one environment (reset with each seed) and returns an
:class:`EpisodeResult` per episode. Jobs are plain data, so :func:`iter_jobs` can hand them to
local worker processes or Ray tasks; the policy is built inside the worker, from the factory
table the caller registers, a user's ``module:callable`` or a user's SB3 zip. SB3 models are
loaded once per worker process and reused by its later jobs (their ``predict`` keeps no state).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import importlib.util
import math
import os
import re
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context, resource_tracker
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the environment IDs, also in worker processes)
from benchmarks._ray import ray_map
from vsenvs.catalog import DECLARATIONS, episode_success

PolicyFactory = Callable[[gym.Env], Any]


@dataclass(frozen=True)
class Job:
    """Episodes of one policy on one environment under one condition.

    The policy comes from ``factories[env_id][policy]`` (a ``"module:name"`` table of
    ``factory(env) -> policy``), unless ``factory`` (``"module:callable"``, called with the
    env) or ``agent`` (an SB3 zip's path and algorithm) names it. With ``video`` (a folder),
    the first episode is recorded there as an MP4 (Gymnasium's ``RecordVideo``).
    """

    env_id: str
    policy: str
    seeds: tuple[int, ...]
    condition: str = "nominal"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    wrappers: tuple[str, ...] = ()
    error_key: str | None = None
    factories: str = "benchmarks.protocol:POLICIES"
    factory: str | None = None
    agent: tuple[str, str] | None = None
    video: str | None = None


@dataclass
class EpisodeResult:
    """What one episode measured.

    ``success``: under the task's rule (:func:`vsenvs.catalog.episode_success`): the
    tolerance was reached (``info["is_success"]``), or for a task whose target keeps moving
    (``"held"``) it was still on target at the last step, and the episode did not end in a
    failure (terminated off target: a lost target, a joint limit, leaving the region); so a
    tracking episode, which success never ends, that acquires the target and later loses it
    is a failure. ``time_to_tolerance``: to the first step on target, or where the target
    keeps moving to the step from which it stayed on target (None for a failure).

    Errors are ``info[job.error_key]`` (a scalar the env reports, e.g. the translation error
    in m), or the norm of ``info["error_true"]`` when the job names no key; speeds are norms
    of the normalised action. ``context`` is the episode's ``info["context"]`` (the plant the
    simulation used), so ``gym.make(env_id, **kwargs, context=context)`` reset with ``seed``
    replays it.
    """

    env_id: str
    policy: str
    condition: str
    seed: int
    control_period: float
    success: bool
    steps: int
    time_to_tolerance: float | None
    final_error: float
    effort: float
    path_length: float
    peak_speed: float
    mean_speed: float
    saturation: float
    context: dict[str, float]
    trace: list[float]


class _Recorder:
    """``evaluate_policy`` callback: keeps the per-step quantities of the running episode."""

    def __init__(self, error_key: str | None) -> None:
        self.error_key = error_key
        self.errors: list[float] = []
        self.success: list[bool] = []
        self.actions: list[np.ndarray] = []
        self.clipped: list[bool] = []
        self.context: dict[str, float] = {}
        self.terminated = False  # the last step ended the episode before its time limit

    def __call__(self, local: dict[str, Any], _globals: dict[str, Any]) -> None:
        info = local["info"]
        key = self.error_key
        error = info[key] if key else np.linalg.norm(info["error_true"])
        self.errors.append(float(error))
        self.success.append(bool(info["is_success"]))
        action = np.asarray(local["actions"][local["i"]], dtype=float)
        self.actions.append(action)
        self.clipped.append(bool(np.max(np.abs(action)) >= 1.0 - 1e-6))
        self.context = {name: float(value) for name, value in info["context"].items()}
        self.terminated = bool(local["done"]) and not info.get("TimeLimit.truncated", False)


def _resolve(path: str) -> Any:
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


def make_env(job: Job) -> gym.Env:
    """The job's environment, with its wrappers (``"module:Class"`` names), under a Monitor."""
    kwargs = {**job.env_kwargs, "render_mode": "rgb_array"} if job.video else job.env_kwargs
    env = gym.make(job.env_id, **kwargs)
    for wrapper in job.wrappers:
        env = _resolve(wrapper)(env)
    if job.video:
        name = (
            f"{job.env_id.removeprefix('vsenvs/')}_{re.sub(r'[^A-Za-z0-9.+=-]+', '_', job.policy)}"
        )
        with warnings.catch_warnings():  # the folder is shared by the run's videos
            warnings.filterwarnings("ignore", ".*Overwriting existing videos")
            env = gym.wrappers.RecordVideo(
                env, job.video, episode_trigger=lambda episode: episode == 0, name_prefix=name
            )
    return Monitor(env)


#: This process's SB3 models, by (env id, policy, source): loaded by its first job that needs one.
_MODELS: dict[tuple[Any, ...], BaseAlgorithm] = {}


def make_policy(job: Job, env: gym.Env) -> Any:
    """The job's policy for ``env``; an SB3 model is loaded once per process and then reused."""
    key = (job.env_id, job.policy, job.factories, job.factory, job.agent)
    if key in _MODELS:
        return _MODELS[key]
    if job.agent is not None:
        from benchmarks.agents import zip_agent

        policy = zip_agent(Path(job.agent[0]), job.agent[1])(env)
    elif job.factory is not None:
        policy = _resolve(job.factory)(env)
    else:
        policy = _resolve(job.factories)[job.env_id][job.policy](env)
    if isinstance(policy, BaseAlgorithm):
        _MODELS[key] = policy
    return policy


def run_job(job: Job) -> list[EpisodeResult]:
    """Play one deterministic episode per seed of ``job`` through ``evaluate_policy``.

    What the env, SB3 or the policy print goes to stderr: stdout carries only the results.
    """
    with contextlib.redirect_stdout(sys.stderr):
        env = make_env(job)
        policy = make_policy(job, env)
        period = float(env.unwrapped.control_period)
        vec_env = DummyVecEnv([lambda: env])
        results = []
        for seed in job.seeds:
            recorder = _Recorder(job.error_key)
            vec_env.seed(seed)
            evaluate_policy(policy, vec_env, n_eval_episodes=1, callback=recorder, warn=False)
            results.append(_summarise(job, seed, period, recorder))
        vec_env.close()
    return results


def _summarise(job: Job, seed: int, period: float, rec: _Recorder) -> EpisodeResult:
    actions = np.array(rec.actions)
    speeds = np.linalg.norm(actions, axis=1)
    first = episode_success(DECLARATIONS[job.env_id].task.success, rec.success, rec.terminated)
    errors = np.array(rec.errors)
    return EpisodeResult(
        env_id=job.env_id,
        policy=job.policy,
        condition=job.condition,
        seed=seed,
        control_period=period,
        success=first is not None,
        steps=len(rec.errors),
        time_to_tolerance=None if first is None else (first + 1) * period,
        final_error=float(errors[-1]),
        effort=float(np.sum(speeds**2) * period),
        path_length=float(np.sum(np.abs(np.diff(errors)))),
        peak_speed=float(np.max(np.abs(actions))),
        mean_speed=float(np.mean(speeds)),
        saturation=float(np.mean(rec.clipped)),
        context=rec.context,
        trace=rec.errors,
    )


def iter_jobs(
    jobs: Iterable[Job], workers: int = 1, ray_address: str | None = None
) -> Iterator[tuple[int, list[EpisodeResult]]]:
    """Run ``jobs`` with a progress bar on stderr; yield ``(job index, episodes)`` as each ends.

    ``workers`` local processes (1: in this process), or, with ``ray_address``, one Ray task
    per job on that cluster (``"local"`` starts a local instance). Either way each job is the
    same :func:`run_job` call, so the results do not depend on where it ran. If the caller
    stops early (an exception such as ``KeyboardInterrupt`` while waiting, or closing the
    generator), pending jobs are cancelled and running ones stopped at once.
    """
    jobs = list(jobs)
    with tqdm(total=sum(len(j.seeds) for j in jobs), desc="episodes", unit="ep") as bar:
        if ray_address is not None:
            done = _run_on_ray(jobs, ray_address)
        elif workers <= 1:
            done = ((n, run_job(job)) for n, job in enumerate(jobs))
        else:
            done = _run_on_pool(jobs, workers)
        for n, episodes in done:
            bar.update(len(jobs[n].seeds))
            yield n, episodes


def run_jobs(
    jobs: Iterable[Job], workers: int = 1, ray_address: str | None = None
) -> list[EpisodeResult]:
    """The episodes of every job (:func:`iter_jobs`), in job order and seed order."""
    jobs = list(jobs)
    finished = dict(iter_jobs(jobs, workers, ray_address))
    return [r for n in range(len(jobs)) for r in finished[n]]


#: Linux's prctl option: the signal a process gets when its parent ends.
_PR_SET_PDEATHSIG = 1


def _start_worker(parent: int) -> None:
    """Worker initializer: one torch thread (the workers are the parallelism: a second
    thread per agent only contends with the other workers' cores), and the end of this
    process with ``parent``'s."""
    import torch  # already imported, by stable_baselines3

    torch.set_num_threads(1)
    _die_with_parent(parent)


def _die_with_parent(parent: int) -> None:
    """End this process when ``parent`` ends, even by SIGKILL (which leaves no chance to stop
    the workers): Linux's ``PR_SET_PDEATHSIG``, elsewhere a thread that watches
    ``os.getppid()``."""
    linux = sys.platform.startswith("linux")
    if not (linux and ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL) == 0):
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # it ended before the signal was armed
        os._exit(1)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


@contextlib.contextmanager
def _ctrl_c_deferred() -> Iterator[None]:
    """SIGINT blocked in this thread for the body, then delivered if it came meanwhile.

    Processes and threads started in the body inherit the block and keep it, so Ctrl-C,
    which reaches the whole process group, never reaches them: the caller alone handles it.
    Ignoring SIGINT instead would do that too, but would lose a Ctrl-C that came while the
    workers started. (Starting multiprocessing's resource tracker unblocks SIGINT in its
    caller, so it starts first.) Without POSIX signal masks (Windows), the body just runs.
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    resource_tracker.ensure_running()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _run_on_pool(jobs: list[Job], workers: int) -> Iterator[tuple[int, list[EpisodeResult]]]:
    # "spawn": workers start from a fresh interpreter, whatever this process rendered (GL does
    # not survive fork) and whatever start method the program chose.
    pool = ProcessPoolExecutor(
        workers, mp_context=get_context("spawn"), initializer=_start_worker, initargs=(os.getpid(),)
    )
    pending: dict[Future[list[EpisodeResult]], int] = {}
    try:
        with _ctrl_c_deferred():  # the workers start at the first submits
            pending = {pool.submit(run_job, job): n for n, job in enumerate(jobs)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield pending.pop(future), future.result()
    finally:
        if pending:
            # The executor cancels only jobs that have not started: stop the processes of the
            # running ones (Python 3.14's ProcessPoolExecutor.terminate_workers does this).
            processes = list((pool._processes or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
        pool.shutdown(wait=True)


def _run_on_ray(jobs: list[Job], address: str) -> Iterator[tuple[int, list[EpisodeResult]]]:
    """The jobs as Ray tasks (:func:`benchmarks._ray.ray_map`): the modules of users'
    policies are uploaded with the project's packages; a user's zip is read from its path on
    the worker."""
    users = {job.factory.split(":")[0].split(".")[0] for job in jobs if job.factory}
    return ray_map(run_job, jobs, address, users)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (sound at 0 % and 100 %)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def as_dicts(results: Iterable[EpisodeResult]) -> list[dict[str, Any]]:
    return [asdict(r) for r in results]
