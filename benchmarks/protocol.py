"""What ``compare`` runs: the policies of each environment, the protocols and their jobs.

Everything per environment comes from its declaration (:data:`vsenvs.catalog.DECLARATIONS`):
the classical laws, the nominal kwargs, the robustness conditions, the error key, the quick
flag and, for a goal variant, the task it runs on. This module adds the zero-action baseline
and the shipped SB3 agents (:mod:`benchmarks.agents`), and turns a protocol (the seeds of the
nominal runs, of each condition and of the held-out plants, the environments) into
:class:`Job` values.

The held-out row (:data:`HELD_OUT`) plays one episode per seed on the nominal kwargs with
``context="test"``: each seed draws its own plant from the task's held-out set
(docs/contexts.md), so K seeds measure the policy on K plants nobody tuned or trained for
(the zero action has no such row: it never moves, so every plant gives its nominal episode).
The named conditions stay as rows of fixed plants.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks._evaluation import Job
from benchmarks.agents import shipped_agents
from controllers import Policy
from vsenvs.catalog import DECLARATIONS

__all__ = ["HELD_OUT", "POLICIES", "PROTOCOLS", "ZeroAction", "make_jobs", "protocol_of"]


class ZeroAction(Policy):
    """The do-nothing baseline: zero velocity at every step (shows what the task demands)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(np.ones(env.action_space.shape), _single_shape(env.observation_space))

    def command(self, observation: Any, memory: Any) -> tuple[np.ndarray, Any]:
        return np.zeros_like(self.action_scale), memory


def _single_shape(space: gym.Space) -> tuple[int, ...] | dict[str, tuple[int, ...]]:
    if isinstance(space, gym.spaces.Dict):
        return {k: s.shape for k, s in space.spaces.items()}
    return space.shape


#: env id -> policy name -> factory(env) -> an object with SB3's ``predict``: the classical
#: laws of its declaration (vsenvs/catalog.py), the zero action and the shipped agents. Goal
#: variants run on their task's terms and appear only when agents are shipped for them.
POLICIES: dict[str, dict[str, Callable[[gym.Env], Any]]] = {
    d.id: {**{n: p.build for n, p in d.policies.items()}, "zero action": ZeroAction}
    | shipped_agents(d.id)
    for d in DECLARATIONS.values()
    if d.kind != "goal"
} | {
    d.id: agents
    for d in DECLARATIONS.values()
    if d.kind == "goal"
    if (agents := shipped_agents(d.id))
}

#: The condition name of the held-out row: the nominal kwargs with ``context="test"``.
HELD_OUT = "held-out plants"

#: The protocols: seeds of the nominal runs, of each robustness condition and of the held-out
#: plants (one plant per seed), environments.
PROTOCOLS = {
    "quick": {
        "nominal": (0, 1),
        "condition": (0,),
        "held_out": tuple(range(4)),
        "envs": tuple(env_id for env_id in POLICIES if DECLARATIONS[env_id].quick),
    },
    "default": {
        "nominal": tuple(range(5)),
        "condition": (0, 1),
        "held_out": tuple(range(20)),
        "envs": tuple(POLICIES),
    },
    "full": {
        "nominal": tuple(range(20)),
        "condition": tuple(range(10)),
        "held_out": tuple(range(100)),
        "envs": tuple(POLICIES),
    },
}


def protocol_of(
    quick: bool = False,
    full: bool = False,
    envs: Iterable[str] | None = None,
    seeds: tuple[int, ...] | int | None = None,
    plants: int | None = None,
) -> dict[str, Any]:
    """The quick, full or default protocol, on ``envs`` if given, with ``seeds`` (a tuple, or
    N for 0..N-1) for every run if given, and ``plants`` held-out plants (seeds 0..K-1) if
    given."""
    if quick and full:
        raise ValueError("a protocol is quick or full, not both")
    protocol = dict(PROTOCOLS["quick" if quick else "full" if full else "default"])
    if envs:
        protocol["envs"] = tuple(dict.fromkeys(envs))
    if isinstance(seeds, int):
        seeds = tuple(range(seeds))
    if seeds:
        protocol |= {"nominal": seeds, "condition": seeds, "held_out": seeds}
    if plants:
        protocol["held_out"] = tuple(range(plants))
    return protocol


def make_jobs(
    protocol: dict[str, Any],
    extra: dict[str, dict[str, Any]] | None = None,
    video: Path | None = None,
) -> list[Job]:
    """One job per environment x policy x condition (nominal, the named conditions, the
    held-out plants), on the protocol's seeds.

    ``extra``: users' policies, name -> the :class:`Job` fields that build them (``factory``
    or ``agent``), and ``env_kwargs`` their envs add to every condition's (a pixel agent's
    ``obs_type``), run on every environment of the protocol. With ``video`` (a folder), each
    nominal job records its first episode there.
    """
    jobs = []
    recorded = {"video": str(video)} if video else {}
    for env_id in protocol["envs"]:
        task = DECLARATIONS[env_id].task
        key = task.error_key
        for policy, source in ({name: {} for name in POLICIES[env_id]} | (extra or {})).items():
            source = dict(source)
            nominal = {**task.nominal, **source.pop("env_kwargs", {})}
            seeds = protocol["nominal"]
            jobs.append(
                Job(env_id, policy, seeds, env_kwargs=nominal, error_key=key, **source, **recorded)
            )
            for name, condition in task.conditions.items():
                seeds, kwargs = protocol["condition"], {**nominal, **condition.kwargs}
                jobs.append(
                    Job(env_id, policy, seeds, name, kwargs, condition.wrappers, key, **source)
                )
            if POLICIES[env_id].get(policy) is ZeroAction:
                continue  # it never moves: on every plant its episode is the nominal one
            held_out = {**nominal, "context": "test"}
            jobs.append(
                Job(env_id, policy, protocol["held_out"], HELD_OUT, held_out, (), key, **source)
            )
    return jobs
