"""The time split of ``vsenvs/PBVSArm-v1``'s step in closed loop, against its floors.

``PBVSMFPT`` (MFPT-1 bounds, eta = 0.5) drives the arm; the parts of the step mark themselves
(:mod:`vsenvs.profiling`): physics = the servo's kinematic updates, servo/IK = the rest of the
servo, rendering, detection, keypoints, PnP, the rest of the step (the task's observation,
true error and reward); controller: ``predict``. Beside them, the floors measured alone in the
same run: one kinematic update, one call of the sensor's PnP solver (SQPnP; IPPE, the cheapest
planar PnP, beside it) on the same corners, one cold min-norm point of the 512 rows of each
observation of the loop. Part of ``python -m benchmarks speed``.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from benchmarks.pbvs import scenario_kwargs
from controllers import PBVSMFPT, min_norm_point, omega
from vsenvs.profiling import Profile, profile

#: Sensors of the PBVS time split: keypoints, and images at 640x480.
SENSORS = (("keypoints", (1280, 1024)), ("image", (640, 480)))


def raw_physics(model, seconds: float = 1.0) -> tuple[float, float]:
    """Real-time factor of ``mj_step`` and seconds per kinematic update, ~``seconds`` each."""
    import mujoco  # after ``import vsenvs`` has chosen the headless GL backend

    data = mujoco.MjData(model)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        mujoco.mj_step(model, data, nstep=100)
        n += 100
    step_rtf = n * model.opt.timestep / (time.perf_counter() - t0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_camlight(model, data)
        n += 100
    per_tick = (time.perf_counter() - t0) / n
    return step_rtf, per_tick


def _loop(
    env: gym.Env, policy: PBVSMFPT, steps: int, parts: Profile | None = None
) -> tuple[float, float, list[np.ndarray]]:
    """Wall time (s) inside ``env.step`` and inside the controller over ``steps`` steps, and
    the observations the controller saw; ``parts``, if given, holds the steps' parts only."""
    obs, _ = env.reset(seed=0)
    if parts is not None:
        parts.clear()  # the reset's IK is not part of a step
    state, wall, control, seen = None, 0.0, 0.0, []
    for k in range(steps):
        seen.append(obs)
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state, episode_start=np.array([k == 0]))
        t1 = time.perf_counter()
        obs, _, terminated, _, _ = env.step(action)
        wall += time.perf_counter() - t1
        control += t1 - t0
        if terminated:  # the board was lost: the numbers would not be representative
            raise RuntimeError(f"the loop lost the board at step {k}")
    return wall, control, seen


def measure(sensor: str, size: tuple[int, int], steps: int) -> dict:
    """Throughput of ``steps`` closed-loop steps (untimed pass), then the split (timed pass)."""
    env = gym.make(
        "vsenvs/PBVSArm-v1",
        sensor=sensor,
        image_size=size,
        terminate_on_success=False,
        max_episode_steps=steps + 1,
        **scenario_kwargs("MFPT-1"),
    )
    base = env.unwrapped
    policy = PBVSMFPT.from_env(env, eta=0.5)
    wall, _, _ = _loop(env, policy, steps)
    with profile() as parts:  # the parts' own hook (vsenvs.profiling)
        timed_wall, control, seen = _loop(env, policy, steps, parts)
    floors = _floors(base, policy, seen)
    env.close()
    split = dict(parts.total)
    split["rest of step"] = (
        timed_wall
        - split.get("servo", 0.0)
        - sum(split.get(x, 0.0) for x in ("rendering", "detection", "keypoints", "PnP"))
    )
    split["servo/IK"] = split.pop("servo", 0.0) - split.get("physics", 0.0)
    split["controller"] = control
    return {
        "steps_per_s": steps / wall,
        "rtf": steps * base.control_period / wall,
        "split_ms": {k: 1e3 * v / steps for k, v in split.items()},
        "updates_per_step": parts.calls["physics"] / steps,
        "floors_ms": floors,
        "period": base.control_period,
        "model": base.sim.model,
    }


def _floors(base: gym.Env, policy: PBVSMFPT, seen: list[np.ndarray]) -> dict[str, float]:
    """Milliseconds of what each part of a step cannot go below: one kinematic update; one
    call of the sensor's PnP solver (SQPnP) on the env's current corners, and of IPPE, the
    cheapest planar PnP; one cold min-norm point of the 512 rows of each observation the
    controller saw."""
    import cv2

    pixels = base.board_camera.corners(np.random.default_rng(0))
    objects, K = base.board.object_points(), base.camera.K
    rows = [omega(policy.factors, np.asarray(y, dtype=float)) for y in seen]
    sqpnp, ippe = cv2.SOLVEPNP_SQPNP, cv2.SOLVEPNP_IPPE
    calls_of = {  # label: (call, items per call, calls)
        "physics": (base.sim.kinematics, 1, 200),
        "PnP": (lambda: cv2.solvePnPGeneric(objects, pixels, K, None, flags=sqpnp), 1, 200),
        "IPPE": (lambda: cv2.solvePnP(objects, pixels, K, None, flags=ippe), 1, 200),
        "controller": (lambda: [min_norm_point(p) for p in rows], len(rows), 1),
    }
    floors = {}
    for label, (call, items, calls) in calls_of.items():
        t0 = time.perf_counter()
        for _ in range(calls):
            call()
        floors[label] = 1e3 * (time.perf_counter() - t0) / (items * calls)
    return floors


def split_table(results: dict) -> list[str]:
    """The Markdown table of the PBVS closed-loop time split (:func:`measure`)."""
    labels = ["physics", "servo/IK", "rendering", "detection", "keypoints", "PnP"]
    labels += ["rest of step", "controller"]
    lines = [
        "| sensor | steps/s | real-time factor | " + " | ".join(f"{x} (ms)" for x in labels) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in labels) + " |",
    ]
    for (sensor, size), r in results.items():
        cells = [f"{r['split_ms'].get(x, 0.0):.3f}" for x in labels]
        row = f"| {sensor} {size[0]}x{size[1]} | {r['steps_per_s']:.1f} | {r['rtf']:.1f}x | "
        lines.append(row + " | ".join(cells) + " |")
    return lines


def floor_table(result: dict) -> list[str]:
    """Each part of the keypoints step against its floor (:func:`_floors`), target 2x."""
    split, floors = result["split_ms"], result["floors_ms"]
    lines = [
        "| part | per step (ms) | its floor (ms) | ratio (target <= 2x) |",
        "| --- | --- | --- | --- |",
    ]
    for label, value, floor in parts(result):
        lines.append(f"| {label} | {value:.3f} | {floor:.3f} | {value / floor:.1f}x |")
    ippe = floors["IPPE"]
    lines.append(
        f"| PnP against IPPE (cheapest planar PnP) | {split['PnP']:.3f} | {ippe:.3f} "
        f"| {split['PnP'] / ippe:.1f}x |"
    )
    return lines


def parts(result: dict) -> list[tuple[str, float, float]]:
    """``(part, ms per step, floor ms)`` of the servo, PnP (floor: its SQPnP call) and the
    controller (floor: a cold min-norm point)."""
    split, floors = result["split_ms"], result["floors_ms"]
    return [
        ("physics + servo/IK", split["physics"] + split["servo/IK"], floors["physics"]),
        ("PnP", split["PnP"], floors["PnP"]),
        ("controller", split["controller"], floors["controller"]),
    ]
