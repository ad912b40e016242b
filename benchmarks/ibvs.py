"""``python -m benchmarks ibvs``: paper 002's Figs. 8-9 campaign, hidden oscillations, tracking.

Writes ``results/ibvs.md`` (tables), ``results/ibvs_campaign.png`` (Figs. 8-9 style) and
``results/ibvs_tracking.png`` (Figs. 13-14 style), and prints the tables:

1. the campaign (ideal device, 1 % depth noise, p0 = (0.3, 0, 0) m, seed 0): first time the
   true e_M < 2 mm for Prop. 3 beside docs/paper002.md §3.4's idealised times, and each time divided
   by the velocity-limited lower bound ``max(|p0|/v^M, theta0/w^M)``;
2. the classical law (constant and saturated gains) against Prop. 3 on set B / r_a;
3. hidden oscillations: sample intervals in which ``|e(t)|`` rises (20 sub-samples of the exact
   motion), noise-free, 150 deg about r_a, classical ``lambda T = 1.5`` (clipped by the action
   box far from the goal, so its oscillations start near it) against Prop. 3;
4. the iiwa 7 from a few starts, with both sensors' settling times against the same bound;
5. the grasp start of 002 §V-C on both devices under every ``velocity_limit_rule`` (and the
   paper's landing guideline): settling time, peak joint speed, the servo's joint-speed scaling.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import matplotlib
import numpy as np
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the environments)
from benchmarks import command_parser
from benchmarks._files import save_figure, write_text
from benchmarks._provenance import provenance
from controllers import IBVSClassic, IBVSLyapunovGain, project_error, sampled_step
from controllers.geometry import log_so3

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

THETAS = (180, 179, 170, 160, 150, 140, 120)
AXES = ("ra", "rb", "rab")
#: docs/paper002.md §3.4, "paper" convention, seconds to e_M < 2 mm (set / axis -> one per theta).
IDEALISED_TIMES = {
    ("rectangle", "ra"): (20.90, 19.45, 14.95, 12.35, 10.15, 8.70, 6.35),
    ("rectangle", "rb"): (20.55, 19.00, 13.55, 10.50, 8.80, 7.50, 6.05),
    ("rectangle", "rab"): (20.75, 19.20, 14.05, 11.15, 9.15, 7.80, 6.00),
    ("box", "ra"): (22.00, 20.10, 15.60, 12.70, 10.80, 9.15, 6.50),
    ("box", "rb"): (20.85, 19.05, 13.65, 10.65, 8.80, 7.45, 6.20),
    ("box", "rab"): (23.65, 21.60, 15.95, 12.70, 10.60, 8.95, 6.80),
}
CAMPAIGN = {"robot": "ideal", "check_visibility": False, "initial_translation": (0.3, 0.0, 0.0)}
IIWA_STARTS = (
    {"seed": 0},
    {"seed": 1},
    {"seed": 2},
    {
        "initial_rotation_deg": 120,
        "initial_axis": (0, 0, 1),
        "initial_translation": (0.02, 0, 0.05),
    },
    {
        "initial_rotation_deg": 60,
        "initial_axis": (0, 0, 1),
        "initial_translation": (0.03, -0.03, 0.05),
    },
)

#: The start of 002 §V-C (the grasp): 17 deg about r(0), translation p(0) (m).
GRASP_START = {
    "initial_rotation_deg": 17,
    "initial_axis": (0.0415, -0.9989, -0.0208),
    "initial_translation": (0.0647, 0.0146, 0.1145),
}
RULES = ("nominal", "joint", "svd", "paper")


def episode(
    env_id: str,
    law: str = "prop3",
    gain: float = 1.0,
    seed: int = 0,
    landing: str = "constants",
    **kwargs,
) -> dict:
    """One episode; returns the true features, twists, limits and infos per step.

    ``landing`` goes to :meth:`IBVSLyapunovGain.from_env` (``law="prop3"``).
    """
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    if law == "prop3":
        policy = IBVSLyapunovGain.from_env(env, landing=landing)
    else:
        policy = IBVSClassic.from_env(env, gain=gain, saturate=law == "saturated")
    target = obs["target"].astype(float)
    infos, done = [info], False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        done = terminated or truncated
    env.close()
    period = env.unwrapped.control_period
    features = np.array([i["error_true"] for i in infos]) + target
    twists = np.array([i["twist"] for i in infos[1:]])
    limits = np.array([i["velocity_limits"] for i in infos[1:]])
    success = next((k for k, i in enumerate(infos) if i["is_success"]), None)
    return {
        "features": features,
        "target": target,
        "twists": twists,
        "limits": limits,
        "infos": infos,
        "period": period,
        "time": None if success is None else success * period,
        "p0": np.asarray(infos[0]["initial_translation"]),
        "theta0": float(np.linalg.norm(log_so3(infos[0]["initial_rotation"]))),
    }


def lower_bound(run: dict, v_max: float, w_max: float) -> float:
    """Velocity-limited settling time ``max(|p0|/v^M, theta0/w^M)`` (s)."""
    return max(np.linalg.norm(run["p0"]) / v_max, run["theta0"] / w_max)


def interval_rises(run: dict) -> np.ndarray:
    """Largest rise (m) of ``|e(kT + t)|`` inside each sample interval (20 sub-samples of the
    exact motion, Eq. (21) at ``t`` in ``(0, T]``); 0 where the error never rises."""
    target = run["target"].reshape(-1, 3)
    rises = []
    for s, nu in zip(run["features"][:-1], run["twists"], strict=True):
        norms = [np.linalg.norm(s.reshape(-1, 3) - target)]
        norms += [
            np.linalg.norm(sampled_step(s, nu, t) - target)
            for t in np.linspace(0.0, run["period"], 21)[1:]
        ]
        rises.append(max(np.max(np.diff(norms)), 0.0))
    return np.array(rises)


def campaign(sets: tuple[str, ...]) -> tuple[list[str], dict]:
    lines = ["| set / axis | " + " | ".join(f"{t}°" for t in THETAS) + " |"]
    lines.append("| --- |" + " --- |" * len(THETAS))
    runs = {}
    for name in sets:
        for axis in AXES:
            cells = []
            for theta, spec in zip(THETAS, IDEALISED_TIMES[(name, axis)], strict=True):
                run = episode(
                    "vsenvs/IBVS3D-v1",
                    target_features=name,
                    initial_axis=axis,
                    initial_rotation_deg=theta,
                    **CAMPAIGN,
                )
                runs[(name, axis, theta)] = run
                bound = lower_bound(run, *run["limits"][0])  # the ideal device's fixed limits
                ratio = run["time"] / bound if run["time"] else np.nan
                cells.append(f"{_t(run['time'])} ({spec:.2f}; ×{ratio:.1f})")
            lines.append(f"| {name} / {axis} | " + " | ".join(cells) + " |")
    return lines, runs


def classical() -> list[str]:
    laws = [("classic", 1.0), ("classic", 5.0), ("classic", 10.0)]
    laws += [("saturated", 1.0), ("saturated", 5.0), ("saturated", 10.0), ("prop3", 0.0)]
    head = ["λ=1", "λ=5", "λ=10", "λ=1 sat.", "λ=5 sat.", "λ=10 sat.", "Prop. 3"]
    lines = ["| θ0 | " + " | ".join(head) + " |", "| --- |" + " --- |" * len(head)]
    for theta in (180, 150, 120):
        cells = []
        for law, gain in laws:
            run = episode(
                "vsenvs/IBVS3D-v1",
                law=law,
                gain=gain,
                initial_axis="ra",
                initial_rotation_deg=theta,
                **CAMPAIGN,
            )
            peak_w = np.max(np.linalg.norm(run["twists"][:, 3:], axis=1))
            ratio = run["time"] / lower_bound(run, *run["limits"][0]) if run["time"] else np.nan
            cells.append(f"{_t(run['time'])} (×{ratio:.1f}; ‖ω‖≤{peak_w:.2f})")
        lines.append(f"| {theta}° | " + " | ".join(cells) + " |")
    return lines


def hidden_oscillations() -> list[str]:
    """Rising intervals of the noise-free 150 deg run (no early stop, 800 steps).

    The features are float32, so the error settles at a ~1e-8 m floor where a law with
    ``lambda T > 1`` keeps ringing; intervals are counted while ``|e_k| > 1 um``.
    """
    lines = [
        "| law | rising intervals before 2 mm | rising intervals while ‖e‖ > 1 µm | "
        "largest rise (mm) | time to 2 mm (s) |"
    ]
    lines.append("| --- | --- | --- | --- | --- |")
    for label, law, gain in (("Prop. 3", "prop3", 0.0), ("classic λT = 1.5", "classic", 30.0)):
        kwargs = {**CAMPAIGN, "depth_noise": 0.0, "terminate_on_success": False}
        run = episode(
            "vsenvs/IBVS3D-v1",
            law=law,
            gain=gain,
            initial_axis="ra",
            initial_rotation_deg=150,
            **kwargs,
        )
        rises = interval_rises(run)
        rising = rises > 1e-12
        errors = np.linalg.norm(run["features"][:-1] - run["target"], axis=1)
        before = int(np.sum(rising[: int(round(run["time"] / run["period"]))]))
        above_floor = int(np.sum(rising & (errors > 1e-6)))
        largest = 1e3 * np.max(rises)
        lines.append(f"| {label} | {before} | {above_floor} | {largest:.3f} | {_t(run['time'])} |")
    return lines


def iiwa(rgbd_starts: int) -> list[str]:
    lines = ["| start | sensor | time (s) | lower bound (s) | ratio | max joint speed (rad/s) |"]
    lines.append("| --- | --- | --- | --- | --- | --- |")
    for k, start in enumerate(IIWA_STARTS):
        for sensor in ("points", "rgbd") if k < rgbd_starts else ("points",):
            kwargs = dict(start)
            run = episode("vsenvs/IBVS3D-v1", robot="iiwa7", sensor=sensor, **kwargs)
            v_max, w_max = run["limits"][0]
            bound = lower_bound(run, v_max, w_max)
            ratio = run["time"] / bound if run["time"] else np.nan
            speed = max(i["joint_speed"] for i in run["infos"][1:])
            lines.append(
                f"| {k} | {sensor} | {_t(run['time'])} | {bound:.2f} | ×{ratio:.1f} | {speed:.3f} |"
            )
    return lines


def grasp() -> list[str]:
    """The §V-C start on the ideal device and on the iiwa under every rule (Prop. 3)."""
    lines = [
        "| device | velocity_limit_rule | landing | time (s) | first (v^M, ω^M) | "
        "max joint speed (rad/s) | min joint_speed_scale | steps over the limits |"
    ]
    lines.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    cases = [("ideal", "—", "constants"), ("ideal", "—", "paper")]
    cases += [("iiwa7", rule, "constants") for rule in RULES] + [("iiwa7", "joint", "paper")]
    for robot, rule, landing in cases:
        kwargs = {"velocity_limit_rule": rule} if robot == "iiwa7" else {}
        run = episode("vsenvs/IBVS3D-v1", robot=robot, landing=landing, **GRASP_START, **kwargs)
        steps = run["infos"][1:]
        joints = "— | —"
        if robot == "iiwa7":
            speed = max(i["joint_speed"] for i in steps)
            joints = f"{speed:.3f} | {min(i['joint_speed_scale'] for i in steps):.3f}"
        v_max, w_max = run["limits"][0]
        lines.append(
            f"| {robot} | {rule} | {landing} | {_t(run['time'])} | ({v_max:.3f}, {w_max:.2f}) "
            f"| {joints} | {sum(i['saturated'] for i in steps)} |"
        )
    return lines


def plot_campaign(runs: dict, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for theta in THETAS:
        run = runs[("box", "ra", theta)]
        t = np.arange(len(run["features"])) * run["period"]
        split = [project_error(s, run["target"]) for s in run["features"]]
        e_N = [np.linalg.norm(p.e_N) for p in split]
        e_I = [np.linalg.norm(p.e_I) for p in split]
        axes[0, 0].plot(e_N, e_I, label=f"{theta}°")
        axes[0, 1].plot(t, np.linalg.norm(run["features"] - run["target"], axis=1))
        axes[1, 0].plot(t, [p.alpha for p in split])
        axes[1, 1].plot(t[1:], np.linalg.norm(run["twists"][:, :3], axis=1), "-")
        axes[1, 1].plot(t[1:], np.linalg.norm(run["twists"][:, 3:], axis=1) / 7.5, ":")
    axes[0, 0].set(xlabel="‖e_N‖ (m)", ylabel="‖e_I‖ (m)", title="set B, r_a (Fig. 8 left)")
    axes[0, 0].legend()
    axes[0, 1].set(xlabel="t (s)", ylabel="‖e‖ (m)", yscale="log", title="error norm")
    axes[1, 0].set(xlabel="t (s)", ylabel="α = ‖e‖/‖e_I‖", yscale="log", title="α (Fig. 9)")
    axes[1, 1].set(xlabel="t (s)", ylabel="‖v‖ (m/s), ‖ω‖/7.5 (dotted)", title="velocities")
    save_figure(fig, path, dpi=110)


def plot_tracking(run: dict, path: Path) -> None:
    t = np.arange(len(run["features"])) * run["period"]
    e_M = [i["e_M_true"] for i in run["infos"]]
    measured = np.array([i["error_measured"] for i in run["infos"]]) + run["target"]
    gains = [  # lambda_k = |nu_k| / |L^+ e_k| on the measured features the law saw
        np.linalg.norm(nu) / max(np.linalg.norm(project_error(s, run["target"]).nu1), 1e-12)
        for s, nu in zip(measured[:-1], run["twists"], strict=True)
    ]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    axes[0, 0].plot(t, np.array(e_M) * 1e3)
    axes[0, 0].axhline(2.0, color="k", ls="--")
    axes[0, 0].set(ylabel="e_M (mm)", title="iiwa tracking (Fig. 13 top)")
    axes[1, 0].plot(t[1:], gains)
    axes[1, 0].set(xlabel="t (s)", ylabel="λ_k (1/s)", title="gain (Fig. 13 bottom)")
    for col, (label, sl) in enumerate((("‖v‖ (m/s)", slice(0, 3)), ("‖ω‖ (rad/s)", slice(3, 6)))):
        axes[col, 1].plot(t[1:], np.linalg.norm(run["twists"][:, sl], axis=1))
        axes[col, 1].plot(t[1:], run["limits"][:, col], "k--")
        axes[col, 1].set(ylabel=label, title="command and limit (Fig. 14)")
    axes[1, 1].set(xlabel="t (s)")
    save_figure(fig, path, dpi=110)


def main(argv: list[str]) -> int:
    parser = command_parser("ibvs", __doc__)
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--quick", action="store_true", help="set B only, one rgbd start")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    sets = ("box",) if args.quick else ("box", "rectangle")
    sections = []
    bar = tqdm(total=6, desc="ibvs", unit="part")
    lines, runs = campaign(sets)
    bar.update()
    heading = "Campaign (Prop. 3): time (docs/paper002.md §3.4; ÷ velocity-limited bound)"
    sections.append((heading, lines))
    title = (
        "Classical law vs Prop. 3, set B, r_a: time (÷ velocity-limited bound; peak ‖ω‖); "
        "unsaturated laws are only scaled into the action box (direction kept), not to the norms"
    )
    sections.append((title, classical()))
    bar.update()
    sections.append(("Hidden oscillations, noise-free, 150° about r_a", hidden_oscillations()))
    bar.update()
    sections.append(("iiwa 7, Prop. 3", iiwa(1 if args.quick else 2)))
    bar.update()
    heading = (
        "Grasp start of 002 §V-C (17° about (0.0415, −0.9989, −0.0208), p0 = (0.0647, 0.0146, "
        "0.1145) m), Prop. 3, points sensor; landing 'paper': e_H = 3 v^M²/2a_M, a_M = 5 m/s², "
        "μ from 1 cm/s"
    )
    sections.append((heading, grasp()))
    bar.update()
    plot_campaign(runs, args.out / "ibvs_campaign.png")
    tracking = episode("vsenvs/IBVS3DTracking-v1", robot="iiwa7")
    plot_tracking(tracking, args.out / "ibvs_tracking.png")
    bar.update()
    peak = max(i["e_M_true"] for i in tracking["infos"])
    sections.append(("Tracking (iiwa 7, points)", [f"peak e_M {peak * 1e3:.1f} mm"]))
    bar.close()
    text = []
    for title, body in sections:
        text += [f"## {title}", "", *body, ""]
    text += ["```json", json.dumps(provenance(), indent=1), "```"]
    write_text(args.out / "ibvs.md", "\n".join(text) + "\n")
    print("\n".join(text))
    return 0


def _t(time: float | None) -> str:
    return "—" if time is None else f"{time:.2f}"
