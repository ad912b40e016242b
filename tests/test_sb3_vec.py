"""SB3 on Gymnasium vector environments (vsenvs/sb3_vec.py, docs/vector.md) and its use by
``python -m benchmarks train`` (benchmarks/_zoo.py)."""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import countdown
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import RescaleAction, TimeLimit
from stable_baselines3.common.vec_env import DummyVecEnv

from vsenvs.agents import SuccessBonus
from vsenvs.sb3_vec import SB3VecEnv, unbatch_info, unbatch_infos

ROOT = Path(__file__).resolve().parent.parent
#: Episode lengths of the three sub-environments under a time limit of 4 steps: the first ends
#: by termination, the second by both at once (not a truncation to SB3), the third by the limit.
LENGTHS, LIMIT = (3, 4, 5), 4
IBVS = {"robot": "ideal", "sensor": "points", "max_episode_steps": 3}


class Doubled(gym.ObservationWrapper):
    """Observations times 2 (the spaces are unbounded, so they stay) and a reset info of its
    own: a wrapper that changes what the policy sees, for the adapter's ``wrapper``."""

    def reset(self, **kwargs):
        observation, info = super().reset(**kwargs)
        return observation, {**info, "doubled": True}

    def observation(self, observation):
        if isinstance(observation, dict):
            return {key: 2 * value for key, value in observation.items()}
        return 2 * observation


def shaped(env: gym.Env) -> gym.Env:
    """Per-environment wrappers as rl_zoo3's ``env_wrapper`` builds them: a reward term on
    success and :class:`Doubled` observations."""
    return SuccessBonus(Doubled(env), bonus=2.5)


def countdowns(dict_obs: bool, wrapper=None) -> list:
    def make(n: int) -> gym.Env:
        env = TimeLimit(countdown.Countdown(n, dict_obs), max_episode_steps=LIMIT)
        return wrapper(env) if wrapper else env

    return [lambda n=n: make(n) for n in LENGTHS]


def adapter(fns: list, mode: AutoresetMode = AutoresetMode.SAME_STEP, wrapper=None) -> SB3VecEnv:
    return SB3VecEnv(SyncVectorEnv(fns, autoreset_mode=mode), wrapper)


