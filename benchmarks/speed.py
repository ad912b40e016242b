"""``python -m benchmarks speed``: how fast every environment runs, against what bounds it.

Rows (random actions, :data:`ROWS`): every task of ``vsenvs.ENV_IDS`` with each of its sensors
(the ``*Goal-v1`` IDs are these tasks behind a goal-dict observation, not timed apart). Each
reports env steps per second and the real-time factor (simulated seconds per wall second),
medians of ``--repeats`` timed blocks, beside ratios measured in the same run:

* ``mj_step`` of the same model as real-time factor (the physics floor);
* for a rendered sensor or a pixel observation (``obs_type="pixels"``), a step over the
  renders inside it (:func:`step_over_render`);
* for the training configurations, SB3 PPO's training steps/s on the env (2 envs, MLP) over
  PPO's on a trivial env with the same spaces (the learner's own cost).

Then ``gym.make_vec`` at N = 1, 16, 64 and 256 (``--vector-sizes``) of the training
configurations and of every other configuration a native batch takes (:func:`batchable`): sync
(N copies stepped one after another in one process) and, where the ID has one, the native batch
(``vector_entry_point``, docs/vector.md); and SB3 PPO with 16 copies on the batch of each
training configuration, on a trivial batch with its spaces and on a DummyVecEnv of single envs.
Then the time split of ``vsenvs/PBVSArm-v1``'s step in closed loop against its floors
(:mod:`benchmarks.split`).

Last, the issue's targets, each with the value measured here and "met" or the shortfall, and
for a short one where its time goes.
Writes ``results/speed.md`` and prints it.
"""

from __future__ import annotations

import argparse
import contextlib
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
from benchmarks.learner import TrivialEnv, TrivialVectorEnv, ppo_rate, ppo_vector_rate
from benchmarks.split import SENSORS, floor_table, measure, parts, raw_physics, split_table
from vsenvs.catalog import DECLARATIONS
from vsenvs.profiling import Profile, profile
from vsenvs.sensors import devices

#: (env ID, kwargs, PPO ratio measured): every declared configuration (vsenvs/catalog.py).
ROWS: tuple[tuple[str, dict[str, Any], bool], ...] = tuple(
    (d.id, dict(kwargs), ppo) for d in DECLARATIONS.values() for kwargs, ppo in d.speed
)
#: Copies per vector env of the training configurations (the rows with PPO).
VECTOR_SIZES = (1, 16, 64, 256)
#: The native batched vectorization (docs/vector.md).
BATCHED = "vector_entry_point"


def _median_rate(run, repeats: int) -> float:
    """Median over ``repeats`` of ``run()``, which returns ``(count, seconds)``: count per s."""
    rates = []
    for _ in range(repeats):
        count, seconds = run()
        rates.append(count / seconds)
    return float(np.median(rates))


def random_steps(env: gym.Env, steps: int, parts: Profile | None = None) -> tuple[int, float]:
    """``steps`` random-action steps (resets on episode ends, untimed): ``(steps, seconds)``;
    with ``parts``, the steps' parts (:mod:`vsenvs.profiling`) are added to it, not the resets'."""
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32)
    wall = 0.0
    for action in actions:
        with profile(parts) if parts is not None else contextlib.nullcontext():
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            wall += time.perf_counter() - t0
        if terminated or truncated:
            env.reset()
    return steps, wall


def step_over_render(env: gym.Env, steps: int) -> tuple[float, float]:
    """``(steps/s, step time over the renders inside the steps)`` of ``steps`` random-action
    steps. The renders are those of the frames the steps made (every ``Simulation.render``:
    the sensor's camera and a pixel observation's), not a render timed apart: its cost depends
    on what the camera sees (the PBVS default at 1280x1024 here: 34-36 ms at the reset pose,
    30-31 ms where random actions left the arm, 31-41 ms inside the steps)."""
    parts = Profile()
    count, wall = random_steps(env, steps, parts)
    return count / wall, wall / parts.total["rendering"]


def vector_rates(
    env_id: str, kwargs: dict, n_envs: int, mode: str, steps: int, repeats: int
) -> float | None:
    """Median env steps/s of ``gym.make_vec(..., vectorization_mode=mode)`` with ``n_envs``
    copies over ``repeats`` blocks of ``steps`` vector steps (random actions, autoreset inside
    the timed steps); None where the ID has no batch of that configuration."""
    try:
        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode=mode, **kwargs)
    except (gym.error.Error, ValueError):
        if mode == "sync":
            raise
        return None
    venv.reset(seed=0)
    venv.action_space.seed(0)
    actions = [venv.action_space.sample() for _ in range(steps)]

    def block() -> tuple[int, float]:
        t0 = time.perf_counter()
        for action in actions:
            venv.step(action)
        return n_envs * steps, time.perf_counter() - t0

    rate = _median_rate(block, repeats)
    venv.close()
    return rate


