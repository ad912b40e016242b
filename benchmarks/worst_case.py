"""The search for the worst plant of a context box: one seeded episode per context, scored
by its time to tolerance (on a task that holds its target, the time from which it stayed
on target; a failure scores worse than any success), differential evolution over
the box normalised to [-1, 1] within an episode budget. Used by ``python -m benchmarks robust``
(its docstring says how the search is set up).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks.envelopes import Envelope, envelope_for
from vsenvs.catalog import DECLARATIONS, episode_success
from vsenvs.contexts import ContextSpace, Feature

#: A failed episode scores its time limit times ``1 + FAIL_PENALTY``: worse than any success.
FAIL_PENALTY = 0.1
#: Each feature is rounded to this fraction of its range before it is played.
RESOLUTION = 1e-4


def env_kwargs(env_id: str) -> dict[str, Any]:
    """The kwargs of the searched environment: the comparison's nominal ones with the fast
    sensor the agents train on (``Declaration.nominal`` and ``train_kwargs``)."""
    d = DECLARATIONS[env_id]
    return {**d.nominal, **d.train_kwargs}


def free_features(space: ContextSpace) -> tuple[Feature, ...]:
    """The features the search moves: those whose range is more than one point."""
    return tuple(f for f in space.features if f.high > f.low)


def context_of(x: np.ndarray, features: tuple[Feature, ...]) -> dict[str, float]:
    """The context at the normalised point ``x`` in [-1, 1]^d, each feature rounded to
    :data:`RESOLUTION` of its range (and kept inside it), so its printed value replays it."""
    out = {}
    for xi, f in zip(x, features, strict=True):
        width = f.high - f.low
        decimals = max(0, math.ceil(-math.log10(RESOLUTION * width)))
        value = round(f.low + (float(xi) + 1.0) * 0.5 * width, decimals)
        out[f.name] = float(min(max(value, f.low), f.high))
    return out


def normalised(context: dict[str, float], features: tuple[Feature, ...]) -> np.ndarray:
    """The inverse of :func:`context_of` (without the rounding)."""
    return np.array([2.0 * (context[f.name] - f.low) / (f.high - f.low) - 1.0 for f in features])


@dataclass
class Episode:
    """One seeded episode in one context."""

    context: dict[str, float]
    outcome: str  # "success", "time limit", "off target at the end", "terminated", "error: ..."
    steps: int
    time_to_tolerance: float | None
    objective: float
    envelope: dict[str, Any] | None = None


def play(
    env_id: str,
    context: dict[str, float],
    policy: Any,
    seed: int,
    envelope: Callable[[], Envelope] | None = None,
) -> Episode:
    """The episode ``reset(seed=seed)`` of ``gym.make(env_id, context=context, **env_kwargs)``
    under ``policy``, its time to tolerance, objective and envelope. Its success is the task's
    rule (:func:`vsenvs.catalog.episode_success`): a tracking task that holds its target
    must still be on target at the last step, and its time is then the time from which it
    stayed on target, as in ``compare``."""
    env = gym.make(env_id, context=context, **env_kwargs(env_id))
    period = float(env.unwrapped.control_period)
    limit = env.spec.max_episode_steps * period
    check = envelope() if envelope else None
    obs, info = env.reset(seed=seed)
    if check:
        check.start(info)
    state, start, on_target, outcome = None, np.ones(1, dtype=bool), [], "time limit"
    terminated = False
    while True:
        try:
            action, state = policy.predict(obs, state, episode_start=start, deterministic=True)
        except (ValueError, np.linalg.LinAlgError) as error:  # e.g. a singular observation
            outcome, terminated = f"error: {error}", True
            break
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, info = env.step(action)
        on_target.append(bool(info["is_success"]))
        if check:
            check.step(info)
        if terminated or truncated:
            outcome = "terminated" if terminated else outcome
            break
    env.close()
    rule = DECLARATIONS[env_id].task.success
    first = episode_success(rule, on_target, terminated)
    if first is not None:
        outcome = "success"
    elif outcome == "time limit" and any(on_target):
        outcome = "off target at the end"
    time_s = None if first is None else (first + 1) * period
    objective = time_s if time_s is not None else limit * (1.0 + FAIL_PENALTY)
    return Episode(
        context=context,
        outcome=outcome,
        steps=len(on_target),
        time_to_tolerance=time_s,
        objective=objective,
        envelope=check.result(first is not None, time_s) if check else None,
    )


class BudgetSpent(Exception):
    """Raised by the objective once the budget is played: ends the search."""


@dataclass
class Search:
    """The worst-case search of one policy on one ID."""

    env_id: str
    policy: str
    budget: int
    seed: int
    episodes: list[Episode] = field(default_factory=list)
    quiet: Episode | None = None  # the worst context replayed with the noise features off
    seconds: float = 0.0

    @property
    def worst(self) -> Episode:
        return max(self.episodes, key=lambda e: e.objective)  # the first of equal ones

    @property
    def nominal(self) -> Episode:
        return self.episodes[0]


def population_plan(budget: int, dims: int) -> tuple[int, int]:
    """``(population size, generations)`` of at most ``budget`` episodes: a population of
    ``2 dims`` (at least SciPy's 5, at most a third of the budget), as many generations as
    the rest of the budget pays for."""
    size = max(5, min(2 * dims, budget // 3))
    return size, budget // size - 1


def search(
    env_id: str,
    name: str,
    factory: Callable[[gym.Env], Any],
    budget: int,
    seed: int,
    bar: tqdm | None = None,
) -> Search:
    """Differential evolution over the normalised context box of ``env_id`` for ``name``'s
    slowest episode, at most ``budget`` episodes (``budget >= 5``)."""
    if budget < 5:
        raise ValueError(
            f"budget must be >= 5 episodes (differential evolution's population), got {budget}"
        )
    env = gym.make(env_id, **env_kwargs(env_id))
    space = env.unwrapped.context_space
    policy = factory(env)  # from the set, not the sample: one law for every context
    envelope = envelope_for(policy, env)
    env.close()
    features = free_features(space)
    result = Search(env_id, name, budget, seed)
    clock = time.perf_counter()

    def objective(x: np.ndarray) -> float:
        if len(result.episodes) >= budget:
            raise BudgetSpent
        episode = play(env_id, context_of(x, features), policy, seed, envelope)
        result.episodes.append(episode)
        if bar is not None:
            bar.update()
        return -episode.objective

    nominal = normalised(space.nominal(), features)
    if not features:  # nothing to search: the one plant
        objective(nominal)
    else:
        size, generations = population_plan(budget, len(features))
        sampler = qmc.LatinHypercube(d=len(features), seed=np.random.default_rng(seed))
        init = 2.0 * sampler.random(size) - 1.0
        init[0] = nominal
        with contextlib.suppress(BudgetSpent):
            differential_evolution(
                objective,
                [(-1.0, 1.0)] * len(features),
                maxiter=generations,
                popsize=size,
                init=init,
                seed=seed,
                polish=False,
                tol=0.0,
            )
    off = DECLARATIONS[env_id].noise_off
    quiet = {k: float(off.get(k, v)) for k, v in result.worst.context.items()}
    result.quiet = play(env_id, quiet, policy, seed, envelope)
    result.seconds = time.perf_counter() - clock
    return result
