"""``compare`` loses nothing: writable output checked first, episodes logged as jobs finish,
final files replaced atomically, interrupted runs written and marked incomplete."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from benchmarks import compare
from benchmarks._evaluation import EpisodeResult

ROOT = Path(__file__).resolve().parent.parent
CABLE = "vsenvs/CableRobot-v0"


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
    assert not (tmp_path / "out" / compare.LOG).exists()


def test_episodes_are_logged_as_jobs_finish_and_an_interrupted_run_is_marked(
    tmp_path, monkeypatch, capsys
):
    seen_in_log = []

    def jobs_then_interrupt(jobs, workers, ray_address):
        yield 1, [_episode(jobs[1].policy, jobs[1].condition)]
        # The first finished job is on disk before the next one ends.
        seen_in_log.append((tmp_path / compare.LOG).read_text().splitlines())
        yield 0, [_episode(jobs[0].policy, jobs[0].condition, s) for s in jobs[0].seeds]
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "iter_jobs", jobs_then_interrupt)
    monkeypatch.setattr(compare, "plot", lambda results, out: [])  # plots: the quick test
    code = compare.main(["--env", CABLE, "--seeds", "0,1", "--out", str(tmp_path)])
    assert code == 130
    first = [json.loads(line) for line in seen_in_log[0]]
    assert [(e["policy"], e["condition"]) for e in first] == [("CableMFPT", "radii 8/10/12 mm")]
    logged = [json.loads(line) for line in (tmp_path / compare.LOG).read_text().splitlines()]
    assert len(logged) == 3
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is False
    assert payload["jobs"] == {"finished": 2, "total": len(compare.make_jobs(payload["protocol"]))}
    # Results are in job order: the nominal job first.
    assert [e["condition"] for e in payload["episodes"]] == ["nominal"] * 2 + ["radii 8/10/12 mm"]
    table = (tmp_path / "compare.md").read_text()
    assert table.startswith("**Incomplete run** (interrupted): 2 of")
    out = capsys.readouterr().out
    assert out.startswith("**Incomplete run**") and f"wrote {tmp_path / compare.LOG}" in out
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_failing_job_keeps_the_finished_ones_and_is_reported(tmp_path, monkeypatch):
    def one_then_fail(jobs, workers, ray_address):
        yield 0, [_episode(jobs[0].policy)]
        raise RuntimeError("policy exploded")

    monkeypatch.setattr(compare, "iter_jobs", one_then_fail)
    monkeypatch.setattr(compare, "plot", lambda results, out: [])
    with pytest.raises(RuntimeError, match="policy exploded"):
        compare.main(["--env", CABLE, "--seeds", "0", "--out", str(tmp_path)])
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is False and len(payload["episodes"]) == 1
    assert "(a job failed)" in (tmp_path / "compare.md").read_text()


def test_final_files_are_replaced_atomically(tmp_path):
    target = tmp_path / "compare.md"
    target.write_text("previous run")
    with pytest.raises(OSError), compare._atomic(target) as tmp:
        tmp.write_text("half a tab")
        raise OSError("disk full")
    assert target.read_text() == "previous run"
    with compare._atomic(target) as tmp:
        assert tmp.parent == target.parent and tmp != target
        tmp.write_text("new run")
        assert target.read_text() == "previous run"
    assert target.read_text() == "new run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare.md"]


@pytest.mark.slow
def test_ctrl_c_stops_a_run_and_writes_what_finished(tmp_path):
    command = [sys.executable, "-m", "benchmarks", "compare", "--env", "vsenvs/PBVSArm-v0"]
    run = subprocess.Popen(
        [*command, "--workers", "2", "--out", str(tmp_path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 60
    while not (tmp_path / compare.LOG).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)  # jobs running in both workers
    os.killpg(run.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    out, err = run.communicate(timeout=60)  # a run that ignores Ctrl-C fails here
    assert run.returncode == 130, err
    assert "Traceback" not in err
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["complete"] is False
    assert payload["jobs"]["finished"] < payload["jobs"]["total"]
    logged = (tmp_path / compare.LOG).read_text().splitlines()
    assert len(logged) == len(payload["episodes"])
    assert out.startswith("**Incomplete run** (interrupted)")
