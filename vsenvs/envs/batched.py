"""Native batched vector environments: N copies of a task advanced by array operations.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)`` builds a
:class:`BatchedServoEnv` for an ID whose declaration names a ``vector_entry_point``
(docs/vector.md). The batch holds N single environments built with the same kwargs (so
validation, spaces, contexts and starts are theirs) and splits the work between them:

* a **reset** of copy i is the single environment's own ``reset`` (its seed, named streams,
  context, start and the channel's first frame), then :meth:`BatchedServoEnv._load` copies
  what the steps need into the batch arrays;
* a **step** is the task's :meth:`BatchedServoEnv._advance` over all copies at once: the
  same plant, sensor and task functions the single environment calls, on arrays with a
  leading batch axis, and each copy's own noise and dropout streams (so a seeded batch gives
  the episodes of N single environments with those seeds; tests/test_vector.py).

Around it the template does what Gymnasium's ``SyncVectorEnv`` does for ``gym.make``'s
environments: actions validated like the single environment's (a wrong shape, NaN or inf is a
``ValueError``) and clipped, ``TimeLimit``'s truncation at ``max_episode_steps``, the
autoreset of ``autoreset_mode`` (``NEXT_STEP``, Gymnasium's default, or ``SAME_STEP`` with
``info["final_obs"]`` and ``info["final_info"]``), declared in ``metadata``, and ``info`` as
arrays with ``_key`` masks. Batched environments observe states only and do not render
(``render_mode`` must be None; ``obs_type="state"``).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, create_empty_array

from vsenvs.envs.base import ServoEnv, checked_actions, project

__all__ = ["AUTORESET_MODES", "BatchedServoEnv"]

#: The autoreset modes a batched environment offers.
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


class BatchedServoEnv(VectorEnv):
    """N copies of one :class:`~vsenvs.envs.base.ServoEnv` task stepped together (module
    docstring).

    Args:
        num_envs: N, at least 1.
        max_episode_steps: the time limit of each copy's episodes (None: none).
        autoreset_mode: one of :data:`AUTORESET_MODES` (or its value string).
        **kwargs: the single environment's (each copy is ``TASK(**kwargs)``); a kwarg of
            :attr:`BATCHED` at another value is a ``ValueError`` (that configuration is not
            batched: ``vectorization_mode="sync"`` vectorizes it).
    """

    #: The single environment a copy is (its class).
    TASK: Callable[..., ServoEnv]
    #: The kwargs the batch needs at these values (their defaults here).
    BATCHED: Mapping[str, str] = {}

    def __init__(
        self,
        num_envs: int,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        name = getattr(self.TASK, "__name__", "task")
        for key, batched in self.BATCHED.items():
            if kwargs.get(key, batched) != batched:
                raise ValueError(
                    f"the batched {name} needs {key}={batched!r}, got {kwargs[key]!r}: use "
                    "gym.make_vec(..., vectorization_mode='sync') for the others"
                )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        modes = {mode.value: mode for mode in AUTORESET_MODES}
        mode = autoreset_mode.value if isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode not in modes:
            raise ValueError(f"autoreset_mode must be one of {list(modes)}, got {autoreset_mode!r}")
        self.autoreset_mode = modes[mode]
        self.copies: Sequence[ServoEnv] = [self.TASK(**kwargs) for _ in range(int(num_envs))]
        single = self.copies[0]
        if single.render_mode is not None or single.obs_type != "state":
            raise ValueError(
                f"{type(self).__name__} observes states and does not render: render_mode must "
                "be None and obs_type 'state' (use vectorization_mode='sync' for the others)"
            )
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {
            **single.metadata,
            "render_modes": [],
            "autoreset_mode": self.autoreset_mode,
        }
        self.render_mode = None
        names = single.context_space.names
        #: Each copy's context (feature arrays), its normalised form, its ``noise`` stream.
        self.context = {name: np.zeros(self.num_envs) for name in names}
        self.context_observation = np.zeros((self.num_envs, len(names)), dtype=np.float32)
        self._noise: list[np.random.Generator | None] = [None] * self.num_envs
        self._elapsed = np.zeros(self.num_envs, dtype=int)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._observation: Any = None  # the last batch of observations (None: before a reset)

    # -- hooks a task implements -------------------------------------------------------------
    @abstractmethod
    def _load(self, i: int) -> None:
        """Copy the state of copy ``i``, just reset, into the batch arrays (its context and
        ``noise`` stream are loaded)."""

    @abstractmethod
    def _advance(
        self, actions: np.ndarray, clipped: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every copy: the actions ``(N, d)`` clipped to [-1, 1] and whether each
        was clipped; returns ``(observation, reward (N,), terminated (N,), info)``, ``info``
        as arrays over the batch (every copy has every key)."""

    # -- the VectorEnv API -------------------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the copies (all, or ``options["reset_mask"]``'s): seeds as ``SyncVectorEnv``'s
        (``seed + i``, or one per copy); any other option is the single environment's error."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (
            isinstance(mask, np.ndarray) and mask.dtype == bool and mask.shape == (self.num_envs,)
        ):
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)"
            )
        elif self._observation is None and not mask.all():
            raise ValueError("the first reset must reset every copy (no reset_mask)")
        seeds = _seeds(seed, self.num_envs)
        if self._observation is None:
            self._observation = create_empty_array(self.single_observation_space, self.num_envs)
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask).tolist():
            infos = self._add_info(infos, self._reset_copy(i, seeds[i], options or None), i)
        self._autoreset[mask] = False
        return _copy(self._observation), infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._observation is None:
            raise RuntimeError(f"{type(self).__name__}.step() before the first reset()")
        actions, clipped = self._validate(actions)
        observation, reward, terminated, info = self._advance(actions, clipped)
        self._observation = observation
        reward, terminated = np.array(reward, dtype=float), np.array(terminated, dtype=bool)
        infos = _masked(info, ~self._autoreset)
        self._elapsed += 1
        limit = self.max_episode_steps
        truncated = self._elapsed >= limit if limit is not None else np.zeros(self.num_envs, bool)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            for i in np.flatnonzero(self._autoreset).tolist():
                infos = self._add_info(infos, self._reset_copy(i, None, None), i)
                reward[i], terminated[i], truncated[i] = 0.0, False, False
            self._autoreset = terminated | truncated
        else:
            for i in np.flatnonzero(terminated | truncated).tolist():
                final = {"final_obs": _entry(observation, i), "final_info": _item(info, i)}
                infos = self._add_info(infos, final, i)
                infos = self._add_info(infos, self._reset_copy(i, None, None), i)
        return _copy(self._observation), reward, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        for copy in self.copies:
            copy.close()

    # -- helpers -----------------------------------------------------------------------------
    def _reset_copy(self, i: int, seed: int | None, options: dict[str, Any] | None) -> dict:
        """Reset copy ``i`` (its observation written into the batch's); its reset ``info``."""
        env = self.copies[i]
        observation, info = env.reset(seed=seed, options=options)
        _put(self._observation, i, observation)
        for name, value in (env.context or {}).items():
            self.context[name][i] = value
        if env.context_visible:
            self.context_observation[i] = env.context_observation
        self._noise[i] = env.spawned.noise
        self._load(i)
        self._elapsed[i] = 0
        return info

    def _validate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(actions clipped to [-1, 1], which rows were clipped)``: the single environment's
        check (:func:`~vsenvs.envs.base.checked_actions`) on the batch."""
        return checked_actions(actions, self.action_space.shape)

    def _project(self, observation: Any) -> Any:
        """A batch of observations clipped into the single observation space (its dtype)."""
        return project(self.single_observation_space, observation)


def _put(batch: Any, i: int, observation: Any) -> None:
    """Write one copy's ``observation`` into row ``i`` of the ``batch`` (a Dict's per key)."""
    if isinstance(batch, dict):
        for key, value in observation.items():
            batch[key][i] = value
    else:
        batch[i] = observation


def _entry(batch: Any, i: int) -> Any:
    """Row ``i`` of the ``batch`` (a copy)."""
    if isinstance(batch, dict):
        return {key: value[i].copy() for key, value in batch.items()}
    return batch[i].copy()


def _copy(batch: Any) -> Any:
    """A copy the caller may keep (the batch arrays are reused by the next step)."""
    if isinstance(batch, dict):
        return {key: value.copy() for key, value in batch.items()}
    return batch.copy()


def _seeds(seed: int | Sequence[int | None] | None, num: int) -> list[int | None]:
    if seed is None:
        return [None] * num
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(num)]
    seeds = list(seed)  # type: ignore[arg-type]
    if len(seeds) != num:
        raise ValueError(f"reset got {len(seeds)} seeds for {num} copies")
    return seeds


def _masked(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """The batched ``info`` with a ``_key`` mask per key (nested dicts alike); entries of
    copies outside ``mask`` are zero, as ``SyncVectorEnv`` leaves them."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = _masked(value, mask)
        else:
            out[key] = (
                value if mask.all() else np.where(_along(mask, value), value, value.dtype.type(0))
            )
        out[f"_{key}"] = mask.copy()
    return out


def _along(mask: np.ndarray, value: np.ndarray) -> np.ndarray:
    return mask.reshape(mask.shape + (1,) * (value.ndim - 1))


def _item(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Copy ``i``'s ``info`` as a single environment reports it."""
    return {
        key: _item(value, i) if isinstance(value, dict) else _scalar(value[i])
        for key, value in info.items()
    }


def _scalar(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value.copy()
