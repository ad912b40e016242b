"""The shipped agents (vsenvs/agents.py, benchmarks/agents.py): manifest, safe loading, layout."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import vsenvs
from benchmarks.agents import MODELS, SHIPPED_CONTEXTS, ship, shipped_agents, zip_agent
from benchmarks.train import EVAL_KWARGS
from vsenvs import agents, sb3zip

ROOT = Path(__file__).resolve().parent.parent
CABLE = "vsenvs/CableRobot-v1"
#: (env id, algo, training distribution) of every agent the manifest lists.
SHIPPED = [
    (env_id, algo, context)
    for env_id in vsenvs.ENV_IDS
    for context in SHIPPED_CONTEXTS
    for algo in agents.shipped_zips(MODELS, env_id, context)
]


class _Payload:
    """Unpickling it creates the directory ``marker``: the code a tampered zip would run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.makedirs, (str(self.marker),)


def _rewrite_data(content: bytes, **entries) -> bytes:
    """The zip ``content`` with entries of its ``data`` JSON replaced."""
    source, target = zipfile.ZipFile(io.BytesIO(content)), io.BytesIO()
    with zipfile.ZipFile(target, "w") as out:
        for name in source.namelist():
            blob = source.read(name)
            if name == "data":
                blob = json.dumps(json.loads(blob) | entries).encode()
            out.writestr(name, blob)
    return target.getvalue()


def _pickled(obj, **fields) -> dict:
    return {":type:": "x", ":serialized:": base64.b64encode(cloudpickle.dumps(obj)).decode()} | (
        fields
    )


def _cable_zip() -> bytes:
    return agents.model_path(MODELS, CABLE, "ppo").read_bytes()


def _acts(model, env_id: str) -> bool:
    env = gym.make(env_id, **EVAL_KWARGS[env_id])
    observation, _ = env.reset(seed=0)
    return env.action_space.contains(model.predict(observation, deterministic=True)[0])


def test_import_vsenvs_does_not_import_torch():
    code = "import sys, vsenvs; print('torch' in sys.modules, 'vsenvs.agents' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.stdout.split() == ["False", "False"], result.stderr


def test_the_manifest_lists_every_shipped_file_with_its_digest():
    listed = agents.read_manifest(MODELS)
    files = {p.relative_to(MODELS).as_posix() for p in MODELS.rglob("*") if p.is_file()}
    assert set(listed) == files - {agents.MANIFEST}
    for key in listed:
        agents.verified_bytes(MODELS, MODELS / key)  # raises on a mismatch
    assert len(SHIPPED) == sum(key.endswith(".zip") for key in listed) >= 8


def test_a_modified_or_unlisted_file_is_refused_naming_it(tmp_path):
    models = shutil.copytree(MODELS, tmp_path / "models")
    path = agents.model_path(models, CABLE, "ppo")
    content = bytearray(path.read_bytes())
    content[-100] ^= 1
    path.write_bytes(bytes(content))
    env = gym.make(CABLE, **EVAL_KWARGS[CABLE])
    with pytest.raises(agents.ManifestError, match=f"{path.name} does not match"):
        agents.load_shipped(models, CABLE, "ppo", env)
    # A zip nobody listed is neither offered nor loaded.
    extra = agents.model_path(models, CABLE, "tqc")
    extra.parent.mkdir(parents=True)
    shutil.copy(agents.model_path(MODELS, CABLE, "ppo"), extra)
    assert "tqc" not in agents.shipped_zips(models, CABLE)
    with pytest.raises(agents.ManifestError, match="is not listed"):
        agents.load_shipped(models, CABLE, "tqc", env)


def test_a_pickled_payload_in_the_zip_never_runs(tmp_path):
    marker = tmp_path / "payload-ran"
    tampered = _rewrite_data(_cable_zip(), learning_rate=_pickled(_Payload(marker)))
    # The payload is real: SB3's own loading runs it.
    with contextlib.suppress(Exception):
        agents.algorithm_class("ppo").load(io.BytesIO(tampered), device="cpu")
    assert marker.is_dir()
    marker.rmdir()
    env = gym.make(CABLE, **EVAL_KWARGS[CABLE])
    model = agents.load_zip(tampered, "ppo", env)
    assert not marker.exists() and _acts(model, CABLE)
    # An entry that cannot be rebuilt is refused, not unpickled.
    tampered = _rewrite_data(_cable_zip(), policy_kwargs=_pickled(_Payload(marker)))
    with pytest.raises(ValueError, match="'policy_kwargs' is a pickled object"):
        agents.load_zip(tampered, "ppo", env)
    assert not marker.exists()
    # A policy class from a module outside the fixed list is refused too.
    evil = _pickled(_Payload(marker), __module__="evil")
    with pytest.raises(ValueError, match="module 'evil'"):
        agents.load_zip(_rewrite_data(_cable_zip(), policy_class=evil), "ppo", env)
    assert not marker.exists()
    # And in a models folder the hash check refuses it before anything is read.
    models = shutil.copytree(MODELS, tmp_path / "models")
    agents.model_path(models, CABLE, "ppo").write_bytes(tampered)
    with pytest.raises(agents.ManifestError, match="vsenvs-CableRobot-v1.zip"):
        agents.load_shipped(models, CABLE, "ppo", env)


