"""Minimum-norm point of a convex hull: Wolfe's algorithm (docs/conventions.md §0).

Every MFPT step needs ``w* = argmin{||w|| : w in conv{p_1..p_N}}`` (paper 000 Eqs. (31),
(36)-(37); paper 001 Eq. (8)). :func:`min_norm_point` solves it exactly with Wolfe's
active-set method (P. Wolfe, "Finding the nearest point in a polytope", Math. Programming 11,
1976): a *corral* of affinely independent points whose affine minimiser lies in their
relative interior grows by the point that most violates optimality (major cycle) and sheds
points whose weight would turn negative (minor cycle). The answer is the affine minimiser of
the final corral, so it is exact up to rounding. The points are first divided by the power of
two nearest their largest entry (an exact scaling), so squared norms do not overflow for any
finite input and the answer is scale-equivariant: ``w*(c P) = c w*(P)``. The tests compare
distances at the scale of the corral (its affine independence) and of ``|w|`` (optimality), so
points much nearer the origin than the farthest one are resolved too, down to
:data:`DYNAMIC_RANGE`; a non-zero point nearer than that is refused: its squared norm, which
the method compares, underflows.

:func:`certificate` returns the two numbers of docs/conventions.md §0's optimality certificate for
any candidate ``(w, weights)``, whichever solver produced it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import qpsolvers
from scipy import sparse
from scipy.linalg import get_lapack_funcs

__all__ = ["DYNAMIC_RANGE", "QP_FORMS", "certificate", "min_norm_point", "min_norm_point_qp"]

QP_FORMS = ("lifted", "dense")

# Tight tolerances for the backends whose option names are known; others use their defaults.
_QP_OPTIONS: dict[str, dict[str, Any]] = {
    "piqp": {
        "eps_abs": 1e-11,
        "eps_rel": 1e-11,
        "eps_duality_gap_abs": 1e-11,
        "eps_duality_gap_rel": 1e-11,
    },
}

(_posv,) = get_lapack_funcs(("posv",), dtype=np.float64)
_ZERO = np.zeros(1)
_ONE = np.ones(1)

DYNAMIC_RANGE = float(np.ldexp(1.0, 511))
"""Largest ratio (about 6.7e153) of the largest entry of the points to the largest entry of a
non-zero point that :func:`min_norm_point` accepts: beyond it that point's squared norm (after
the scaling) is below the normal floats."""

_OPTIMALITY_TOL = 1e-15  # stop when every p_j.x >= |x|^2 - tol (|p_j| + |x|) |x| (Wolfe's W1)
_WEIGHT_TOL = 1e-14  # corral weights at or below this leave the corral (minor cycle)
_RETRY = 1e3  # a point violating W1 by more than this many tolerances is not rounding
_AFFINE_TOL = 1e-14  # |p - q|^2 at or below this times max(|p|^2, |q|^2): p, q coincide


def min_norm_point(
    points: np.ndarray,
    return_weights: bool = False,
    start: Sequence[int] | np.ndarray | None = None,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Exact minimum-norm point ``w*`` of ``conv{points}`` (docs/conventions.md §0; paper 000 Eq.
    (36)).

    Args:
        points: ``(N, d)`` array, one point per row, any ``N >= 1`` and ``d >= 1``.
            Duplicates, affinely dependent points and hulls containing the origin are fine.
        return_weights: also return the convex weights ``xi`` (``(N,)``, ``xi >= 0``,
            ``sum(xi) == 1``, ``w* == xi @ points``; Eq. (37)).
        start: optional warm start, a sequence of integer indices into ``points``, of points
            expected near the optimal face (e.g. ``np.flatnonzero(xi)`` of the previous
            control step). It changes the path, not the answer; indices that do not help are
            ignored.

    Returns:
        ``w*`` of shape ``(d,)``, or ``(w*, xi)`` if ``return_weights``.

    Raises:
        TypeError: ``points`` or ``start`` is not real (complex, boolean, strings), or
            ``start`` holds non-integers.
        ValueError: ``points`` is not a non-empty 2-D finite array, holds a non-zero point
            more than :data:`DYNAMIC_RANGE` times smaller than its largest entry, or ``start``
            is not 1-D or holds an index outside ``[0, N)``.
    """
    P = _points(points)
    start_indices = _start_indices(start, P.shape[0])
    row_peaks = np.abs(P).max(axis=1)
    peak = float(row_peaks.max())
    if peak == 0.0:
        corral, lam, w = [0], np.ones(1), P[0].copy()
    else:
        unit = float(np.ldexp(1.0, np.frexp(peak)[1] - 1))  # 2^k <= peak < 2^(k+1)
        tiny = (row_peaks > 0.0) & (row_peaks < unit / DYNAMIC_RANGE)
        if tiny.any():
            j = int(np.flatnonzero(tiny)[0])
            raise ValueError(
                f"points: point {j} is {row_peaks[j]:.3g} in size, beyond the dynamic range "
                f"{DYNAMIC_RANGE:.3g} below the largest entry {peak:.3g} (its squared norm "
                "underflows); set it to 0 or rescale the far points"
            )
        P = P / unit  # exact: entries in (-2, 2), squared norms representable
        sq = (P * P).dot(np.ones(P.shape[1]))
        corral, lam, w = _wolfe(P, sq, start_indices)
        w = w * unit
    if not return_weights:
        return w
    weights = np.zeros(P.shape[0])
    weights[corral] = lam
    return w, weights


