"""``python -m benchmarks speed``: how fast every environment runs, against what bounds it.

Rows (random actions, :data:`ROWS`): every task of ``vsenvs.ENV_IDS`` with each of its sensors
(the ``*Goal-v1`` IDs are these tasks behind a goal-dict observation, not timed apart). Each
reports env steps per second and the real-time factor (simulated seconds per wall second),
medians of ``--repeats`` timed blocks, beside ratios measured in the same run:

* ``mj_step`` of the same model as real-time factor (the physics floor);
* for a rendered sensor, a step over a bare render of the same camera and size;
* for the training configurations, SB3 PPO's training steps/s on the env (2 envs, MLP) over
  PPO's on a trivial env with the same spaces (the learner's own cost).

Then ``gym.make_vec`` (sync: N copies stepped in one process) of the training configurations,
N = 1, 8 and 64. Then the time split of ``vsenvs/PBVSArm-v1`` in closed loop with ``PBVSMFPT``
(MFPT-1 bounds, eta = 0.5): the same calls the env makes are timed (physics = the servo's kinematic
updates, servo/IK = the rest of the servo, rendering, detection, keypoints, PnP, the rest of
the step: the task's observation, true error and reward; controller: ``predict``), beside the
floors of the three parts measured alone in the same run: one kinematic update, one call of
the sensor's PnP solver (SQPnP; IPPE, the cheapest planar PnP, beside it) on the same corners,
one cold min-norm point of the 512 rows of each observation of the loop.

Last, the issue's targets, each with the value measured here and "met" or the shortfall, and
for a short one where its time goes.
Writes ``results/speed.md`` and prints it.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks import command_parser, integer_at_least, positive_number
from benchmarks._files import write_text
from benchmarks._provenance import provenance
from benchmarks.pbvs import scenario_kwargs
from controllers import PBVSMFPT, min_norm_point, omega
from vsenvs.catalog import DECLARATIONS
from vsenvs.profiling import Profile, profile
from vsenvs.sensors import devices

#: (env ID, kwargs, PPO ratio measured): every declared configuration (vsenvs/catalog.py).
ROWS: tuple[tuple[str, dict[str, Any], bool], ...] = tuple(
    (d.id, dict(kwargs), ppo) for d in DECLARATIONS.values() for kwargs, ppo in d.speed
)
#: Copies per vector env of the training configurations (the rows with PPO).
VECTOR_SIZES = (1, 8, 64)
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


def _median_rate(run, repeats: int) -> float:
    """Median over ``repeats`` of ``run()``, which returns ``(count, seconds)``: count per s."""
    rates = []
    for _ in range(repeats):
        count, seconds = run()
        rates.append(count / seconds)
    return float(np.median(rates))


def random_steps(env: gym.Env, steps: int) -> tuple[int, float]:
    """``steps`` random-action steps (resets on episode ends, untimed): ``(steps, seconds)``."""
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32)
    wall = 0.0
    for action in actions:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        wall += time.perf_counter() - t0
        if terminated or truncated:
            env.reset()
    return steps, wall


def vector_rate(env_id: str, kwargs: dict, n_envs: int, steps: int) -> tuple[int, float]:
    """``gym.make_vec(..., vectorization_mode="sync")`` of ``n_envs`` copies, random actions,
    autoreset inside the timed steps: ``(env steps, seconds)`` over ``steps`` vector steps."""
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync", **kwargs)
    venv.reset(seed=0)
    venv.action_space.seed(0)
    actions = [venv.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for action in actions:
        venv.step(action)
    wall = time.perf_counter() - t0
    venv.close()
    return n_envs * steps, wall


def vector_table(rates: dict) -> list[str]:
    """Env steps/s of the sync vector env for each training configuration and size."""
    sizes = sorted({n for _, n in rates})
    lines = [
        "| environment (sensor) | " + " | ".join(f"N = {n}" for n in sizes) + " |",
        "| --- | " + " | ".join("---" for _ in sizes) + " |",
    ]
    for key in dict.fromkeys(k for k, _ in rates):
        label = _row_label(key[0], dict(key[1]))
        lines.append(f"| {label} | " + " | ".join(f"{rates[(key, n)]:.0f}" for n in sizes) + " |")
    return lines


def camera_sensor(env: gym.Env) -> devices.CameraSensor | None:
    """The env's rendering camera sensor, or None when its sensor is analytic."""
    sensor = env.unwrapped.camera_sensor
    return sensor if sensor is not None and sensor.mode == sensor.MODES[1] else None


