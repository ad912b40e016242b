"""Sampled-data IBVS with 3-D features (paper 002, docs/paper002.md §3): the model and the two laws.

Features are 3-D points in the camera frame, ``s = (s_1, ..., s_n)`` (m), the error is
``e = s - s*``, the input the camera body twist ``nu = (v, w)`` (m/s, rad/s) held for ``T`` (s).
The pure functions give the exact sampled-data model (Eqs. (6), (21), (38)), the undesired
equilibria (Eq. (27)), the landing function (Eq. (60)) and the Lyapunov gain (Eq. (75));
:class:`IBVSLyapunovGain` (Prop. 3) and :class:`IBVSClassic` (Eq. (25), constant gain) are the
policies. Both read ``features``, ``target`` and ``velocity_limits`` from a Dict observation.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any, NamedTuple, TypeVar

import numpy as np

from controllers.geometry import exp_so3, hat, norm, principal_axes
from controllers.policy import Policy, env_attribute
from controllers.validate import boolean, choice, full_rank, integer, real

__all__ = [
    "EquilibriumAxes",
    "IBVSClassic",
    "IBVSLyapunovGain",
    "ProjectedError",
    "equilibrium_axes",
    "interaction_matrix",
    "landing_function",
    "landing_guideline",
    "lyapunov_gain",
    "project_error",
    "quintic",
    "sampled_input_matrix",
    "sampled_step",
    "undesired_equilibrium",
    "velocity_limit_gain",
]


def _points(s: np.ndarray, name: str = "s") -> np.ndarray:
    """``s`` as an (n, 3) array of finite points; raise ValueError otherwise."""
    pts = np.asarray(s, dtype=float)
    if pts.ndim == 1:
        if pts.size % 3 or pts.size == 0:
            raise ValueError(f"{name} must hold 3n coordinates, got shape {pts.shape}")
        pts = pts.reshape(-1, 3)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
        raise ValueError(f"{name} must have shape (3n,) or (n, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name} contains NaN or inf")
    return pts


def interaction_matrix(s: np.ndarray) -> np.ndarray:
    """Interaction matrix ``L(s)`` (3n, 6) of 3-D point features, paper 002 Eq. (6).

    Block row i is ``[-I_3, [s_i]x]``, so ``L(s) nu = S^T(w) s - v`` (Eq. (13)): the rate of the
    points (m/s) seen from a camera moving with body twist ``nu``. ``s``: (3n,) or (n, 3), m.
    """
    return _interaction(_points(s))


_MINUS_I = -np.eye(3)


def _interaction(pts: np.ndarray) -> np.ndarray:
    """:func:`interaction_matrix` of checked (n, 3) points: the blocks ``[-I_3, [s_i]x]`` of
    every point at once (entry for entry those of ``-np.eye(3)`` and :func:`hat`)."""
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    L = np.zeros((len(pts), 3, 6))
    L[:, :, :3] = _MINUS_I
    L[:, 0, 4], L[:, 0, 5] = -z, y
    L[:, 1, 3], L[:, 1, 5] = z, -x
    L[:, 2, 3], L[:, 2, 4] = -y, x
    return L.reshape(3 * len(pts), 6)


def sampled_input_matrix(omega: np.ndarray, T: float) -> np.ndarray:
    """``P_3(w) = int_0^T exp(-[w]x sigma) d sigma`` (3, 3): Eq. (38), stable form (docs/paper002.md
    §3.1).

    ``P(w) = I_n kron P_3(w)`` (Eq. (22)) and ``s_{k+1} = s_k + P(w_k) L(s_k) nu_k`` (Eq. (21)).
    With ``x = |w| T`` and ``u = w/|w|``: ``P_3 = T [I - (1-cos x)/x [u]x + (x-sin x)/x [u]x^2]``,
    evaluated with ``1 - cos x = 2 sin^2(x/2)`` and a series for ``(x - sin x)/x`` below
    ``x = 1e-2``, so it is exact to machine precision for every ``x`` (docs/paper002.md §3.1).
    ``omega``: (3,) rad/s; ``T``: sampling period (s), > 0.
    """
    w = np.asarray(omega, dtype=float)
    if w.shape != (3,) or not np.all(np.isfinite(w)):
        raise ValueError(f"omega must be a finite (3,) vector, got {w!r}")
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"the sampling period T must be positive, got {T!r}")
    x = float(np.linalg.norm(w)) * T
    if x == 0.0:
        return T * np.eye(3)
    K = hat(w / np.linalg.norm(w))
    one_minus_cos = 2.0 * np.sin(0.5 * x) ** 2 / x
    if x < 1e-2:
        x2 = x * x
        x_minus_sin = x2 / 6.0 - x2 * x2 / 120.0 + x2 * x2 * x2 / 5040.0
    else:
        x_minus_sin = (x - np.sin(x)) / x
    return T * (np.eye(3) - one_minus_cos * K + x_minus_sin * K @ K)


def sampled_step(s: np.ndarray, nu: np.ndarray, T: float) -> np.ndarray:
    """Features after holding the twist ``nu`` for ``T`` s: Eq. (21), (n, 3) m.

    ``s_{k+1} = s_k + P(w_k) L(s_k) nu_k`` with ``P = I_n kron P_3`` (Eqs. (22), (38)): the exact
    rigid motion of points fixed in the world seen from the moving camera (docs/paper002.md §3.1).
    ``s``: (3n,) or (n, 3) m; ``nu = (v, w)`` (m/s, rad/s); ``T`` (s).
    """
    pts, nu = _points(s), np.asarray(nu, dtype=float)
    if nu.shape != (6,) or not np.all(np.isfinite(nu)):
        raise ValueError(f"nu must be a finite (6,) twist, got {nu!r}")
    rates = (interaction_matrix(pts) @ nu).reshape(-1, 3)
    return pts + rates @ sampled_input_matrix(nu[3:], T).T


class ProjectedError(NamedTuple):
    """Unit-gain quantities of one sample (docs/paper002.md §3.3 step 1-2).

    ``nu1 = L^+ e`` (6,), ``e_I = L nu1`` and ``e_N = e - e_I`` (3n,), ``alpha = |e|/|e_I|``.
    """

    nu1: np.ndarray
    e_I: np.ndarray
    e_N: np.ndarray
    alpha: float


def project_error(s: np.ndarray, s_star: np.ndarray, alpha_floor: float = 1e-9) -> ProjectedError:
    """Split ``e = s - s*`` on ``Im L(s)`` and ``ker L(s)^T`` (paper 002 §III-A, Prop. 2).

    ``alpha = |e| / |e_I|`` (Eq. (47)) is set to 1 when ``|e_I| <= alpha_floor`` (m): at the goal
    and below the noise floor the ratio carries no information (docs/paper002.md §3.3 step 2).
    """
    alpha_floor = real("alpha_floor", alpha_floor, 0.0)
    pts, target = _points(s), _points(s_star, "s_star")
    if pts.shape != target.shape:
        raise ValueError(f"s has shape {pts.shape} but s_star has {target.shape}")
    e = (pts - target).ravel()
    L = _interaction(pts)
    nu1 = np.linalg.lstsq(L, e, rcond=None)[0]
    e_I = L @ nu1
    norm_I = norm(e_I)
    alpha = norm(e) / norm_I if norm_I > alpha_floor else 1.0
    return ProjectedError(nu1, e_I, e - e_I, alpha)


class EquilibriumAxes(NamedTuple):
    """Rotation axes of the undesired equilibria of Eq. (27c), labelled as in docs/paper002.md §3.2.

    ``ra, rb, rc``: unit eigenvectors of the scatter matrix by decreasing eigenvalue, each with
    its largest-magnitude component positive; ``rab = (ra + rb)/|ra + rb|`` (paper 002 §IV).
    """

    ra: np.ndarray
    rb: np.ndarray
    rc: np.ndarray
    rab: np.ndarray


def equilibrium_axes(s_star: np.ndarray) -> EquilibriumAxes:
    """Axes ``r_hat`` of the undesired equilibria, Eq. (27c), from the target ``s*`` (m)."""
    pts = _points(s_star, "s_star")
    if len(pts) < 3:
        raise ValueError(f"need at least 3 target points, got {len(pts)}")
    axes = principal_axes(pts)  # scatter = sum s_i s_i^T - n s_sigma s_sigma^T
    rab = axes[0] + axes[1]
    return EquilibriumAxes(axes[0], axes[1], axes[2], rab / np.linalg.norm(rab))


def undesired_equilibrium(s_star: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Undesired equilibrium ``s_hat = R_hat s* + p_hat`` (n, 3) of Eq. (27), m.

    ``R_hat`` is a rotation by pi about ``axis`` and ``p_hat = (I - R_hat) s*_sigma``.

    ``axis`` is one of :func:`equilibrium_axes` (any unit vector gives the rotated set, but only
    the three eigen-axes give ``L(s_hat)^T (s_hat - s*) = 0``).
    """
    pts = _points(s_star, "s_star")
    r = np.asarray(axis, dtype=float)
    if r.shape != (3,) or not np.all(np.isfinite(r)) or np.linalg.norm(r) == 0:
        raise ValueError(f"axis must be a finite non-zero (3,) vector, got {axis!r}")
    R = exp_so3(np.pi * r / np.linalg.norm(r))
    p_hat = (np.eye(3) - R) @ pts.mean(axis=0)
    return pts @ R.T + p_hat