def certificate(points: np.ndarray, w: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """The two parts of docs/conventions.md §0's optimality certificate for a candidate ``w`` of
    ``points``.

    Returns ``(membership_residual, separation_gap)``:

    * ``membership_residual`` (part i) = ``max(|w - xi @ P|_inf, |sum(xi) - 1|, max(-xi, 0))``:
      zero iff the weights put ``w`` in ``conv{points}``.
    * ``separation_gap`` (part ii) = ``|w|^2 - min_j p_j . w``: ``<= 0`` iff the hyperplane
      ``{p : p . w = |w|^2}`` separates the hull from the origin (paper 000 Fig. 3).

    ``w`` is the minimum-norm point iff both are ``<= 0`` (up to the tolerance a caller
    chooses, e.g. ``1e-12``); part ii alone holds for any shrunken point, ``0`` included.
    """
    P = np.asarray(points, dtype=float)
    w = np.asarray(w, dtype=float)
    xi = np.asarray(weights, dtype=float)
    if P.ndim != 2 or w.shape != (P.shape[1],) or xi.shape != (P.shape[0],):
        raise ValueError(
            f"expected points (N, d), w (d,), weights (N,); got {P.shape}, {w.shape}, {xi.shape}"
        )
    membership = max(
        float(np.max(np.abs(w - xi @ P))), abs(float(xi.sum()) - 1.0), float(np.max(-xi))
    )
    return max(membership, 0.0), float(w @ w - np.min(P @ w))


def min_norm_point_qp(
    points: np.ndarray, solver: str, form: str = "lifted"
) -> tuple[np.ndarray, np.ndarray]:
    """``(w*, xi)`` of the same problem through a ``qpsolvers`` backend (paper 000 Eq. (36)).

    ``form="lifted"`` (docs/paper000.md §1.5, the recommended one): variables ``(w, xi)``, minimise
    ``|w|^2`` subject to ``w = P^T xi``, ``sum(xi) = 1``, ``xi >= 0``, sparse matrices.
    ``form="dense"``: Eq. (36) as printed, ``min xi^T P P^T xi`` with the ``N x N`` Hessian
    of rank ``<= d``. Tolerances are tight for the backends in ``_QP_OPTIONS`` (piqp).

    Raises:
        ValueError: bad ``points``, unknown ``form`` or ``solver``, or no solution returned.
    """
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[0] == 0 or P.shape[1] == 0 or not np.all(np.isfinite(P)):
        raise ValueError(f"points must be a finite non-empty (N, d) array, got shape {P.shape}")
    if form not in QP_FORMS:
        raise ValueError(f"form must be one of {QP_FORMS}, got {form!r}")
    if solver not in qpsolvers.available_solvers:
        raise ValueError(
            f"solver {solver!r} is not an installed qpsolvers backend "
            f"(installed: {qpsolvers.available_solvers})"
        )
    n, d = P.shape
    options = _QP_OPTIONS.get(solver, {})
    if form == "lifted":
        H = sparse.block_diag([sparse.eye(d), sparse.csc_matrix((n, n))], format="csc")
        A = sparse.bmat(
            [[sparse.eye(d), sparse.csc_matrix(-P.T)], [None, sparse.csc_matrix(np.ones((1, n)))]],
            format="csc",
        )
        lb = np.concatenate([np.full(d, -np.inf), np.zeros(n)])
        b = np.concatenate([np.zeros(d), [1.0]])
        z = qpsolvers.solve_qp(H, np.zeros(n + d), A=A, b=b, lb=lb, solver=solver, **options)
        if z is None:
            raise ValueError(f"qpsolvers backend {solver!r} returned no solution")
        return z[:d], z[d:]
    xi = qpsolvers.solve_qp(
        P @ P.T,
        np.zeros(n),
        A=np.ones((1, n)),
        b=np.ones(1),
        lb=np.zeros(n),
        solver=solver,
        **options,
    )
    if xi is None:
        raise ValueError(f"qpsolvers backend {solver!r} returned no solution")
    return xi @ P, xi


def _points(points: np.ndarray) -> np.ndarray:
    """``points`` as a finite ``(N, d)`` float array; a complex, boolean or text input is a
    TypeError (``np.asarray(..., float)`` would drop an imaginary part with only a warning)."""
    if isinstance(points, str | bytes):
        raise TypeError(f"points must be a real (N, d) array, got {points!r}")
    try:
        raw = np.asarray(points)
    except ValueError:  # a ragged nesting of sequences
        raise ValueError("points must be a non-empty (N, d) array, got a ragged sequence") from None
    if raw.dtype.kind not in "iuf":
        raise TypeError(f"points must be a real (N, d) array, got dtype {raw.dtype}")
    if raw.ndim != 2 or raw.shape[0] == 0 or raw.shape[1] == 0:
        raise ValueError(f"points must be a non-empty (N, d) array, got shape {raw.shape}")
    P = raw.astype(float, copy=False)
    if not np.isfinite(P).all():
        raise ValueError("points contain NaN or inf")
    return P


def _start_indices(start: Sequence[int] | np.ndarray | None, n: int) -> list[int]:
    """``start`` as sorted unique indices into ``n`` points; TypeError or ValueError naming it."""
    if start is None:
        return []
    if isinstance(start, str | bytes):
        raise TypeError(f"start must be a sequence of integer indices, got {start!r}")
    try:
        raw = np.asarray(start)
    except ValueError:  # a ragged nesting of sequences
        raise ValueError(f"start must be a 1-D sequence of indices, got {start!r}") from None
    if raw.size == 0:
        return []
    if raw.dtype.kind not in "iu":
        raise TypeError(f"start must hold integer indices into the points, got {start!r}")
    if raw.ndim != 1:
        raise ValueError(f"start must be a 1-D sequence of indices, got shape {raw.shape}")
    idx = np.unique(raw)
    if idx[0] < 0 or idx[-1] >= n:
        raise ValueError(f"start indices must lie in [0, {n}), got {raw.tolist()}")
    return idx.tolist()


def _affine_minimiser(Q: np.ndarray) -> np.ndarray | None:
    """Weights ``a`` (summing to 1) of the point of ``aff{rows of Q}`` nearest the origin.

    Two rows ``p, q``: ``a = (1 - s, s)``, ``s = p.(p - q) / |p - q|^2``. More rows: solve
    ``(Q Q^T + s 1 1^T) b = 1``, ``a = b / sum(b)`` (``s``, the largest squared norm of the
    rows, sets the units), the bordered system of the affine least-squares problem, positive
    definite iff the rows are affinely independent, by Cholesky (LAPACK ``posv``). ``None`` if
    the rows are (numerically) affinely dependent.
    """
    m = Q.shape[0]
    if m == 1:
        return np.ones(1)
    G = Q.dot(Q.T)
    if m == 2:
        (pp, pq), (_, qq) = G.tolist()
        dd = pp - 2.0 * pq + qq
        if not dd > _AFFINE_TOL * max(pp, qq):
            return None
        s = (pp - pq) / dd
        return np.array((1.0 - s, s))
    G += float(G.diagonal().max())
    _, b, info = _posv(G, np.ones(m), overwrite_a=True)
    total = b.sum()
    if info != 0 or not total > 0.0:
        return None
    return b / total


def _wolfe(
    P: np.ndarray, sq: np.ndarray, start: list[int]
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Wolfe's major/minor cycles; returns the final corral, its weights and ``w*``.

    ``sq`` holds the squared norms of the points. The optimality test of point ``j`` is
    relative to ``(|p_j| + |x|) |x|``, the size of the rounding of ``p_j . x - |x|^2``, and the
    most violating point enters. If it leaves at once without progress, ``x`` is optimal to
    rounding, unless its violation was far beyond the tolerance: then its weight was below
    the weight tolerance (a far point beside a corral near the origin), and only points nearer
    the origin than it may enter next. A corral of ``d + 1`` points spans ``R^d``, so its
    affine minimiser is the origin, and the search stops too.
    """
    norms = np.sqrt(sq)
    corral, lam, x = _warm_corral(P, sq, start)
    xx = float(x @ x)
    nearer = np.inf  # after a point gave no progress from this x, only nearer ones may enter
    for _ in range(100 * (P.shape[0] + P.shape[1])):
        if len(corral) > P.shape[1]:
            return corral, lam, x
        size = math.sqrt(xx)
        margin = _OPTIMALITY_TOL * size * (norms + size)
        slack = P.dot(x) - xx + margin
        if nearer < np.inf:
            slack[norms >= nearer] = np.inf
        j = int(slack.argmin())
        if slack[j] >= 0.0 or j in corral:
            return corral, lam, x
        new_corral, new_lam, Q = _minor_cycles(P, [*corral, j], lam)
        x_new = new_lam @ Q
        xx_new = float(x_new @ x_new)
        if xx_new >= xx:  # no progress is possible in floating point
            if slack[j] >= -_RETRY * margin[j]:  # j violated W1 by rounding: x is optimal
                return corral, lam, x
            nearer = norms[j]  # j's weight rounds to zero: a far point beside a near corral
            continue
        corral, lam, x, xx, nearer = new_corral, new_lam, x_new, xx_new, np.inf
    raise RuntimeError("Wolfe's algorithm did not terminate (it is finite in exact arithmetic)")


def _minor_cycles(
    P: np.ndarray, corral: list[int], lam: np.ndarray
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Minor cycles after ``corral[-1]`` entered (with weight 0; ``lam`` holds the others):
    move the weights towards the corral's affine minimiser, dropping points that reach zero.
    Returns the new corral, its weights and its points."""
    Q = P.take(corral, axis=0)
    alpha = _affine_minimiser(Q)
    if alpha is None:  # the entering point is (numerically) in the corral's affine hull
        return corral[:-1], lam, Q[:-1]
    if alpha.min() > _WEIGHT_TOL:
        return corral, alpha, Q
    lam = np.concatenate((lam, _ZERO))
    while alpha.min() <= _WEIGHT_TOL:
        step = lam - alpha
        blocking = (alpha <= _WEIGHT_TOL) & (step > 0.0)
        # Nothing blocks when every weight at or below the tolerance grows on the way (an
        # entering point whose affine weight is positive but below it): go the whole way.
        theta = float((lam[blocking] / step[blocking]).min(initial=1.0))
        lam = lam - theta * step
        keep = lam > _WEIGHT_TOL
        keep[lam.argmax()] = True
        corral = [c for c, k in zip(corral, keep, strict=True) if k]
        lam, Q = lam[keep] / lam[keep].sum(), Q[keep]
        alpha = _affine_minimiser(Q)
        # Q is a subset of the affinely independent corral that had a minimiser, so it has one.
        assert alpha is not None
    return corral, alpha, Q


def _warm_corral(
    P: np.ndarray, sq: np.ndarray, start: list[int]
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Initial corral, weights and point: the warm-start points if their affine minimiser is
    a convex combination, else the point of least norm: a cold start (starting from the
    warm-start point of least norm instead made a failed warm start 2x slower than none)."""
    if len(start) > 1:
        Q = P.take(start, axis=0)
        alpha = _affine_minimiser(Q)
        if alpha is not None and alpha.min() > _WEIGHT_TOL:
            return start, alpha, alpha @ Q
    j = int(sq.argmin())
    return [j], _ONE, P[j].copy()