def assert_same(a, b) -> None:
    """Equal observations, rewards, dones or infos: dicts key by key (SB3's OrderedDict or a
    dict), lists item by item, arrays with their dtypes."""
    if isinstance(a, dict) or isinstance(b, dict):
        assert set(a) == set(b)
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, list) or isinstance(b, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    else:
        np.testing.assert_array_equal(a, b)
        assert not isinstance(b, np.ndarray) or a.dtype == b.dtype


def rollout(env, actions: np.ndarray) -> list:
    """``reset`` after ``seed(7)``, then a step per action row: what each returned."""
    env.seed(7)
    steps = [(env.reset(), [dict(i) for i in env.reset_infos])]
    for action in actions:
        steps.append((env.step(action), [dict(i) for i in env.reset_infos]))
    return steps


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
@pytest.mark.parametrize("dict_obs", [False, True])
@pytest.mark.parametrize("wrapper", [None, shaped], ids=["bare", "wrapped"])
def test_the_adapter_gives_what_dummyvecenv_gives_over_the_same_envs(mode, dict_obs, wrapper):
    """Over the same sub-environments (with ``wrapper`` inside DummyVecEnv's and given to the
    adapter), seeds and actions: the same observations, rewards, dones and infos."""
    actions = np.random.default_rng(0).uniform(-1, 1, (13, len(LENGTHS), 1)).astype(np.float32)
    ours = rollout(adapter(countdowns(dict_obs), mode, wrapper), actions)
    theirs = rollout(DummyVecEnv(countdowns(dict_obs, wrapper)), actions)
    dones = 0
    for (step, reset_infos), (reference, reference_resets) in zip(ours, theirs, strict=True):
        assert_same(reset_infos, reference_resets)
        if not isinstance(step, tuple):  # the reset
            assert_same(step, reference)
            continue
        for got, want in zip(step, reference, strict=True):  # observations, rewards, dones, infos
            assert_same(got, want)
        dones += int(step[2].sum())
    assert dones == 13 // 3 + 13 // 4 + 13 // 4  # every kind of end happened, several times


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_a_time_limit_is_a_truncation_with_the_episodes_last_observation(mode):
    env = adapter(countdowns(False), mode)
    env.seed(1)
    observation = env.reset()
    start, total = observation[:, 1].copy(), np.zeros(len(LENGTHS))
    for t in range(1, LIMIT + 1):
        action = np.full((len(LENGTHS), 1), 0.25 * t, dtype=np.float32)
        observation, reward, done, infos = env.step(action)
        total += action[:, 0]
        for i, n in enumerate(LENGTHS):
            end = min(n, LIMIT)  # the loop stops at the limit: one episode end at most
            ended = t == end
            assert done[i] == ended
            assert infos[i]["TimeLimit.truncated"] == (ended and n > LIMIT)
            terminal = countdown.TERMINAL if t == n else 0.0
            assert reward[i] == np.float32(action[i, 0] + terminal)
            if ended:  # the last observation of the episode; the returned one is the reset's
                np.testing.assert_allclose(
                    infos[i]["terminal_observation"], [t, start[i] + total[i]]
                )
                assert observation[i, 0] == 0 and infos[i]["is_success"] == (t == n)
            else:  # in its first episode, or one step into its second
                assert "terminal_observation" not in infos[i]
                assert observation[i, 0] == (t if t < end else t - end)


def ibvs_adapter(n: int) -> SB3VecEnv:
    vector = gym.make_vec(
        "vsenvs/IBVS3D-v1",
        num_envs=n,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        **IBVS,
    )
    return SB3VecEnv(vector)


def test_dict_observations_of_ibvs3d_stack_and_end_per_environment():
    env = ibvs_adapter(2)
    reference = DummyVecEnv([lambda: gym.make("vsenvs/IBVS3D-v1", **IBVS)] * 2)
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict)
    low, high = env.action_space.low, env.action_space.high
    actions = np.random.default_rng(3).uniform(
        low, high, (IBVS["max_episode_steps"], 2, *low.shape)
    )
    actions = actions.astype(np.float32)
    ours, theirs = rollout(env, actions), rollout(reference, actions)
    assert set(ours[0][0]) == set(space.spaces)
    for key, value in ours[0][0].items():
        assert value.shape == (2, *space[key].shape) and value.dtype == space[key].dtype
    for (step, _), (want, _) in zip(ours[1:], theirs[1:], strict=True):
        assert_same(step[0], want[0])
        np.testing.assert_array_equal(step[2], want[2])
        for info, reference_info in zip(step[3], want[3], strict=True):
            assert info["TimeLimit.truncated"] == reference_info["TimeLimit.truncated"]
            assert info["is_success"] == reference_info["is_success"]
            if "terminal_observation" in reference_info:
                terminal = info["terminal_observation"]
                assert space.contains(terminal)  # one environment's dict, not the batch's
                assert_same(terminal, reference_info["terminal_observation"])
    assert ours[-1][0][2].all()  # every episode ended (by its 3-step limit at the latest)
    env.close()


def test_unsupported_autoreset_modes_and_non_vector_envs_are_refused():
    with pytest.raises(ValueError, match="NEXT_STEP is not supported"):
        adapter(countdowns(False), AutoresetMode.NEXT_STEP)
    bare = countdown.BatchedCountdown(2)
    bare.metadata = {}
    with pytest.raises(ValueError, match="no 'autoreset_mode'"):
        SB3VecEnv(bare)
    bare.metadata = {"autoreset_mode": "Sometimes"}
    with pytest.raises(ValueError, match="unknown autoreset_mode 'Sometimes'"):
        SB3VecEnv(bare)
    with pytest.raises(TypeError, match="expected a gymnasium.vector.VectorEnv, got TimeLimit"):
        SB3VecEnv(countdowns(False)[0]())


class WithoutFinalObs(countdown.BatchedCountdown):
    """Says SAME_STEP, but leaves the finished episodes' last observations out."""

    def step(self, actions):
        observations, rewards, terminated, truncated, info = super().step(actions)
        return observations, rewards, terminated, truncated, {}


