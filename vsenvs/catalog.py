"""Every environment of the suite, declared once.

A :class:`Declaration` says everything the rest of the project needs to know about an ID:
how to register it, what it is (paper, kind), how to switch its noise off, which info key is
its scalar error, its classical policies, the conditions of the comparison, the kwargs agents
train and are evaluated with, and the sensor configurations the speed benchmark times.
Registration (``import vsenvs``), ``python -m benchmarks compare | train | speed``, the
contract tests and the README's environment table read :data:`DECLARATIONS`; no other per-ID
table exists. Adding an environment is one task module plus one :func:`declare` call here.

The declarations are data (strings and dicts), so importing this module loads no simulator
and every field pickles (worker processes and Ray tasks rebuild policies from them).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "DECLARATIONS",
    "Condition",
    "Declaration",
    "PolicySpec",
    "SUCCESS_RULES",
    "declare",
    "episode_success",
    "environment_table",
    "resolve",
]

#: The rules of :attr:`Declaration.success`.
SUCCESS_RULES = ("reached", "held")
#: The one-period action delay every task's comparison includes (a wrapper, not a kwarg).
LATENCY = "vsenvs.wrappers:ActionLatency"


def episode_success(rule: str, on_target: Sequence[bool], terminated: bool) -> int | None:
    """The step from which an episode that is a success under ``rule``
    (:attr:`Declaration.success`) counts as on target, None for one that is not.

    ``on_target`` is ``info["is_success"]`` of each step; ``terminated``, that the episode
    ended before its time limit. Ending off target before the time limit is a failure,
    whatever came before; ``"reached"`` then asks for a step on target and counts from the
    first, ``"held"`` asks for the last and counts from the step after the last one off
    target (from when it stayed on target: the first step on target says little of a
    reference that keeps moving).
    """
    if rule not in SUCCESS_RULES:
        raise ValueError(f"rule must be one of {SUCCESS_RULES}, got {rule!r}")
    if not on_target or (terminated or rule == "held") and not on_target[-1]:
        return None
    if rule == "held":
        return max((k + 1 for k, hit in enumerate(on_target) if not hit), default=0)
    return next((k for k, hit in enumerate(on_target) if hit), None)


def resolve(target: str) -> Any:
    """The object ``"module:attribute.path"`` names (imported on demand)."""
    module, sep, path = target.partition(":")
    if not sep:
        raise ValueError(f"expected 'module:attribute', got {target!r}")
    value = importlib.import_module(module)
    for name in path.split("."):
        value = getattr(value, name)
    return value


@dataclass(frozen=True)
class PolicySpec:
    """A policy by reference: ``resolve(target)(env, **kwargs)`` builds it.

    ``target`` names a factory of SB3's ``predict`` protocol, usually a controller's
    ``from_env`` (``"controllers:PBVSMFPT.from_env"``).
    """

    target: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def build(self, env: Any) -> Any:
        """The policy for ``env``."""
        return resolve(self.target)(env, **self.kwargs)


@dataclass(frozen=True)
class Condition:
    """A named change of the nominal environment: kwargs on top of it, and wrappers
    (``"module:Class"``, applied innermost first)."""

    kwargs: Mapping[str, Any] = field(default_factory=dict)
    wrappers: tuple[str, ...] = ()


@dataclass(frozen=True)
class Declaration:
    """One environment ID and what every consumer needs of it.

    Attributes:
        id: the namespaced, versioned Gymnasium ID.
        entry_point: ``"module:callable"`` building the environment.
        max_episode_steps: the time limit (Gymnasium's ``TimeLimit``).
        paper: ``"000"``, ``"001"`` or ``"002"`` (docs/paper*.md), or ``""`` for a task of the
            classical literature the suite adds (2-D IBVS).
        kind: ``"regulation"``, ``"tracking"`` or ``"goal"``.
        summary: plant and sensor in a few words (the README's environment table).
        noise_off: kwargs that switch every source of measurement noise off.
        error_key: the scalar ``info`` key reported as the error (``None``: ``|error_true|``).
        policies: the classical laws, name -> spec (the comparison adds the zero action and
            the shipped agents).
        nominal: kwargs of the comparison's nominal environment (conditions start there).
        conditions: the comparison's named conditions besides the nominal one.
        train_kwargs: kwargs agents are trained and evaluated with (the fast sensors).
        quick: part of ``compare --quick``.
        speed: kwargs of each configuration ``python -m benchmarks speed`` times, and whether
            PPO is timed on it.
        task_of: for a goal variant, the task whose dynamics, seeds, success, conditions and
            error key it shares (its agents are compared on that task's terms).
        kwargs: registration kwargs (defaults a variant sets on its entry point).
        vector_entry_point: ``"module:callable"`` building the native batched environment
            of ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (docs/vector.md),
            or None where the ID has none.
        key_feature: ``"module:attribute"`` of the :class:`~vsenvs.contexts.Derived` feature of
            the context that matters most for the task's policies: the x axis of its held-out
            plot (``python -m benchmarks results``; a goal variant is drawn in its task's).
        success: what makes an episode a success (one of :data:`SUCCESS_RULES`, applied by
            :func:`episode_success` for ``compare`` and ``robust``): ``"reached"``, the
            tolerance was reached at some step (regulation; the PBVS tracking task, whose board
            moves as soon as it is reached); ``"held"``, on target at the episode's last step
            (a target that keeps moving has to be kept, not just met once; ``robust`` gives no
            law an envelope there). Under both an episode that ends in a failure (terminated
            off target) is not a success. The agents' final evaluations (``train``) judge
            ``"held"`` under ``train_kwargs``, which are chosen so that it means the same (PBVS
            tracking there does not move the board on success).
    """

    id: str
    entry_point: str
    max_episode_steps: int
    paper: str
    kind: str
    summary: str
    noise_off: Mapping[str, Any]
    error_key: str | None = None
    policies: Mapping[str, PolicySpec] = field(default_factory=dict)
    nominal: Mapping[str, Any] = field(default_factory=dict)
    conditions: Mapping[str, Condition] = field(default_factory=dict)
    train_kwargs: Mapping[str, Any] = field(default_factory=dict)
    quick: bool = False
    speed: tuple[tuple[Mapping[str, Any], bool], ...] = ()
    task_of: str | None = None
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    vector_entry_point: str | None = None
    key_feature: str | None = None
    success: str = "reached"

    @property
    def task(self) -> Declaration:
        """The declaration whose terms this ID is compared on (itself, or its task's)."""
        return DECLARATIONS[self.task_of] if self.task_of else self


#: ID -> its declaration, in the order of the README's table.
DECLARATIONS: dict[str, Declaration] = {}


def declare(**fields: Any) -> Declaration:
    """Add a :class:`Declaration` to :data:`DECLARATIONS` (an ID is declared once)."""
    declaration = Declaration(**fields)
    if declaration.id in DECLARATIONS:
        raise ValueError(f"{declaration.id} is declared twice")
    if declaration.kind not in ("regulation", "tracking", "goal"):
        raise ValueError(f"{declaration.id}: unknown kind {declaration.kind!r}")
    if declaration.success not in SUCCESS_RULES:
        raise ValueError(
            f"{declaration.id}: success must be one of {SUCCESS_RULES}, got {declaration.success!r}"
        )
    DECLARATIONS[declaration.id] = declaration
    return declaration


# -- paper 000: PBVS without hand-eye calibration ---------------------------------------------
_MFPT = "controllers:PBVSMFPT.from_env"
_GRADIENT = PolicySpec("controllers:PBVSGradient.from_env", {"rho": 0.4})
# The law's uncertainty set is the hand-eye pose, and its rotation part is what bends the loop:
# over the held-out plants every law's time to tolerance, and PPO's, grows with its angle.
_HAND_EYE_ANGLE = "vsenvs.contexts:HAND_EYE_ANGLE"
_PBVS_SUMMARY = "UR10e, eye-in-hand camera at an *unknown* hand-eye pose, checkerboard + PnP"
declare(
    id="vsenvs/PBVSArm-v1",
    entry_point="vsenvs.envs.pbvs_arm:PBVSArmEnv",
    max_episode_steps=1000,
    paper="000",
    kind="regulation",
    summary=_PBVS_SUMMARY,
    noise_off={"noise_px": 0.0},
    error_key="translation_error",
    policies={
        "MFPT (eta=0.5)": PolicySpec(_MFPT, {"eta": 0.5}),
        # The paper's gain is conservative; eta * T = 0.9 stays inside Remark 4's ~1.5.
        "MFPT (eta=6)": PolicySpec(_MFPT, {"eta": 6.0}),
        "Gradient (rho=0.4)": _GRADIENT,
    },
    conditions={
        "hand-eye CAM-b": Condition({"hand_eye": "CAM-b"}),
        "noise x3": Condition({"noise_px": 0.9}),
        "latency 1 step": Condition(wrappers=(LATENCY,)),
    },
    train_kwargs={"sensor": "keypoints"},
    quick=True,
    speed=(
        ({"sensor": "keypoints"}, True),
        # Pixel observations: the 84 x 84 eye-in-hand image rendered at every step.
        ({"sensor": "keypoints", "obs_type": "pixels"}, False),
        ({"sensor": "image"}, False),  # the default 1280x1024
        ({"sensor": "image", "image_size": (640, 480)}, False),
    ),
    vector_entry_point="vsenvs.envs.board_vector:PBVSVectorEnv",
    key_feature=_HAND_EYE_ANGLE,
)
declare(
    id="vsenvs/PBVSArmTracking-v1",
    entry_point="vsenvs.envs.pbvs_tracking:PBVSArmTrackingEnv",
    max_episode_steps=2000,
    paper="000",
    kind="tracking",
    summary=_PBVS_SUMMARY + "; the board is moved during the episode",
    noise_off={"noise_px": 0.0},
    error_key="translation_error",
    policies={"MFPT (eta=0.5)": PolicySpec(_MFPT, {"eta": 0.5}), "Gradient (rho=0.4)": _GRADIENT},
    # Agents are evaluated without the displacement on success (random ones remain), so that
    # is_success at an episode's end means "on target after the last displacement".
    train_kwargs={"sensor": "keypoints", "displace_on_success": False},
    speed=(({"sensor": "keypoints"}, False),),
    vector_entry_point="vsenvs.envs.board_vector:PBVSTrackingVectorEnv",
    key_feature=_HAND_EYE_ANGLE,
)

# -- paper 001: model-free cable robot control -------------------------------------------------
# From P0 to PT cable B's length changes most (0.36 m, against 0.18 and 0.09 m), so at a bounded
# motor speed B's pulley radius sets how fast a policy that is not told it can go.
_PULLEY_RADIUS_B = "vsenvs.contexts:PULLEY_RADIUS_B_MM"
declare(
    id="vsenvs/CableRobot-v1",
    entry_point="vsenvs.envs.cable_robot:CableRobotEnv",
    max_episode_steps=1000,
    paper="001",
    kind="regulation",
    summary=(
        "ball on three cables, motors at unknown places with unknown pulley radii, RGB-D ball "
        "detection"
    ),
    noise_off={"position_noise": 0.0},
    policies={"CableMFPT": PolicySpec("controllers:CableMFPT.from_env")},
    conditions={
        "radii 8/10/12 mm": Condition({"pulley_radii": (0.008, 0.010, 0.012)}),
        "noise x3": Condition({"position_noise": 0.003}),
        "latency 1 step": Condition(wrappers=(LATENCY,)),
    },
    train_kwargs={"sensor": "position"},
    quick=True,
    speed=(({"sensor": "position"}, True), ({"sensor": "rgbd"}, False)),
    key_feature=_PULLEY_RADIUS_B,
)

declare(
    id="vsenvs/CableRobotTracking-v1",
    entry_point="vsenvs.envs.cable_tracking:CableRobotTrackingEnv",
    max_episode_steps=900,
    paper="001",
    kind="tracking",
    summary="the cable robot with the reference moving around a circle in the valid region",
    noise_off={"position_noise": 0.0},
    policies={
        "CableMFPT": PolicySpec("controllers:CableMFPT.from_env"),
        # r gamma = 8, below the largest safe gain r gamma = 11 of the regulation task.
        "CableMFPT (gamma=800)": PolicySpec("controllers:CableMFPT.from_env", {"gamma": 800.0}),
    },
    conditions={"radii 8/10/12 mm": Condition({"pulley_radii": (0.008, 0.010, 0.012)})},
    train_kwargs={"sensor": "position"},
    speed=(({"sensor": "position"}, False),),
    key_feature=_PULLEY_RADIUS_B,
    success="held",  # the ball starts on the reference: reaching it says nothing
)

# -- paper 002: sampled-data IBVS with 3-D features --------------------------------------------
# The one model error of the IBVS tasks: the perceived camera model (depth noise is zero-mean).
_INTRINSICS_ERROR = "vsenvs.contexts:INTRINSICS_ERROR_PERCENT"
_IBVS_POLICIES = {
    "Lyapunov gain (Prop. 3)": PolicySpec("controllers:IBVSLyapunovGain.from_env"),
    "Classic (lambda=1, sat.)": PolicySpec(
        "controllers:IBVSClassic.from_env", {"gain": 1.0, "saturate": True}
    ),
}
_IBVS_SUMMARY = (
    "LBR iiwa 7 (or the ideal Cartesian device), eye-in-hand RGB-D camera, 3-D point features"
)
_IDEAL = {"robot": "ideal", "sensor": "points"}
declare(
    id="vsenvs/IBVS3D-v1",
    entry_point="vsenvs.envs.ibvs3d:IBVS3DEnv",
    max_episode_steps=800,
    paper="002",
    kind="regulation",
    summary=_IBVS_SUMMARY,
    noise_off={"depth_noise": 0.0, "robot": "ideal"},
    error_key="e_M_true",
    policies=_IBVS_POLICIES,
    # The agents trained on the paper's ideal Cartesian device; the iiwa is a condition.
    nominal={"robot": "ideal"},
    conditions={
        "robot iiwa7": Condition({"robot": "iiwa7"}),
        "noise x3": Condition({"depth_noise": 0.03}),
        "latency 1 step": Condition(wrappers=(LATENCY,)),
    },
    train_kwargs=_IDEAL,
    quick=True,
    vector_entry_point="vsenvs.envs.ibvs3d_vector:IBVS3DVectorEnv",
    speed=(
        (_IDEAL, True),
        ({"robot": "iiwa7", "sensor": "points"}, True),
        ({"robot": "ideal", "sensor": "rgbd"}, False),
    ),
    key_feature=_INTRINSICS_ERROR,
)
declare(
    id="vsenvs/IBVS3DTracking-v1",
    entry_point="vsenvs.envs.ibvs3d_tracking:IBVS3DTrackingEnv",
    max_episode_steps=960,
    paper="002",
    kind="tracking",
    summary=_IBVS_SUMMARY + "; the object follows a scripted human-like motion",
    noise_off={"depth_noise": 0.0, "robot": "ideal"},
    error_key="e_M_true",
    policies=_IBVS_POLICIES,
    nominal={"robot": "ideal"},
    conditions={"robot iiwa7": Condition({"robot": "iiwa7"})},
    train_kwargs=_IDEAL,
    speed=((_IDEAL, False),),
    vector_entry_point="vsenvs.envs.ibvs3d_vector:IBVS3DTrackingVectorEnv",
    key_feature=_INTRINSICS_ERROR,
    success="held",
)

# -- classical 2-D IBVS on the rig of paper 000 -------------------------------------------------
declare(
    id="vsenvs/IBVS2DArm-v1",
    entry_point="vsenvs.envs.ibvs2d_arm:IBVS2DArmEnv",
    max_episode_steps=500,
    paper="",
    kind="regulation",
    summary=(
        "the UR10e rig of the PBVS task with a calibrated hand-eye pose; the checkerboard's 54 "
        "corners as normalised image points with depths"
    ),
    noise_off={"noise_px": 0.0},
    error_key="pixel_error",
    policies={
        "IBVS 2-D (lambda=0.5, current Z)": PolicySpec(
            "controllers:IBVS2DClassic.from_env", {"gain": 0.5}
        )
    },
    conditions={
        "intrinsics +5 %": Condition({"intrinsics_error": 0.05}),
        "noise x3": Condition({"noise_px": 0.9}),
        "latency 1 step": Condition(wrappers=(LATENCY,)),
    },
    quick=True,
    speed=(
        ({"sensor": "keypoints"}, False),
        ({"sensor": "image", "image_size": (640, 480)}, False),
    ),
    vector_entry_point="vsenvs.envs.board_vector:IBVS2DVectorEnv",
    key_feature=_INTRINSICS_ERROR,
)

# -- goal-conditioned variants (vsenvs/goal.py), for SB3's HER ---------------------------------
declare(
    id="vsenvs/PBVSArmGoal-v1",
    entry_point="vsenvs.goal:PBVSArmGoalEnv",
    max_episode_steps=1000,
    paper="000",
    kind="goal",
    summary="PBVSArm with observation / achieved_goal / desired_goal",
    noise_off={"noise_px": 0.0},
    train_kwargs={"sensor": "keypoints"},
    quick=True,
    task_of="vsenvs/PBVSArm-v1",
)
declare(
    id="vsenvs/IBVS3DGoal-v1",
    entry_point="vsenvs.goal:IBVS3DGoalEnv",
    max_episode_steps=800,
    paper="002",
    kind="goal",
    summary="IBVS3D with observation / achieved_goal / desired_goal",
    noise_off={"depth_noise": 0.0, "robot": "ideal"},
    train_kwargs=_IDEAL,
    quick=True,
    task_of="vsenvs/IBVS3D-v1",
)


def environment_table() -> str:
    """The README's environment table (Markdown), rendered from :data:`DECLARATIONS`."""
    rows = [
        "| environment | paper | kind | plant and sensor | classical policies |",
        "| --- | --- | --- | --- | --- |",
    ]
    for d in DECLARATIONS.values():
        laws = sorted({spec.target.split(":")[1].split(".")[0] for spec in d.policies.values()})
        policies = ", ".join(f"`{law}`" for law in laws) or "— (SB3 + HER agents)"
        rows.append(f"| `{d.id}` | {d.paper or '—'} | {d.kind} | {d.summary} | {policies} |")
    return "\n".join(rows) + "\n"
