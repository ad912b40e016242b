"""The Jacobian polytope of PBVS without hand-eye calibration (paper 000 §3-§4, docs/paper000.md
§1.2-§1.6).

The unknown hand-eye rotation ``R^f_c = R_x(gamma) R_y(beta) R_z(alpha)`` (Eq. (18) resolved,
docs/paper000.md §1.2) is embedded in the multi-affine family ``R(q)`` of Eq. (23) over the box of
``q = (c_alpha, c_beta, c_gamma, s_alpha, s_beta, s_gamma)``; its 64 vertices ``R_k`` span the
polytope of Eq. (24). With the 8 vertices ``t_i`` of the translation box, the goal Jacobian
``Ad_{H^-1}`` lies in the polytope of the 512 matrices ``M_{k,i}`` of Eq. (29).

Online, MFPT needs only ``Omega(y)``, the 512 rows ``M_j^T y = (R_k y_t, [t_i]x R_k y_t +
R_k y_r)`` (Eq. (36), docs/paper000.md §1.5 step 2): :func:`omega` computes them from the 64 + 8
factors with two small matrix products instead of 512 matrices. Offline, :func:`nonsingularity`
estimates ``v0`` (Proposition 4) and ``mu0`` (Remark 5) from above by sampling, and
:func:`certify_nonsingularity` proves lower bounds by branch and bound (docs/paper000.md §1.6).
"""

from __future__ import annotations

import functools
import heapq
import itertools
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

from controllers import validate
from controllers.geometry import hat, ypr_rotation
from controllers.min_norm_point import min_norm_point

__all__ = [
    "MAX_TRANSLATION",
    "Certificate",
    "PolytopeFactors",
    "certify_nonsingularity",
    "nonsingularity",
    "omega",
    "pbvs_factors",
    "pbvs_polytope",
    "q_box",
    "rotation_q",
    "ypr_rotation",
]

Bounds = tuple[float, float] | np.ndarray

MAX_TRANSLATION = 2.0
"""Bound (m) on every hand-eye translation bound: a camera on the flange sits within the arm's
reach (Table 1's widest box, XYZ-b, ends at 0.5 m). Far beyond it ``mu0`` (Remark 5) is
negligible, and at 1e300 m the certificate's products overflow (numpy's LinAlgError)."""

_V0_GRID = 4000  # Fibonacci points on the half sphere S^2 (z and -z give the same distance)
_MU0_SAMPLES = 3000  # Gaussian samples on S^5
_REFINE_STARTS = 8  # best grid points refined locally
_REFINE_STEPS = 500  # cap on alternating-minimisation steps per start
_ZERO_DISTANCE = 1e-12  # a distance below this is the origin inside the hull (rounding)
_SEED = 20250  # fixed sampling seed: nonsingularity() is a pure function of the bounds
_V0_TOLERANCE, _V0_CELLS = 0.02, 20_000  # certify v0 to 2 %, or stop after this many cells
_ROUNDING = 1e-12  # subtracted from every certified bound (rounding of the dot products)
_MU0_TOLERANCE, _MU0_CELLS = 0.02, 32  # certify mu0 to 2 %, or stop after this many cells
_SOFT_MIN = (0.1, 0.03, 0.01)  # smoothing of the separating-map ascent, relative to the bound
_ASCENT_STEPS, _ASCENT_ROUNDS = 100, 3  # L-BFGS-B iterations per round, rounds per smoothing
_WORKING_ROWS, _ADDED_ROWS = 32, 16  # vertices the ascent starts with, adds per round
_EIG_MARGIN = 1e-9  # relative margin for the rounding of the 6x6 products and eigenvalues


class PolytopeFactors(NamedTuple):
    """The structure of the 512 vertices: ``M_{k,i}`` is built from ``R[k]`` and ``t[i]``.

    ``blocks`` (``(384, 6)``, the stacked ``diag(R_k, R_k)``) and ``shears`` (``(6, 48)``, the
    side-by-side ``B_i = [[I, [t_i]x^T], [0, I]]``) are what :func:`omega` multiplies by.
    """

    R: np.ndarray  # (64, 3, 3) vertices R_k of Eq. (24) (generally not rotations, Remark 3)
    t: np.ndarray  # (8, 3) vertices t_i of the translation box of Eqs. (25)-(27), metres
    blocks: np.ndarray
    shears: np.ndarray