def test_a_same_step_env_without_its_final_observations_is_an_error():
    env = SB3VecEnv(WithoutFinalObs(2))
    env.reset()
    for _ in range(countdown.LENGTH - 1):
        env.step(np.zeros((2, 1), dtype=np.float32))
    with pytest.raises(
        KeyError, match=r"final_obs: WithoutFinalObs ended sub-environments \[0, 1\]"
    ):
        env.step(np.zeros((2, 1), dtype=np.float32))


def test_attributes_methods_and_wrappers_reach_the_sub_environments():
    env = adapter(countdowns(False))
    assert env.get_attr("length") == list(LENGTHS) and env.get_attr("length", [2]) == [5]
    env.set_attr("length", 9, indices=[1])
    assert env.get_attr("length") == [3, 9, 5]
    assert env.env_method("_observation") == [pytest.approx([0.0, 0.0])] * 3
    with pytest.raises(ValueError, match="calls a method on all its 3 sub-environments"):
        env.env_method("_observation", indices=[0])
    assert env.env_is_wrapped(TimeLimit) == [True] * 3
    assert env.env_is_wrapped(gym.wrappers.ClipAction, indices=0) == [False]
    env.set_options([{"a": 1}, {}, {}])
    with pytest.raises(ValueError, match="one options dict for all"):
        env.reset()
    with pytest.raises(ValueError, match="render_mode: frames need 'rgb_array'"):
        env.get_images()


class EndsEveryStep(gym.Wrapper):
    def step(self, action):
        observation, reward, _, truncated, info = self.env.step(action)
        return observation, reward, True, truncated, info


def test_a_wrapper_must_keep_the_spaces_and_the_episode_ends():
    with pytest.raises(ValueError, match="wrapper: a per-environment wrapper .* must keep"):
        adapter(
            countdowns(False), wrapper=lambda e: RescaleAction(e, np.float32(-2), np.float32(2))
        )
    env = adapter(countdowns(False), wrapper=EndsEveryStep)
    env.reset()
    with pytest.raises(RuntimeError, match=r"sub-environment 0's step from .* \(False, False\)"):
        env.step(np.zeros((3, 1), dtype=np.float32))
    assert adapter(countdowns(False), wrapper=shaped).env_is_wrapped(SuccessBonus) == [True] * 3


def test_render_tiles_the_sub_environments_frames():
    fns = [lambda n=n: countdown.Countdown(n, render_mode="rgb_array") for n in LENGTHS]
    env = adapter(fns)
    env.reset()
    env.step(np.zeros((3, 1), dtype=np.float32))
    frames = env.get_images()
    assert [f.shape for f in frames] == [(2, 2, 3)] * 3 and all((f == 1).all() for f in frames)
    tiled = env.render()  # 3 frames on a 2 x 2 grid, the fourth cell black
    assert tiled.shape == (4, 4, 3) and tiled.sum() == 3 * 2 * 2 * 3


def test_the_docs_example_ppo_on_ibvs3d_dict_observations_runs():
    (block,) = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "vector.md").read_text(), re.S)
    namespace: dict = {}
    exec(compile(block, "docs/vector.md", "exec"), namespace)  # noqa: S102
    assert namespace["model"].num_timesteps == 64


def test_a_natively_batched_env_without_sub_environments():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3 would warn that it finds no render_mode
        env = SB3VecEnv(countdown.BatchedCountdown(3))
    assert env.render_mode is None and env.env_is_wrapped(TimeLimit) == [False] * 3
    with pytest.raises(AttributeError, match="BatchedCountdown has no get_attr"):
        env.get_attr("length")
    env.seed(5)
    first = env.reset()
    env.seed(5)
    np.testing.assert_array_equal(env.reset(), first)  # seed() reaches the next reset
    for _ in range(countdown.LENGTH):
        observation, reward, done, infos = env.step(np.ones((3, 1), dtype=np.float32))
    assert done.all() and all(i["is_success"] and not i["TimeLimit.truncated"] for i in infos)
    assert (observation[:, 0] == 0).all() and reward == pytest.approx(1 + countdown.TERMINAL)
    for i in range(3):
        np.testing.assert_allclose(
            infos[i]["terminal_observation"], [countdown.LENGTH, first[i, 1] + countdown.LENGTH]
        )


