"""``python -m benchmarks robust``: the worst plant of the context box per policy, and its envelope.

For each policy (default: the classical laws of the regulation tasks) a search over the task's
context box (docs/contexts.md) looks for the plant on which one seeded episode takes longest to
reach the tolerance: SciPy's ``differential_evolution`` over the box normalised to [-1, 1]
(``seed`` = ``--seed``, ``polish=False``), its population and generations set so that at most
``--budget`` episodes run; a counter stops the search at the budget in any case, and the search
also ends, as SciPy's does with ``tol=0``, once the whole population scores the same (e.g. every
member fails: nothing is worse). The objective of a context is the time to tolerance (s) of the
episode ``reset(seed=--seed)`` of ``gym.make(id, context=...)`` with the fast sensor the agents
train on; an episode without success (time limit, or terminated without success) scores the
time limit plus 10 % (:data:`FAIL_PENALTY`), the worst value. The first member of the initial
population is the nominal plant, so the worst case found is at least as slow as the nominal
one. Every context is rounded before it is played, so the printed dict replays the episode
exactly.

Beside the worst case, the envelope of the laws with a guarantee, on the worst episode:

* ``PBVSMFPT`` (paper 000, Remark 1, Eq. (34)): ``|y(t)| <= |y0| exp(-eta mu0^2 t)`` with the
  certified ``mu0`` of the bounds the controller is told, so the tolerance is reached by
  ``t* = ln(|y0| / min(tolerance)) / (eta mu0^2)`` (one period later for the sampled loop);
  inside if the episode succeeded by then.
* ``IBVSLyapunovGain`` (paper 002, Prop. 3) and ``CableMFPT`` (paper 001, Thm. 1):
  ``V = |e|^2`` of the true error never increases; the largest step increase of ``V`` is
  reported, inside if it is at most rounding (1e-9 of ``V``, :data:`ROUNDING`).

The theorems assume what the simulation may break (measurement noise, intrinsics error,
saturation, the sampled loop, ball dynamics): a worst case outside its envelope is reported as
found, with how many of the searched episodes were outside too, and the worst context is
replayed once more (beyond the budget) with its noise features off (``Declaration.noise_off``),
which tells a noise-made violation from one of the other features. Prints one Markdown table
(stdout only the result; progress on stderr) and writes ``robust.md`` and ``robust.json``
under ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks import command_parser, integer_at_least
from benchmarks._files import write_text
from benchmarks._provenance import provenance
from controllers import PBVSMFPT, CableMFPT, IBVSLyapunovGain
from vsenvs.catalog import DECLARATIONS
from vsenvs.contexts import ContextSpace, Feature

#: Episodes per policy by default: the default run (7 laws) takes a few minutes on 2 cores.
DEFAULT_BUDGET = 40
#: A failed episode scores its time limit times ``1 + FAIL_PENALTY``: worse than any success.
FAIL_PENALTY = 0.1
#: Relative rounding allowed in "V never increases": ``V_{k+1} <= V_k (1 + ROUNDING)``.
ROUNDING = 1e-9
#: Each feature is rounded to this fraction of its range before it is played.
RESOLUTION = 1e-4
#: IDs the command searches: every ID with classical policies (the goal variants have none).
SEARCHABLE = tuple(d.id for d in DECLARATIONS.values() if d.policies)
#: The default IDs: the regulation tasks.
REGULATION = tuple(d.id for d in DECLARATIONS.values() if d.policies and d.kind == "regulation")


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


# -- envelopes ---------------------------------------------------------------------------------
class Envelope(ABC):
    """What a law guarantees of one episode, checked along it: :meth:`start` with the reset's
    info, :meth:`step` with every step's, :meth:`result` at the end."""

    def __init__(self, name: str) -> None:
        self.name = name  # the theorem, shown beside the numbers

    @abstractmethod
    def start(self, info: dict[str, Any]) -> None:
        """Read the reset's ``info``."""

    @abstractmethod
    def step(self, info: dict[str, Any]) -> None:
        """Read a step's ``info``."""

    @abstractmethod
    def result(self, success: bool, time_s: float | None) -> dict[str, Any]:
        """The numbers, ``"inside"`` and a one-line ``"text"``."""