def quintic(x: np.ndarray | float) -> np.ndarray | float:
    """Quintic ``q(x) = 10x^3 - 15x^4 + 6x^5`` of Eq. (60): q(0)=0, q(1)=1, q'=q''=0 at 0 and 1."""
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def landing_function(e_M: float, e_L: float = 0.002, e_H: float = 0.005, mu: float = 0.1) -> float:
    """Landing function ``l(e_k)`` in [mu, 1], paper 002 Eq. (60).

    ``e_M = |e|/sqrt(n)`` (m, RMS per point); ``l = mu`` for ``e_M <= e_L``, 1 for ``e_M >= e_H``
    and ``mu + (1 - mu) q((e_M - e_L)/(e_H - e_L))`` between, ``C^2`` in ``e_M``. Section V-C
    values: ``e_L = 2 mm``, ``e_H = 5 mm``, ``mu = 0.25/sqrt(n)``.
    """
    if not (0.0 < e_L < e_H and math.isfinite(e_H)):
        raise ValueError(f"need 0 < e_L < e_H, got e_L={e_L!r}, e_H={e_H!r}")
    if not 0.0 < mu <= 1.0:
        raise ValueError(f"mu must be in (0, 1], got {mu!r}")
    if not (math.isfinite(e_M) and e_M >= 0):
        raise ValueError(f"e_M must be a finite non-negative error (m), got {e_M!r}")
    x = min(max((e_M - e_L) / (e_H - e_L), 0.0), 1.0)
    return float(mu + (1.0 - mu) * quintic(x))