def bare_render(sensor: devices.CameraSensor, frames: int) -> tuple[int, float]:
    """``frames`` renders of the sensor's camera at its size, RGB-D where it uses depth."""
    sim, width, height = sensor.sim, sensor.camera.width, sensor.camera.height
    render = sim.render if isinstance(sensor, devices.BoardCamera) else sim.render_rgbd
    render(sensor.name, width, height)  # the renderer is built on the first call
    t0 = time.perf_counter()
    for _ in range(frames):
        render(sensor.name, width, height)
    return frames, time.perf_counter() - t0


class TrivialEnv(gym.Env):
    """An env with the spaces of another and no work: PPO's cost alone on those spaces."""

    def __init__(self, like: gym.Env, episode_steps: int) -> None:
        self.observation_space, self.action_space = like.observation_space, like.action_space
        self._obs = self.observation_space.sample()
        self._episode_steps, self._t = episode_steps, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs, {}

    def step(self, action):
        self._t += 1
        return self._obs, 0.0, False, self._t >= self._episode_steps, {}


class _Clock(gym.Wrapper):
    """Wall time spent inside the wrapped env's ``step`` and ``reset``, and its episodes."""

    def __init__(self, env: gym.Env, totals: dict[str, float]) -> None:
        super().__init__(env)
        self._totals = totals

    def step(self, action):
        t0 = time.perf_counter()
        try:
            return self.env.step(action)
        finally:
            self._totals["env_seconds"] += time.perf_counter() - t0

    def reset(self, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.env.reset(**kwargs)
        finally:
            self._totals["env_seconds"] += time.perf_counter() - t0
            self._totals["resets"] += 1


def ppo_rate(make_env, steps: int) -> dict[str, float]:
    """SB3 PPO (MLP, 2 envs, n_steps 256) training for ``steps`` steps: ``steps``, ``seconds``,
    the ``env_seconds`` inside the envs' steps and resets, and their ``resets``."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    clock = {"env_seconds": 0.0, "resets": 0}
    venv = make_vec_env(lambda: _Clock(make_env(), clock), n_envs=2, seed=0)
    policy = (
        "MultiInputPolicy" if isinstance(venv.observation_space, gym.spaces.Dict) else "MlpPolicy"
    )
    model = PPO(policy, venv, n_steps=256, batch_size=128, n_epochs=4, seed=0, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3 log folder in the temp dir
    clock.update(env_seconds=0.0, resets=0)  # the model's first reset is not training
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    venv.close()
    return {"steps": steps, "seconds": wall, **clock}


def measure_row(env_id: str, kwargs: dict, ppo: bool, args: argparse.Namespace) -> dict:
    """One row of the table: steps/s, real-time factor and the same-run ratios."""
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    sensor = camera_sensor(env)
    steps = args.rendered_steps if sensor is not None else args.steps
    rate = _median_rate(lambda: random_steps(env, steps), args.repeats)
    row = {"steps_per_s": rate, "rtf": rate * base.control_period}
    row["mj_step_rtf"] = raw_physics(base.sim.model, args.physics_seconds)[0]
    if sensor is not None:
        row["step_over_render"] = (
            _median_rate(lambda: bare_render(sensor, steps), args.repeats) / rate
        )
    if ppo and args.ppo_steps > 0:
        episode = env.spec.max_episode_steps or 1000
        trivial = ppo_rate(lambda: TrivialEnv(env, episode), args.ppo_steps)
        real = ppo_rate(lambda: gym.make(env_id, **kwargs), args.ppo_steps)
        row["ppo_steps_per_s"] = real["steps"] / real["seconds"]
        row["ppo_trivial_steps_per_s"] = trivial["steps"] / trivial["seconds"]
        row["ppo_env_ms"] = 1e3 * real["env_seconds"] / real["steps"]
        row["ppo_episode_steps"] = real["steps"] / max(real["resets"], 1)
    env.close()
    return row


def _row_label(env_id: str, kwargs: dict) -> str:
    extra = ", ".join(f"{v[0]}x{v[1]}" if k == "image_size" else str(v) for k, v in kwargs.items())
    return f"{env_id.split('/')[1]} ({extra})"


def env_table(rows: dict) -> list[str]:
    """The Markdown table of :func:`measure_row` results."""
    lines = [
        "| environment (sensor) | steps/s | real-time factor | raw mj_step real-time factor "
        "| step / bare render | PPO steps/s: env / trivial env (ratio) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for (env_id, kwargs), r in rows.items():
        kwargs = dict(kwargs)
        render = f"{r['step_over_render']:.2f}x" if "step_over_render" in r else "-"
        ppo = "-"
        if "ppo_steps_per_s" in r:
            env_rate, trivial = r["ppo_steps_per_s"], r["ppo_trivial_steps_per_s"]
            ppo = f"{env_rate:.0f} / {trivial:.0f} ({100 * env_rate / trivial:.0f} %)"
        lines.append(
            f"| {_row_label(env_id, kwargs)} | {r['steps_per_s']:.0f} | {r['rtf']:.1f}x "
            f"| {r['mj_step_rtf']:.0f}x | {render} | {ppo} |"
        )
    return lines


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
    for label, value, floor in _parts(result):
        lines.append(f"| {label} | {value:.3f} | {floor:.3f} | {value / floor:.1f}x |")
    ippe = floors["IPPE"]
    lines.append(
        f"| PnP against IPPE (cheapest planar PnP) | {split['PnP']:.3f} | {ippe:.3f} "
        f"| {split['PnP'] / ippe:.1f}x |"
    )
    return lines


def _parts(result: dict) -> list[tuple[str, float, float]]:
    """``(part, ms per step, floor ms)`` of the servo, PnP (floor: its SQPnP call) and the
    controller (floor: a cold min-norm point)."""
    split, floors = result["split_ms"], result["floors_ms"]
    return [
        ("physics + servo/IK", split["physics"] + split["servo/IK"], floors["physics"]),
        ("PnP", split["PnP"], floors["PnP"]),
        ("controller", split["controller"], floors["controller"]),
    ]


def target_table(rows: dict, split: dict, step_rtf: float, period: float) -> list[str]:
    """The issue's targets against the values measured in this run, each short one with the
    measured reason (where the time goes)."""
    keypoints, rendered = split[SENSORS[0]], split[SENSORS[1]]

    def row(env_id: str, **kwargs: Any) -> dict:
        return rows[(env_id, tuple(kwargs.items()))]

    pbvs, image = (
        row("vsenvs/PBVSArm-v1", sensor="keypoints"),
        row("vsenvs/PBVSArm-v1", sensor="image", image_size=(640, 480)),
    )
    cable = row("vsenvs/CableRobot-v1", sensor="position")
    ibvs = row("vsenvs/IBVS3D-v1", robot="ideal", sensor="points")
    ms = keypoints["split_ms"]
    step = 1e3 / keypoints["steps_per_s"]
    where = (
        f"the {step:.3f} ms step: servo {ms['physics'] + ms['servo/IK']:.3f} "
        f"({keypoints['updates_per_step']:.1f} kinematic updates), PnP {ms['PnP']:.3f}, "
        f"keypoints {ms['keypoints']:.3f}, the rest {ms['rest of step']:.3f} ms (Python)"
    )
    physics = f"raw mj_step simulates the {period} s period in {1e3 * period / step_rtf:.3f} ms; "
    image_ms = rendered["split_ms"]
    render = (
        f"render {image_ms['rendering']:.2f} ms, detection {image_ms['detection']:.2f} ms, "
        f"PnP {image_ms['PnP']:.2f} ms per step"
    )
    checks = [  # (measure, value, target, higher is better, unit, why it is short)
        ("PBVS keypoints + MFPT, steps/s", keypoints["steps_per_s"], 2000, True, "", where),
        (
            "PBVS keypoints + MFPT, real-time factor / raw mj_step's",
            keypoints["rtf"] / step_rtf,
            1.0,
            True,
            "x",
            physics + where,
        ),
        ("PBVS keypoints, random actions, steps/s", pbvs["steps_per_s"], 2000, True, "", where),
        ("cable (position), random actions, steps/s", *_rate_check(cable)),
        ("IBVS3D (ideal, points), random actions, steps/s", *_rate_check(ibvs)),
        ("PBVS rendered 640x480, steps/s", image["steps_per_s"], 40, True, "", render),
        (
            "PBVS rendered 640x480, step / bare render",
            image.get("step_over_render", np.nan),
            1.3,
            False,
            "x",
            render,
        ),
    ]
    reasons = {
        "physics + servo/IK": f"{keypoints['updates_per_step']:.1f} kinematic updates per step; "
        "the rest is the Newton IK in Python",
        "PnP": "Rodrigues, the pose checks and the reprojection test around the solver call",
        "controller": "predict's checks, Omega(y) and the solve, in caches the env step shared",
    }
    for label, value, floor in _parts(keypoints):
        checks.append((f"PBVS {label} / its floor", value / floor, 2.0, False, "x", reasons[label]))
    for label, r in (("PBVS", pbvs), ("cable", cable), ("IBVS3D", ibvs)):
        if "ppo_steps_per_s" in r:
            ratio = r["ppo_steps_per_s"] / r["ppo_trivial_steps_per_s"]
            own = 1e3 / r["ppo_trivial_steps_per_s"]
            env = 1e3 / r["ppo_steps_per_s"] - own
            why = (
                f"PPO's own {own:.3f} ms per step; the env adds {env:.3f} ms: "
                f"{r['ppo_env_ms']:.3f} ms inside its steps and resets (a reset every "
                f"{r['ppo_episode_steps']:.0f} steps; a random-action step alone is "
                f"{1e3 / r['steps_per_s']:.3f} ms), the rest in SB3 around them; 60 % needs "
                f"at most {own * (1 / 0.6 - 1):.3f} ms"
            )
            checks.append((f"PPO on {label} / PPO on a trivial env", ratio, 0.6, True, "x", why))
    lines = [
        "| target | measured | goal | verdict | why (where short) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, value, goal, higher, unit, why in checks:
        met = value >= goal if higher else value <= goal
        verdict = "met" if met else f"short by {_shortfall(max(goal / value, value / goal))}"
        sign = ">=" if higher else "<="
        lines.append(
            f"| {label} | {value:.2f}{unit} | {sign} {goal}{unit} | {verdict} "
            f"| {'' if met else why} |"
        )
    return lines


def _rate_check(row: dict) -> tuple[float, float, bool, str, str]:
    """The ``>= 2000 steps/s`` check of an env row not split into parts."""
    why = f"a step takes {1e3 / row['steps_per_s']:.3f} ms (not split into parts)"
    return row["steps_per_s"], 2000, True, "", why


def _shortfall(ratio: float) -> str:
    """``1.9x``, or ``0.3 %`` when the factor is under 1.1."""
    return f"{ratio:.1f}x" if ratio >= 1.1 else f"{100 * (ratio - 1):.1f} %"


def main(argv: list[str]) -> int:
    parser = command_parser("speed", __doc__)
    pos = integer_at_least(1)
    parser.add_argument("--steps", type=pos, default=200, help="timed steps per block, analytic")
    parser.add_argument("--rendered-steps", type=pos, default=10, help="same, rendered sensors")
    parser.add_argument("--repeats", type=pos, default=3, help="timed blocks (median)")
    parser.add_argument(
        "--ppo-steps", type=integer_at_least(0), default=1024, help="PPO steps per run (0: none)"
    )
    parser.add_argument("--split-steps", type=pos, default=200, help="PBVS closed-loop steps")
    parser.add_argument(
        "--physics-seconds", type=positive_number, default=0.3, help="raw mj_step timing"
    )
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for env_id, kwargs, ppo in tqdm(ROWS, desc="environments"):
        rows[(env_id, tuple(kwargs.items()))] = measure_row(env_id, kwargs, ppo, args)
    vector = {}
    trained = [(env_id, kwargs) for env_id, kwargs, ppo in ROWS if ppo]
    for (env_id, kwargs), n in tqdm(list(itertools.product(trained, VECTOR_SIZES)), desc="vector"):
        run = functools.partial(vector_rate, env_id, kwargs, n, max(args.steps // n, 2))
        vector[((env_id, tuple(kwargs.items())), n)] = _median_rate(run, args.repeats)
    split = {}
    for sensor, size in tqdm(SENSORS, desc="PBVS split"):
        steps = args.split_steps if sensor == "keypoints" else max(args.split_steps // 10, 10)
        split[(sensor, size)] = measure(sensor, size, steps)
    step_rtf, per_update = raw_physics(split[SENSORS[0]]["model"], args.physics_seconds)
    text = [
        f"## Environment speed (random actions; medians of {args.repeats} blocks)",
        "",
        *env_table(rows),
        "",
        "## Vector envs (`gym.make_vec`, sync, random actions with autoreset; env steps/s)",
        "",
        *vector_table(vector),
        "",
        "## PBVSArm-v1 time split (MFPT-1, PBVSMFPT eta = 0.5 in the loop)",
        "",
        *split_table(split),
        "",
        *floor_table(split[SENSORS[0]]),
        "",
        f"Raw MuJoCo, same model: mj_step {step_rtf:.0f}x real time (2 ms step); one kinematic "
        f"update {1e6 * per_update:.1f} us.",
        "",
        "## Targets (issue 14)",
        "",
        *target_table(rows, split, step_rtf, split[SENSORS[0]]["period"]),
        "",
        "```json",
        json.dumps(provenance(), indent=1),
        "```",
    ]
    write_text(args.out / "speed.md", "\n".join(text) + "\n")
    print("\n".join(text))
    return 0
