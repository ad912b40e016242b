"""``compare`` loses nothing: writable output checked first, episodes logged as jobs finish,
final files replaced atomically, interrupted runs written and marked incomplete, an earlier
run's files kept until --resume or --overwrite says otherwise, workers that die with it, and a
full disk that stops it with a message naming the log."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from benchmarks import _evaluation, compare, report
from benchmarks._evaluation import EpisodeResult
from benchmarks._files import atomic_write
from benchmarks.protocol import make_jobs, protocol_of
from benchmarks.report import LOG

ROOT = Path(__file__).resolve().parent.parent
CABLE = "vsenvs/CableRobot-v1"


def _episode(policy: str, condition: str = "nominal", seed: int = 0) -> EpisodeResult:
    return EpisodeResult(
        env_id=CABLE,
        policy=policy,
        condition=condition,
        seed=seed,
        control_period=0.1,
        success=True,
        steps=3,
        time_to_tolerance=0.3,
        final_error=0.01,
        effort=1.0,
        path_length=0.1,
        peak_speed=0.5,
        mean_speed=0.4,
        saturation=0.0,
        context={"pulley_radius_A": 0.01},
        trace=[0.2, 0.1, 0.01],
    )


def test_unwritable_output_is_an_argparse_error_before_any_episode(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "compare.json").mkdir()
    for out in (blocker / "results", blocker, tmp_path / "out"):
        with pytest.raises(SystemExit) as exit_:
            compare.main(["--env", CABLE, "--out", str(out)])
        assert exit_.value.code == 2
        assert f"--out {out}: cannot write there" in capsys.readouterr().err
    assert not (tmp_path / "out" / LOG).exists()


def test_episodes_are_logged_as_jobs_finish_and_an_interrupted_run_is_marked(
    tmp_path, monkeypatch, capsys
):
    seen_in_log = []

    def jobs_then_interrupt(jobs, workers, ray_address):
        yield 1, [_episode(jobs[1].policy, jobs[1].condition)]
        # The first finished job is on disk before the next one ends.
        seen_in_log.append((tmp_path / LOG).read_text().splitlines())
        yield 0, [_episode(jobs[0].policy, jobs[0].condition, s) for s in jobs[0].seeds]
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "iter_jobs", jobs_then_interrupt)
    monkeypatch.setattr(report, "plot", lambda results, out: [])  # plots: the quick test
    code = compare.main(["--env", CABLE, "--seeds", "0,1", "--out", str(tmp_path)])
    assert code == 130
    first = [json.loads(line) for line in seen_in_log[0]]
    assert [(e["policy"], e["condition"]) for e in first] == [("CableMFPT", "radii 8/10/12 mm")]
    logged = [json.loads(line) for line in (tmp_path / LOG).read_text().splitlines()]
    assert len(logged) == 3
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is False
    total = len(make_jobs(payload["protocol"]))
    assert payload["jobs"] == {"finished": 2, "total": total, "resumed": 0}
    # Results are in job order: the nominal job first.
    assert [e["condition"] for e in payload["episodes"]] == ["nominal"] * 2 + ["radii 8/10/12 mm"]
    table = (tmp_path / "compare.md").read_text()
    assert table.startswith("**Incomplete run** (interrupted): 2 of")
    out = capsys.readouterr().out
    assert out.startswith("**Incomplete run**") and f"wrote {tmp_path / LOG}" in out
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_while_a_job_is_logged_waits_until_it_is_counted(
    tmp_path, monkeypatch, signum
):
    """The interrupt lands inside the log's append: the job is then both logged and among the
    finished ones (the final files), and the next job never starts."""

    class InterruptedLog(report.EpisodeLog):
        def append(self, episodes):
            os.kill(os.getpid(), signum)  # handled before append returns
            super().append(episodes)

    def two_jobs(jobs, workers, ray_address):
        yield 0, [_episode("a")]
        yield 1, [_episode("b")]

    monkeypatch.setattr(report, "iter_jobs", two_jobs)
    previous = signal.getsignal(signum)
    with InterruptedLog(tmp_path / LOG, resume=True) as log:
        finished, failure = report.run_logged([], log, 1, None)
    assert failure is None and list(finished) == [0]
    logged = [json.loads(line) for line in (tmp_path / LOG).read_text().splitlines()]
    assert [e["policy"] for e in logged] == ["a"]
    assert signal.getsignal(signum) == previous


def test_a_failing_job_keeps_the_finished_ones_and_is_reported(tmp_path, monkeypatch):
    def one_then_fail(jobs, workers, ray_address):
        yield 0, [_episode(jobs[0].policy)]
        raise RuntimeError("policy exploded")

    monkeypatch.setattr(report, "iter_jobs", one_then_fail)
    monkeypatch.setattr(report, "plot", lambda results, out: [])
    with pytest.raises(RuntimeError, match="policy exploded"):
        compare.main(["--env", CABLE, "--seeds", "0", "--out", str(tmp_path)])
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is False and len(payload["episodes"]) == 1
    assert "(a job failed)" in (tmp_path / "compare.md").read_text()


def test_final_files_are_replaced_atomically(tmp_path):
    target = tmp_path / "compare.md"
    target.write_text("previous run")
    with pytest.raises(OSError), atomic_write(target) as tmp:
        tmp.write_text("half a tab")
        raise OSError("disk full")
    assert target.read_text() == "previous run"
    with atomic_write(target) as tmp:
        assert tmp.parent == target.parent and tmp != target
        tmp.write_text("new run")
        assert target.read_text() == "previous run"
    assert target.read_text() == "new run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare.md"]


def _interruptible() -> None:
    """In the child: SIGINT at its default, as a terminal gives it. A shell starts background
    jobs with SIGINT ignored, and Python keeps an inherited SIG_IGN, so a suite run as
    ``bash .ci/run &`` would otherwise send Ctrl-C to a run that cannot hear it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_ctrl_c_stops_a_run_and_writes_what_finished(tmp_path):
    command = [sys.executable, "-m", "benchmarks", "compare", "--env", "vsenvs/PBVSArm-v1"]
    run = subprocess.Popen(
        [*command, "--workers", "2", "--out", str(tmp_path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_interruptible,
    )
    deadline = time.monotonic() + 60
    while not (tmp_path / LOG).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)  # jobs running in both workers
    os.killpg(run.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    out, err = run.communicate(timeout=60)  # a run that ignores Ctrl-C fails here
    assert run.returncode == 130, err
    assert "Traceback" not in err
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is False
    assert payload["jobs"]["finished"] < payload["jobs"]["total"]
    logged = (tmp_path / LOG).read_text().splitlines()
    assert len(logged) == len(payload["episodes"])
    assert out.startswith("**Incomplete run** (interrupted)")


def _fake_run(tmp_path: Path, monkeypatch, jobs_done: int | None = None) -> list[str]:
    """Run compare on the cable env with episodes made up in place of the jobs: all of them, or
    ``jobs_done`` then an interrupt; returns the policies and conditions of the jobs it got."""
    given = []

    def made_up(jobs, workers, ray_address):
        given.extend(f"{job.policy}/{job.condition}" for job in jobs)
        for n, job in enumerate(jobs[:jobs_done]):
            yield n, [_episode(job.policy, job.condition, seed) for seed in job.seeds]
        if jobs_done is not None:
            raise KeyboardInterrupt

    monkeypatch.setattr(report, "iter_jobs", made_up)
    monkeypatch.setattr(report, "plot", lambda results, out: [])
    return given


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_an_occupied_out_is_refused_and_an_overwrite_stopped_early_changes_nothing(
    tmp_path, monkeypatch, capsys
):
    argv = ["--env", CABLE, "--seeds", "0", "--out", str(tmp_path)]
    _fake_run(tmp_path, monkeypatch)
    assert compare.main(argv) == 0
    before = _files(tmp_path)
    assert set(before) == {LOG, "compare.md", "compare.json"}
    with pytest.raises(SystemExit) as exit_:
        compare.main(argv)
    assert exit_.value.code == 2
    assert "holds a previous run" in capsys.readouterr().err
    _fake_run(tmp_path, monkeypatch, jobs_done=0)  # interrupted before a job finished
    assert compare.main([*argv, "--overwrite"]) == 130
    assert "untouched" in capsys.readouterr().err
    assert _files(tmp_path) == before
    _fake_run(tmp_path, monkeypatch, jobs_done=1)  # one job finished: now it is replaced
    assert compare.main([*argv, "--overwrite"]) == 130
    assert len((tmp_path / LOG).read_text().splitlines()) == 1
    assert json.loads((tmp_path / "compare.json").read_text())["jobs"]["finished"] == 1
    assert set(_files(tmp_path)) == set(before)


def test_resume_skips_the_jobs_in_the_log_and_appends_the_others(tmp_path, monkeypatch):
    argv = ["--env", CABLE, "--seeds", "0,1", "--out", str(tmp_path)]
    first = _fake_run(tmp_path, monkeypatch, jobs_done=2)
    assert compare.main(argv) == 130
    with (tmp_path / LOG).open("a") as log:
        log.write('{"env_id": "cut short')  # a kill in the middle of a write
    logged = (tmp_path / LOG).read_text().splitlines()[:-1]
    second = _fake_run(tmp_path, monkeypatch)
    assert compare.main([*argv, "--resume"]) == 0
    assert second == first[2:]
    lines = (tmp_path / LOG).read_text().splitlines()
    assert lines[: len(logged)] == logged and all(json.loads(line) for line in lines)
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is True and payload["jobs"]["resumed"] == 2
    assert len(payload["episodes"]) == len(lines)
    # Other seeds are other jobs: nothing of the log is theirs.
    third = _fake_run(tmp_path, monkeypatch)
    assert compare.main(["--env", CABLE, "--seeds", "2", "--out", str(tmp_path), "--resume"]) == 0
    assert third == first


def test_a_full_disk_stops_the_run_with_a_message_naming_the_log(tmp_path, monkeypatch, capsys):
    (tmp_path / f".{LOG}.new").symlink_to("/dev/full")  # where a new run writes its log
    _fake_run(tmp_path, monkeypatch)
    assert compare.main(["--env", CABLE, "--seeds", "0", "--out", str(tmp_path)]) == 1
    message = capsys.readouterr().err
    assert "the disk is full" in message and str(tmp_path / f".{LOG}.new") in message
    assert "no episode of this run was logged" in message and "not written" in message
    assert "their episodes are in" not in message
    assert not (tmp_path / LOG).exists() and not (tmp_path / "compare.json").exists()


def test_a_full_disk_after_some_jobs_says_what_the_log_holds(tmp_path, monkeypatch, capsys):
    real_fsync, calls = os.fsync, []

    def fsync_fills_the_disk(fd):
        calls.append(fd)
        if len(calls) > 1:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    monkeypatch.setattr(report.os, "fsync", fsync_fills_the_disk)
    _fake_run(tmp_path, monkeypatch)
    assert compare.main(["--env", CABLE, "--seeds", "0", "--out", str(tmp_path)]) == 1
    message = capsys.readouterr().err
    assert f"the disk is full: cannot write {tmp_path / LOG}" in message
    assert "holds the episodes of the 1 jobs logged before" in message
    assert not (tmp_path / "compare.json").exists()


def _children(pid: int) -> list[int]:
    """The live (not zombie) processes whose parent is ``pid``."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start(tmp_path: Path, *flags: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "benchmarks", "compare", "--env", CABLE, "--seeds", "0"]
    return subprocess.Popen(
        [*command, "--workers", "2", "--out", str(tmp_path), *flags],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_interruptible,
    )


def _is_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _wait_for_workers(run: subprocess.Popen, n: int = 2) -> list[int]:
    """The children of ``run`` (its ``n`` workers, multiprocessing's resource tracker) once
    its workers have started."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and run.poll() is None:
        children = _children(run.pid)
        if sum(map(_is_worker, children)) >= n:
            return children
        time.sleep(0.1)
    ended = run.poll() is not None
    raise AssertionError(f"no {n} workers started: {run.stderr.read() if ended else ''}")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_the_workers_die_with_a_killed_compare(tmp_path):
    run = _start(tmp_path)
    children = _wait_for_workers(run)
    run.kill()  # SIGKILL: no handler of compare runs
    run.wait(timeout=30)
    deadline = time.monotonic() + 30
    while any(map(_alive, children)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in children if _alive(pid)]


def test_a_ctrl_c_as_the_workers_start_stops_the_run_and_never_reaches_them(monkeypatch):
    """Ctrl-C sent right after each worker starts (the moment CI once caught, when the run
    then went on to the end): it stops the run, and the workers, which Ctrl-C to the
    process group also reaches, have it blocked (read from /proc, where there is one)."""
    masks = []

    class CtrlCAtStart(_evaluation.ProcessPoolExecutor):
        def submit(self, *args, **kwargs):
            future = super().submit(*args, **kwargs)
            for process in (self._processes or {}).values():
                status = Path(f"/proc/{process.pid}/status")
                if status.exists():
                    masks.append(int(status.read_text().split("SigBlk:")[1].split()[0], 16))
            os.kill(os.getpid(), signal.SIGINT)
            return future

    monkeypatch.setattr(_evaluation, "ProcessPoolExecutor", CtrlCAtStart)
    jobs = make_jobs(protocol_of(envs=[CABLE], seeds=(0,)))
    handler = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        with pytest.raises(KeyboardInterrupt):
            list(_evaluation.iter_jobs(jobs, workers=2))
    finally:
        signal.signal(signal.SIGINT, handler)
    assert all(mask & 1 << (signal.SIGINT - 1) for mask in masks)
    assert masks or not Path("/proc/self/status").exists()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_an_interrupted_rerun_leaves_the_finished_runs_files_whole(tmp_path, monkeypatch):
    _fake_run(tmp_path, monkeypatch)
    assert compare.main(["--env", CABLE, "--seeds", "0", "--out", str(tmp_path)]) == 0
    before = _files(tmp_path)
    run = _start(tmp_path, "--overwrite")
    _wait_for_workers(run)
    os.killpg(run.pid, signal.SIGINT)  # Ctrl-C as the jobs start
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert _files(tmp_path) == before
