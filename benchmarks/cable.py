"""``python -m benchmarks cable``: paper 001's P0 -> PT run on ``vsenvs/CableRobot-v1``.

* The P0 -> PT run (Section 6) with ``CableMFPT`` at ``r gamma = 2`` through both sensors
  (``position``: true centre + 1 mm noise; ``rgbd``: rendered frame, red-ball detector):
  steps and seconds to 10 mm on the true error, per-coordinate first steps within 10 mm, beside
  docs/paper001.md §2.6's idealised numbers (no ball dynamics, no sensor) and this module's
  idealised loop.
* A gain sweep ``r gamma`` in {0.5, 1, 2, 4, 8, 16} (position sensor), the unequal radii
  (8, 10, 12) mm and the rig's stepper motors (200 steps per revolution, paper 001 Section 5),
  each beside the idealised loop.
* The largest safe gain: the paper gives no gain rule, so the loop gain ``r gamma`` is swept
  over a seeded grid of starts and targets drawn 3 cm inside the triangle; a gain is safe if
  every pair reaches 10 mm without leaving the valid region (the exits are counted by edge and
  slack cable).
* ``results/cable_fig5.png``: 3-D trajectory with start, end, path, initial and final cables
  (Fig. 5 style); ``results/cable_fig4.png``: x, y, z and ||e|| per step (Fig. 4 style).

Writes ``results/cable.md`` and prints it.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import matplotlib
import numpy as np
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks import command_parser
from benchmarks._files import save_figure, write_text
from benchmarks._provenance import provenance
from controllers import CableMFPT
from vsenvs.envs.cable_robot import P0, PT
from vsenvs.robots.cable import (
    PAPER_MOTORS,
    lengths,
    position,
    random_point,
    realisable,
    region_violation,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ENV_ID = "vsenvs/CableRobot-v1"
TOL = 0.01  # m, Section 6
#: docs/paper001.md §2.6 (idealised, r = 0.01 m): r gamma -> steps to 10 mm.
IDEALISED_STEPS = {0.2: 2836, 0.5: 1134, 1: 566, 2: 283, 4: 214, 8: 133, 16: 69}
IDEALISED_UNEQUAL = 325  # radii (8, 10, 12) mm at r gamma ~ 2
UNEQUAL = (0.008, 0.010, 0.012)
STEPPER = 200  # steps per revolution, paper 001 Section 5
#: Loop gains r gamma of the safe-gain grid, and its (start, target) pairs and their margin (m).
GRID_GAINS = (2, 3, 4, 6, 8, 11, 16, 23, 32)
GRID_PAIRS, GRID_MARGIN = 40, 0.03


def ideal_loop(
    gamma: float,
    radii: np.ndarray,
    p0: np.ndarray = P0,
    p_ref: np.ndarray = PT,
    motors: np.ndarray = PAPER_MOTORS,
    max_steps: int = 5000,
    motor_steps_per_rev: int | None = None,
) -> tuple[np.ndarray, bool]:
    """The idealised loop of docs/paper001.md §2.1: ``l_{k+1} = l_k + diag(r) dtheta_k``, ``p =
    g(l)``.

    ``dtheta_k = -gamma w*(e_k)`` (:meth:`CableMFPT.increment`, no saturation); with
    ``motor_steps_per_rev`` the cables follow the step nearest the summed commanded angle (as
    ``CableRobot``). Runs until ``||e|| < 10 mm``, the lengths become unrealisable or ``p`` leaves
    the valid region, or ``max_steps``. Returns the path ``(steps + 1, 3)`` (m) and whether it
    reached 10 mm.
    """
    controller = CableMFPT(gamma, 1.0, 1.0)
    l, path = lengths(p0, motors), [np.asarray(p0, dtype=float)]
    l0, angles = l, np.zeros(3)
    while len(path) <= max_steps:
        if np.linalg.norm(path[-1] - p_ref) < TOL:
            return np.array(path), True
        increment = controller.increment(path[-1] - p_ref)
        if motor_steps_per_rev is None:
            l = l + np.asarray(radii) * increment
        else:
            angles, step = angles + increment, 2.0 * np.pi / motor_steps_per_rev
            l = l0 + np.asarray(radii) * np.round(angles / step) * step
        if not realisable(l, motors):
            break
        path.append(position(l, motors))
        if region_violation(path[-1], motors) is not None:
            break
    return np.array(path), False


def env_run(gamma: float, **kwargs) -> dict:
    """One P0 -> PT episode in the environment; returns the true path and the outcome."""
    env = gym.make(ENV_ID, max_episode_steps=5000, **kwargs)
    controller = CableMFPT.from_env(env, gamma=gamma)
    obs, info = env.reset(seed=0)
    path, saturated, done = [info["position"]], 0, False
    while not done:
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        path.append(info["position"])
        saturated += info["saturated"]
        done = terminated or truncated
    env.close()
    return {
        "path": np.array(path),
        "saturated": saturated / (len(path) - 1),
        "success": bool(info["is_success"]),
        "period": env.unwrapped.control_period,
        "exit": info["region_violation"],
        "edge": info["violation_edge"],
        "cable": info["violation_cable"],
    }


def firsts(path: np.ndarray) -> str:
    """First steps with ``|e_y|``, ``|e_x|``, ``|e_z|`` < 10 mm (docs/paper001.md §2.6's order)."""
    within = np.abs(path - PT) < TOL
    return ", ".join(
        str(int(np.argmax(within[:, i]))) if within[:, i].any() else "-" for i in (1, 0, 2)
    )


def monotone(path: np.ndarray, slack: float = 0.0) -> str:
    return "yes" if np.all(np.diff(np.linalg.norm(path - PT, axis=1)) <= slack) else "no"


def row(label: str, spec: int | str, ideal: tuple[np.ndarray, bool], run: dict) -> str:
    ideal_steps = len(ideal[0]) - 1 if ideal[1] else "left region"
    steps = len(run["path"]) - 1
    exit_reason = run["exit"].split(":")[0] if run["exit"] else "time limit"
    outcome = f"{steps}" if run["success"] else f"{steps} (failed: {exit_reason})"
    return (
        f"| {label} | {spec} | {ideal_steps} | {outcome} | {steps * run['period']:.1f} | "
        f"{run['saturated']:.0%} | {monotone(run['path'], 2e-3)} | {firsts(ideal[0])} | "
        f"{firsts(run['path'])} |"
    )


def grid_pairs(n: int = GRID_PAIRS, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` (start, target) pairs drawn ``GRID_MARGIN`` inside the triangle (seeded)."""
    rng = np.random.default_rng(seed)
    return [
        (random_point(rng, PAPER_MOTORS, GRID_MARGIN), random_point(rng, PAPER_MOTORS, GRID_MARGIN))
        for _ in range(n)
    ]


def safe_gains(pairs: list[tuple[np.ndarray, np.ndarray]], gains=GRID_GAINS) -> list[str]:
    """Per loop gain ``r gamma``: how many pairs reach 10 mm in the environment (and in the
    idealised loop) and the env's exits by edge and slack cable.

    Some pairs fail at every gain (MFPT moves one or two motors at a time, so its path is not
    straight and can cross an edge); the gain is not the cause there. The largest safe gain is
    the largest of ``gains`` at which, and at every lower one, every pair reached at the lowest
    gain is reached.
    """
    lines = [
        "| r gamma | env: reached 10 mm | env exits (edge: slack cable) | idealised: reached "
        "10 mm |",
        "| --- | --- | --- | --- |",
    ]
    feasible, safe, broken, r = None, None, False, 0.01
    for rgamma in tqdm(sorted(gains), desc="safe-gain grid", unit="gain"):
        runs = [env_run(rgamma / r, p_start=a, p_ref=b) for a, b in pairs]
        ideal = sum(ideal_loop(rgamma / r, np.full(3, r), a, b)[1] for a, b in pairs)
        exits: dict[str, int] = {}
        for run in runs:
            if run["exit"]:
                key = f"{run['edge'] or '-'}: {run['cable'] or '-'}"
                exits[key] = exits.get(key, 0) + 1
        reached = {k for k, run in enumerate(runs) if run["success"]}
        feasible = reached if feasible is None else feasible
        broken = broken or not feasible <= reached
        safe = safe if broken else rgamma
        text = ", ".join(f"{k} ×{v}" for k, v in sorted(exits.items())) or "none"
        lines.append(
            f"| {rgamma:g} | {len(reached)}/{len(pairs)} | {text} | {ideal}/{len(pairs)} |"
        )
    never = sorted(set(range(len(pairs))) - feasible)
    lines += [
        "",
        f"Pairs not reached at r gamma = {min(gains):g}: {len(never)} "
        + "; ".join(
            f"{pairs[k][0].round(3).tolist()} -> {pairs[k][1].round(3).tolist()}" for k in never
        ),
        f"Largest safe loop gain on this grid: r gamma = {safe:g}.",
    ]
    return lines


def plot_fig5(runs: dict[str, dict], path: Path) -> None:
    """3-D view: start (green), end (orange), path, initial and final cables, projections."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*PAPER_MOTORS[[0, 1, 2, 0]].T, color="grey", lw=0.8)
    for name, run in runs.items():
        ax.plot(*run["path"].T, lw=2.0, label=f"path ({name} sensor)")
    start, end = runs["position"]["path"][[0, -1]]
    for point, color in ((start, "green"), (end, "orange")):
        ax.scatter(*point, color=color, s=120)
        ax.scatter(point[0], point[1], 0.0, color=color, s=12)
        for motor in PAPER_MOTORS:
            ax.plot(*np.stack([motor, point]).T, "--", color=color, lw=1.0)
    ax.scatter(*PT, marker="x", color="k", s=60, label="target PT")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", zlim=(0.0, 0.7))
    ax.set_box_aspect(np.ptp(np.vstack([PAPER_MOTORS, [0.0, 0.0, 0.0]]), axis=0))
    ax.view_init(elev=25, azim=-130)
    ax.legend(loc="upper left", fontsize=8)
    save_figure(fig, path, dpi=120)


def plot_fig4(runs: dict[str, dict], path: Path) -> None:
    """x, y, z and ||e|| per step against the target and the 10 mm threshold."""
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.2))
    for name, run in runs.items():
        p = run["path"]
        for i, ax in enumerate(axes[:3]):
            ax.plot(p[:, i], label=name)
        axes[3].plot(np.linalg.norm(p - PT, axis=1), label=name)
    for i, (ax, label) in enumerate(
        zip(axes, ("x (m)", "y (m)", "z (m)", "||e|| (m)"), strict=True)
    ):
        ax.axhline(PT[i] if i < 3 else TOL, ls=":", color="tab:orange")
        ax.set(xlabel="step", ylabel=label)
    axes[3].legend()
    save_figure(fig, path, dpi=120)


def main(argv: list[str]) -> int:
    parser = command_parser("cable", __doc__)
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument(
        "--gains",
        type=float,
        nargs="+",
        default=[0.5, 1, 2, 4, 8, 16],
        help="loop gains r gamma of the sweep (dimensionless)",
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    r = 0.01
    cases = [("position", 2.0, {}), ("rgbd", 2.0, {"sensor": "rgbd"})]
    cases += [(f"position, r gamma = {g:g}", g, {}) for g in args.gains if g != 2.0]
    cases += [("position, radii (8, 10, 12) mm", 2.0, {"pulley_radii": np.array(UNEQUAL)})]
    cases += [(f"position, stepper {STEPPER} steps/rev", 2.0, {"motor_steps_per_rev": STEPPER})]
    lines = [
        "| run | reference steps (docs/paper001.md §2.6) | idealised steps | env steps | env s "
        "| saturated | monotone | idealised y, x, z | env y, x, z |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    runs = {}
    for label, rgamma, kwargs in tqdm(cases, desc="cable runs", unit="run"):
        radii = kwargs.get("pulley_radii", np.full(3, r))
        run = env_run(rgamma / r, **kwargs)
        spec = IDEALISED_UNEQUAL if "pulley_radii" in kwargs else IDEALISED_STEPS.get(rgamma, "-")
        lines.append(
            row(
                f"{label} (r gamma = {rgamma:g})" if rgamma == 2.0 else label,
                spec,
                ideal_loop(
                    rgamma / r, radii, motor_steps_per_rev=kwargs.get("motor_steps_per_rev")
                ),
                run,
            )
        )
        if label in ("position", "rgbd"):
            runs[label] = run
    pairs = grid_pairs()
    grid = safe_gains(pairs)
    plot_fig5(runs, args.out / "cable_fig5.png")
    plot_fig4(runs, args.out / "cable_fig4.png")
    meta = provenance()
    report = "\n".join(
        [
            "# Cable robot, paper 001: P0 -> PT (10 mm on the true error)",
            "",
            f"P0 = {P0.tolist()} m, PT = {PT.tolist()} m, pulley radii 0.01 m unless stated, "
            "control period 0.1 s, action_scale 10 rad/s, position noise 1 mm (the idealised "
            "loop has none). y, x, z: first step with that error component < 10 mm. "
            "Saturated: steps whose command exceeded action_scale and was scaled down "
            "(direction kept). Monotone: ||e_true|| never grows by more than 2 mm in a step.",
            "",
            *lines,
            "",
            "Figures: cable_fig5.png (3-D, Fig. 5 style), cable_fig4.png (per coordinate, "
            "Fig. 4 style).",
            "",
            f"## Largest safe gain: {len(pairs)} (start, target) pairs drawn {GRID_MARGIN} m "
            "inside the triangle (seed 0), position sensor, at most 5000 steps",
            "",
            *grid,
            "",
            "Provenance: " + ", ".join(f"{k} {v}" for k, v in meta.items()),
        ]
    )
    write_text(args.out / "cable.md", report + "\n")
    print(report)
    return 0
