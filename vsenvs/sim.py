"""The one facade over MuJoCo: scene composition, stepping, named accessors, rendering.

Every environment builds its model here (from the MJCF files in ``assets/``, composed with
:class:`mujoco.MjSpec`), and only this module and the robot classes built on it touch
``MjModel``/``MjData``. Poses are 4x4 homogeneous transforms ``T^world_x`` (docs/conventions.md §0),
lengths in metres, angles in radians.

Cameras: an MJCF camera looks along its -z axis with y up (the "mj" frame); perception uses
the OpenCV frame ("cv": z forward, y down), ``R_cv = R_mj @ MJ_TO_CV`` (see
:mod:`vsenvs.camera`). :func:`add_camera_body` places a camera by its *OpenCV* pose, so
a hand-eye transform ``H = T^f_c`` (000 §2.2) is used as is.

Rendering: :meth:`Simulation.render` creates one ``mujoco.Renderer`` per image size on first
use, with an offscreen buffer of that size (not the model's ``offwidth x offheight``), and
reuses it; shadows, reflections and the skybox are off (sensor images need no
photorealism and render faster). A :class:`Simulation` pickles: renderers are dropped and
recreated on demand.

GL contexts belong to the process that made them. Renderers are recorded with their process
id: in a forked child the inherited ones are dropped without touching their context. A
process forked after its parent made a GL context cannot make one of its own (Mesa's
software rasteriser and GPU drivers keep threads and state that do not survive ``fork``; it
blocks forever), so :meth:`Simulation.render` refuses there with a ``RuntimeError``. Rendering
changes no global state (not :mod:`multiprocessing`'s start method): workers that render after
their parent did start with ``"forkserver"`` or ``"spawn"``, e.g. Gymnasium's
``AsyncVectorEnv(..., context="forkserver")`` (docs/architecture.md).

``render_mode="human"``: :meth:`Simulation.show` opens MuJoCo's passive viewer
(``mujoco.viewer.launch_passive``), which needs a display (:func:`has_display`).
"""

from __future__ import annotations

import contextlib
import importlib.resources
import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from controllers.geometry import pose
from vsenvs.camera import CameraModel, mj_to_cv
from vsenvs.profiling import part

__all__ = [
    "Simulation",
    "add_camera_body",
    "add_light",
    "add_mocap_body",
    "add_point_markers",
    "add_scene_camera",
    "add_table",
    "add_textured_panel",
    "asset_path",
    "has_display",
    "load_spec",
    "new_spec",
    "pose_of",
]

_REPO_ASSETS = Path(__file__).resolve().parent.parent / "assets"
_SENSOR_FLAGS_OFF = (
    mujoco.mjtRndFlag.mjRND_SHADOW,
    mujoco.mjtRndFlag.mjRND_REFLECTION,
    mujoco.mjtRndFlag.mjRND_SKYBOX,
)
#: Process that made this process's first GL context (inherited by forked children).
_gl_pid: int | None = None