def q_box(rpy_bounds: Bounds) -> np.ndarray:
    """``(6, 2)`` bounds ``[lo, hi]`` of ``q = (c_a, c_b, c_g, s_a, s_b, s_g)`` (docs/paper000.md
    §1.3 step 1).

    ``rpy_bounds``: a pair ``(lo, hi)`` (rad) for all three angles, or a ``(3, 2)`` array for
    ``(alpha, beta, gamma)``; every bound strictly inside ``(-pi/2, pi/2)``.
    """
    b = _angle_bounds(rpy_bounds)
    lo, hi = b[:, 0], b[:, 1]
    c_lo = np.minimum(np.cos(lo), np.cos(hi))
    c_hi = np.where((lo <= 0.0) & (hi >= 0.0), 1.0, np.maximum(np.cos(lo), np.cos(hi)))
    return np.concatenate([np.stack([c_lo, c_hi], 1), np.stack([np.sin(lo), np.sin(hi)], 1)])


def rotation_q(q: np.ndarray) -> np.ndarray:
    """Over-parameterised ``R(q)`` of Eq. (23), resolved (docs/paper000.md §1.2: ``q1<->q2``,
    ``q4<->q5``).

    ``q[..., :] = (c_a, c_b, c_g, s_a, s_b, s_g)``; returns ``(..., 3, 3)``. Multi-affine in
    ``q``; equal to :func:`ypr_rotation` when ``q`` comes from actual angles.
    """
    ca, cb, cg, sa, sb, sg = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    rows = [
        [cb * ca, -cb * sa, sb],
        [sg * sb * ca + cg * sa, -sg * sb * sa + cg * ca, -sg * cb],
        [-cg * sb * ca + sg * sa, cg * sb * sa + sg * ca, cg * cb],
    ]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def pbvs_factors(rpy_bounds: Bounds, xyz_bounds: Bounds) -> PolytopeFactors:
    """The 64 ``R_k`` (Eq. (24)) and 8 ``t_i`` (Eqs. (25)-(27)) behind the 512 vertices.

    ``xyz_bounds``: a pair ``(lo, hi)`` (m) for all three axes, or a ``(3, 2)`` array for
    ``(x, y, z)``, every bound strictly inside ``(-MAX_TRANSLATION, MAX_TRANSLATION)``. Vertex
    ``j = 8 k + i`` of :func:`pbvs_polytope` is ``M_{k,i}``.
    """
    R = _rotation_vertices(rpy_bounds)
    t = _translation_vertices(xyz_bounds)
    blocks = np.zeros((64, 6, 6))
    blocks[:, :3, :3] = blocks[:, 3:, 3:] = R
    shears = np.tile(np.eye(6), (8, 1, 1))
    shears[:, :3, 3:] = np.swapaxes([hat(ti) for ti in t], 1, 2)
    return PolytopeFactors(R, t, blocks.reshape(384, 6), np.concatenate(shears, axis=1))


def pbvs_polytope(rpy_bounds: Bounds, xyz_bounds: Bounds) -> np.ndarray:
    """The 512 vertices ``M_{k,i} = [[R_k^T, -R_k^T [t_i]x], [0, R_k^T]]`` (Eq. (29),
    docs/paper000.md §1.3).

    Returns ``(512, 6, 6)``; vertex ``8 k + i``. Bounds as in :func:`q_box` (rad) and
    :func:`pbvs_factors` (m).

    Raises:
        TypeError: bounds that are not real numbers (strings, booleans), named.
        ValueError: malformed bounds, ``lo > hi``, non-finite values, angles outside
            ``(-pi/2, pi/2)`` (the range where the q-box of Eqs. (20)-(22) is valid) or
            translations outside ``(-MAX_TRANSLATION, MAX_TRANSLATION)``, named.
    """
    R, t = pbvs_factors(rpy_bounds, xyz_bounds)[:2]
    RT = np.swapaxes(R, 1, 2)[:, None]  # (64, 1, 3, 3)
    M = np.zeros((64, 8, 6, 6))
    M[..., :3, :3] = RT
    M[..., 3:, 3:] = RT
    M[..., :3, 3:] = -RT @ np.stack([hat(ti) for ti in t])[None]
    return M.reshape(512, 6, 6)