def test_zips_naming_the_old_benchmarks_train_classes_still_load(monkeypatch):
    monkeypatch.setattr(agents.ScaledPPOPolicy, "__module__", "benchmarks.train")
    old = _pickled(agents.ScaledPPOPolicy, __module__="benchmarks.train")
    monkeypatch.undo()
    content = _rewrite_data(_cable_zip(), policy_class=old)
    assert b"benchmarks.train" in base64.b64decode(old[":serialized:"])
    env = gym.make(CABLE, **EVAL_KWARGS[CABLE])
    for model in (
        agents.load_zip(content, "ppo", env),
        agents.algorithm_class("ppo").load(io.BytesIO(content), device="cpu"),
    ):
        assert type(model.policy) is agents.ScaledPPOPolicy and _acts(model, CABLE)


def test_user_zips_load_safely_and_bad_algorithm_names_are_refused(tmp_path):
    env = gym.make(CABLE, **EVAL_KWARGS[CABLE])
    path = tmp_path / "mine.zip"
    path.write_bytes(_cable_zip())
    assert _acts(zip_agent(path, "ppo")(env), CABLE)
    # A zip with SB3's own policy: its class is chosen from SB3's, not unpickled.
    agents.algorithm_class("sac")("MlpPolicy", env, buffer_size=1, device="cpu").save(path)
    model = zip_agent(path, "sac")(env)
    assert type(model.policy).__name__ == "SACPolicy" and _acts(model, CABLE)
    with pytest.raises(ValueError, match="algo must name"):
        agents.algorithm_class("nope")
    assert set(shipped_agents(CABLE)) == {"SB3 PPO", "SB3 SAC", "SB3 PPO (trained on set)"}
    assert set(shipped_agents("vsenvs/IBVS3DGoal-v1")) == {"SB3 SAC + HER"}


def test_the_agent_trained_on_the_set_ships_beside_the_one_trained_on_one_plant(tmp_path):
    one_plant, on_set = (agents.shipped_zips(MODELS, CABLE, c)["ppo"] for c in (None, "train"))
    assert on_set == agents.model_path(MODELS, CABLE, "ppo", "train")
    assert on_set.parents[2] == agents.context_dir(MODELS, "train") == MODELS / "context-train"
    assert on_set.read_bytes() != one_plant.read_bytes()
    assert "sac" not in agents.shipped_zips(MODELS, CABLE, "train")
    record = json.loads((on_set.parent / "record.json").read_text())
    assert record["context"] == {"trained_on": "train", "final_on": "test"}
    assert record["eval_env_kwargs"]["context"] == "test"  # judged on held-out plants
    env = gym.make(CABLE, **EVAL_KWARGS[CABLE])
    assert _acts(agents.load_shipped(CABLE, "ppo", env, context="train"), CABLE)
    with pytest.raises(agents.ManifestError, match="is not listed"):
        agents.load_shipped(CABLE, "sac", env, context="train")
    with pytest.raises(ValueError, match="context must be None or one of"):
        agents.context_dir(MODELS, "bogus")
    # Shipping a record trained on the set puts it there, under the folder's one manifest.
    folder = ship(tmp_path, record, on_set.read_bytes())
    assert folder == agents.run_dir(tmp_path, CABLE, "ppo", "train")
    assert set(agents.shipped_zips(tmp_path, CABLE, "train")) == {"ppo"}
    assert agents.shipped_zips(tmp_path, CABLE) == {}
    assert not (agents.context_dir(tmp_path, "train") / agents.MANIFEST).exists()
    card = (folder / "README.md").read_text()
    assert "(trained on set)" in card and "-f benchmarks/models/context-train" in card
    (loading,) = re.findall(r"```python\n(.*?)```", card, re.S)
    namespace: dict = {}
    exec(compile(loading, "README.md", "exec"), namespace)  # noqa: S102 (the card's own code)
    assert _acts(namespace["model"], CABLE)
    assert namespace["env"].unwrapped.spec.kwargs["context"] == "test"


