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
``dropout``, ``max_lost_frames``, ``render_mode``, ``render_size``, ``context``,
``context_visible``, ``obs_type`` and ``pixel_size``. ``control_period`` lies in
[:data:`MIN_CONTROL_PERIOD`, :data:`MAX_CONTROL_PERIOD`]: the upper end bounds the physics
ticks of one step (5000 at the 2 ms rate of the cable and iiwa plants), the lower end keeps
every plant at one tick or more.

``render_mode="human"`` opens MuJoCo's viewer window, synced at each ``reset``, ``step`` and
``render`` (Gymnasium's convention for human rendering); it needs a display, so without one
it is a ``ValueError`` at construction that names the modes that work headless. The class's
``metadata["render_modes"]`` lists every mode (Gymnasium's ``make`` reads it and would
otherwise wrap "human" in its pygame ``HumanRendering``); an instance's lists the modes that
work where it runs.

**Contexts** (:mod:`vsenvs.contexts`, docs/contexts.md): a task declares the uncertain
parameters of its plant by :meth:`ServoEnv._context_space` and applies values of them by
:meth:`ServoEnv._apply_context`. ``context=None`` keeps what the kwargs give; a dict fixes the
features it names (the others at their defaults, checked once at construction); a name of
:data:`~vsenvs.contexts.DISTRIBUTIONS` draws a context at every reset from the episode's
``context`` stream. The context is applied after the streams are spawned and before the
task's ``_start_episode``, so for the features it has it wins over the kwarg of the same
parameter. ``info["context"]`` (reset and every step) is what the simulation uses, read back
by :meth:`ServoEnv._context_in_use` after the start; ``context_visible=True`` appends its
normalised features to the observation (:meth:`ServoEnv._with_context`).

**Pixels** (docs/architecture.md, "Pixel observations"): ``obs_type="pixels"`` observes the
task's sensor camera (:attr:`ServoEnv.camera_sensor`) as a uint8 ``Box(0, 255, (H, W, 3))``
image rendered by MuJoCo at ``pixel_size = (W, H)``; ``"state_pixels"`` a Dict of the state
(a Box as ``"state"``, a Dict's entries as they are) and ``"pixels"``. The image is rendered
when the sensor measures and carried by the measurement through the channel
(:class:`~vsenvs.sensors.channel.Measurement`), so ``latency`` delays it and a dropped frame
holds the last one (a black image before the first). ``"state"`` renders nothing.
"""

from __future__ import annotations

import dataclasses
from abc import abstractmethod
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np

from controllers import validate
from vsenvs.contexts import DISTRIBUTIONS, ContextSpace
from vsenvs.sensors.channel import DROPOUT, Measurement, MeasurementChannel, Reading, Realism
from vsenvs.sensors.devices import CameraSensor
from vsenvs.sim import Simulation, has_display
from vsenvs.streams import Streams

__all__ = [
    "HEADLESS_RENDER_MODES",
    "KWARG_BOUNDS",
    "MAX_CONTROL_PERIOD",
    "MAX_LATENCY",
    "GOALS",
    "MAX_LOST_FRAMES",
    "MIN_CONTROL_PERIOD",
    "OBS_TYPES",
    "PIXEL_SIZE",
    "SCENE_CAMERA",
    "Disturbance",
    "Plant",
    "ServoEnv",
    "checked_actions",
    "merge_info",
    "with_context",
    "project",
]

#: Goals a task's measured error can be taken to: ``"taught"`` (what the perception reports
#: with the camera at the goal, "teach by showing", so a camera-model error cancels there) or
#: ``"metric"`` (the true goal).
GOALS = ("taught", "metric")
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
#: Smallest ``pixel_size`` side: above the 3 channels, so that an ``(H, W, 3)`` image is read
#: as channels-last by SB3 (its channel axis is the smallest one).
MIN_PIXEL_SIDE = 4
#: The physical range of each template kwarg (:class:`~controllers.validate.Interval`), read by
#: the validation below, stated in every task's Arguments table and tested against it.
KWARG_BOUNDS: dict[str, validate.Interval] = {
    "control_period": validate.Interval(MIN_CONTROL_PERIOD, MAX_CONTROL_PERIOD),
    "latency": validate.Interval(0.0, MAX_LATENCY),
    "dropout": DROPOUT,
    "max_lost_frames": validate.Interval(0, MAX_LOST_FRAMES),
    "render_size": validate.Interval(1, MAX_RENDER_SIDE),
    "pixel_size": validate.Interval(MIN_PIXEL_SIDE, MAX_RENDER_SIDE),
}
#: Render modes that need no display.
HEADLESS_RENDER_MODES = ("rgb_array", "depth_array")
#: What an observation holds (``obs_type``): the task's state (its measurement), the image of
#: its sensor camera, or both in a Dict.
OBS_TYPES = ("state", "pixels", "state_pixels")
#: Default ``pixel_size`` (width, height) of the ``"pixels"`` frames: DQN's 84 x 84.
PIXEL_SIZE = (84, 84)
#: The key of the image in a ``"state_pixels"`` Dict.
PIXELS = "pixels"


class Plant(Protocol):
    """What the template needs of a plant."""

    def act(self, action: np.ndarray, duration: float) -> dict[str, Any]:
        """Execute the physical ``action`` for ``duration`` s; its diagnostics for ``info``."""


class Disturbance(Protocol):
    """A part that moves the target during an episode (its draws from the ``disturbance``
    stream); each call returns its diagnostics for ``info``."""

    def start(self, env: Any, rng: np.random.Generator) -> dict[str, Any]:
        """After the task (``env``, the task the part is written for) placed plant and target
        at a reset."""

    def advance(self, env: Any, rng: np.random.Generator) -> dict[str, Any]:
        """After the plant moved, before the sensor measures."""


def project(space: gym.Space, value: Any) -> Any:
    """``value`` clipped into ``space`` (a ``Box`` or a ``Dict`` of them), in its dtype.

    Values already inside are returned unchanged (bit for bit), so the projection only acts
    where a measurement left the declared bounds.
    """
    if isinstance(space, gym.spaces.Dict):
        return {key: project(space[key], part) for key, part in value.items()}
    if not isinstance(space, gym.spaces.Box):
        raise TypeError(f"project needs a Box or a Dict of Boxes, got {space}")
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
        render_size: ``(width, height)`` of rendered scene frames (whole pixels in [1, 4096]).
        frame_ok: whether a frame's ``seen`` mask counts as a detection (default: all seen).
        context: ``None`` (the kwargs give the plant), a dict of feature values (a fixed
            plant) or one of :data:`~vsenvs.contexts.DISTRIBUTIONS` (drawn at every reset).
        context_visible: append the normalised context to the observation (a ``Box`` gets
            it concatenated, a ``Dict`` a ``"context"`` key).
        obs_type: one of :data:`OBS_TYPES` (module docstring, "Pixels").
        pixel_size: ``(width, height)`` of the ``"pixels"`` images.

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
        context: Mapping[str, float] | str | None = None,
        context_visible: bool = False,
        obs_type: str = "state",
        pixel_size: tuple[int, int] = PIXEL_SIZE,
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
        self.render_mode = render_mode
        self.render_size = _frame_size("render_size", render_size)
        self.obs_type = validate.choice("obs_type", obs_type, OBS_TYPES)
        self.pixel_size = _frame_size("pixel_size", pixel_size)
        if self.obs_type != "state" and self.camera_sensor is None:
            raise ValueError(f"obs_type={obs_type!r}: {type(self).__name__} has no camera")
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
        if self.obs_type != "state":
            sensor = self._imaged(sensor)
        self.channel = MeasurementChannel(sensor, self.realism, frame_ok)
        self._setup_context(context, context_visible)

    def _setup_context(self, context: Any, visible: Any) -> None:
        """Validate ``context`` and ``context_visible`` once (the template's docstring)."""
        visible = validate.boolean("context_visible", visible)
        #: The task's uncertainty set (:meth:`_context_space`).
        self.context_space = self._context_space()
        if visible and not self.context_observable:
            raise ValueError(
                f"{type(self).__name__} does not take context_visible=True (its docstring "
                "says why); observe the context through a wrapper of info['context']"
            )
        if visible and not self.context_space.features:
            raise ValueError(f"context_visible=True: {type(self).__name__} has no context features")
        if visible and self.obs_type == "pixels":
            raise ValueError(
                "context_visible=True needs obs_type 'state' or 'state_pixels' (a 'pixels' "
                "observation is the image alone)"
            )
        if isinstance(context, str):
            validate.choice("context", context, DISTRIBUTIONS)
        elif context is not None:
            context = self.context_space.check(context)  # TypeError / ValueError naming it
        self._context_spec = context
        self.context_visible = visible

    #: The episode's named random streams (:mod:`vsenvs.streams`), spawned at each reset.
    streams: Streams | None = None

    @property
    def spawned(self) -> Streams:
        """:attr:`streams`, for what runs after a reset spawned them (the hooks, a batch)."""
        if self.streams is None:
            raise RuntimeError(f"{type(self).__name__}: no random streams before reset()")
        return self.streams

    #: What moves the target (None: nothing does); a task variant sets it after ``__init__``.
    disturbance: Disturbance | None = None
    #: Whether the last observation met the task's tolerance (``info["is_success"]``).
    succeeded: bool = False
    #: The episode's context as the simulation uses it (``info["context"]``), set at reset.
    context: dict[str, float] | None = None
    #: Whether ``context_visible=True`` is allowed (a goal variant refuses it).
    context_observable: ClassVar[bool] = True
    context_visible: bool = False
    obs_type: str = "state"
    pixel_size: tuple[int, int] = PIXEL_SIZE
    _observation_space: gym.Space  # set by the task's __init__

    @property
    def observation_space(self) -> gym.Space:
        """The task's observation space, extended by the context when ``context_visible``,
        then made the image (or a Dict of both) by ``obs_type``."""
        return self._observation_space

    @observation_space.setter
    def observation_space(self, space: gym.Space) -> None:
        self._observation_space = self._pixel_space(self._context_space_of(space))

    def _context_space_of(self, space: gym.Space) -> gym.Space:
        """``space`` with the normalised context appended (``context_visible``)."""
        if not self.context_visible:
            return space
        k = len(self.context_space.features)
        context = gym.spaces.Box(-1.0, 1.0, (k,), np.float32)
        if isinstance(space, gym.spaces.Dict):
            if "context" in space.spaces:
                raise RuntimeError(f"{type(self).__name__}'s observation has a 'context' key")
            return gym.spaces.Dict({**space.spaces, "context": context})
        if isinstance(space, gym.spaces.Box) and space.shape == (space.shape[0],):
            low = np.concatenate([space.low, context.low]).astype(space.dtype)
            high = np.concatenate([space.high, context.high]).astype(space.dtype)
            return gym.spaces.Box(low, high, dtype=space.dtype)
        raise RuntimeError(f"context_visible needs a 1-D Box or a Dict, got {space}")

    def _pixel_space(self, space: gym.Space) -> gym.Space:
        """The observation space of ``obs_type`` over the state space ``space``."""
        if self.obs_type == "state":
            return space
        width, height = self.pixel_size
        pixels = gym.spaces.Box(0, 255, (height, width, 3), np.uint8)
        if self.obs_type == PIXELS:
            return pixels
        entries = dict(space.spaces) if isinstance(space, gym.spaces.Dict) else {"state": space}
        if PIXELS in entries:
            raise RuntimeError(f"{type(self).__name__}'s observation has a 'pixels' key")
        return gym.spaces.Dict({**entries, PIXELS: pixels})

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

    def _context_space(self) -> ContextSpace:
        """The task's context features, defaults from its kwargs (called once, in the
        template's ``__init__``: a task sets what it reads before calling it). None here."""
        return ContextSpace(())

    def _apply_context(self, context: dict[str, float]) -> None:
        """Make the plant and sensor use ``context`` (every feature of the space), at a
        reset after the streams are spawned and before ``_start_episode``."""
        del context

    def _context_in_use(self) -> dict[str, float]:
        """The features' values the simulation uses, read back from plant and sensor after
        ``_start_episode`` (so a kwarg's value or draw when ``context=None``)."""
        return {}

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
        spec = self._context_spec
        if spec is not None:
            drawn = spec if isinstance(spec, dict) else None
            if drawn is None:
                drawn = self.context_space.sample(spec, self.streams.context)
            self._apply_context(dict(drawn))
        info: dict[str, Any] = {"action_clipped": False}
        merge_info(info, self._start_episode(options), "task's start")
        if self.disturbance is not None:
            merge_info(info, self.disturbance.start(self, self.streams.disturbance), "disturbance")
        self.context = {name: float(v) for name, v in self._context_in_use().items()}
        if tuple(self.context) != self.context_space.names:
            raise RuntimeError(
                f"{type(self).__name__} reads back context features {tuple(self.context)}, "
                f"its space has {self.context_space.names}"
            )
        #: The normalised context ``context_visible`` appends to the observation.
        self.context_observation = self.context_space.normalise(self.context)
        info["context"] = dict(self.context)
        initial = self._initial_measurement()
        streams = self.streams
        return self._frame(
            lambda: self.channel.reset(initial, streams.noise, streams.dropout), info
        )[:2]

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.streams is None:
            raise RuntimeError(f"{type(self).__name__}.step() before the first reset()")
        normalised, clipped = self.validate_action(action)
        info = {"action_clipped": clipped, "context": dict(self.context or {})}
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
        (:func:`checked_actions`)."""
        clipped, was = checked_actions(action, self.action_space.shape)
        return clipped, bool(was)

    @property
    def camera_sensor(self) -> CameraSensor | None:
        """The task's camera sensor (its renders and detections are what ``python -m
        benchmarks speed`` times against a bare render); None where the task has none."""
        return None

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
    def _imaged(
        self, sensor: Callable[[np.random.Generator], Measurement]
    ) -> Callable[[np.random.Generator], Measurement]:
        """``sensor`` whose measurements carry the sensor camera's image at ``pixel_size``,
        rendered at the same instant (the channel then delays and holds both alike)."""
        camera, (width, height) = self.camera_sensor, self.pixel_size
        if camera is None:
            raise ValueError(f"obs_type={self.obs_type!r}: {type(self).__name__} has no camera")

        def measure(rng: np.random.Generator) -> Measurement:
            measurement = sensor(rng)
            image = self.sim.render(camera.name, width, height)
            return dataclasses.replace(measurement, image=image)

        return measure

    def _with_pixels(self, observation: Any, reading: Reading) -> Any:
        """The observation of ``obs_type``: the held image (black before the first one)
        alone, or beside the state."""
        if self.obs_type == "state":
            return observation
        image = reading.image
        if image is None:
            width, height = self.pixel_size
            image = np.zeros((height, width, 3), np.uint8)
        if self.obs_type == PIXELS:
            return image
        entries = observation if isinstance(observation, dict) else {"state": observation}
        return {**entries, PIXELS: image}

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

    def _with_context(self, observation: Any) -> Any:
        """The task's observation with the normalised context appended (``context_visible``)."""
        if not self.context_visible:
            return observation
        return with_context(observation, self.context_observation)

    _REQUIRED_INFO = ("is_success", "error_true", "error_measured", "saturated")

    def _finish(self, info: dict[str, Any], reading: Reading) -> tuple[Any, dict, Reading]:
        observation, observed = self._observe(reading)
        observation = self._with_pixels(self._with_context(observation), reading)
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


def with_context(observation: Any, context: np.ndarray) -> Any:
    """``observation`` with the normalised ``context`` appended: a Dict's ``"context"`` entry,
    or after a Box's entries (the last axis: one observation, or a batch of them)."""
    if isinstance(observation, dict):
        return {**observation, "context": context}
    return np.concatenate([observation, context], axis=-1)


def checked_actions(action: Any, shape: tuple[int, ...] | None) -> tuple[np.ndarray, np.ndarray]:
    """``(action clipped to [-1, 1], whether it was clipped)`` for an action of ``shape`` (or a
    batch ``(N, d)``: one flag per row); ValueError if malformed (booleans, complex numbers and
    strings are not actions, not even ``"0.5"``; NaN or inf)."""
    try:
        raw = np.asarray(action)
        a = raw.astype(float) if raw.dtype.kind in "iuf" else None
    except (TypeError, ValueError):
        a = None
    if a is None:
        raise ValueError(f"action must be a real numeric array, got {action!r}")
    if a.shape != shape:
        raise ValueError(f"action has shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action contains NaN or inf: {a}")
    clipped = np.minimum(np.maximum(a, -1.0), 1.0)
    return clipped, (clipped != a).any(-1)


def _frame_size(name: str, value: Any) -> tuple[int, int]:
    """A ``(width, height)`` kwarg of rendered frames: two whole numbers of pixels in its
    :data:`KWARG_BOUNDS`."""
    size = KWARG_BOUNDS[name].vector(name, value, (2,))
    if np.any(size != np.round(size)):
        raise ValueError(f"{name} must be two whole numbers of pixels, got {value}")
    return int(size[0]), int(size[1])