def test_unbatch_info_keeps_the_keys_each_mask_sets():
    info = {
        "a": np.array([1, 2]),
        "_a": np.array([True, False]),
        "nested": {"b": np.array([3.0, 4.0]), "_b": np.array([False, True])},
        "_nested": np.array([True, True]),
        "unmasked": np.array([5, 6]),
    }
    assert unbatch_info(info, 0) == {"a": 1, "nested": {}, "unmasked": 5}
    assert unbatch_info(info, 1) == {"nested": {"b": 4.0}, "unmasked": 6}
    assert unbatch_infos(info, 2) == [unbatch_info(info, 0), unbatch_info(info, 1)]


def zoo(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess:
    """``python -m benchmarks._zoo`` (what ``python -m benchmarks train`` runs): PPO for 256
    steps on :data:`countdown.ID` with ``n_envs: 2``, the yml's ``extra`` lines added."""
    config = tmp_path / "ppo.yml"
    lines = [
        "policy: MlpPolicy", "n_timesteps: 256", "n_envs: 2", "n_steps: 64", "batch_size: 64",
        "n_epochs: 1", "monitor_kwargs: \"dict(info_keywords=('is_success',))\"",
        'normalize: "dict(norm_obs=False, norm_reward=True)"', *extra,
    ]  # fmt: skip
    config.write_text(f"{countdown.ID}:\n" + "".join(f"  {line}\n" for line in lines))
    command = [sys.executable, "-m", "benchmarks._zoo", "--algo", "ppo", "--env", countdown.ID]
    command += ["--gym-packages", "countdown", "--conf-file", str(config), "--seed", "0"]
    command += ["--log-folder", str(tmp_path / "logs"), "--eval-freq", "128"]
    command += ["--eval-episodes", "2", "--num-threads", "1", "--device", "cpu"]
    path = os.pathsep.join([str(ROOT), str(ROOT / "tests")])
    environ = {**os.environ, "PYTHONPATH": path}
    return subprocess.run(command, cwd=ROOT, env=environ, capture_output=True, text=True)


def test_rl_zoo3_through_benchmarks_trains_on_a_vector_entry_point(tmp_path):
    """The native env in a VecMonitor (one ``monitor.csv``; rl_zoo3's path writes one per
    env), its episodes of the known length with the yml's ``env_wrapper`` (a success bonus
    of 100, above any Countdown return) on each, the EvalCallback's VecNormalize sync
    working."""
    done = zoo(tmp_path, "env_wrapper:", "  - vsenvs.agents.SuccessBonus:", "      bonus: 100.0")
    assert done.returncode == 0, done.stderr[-3000:]
    (run,) = (tmp_path / "logs" / "ppo").iterdir()
    assert [p.name for p in run.glob("*monitor.csv")] == ["monitor.csv"]
    with (run / "monitor.csv").open() as file:
        next(file)  # its JSON header
        episodes = list(csv.DictReader(file))
    assert len(episodes) >= 256 // countdown.LENGTH - 2
    assert {int(e["l"]) for e in episodes} == {countdown.LENGTH}
    assert {e["is_success"] for e in episodes} == {"True"}
    returns = [float(e["r"]) for e in episodes]  # 10 + 4 actions in [-1, 1] + the bonus
    assert min(returns) >= 100 + countdown.TERMINAL - countdown.LENGTH
    assert np.load(run / "evaluations.npz")["successes"].all()


def test_a_wrapper_that_changes_the_spaces_cannot_wrap_a_vector_entry_point(tmp_path):
    rescale = "  - gymnasium.wrappers.RescaleAction: {min_action: -2.0, max_action: 2.0}"
    done = zoo(tmp_path, "env_wrapper:", rescale)
    assert done.returncode != 0
    assert "ValueError: wrapper: a per-environment wrapper of a vector environment must" in (
        done.stderr
    )
