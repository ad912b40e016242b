"""The command line: ``python -m benchmarks`` and the arguments of ``compare``."""

from __future__ import annotations

import base64
import importlib.util
import json
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from benchmarks import __main__ as cli
from benchmarks import compare
from benchmarks.protocol import make_jobs, protocol_of

ROOT = Path(__file__).resolve().parent.parent


def test_help_lists_every_command_on_one_line_and_exits_0():
    run = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    expected = {p.stem for p in (ROOT / "benchmarks").glob("*.py") if "def main(" in p.read_text()}
    commands = cli.commands()
    assert set(commands) == expected - {"__main__"} and "compare" in commands
    lines = run.stdout.splitlines()
    for name, summary in commands.items():
        assert any(line.split()[:1] == [name] for line in lines), name
        assert summary and "\n" not in summary and "``" not in summary
    assert "``" not in run.stdout


@pytest.mark.parametrize("argv", [["bogus"], []])
def test_a_bad_or_missing_command_is_an_argparse_error(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    assert "COMMAND" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["compare", "pbvs", "cable", "ibvs", "qp"])
def test_command_help_is_plain_text(command, capsys):
    module = __import__(f"benchmarks.{command}", fromlist=["main"])
    with pytest.raises(SystemExit) as exit_:
        module.main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert f"python -m benchmarks {command}" in text
    for markup in ("``", ":class:", ":func:", ":data:", "SPEC", "DESIGN"):
        assert markup not in text, markup


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "0"], "--workers: must be an integer >= 1"),
        (["--workers", "-1"], "--workers: must be an integer >= 1"),
        (["--workers", "1.5"], "--workers: must be an integer >= 1"),
        (["--env", "vsenvs/Nope-v0"], "--env: invalid choice"),
        (["--policy", "mine"], "--policy: expected NAME=VALUE"),
        (["--policy", "mine=no_such_module_xyz:make"], "cannot import"),
        (
            ["--policy", "zero action=controllers:CableMFPT", "--env", "vsenvs/CableRobot-v1"],
            "taken",
        ),
        (["--agent", "a=/no/such.zip"], "not an SB3 zip"),
        (["--seeds", "5-2"], "--seeds: expected"),
        (["--seeds", "0,0"], "--seeds: expected"),
        (["--seeds", "0", "--episodes", "3"], "not allowed with"),
        (["--episodes", "0"], "--episodes: must be an integer >= 1"),
        (["--resume", "--overwrite"], "not allowed with"),
    ],
)
def test_bad_compare_arguments_are_argparse_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        compare.main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("flag", "module", "extra"), [("--ray=local", "ray", "ray"), ("--video", "moviepy", "video")]
)
def test_a_missing_optional_extra_is_an_argparse_error_naming_it(
    flag, module, extra, monkeypatch, tmp_path, capsys
):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a)
    )
    with pytest.raises(SystemExit) as exit_:
        compare.main([flag, "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert f'pip install "vsenvs[{extra}]"' in capsys.readouterr().err
    assert not list(tmp_path.iterdir()), "no episode may run before the check"


def _protocol(argv: list[str]) -> dict:
    """The protocol ``compare argv`` runs (as its checks select it)."""
    args = compare._parser().parse_args(argv)
    return protocol_of(args.quick, args.full, args.env, args.seeds or args.episodes)


def test_seeds_and_episodes_override_the_protocol_and_env_restricts_it():
    protocol = _protocol(["--quick", "--seeds", "3-5", "--env", "vsenvs/CableRobot-v1"])
    assert protocol["envs"] == ("vsenvs/CableRobot-v1",)
    assert protocol["nominal"] == protocol["condition"] == (3, 4, 5)
    assert _protocol(["--episodes", "3", "--full"])["condition"] == (0, 1, 2)
    with pytest.raises(ValueError, match="quick or full"):
        protocol_of(quick=True, full=True)
    jobs = make_jobs(
        _protocol(["--env", "vsenvs/CableRobot-v1"]),
        {"mine": {"factory": "controllers:CableMFPT"}},
    )
    mine = [j for j in jobs if j.policy == "mine"]
    builtin = [j for j in jobs if j.policy == "CableMFPT"]
    assert [(j.condition, j.seeds, j.env_kwargs, j.wrappers) for j in mine] == [
        (j.condition, j.seeds, j.env_kwargs, j.wrappers) for j in builtin
    ]


def _zip(path: Path, policy_class: object, **data: object) -> Path:
    serialized = base64.b64encode(pickle.dumps(policy_class)).decode()
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", json.dumps({"policy_class": {":serialized:": serialized}, **data}))
    return path


class _Payload:
    """Unpickling this runs ``touch <path>``."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def test_zip_algorithm_reads_the_policy_class_without_unpickling(tmp_path):
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    assert compare.zip_algorithm(_zip(tmp_path / "a.zip", SACPolicy)) == "sac"
    ppo = _zip(tmp_path / "b.zip", ActorCriticPolicy, clip_range={":serialized:": ""})
    assert compare.zip_algorithm(ppo) == "ppo"
    assert compare.zip_algorithm(_zip(tmp_path / "c.zip", ActorCriticPolicy)) == "a2c"
    sentinel = tmp_path / "ran"
    with pytest.raises(ValueError, match="cannot tell which SB3 algorithm"):
        compare.zip_algorithm(_zip(tmp_path / "d.zip", _Payload(sentinel)))
    assert not sentinel.exists()
    for zip_path in sorted((ROOT / "benchmarks" / "models").rglob("*.zip")):
        algo = compare.zip_algorithm(zip_path)
        assert algo in str(zip_path.relative_to(ROOT / "benchmarks" / "models")), zip_path
