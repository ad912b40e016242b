"""``python -m benchmarks qp``: the MFPT min-norm problem of paper 000, solvers side by side.

For ``--n`` random errors ``y`` (``|y_t| = 0.2`` m, rotation 0.35 rad, random directions, like
docs/paper000.md §1.8) every solver computes ``w*`` over the 512 rows ``M_j^T y`` (Eq. (36)): the
exact solver (Wolfe, docs/conventions.md §0), piqp in the lifted and the dense form, and every other
installed qpsolvers backend in the lifted form. Each timed call starts from ``y`` (``Omega(y)`` is
built by :func:`controllers.omega` inside the timing). Solvers are interleaved in one process: with
``--interleave round`` (default) each of ``--repeats`` rounds runs the solvers in a shuffled
order, each over all ``y`` (steady state, as in a control loop); with ``--interleave call`` the
order is shuffled for every ``y`` (every call starts with caches used by another solver). Each
``(solver, y)`` time is the median over the repeats. A last row
times the exact solver warm-started from the previous support along a linearised closed loop
(``y <- y - tau eta Ad_{H^-1} w*``, CAM-a): on this noise-free path the warm start pays; in the
env's loop, with PnP noise, it does not (:class:`controllers.PBVSMFPT` starts cold).
The table reports median and p90 time, the ratio of medians to the exact solver, and the
largest disagreement in the objective ``|w*|^2`` with the exact solver.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import qpsolvers
from tqdm import tqdm

from benchmarks import command_parser
from benchmarks._provenance import provenance
from controllers import min_norm_point, min_norm_point_qp, omega, pbvs_factors, ypr_rotation
from controllers.geometry import adjoint, inverse, pose

DEG = np.pi / 180.0
BOUNDS = {
    "MFPT-1": ((1 * DEG, 30 * DEG), (0.001, 0.1)),
    "MFPT-4": ((1 * DEG, 45 * DEG), (0.001, 0.5)),
}


def main(argv: list[str]) -> int:
    parser = command_parser("qp", __doc__)
    parser.add_argument("--n", type=int, default=200, help="random errors y (default 200)")
    parser.add_argument("--repeats", type=int, default=3, help="timings per (solver, y)")
    parser.add_argument("--interleave", choices=("round", "call"), default="round")
    parser.add_argument("--bounds", choices=sorted(BOUNDS), default="MFPT-1")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    factors = pbvs_factors(*BOUNDS[args.bounds])
    rng = np.random.default_rng(args.seed)
    ys = [_random_error(rng) for _ in range(args.n)]

    solvers: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "exact (Wolfe)": lambda y: min_norm_point(omega(factors, y))
    }
    for name in qpsolvers.available_solvers:
        forms = ("lifted", "dense") if name == "piqp" else ("lifted",)
        for form in forms:
            solvers[f"{name} {form}"] = _qp_solver(factors, name, form)
    times = {name: np.zeros((args.n, args.repeats)) for name in solvers}
    objective = {name: np.zeros(args.n) for name in solvers}
    for r in tqdm(range(args.repeats), desc="timing rounds", unit="round"):
        if args.interleave == "round":
            schedule = [(name, i) for name in rng.permutation(list(solvers)) for i in range(args.n)]
        else:
            schedule = [(name, i) for i in range(args.n) for name in rng.permutation(list(solvers))]
        for name, i in schedule:
            start = time.perf_counter()
            w = solvers[name](ys[i])
            times[name][i, r] = time.perf_counter() - start
            objective[name][i] = w @ w
    warm = _warm_closed_loop(factors, ys[0], args.n, args.repeats)

    exact = float(np.median(np.median(times["exact (Wolfe)"], axis=1)))
    print(
        f"# MFPT min-norm point, {args.bounds} bounds, {args.n} random y, 512 points in R^6, "
        f"{args.repeats} repeats, interleaved per {args.interleave}\n"
    )
    print("| solver | median (ms) | p90 (ms) | ratio to exact | max abs objective diff |")
    print("| --- | --- | --- | --- | --- |")
    for name, t in times.items():
        per_y = np.median(t, axis=1)
        diff = float(np.max(np.abs(objective[name] - objective["exact (Wolfe)"])))
        median, p90 = float(np.median(per_y)), float(np.percentile(per_y, 90))
        print(
            f"| {name} | {median * 1e3:.4f} | {p90 * 1e3:.4f} | {median / exact:.1f} | {diff:.1e} |"
        )
    median, p90 = float(np.median(warm)), float(np.percentile(warm, 90))
    print(
        f"| exact, warm start (closed loop) | {median * 1e3:.4f} | {p90 * 1e3:.4f} "
        f"| {median / exact:.1f} | 0 (same solver) |"
    )
    print("\n" + ", ".join(f"{k} {v}" for k, v in provenance().items()))
    return 0


def _random_error(rng: np.random.Generator) -> np.ndarray:
    t, r = rng.normal(size=3), rng.normal(size=3)
    return np.concatenate([0.2 * t / np.linalg.norm(t), 0.35 * r / np.linalg.norm(r)])


def _qp_solver(factors, name: str, form: str) -> Callable[[np.ndarray], np.ndarray]:
    return lambda y: min_norm_point_qp(omega(factors, y), name, form)[0]


def _warm_closed_loop(factors, y0: np.ndarray, n: int, repeats: int) -> np.ndarray:
    """Median-of-repeats times of warm-started exact solves along a linearised MFPT loop."""
    J = adjoint(inverse(pose(ypr_rotation(0.09, 0.27, 0.09), (0.03, 0.07, 0.03))))
    y, support, ys, supports = y0, None, [], []
    for _ in range(n):
        ys.append(y)
        supports.append(support)
        w, xi = min_norm_point(omega(factors, y), return_weights=True, start=support)
        support = np.flatnonzero(xi)
        y = y - 0.15 * 0.5 * J @ w
    times = np.zeros((n, repeats))
    for r in range(repeats):
        for i, (y, support) in enumerate(zip(ys, supports, strict=True)):
            start = time.perf_counter()
            min_norm_point(omega(factors, y), return_weights=True, start=support)
            times[i, r] = time.perf_counter() - start
    return np.median(times, axis=1)
