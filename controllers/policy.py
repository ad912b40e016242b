"""The base every controller shares: SB3's ``PolicyPredictor`` protocol (docs/architecture.md).

A subclass implements :meth:`Policy.command`, the physical control law for *one*
observation. :meth:`Policy.predict` adds what SB3's ``evaluate_policy`` expects: single or
batched observations (arrays or dicts of arrays), normalised actions in [-1, 1] obtained by
dividing by ``action_scale`` and, where a component would exceed 1, scaling the whole vector
down so its direction is kept, and per-env memory that is reset where ``episode_start`` is
true.

Every finite observation gets a finite action or a ``ValueError`` naming the observation
(issue 12). A law that is positively homogeneous of degree 1 in its array observation
(:attr:`Policy.homogeneous`) sees an observation beyond :data:`RESCALE_ABOVE` divided by a
power of two (exact), so its normalised action is the same for every large multiple of the
observation instead of overflowing. In any other law a floating-point overflow, an invalid
operation (``inf - inf``) or a non-converging SVD while the command is computed is a
``ValueError``: the observation is outside what the law can compute in float64.
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Generic, TypeVar, overload

import numpy as np

from controllers.validate import integer, real, vector

Observation = np.ndarray | dict[str, np.ndarray]
#: The observation type of one law: an array, or a dict of arrays (a Dict observation space).
ObsT = TypeVar("ObsT", np.ndarray, dict[str, np.ndarray])

RESCALE_ABOVE = float(np.sqrt(np.finfo(float).max))
"""Largest observation entry a homogeneous law sees unscaled (about 1.3e154): squares of
larger entries overflow."""


class Policy(ABC, Generic[ObsT]):
    """A classical control law acting as an SB3 policy, for observations of type ``ObsT``.

    Args:
        action_scale: physical units per unit of normalised action, a scalar or one value
            per action component (the environment's ``action_scale``).
        observation_shape: shape of one observation, or a dict of shapes for a Dict
            observation; used to tell single from batched input and to reject wrong shapes.
        action_size: length of the action; when given, a vector ``action_scale`` must have it.

    Raises:
        TypeError, ValueError: ``action_scale`` is not a positive finite scalar or vector (of
            length ``action_size``), named in the message (:mod:`controllers.validate`).
    """

    #: ``command(c y) = c command(y)`` for every ``c > 0`` and array observation ``y`` (a
    #: linear law, or the min-norm point of a hull linear in ``y``): huge observations are
    #: rescaled (module docstring) instead of failing.
    homogeneous: ClassVar[bool] = False

    def __init__(
        self,
        action_scale: float | np.ndarray,
        observation_shape: tuple[int, ...] | dict[str, tuple[int, ...]],
        action_size: int | None = None,
    ) -> None:
        if action_size is not None:
            action_size = integer("action_size", action_size, 1)
        self.action_scale = _action_scale(action_scale, action_size)
        self.observation_shape = observation_shape

    # -- what a subclass provides ----------------------------------------------------------
    @abstractmethod
    def command(self, observation: ObsT, memory: Any) -> tuple[np.ndarray, Any]:
        """Physical action for one observation, and the env's updated memory."""

    def initial_memory(self) -> Any:
        """Memory of one env at the start of an episode (``None``: the law is static)."""
        return None

    # -- the SB3 protocol --------------------------------------------------------------------
    def predict(
        self,
        observation: ObsT,
        state: tuple[Any, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[Any, ...] | None]:
        """Normalised action(s) for ``observation``, SB3 ``PolicyPredictor.predict`` style.

        Returns ``(action, state)``: ``action`` has shape ``(n_envs, n_act)`` for a batched
        observation and ``(n_act,)`` for a single one; ``state`` is the per-env memory to pass
        back on the next call (``None`` for a static law).
        """
        del deterministic  # classical laws are deterministic
        n_envs, batched = self._batch_size(observation)
        if state is None or len(state) != n_envs:
            state = tuple(self.initial_memory() for _ in range(n_envs))
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).ravel().tolist()
            if len(starts) == 1:
                starts *= n_envs
            elif len(starts) != n_envs:
                raise ValueError(f"episode_start has {len(starts)} entries for {n_envs} envs")
            fresh = self.initial_memory
            state = tuple(fresh() if s else m for s, m in zip(starts, state, strict=True))
        if not batched:  # the fast path of a single observation: no per-env loop or stacking
            action, memory = self._act(observation, state[0])
            return action.astype(np.float32), None if memory is None else (memory,)
        actions, memories = [], []
        for i in range(n_envs):
            action, memory = self._act(_index(observation, i), state[i])
            actions.append(action)
            memories.append(memory)
        action = np.stack(actions).astype(np.float32)
        new_state = None if all(m is None for m in memories) else tuple(memories)
        return action, new_state

    def normalise(self, physical: np.ndarray, exponent: int = 0) -> np.ndarray:
        """Physical action ``physical * 2^exponent`` -> [-1, 1], saturating by scaling the
        whole vector (keeps direction).

        Raises:
            ValueError: the physical action is not finite (the observation was too large for
                the law).
        """
        a = np.asarray(physical, dtype=float) / self.action_scale
        peak = np.abs(a).max(initial=0.0)  # NaN if any entry is NaN
        if not math.isfinite(peak):
            raise ValueError(
                f"the observation is too large for {type(self).__name__}: the physical action "
                f"{np.asarray(physical).tolist()} / action_scale is not finite"
            )
        if exponent:  # 2^exponent a is the action: compare without forming it (may overflow)
            return a / peak if peak > np.ldexp(1.0, -exponent) else np.ldexp(a, exponent)
        return a / peak if peak > 1.0 else a

    def _act(self, observation: ObsT, memory: Any) -> tuple[np.ndarray, Any]:
        """Normalised action (float64) and updated memory for one observation."""
        if self.homogeneous:
            scaled, exponent = _rescaled(observation)
            physical, memory = self.command(scaled, memory)
            return self.normalise(physical, exponent), memory
        try:
            with np.errstate(over="raise", invalid="raise"):
                physical, memory = self.command(observation, memory)
        except (FloatingPointError, np.linalg.LinAlgError) as error:
            keys = f" ({', '.join(observation)})" if isinstance(observation, dict) else ""
            raise ValueError(
                f"the observation{keys} is too large (or too small) for "
                f"{type(self).__name__}: {error}"
            ) from error
        return self.normalise(physical), memory

    def _batch_size(self, observation: Observation) -> tuple[int, bool]:
        if isinstance(self.observation_shape, dict):
            if not isinstance(observation, dict):
                keys = list(self.observation_shape)
                raise ValueError(f"expected a dict observation with keys {keys}")
            missing = [k for k in self.observation_shape if k not in observation]
            if missing:
                raise ValueError(
                    f"dict observation is missing the key(s) {missing}; "
                    f"expected the keys {list(self.observation_shape)}"
                )
            shapes = self.observation_shape.items()
            sizes = {_check(observation[k], shape, k) for k, shape in shapes}
            if len(sizes) != 1:
                raise ValueError(f"dict observation entries disagree on the batch size: {sizes}")
            n = sizes.pop()
        else:
            n = _check(observation, self.observation_shape, "observation")
        return (1, False) if n is None else (n, True)


def env_attribute(env: Any, name: str) -> Any:
    """Public attribute ``name`` of a Gymnasium env (through wrappers) or an SB3 VecEnv."""
    if hasattr(env, "get_attr"):
        return env.get_attr(name)[0]
    return getattr(env.unwrapped, name)


def _action_scale(value: Any, size: int | None) -> np.ndarray:
    """``action_scale`` as a float array: a positive real (0-d) or a positive ``(size,)`` vector."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, numbers.Number | bool | np.bool_) or value is None:
        return np.asarray(real("action_scale", value, 0.0, low_open=True))
    scale = vector("action_scale", value, (size,), 0.0, low_open=True)
    if scale.size == 0:
        raise ValueError("action_scale must not be empty")
    return scale


def _rescaled(observation: ObsT) -> tuple[ObsT, int]:
    """``(y / 2^k, k)``: the observation ``y`` itself (``k = 0``) up to :data:`RESCALE_ABOVE`,
    beyond it divided (exactly) by the power of two ``2^k <= max |y_i| < 2^(k+1)``; a dict
    as it is (homogeneity is a property of array laws)."""
    if isinstance(observation, dict):
        return observation, 0
    y = np.asarray(observation, dtype=float)
    peak = float(np.abs(y).max(initial=0.0))
    if peak <= RESCALE_ABOVE:
        return observation, 0
    exponent = int(np.frexp(peak)[1]) - 1
    return np.ldexp(y, -exponent), exponent


def _check(x: Any, shape: tuple[int, ...], name: str) -> int | None:
    """Batch size of ``x`` for a single-item ``shape`` (None if unbatched); raise otherwise."""
    try:
        x = np.asarray(x)
    except ValueError:  # a ragged nesting of sequences
        raise ValueError(f"{name} must be an array of shape {tuple(shape)}, got {x!r}") from None
    if x.shape == tuple(shape):
        n = None
    elif x.ndim == len(shape) + 1 and x.shape[1:] == tuple(shape):
        n = x.shape[0]
    else:
        raise ValueError(
            f"{name} has shape {x.shape}; expected {tuple(shape)} or (n_envs, *{tuple(shape)})"
        )
    if x.dtype.kind not in "iuf":
        raise TypeError(f"{name} must hold real numbers, got dtype {x.dtype}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return n


@overload
def _index(observation: np.ndarray, i: int) -> np.ndarray: ...
@overload
def _index(observation: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]: ...
def _index(observation: Observation, i: int) -> Observation:
    if isinstance(observation, dict):
        return {k: np.asarray(v)[i] for k, v in observation.items()}
    return np.asarray(observation)[i]
