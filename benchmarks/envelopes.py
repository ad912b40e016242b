"""What each classical law guarantees of one episode, checked along it.

* ``PBVSMFPT`` (paper 000, Remark 1, Eq. (34)): ``|y(t)| <= |y0| exp(-eta mu0^2 t)`` with the
  certified ``mu0`` of the bounds the controller is told, so the tolerance is reached by
  ``t* = ln(|y0| / min(tolerance)) / (eta mu0^2)`` (one period later for the sampled loop).
* ``IBVSLyapunovGain`` (paper 002, Prop. 3) and ``CableMFPT`` (paper 001, Thm. 1):
  ``V = |e|^2`` of the true error never increases, up to rounding (:data:`ROUNDING`).

The theorems are about a fixed target: on a task whose target keeps moving (success rule
``"held"``, :attr:`vsenvs.catalog.Declaration.success`) no law has an envelope.

Used by ``python -m benchmarks robust`` on the worst episode it finds.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from controllers import PBVSMFPT, CableMFPT, IBVSLyapunovGain
from vsenvs.catalog import DECLARATIONS

#: Relative rounding allowed in "V never increases": ``V_{k+1} <= V_k (1 + ROUNDING)``.
ROUNDING = 1e-9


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
    curve at the samples up to the first on target (above 1: the curve itself is crossed; past
    the tolerance the noise floor crosses any decaying curve, and the remark says nothing)."""

    def __init__(self, rate: float, tolerance: float, period: float) -> None:
        super().__init__("Remark 1 (000)")
        self.rate, self.tolerance, self.period = rate, tolerance, period

    def start(self, info: dict[str, Any]) -> None:
        self.y0 = float(np.linalg.norm(info["error_true"]))
        self.k, self.ratio, self.reached = 0, 1.0, False

    def step(self, info: dict[str, Any]) -> None:
        if self.reached:
            return
        self.k += 1
        curve = self.y0 * math.exp(-self.rate * self.k * self.period)
        self.ratio = max(self.ratio, float(np.linalg.norm(info["error_true"])) / curve)
        self.reached = bool(info["is_success"])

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
    """A fresh envelope per episode for the laws with a guarantee, else ``None`` (also on a
    task whose target keeps moving, which every guarantee excludes)."""
    base = env.unwrapped
    if env.spec is not None and DECLARATIONS[env.spec.id].task.success == "held":
        return None
    if isinstance(policy, PBVSMFPT) and policy.guaranteed_rate is not None:
        rate, tol, period = policy.guaranteed_rate, min(base.tolerance), base.control_period
        return lambda: CertifiedTime(rate, tol, period)
    if isinstance(policy, IBVSLyapunovGain):
        return lambda: Monotone("Prop. 3 (002)")
    if isinstance(policy, CableMFPT):
        return lambda: Monotone("Thm. 1 (001)")
    return None