class CertifiedTime(Envelope):
    """Remark 1 of paper 000: ``|y(t)| <= |y0| exp(-eta mu0^2 t)``, so the true error reaches
    ``min(tolerance)`` by ``t* = ln(|y0| / min(tolerance)) / (eta mu0^2)`` and the sampled loop
    succeeds by ``t* + T`` (inside or not). Also reported: the largest ratio of ``|y_k|`` to the
    curve at the samples (above 1: the curve itself is crossed)."""

    def __init__(self, rate: float, tolerance: float, period: float) -> None:
        super().__init__("Remark 1 (000)")
        self.rate, self.tolerance, self.period = rate, tolerance, period

    def start(self, info: dict[str, Any]) -> None:
        self.y0 = float(np.linalg.norm(info["error_true"]))
        self.k, self.ratio = 0, 1.0

    def step(self, info: dict[str, Any]) -> None:
        self.k += 1
        curve = self.y0 * math.exp(-self.rate * self.k * self.period)
        self.ratio = max(self.ratio, float(np.linalg.norm(info["error_true"])) / curve)

    def result(self, success: bool, time_s: float | None) -> dict[str, Any]:
        bound = max(0.0, math.log(self.y0 / self.tolerance)) / self.rate
        inside = success and time_s is not None and time_s <= bound + self.period * (1 + 1e-9)
        return {
            "theorem": self.name,
            "y0": self.y0,
            "rate_per_s": self.rate,
            "bound_s": bound,
            "max_ratio_to_curve": self.ratio,
            "inside": bool(inside),
            "text": f"{self.name}: t <= {bound:.2f} s (|y0| {self.y0:.3g}, "
            f"eta mu0^2 {self.rate:.3g}/s; max |y|/curve {self.ratio:.2f})",
        }


class Monotone(Envelope):
    """Prop. 3 of paper 002 / Thm. 1 of paper 001: ``V = |e_true|^2`` never increases."""

    def start(self, info: dict[str, Any]) -> None:
        self.v = float(np.sum(np.square(info["error_true"])))
        self.k = 0
        self.worst = (-math.inf, 0, math.nan)  # (increase of V, step, V before it)

    def step(self, info: dict[str, Any]) -> None:
        v = float(np.sum(np.square(info["error_true"])))
        self.k += 1
        if v - self.v > self.worst[0]:
            self.worst = (v - self.v, self.k, self.v)
        self.v = v

    def result(self, success: bool, time_s: float | None) -> dict[str, Any]:
        increase, k, before = self.worst
        return {
            "theorem": self.name,
            "max_increase": increase,
            "at_step": k,
            "v_before": before,
            "inside": bool(increase <= ROUNDING * before),
            "text": f"{self.name}: max dV {increase:.3g} m^2 at step {k} (V {before:.3g} m^2)",
        }


def envelope_for(policy: Any, env: gym.Env) -> Callable[[], Envelope] | None:
    """A fresh envelope per episode for the laws with a guarantee, else ``None``."""
    base = env.unwrapped
    if isinstance(policy, PBVSMFPT) and policy.guaranteed_rate is not None:
        rate, tol, period = policy.guaranteed_rate, min(base.tolerance), base.control_period
        return lambda: CertifiedTime(rate, tol, period)
    if isinstance(policy, IBVSLyapunovGain):
        return lambda: Monotone("Prop. 3 (002)")
    if isinstance(policy, CableMFPT):
        return lambda: Monotone("Thm. 1 (001)")
    return None