def landing_guideline(
    v_max: float,
    max_acceleration: float,
    T: float,
    n_points: int,
    e_L: float = 0.002,
    landing_speed: float = 0.01,
) -> tuple[float, float]:
    """``(e_H, mu)`` of the landing function (60) by the rules of paper 002 §V-C.

    ``e_H = 3 v^M^2 / (2 a_M)``: the deceleration space of a uniformly decelerated stop from
    ``v^M`` (m/s) at ``a_M = max_acceleration`` (m/s^2). ``mu = landing_speed T / (e_L sqrt(n))``:
    the paper's bound ``|v| <= mu e_L sqrt(n) / T`` inside ``e_L`` (m) set to ``landing_speed``
    (m/s; 1 cm/s in the paper), which gives its ``0.25 / sqrt(n)`` at ``T = 0.05`` s. That bound
    is loose: a pure translation at ``e_M = e_L`` moves at ``mu e_L / T``, ``landing_speed /
    sqrt(n)`` (docs/paper002.md §3.3). With the paper's ``v^M = 0.1`` m/s and ``a_M = 5`` m/s^2
    the rule gives ``e_H = 3`` mm; the paper uses 5 mm.

    Raises:
        ValueError: ``e_H <= e_L`` (raise ``v_max`` or lower ``max_acceleration``) or ``mu > 1``.
    """
    v_max = real("v_max", v_max, 0.0, low_open=True)
    max_acceleration = real("max_acceleration", max_acceleration, 0.0, low_open=True)
    T = real("T", T, 0.0, low_open=True)
    n_points = integer("n_points", n_points, 1)
    e_L = real("e_L", e_L, 0.0, low_open=True)
    landing_speed = real("landing_speed", landing_speed, 0.0, low_open=True)
    e_H = 3.0 * v_max**2 / (2.0 * max_acceleration)
    if not e_H > e_L:
        raise ValueError(
            f"max_acceleration = {max_acceleration} m/s^2 gives e_H = {e_H} m <= e_L = {e_L} m"
        )
    mu = landing_speed * T / (e_L * np.sqrt(n_points))
    if mu > 1.0:
        raise ValueError(f"landing_speed = {landing_speed} m/s gives mu = {mu} > 1")
    return e_H, float(mu)