def omega(factors: PolytopeFactors, y: np.ndarray) -> np.ndarray:
    """``Omega(y)``: the ``(512, 6)`` rows ``M_j^T y`` of Eq. (36), vertex order of Eq. (29).

    ``M_{k,i}^T y = (R_k y_t, [t_i]x R_k y_t + R_k y_r)`` for ``y = (y_t, y_r)`` (docs/paper000.md
    §1.5 step 2), i.e. ``u_k B_i`` with ``u_k = (R_k y_t, R_k y_r)`` and ``B_i = [[I, [t_i]x^T],
    [0, I]]``: two small matrix products.
    """
    u = (factors.blocks @ y).reshape(64, 6)
    return (u @ factors.shears).reshape(512, 6)


def nonsingularity(
    rpy_bounds: Bounds, xyz_bounds: Bounds | None = None
) -> tuple[float, float | None]:
    """Robust non-singularity margins ``(v0, mu0)`` (Proposition 4, Remark 5; docs/paper000.md
    §1.6).

    ``v0 = min_{|z|=1} min_{R in conv{R_k}} |R^T z|`` (the unsquared distance; Eq. (39)
    takes its square) and ``mu0 = min_{|y|=1} min_{M in J} |M^T y|`` (Theorem 3; guaranteed
    decay ``exp(-eta mu0^2 t)`` of ``|y|``, Remark 1). Each is a sampled minimum (``v0``: a
    Fibonacci grid of 4000 directions on S^2, ``mu0``: 3000 Gaussian directions on S^5, both
    up to sign) refined locally from the best samples; the result is an upper bound of the
    true minimum, accurate to about 1e-4. ``mu0`` is ``None`` when ``xyz_bounds`` is ``None``.
    The polytope is singular iff ``v0 == 0`` (then ``mu0 == 0`` as well, ``mu0 <= v0``).
    """
    rpy = _hashable(_angle_bounds(rpy_bounds))
    if xyz_bounds is None:
        return _v0(rpy), None
    xyz = _hashable(_translation_bounds(xyz_bounds))
    return _v0(rpy), _mu0(rpy, xyz)


class Certificate(NamedTuple):
    """Proven bounds ``v0_lower <= v0 <= v0_upper`` and ``mu0_lower <= mu0 <= mu0_upper``
    (Proposition 4, Remark 5; docs/paper000.md §1.6). The ``mu0`` pair is ``None`` without
    translation bounds."""

    v0_lower: float
    v0_upper: float
    mu0_lower: float | None
    mu0_upper: float | None


def certify_nonsingularity(rpy_bounds: Bounds, xyz_bounds: Bounds | None = None) -> Certificate:
    """Certified ``v0`` and ``mu0`` of :func:`nonsingularity`: proven lower bounds, attained
    upper bounds (docs/paper000.md §1.6, "Certified bounds").

    ``v0``: branch and bound over a simplicial covering of ``S^2`` (up to sign). On a cell, the
    cone spanned by unit vertices ``q_m``, every direction ``z`` has ``dist(0, conv{R_k^T z}) >=
    dist(0, conv{R_k^T q_m : k, m})``: ``z`` is a combination of the ``q_m`` with weights
    summing to at least 1. The cell with the lowest bound is bisected along its longest edge
    until that bound is within 2 % of the smallest distance sampled, or 20 000 cells are spent
    (the bound reached is still proven). ``mu0``: the better of the closed form of
    :func:`_mu0_lower` and a branch and bound on ``S^5`` with the S-procedure cell bound of
    :func:`_mu0_cell_bound` (:func:`_certified_mu0`; 2 % or 32 cells). Upper bounds are
    distances attained at sampled directions (:func:`nonsingularity` and the cells' centres).
    A ``v0_lower`` of 0 means the test could not certify the polytope non-singular (a
    direction with a zero or near-zero distance exists). Cached; ``v0`` about a second,
    ``mu0`` a few seconds per bound set (about 0.5 s per cell).
    """
    rpy = _hashable(_angle_bounds(rpy_bounds))
    v0 = _certified_v0(rpy)
    if xyz_bounds is None:
        return Certificate(*v0, None, None)
    xyz = _hashable(_translation_bounds(xyz_bounds))
    return Certificate(*v0, *_certified_mu0(rpy, xyz))