# -- episodes and the search -------------------------------------------------------------------
@dataclass
class Episode:
    """One seeded episode in one context."""

    context: dict[str, float]
    outcome: str  # "success", "time limit", "terminated" or "error: ..."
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
    under ``policy``, its time to tolerance, objective and envelope."""
    env = gym.make(env_id, context=context, **env_kwargs(env_id))
    period = float(env.unwrapped.control_period)
    limit = env.spec.max_episode_steps * period
    check = envelope() if envelope else None
    obs, info = env.reset(seed=seed)
    if check:
        check.start(info)
    state, start, steps, first, outcome = None, np.ones(1, dtype=bool), 0, None, "time limit"
    while True:
        try:
            action, state = policy.predict(obs, state, episode_start=start, deterministic=True)
        except (ValueError, np.linalg.LinAlgError) as error:  # e.g. a singular observation
            outcome = f"error: {error}"
            break
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if check:
            check.step(info)
        if first is None and info["is_success"]:
            first = steps
        if terminated or truncated:
            outcome = "terminated" if terminated else outcome
            break
    env.close()
    if first is not None:
        outcome = "success"
    time_s = None if first is None else first * period
    objective = time_s if time_s is not None else limit * (1.0 + FAIL_PENALTY)
    return Episode(
        context=context,
        outcome=outcome,
        steps=steps,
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


# -- policies ----------------------------------------------------------------------------------
def policies_of(env_id: str, names: list[str] | None) -> dict[str, Callable[[gym.Env], Any]]:
    """``env_id``'s policies named in ``names`` (classical laws of the catalog, or shipped SB3
    agents), or all its classical laws."""
    laws = {n: spec.build for n, spec in DECLARATIONS[env_id].policies.items()}
    if names is None:
        return laws
    chosen = {n: laws[n] for n in names if n in laws}
    if any(n not in laws for n in names):
        from benchmarks.agents import shipped_agents  # SB3 and torch only when asked for

        agents = shipped_agents(env_id)
        chosen |= {n: agents[n] for n in names if n in agents}
    return chosen


# -- output ------------------------------------------------------------------------------------
def _time(episode: Episode) -> str:
    if episode.time_to_tolerance is None:
        return f"FAIL ({episode.outcome})"
    return f"{episode.time_to_tolerance:.2f}"


def table(searches: list[Search], seed: int) -> str:
    """Markdown: one row per searched policy."""
    lines = [
        "| env | policy | episodes | nominal (s) | worst (s) | worst context | envelope "
        "(worst episode) | inside | searched episodes outside | worst, noise off (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in searches:
        worst = s.worst
        if worst.envelope is None:
            envelope, inside, outside = "—", "—", "—"
        else:
            envelope = worst.envelope["text"]
            inside = "inside" if worst.envelope["inside"] else "**OUTSIDE**"
            n = sum(not e.envelope["inside"] for e in s.episodes)
            outside = f"{n}/{len(s.episodes)}"
        quiet = _time(s.quiet) if s.quiet else "—"
        if s.quiet and s.quiet.envelope is not None:
            quiet += ", " + ("inside" if s.quiet.envelope["inside"] else "outside")
        context = "{" + ", ".join(f"{k!r}: {v!r}" for k, v in worst.context.items()) + "}"
        lines.append(
            f"| {s.env_id.removeprefix('vsenvs/')} | {s.policy} | {len(s.episodes)} | "
            f"{_time(s.nominal)} | {_time(worst)} | `{context}` | {envelope} | {inside} | "
            f"{outside} | {quiet} |"
        )
    kwargs = sorted({(s.env_id, repr(env_kwargs(s.env_id))) for s in searches})
    lines += [
        "",
        f"Replay a worst case: `env = gym.make(ID, context=CONTEXT, **KWARGS)`, "
        f"`env.reset(seed={seed})`, the policy from `ID`'s catalog entry; KWARGS:",
        "",
        *(f"* {env_id}: `{k}`" for env_id, k in kwargs),
    ]
    return "\n".join(lines) + "\n"


def record(
    searches: list[Search], argv: list[str], args: argparse.Namespace, seconds: float
) -> dict[str, Any]:
    """The JSON record: command, provenance, and per search every episode played."""
    return {
        "command": " ".join(["python -m benchmarks robust", *argv]),
        "seed": args.seed,
        "budget": args.budget,
        "fail_penalty": FAIL_PENALTY,
        "seconds": seconds,
        "provenance": provenance(),
        "searches": [
            {
                "env_id": s.env_id,
                "policy": s.policy,
                "env_kwargs": env_kwargs(s.env_id),
                "episodes": len(s.episodes),
                "seconds": s.seconds,
                "worst": asdict(s.worst),
                "nominal": asdict(s.nominal),
                "worst_noise_off": asdict(s.quiet) if s.quiet else None,
                "played": [asdict(e) for e in s.episodes],
            }
            for s in searches
        ],
    }


def main(argv: list[str]) -> int:
    parser = command_parser("robust", __doc__)
    parser.add_argument(
        "--env",
        nargs="+",
        choices=SEARCHABLE,
        default=None,
        metavar="ID",
        help=f"IDs to search (default: the regulation tasks, {', '.join(REGULATION)})",
    )
    parser.add_argument(
        "--policy",
        nargs="+",
        default=None,
        metavar="NAME",
        help="policies to search, by their catalog or shipped-agent name (default: every "
        "classical law of each ID)",
    )
    parser.add_argument(
        "--budget",
        type=integer_at_least(5),
        default=DEFAULT_BUDGET,
        help=f"episodes per policy, >= 5 (default {DEFAULT_BUDGET})",
    )
    parser.add_argument(
        "--seed", type=integer_at_least(0), default=0, help="search and episode seed"
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    args = parser.parse_args(argv)
    env_ids = args.env or list(REGULATION)
    plan = {env_id: policies_of(env_id, args.policy) for env_id in env_ids}
    if args.policy is not None:
        found = {n for chosen in plan.values() for n in chosen}
        missing = [n for n in args.policy if n not in found]
        if missing:
            known = sorted({n for e in env_ids for n in DECLARATIONS[e].policies})
            parser.error(
                f"argument --policy: {missing} is no policy of {env_ids}; "
                f"the classical laws are {known}"
            )
    clock = time.perf_counter()
    searches = []
    total = args.budget * sum(len(chosen) for chosen in plan.values())
    with (
        tqdm(total=total, desc="episodes", unit="ep") as bar,
        contextlib.redirect_stdout(sys.stderr),
    ):
        for env_id, chosen in plan.items():
            for name, factory in chosen.items():
                bar.set_postfix_str(f"{env_id.removeprefix('vsenvs/')} {name}")
                searches.append(search(env_id, name, factory, args.budget, args.seed, bar))
    seconds = time.perf_counter() - clock
    text = (
        f"## Worst plant per policy (seed {args.seed}, at most {args.budget} episodes each, "
        f"{seconds:.0f} s)\n\n"
    )
    text += table(searches, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "robust.md", text)
    write_text(
        args.out / "robust.json", json.dumps(record(searches, argv, args, seconds), indent=1)
    )
    print(text)
    print(f"wrote {args.out / 'robust.md'} and {args.out / 'robust.json'}")
    return 0