def velocity_limit_gain(nu1: np.ndarray, v_max: float, w_max: float) -> float:
    """Largest ``lambda`` (1/s) with ``|lambda v1| <= v^M`` and ``|lambda w1| <= w^M`` (Eq. (61c)).

    ``nu1 = L^+ e`` (m, rad); ``v_max`` (m/s), ``w_max`` (rad/s); ``inf`` if ``nu1 = 0``.
    """
    _check_limits(v_max, w_max)
    nu1 = np.asarray(nu1, dtype=float)
    gain = np.inf
    for part, limit in ((nu1[:3], v_max), (nu1[3:], w_max)):
        size = norm(part)
        if size > 0:
            gain = min(gain, limit / size)
    return gain


def lyapunov_gain(
    nu1: np.ndarray, alpha: float, landing: float, T: float, v_max: float, w_max: float
) -> float:
    """Gain ``lambda_k`` (1/s) of Proposition 3 in closed form, paper 002 Eq. (75).

    ``lambda_k T = min(l/(1 + alpha |w1|), T w^M/|w1|, T v^M/|v1|)`` with ``nu1 = (v1, -w1)``
    the unit-gain twist ``L^+ e`` (m, rad), ``alpha = |e|/|e_I|``, ``landing = l(e_k)``, ``T``
    (s) and the limits ``v_max`` (m/s), ``w_max`` (rad/s). It is the minimiser of the cost (59)
    under (61b)-(61c); a term whose denominator is 0 is dropped.
    """
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"the sampling period T must be positive, got {T!r}")
    if not (math.isfinite(alpha) and alpha >= 1.0 - 1e-12):
        raise ValueError(f"alpha = |e|/|e_I| must be >= 1, got {alpha!r}")
    nu1 = np.asarray(nu1, dtype=float)
    descent = landing / (T * (1.0 + alpha * norm(nu1[3:])))
    return min(descent, velocity_limit_gain(nu1, v_max, w_max))


def _check_limits(v_max: float, w_max: float) -> None:
    if not (math.isfinite(v_max) and math.isfinite(w_max) and v_max > 0 and w_max > 0):
        raise ValueError(f"velocity limits must be positive, got v^M={v_max!r}, w^M={w_max!r}")


_Law = TypeVar("_Law", bound="_IBVSPolicy")


