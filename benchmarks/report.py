"""What ``compare`` writes: the episode log, the Markdown table, the JSON payload, the plots.

Every file is replaced atomically (:mod:`benchmarks._files`, as in every benchmark): written
beside it and renamed over it, so a reader (or an interrupted run) never sees half a file.
:class:`EpisodeLog` appends each finished job's episodes to ``compare_episodes.jsonl``
(flushed and fsync'ed); in ``replace`` mode it writes beside the previous run's log and
renames over it only once the first job is logged, so an interrupted re-run leaves the
earlier log whole.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from benchmarks._evaluation import EpisodeResult, Job, as_dicts, iter_jobs, wilson_interval
from benchmarks._files import save_figure, write_text
from benchmarks._provenance import provenance
from vsenvs.catalog import DECLARATIONS

__all__ = [
    "EPISODES",
    "LOG",
    "RUN_FILES",
    "TABLE",
    "VIDEOS",
    "EpisodeLog",
    "LogWriteError",
    "logged_episodes",
    "markdown_table",
    "plot",
    "previous_run",
    "read_log",
    "run_logged",
    "write_results",
]

#: The run's files in the output folder.
LOG, TABLE, EPISODES, VIDEOS = "compare_episodes.jsonl", "compare.md", "compare.json", "videos"
#: The files that mark a folder as holding a previous run.
RUN_FILES = (LOG, TABLE, EPISODES)

#: A logged episode's identity: environment, policy, condition, seed.
EpisodeKey = tuple[str, str, str, int]


class LogWriteError(OSError):
    """The episode log could not be written; says where, and whether the disk is full."""

    def __init__(self, path: Path, error: OSError) -> None:
        reason = "the disk is full: " if error.errno == errno.ENOSPC else ""
        super().__init__(f"{reason}cannot write {path} ({error.strerror or error})")
        self.errno, self.path = error.errno, path


def previous_run(out: Path) -> list[str]:
    """The previous run's files in ``out`` (made if needed); OSError unless a run can write."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=out):
        pass
    for name in RUN_FILES:
        if (out / name).is_dir():
            raise IsADirectoryError(f"{out / name} is a folder")
    return [name for name in RUN_FILES if (out / name).exists()]


def read_log(path: Path) -> dict[EpisodeKey, EpisodeResult]:
    """The episodes of the log at ``path`` by :data:`EpisodeKey` (the last line of a key wins).

    A last line without its newline is a write cut short (a kill, a full disk): ignored. Any
    other line that is not an episode is a ValueError naming the line.
    """
    if not path.exists():
        return {}
    lines = path.read_text().split("\n")[:-1]  # a cut-short last line has no "\n"
    episodes = {}
    for number, line in enumerate(lines, 1):
        try:
            episode = EpisodeResult(**json.loads(line))
        except (TypeError, ValueError) as error:
            raise ValueError(f"{path}:{number} is not an episode of compare: {error}") from error
        episodes[(episode.env_id, episode.policy, episode.condition, episode.seed)] = episode
    return episodes


def logged_episodes(
    job: Job, logged: dict[EpisodeKey, EpisodeResult]
) -> list[EpisodeResult] | None:
    """The episodes of ``job`` (same environment, policy, condition, seeds) in ``logged``, or
    None if any seed is missing."""
    found = [logged.get((job.env_id, job.policy, job.condition, seed)) for seed in job.seeds]
    return None if None in found else found  # type: ignore[return-value]


class EpisodeLog(contextlib.AbstractContextManager):
    """``compare_episodes.jsonl``, opened to append (``resume``) or to replace.

    Replacing writes ``.compare_episodes.jsonl.new`` and renames it over the log once the
    first job is logged (the file stays open: later jobs go on to the renamed file); closed
    before that, the new file is deleted and the previous log is untouched. Writes that fail
    raise :class:`LogWriteError`.
    """

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.replaced = resume  # whether ``path`` is the file being written
        self.jobs = 0  # jobs logged by this run
        self._writing = path if resume else path.with_name(f".{path.name}.new")
        try:
            if resume and path.exists():
                _drop_cut_short_line(path)
            self._file: IO[str] = self._writing.open("a" if resume else "w")
        except OSError as error:
            raise LogWriteError(self._writing, error) from error

    def append(self, episodes: Iterable[EpisodeResult]) -> None:
        """Write one finished job's episodes, on disk when this returns."""
        try:
            self._file.writelines(json.dumps(e) + "\n" for e in as_dicts(episodes))
            self._file.flush()
            os.fsync(self._file.fileno())
            if not self.replaced:
                os.replace(self._writing, self.path)
                self.replaced, self._writing = True, self.path
        except OSError as error:
            raise LogWriteError(self._writing, error) from error
        self.jobs += 1

    def stopped(self, error: LogWriteError, total: int) -> str:
        """What a run stopped by ``error`` says: where, and what the log holds (not more)."""
        if self.replaced and self.jobs:
            held = f"{self.path} holds the episodes of the {self.jobs} jobs logged before"
        elif self.path.exists():
            held = f"no episode of this run was logged; {self.path} is as it was"
        else:
            held = "no episode of this run was logged"
        return (
            f"compare: {error}. The run stopped ({self.jobs} of {total} jobs logged): {held}; "
            "the table, JSON and plots were not written. Free space, then run again "
            "(--resume keeps the jobs logged)."
        )

    def __exit__(self, *exc_info: Any) -> None:
        with contextlib.suppress(OSError):  # a full disk fails the close too: reported already
            self._file.close()
        if not self.replaced:
            self._writing.unlink(missing_ok=True)