@pytest.mark.parametrize(("env_id", "algo", "context"), SHIPPED)
def test_rl_zoo3_finds_each_shipped_agent_and_its_config(env_id, algo, context):
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3.utils import get_model_path, get_saved_hyperparams, get_wrapper_class

    name = EnvironmentName(env_id)
    _, model, log_path = get_model_path(0, str(agents.context_dir(MODELS, context)), algo, name)
    assert Path(model) == agents.model_path(MODELS, env_id, algo, context)
    hyperparams, _ = get_saved_hyperparams(os.path.join(log_path, name), test_mode=True)
    assert not hyperparams["normalize"]  # so no vecnormalize.pkl is needed
    assert hyperparams["policy"].startswith("vsenvs.agents.")
    wrap = get_wrapper_class(hyperparams)
    assert wrap is None or isinstance(wrap(gym.make(env_id)), gym.Wrapper)
    record = json.loads((Path(log_path) / "record.json").read_text())
    assert (record["env_id"], record["algo"]) == (env_id, algo)
    assert (record.get("context") or {}).get("trained_on") == context
    assert (hyperparams.get("env_kwargs") or {}).get("context") == context  # rl_zoo3 trained on it
    card = (Path(log_path) / "README.md").read_text()
    assert "license: mit" in card and f"{sum(record['final']['successes'])}/" in card


