"""``python -m benchmarks pbvs``: paper 000's regulation experiments on ``vsenvs/PBVSArm-v1``.

* The certified non-singularity margins v0, mu0 of every bound set (docs/paper000.md §1.6).
* Table 1: the six MFPT scenarios (eta = 0.5) and the gradient law (rho = 0.4, Eq. (40)),
  N starts each (0.2 m / 0.35 rad), median / max time to the 1 mm / 0.01 rad tolerance on the
  true error, beside the idealised times of docs/paper000.md §1.8 (no servo, no sensor), in
  the log coordinates, in the paper's Euler coordinates (Eq. (15)) and with one period of
  latency (the real loop's ~150 ms image processing).
* The gradient law with a miscalibrated hand-eye pose (rotation 0-135 deg, 0-20 mm) against
  MFPT whose bounds contain the true pose: success, time, monotone |y|, oscillation.
* The Fig. 4 run with and without latency beside the caption's error levels.
* ``results/pbvs_fig5.png``: error components vs time with the tolerance bands (Fig. 5 style).
* ``results/pbvs_fig4.png``: camera frames of one MFPT-1 run over the final (desired) view
  (Fig. 4 style).
* An eta sweep at the paper's 0.15 s period (with and without latency) and at 0.05 s
  (000 Remark 4: where chattering starts; the usable gain is
  bounded by eta * tau; a faster solver allows a shorter period and so a higher gain), with
  the measured min-norm solver time per step.

Writes ``results/pbvs.md`` and prints it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import matplotlib
import numpy as np
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks import command_parser
from benchmarks._files import save_figure, write_text
from benchmarks._provenance import provenance
from controllers import PBVSMFPT, PBVSGradient, certify_nonsingularity
from vsenvs.envs.pbvs_arm import RPY_BOUNDS, SCENARIOS, XYZ_BOUNDS

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ENV_ID = "vsenvs/PBVSArm-v1"
#: docs/paper000.md §1.8, recommended y, eta = 0.5: idealised median / max time to tolerance (s).
IDEALISED_TIMES = {
    "MFPT-1": (13.3, 16.6),
    "MFPT-2": (21.4, 25.6),
    "MFPT-3": (54.8, 82.3),
    "MFPT-4": (21.1, 27.6),
    "MFPT-5": (21.0, 26.7),
    "MFPT-6": (54.1, 71.5),
    "gradient": (12.9, 13.9),
}
#: docs/paper000.md §1.6: the reference v0 and mu0 (sampled and refined, reproduced to 5 digits).
SPEC_V0 = {"RPY-a": 0.72648, "RPY-b": 0.42685, "RPY-c": 0.11767}
SPEC_MU0 = {
    ("RPY-a", "XYZ-a"): 0.675,
    ("RPY-a", "XYZ-b"): 0.48314,
    ("RPY-b", "XYZ-a"): 0.4078,
    ("RPY-b", "XYZ-b"): 0.30147,
    ("RPY-c", "XYZ-a"): 0.1035,
    ("RPY-c", "XYZ-b"): 0.05936,
}


def scenario_kwargs(name: str) -> dict:
    """``gym.make`` kwargs of a Table 1 scenario."""
    camera, rpy, xyz = SCENARIOS[name]
    return {"hand_eye": camera, "hand_eye_bounds": (RPY_BOUNDS[rpy], XYZ_BOUNDS[xyz])}


def episode(env: gym.Env, policy, seed: int, max_steps: int = 1000, frames_at=()) -> dict:
    """One episode; returns time to tolerance (s or None), the true-error trace, frames and how
    it ended (``"success"``, ``"timeout"``, ``"joint limit"``, ``"board lost"``)."""
    obs, info = env.reset(seed=seed)
    period = env.unwrapped.control_period
    errors, frames, state, solve = [info["error_true"]], {}, None, 0.0
    hit = None
    for k in range(max_steps):
        if k in frames_at:
            frames[k] = env.unwrapped.sim.render("camera", 640, 512)
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state, episode_start=np.array([k == 0]))
        solve += time.perf_counter() - t0
        obs, _, terminated, truncated, info = env.step(action)
        errors.append(info["error_true"])
        if info["is_success"] and hit is None:
            hit = (k + 1) * period
        if terminated or truncated:
            break
    end = "success" if info["is_success"] else "timeout"
    if info["at_joint_limit"]:
        end = "joint limit"
    elif terminated and not info["is_success"]:
        end = "board lost"
    frames["final"] = env.unwrapped.sim.render("camera", 640, 512)
    steps = len(errors) - 1
    return {
        "time": hit,
        "errors": np.array(errors),
        "period": period,
        "frames": frames,
        "solve_ms": 1e3 * solve / steps,
        "end": end,
    }


LAG = {"latency": 0.15}  # one control period: the observation is the previous period's
#: Table 1 variants: the idealised loop's coordinates, the paper's Eq. (15), and the real loop's
#: one-period latency (docs/paper000.md §1.7 item 12).
TABLE1_VARIANTS = {
    "log": {},
    "euler (Eq. 15)": {"error_coordinates": "euler"},
    "log, latency 0.15 s": LAG,
}


def table1(starts: int) -> tuple[list[str], dict]:
    """Table 1 under every variant of :data:`TABLE1_VARIANTS`: success, median / max time."""
    names = list(TABLE1_VARIANTS)
    lines = [
        "| scenario | law | docs/paper000.md §1.8 ideal (s) | "
        + " | ".join(f"{v}: success, median / max (s)" for v in names)
        + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in names) + " |",
    ]
    first_runs = {}
    jobs = [(name, "MFPT") for name in SCENARIOS] + [("CAM-a", "gradient"), ("CAM-b", "gradient")]
    for name, law in tqdm(jobs, desc="Table 1"):
        cells = []
        for variant, extra in TABLE1_VARIANTS.items():
            if law == "MFPT":
                env = gym.make(ENV_ID, **scenario_kwargs(name), **extra)
                policy = PBVSMFPT.from_env(env, eta=0.5)
            else:
                env = gym.make(ENV_ID, hand_eye=name, **extra)
                env.reset(seed=0)
                policy = PBVSGradient.from_env(env, rho=0.4)
            runs = [episode(env, policy, seed) for seed in range(starts)]
            env.close()
            if variant == "log":
                first_runs[f"{name} {law}"] = runs[0]
            times = [r["time"] for r in runs if r["time"] is not None]
            measured = f"{np.median(times):.1f} / {max(times):.1f}" if times else "—"
            cells.append(f"{len(times)}/{starts}, {measured}")
        ideal = IDEALISED_TIMES[name if law == "MFPT" else "gradient"]
        lines.append(f"| {name} | {law} | {ideal[0]} / {ideal[1]} | " + " | ".join(cells) + " |")
    return lines, first_runs


def trace_metrics(errors: np.ndarray, tolerance=(0.001, 0.01)) -> dict:
    """How a true-error trace ``(steps + 1, 6)`` converges: ``monotone`` (``|y_k|`` never
    grows by more than 1e-4), ``sign_changes`` (crossings of a component from beyond its
    tolerance band on one side to beyond it on the other, summed over the six) and
    ``overshoot`` (largest excursion of a component past zero, as a fraction of its start)."""
    norms = np.linalg.norm(errors, axis=1)
    band = np.repeat(tolerance, 3)
    changes, overshoot = 0, 0.0
    for i in range(6):
        outside = np.sign(errors[:, i]) * (np.abs(errors[:, i]) > band[i])
        signs = outside[outside != 0]
        changes += int(np.count_nonzero(np.diff(signs)))
        start = errors[0, i]
        if abs(start) > band[i]:
            overshoot = max(overshoot, float(np.max(-np.sign(start) * errors[:, i])) / abs(start))
    return {
        "monotone": bool(np.all(np.diff(norms) <= 1e-4)),
        "sign_changes": changes,
        "overshoot": overshoot,
    }


#: Calibration error of the gradient law (the true pose perturbed, docs/paper000.md §1.5).
CALIBRATION_ANGLES_DEG = (0, 2, 5, 10, 20, 45, 90, 135)
CALIBRATION_DISTANCES_MM = (0, 5, 20)


def calibration_sweep(starts: int) -> list[str]:
    """Eq. (40) with a miscalibrated hand-eye pose against MFPT whose bounds contain the true
    one (CAM-a, RPY-b / XYZ-a: the env's defaults), from the same starts; neither is retuned."""
    env = gym.make(ENV_ID)
    lines = [
        "| law | angle (deg) | error (mm) | success | median time (s) | monotone | "
        "sign changes | overshoot | ends | guarantee exp(-eta mu0^2 t) holds |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    mfpt = PBVSMFPT.from_env(env, eta=0.5)
    cells = [("MFPT (bounds RPY-b / XYZ-a)", None, None)]
    cells += [
        ("gradient rho = 0.4", a, d)
        for a in CALIBRATION_ANGLES_DEG
        for d in CALIBRATION_DISTANCES_MM
    ]
    for law, angle, distance in tqdm(cells, desc="calibration sweep"):
        runs = []
        for seed in range(starts):
            if angle is None:
                policy = mfpt
            else:
                env.reset(seed=seed)
                error = (float(np.radians(angle)), distance / 1000.0)
                policy = PBVSGradient.from_env(env, rho=0.4, hand_eye_error=error, seed=seed)
            runs.append(episode(env, policy, seed))
        lines.append(_sweep_row(law, angle, distance, runs, mfpt.guaranteed_rate))
    env.close()
    return lines


def _sweep_row(law: str, angle, distance, runs: list[dict], rate: float) -> str:
    times = [r["time"] for r in runs if r["time"] is not None]
    metrics = [trace_metrics(r["errors"]) for r in runs]
    guarantee = "—"
    if angle is None:
        held = [_within_guarantee(r["errors"], r["period"], rate) for r in runs]
        guarantee = f"{sum(held)}/{len(runs)} (rate {rate:.3f} 1/s)"
    return (
        f"| {law} | {'—' if angle is None else angle} | {'—' if distance is None else distance} "
        f"| {len(times)}/{len(runs)} | {f'{np.median(times):.1f}' if times else '—'} "
        f"| {sum(m['monotone'] for m in metrics)}/{len(runs)} "
        f"| {max(m['sign_changes'] for m in metrics)} "
        f"| {max(m['overshoot'] for m in metrics):.0%} "
        f"| {', '.join(sorted({r['end'] for r in runs}))} | {guarantee} |"
    )


def _within_guarantee(errors: np.ndarray, period: float, rate: float) -> bool:
    """``|y_k| <= |y_0| exp(-rate k period)`` at every step (Remark 1)."""
    norms = np.linalg.norm(errors, axis=1)
    return bool(np.all(norms <= norms[0] * np.exp(-rate * period * np.arange(len(norms))) + 1e-9))


#: Fig. 4 caption (MFPT-1 on the real robot): |y| = 0.429 -> 0.028 at 18.6 s -> 0.002 at 36.8 s.
FIG4_CAPTION = (0.429, (0.028, 18.6), (0.002, 36.8))


def fig4_trace() -> list[str]:
    """The Fig. 4 run (MFPT-1, eta = 0.5, first start) to the caption's error levels, in the
    idealised loop and with one period of latency, beside the caption."""
    (y0, (y1, t1), (y2, t2)) = FIG4_CAPTION
    lines = [
        f"| loop | ‖y_0‖ | time to ‖y‖ <= {y1} (s) | time to ‖y‖ <= {y2} (s) | "
        "rate ln(‖y_0‖ / 0.002) / t (1/s) |",
        "| --- | --- | --- | --- | --- |",
        f"| paper, real robot (Fig. 4 caption) | {y0} | {t1} | {t2} | {np.log(y0 / y2) / t2:.3f} |",
    ]
    for label, extra in (("environment, no latency", {}), ("environment, latency 0.15 s", LAG)):
        env = gym.make(ENV_ID, terminate_on_success=False, **scenario_kwargs("MFPT-1"), **extra)
        run = episode(env, PBVSMFPT.from_env(env, eta=0.5), seed=0, max_steps=400)
        env.close()
        norms = np.linalg.norm(run["errors"], axis=1)
        reached = [np.flatnonzero(norms <= level) for level in (y1, y2)]
        times = [f"{r[0] * run['period']:.1f}" if len(r) else "—" for r in reached]
        rate = np.log(norms[0] / y2) / (reached[1][0] * run["period"]) if len(reached[1]) else 0
        lines.append(f"| {label} | {norms[0]:.3f} | {times[0]} | {times[1]} | {rate:.3f} |")
    return lines


def eta_sweep() -> list[str]:
    """Time to tolerance over eta (first start), at the paper's period with and without one
    period of latency and at 0.05 s; ``*`` marks a run whose ``|y|`` grows at some step
    (:func:`trace_metrics`): Remark 4's chattering, the Lyapunov function no longer decreases
    (component sign changes alone are not chattering: MFPT's min-norm direction is not along
    ``y``)."""
    etas = (0.5, 1.0, 2.0, 4.0, 6.0, 8.0, 12.0, 20.0, 30.0)
    lines = [
        "| scenario | period (s) | latency (s) | "
        + " | ".join(f"eta={e:g}" for e in etas)
        + " | chatters from eta | solver ms/step |",
        "| --- | --- | --- | " + " | ".join("---" for _ in etas) + " | --- | --- |",
    ]
    for name in tqdm(("MFPT-1", "MFPT-3"), desc="eta sweep"):
        for period, latency in ((0.15, 0.0), (0.15, 0.15), (0.05, 0.0)):
            steps = int(round(150 / period))
            env = gym.make(
                ENV_ID,
                control_period=period,
                latency=latency,
                max_episode_steps=steps,
                **scenario_kwargs(name),
            )
            cells, solve, chatter = [], [], None
            for eta in etas:
                policy = PBVSMFPT.from_env(env, eta=eta)
                run = episode(env, policy, seed=0, max_steps=steps)
                oscillates = not trace_metrics(run["errors"])["monotone"]
                if oscillates and chatter is None:
                    chatter = eta
                mark = "*" if oscillates else ""
                cells.append(("—" if run["time"] is None else f"{run['time']:.1f}") + mark)
                solve.append(run["solve_ms"])
            env.close()
            lines.append(
                f"| {name} | {period} | {latency} | "
                + " | ".join(cells)
                + f" | {'—' if chatter is None else f'{chatter:g}'} | {np.mean(solve):.2f} |"
            )
    return lines


def certification() -> list[str]:
    """:func:`controllers.certify_nonsingularity` per bound set: proven lower and attained upper
    bounds beside docs/paper000.md §1.6's values, the relative margin and the time (first call;
    the ``v0`` part of a bound set with translations is cached from its angle row)."""
    rows = [(rpy, None) for rpy in RPY_BOUNDS] + [("[1°, 66.95°]", None)]
    rows += [(rpy, xyz) for rpy in RPY_BOUNDS for xyz in XYZ_BOUNDS]
    lines = [
        "| bounds | v0 lower / upper | §1.6 v0 | mu0 lower / upper | §1.6 mu0 | "
        "lower / upper | time (s) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for rpy, xyz in rows:
        angles = RPY_BOUNDS.get(rpy, (float(np.radians(1.0)), float(np.radians(66.95))))
        t0 = time.perf_counter()
        c = certify_nonsingularity(angles, None if xyz is None else XYZ_BOUNDS[xyz])
        seconds = time.perf_counter() - t0
        lower, upper = (c.v0_lower, c.v0_upper) if xyz is None else (c.mu0_lower, c.mu0_upper)
        mu0 = "—" if xyz is None else f"{c.mu0_lower:.4f} / {c.mu0_upper:.4f}"
        lines.append(
            f"| {rpy}{'' if xyz is None else ' + ' + xyz} | {c.v0_lower:.4f} / {c.v0_upper:.4g} "
            f"| {SPEC_V0.get(rpy, 0.0)} | {mu0} | {SPEC_MU0.get((rpy, xyz), '—')} "
            f"| {lower / upper if upper > 0 else 0.0:.1%} | {seconds:.1f} |"
        )
    return lines


def plot_fig5(runs: dict, path: Path) -> None:
    labels = ["x (m)", "y (m)", "z (m)", "rx (rad)", "ry (rad)", "rz (rad)"]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for key, run in runs.items():
        t = np.arange(len(run["errors"])) * run["period"]
        for i, ax in enumerate(axes.flat):
            ax.plot(t, run["errors"][:, i], label=key, lw=1.2 if "gradient" in key else 0.9)
    for i, ax in enumerate(axes.flat):
        band = 0.001 if i < 3 else 0.01
        ax.axhspan(-band, band, color="red", alpha=0.2)
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("PBVSArm-v1: components of y (true), tolerance bands in red (000 Fig. 5)")
    save_figure(fig, path, dpi=110)


def plot_fig4(path: Path) -> None:
    env = gym.make(ENV_ID, **scenario_kwargs("MFPT-1"))
    instants = (0, 20, 60, 120)
    run = episode(env, PBVSMFPT.from_env(env, eta=0.5), seed=0, frames_at=instants)
    env.close()
    desired = run["frames"]["final"].mean(axis=2)
    norms = np.linalg.norm(run["errors"], axis=1)
    fig, axes = plt.subplots(1, len(instants), figsize=(4 * len(instants), 3.6))
    for ax, k in zip(axes, instants, strict=True):
        current = run["frames"].get(k, run["frames"]["final"]).mean(axis=2)
        overlay = np.stack([current, desired, desired], axis=2) / 255.0  # red: now, cyan: goal
        ax.imshow(overlay)
        k_shown = min(k, len(norms) - 1)
        ax.set_title(f"t = {k_shown * run['period']:.1f} s, |y| = {norms[k_shown]:.3f}")
        ax.axis("off")
    save_figure(fig, path, dpi=100)


def main(argv: list[str]) -> int:
    parser = command_parser("pbvs", __doc__)
    parser.add_argument("--starts", type=int, default=8, help="initial errors per scenario")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument(
        "--sweep-starts", type=int, default=2, help="starts per calibration-sweep cell"
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    certified = certification()
    lines, runs = table1(args.starts)
    calibration = calibration_sweep(args.sweep_starts)
    trace = fig4_trace()
    sweep = eta_sweep()
    plot_fig5(runs, args.out / "pbvs_fig5.png")
    plot_fig4(args.out / "pbvs_fig4.png")
    text = ["## Certified non-singularity (Prop. 4, Remark 5)", "", *certified, ""]
    text += ["## Table 1 (000): time to 1 mm / 0.01 rad, keypoints sensor", "", *lines, ""]
    text += [
        "## Gradient law with a miscalibrated hand-eye pose vs MFPT (CAM-a; first starts)",
        "",
        *calibration,
        "",
        "## Fig. 4 trace (MFPT-1, eta = 0.5, first start): latency vs the caption",
        "",
        *trace,
        "",
        "## eta sweep, first start (time to tolerance, s; —: not within 150 s; *: ‖y‖ grows)",
        "",
        *sweep,
        "",
    ]
    text += ["```json", json.dumps(provenance(), indent=1), "```"]
    write_text(args.out / "pbvs.md", "\n".join(text) + "\n")
    print("\n".join(text))
    return 0