def _drop_cut_short_line(path: Path) -> None:
    """Truncate ``path`` after its last newline (a line cut short is no episode)."""
    with path.open("rb+") as file:
        data = file.read()
        if data and not data.endswith(b"\n"):
            file.truncate(data.rfind(b"\n") + 1)


class _Interrupts:
    """SIGINT and SIGTERM as ``KeyboardInterrupt``, held back while a finished job is logged
    and counted (:meth:`held`): an interrupt between the two would leave a job in the log and
    not in the final files. Python runs signal handlers in the main thread between bytecodes,
    so the flag needs no lock."""

    def __init__(self) -> None:
        self._holding = False
        self._pending: str | None = None

    def __call__(self, signum: int, _frame: Any) -> None:
        name = signal.Signals(signum).name
        if self._holding:
            self._pending = name
        else:
            raise KeyboardInterrupt(name)

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """The body runs whole; an interrupt that came during it is raised after it."""
        self._holding = True
        try:
            yield
        finally:
            self._holding = False
        if self._pending is not None:
            raise KeyboardInterrupt(self._pending)


def run_logged(
    jobs: list[Job], log: EpisodeLog, workers: int, ray_address: str | None
) -> tuple[dict[int, list[EpisodeResult]], Exception | None]:
    """Run ``jobs`` (:func:`iter_jobs`), appending each finished job's episodes to ``log``.

    Ctrl-C or SIGTERM stops the run (pending jobs cancelled, running ones stopped), but never
    between logging a job and counting it; a failing job or log write stops it too and is
    returned. Returns the logged episodes by job index.
    """
    finished: dict[int, list[EpisodeResult]] = {}
    failure = None
    interrupts = _Interrupts()
    previous = {s: signal.signal(s, interrupts) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with contextlib.closing(iter_jobs(jobs, workers, ray_address)) as done:
            for n, episodes in done:
                with interrupts.held():
                    log.append(episodes)
                    finished[n] = episodes
    except KeyboardInterrupt:
        pass
    except Exception as error:  # a job or the log failed: what finished is still written
        failure = error
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    return finished, failure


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
    held = ", ".join(
        d.id.removeprefix("vsenvs/") for d in DECLARATIONS.values() if d.success == "held"
    )
    legend = (
        "\nHeld-out plants: one episode per seed, each on its own plant drawn from "
        'the task\'s held-out set (context="test", docs/contexts.md; the plant is each '
        "episode's context in the JSON); the other rows are fixed plants. "
        "Success (Wilson 95 % interval): the tolerance was reached, and for a target that "
        f"keeps moving ({held}) still held at the last step, in an "
        "episode that did not end in a failure; time to tolerance: the first step on target "
        "(for a target that keeps moving, the step from which it stayed on target), over the "
        "successful episodes. Final error: the env's "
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
        path = out / f"compare_{env_id.removeprefix('vsenvs/')}.png"
        save_figure(fig, path, dpi=100)
        paths.append(path)
    return paths


def write_results(
    out: Path, results: list[EpisodeResult], run: dict[str, Any], failure: Exception | None
) -> list[Path]:
    """compare.md (the table, below a note if the run is incomplete; also printed),
    compare.json (``run``'s fields, provenance, episodes) and the plots, each replaced
    atomically; returns the paths written, the videos and the log included."""
    jobs = run["jobs"]
    note = (
        ""
        if run["complete"]
        else f"**Incomplete run** ({'a job failed' if failure else 'interrupted'}): "
        f"{jobs['finished']} of {jobs['total']} jobs finished; their episodes are in {LOG}.\n\n"
    )
    table = note + markdown_table(results)
    print(table)
    paths = [out / TABLE, out / EPISODES]
    write_text(paths[0], table)
    payload = run | {"provenance": provenance(), "episodes": as_dicts(results)}
    write_text(paths[1], json.dumps(payload, indent=1))
    videos = sorted((out / VIDEOS).glob("*.mp4"))
    return paths + plot(results, out) + videos + ([out / LOG] if (out / LOG).exists() else [])