def batchable(env_id: str, kwargs: dict) -> bool:
    """Whether the ID's native batch takes the configuration ``kwargs``."""
    if gym.spec(env_id).vector_entry_point is None:
        return False
    try:
        gym.make_vec(env_id, num_envs=1, vectorization_mode=BATCHED, **kwargs).close()
    except (gym.error.Error, ValueError):
        return False
    return True


#: PPO's ``n_envs`` on the vector envs (the batch, a trivial batch, a DummyVecEnv of singles).
PPO_ENVS = 16


def ppo_vector_row(env_id: str, kwargs: dict, steps: int) -> dict[str, float] | None:
    """PPO's training steps/s with :data:`PPO_ENVS` copies: on the native batch, on a trivial
    batch with its spaces, and on a DummyVecEnv of single envs; None without a batch."""

    def batch() -> gym.vector.VectorEnv:
        return gym.make_vec(
            env_id,
            num_envs=PPO_ENVS,
            vectorization_mode=BATCHED,
            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
            **kwargs,
        )

    try:
        like = batch()
    except (gym.error.Error, ValueError):
        return None
    trivial = TrivialVectorEnv(like, gym.spec(env_id).max_episode_steps or 1000)
    like.close()  # built for its spaces only
    runs = {
        "batched": ppo_vector_rate(batch, steps),
        "trivial": ppo_vector_rate(lambda: trivial, steps),
        "singles": ppo_rate(lambda: gym.make(env_id, **kwargs), steps, n_envs=PPO_ENVS),
    }
    return {name: run["steps"] / run["seconds"] for name, run in runs.items()}


