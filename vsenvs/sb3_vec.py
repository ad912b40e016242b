"""SB3 on a Gymnasium vector environment: :class:`SB3VecEnv`, a ``VecEnv`` of stable-baselines3
over any ``gymnasium.vector.VectorEnv`` (docs/vector.md).

Needs stable-baselines3 (``pip install "vsenvs[rl]"``); ``import vsenvs`` does not import this
module.

The two libraries end an episode differently. SB3 resets a finished sub-environment in the
step that ends it: the observation it returns with ``done=True`` is already the next episode's
first, the last one of the finished episode is ``infos[i]["terminal_observation"]``, and
``infos[i]["TimeLimit.truncated"]`` (truncated and not terminated) tells its algorithms to
bootstrap from that observation's value. A Gymnasium 1.x vector environment says how it resets
in ``metadata["autoreset_mode"]``:

- ``SAME_STEP``: as SB3; the last observation is in ``info["final_obs"]`` and the last step's
  info in ``info["final_info"]``. Read as is.
- ``DISABLED``: the environment never resets itself; the adapter resets the finished
  sub-environments in the same step, with ``reset(options={"reset_mask": done})``.
- ``NEXT_STEP`` (Gymnasium's default): the step after a done ignores its action and resets.
  Refused: turning it into SB3's semantics needs a step of every sub-environment or a masked
  reset, which a ``NEXT_STEP`` environment does not promise. Make the environment with
  ``SAME_STEP`` (``gym.make_vec(id, n, vectorization_mode="sync",
  vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})``).

Gymnasium's infos are one dict of arrays with a boolean mask ``"_key"`` per key; SB3's are one
dict per sub-environment, holding the keys its mask sets. Per-environment wrappers (rl_zoo3's
``env_wrapper``) apply to a batched environment through the adapter's ``wrapper`` argument.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, VectorEnv

try:
    from stable_baselines3.common import env_util
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import (
        VecEnvIndices,
        VecEnvObs,
        VecEnvStepReturn,
    )
except ModuleNotFoundError as error:
    if error.name != "stable_baselines3":
        raise
    raise ModuleNotFoundError(
        'vsenvs.sb3_vec needs stable_baselines3, which is not installed: pip install "vsenvs[rl]"',
        name=error.name,
    ) from error

__all__ = ["SUPPORTED_MODES", "SB3VecEnv", "unbatch_info", "unbatch_infos"]

#: The autoreset modes :class:`SB3VecEnv` reads (module docstring).
SUPPORTED_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)

#: The keys of a SAME_STEP info that hold the finished episode's last step, not the reset's.
_FINAL = ("final_obs", "final_info")


def unbatch_info(info: dict[str, Any], index: int) -> dict[str, Any]:
    """Sub-environment ``index``'s info out of a Gymnasium vector info: every key whose mask
    ``"_key"`` is set for it (a key without a mask is taken as set), nested dicts alike."""
    own: dict[str, Any] = {}
    for key, value in info.items():
        if key.startswith("_") and key[1:] in info:
            continue  # a mask
        mask = info.get(f"_{key}")
        if mask is not None and not mask[index]:
            continue
        own[key] = unbatch_info(value, index) if isinstance(value, dict) else value[index]
    return own


def unbatch_infos(info: dict[str, Any], num: int) -> list[dict[str, Any]]:
    """``[unbatch_info(info, i) for i in range(num)]``, each array split once rather than
    indexed once per sub-environment (the adapter's every step)."""
    own: list[dict[str, Any]] = [{} for _ in range(num)]
    for key, value in info.items():
        if key.startswith("_") and key[1:] in info:
            continue  # a mask
        rows = unbatch_infos(value, num) if isinstance(value, dict) else list(value)
        mask = info.get(f"_{key}")
        for i in range(num) if mask is None else np.flatnonzero(mask).tolist():
            own[i][key] = rows[i]
    return own


def _autoreset_mode(env: VectorEnv) -> AutoresetMode:
    """The autoreset mode of ``env``'s metadata, refused unless in :data:`SUPPORTED_MODES`."""
    if not isinstance(env, VectorEnv):
        raise TypeError(f"env: expected a gymnasium.vector.VectorEnv, got {type(env).__name__}")
    declared = env.metadata.get("autoreset_mode")
    if declared is None:
        raise ValueError(
            f"env: {type(env).__name__}'s metadata has no 'autoreset_mode' "
            f"(Gymnasium then means NEXT_STEP); SB3VecEnv reads {_names(SUPPORTED_MODES)}"
        )
    try:
        mode = AutoresetMode(declared)
    except ValueError:
        raise ValueError(f"env: unknown autoreset_mode {declared!r}") from None
    if mode not in SUPPORTED_MODES:
        raise ValueError(
            f"env: autoreset_mode {mode.name} is not supported (SB3 resets in the step that "
            f"ends an episode): make the vector environment with {_names(SUPPORTED_MODES)}, "
            "e.g. gym.make_vec(..., vector_kwargs={'autoreset_mode': AutoresetMode.SAME_STEP})"
        )
    return mode


def _vector_seed(seeds: list[int | None]) -> Any:
    """SB3's per-environment seeds as a vector ``reset``'s ``seed``: None if none is set, the
    first one if they count up from it (``seed()``'s, which every VectorEnv reads so), else the
    list (which Gymnasium's SyncVectorEnv and AsyncVectorEnv take)."""
    if all(s is None for s in seeds):
        return None
    first = seeds[0]
    if isinstance(first, int) and seeds == [first + i for i in range(len(seeds))]:
        return first
    return list(seeds)


def _names(modes: Sequence[AutoresetMode]) -> str:
    return " or ".join(mode.name for mode in modes)


class _Replay(gym.Env):
    """One sub-environment as a per-environment wrapper sees it: its ``step`` and ``reset``
    give back what the vector environment returned for it (:attr:`next`)."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space
        self.next: tuple = ()

    def step(self, action: Any) -> tuple:
        return self.next

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        return self.next


def _write(batch: Any, index: int, value: Any) -> None:
    """Put one sub-environment's observation ``value`` into the batch's row ``index``."""
    if isinstance(batch, dict):
        for key in batch:
            _write(batch[key], index, value[key])
    else:
        batch[index] = value


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over the Gymnasium vector environment ``env`` (module docstring).

    Arguments:
        env: a ``gymnasium.vector.VectorEnv`` whose ``metadata["autoreset_mode"]`` is
            ``SAME_STEP`` or ``DISABLED`` (``DISABLED`` needs ``reset`` to take
            ``options={"reset_mask": ...}``, as Gymnasium's own vector environments do).
        wrapper: optional, ``gym.Env -> gym.Env`` (rl_zoo3's ``env_wrapper``): per-environment
            wrappers applied to each sub-environment's steps and resets as the batch returns
            them, as if they wrapped it; they must keep the observation and action spaces and
            leave the episode ends alone (a batched environment ends its episodes itself).

    Rewards come as float32 and dones as ``terminated | truncated``, as SB3's ``DummyVecEnv``
    gives them; observations are copies. Seeds set by ``seed()`` reach the sub-environments at
    the next ``reset()`` only, as in SB3. The sub-environments' attributes and methods are
    reached through the vector environment's ``get_attr``, ``set_attr`` and ``call`` where it
    has them.
    """

    def __init__(self, env: VectorEnv, wrapper: Callable[[gym.Env], gym.Env] | None = None):
        self.autoreset_mode = _autoreset_mode(env)
        self.env = env
        self._actions: np.ndarray | None = None
        spaces = (env.num_envs, env.single_observation_space, env.single_action_space)
        if hasattr(env, "get_attr"):
            super().__init__(*spaces)
        else:  # SB3 reads render_mode through get_attr; a natively batched env has its own
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", "The `render_mode` attribute")
                super().__init__(*spaces)
            self.render_mode = env.render_mode  # SB3 shows "human" from rgb_array frames
            shown = {None: [], "rgb_array": ["human", "rgb_array"]}
            self.metadata = {"render_modes": shown.get(self.render_mode, [self.render_mode])}
        self._replays = [_Replay(*spaces[1:]) for _ in range(self.num_envs)] if wrapper else []
        self._wrapped = [wrapper(replay) for replay in self._replays] if wrapper else []
        if self._wrapped and (
            self._wrapped[0].observation_space != self.observation_space
            or self._wrapped[0].action_space != self.action_space
        ):
            raise ValueError(
                "wrapper: a per-environment wrapper of a vector environment must keep its "
                f"observation and action spaces ({self.observation_space}, {self.action_space}),"
                f" got {self._wrapped[0].observation_space}, {self._wrapped[0].action_space}"
            )

    def reset(self) -> VecEnvObs:
        """Every sub-environment reset, with the seeds and options set since the last reset."""
        seeds = _vector_seed(self._seeds)
        options = self._options[0]
        if any(o != options for o in self._options):
            raise ValueError(
                f"options: a Gymnasium vector environment takes one options dict for all its "
                f"sub-environments, got {self._options}"
            )
        observations, info = self.env.reset(seed=seeds, options=options or None)
        observations = copy.deepcopy(observations)
        self.reset_infos = unbatch_infos(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        if self._wrapped:
            self._wrap_resets(observations, list(range(self.num_envs)))
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """One step of every sub-environment, those that finish reset in it (SB3's semantics)."""
        if self._actions is None:
            raise RuntimeError("step_wait called without step_async")
        actions, self._actions = self._actions, None
        observations, rewards, terminated, truncated, info = self.env.step(actions)
        observations = copy.deepcopy(observations)
        rewards = np.array(rewards, dtype=np.float32)
        dones = np.logical_or(terminated, truncated)
        finished = [int(i) for i in np.flatnonzero(dones)]
        last: dict[int, Any] = {}  # the finished episodes' last observations
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            if finished and "final_obs" not in info:
                raise KeyError(
                    f"final_obs: {type(self.env).__name__} ended sub-environments {finished} in "
                    "SAME_STEP mode without their last observations in info['final_obs']"
                )
            infos = unbatch_infos(info, self.num_envs)
            for i in finished:  # the finished episodes' last step, not the reset
                infos[i] = unbatch_info(info.get("final_info", {}), i)
            for i in finished:
                last[i] = copy.deepcopy(info["final_obs"][i])
                reset_info = unbatch_info(info, i)
                self.reset_infos[i] = {k: v for k, v in reset_info.items() if k not in _FINAL}
        else:  # DISABLED: reset the finished ones here
            infos = unbatch_infos(info, self.num_envs)
            if finished:
                rows = list(gym.vector.utils.iterate(self.env.observation_space, observations))
                last = {i: rows[i] for i in finished}
                observations, reset_info = self.env.reset(options={"reset_mask": dones.copy()})
                observations = copy.deepcopy(observations)
                for i in finished:
                    self.reset_infos[i] = unbatch_info(reset_info, i)
        if self._wrapped:
            ends = (terminated, truncated)
            self._wrap_steps(actions, observations, rewards, ends, infos, last)
            self._wrap_resets(observations, finished)
        for i, info_i in enumerate(infos):
            if dones[i]:
                info_i["terminal_observation"] = last[i]
            info_i["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return observations, rewards, dones, infos

    def _wrap_steps(
        self,
        actions: np.ndarray,
        observations: Any,
        rewards: np.ndarray,
        ends: tuple[np.ndarray, np.ndarray],
        infos: list[dict[str, Any]],
        last: dict[int, Any],
    ) -> None:
        """The step of every sub-environment through its wrappers (in place): the wrappers see
        a finished episode's last observation, as they would around it."""
        rows = list(gym.vector.utils.iterate(self.observation_space, observations))
        for i, (replay, wrapped) in enumerate(zip(self._replays, self._wrapped, strict=True)):
            end = (bool(ends[0][i]), bool(ends[1][i]))
            replay.next = (last.get(i, rows[i]), float(rewards[i]), *end, infos[i])
            observation, rewards[i], *wrapped_end, infos[i] = wrapped.step(actions[i])
            if tuple(wrapped_end) != end:
                raise RuntimeError(
                    f"wrapper: changed the end of sub-environment {i}'s step from (terminated, "
                    f"truncated) = {end} to {tuple(wrapped_end)}: a batched environment ends "
                    "its episodes itself"
                )
            if i in last:
                last[i] = observation
            else:
                _write(observations, i, observation)

    def _wrap_resets(self, observations: Any, indices: list[int]) -> None:
        """The resets of the sub-environments ``indices`` through their wrappers (in place)."""
        rows = list(gym.vector.utils.iterate(self.observation_space, observations))
        for i in indices:
            self._replays[i].next = (rows[i], self.reset_infos[i])
            observation, self.reset_infos[i] = self._wrapped[i].reset()
            _write(observations, i, observation)

    def close(self) -> None:
        self.env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """The sub-environments' frames, from the vector environment's ``render()``."""
        if self.render_mode != "rgb_array":
            raise ValueError(
                f"render_mode: frames need 'rgb_array', the environment has {self.render_mode!r}"
            )
        frames: Sequence[Any] = self.env.render() or ()
        return list(frames)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute ``attr_name`` of the sub-environments ``indices``."""
        values = self._vector_method("get_attr")(attr_name)
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` to ``value`` in the sub-environments ``indices`` (the others are
        given back their own value: a Gymnasium vector environment sets all at once)."""
        chosen = set(self._get_indices(indices))
        if len(chosen) == self.num_envs:
            values = [value] * self.num_envs
        else:
            values = list(self._vector_method("get_attr")(attr_name))
            values = [value if i in chosen else v for i, v in enumerate(values)]
        self._vector_method("set_attr")(attr_name, values)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        """``method_name(*method_args, **method_kwargs)`` of every sub-environment: a Gymnasium
        vector environment calls all of them, so ``indices`` must name all."""
        if len(set(self._get_indices(indices))) != self.num_envs:
            raise ValueError(
                f"indices: a Gymnasium vector environment calls a method on all its "
                f"{self.num_envs} sub-environments, got {indices!r}"
            )
        return list(self._vector_method("call")(method_name, *method_args, **method_kwargs))

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """Whether the sub-environments ``indices`` are wrapped in ``wrapper_class``: by this
        adapter's ``wrapper``, or inside a vector environment with ``envs`` (SyncVectorEnv); a
        natively batched one has no Gymnasium sub-environments, hence no wrappers of its own."""
        chosen = list(self._get_indices(indices))
        own = [
            bool(self._wrapped) and env_util.is_wrapped(self._wrapped[i], wrapper_class)
            for i in chosen
        ]
        if all(own):
            return own
        base = self.env.unwrapped
        if isinstance(base, AsyncVectorEnv):
            raise TypeError(
                "env_is_wrapped: AsyncVectorEnv's sub-environments live in other processes"
            )
        envs = getattr(base, "envs", None)
        inner = [envs is not None and env_util.is_wrapped(envs[i], wrapper_class) for i in chosen]
        return [a or b for a, b in zip(own, inner, strict=True)]

    def _vector_method(self, method: str) -> Any:
        """The vector environment's ``method`` (get_attr, set_attr, call) that reaches its
        sub-environments, or an AttributeError saying it has none."""
        found = getattr(self.env, method, None)
        if found is None:
            raise AttributeError(
                f"{type(self.env).__name__} has no {method}: its sub-environments' attributes "
                "are out of reach"
            )
        return found