def has_display() -> bool:
    """Whether a window can be opened: ``DISPLAY`` (X11) or ``WAYLAND_DISPLAY`` is set."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _claim_gl() -> None:
    """Record that this process makes GL contexts; refuse where that would block forever."""
    global _gl_pid
    if _gl_pid is None:
        _gl_pid = os.getpid()
    elif _gl_pid != os.getpid():
        raise RuntimeError(
            "cannot render in a process forked after its parent rendered (the GL driver does "
            "not survive fork and would block forever); start worker processes with "
            "'forkserver' or 'spawn', e.g. multiprocessing.set_start_method('forkserver') or "
            "gym.make_vec(..., vector_kwargs={'context': 'forkserver'})"
        )


def asset_path(name: str) -> Path:
    """Path of the asset file ``name`` (e.g. ``"ur10e.xml"``).

    From a source checkout this is ``assets/`` next to the package; from an installed wheel it
    is the package ``vsenvs.assets`` (pyproject maps the top-level ``assets/`` there).
    """
    candidate = _REPO_ASSETS / name
    if not candidate.is_file():
        with contextlib.suppress(ModuleNotFoundError):  # not installed: repo only
            candidate = Path(str(importlib.resources.files("vsenvs.assets").joinpath(name)))
    if not candidate.is_file():
        raise ValueError(f"no asset named {name!r} (looked in {_REPO_ASSETS} and vsenvs.assets)")
    return candidate


def load_spec(name: str) -> mujoco.MjSpec:
    """An editable :class:`mujoco.MjSpec` of the MJCF asset ``name``."""
    return mujoco.MjSpec.from_file(str(asset_path(name)))


def new_spec(timestep: float | None = None, implicit: bool = False) -> mujoco.MjSpec:
    """An empty scene; ``timestep`` (s) of the physics, ``implicit``: the implicitfast integrator
    (stable with stiff, damped constraints such as cables)."""
    spec = mujoco.MjSpec()
    if timestep is not None:
        spec.option.timestep = float(timestep)
    if implicit:
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return spec


def add_mocap_body(spec: mujoco.MjSpec, name: str) -> mujoco.MjsBody:
    """A world body ``name`` moved by :meth:`Simulation.set_mocap_pose`, with a site ``name``."""
    body = spec.worldbody.add_body(name=name, mocap=True)
    body.add_site(name=name, size=[0.005] * 3, group=3)
    return body


def add_point_markers(
    spec: mujoco.MjSpec, name: str, points: np.ndarray, colors: np.ndarray, radius: float
) -> None:
    """A mocap body ``name`` carrying coloured spheres of ``radius`` (m) at ``points`` (n, 3) (m,
    body frame), ``colors`` (n, 3) RGB in [0, 1]; they collide with nothing."""
    body = spec.worldbody.add_body(name=name, mocap=True)
    for point, color in zip(np.asarray(points, float), np.asarray(colors, float), strict=True):
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[float(radius), 0, 0],
            pos=point.tolist(),
            rgba=[*color[:3], 1.0],
            contype=0,
            conaffinity=0,
        )


def add_table(
    spec: mujoco.MjSpec,
    name: str,
    top_center: ArrayLike,
    half_size: tuple[float, float, float],
    rgba: tuple[float, float, float, float] = (0.55, 0.45, 0.35, 1.0),
) -> None:
    """A static box whose top face is centred at ``top_center`` (m); ``half_size`` in m."""
    center = np.asarray(top_center, dtype=float) - np.array([0.0, 0.0, half_size[2]])
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half_size),
        pos=center.tolist(),
        rgba=list(rgba),
    )


def add_light(
    spec: mujoco.MjSpec,
    position: ArrayLike,
    direction: ArrayLike,
    directional: bool = True,
    diffuse: tuple[float, float, float] | None = None,
) -> None:
    """A light at ``position`` (m) shining along ``direction``: directional, or a spotlight;
    ``diffuse`` RGB (MuJoCo's default if None). No shadows (sensor images need none)."""
    kind = (
        mujoco.mjtLightType.mjLIGHT_DIRECTIONAL if directional else mujoco.mjtLightType.mjLIGHT_SPOT
    )
    light = spec.worldbody.add_light(
        pos=np.asarray(position, float).tolist(),
        dir=np.asarray(direction, float).tolist(),
        type=kind,
        castshadow=False,
    )
    if diffuse is not None:
        light.diffuse = list(diffuse)


def add_camera_body(
    spec: mujoco.MjSpec,
    site: str,
    name: str,
    T_site_cv: np.ndarray,
    fovy_deg: float,
) -> None:
    """Rigidly mount a camera at ``T_site_cv`` (OpenCV frame pose in the frame of ``site``).

    Adds a body ``name`` to the site's parent body, holding a camera and a site both named
    ``name``: the body and the site are the OpenCV camera frame, the MJCF camera element is
    rotated by ``MJ_TO_CV`` inside it. The mounting can be changed after compilation with
    :meth:`Simulation.set_body_offset` (e.g. a new hand-eye transform per episode).
    """
    parent_site = spec.site(site)
    if parent_site is None:
        raise ValueError(f"the model has no site named {site!r}")
    parent = parent_site.parent
    T_parent_cv = pose_of(parent_site.pos, parent_site.quat) @ np.asarray(T_site_cv, float)
    pos, quat = _pos_quat(T_parent_cv)
    body = parent.add_body(name=name, pos=pos, quat=quat)
    body.add_site(name=name, size=[0.005] * 3, rgba=[0, 1, 0, 1], group=3)
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.02, 0.02, 0.015],
        pos=[0.0, 0.0, -0.016],
        rgba=[0.1, 0.1, 0.1, 1.0],
        contype=0,
        conaffinity=0,
        group=1,
    )
    body.add_camera(name=name, quat=[0.0, 1.0, 0.0, 0.0], fovy=float(fovy_deg))