class _IBVSPolicy(Policy[dict[str, np.ndarray]]):
    """Shared part of the two laws: ``nu_k = -lambda_k L^+ e_k`` (Eq. (25)) from a Dict obs.

    Subclasses choose the gain ``lambda_k`` (1/s) in :meth:`gain`. The laws are not
    homogeneous (``L(c s) != c L(s)``: scaling the scene scales ``v``, not ``w``), so an
    observation too large for float64 (``|e|^2`` overflows beyond about 1e154 m) is a
    ``ValueError`` naming the observation (:mod:`controllers.policy`), never a NaN twist.
    """

    def __init__(
        self,
        n_points: int,
        action_scale: float | np.ndarray,
        control_period: float,
        alpha_floor: float = 1e-9,
    ) -> None:
        n_points = integer("n_points", n_points, 3)  # IBVS needs at least 3 feature points
        control_period = real("control_period", control_period, 0.0, low_open=True)
        alpha_floor = real("alpha_floor", alpha_floor, 0.0)
        shape = (3 * n_points,)
        super().__init__(
            action_scale, {"features": shape, "target": shape, "velocity_limits": (2,)}, 6
        )
        self.n_points = n_points
        self.control_period = control_period
        self.alpha_floor = alpha_floor

    @classmethod
    def from_env(cls: type[_Law], env: Any, **kwargs: Any) -> _Law:
        """The law for ``env`` (a Gymnasium env, through wrappers, or a VecEnv).

        ``action_scale``, ``control_period`` and n (from the ``target`` observation) are read
        from the env; ``kwargs`` go to the constructor.
        """
        n_points = env_attribute(env, "observation_space")["target"].shape[0] // 3
        scale = env_attribute(env, "action_scale")
        return cls(n_points, scale, env_attribute(env, "control_period"), **kwargs)

    @abstractmethod
    def gain(self, proj: ProjectedError, e_M: float, v_max: float, w_max: float) -> float:
        """``lambda_k`` (1/s) for this sample; ``e_M`` (m), limits (m/s, rad/s)."""

    def command(self, observation: dict[str, np.ndarray], memory: Any) -> tuple[np.ndarray, Any]:
        """Camera body twist ``(v, w)`` (m/s, rad/s) for one observation (Eq. (25)).

        Raises:
            ValueError: the ``features`` coincide or are collinear: ``L(s)`` (Eq. (6)) then
                has rank < 6 and ``-lambda L^+ e`` is not the law of Prop. 2. Points at or
                behind the camera (``z <= 0``) are accepted: ``L(s)`` of 3-D points is defined
                everywhere, and the kinematic campaign (``check_visibility=False``) lets
                points pass behind the camera.
        """
        v_max, w_max = (float(x) for x in np.asarray(observation["velocity_limits"]))
        proj = project_error(observation["features"], observation["target"], self.alpha_floor)
        full_rank(
            "features",
            interaction_matrix(observation["features"]),
            "the feature points coincide or lie on one line (paper 002 needs 3 non-collinear), "
            "or are too far (beyond about 1e14 m) for float64 to tell rotation from translation",
        )
        e_M = norm(proj.e_I + proj.e_N) / np.sqrt(self.n_points)
        return -self.gain(proj, e_M, v_max, w_max) * proj.nu1, memory