@pytest.mark.slow
def test_every_shipped_zip_loads_with_plain_sb3_from_a_foreign_cwd(tmp_path):
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "__init__.py").write_text("")
    jobs = [(str(agents.model_path(MODELS, e, a, c)), e, a, EVAL_KWARGS[e]) for e, a, c in SHIPPED]
    code = """if True:
        import json, sys
        import benchmarks, gymnasium as gym, sb3_contrib, stable_baselines3, vsenvs
        assert benchmarks.__file__.startswith(sys.argv[2]), benchmarks.__file__
        for path, env_id, algo, kwargs in json.loads(sys.argv[1]):
            env = gym.make(env_id, **kwargs)
            name = algo.upper()
            cls = getattr(stable_baselines3, name, None) or getattr(sb3_contrib, name)
            model = cls.load(path, env=env, device="cpu")
            observation, _ = env.reset(seed=0)
            assert env.action_space.contains(model.predict(observation)[0])
            print("acted", env_id, algo)
    """
    result = subprocess.run(
        [sys.executable, "-c", code, json.dumps(jobs), str(tmp_path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.count("acted") == len(SHIPPED)


@pytest.mark.slow
def test_rl_zoo3_enjoy_runs_a_shipped_agent(tmp_path):
    command = [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", CABLE]
    command += ["--gym-packages", "vsenvs", "-f", str(MODELS), "--no-render", "-n", "60"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Episode Length" in result.stdout
    assert np.isfinite(float(result.stdout.split("Episode Reward:")[1].split()[0]))


@pytest.mark.slow
def test_rl_zoo3_record_video_records_a_shipped_agent_headless(tmp_path):
    # rl_zoo3.record_video has no --gym-packages: vsenvs is imported before it runs.
    code = "import runpy, vsenvs; runpy.run_module('rl_zoo3.record_video', run_name='__main__')"
    command = [sys.executable, "-c", code, "--algo", "ppo", "--env", CABLE, "-f", str(MODELS)]
    command += ["-n", "10", "-o", str(tmp_path)]
    env = os.environ | {"MUJOCO_GL": "egl"}
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr[-2000:]
    (video,) = tmp_path.glob("*.mp4")
    assert video.stat().st_size > 1000


def test_a_zip_is_refused_on_a_task_of_other_spaces_or_for_another_algorithm():
    env = gym.make("vsenvs/PBVSArm-v1")
    spaces = r"Box\(\(3,\), float32\) is not the one of vsenvs/PBVSArm-v1, Box\(\(\d+,\), float32\)"
    with pytest.raises(sb3zip.AgentFileError, match=f"mine.zip: its observation space {spaces}"):
        agents.load_zip(_cable_zip(), "ppo", env, name="mine.zip")
    cable = gym.make(CABLE, **EVAL_KWARGS[CABLE])
    with pytest.raises(sb3zip.AgentFileError, match="mine.zip: it was saved by PPO, not 'sac'"):
        agents.load_zip(_cable_zip(), "sac", cable, name="mine.zip")
    # What only SB3 sees (an optimizer state it needs is missing) is the same one error.
    source, target = zipfile.ZipFile(io.BytesIO(_cable_zip())), io.BytesIO()
    with zipfile.ZipFile(target, "w") as out:
        for name in source.namelist():
            if name != "policy.optimizer.pth":
                out.writestr(name, source.read(name))
    with pytest.raises(sb3zip.AgentFileError, match="mine.zip: SB3 cannot load it"):
        agents.load_zip(target.getvalue(), "ppo", cable, name="mine.zip")
    for kwargs in ([1], None, {"nope": 1}):  # raw AttributeError, TypeError before
        with pytest.raises(sb3zip.AgentFileError, match="mine.zip: SB3 cannot load it"):
            content = _rewrite_data(_cable_zip(), policy_kwargs=kwargs)
            agents.load_zip(content, "ppo", cable, name="mine.zip")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"[]", "is not a manifest"),
        (b'{"digests": {}}', "is not a manifest"),
        (b'{"sha256": []}', "is not a manifest"),
        (b'{"sha256": {"a.zip": 1}}', "the digest of 'a.zip' is not 64"),
        (b'{"sha256": ', "is not a readable JSON manifest"),
        (b"\xff", "is not a readable JSON manifest"),
    ],
)
def test_a_malformed_manifest_is_a_manifest_error_naming_it(tmp_path, content, message):
    (tmp_path / agents.MANIFEST).write_bytes(content)
    with pytest.raises(agents.ManifestError, match=f"{tmp_path / agents.MANIFEST}.*{message}"):
        agents.shipped_zips(tmp_path, CABLE)


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter in ``cwd``, importing this checkout's packages."""
    env = os.environ | {"PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl"}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, env=env
    )


def test_the_packaged_agents_load_by_default_from_any_folder(tmp_path):
    code = f"""if True:
        import gymnasium as gym, vsenvs
        from vsenvs import agents
        env = gym.make({CABLE!r}, **{EVAL_KWARGS[CABLE]!r})
        model = agents.load_shipped({CABLE!r}, "ppo", env)
        observation, _ = env.reset(seed=0)
        print(env.action_space.contains(model.predict(observation, deterministic=True)[0]))
    """
    result = _run(code, tmp_path)
    assert result.stdout.split()[-1:] == ["True"], result.stderr[-2000:]
    command = "import sys; from benchmarks.__main__ import main; sys.exit(main(sys.argv[1:]))"
    result = subprocess.run(
        [sys.executable, "-c", command, "models", "--path"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=os.environ | {"PYTHONPATH": str(ROOT)},
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert Path(result.stdout.strip()) == MODELS == agents.MODELS
    assert (MODELS / agents.MANIFEST).is_file()


def test_importing_agents_without_torch_says_what_to_install(tmp_path):
    result = _run("import sys; sys.modules['torch'] = None; from vsenvs import agents", tmp_path)
    assert result.returncode != 0
    assert 'vsenvs.agents needs torch, which is not installed: pip install "vsenvs[rl]"' in (
        result.stderr
    )


def test_compare_refuses_a_bad_agent_before_its_first_job(tmp_path, monkeypatch, capsys):
    from benchmarks import compare

    def no_job(*args, **kwargs):
        raise AssertionError("a job ran")

    monkeypatch.setattr(compare, "run_logged", no_job)
    cable = tmp_path / "cable.zip"
    cable.write_bytes(_cable_zip())
    unknown = tmp_path / "unknown.zip"
    unknown.write_bytes(_rewrite_data(_cable_zip(), my_schedule=_pickled(1)))
    out = ["--out", str(tmp_path / "out"), "--quick"]
    cases = [
        ([f"--agent=mine={cable}", "--env", "vsenvs/PBVSArm-v1"], "Box((3,), float32)"),
        ([f"--agent=mine={unknown}", "--env", CABLE], "'my_schedule' is a pickled object"),
    ]
    for argv, message in cases:
        with pytest.raises(SystemExit) as exit_:
            compare.main(argv + out)
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert message in err and str(argv[0].partition("=")[2].partition("=")[2]) in err, err


@pytest.mark.parametrize(("width", "lines"), [(10, 1), (50, 3), (200, 5)])
def test_a_cards_call_is_written_as_ruff_formats_it(width, lines):
    """The cards' loading code is checked by ``ruff format`` (an independent reference): a call
    that fits on one line, one whose arguments fit on a line of their own, one that needs a
    line per argument."""
    from benchmarks.agents import LINE_LENGTH, _assignment

    arguments = ['"vsenvs/PBVSArm-v1"', f'note="{"x" * width}"', "seed=3"]
    code = _assignment("env", "gym.make", arguments) + "\n"
    formatted = subprocess.run(
        [sys.executable, "-m", "ruff", "format", "--line-length", str(LINE_LENGTH), "-"],
        input=code,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert formatted == code and code.count("\n") == lines