# -- helpers --------------------------------------------------------------------------------


def _angle_bounds(bounds: Bounds) -> np.ndarray:
    """``rpy_bounds`` as ``(3, 2)`` rows ``[lo, hi]`` (rad), validated (:func:`q_box`)."""
    return validate.bounds(
        "rpy_bounds", bounds, np.pi / 2, "rad",
        ", where the cosine/sine box of paper 000 Eqs. (20)-(22) is valid",
    )  # fmt: skip


def _translation_bounds(bounds: Bounds) -> np.ndarray:
    """``xyz_bounds`` as ``(3, 2)`` rows ``[lo, hi]`` (m), validated (:data:`MAX_TRANSLATION`)."""
    return validate.bounds(
        "xyz_bounds", bounds, MAX_TRANSLATION, "m", ": a hand-eye offset is within the arm's reach"
    )


def _hashable(b: np.ndarray) -> tuple[tuple[float, float], ...]:
    return tuple((float(lo), float(hi)) for lo, hi in b)


@functools.lru_cache(maxsize=32)
def _v0(rpy: tuple[tuple[float, float], ...]) -> float:
    """Proposition 4's ``v0`` for hashable ``(3, 2)`` angle bounds (cached)."""
    R = _rotation_vertices(np.array(rpy))
    return _sphere_minimum(R.reshape(64, 9), 3, _fibonacci_half_sphere(_V0_GRID))


@functools.lru_cache(maxsize=32)
def _mu0(rpy: tuple[tuple[float, float], ...], xyz: tuple[tuple[float, float], ...]) -> float:
    """Remark 5's ``mu0`` for hashable ``(3, 2)`` bounds (cached)."""
    M = pbvs_polytope(np.array(rpy), np.array(xyz))
    Y = np.random.default_rng(_SEED).normal(size=(_MU0_SAMPLES, 6))
    return _sphere_minimum(M.reshape(512, 36), 6, Y / np.linalg.norm(Y, axis=1, keepdims=True))


def _sphere_minimum(vertices: np.ndarray, n: int, directions: np.ndarray) -> float:
    """``min_{|z|=1} dist(0, conv{V_k^T z})`` for ``n x n`` vertices ``V_k`` (rows of
    ``vertices``, flattened): sampled on ``directions``, then refined from the best samples.

    Refinement alternates the two exact partial minimisations of ``|V(xi)^T z|`` over
    ``(xi, z)``: the min-norm point for fixed ``z`` (weights ``xi``), then the left singular
    vector of the smallest singular value of ``V(xi) = sum_k xi_k V_k`` for fixed ``xi``.
    Each step can only decrease the value.
    """
    V = vertices.reshape(-1, n, n)
    values = np.array([float(np.linalg.norm(min_norm_point(z @ V))) for z in directions])
    if values.min() <= _ZERO_DISTANCE:
        return 0.0
    best = min(_alternate(V, z) for z in directions[np.argsort(values)[:_REFINE_STARTS]])
    return 0.0 if best <= _ZERO_DISTANCE else best


def _alternate(V: np.ndarray, z: np.ndarray) -> float:
    """Alternating minimisation of :func:`_sphere_minimum` from ``z``; returns the value."""
    value = np.inf
    for _ in range(_REFINE_STEPS):
        w, xi = min_norm_point(z @ V, return_weights=True)
        new_value = float(np.linalg.norm(w))
        if new_value > value - 1e-13:
            return min(value, new_value)
        value = new_value
        z = np.linalg.svd(np.tensordot(xi, V, axes=1))[0][:, -1]
    return value


