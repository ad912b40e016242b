"""The template every vsenvs environment is: a plant, a sensor and a task, composed.

* The **plant** (``vsenvs/robots``) executes a physical action for one control period:
  ``plant.act(action, duration) -> info`` (the servoed arm, the cable robot, the camera
  devices).
* The **sensor** (``vsenvs/sensors/devices.py``) turns the simulator's state into a
  :class:`~vsenvs.sensors.channel.Measurement`; the template runs it through one
  :class:`~vsenvs.sensors.channel.MeasurementChannel`, where dropout, latency and the hold of
  the last measurement are applied for every sensor alike.
* The **task** is the subclass: four hooks that say how an episode starts, what the
  observation and the error are, and what is rewarded and ends an episode.

A step: validate and clip the action (wrong shape, NaN or inf raise ``ValueError``), scale it
by ``action_scale``, ``plant.act``, the :attr:`ServoEnv.disturbance` part's ``advance``
(what moves the target: a tracking task is its regulation task plus such a part), read the
channel, the task's :meth:`ServoEnv._observe`, then :meth:`ServoEnv._reward_and_termination`.
The ``info`` of a step is the union of what each part reports; a key reported by two parts
is an error (``RuntimeError``), so no part can overwrite another's diagnostics. The template
adds ``action_clipped``, ``target_visible`` and
``lost_frames`` and ends the episode when more than ``max_lost_frames`` consecutive frames
were lost. Time limits come from ``register(max_episode_steps=...)``. Every observation is
projected onto its declared space (:func:`project`), so it lies in ``observation_space``
whatever the measurement. No environment takes ``reset(options=...)``: any key is a
``ValueError`` naming it.

The kwargs every environment shares are validated here: ``control_period``, ``latency``,
``dropout``, ``max_lost_frames``, ``render_mode``, ``render_size``. ``control_period`` lies in
[:data:`MIN_CONTROL_PERIOD`, :data:`MAX_CONTROL_PERIOD`]: the upper end bounds the physics
ticks of one step (5000 at the 2 ms rate of the cable and iiwa plants), the lower end keeps
every plant at one tick or more.

``render_mode="human"`` opens MuJoCo's viewer window, synced at each ``reset``, ``step`` and
``render`` (Gymnasium's convention for human rendering); it needs a display, so without one
it is a ``ValueError`` at construction that names the modes that work headless. The class's
``metadata["render_modes"]`` lists every mode (Gymnasium's ``make`` reads it and would
otherwise wrap "human" in its pygame ``HumanRendering``); an instance's lists the modes that
work where it runs.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from controllers import validate
from vsenvs.sensors.channel import DROPOUT, Measurement, MeasurementChannel, Reading, Realism
from vsenvs.sim import Simulation, has_display
from vsenvs.streams import Streams

__all__ = [
    "HEADLESS_RENDER_MODES",
    "KWARG_BOUNDS",
    "MAX_CONTROL_PERIOD",
    "MAX_LATENCY",
    "MAX_LOST_FRAMES",
    "MIN_CONTROL_PERIOD",
    "SCENE_CAMERA",
    "Disturbance",
    "Plant",
    "ServoEnv",
    "merge_info",
    "project",
]

#: Name of the world camera every scene provides for ``render_mode`` (separate from sensors).
SCENE_CAMERA = "scene"
#: Largest rendered frame (pixels per side) MuJoCo's offscreen buffer is asked for.
MAX_RENDER_SIDE = 4096
#: Shortest and longest ``control_period`` (s): one step is at most 10 s of simulated time, and
#: no camera runs faster than 10 kHz.
MIN_CONTROL_PERIOD, MAX_CONTROL_PERIOD = 1e-4, 10.0
#: Oldest measurement (s) a ``latency`` may deliver (bounds the channel's queue).
MAX_LATENCY = 10.0
#: Most consecutive lost frames ``max_lost_frames`` may tolerate: beyond every episode length
#: (at most 2000 steps registered), so 10^6 already means "never end on lost frames".
MAX_LOST_FRAMES = 10**6
#: The physical range of each template kwarg (:class:`~controllers.validate.Interval`), read by
#: the validation below, stated in every task's Arguments table and tested against it.
KWARG_BOUNDS: dict[str, validate.Interval] = {
    "control_period": validate.Interval(MIN_CONTROL_PERIOD, MAX_CONTROL_PERIOD),
    "latency": validate.Interval(0.0, MAX_LATENCY),
    "dropout": DROPOUT,
    "max_lost_frames": validate.Interval(0, MAX_LOST_FRAMES),
}
#: Render modes that need no display.
HEADLESS_RENDER_MODES = ("rgb_array", "depth_array")


class Plant(Protocol):
    """What the template needs of a plant."""

    def act(self, action: np.ndarray, duration: float) -> dict[str, Any]:
        """Execute the physical ``action`` for ``duration`` s; its diagnostics for ``info``."""


class Disturbance(Protocol):
    """A part that moves the target during an episode (its draws from the ``disturbance``
    stream); each call returns its diagnostics for ``info``."""

    def start(self, env: ServoEnv, rng: np.random.Generator) -> dict[str, Any]:
        """After the task placed plant and target at a reset."""

    def advance(self, env: ServoEnv, rng: np.random.Generator) -> dict[str, Any]:
        """After the plant moved, before the sensor measures."""


def project(space: gym.Space, value: Any) -> Any:
    """``value`` clipped into ``space`` (a ``Box`` or a ``Dict`` of them), in its dtype.

    Values already inside are returned unchanged (bit for bit), so the projection only acts
    where a measurement left the declared bounds.
    """
    if isinstance(space, gym.spaces.Dict):
        return {key: project(space[key], part) for key, part in value.items()}
    # np.minimum(np.maximum(...)) is np.clip without its Python-level dispatch (same values).
    return np.minimum(np.maximum(value, space.low), space.high).astype(space.dtype, copy=False)


def merge_info(info: dict[str, Any], part: dict[str, Any], who: str) -> dict[str, Any]:
    """Add ``part`` to ``info``; a key already there is a bug of the environment."""
    clash = info.keys() & part.keys()
    if clash:
        raise RuntimeError(f"info keys {sorted(clash)} reported twice (again by the {who})")
    info.update(part)
    return info


class ServoEnv(gym.Env):
    """A visual-servoing environment with a normalised ``Box(-1, 1)`` action.

    Args:
        sim: the composed scene.
        plant: executes physical actions.
        sensor: ``measure(rng) -> Measurement``.
        action_scale: physical units per unit action, one per action component.
        control_period: time each action is held (s), in [1e-4, 10].
        latency: measurement age (s), a whole number of control periods, at most 10 s.
        dropout: probability in [0, 0.99] that a frame is lost.
        max_lost_frames: consecutive lost frames tolerated before the episode ends, in
            [0, 10^6].
        render_mode: ``None``, ``"rgb_array"`` or ``"depth_array"`` (the scene camera), or
            ``"human"`` (a viewer window; needs a display).
        render_size: ``(width, height)`` of rendered scene frames (pixels).
        frame_ok: whether a frame's ``seen`` mask counts as a detection (default: all seen).

    The first six are the task's (positional only); the rest are the user's kwargs the task
    passes on. A kwarg no layer took, even one named like an internal argument (``plant``), is
    a ``TypeError`` naming it.
    """

    metadata: dict[str, Any] = {
        "render_modes": [*HEADLESS_RENDER_MODES, "human"],
        "render_fps": 10,
    }

    def __init__(
        self,
        sim: Simulation,
        plant: Plant,
        sensor: Callable[[np.random.Generator], Measurement],
        action_scale: np.ndarray,
        control_period: float,
        frame_ok: Callable[[np.ndarray], bool] | None = None,
        /,
        *,
        latency: float = 0.0,
        dropout: float = 0.0,
        max_lost_frames: int = 3,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (640, 480),
        **unknown: Any,
    ) -> None:
        if unknown:  # a user's kwarg that no layer of the environment took
            raise TypeError(
                f"{type(self).__name__} got unknown kwargs {sorted(unknown)} (its kwargs are "
                "the Arguments table of its docstring)"
            )
        self.action_scale = validate.vector(
            "action_scale", action_scale, (None,), 0.0, low_open=True
        )
        self.control_period = KWARG_BOUNDS["control_period"].real("control_period", control_period)
        self.max_lost_frames = KWARG_BOUNDS["max_lost_frames"].integer(
            "max_lost_frames", max_lost_frames
        )
        if render_mode is not None:
            validate.choice("render_mode", render_mode, self.metadata["render_modes"])
        if render_mode == "human" and not has_display():
            raise ValueError(
                "render_mode='human' needs a display (DISPLAY or WAYLAND_DISPLAY is not set); "
                f"headless, render_mode must be one of {list(HEADLESS_RENDER_MODES)}"
            )
        size = validate.vector("render_size", render_size, (2,), 1, MAX_RENDER_SIDE)
        if np.any(size != np.round(size)):
            raise ValueError(f"render_size must be two whole numbers of pixels, got {render_size}")
        self.render_mode = render_mode
        self.render_size = (int(size[0]), int(size[1]))
        KWARG_BOUNDS["latency"].real("latency", latency)  # Realism checks the rest
        self.realism = Realism(latency, dropout, self.control_period)
        self.latency, self.dropout = float(latency), float(dropout)
        # The class lists every mode (so gym.make passes "human" on); an instance, those that
        # work here (what Gymnasium's checker makes and renders).
        here = [*HEADLESS_RENDER_MODES, *(["human"] if has_display() else [])]
        self.metadata = {
            **type(self).metadata,
            "render_modes": here,
            "render_fps": 1.0 / self.control_period,
        }
        self.action_space = gym.spaces.Box(-1.0, 1.0, self.action_scale.shape, np.float32)
        self.sim, self.plant = sim, plant
        self.channel = MeasurementChannel(sensor, self.realism, frame_ok)

    #: The episode's named random streams (:mod:`vsenvs.streams`), spawned at each reset.
    streams: Streams | None = None
    #: What moves the target (None: nothing does); a task variant sets it after ``__init__``.
    disturbance: Disturbance | None = None
    #: Whether the last observation met the task's tolerance (``info["is_success"]``).
    succeeded: bool = False

    # -- hooks a task implements -------------------------------------------------------------
    @abstractmethod
    def _start_episode(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """Place plant and target for a new episode (randomness from ``self.streams``: the
        start from ``start``, the plant's hidden parameters from ``context``)."""

    @abstractmethod
    def _initial_measurement(self) -> np.ndarray:
        """The value the observation holds until the sensor first detects the target."""

    @abstractmethod
    def _observe(self, reading: Reading) -> tuple[Any, dict[str, Any]]:
        """Observation and task ``info`` (``is_success``, ``error_true``, ``error_measured``)."""

    @abstractmethod
    def _reward_and_termination(self, info: dict[str, Any]) -> tuple[float, bool]:
        """``(reward, terminated by the task)`` of the step whose ``info`` is given."""

    # -- the Gymnasium API -------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict or None, got {options!r}")
        if options:
            raise ValueError(
                f"unknown reset options {sorted(map(repr, options))}: this environment takes none"
            )
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer, type(None))):
            raise TypeError(f"reset seed must be an int or None, got {seed!r}")
        super().reset(seed=seed)
        self.streams = Streams.spawn(self.np_random)
        info = {"action_clipped": False}
        merge_info(info, self._start_episode(options), "task's start")
        if self.disturbance is not None:
            merge_info(info, self.disturbance.start(self, self.streams.disturbance), "disturbance")
        initial = self._initial_measurement()
        streams = self.streams
        return self._frame(
            lambda: self.channel.reset(initial, streams.noise, streams.dropout), info
        )[:2]

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.streams is None:
            raise RuntimeError(f"{type(self).__name__}.step() before the first reset()")
        normalised, clipped = self.validate_action(action)
        info = {"action_clipped": clipped}
        merge_info(
            info, self.plant.act(normalised * self.action_scale, self.control_period), "plant"
        )
        if self.disturbance is not None:
            moved = self.disturbance.advance(self, self.streams.disturbance)
            merge_info(info, moved, "disturbance")
        observation, info, reading = self._frame(self.channel.read, info)
        reward, terminated = self._reward_and_termination(info)
        terminated = terminated or reading.lost_frames > self.max_lost_frames
        return observation, float(reward), bool(terminated), False, info

    def validate_action(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(action clipped to [-1, 1], whether it was clipped)``; ValueError if malformed
        (booleans, complex numbers and strings are not actions, not even ``"0.5"``)."""
        try:
            raw = np.asarray(action)
            a = raw.astype(float) if raw.dtype.kind in "iuf" else None
        except (TypeError, ValueError):
            a = None
        if a is None:
            raise ValueError(f"action must be a real numeric array, got {action!r}")
        if a.shape != self.action_space.shape:
            raise ValueError(f"action has shape {a.shape}, expected {self.action_space.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action contains NaN or inf: {a}")
        clipped = np.minimum(np.maximum(a, -1.0), 1.0)
        return clipped, bool((clipped != a).any())

    def render(self) -> np.ndarray | None:
        """Scene-camera frame: RGB ``(H, W, 3)`` uint8 or metric depth ``(H, W)`` (m); in
        ``"human"`` mode the viewer window is synced and ``None`` returned."""
        if self.render_mode == "human":
            self.sim.show()
        if self.render_mode in (None, "human"):
            return None
        width, height = self.render_size
        return self.sim.render(SCENE_CAMERA, width, height, depth=self.render_mode == "depth_array")

    def close(self) -> None:
        """Free the renderers; safe to call more than once."""
        self.sim.close()

    # -- helpers -----------------------------------------------------------------------------
    _frame_values: dict[str, Any] | None = None  # the values of the frame being read, or None

    def _per_frame(self, key: str, compute: Callable[[], Any]) -> Any:
        """``compute()``, a function of the simulator state, evaluated once per frame while
        :meth:`_frame` reads the sensor and makes the observation (nothing moves in between:
        the sensor and the task's true error share one pose); outside a frame, every call
        evaluates it."""
        values = self._frame_values
        if values is None:
            return compute()
        if key not in values:
            values[key] = compute()
        return values[key]

    def _frame(self, read: Callable[[], Reading], info: dict) -> tuple[Any, dict, Reading]:
        """:meth:`_finish` of the channel's ``read()``: the scope of :meth:`_per_frame`, whose
        values are dropped when it ends."""
        self._frame_values = {}
        try:
            return self._finish(info, read())
        finally:
            self._frame_values = None

    _REQUIRED_INFO = ("is_success", "error_true", "error_measured", "saturated")

    def _finish(self, info: dict[str, Any], reading: Reading) -> tuple[Any, dict, Reading]:
        observation, observed = self._observe(reading)
        observation = project(self.observation_space, observation)
        merge_info(info, observed, "task's observation")
        sensed = {"target_visible": reading.target_visible, "lost_frames": reading.lost_frames}
        merge_info(info, sensed, "sensor channel")
        missing = [key for key in self._REQUIRED_INFO if key not in info]
        if missing:
            raise RuntimeError(f"{type(self).__name__} did not report info keys {missing}")
        self.succeeded = bool(info["is_success"])
        if self.render_mode == "human":
            self.sim.show()
        return observation, info, reading