def ppo_vector_table(rows: dict) -> list[str]:
    """PPO's steps/s on each batch beside a trivial batch and the single envs."""
    lines = [
        "| environment (sensor) | PPO on the batch | on a trivial batch | batch / trivial "
        "| on single envs (DummyVecEnv) | batch / single envs |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for key, r in rows.items():
        lines.append(
            f"| {_row_label(key[0], dict(key[1]))} | {r['batched']:.0f} | {r['trivial']:.0f} "
            f"| {r['batched'] / r['trivial']:.2f} | {r['singles']:.0f} "
            f"| {r['batched'] / r['singles']:.2f} |"
        )
    return lines


def vector_table(rates: dict) -> list[str]:
    """Env steps/s of each training configuration and size: ``make_vec`` sync, and the
    native batch (``vector_entry_point``) with its ratio to sync where the ID has one."""
    sizes = sorted({n for _, _, n in rates})
    lines = [
        "| environment (sensor) | vectorization | " + " | ".join(f"N = {n}" for n in sizes) + " |",
        "| --- | --- | " + " | ".join("---" for _ in sizes) + " |",
    ]
    for key in dict.fromkeys(k for k, _, _ in rates):
        label = _row_label(key[0], dict(key[1]))
        sync = [rates[(key, "sync", n)] for n in sizes]
        lines.append(f"| {label} | sync | " + " | ".join(f"{r:.0f}" for r in sync) + " |")
        batched = [rates.get((key, BATCHED, n)) for n in sizes]
        if all(r is not None for r in batched):
            cells = [f"{r:.0f} ({r / q:.1f}x)" for r, q in zip(batched, sync, strict=True)]  # type: ignore[operator]
            lines.append(f"| {label} | batched (x sync) | " + " | ".join(cells) + " |")
    return lines


def camera_sensor(env: gym.Env) -> devices.CameraSensor | None:
    """The env's rendering camera sensor, or None when its sensor is analytic."""
    sensor = env.unwrapped.camera_sensor
    return sensor if sensor is not None and sensor.mode == sensor.MODES[1] else None


def measure_row(env_id: str, kwargs: dict, ppo: bool, args: argparse.Namespace) -> dict:
    """One row of the table: steps/s, real-time factor and the same-run ratios."""
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    rendered = camera_sensor(env) is not None
    steps = args.rendered_steps if rendered else args.steps
    if rendered or base.obs_type != "state":
        blocks = [step_over_render(env, steps) for _ in range(args.repeats)]
        rate = float(np.median([b[0] for b in blocks]))
        row = {"step_over_render": float(np.median([b[1] for b in blocks]))}
    else:
        rate, row = _median_rate(lambda: random_steps(env, steps), args.repeats), {}
    row |= {"steps_per_s": rate, "rtf": rate * base.control_period}
    row["mj_step_rtf"] = raw_physics(base.sim.model, args.physics_seconds)[0]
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
        "| step / its renders | PPO steps/s: env / trivial env (ratio) |",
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


def target_table(
    rows: dict, split: dict, step_rtf: float, period: float, vector: dict, ppo_vector: dict
) -> list[str]:
    """The issue's targets against the values measured in this run, each short one with the
    measured reason (where the time goes)."""
    keypoints, rendered = split[SENSORS[0]], split[SENSORS[1]]

    def row(env_id: str, **kwargs: Any) -> dict:
        return rows[(env_id, tuple(kwargs.items()))]

    pbvs, image, default = (
        row("vsenvs/PBVSArm-v1", sensor="keypoints"),
        row("vsenvs/PBVSArm-v1", sensor="image", image_size=(640, 480)),
        row("vsenvs/PBVSArm-v1", sensor="image"),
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
            "PBVS rendered 640x480, step / its renders",
            image.get("step_over_render", np.nan),
            1.3,
            False,
            "x",
            render,
        ),
        (
            "PBVS rendered 1280x1024 (the default), random actions, step / its renders",
            default.get("step_over_render", np.nan),
            1.3,
            False,
            "x",
            f"a step takes {1e3 / default['steps_per_s']:.1f} ms (not split into parts)",
        ),
    ]
    reasons = {
        "physics + servo/IK": f"{keypoints['updates_per_step']:.1f} kinematic updates per step; "
        "the rest is the Newton IK in Python",
        "PnP": "Rodrigues, the pose checks and the reprojection test around the solver call",
        "controller": "predict's checks, Omega(y) and the solve, in caches the env step shared",
    }
    for label, value, floor in parts(keypoints):
        checks.append((f"PBVS {label} / its floor", value / floor, 2.0, False, "x", reasons[label]))
    sizes = sorted({n for _, _, n in vector})
    n = 64 if 64 in sizes else sizes[-1]  # the size, or the largest measured
    for key in dict.fromkeys(k for k, _, _ in vector):
        batched, sync = vector.get((key, BATCHED, n)), vector[(key, "sync", n)]
        label = _row_label(key[0], dict(key[1]))
        # Without a native batch the fastest vectorization is sync's own (a ratio of 1).
        ratio = 1.0 if batched is None else batched / sync
        why = (
            "no native batch (docs/vector.md): copies are stepped one at a time"
            if batched is None
            else f"{1e6 / batched:.1f} us per copy-step, each copy's resets (the single "
            "env's) included"
        )
        checks.append((f"{label}, batched / sync at N = {n}", ratio, 10.0, True, "x", why))
    for key, r in ppo_vector.items():
        label = _row_label(key[0], dict(key[1]))
        own, total = 1e3 / r["trivial"], 1e3 / r["batched"]
        why = f"PPO's own {own:.3f} ms per step; the batch adds {total - own:.3f} ms"
        ratio = r["batched"] / r["trivial"]
        checks.append((f"PPO on {label}'s batch / on a trivial batch", ratio, 0.8, True, "x", why))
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
    parser.add_argument(
        "--vector-sizes", type=pos, nargs="+", default=list(VECTOR_SIZES), help="copies N"
    )
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for env_id, kwargs, ppo in tqdm(ROWS, desc="environments"):
        rows[(env_id, tuple(kwargs.items()))] = measure_row(env_id, kwargs, ppo, args)
    vector: dict[tuple, float | None] = {}
    trained = [(env_id, kwargs) for env_id, kwargs, ppo in ROWS if ppo]
    vectored = trained + [(i, kw) for i, kw, ppo in ROWS if not ppo and batchable(i, kw)]
    grid = list(itertools.product(vectored, ("sync", BATCHED), args.vector_sizes))
    for (env_id, kwargs), mode, n in tqdm(grid, desc="vector"):
        steps = max(args.steps * 4 // n, 4)
        rate = vector_rates(env_id, kwargs, n, mode, steps, args.repeats)
        vector[((env_id, tuple(kwargs.items())), mode, n)] = rate
    ppo_vector = {}
    for env_id, kwargs in tqdm(trained if args.ppo_steps else [], desc="PPO on batches"):
        row = ppo_vector_row(env_id, kwargs, args.ppo_steps)
        if row is not None:
            ppo_vector[(env_id, tuple(kwargs.items()))] = row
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
        "## Vector envs (`gym.make_vec`, random actions with autoreset; env steps/s)",
        "",
        *vector_table(vector),
        "",
        f"## PPO on the batched envs (`n_envs` = {PPO_ENVS}; training steps/s)",
        "",
        *(ppo_vector_table(ppo_vector) if ppo_vector else ["(not run: `--ppo-steps 0`)"]),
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
        *target_table(rows, split, step_rtf, split[SENSORS[0]]["period"], vector, ppo_vector),
        "",
        "```json",
        json.dumps(provenance(), indent=1),
        "```",
    ]
    write_text(args.out / "speed.md", "\n".join(text) + "\n")
    print("\n".join(text))
    return 0