class IBVSLyapunovGain(_IBVSPolicy):
    """Proposition 3 of paper 002: ``nu_k = -lambda_k L^+ e_k``, ``lambda_k`` from Eq. (75).

    The gain is the closed-form minimiser of the Lyapunov decrease bound (59) under the
    stability range (61b) and the per-step velocity limits (61c) read from the observation,
    with the landing function (60) shaping the approach (docs/paper002.md §3.3). Guarantees
    (noise-free): ``|e_k|`` strictly decreasing and ``|e(t)|`` monotone inside each sample interval.

    Args:
        n_points: number of feature points n.
        action_scale: the env's ``action_scale`` (6,), m/s and rad/s per unit action.
        control_period: sampling period T (s).
        e_L: lower landing threshold (m), default 2 mm (Section V-C).
        e_H: upper landing threshold (m), default 5 mm (Section V-C).
        mu: landing floor in (0, 1]; default ``0.25/sqrt(n)``.
        alpha_floor: |e_I| (m) below which ``alpha = 1`` (docs/paper002.md §3.3 step 2).

    Raises:
        TypeError, ValueError: a bad argument (e.g. a non-integer ``n_points``, ``n_points < 3``,
            an ``action_scale`` that is not a positive scalar or ``(6,)``), named in the message.
    """

    def __init__(
        self,
        n_points: int,
        action_scale: float | np.ndarray,
        control_period: float = 0.05,
        e_L: float = 0.002,
        e_H: float = 0.005,
        mu: float | None = None,
        alpha_floor: float = 1e-9,
    ) -> None:
        super().__init__(n_points, action_scale, control_period, alpha_floor)
        e_L = real("e_L", e_L, 0.0, low_open=True)
        e_H = real("e_H", e_H, 0.0, low_open=True)
        if mu is None:
            self.mu = 0.25 / np.sqrt(self.n_points)
        else:
            self.mu = real("mu", mu, 0.0, 1.0, low_open=True)
        landing_function(0.0, e_L, e_H, self.mu)  # checks e_L < e_H
        self.e_L, self.e_H = e_L, e_H

    @classmethod
    def from_env(
        cls,
        env: Any,
        landing: str = "constants",
        max_acceleration: float | None = None,
        landing_speed: float | None = None,
        **kwargs: Any,
    ) -> IBVSLyapunovGain:
        """The law for ``env``, as :meth:`_IBVSPolicy.from_env`, with the landing function's
        ``e_H`` and ``mu`` set by ``landing``.

        ``"constants"``: the Section V-C values (``e_H = 5`` mm, ``mu = 0.25/sqrt(n)``, or those
        in ``kwargs``). ``"paper"``: the Section V-C rules, :func:`landing_guideline` with the
        env's ``v^M`` (its linear ``action_scale``, m/s) and period, ``max_acceleration``
        (m/s^2, default the paper's 5), ``landing_speed`` (m/s, default 1 cm/s) and ``e_L``
        (``kwargs``, default 2 mm).
        """
        landing = choice("landing", landing, ("constants", "paper"))
        if landing == "constants" and (max_acceleration, landing_speed) != (None, None):
            raise ValueError('max_acceleration and landing_speed need landing="paper"')
        if landing == "paper":
            if "e_H" in kwargs or "mu" in kwargs:
                raise ValueError('landing="paper" sets e_H and mu: do not pass them')
            n_points = env_attribute(env, "observation_space")["target"].shape[0] // 3
            v_max = float(np.max(np.asarray(env_attribute(env, "action_scale"))[:3]))
            kwargs["e_H"], kwargs["mu"] = landing_guideline(
                v_max,
                5.0 if max_acceleration is None else max_acceleration,
                env_attribute(env, "control_period"),
                n_points,
                kwargs.get("e_L", 0.002),
                0.01 if landing_speed is None else landing_speed,
            )
        return super().from_env(env, **kwargs)

    def gain(self, proj: ProjectedError, e_M: float, v_max: float, w_max: float) -> float:
        """Eq. (75) with the landing function (60) at ``e_M`` (m)."""
        landing = landing_function(e_M, self.e_L, self.e_H, self.mu)
        return lyapunov_gain(proj.nu1, proj.alpha, landing, self.control_period, v_max, w_max)


class IBVSClassic(_IBVSPolicy):
    """The classical law of paper 002 Eqs. (9)/(25): ``nu_k = -lambda L^+ e_k``, constant lambda.

    With ``saturate=True`` lambda is scaled down uniformly (the twist keeps its direction) so
    that ``|v| <= v^M`` and ``|w| <= w^M`` of the observation: Eq. (75) without its first term
    (docs/paper002.md §3.3). Unsaturated, the law ignores the limits (the env then clips the
    action).

    Args:
        n_points: number of feature points n.
        action_scale: the env's ``action_scale`` (6,), m/s and rad/s per unit action.
        control_period: sampling period T (s).
        gain: lambda (1/s), > 0; ``lambda T < 2`` is needed near the goal (Prop. 1).
        saturate: respect the observed velocity limits by scaling lambda down.

    Raises:
        TypeError, ValueError: a bad argument (e.g. a non-integer ``n_points``, ``n_points < 3``,
            an ``action_scale`` that is not a positive scalar or ``(6,)``), named in the message.
    """

    def __init__(
        self,
        n_points: int,
        action_scale: float | np.ndarray,
        control_period: float = 0.05,
        gain: float = 1.0,
        saturate: bool = False,
    ) -> None:
        super().__init__(n_points, action_scale, control_period)
        self.lam = real("gain", gain, 0.0, low_open=True)  # 1/s
        self.saturate = boolean("saturate", saturate)

    def gain(self, proj: ProjectedError, e_M: float, v_max: float, w_max: float) -> float:
        """The constant lambda, uniformly reduced to the limits when ``saturate``."""
        del e_M
        if self.saturate:
            return min(self.lam, velocity_limit_gain(proj.nu1, v_max, w_max))
        return self.lam