def add_scene_camera(
    spec: mujoco.MjSpec,
    name: str,
    position: ArrayLike,
    target: ArrayLike,
    fovy_deg: float = 45.0,
) -> None:
    """A fixed world camera at ``position`` (m) looking at ``target`` (m), world z up in view."""
    position, target = np.asarray(position, float), np.asarray(target, float)
    forward = target - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("the scene camera must not look straight up or down")
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    spec.worldbody.add_camera(
        name=name, pos=position.tolist(), xyaxes=[*right, *up], fovy=float(fovy_deg)
    )


def add_textured_panel(
    spec: mujoco.MjSpec,
    name: str,
    texture_file: Path,
    width: float,
    height: float,
    thickness: float = 0.004,
    mocap: bool = True,
) -> None:
    """A flat panel body ``name`` showing the image ``texture_file`` exactly once on one face.

    Panel frame: the image lies in the plane z = 0, centred on the origin, image columns
    along +x and image rows (top to bottom) along +y; it faces -z (a viewer on the -z side
    sees the image unmirrored) and the panel extends ``thickness`` (m) towards +z. Image
    pixel ``(col, row)`` of a ``W x H`` image covers the point
    ``x = ((col + 0.5)/W - 0.5) width``, ``y = ((row + 0.5)/H - 0.5) height`` (m).
    A ``mocap`` panel is moved with :meth:`Simulation.set_mocap_pose`.
    """
    texture = spec.add_texture(
        name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, file=str(texture_file)
    )
    material = spec.add_material(name=name)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture.name
    hx, hy = width / 2.0, height / 2.0
    corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
    vertices = [(x, y, z) for z in (0.0, thickness) for x, y in corners]
    # texcoord v = 0 is the top row of the image file.
    uv = [((x + hx) / width, (y + hy) / height) for x, y in corners] * 2
    # Outward faces (counter-clockwise seen from outside): front z = 0 faces -z.
    faces = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7)]
    faces += [(i, (i + 1) % 4, 4 + (i + 1) % 4) for i in range(4)]
    faces += [(i, 4 + (i + 1) % 4, 4 + i) for i in range(4)]
    spec.add_mesh(
        name=name,
        uservert=np.ravel(vertices).tolist(),
        usertexcoord=np.ravel(uv).tolist(),
        userface=np.ravel(faces).tolist(),
        userfacetexcoord=np.ravel(faces).tolist(),
    )
    body = spec.worldbody.add_body(name=name, mocap=mocap)
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        material=name,
        contype=0,
        conaffinity=0,
        density=500.0,
    )