def _fibonacci_half_sphere(n: int) -> np.ndarray:
    """``n`` nearly uniform unit vectors with ``z_3 >= 0`` (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    height = k / n
    radius = np.sqrt(1.0 - height**2)
    angle = np.pi * (3.0 - np.sqrt(5.0)) * k
    return np.stack([radius * np.cos(angle), radius * np.sin(angle), height], axis=1)


def _rotation_vertices(rpy_bounds: Bounds) -> np.ndarray:
    box = q_box(rpy_bounds)
    q = np.array(list(itertools.product(*box)))  # (64, 6), q_1 slowest
    return rotation_q(q)


def _translation_vertices(xyz_bounds: Bounds) -> np.ndarray:
    b = _translation_bounds(xyz_bounds)
    return np.array(list(itertools.product(*b)))


@functools.lru_cache(maxsize=32)
def _certified_v0(rpy: tuple[tuple[float, float], ...]) -> tuple[float, float]:
    """``(lower, upper)`` of ``v0`` for hashable ``(3, 2)`` angle bounds (cached)."""
    R = _rotation_vertices(np.array(rpy))
    return _certified_minimum(R, _v0(rpy), _V0_TOLERANCE, _V0_CELLS)


def _mu0_lower(R: np.ndarray, t: np.ndarray, v0_lower: float) -> float:
    """Proven lower bound of ``mu0`` from a proven ``v0_lower`` (docs/paper000.md §1.6).

    A hull point at the unit ``y = (a, b)`` is ``w = (R_l a, R_l b + sum xi_ki t_i x R_k a)``
    with ``R_l`` in ``conv{R_k}``. For any shift ``s``, ``S_s = [[I, 0], [-[s]x, I]]`` maps it to
    ``(R_l a, R_l b + c)`` with ``|c| <= T_s |a|``, ``T_s = max_i |t_i - s| max_k |R_k|_2``; so
    ``|w| |S_s|_2 >= |S_s w|`` and ``|S_s w|^2 >= v0^2 |a|^2 + (v0 |b| - T_s |a|)^2`` (or
    ``v0^2 |a|^2`` where the bracket is negative), whose minimum on the unit circle is the
    smallest eigenvalue of ``[[v0^2, -v0 T_s], [-v0 T_s, v0^2 + T_s^2]]``. The best of 21 shifts
    along the diagonal of the translation box is returned.
    """
    rho = float(np.max(np.linalg.norm(R, ord=2, axis=(1, 2))))
    v = v0_lower
    best = 0.0
    for fraction in np.linspace(0.0, 1.0, 21):
        shift = t.min(axis=0) + fraction * (t.max(axis=0) - t.min(axis=0))
        T = float(np.max(np.linalg.norm(t - shift, axis=1))) * rho
        smallest = np.linalg.eigvalsh(np.array([[v * v, -v * T], [-v * T, v * v + T * T]]))[0]
        S = np.eye(6)
        S[3:, :3] = -hat(shift)
        best = max(best, float(np.sqrt(max(smallest, 0.0))) / float(np.linalg.norm(S, 2)))
    return max(best - _ROUNDING, 0.0)


def _certified_minimum(
    V: np.ndarray, upper: float, tolerance: float, max_cells: int
) -> tuple[float, float]:
    """Proven ``(lower, upper)`` of ``min_{|z|=1} dist(0, conv{V_k^T z})`` for ``(N, n, n)``
    vertices ``V``, starting from an attained value ``upper`` (best first branch and bound).

    Cells are the cones over spherical simplices; the first ones are the ``2^(n-1)`` orthants
    with a positive first axis (``z`` and ``-z`` give the same distance). Returns ``(0,
    upper)`` as soon as a sampled distance is zero (below 1e-12).
    """
    n = V.shape[1]
    heap: list[tuple[float, int, np.ndarray]] = []
    for signs in itertools.product((1.0, -1.0), repeat=n - 1):
        cell = np.diag([1.0, *signs])
        heap.append((_cell_bound(V, cell), len(heap), cell))
    heapq.heapify(heap)
    count = len(heap)
    while count < max_cells and upper > _ZERO_DISTANCE:
        bound, _, cell = heap[0]
        if bound >= (1.0 - tolerance) * upper:
            return bound, upper
        heapq.heappop(heap)
        gram = cell @ cell.T
        a, b = np.unravel_index(np.argmin(gram), gram.shape)  # the longest edge
        middle = (cell[a] + cell[b]) / np.linalg.norm(cell[a] + cell[b])
        upper = min(upper, float(np.linalg.norm(min_norm_point(middle @ V))))
        for replaced in (a, b):
            child = cell.copy()
            child[replaced] = middle
            heapq.heappush(heap, (_cell_bound(V, child), count, child))
            count += 1
    return (0.0 if upper <= _ZERO_DISTANCE else max(heap[0][0], 0.0)), upper


def _cell_bound(V: np.ndarray, cell: np.ndarray) -> float:
    """Proven lower bound of the distance over the cone of the unit rows of ``cell``:
    ``min_p p.u`` over the points ``V_k^T q_m`` for the unit ``u`` of their min-norm point
    (any unit ``u`` gives a valid bound; the min-norm point gives the best one)."""
    points = np.einsum("mi,kij->mkj", cell, V).reshape(-1, V.shape[1])
    w = min_norm_point(points)
    norm = float(np.linalg.norm(w))
    if norm <= _ZERO_DISTANCE:
        return 0.0
    return max(float(np.min(points @ w)) / norm - _ROUNDING, 0.0)


@functools.lru_cache(maxsize=32)
def _certified_mu0(
    rpy: tuple[tuple[float, float], ...], xyz: tuple[tuple[float, float], ...]
) -> tuple[float, float]:
    """``(lower, upper)`` of ``mu0`` for hashable ``(3, 2)`` bounds (cached; docs/paper000.md
    §1.6).

    Best-first branch and bound on ``S^5`` up to sign. A cell is the cone over a box
    ``[lo, hi]`` of the gnomonic coordinates of a face of the cube (``y_face = 1``, the other
    five coordinates in ``[-1, 1]``): the six faces cover every direction or its negative, and
    a split at one midpoint keeps the cover exact. The lowest cell (bound of
    :func:`_mu0_cell_bound`, or its parent's if higher: a child is part of its parent) is
    halved along its angularly longest side, the children's separating maps starting from the
    parent's, until that bound is within 2 % of the smallest distance sampled, or 32 cells are
    spent. The result is the better of the lowest cell bound and the closed form of
    :func:`_mu0_lower`; the search is skipped when the closed form is already within 2 %.
    """
    v0_lower = _certified_v0(rpy)[0]
    if v0_lower <= 0.0:
        return 0.0, _mu0(rpy, xyz)
    R, t = pbvs_factors(np.array(rpy), np.array(xyz))[:2]
    closed = _mu0_lower(R, t, v0_lower)
    upper = _mu0(rpy, xyz)
    if closed >= (1.0 - _MU0_TOLERANCE) * upper:
        return closed, upper
    M = pbvs_polytope(np.array(rpy), np.array(xyz))
    heap: list[tuple[float, int, int, np.ndarray, np.ndarray, np.ndarray]] = []
    for face in range(6):
        lo, hi = -np.ones(5), np.ones(5)
        bound, value, K = _mu0_cell_bound(M, face, lo, hi, None)
        upper = min(upper, value)
        heap.append((bound, face, face, lo, hi, K))
    heapq.heapify(heap)
    count = len(heap)
    while heap[0][0] < (1.0 - _MU0_TOLERANCE) * upper and count + 2 <= _MU0_CELLS:
        parent, _, face, lo, hi, K = heapq.heappop(heap)
        axis = _longest_side(face, lo, hi)
        lower_hi, upper_lo = hi.copy(), lo.copy()
        lower_hi[axis] = upper_lo[axis] = 0.5 * (lo[axis] + hi[axis])
        for child_lo, child_hi in ((lo, lower_hi), (upper_lo, hi)):
            bound, value, child_K = _mu0_cell_bound(M, face, child_lo, child_hi, K)
            upper = min(upper, value)
            heapq.heappush(heap, (max(bound, parent), count, face, child_lo, child_hi, child_K))
            count += 1
    return max(closed, heap[0][0]), upper


def _gnomonic(face: int, x: np.ndarray) -> np.ndarray:
    """Unit directions of the gnomonic coordinates ``x`` (``(..., 5)``) of a cube face."""
    y = np.insert(x, face, 1.0, axis=-1)
    return y / np.linalg.norm(y, axis=-1, keepdims=True)


def _longest_side(face: int, lo: np.ndarray, hi: np.ndarray) -> int:
    """The box axis whose two face centres are farthest apart on the sphere."""
    ends = np.tile((lo + hi) / 2, (2, 5, 1))
    ends[0, range(5), range(5)], ends[1, range(5), range(5)] = lo, hi
    return int(np.argmin(np.sum(_gnomonic(face, ends[0]) * _gnomonic(face, ends[1]), axis=1)))


def _mu0_cell_bound(
    M: np.ndarray, face: int, lo: np.ndarray, hi: np.ndarray, start: np.ndarray | None
) -> tuple[float, float, np.ndarray]:
    """Proven lower bound of ``dist(0, conv{M_j^T y})`` over the unit ``y`` of a cell, the
    distance ``f_c`` at its centre and the separating map ``K`` (docs/paper000.md §1.6,
    "Certified bounds").

    Any ``u != 0`` gives ``dist >= min_j u.M_j^T y / |u|``; take ``u = K y``. By AM-GM ``|Ky|
    |y| <= y^T D y``, ``D = (K^T K / f_c + f_c I) / 2``, and the cone of the box (with its
    negative) is exactly where the five ``y^T C_a y`` of :func:`_box_constraints` are ``>= 0``;
    so if ``S_j - sum_a tau_ja C_a - gamma D`` is positive semidefinite for every ``j``, with
    ``S_j = sym(M_j K)`` and any ``tau_ja >= 0`` (S-procedure), then ``u.M_j^T y >= gamma |u|
    |y|`` on the cell. ``(K, tau)`` come from :func:`_separating_map`, started at ``start`` (the
    parent's ``K``; ``f_c I`` if ``None``). ``gamma`` is the smallest eigenvalue of ``L^-1 (S_j
    - sum_a tau_ja C_a) L^-T`` (``D = L L^T``), less ``1e-9 |L^-1|_F^2 max_j (|M_j|_F |K|_F +
    sum_a tau_ja |C_a|_F)`` for the rounding of the products and eigenvalues, and divided by
    ``1 + |L^-1 D L^-T - I|_F`` (plus ``1e-9 |L^-1|_F^2 |D|_F``) for the computed ``L^-1``.
    """
    centre = _gnomonic(face, (lo + hi) / 2)
    value = float(np.linalg.norm(min_norm_point(centre @ M)))
    K = value * np.eye(6) if start is None else start
    if value <= _ZERO_DISTANCE:
        return 0.0, value, K
    C = _box_constraints(face, lo, hi)
    K, taus = _separating_map(M, C, K, value)
    W, E, Li, D = _whitened(M, C, K, value)
    gamma = float(np.min(np.linalg.eigvalsh(W - np.einsum("ja,akl->jkl", taus, E))[:, 0]))
    whitening = float(np.linalg.norm(Li)) ** 2  # |L^-1|_F^2: the growth of the rounding
    sizes = np.linalg.norm(M, axis=(1, 2)) * np.linalg.norm(K)  # >= |sym(M_j K)|_F
    sizes += taus @ np.linalg.norm(C, axis=(1, 2))
    residual = float(np.linalg.norm(Li @ D @ Li.T - np.eye(6)))
    residual += _EIG_MARGIN * whitening * float(np.linalg.norm(D))
    bound = (gamma - _EIG_MARGIN * whitening * float(sizes.max())) / (1.0 + residual) - _ROUNDING
    return (bound if bound > 0.0 else 0.0), value, K  # 0 for a NaN too


def _box_constraints(face: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(5, 6, 6)`` matrices ``C_a = sym(l_a h_a^T)``, ``l_a = e_a - lo_a e_f``, ``h_a = hi_a
    e_f - e_a``: ``y^T C_a y = (y_a - lo_a y_f)(hi_a y_f - y_a)``, and all five are ``>= 0``
    exactly on the cone over the box of the face ``f`` and its negative (``y_f = 0`` forces
    ``y = 0``, otherwise divide by ``y_f^2``)."""
    eye = np.eye(6)
    axes = np.delete(np.arange(6), face)
    low = eye[axes] - lo[:, None] * eye[face]
    high = hi[:, None] * eye[face] - eye[axes]
    outer = low[:, :, None] * high[:, None, :]
    return 0.5 * (outer + np.swapaxes(outer, 1, 2))


def _whitened(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``L^-1 sym(M_j K) L^-T``, ``L^-1 C_a L^-T``, ``L^-1`` and ``D = (K^T K / scale + scale I)
    / 2 = L L^T`` of :func:`_mu0_cell_bound`."""
    D = 0.5 * (K.T @ K / scale + scale * np.eye(6))
    Li = np.linalg.inv(np.linalg.cholesky(D))
    S = M @ K
    return Li @ (0.5 * (S + np.swapaxes(S, 1, 2))) @ Li.T, Li @ C @ Li.T, Li, D


def _separating_map(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(K, tau)`` (``(6, 6)``, ``(512, 5)``) raising ``min_j lambda_min`` of the pencil
    ``(S_j - sum_a tau_ja C_a, D)`` of :func:`_mu0_cell_bound`, from ``K`` and ``tau = 0``.

    For a fixed ``gamma >= 0`` the condition of :func:`_mu0_cell_bound` is convex in ``(K,
    tau)`` (``D`` is convex in ``K``), so the problem is quasi-concave; it need not be solved
    exactly, since any ``(K, tau)`` gives a valid certificate. L-BFGS-B ascends the soft
    minimum ``-mu log sum exp(-lambda / mu)`` of the eigenvalues (gradients ``M_j^T v v^T -
    lambda K v v^T / scale`` in ``K`` and ``-v^T C_a v`` in ``tau_ja`` for an eigenvector ``v``
    with ``v^T D v = 1``) with ``mu`` shrinking from 0.1 to 0.01 of the bound. It works on the
    32 lowest vertices, the others taking the median of their multipliers, and adds up to 16
    vertices that come within ``3 mu`` of the minimum after each round. Returns the best pair
    met (``scale``: the centre's distance ``f_c``).
    """
    rows, multipliers = np.arange(len(M)), np.zeros((len(M), len(C)))
    lowest = _pencil_minima(M, C, K, multipliers, scale)
    best = (float(lowest.min()), K, multipliers.copy())
    working = np.argsort(lowest)[:_WORKING_ROWS]
    for relative in _SOFT_MIN:
        for _ in range(_ASCENT_ROUNDS):
            mu = relative * max(abs(best[0]), 0.05 * scale)
            result = minimize(
                _soft_minimum,
                np.concatenate([K.ravel() / scale, multipliers[working].ravel()]),
                args=(M[working], C, scale, mu),
                jac=True,
                method="L-BFGS-B",
                bounds=[(None, None)] * 36 + [(0.0, None)] * (len(working) * len(C)),
                options={"maxiter": _ASCENT_STEPS},
            )
            K = result.x[:36].reshape(6, 6) * scale
            multipliers[working] = result.x[36:].reshape(len(working), len(C))
            others = np.setdiff1d(rows, working)
            multipliers[others] = np.median(multipliers[working], axis=0)
            lowest = _pencil_minima(M, C, K, multipliers, scale)
            if lowest.min() > best[0]:
                best = (float(lowest.min()), K, multipliers.copy())
            close = others[lowest[others] < lowest[working].min() + 3.0 * mu]
            if len(close) == 0:
                break
            working = np.concatenate([working, close[np.argsort(lowest[close])[:_ADDED_ROWS]]])
    return best[1], best[2]


def _pencil_minima(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, taus: np.ndarray, scale: float
) -> np.ndarray:
    """``lambda_min`` of the pencil ``(S_j - sum_a tau_ja C_a, D)`` for every vertex ``j``."""
    W, E = _whitened(M, C, K, scale)[:2]
    return np.linalg.eigvalsh(W - np.einsum("ja,akl->jkl", taus, E))[:, 0]


def _soft_minimum(
    x: np.ndarray, M: np.ndarray, C: np.ndarray, scale: float, mu: float
) -> tuple[float, np.ndarray]:
    """Minus the soft minimum of :func:`_separating_map` over ``x = (K / scale, tau)`` and its
    gradient, both divided by ``scale``."""
    K = x[:36].reshape(6, 6) * scale
    taus = x[36:].reshape(len(M), len(C))
    W, E, Li = _whitened(M, C, K, scale)[:3]
    lam, Z = np.linalg.eigh(W - np.einsum("ja,akl->jkl", taus, E))
    V = Li.T @ Z  # generalised eigenvectors, v^T D v = 1
    weights = np.exp((lam.min() - lam) / mu)
    total = float(weights.sum())
    weights /= total
    P = np.einsum("jki,jli,ji->jkl", V, V, weights)
    weighted = np.einsum("jki,jli,ji->kl", V, V, weights * lam)
    grad_K = np.einsum("jmk,jml->kl", M, P) - K @ weighted / scale
    grad_tau = -np.einsum("jkl,akl->ja", P, C)
    value = float(lam.min()) - mu * np.log(total)
    return -value / scale, -np.concatenate([grad_K.ravel() * scale, grad_tau.ravel()]) / scale