class Simulation:
    """A compiled model, its data, named accessors and lazily created renderers.

    Args:
        spec: the composed scene; it is compiled once here (the spec is not kept).
    """

    def __init__(self, spec: mujoco.MjSpec) -> None:
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._renderer_pid = os.getpid()
        self._viewer: Any = None
        mujoco.mj_forward(self.model, self.data)

    # -- time ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics time step of :meth:`step` (s)."""
        return float(self.model.opt.timestep)

    def step(self, n: int = 1) -> None:
        """Advance the dynamics by ``n`` (an int) physics steps (``mj_step``; nothing around
        it: plants call it once per physics tick)."""
        mujoco.mj_step(self.model, self.data, n)

    def forward(self) -> None:
        """Recompute every derived quantity of the current state (``mj_forward``), time fixed."""
        mujoco.mj_forward(self.model, self.data)

    @part("physics")
    def kinematics(self, dt: float = 0.0) -> None:
        """Positions only (``mj_kinematics``, ``mj_comPos``, ``mj_camlight``: poses, Jacobians).

        This is the update of a kinematically driven model (qpos integrated by a servo); the
        clock advances by ``dt`` (s).
        """
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self.data.time += dt

    # -- named accessors ---------------------------------------------------------------------
    def body_pose(self, name: str) -> np.ndarray:
        """``T^world_body`` of body ``name``."""
        i = self.name_id(mujoco.mjtObj.mjOBJ_BODY, name)
        return _pose_from(self.data.xmat[i], self.data.xpos[i])

    def site_pose(self, name: str) -> np.ndarray:
        """``T^world_site`` of site ``name``."""
        return self.site_pose_at(self.name_id(mujoco.mjtObj.mjOBJ_SITE, name))

    def site_pose_at(self, i: int) -> np.ndarray:
        """``T^world_site`` of the site of index ``i`` (:meth:`name_id`): a servo's hot path."""
        return _pose_from(self.data.site_xmat[i], self.data.site_xpos[i])

    def camera_pose(self, name: str, convention: str = "cv") -> np.ndarray:
        """``T^world_camera`` of camera ``name``, OpenCV (``"cv"``) or MJCF (``"mj"``) frame."""
        if convention not in ("cv", "mj"):
            raise ValueError(f"convention must be 'cv' or 'mj', got {convention!r}")
        i = self.name_id(mujoco.mjtObj.mjOBJ_CAMERA, name)
        T_mj = _pose_from(self.data.cam_xmat[i], self.data.cam_xpos[i])
        return mj_to_cv(T_mj) if convention == "cv" else T_mj

    def camera_model(self, name: str, width: int, height: int) -> CameraModel:
        """Intrinsics of camera ``name`` rendered at ``width x height`` pixels (from its fovy)."""
        i = self.name_id(mujoco.mjtObj.mjOBJ_CAMERA, name)
        return CameraModel.from_fovy(width, height, float(self.model.cam_fovy[i]))

    def set_mocap_pose(self, body: str, T_world_body: np.ndarray) -> None:
        """Place the mocap body ``body`` at ``T_world_body`` (call :meth:`forward` after)."""
        i = self.name_id(mujoco.mjtObj.mjOBJ_BODY, body)
        mocap = int(self.model.body_mocapid[i])
        if mocap < 0:
            raise ValueError(f"body {body!r} is not a mocap body")
        pos, quat = _pos_quat(_rigid(T_world_body, "T_world_body"))
        self.data.mocap_pos[mocap] = pos
        self.data.mocap_quat[mocap] = quat

    def set_body_offset(self, body: str, T_parent_body: np.ndarray) -> None:
        """Change where the fixed body ``body`` sits in its parent (a model edit, e.g. a mount)."""
        i = self.name_id(mujoco.mjtObj.mjOBJ_BODY, body)
        if self.model.body_jntnum[i] != 0 or self.model.body_mocapid[i] >= 0:
            raise ValueError(f"body {body!r} moves on its own (joints or mocap); not a fixed mount")
        pos, quat = _pos_quat(_rigid(T_parent_body, "T_parent_body"))
        self.model.body_pos[i] = pos
        self.model.body_quat[i] = quat

    def body_offset(self, body: str) -> np.ndarray:
        """``T^parent_body`` of body ``body`` in the model."""
        i = self.name_id(mujoco.mjtObj.mjOBJ_BODY, body)
        return pose_of(self.model.body_pos[i], self.model.body_quat[i])

    # -- rendering -------------------------------------------------------------------------
    @part("rendering")
    def render(self, camera: str, width: int, height: int, depth: bool = False) -> np.ndarray:
        """Image of camera ``camera``: ``(H, W, 3)`` uint8 RGB, or ``(H, W)`` metric depth (m).

        Row 0 is the top of the image (OpenCV layout). Depth is along the optical axis.
        """
        self.name_id(mujoco.mjtObj.mjOBJ_CAMERA, camera)
        renderer = self._renderer(int(width), int(height))
        if depth:
            renderer.enable_depth_rendering()
        else:
            renderer.disable_depth_rendering()
        renderer.update_scene(self.data, camera=camera)
        return renderer.render()

    def render_rgbd(self, camera: str, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """``(rgb (H, W, 3) uint8, depth (H, W) m)`` of camera ``camera``, same instant."""
        return self.render(camera, width, height), self.render(camera, width, height, depth=True)

    def show(self) -> None:
        """Open MuJoCo's passive viewer on first call, then draw the current state in it."""
        if self._viewer is None:
            if not has_display():
                raise RuntimeError("no display (DISPLAY or WAYLAND_DISPLAY) for a viewer window")
            import mujoco.viewer  # imports GLFW: only where a window is wanted

            self._viewer = mujoco.viewer.launch_passive(self.model, self.data)
        self._viewer.sync()

    def close(self) -> None:
        """Free the renderers and the viewer (idempotent; rendering again recreates them)."""
        for renderer in self._own_renderers().values():
            renderer.close()
        self._renderers.clear()
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderers"], state["_viewer"] = {}, None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._renderer_pid, self._viewer = os.getpid(), None

    def name_id(self, kind: mujoco.mjtObj, name: str) -> int:
        """Index of the model element ``name`` of type ``kind``; ValueError if there is none."""
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ValueError(f"the model has no {kind.name[6:].lower()} named {name!r}")
        return i

    # -- helpers ---------------------------------------------------------------------------
    def _own_renderers(self) -> dict[tuple[int, int], mujoco.Renderer]:
        """The renderers of this process; after a fork the inherited ones are dropped unclosed
        (closing would act on the parent's GL context)."""
        if self._renderer_pid != os.getpid():
            self._renderers, self._renderer_pid = {}, os.getpid()
        return self._renderers

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        """The renderer of this image size, made on first use with an offscreen buffer of
        exactly that size. MuJoCo sizes the buffer from the model's ``offwidth x offheight``
        when the context is made; a larger one gives the same pixels, slower (a 640x480 frame
        takes about 1.3x as long in a 1280x1024 buffer with Mesa's llvmpipe)."""
        renderer = self._own_renderers().get((width, height))
        if renderer is None:
            _claim_gl()
            visual = self.model.vis.global_
            model_size = int(visual.offwidth), int(visual.offheight)
            visual.offwidth, visual.offheight = width, height
            try:
                _prepare_gl()
                renderer = mujoco.Renderer(self.model, height=height, width=width)
            finally:
                visual.offwidth, visual.offheight = model_size
            for flag in _SENSOR_FLAGS_OFF:
                renderer.scene.flags[flag] = False
            self._renderers[(width, height)] = renderer
        return renderer


def _pose_from(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    return pose(xmat.reshape(3, 3), xpos)


def pose_of(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """4x4 pose from a MuJoCo position and (w, x, y, z) quaternion (a body's or a site's in
    its parent)."""
    xmat = np.zeros(9)
    q = np.asarray(quat, dtype=float)
    mujoco.mju_quat2Mat(xmat, q / np.linalg.norm(q))
    return _pose_from(xmat, np.asarray(pos, dtype=float))


def _pos_quat(T: np.ndarray) -> tuple[list[float], list[float]]:
    """MuJoCo position and unit (w, x, y, z) quaternion of the 4x4 pose ``T``."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
    return T[:3, 3].tolist(), quat.tolist()


def _rigid(T: np.ndarray, name: str) -> np.ndarray:
    """``T`` if it is a finite 4x4 rigid transform (orthonormal, ``det R = +1``), else a
    ValueError naming it; cheap enough for a mocap body set every step."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"{name} must be a finite 4x4 transform, got shape {T.shape}")
    R = T[:3, :3]
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)  # det R by cofactors
    if np.abs(R.T @ R - _EYE3).max() > 1e-6 or det < 0:
        raise ValueError(f"{name} does not hold a rotation")
    return T


_EYE3 = np.eye(3)


def _prepare_gl() -> None:
    """Checks before a GL context is made, for two failures of headless Linux that MuJoCo
    reports without a hint (README, "Headless rendering").

    MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is imported: ``import mujoco``
    before ``import vsenvs`` with ``MUJOCO_GL`` unset leaves it on GLFW, which needs a display
    ("an OpenGL platform library has not been loaded"); that is refused here with what to do.
    Triton (installed with CUDA builds of torch) carries its own LLVM, and importing it after
    Mesa's software rasteriser has loaded Mesa's LLVM segfaults the process; imported first,
    both work, so an installed Triton is imported before the first context.
    """
    if not sys.platform.startswith("linux"):
        return
    from mujoco import gl_context

    backend = getattr(gl_context, "GLContext", None)
    if backend is not None and backend.__module__ == "mujoco.glfw" and not has_display():
        raise RuntimeError(
            "MuJoCo uses GLFW, which needs a display, and there is none: it was imported with "
            "MUJOCO_GL unset (before vsenvs, which sets MUJOCO_GL=egl). Set MUJOCO_GL=egl in "
            "the environment (e.g. MUJOCO_GL=egl python ..., or os.environ['MUJOCO_GL'] = 'egl' "
            "before the first import of mujoco), or import vsenvs before mujoco"
        )
    if "triton" not in sys.modules and importlib.util.find_spec("triton") is not None:
        with contextlib.suppress(ImportError):  # a Triton that cannot load cannot crash later
            importlib.import_module("triton")
