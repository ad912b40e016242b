"""Test helper: render an RGB-D frame of a tiny MJCF scene, as the sensor tests need.

Only tests use this (the library renders through ``vsenvs.sim``). The scene has one camera
named ``"eye"``; it is rendered with shadows, reflections and skybox off, as sensor images are.
"""

from __future__ import annotations

import mujoco
import numpy as np

from vsenvs.camera import CameraModel, mj_to_cv


def scene_xml(bodies: str, eye_pos: str, eye_xyaxes: str, fovy_deg: float) -> str:
    """An MJCF scene with a light, the camera ``"eye"`` and the given ``<worldbody>`` content."""
    return f"""
<mujoco>
  <visual><global offwidth="1280" offheight="1024"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <camera name="eye" pos="{eye_pos}" xyaxes="{eye_xyaxes}" fovy="{fovy_deg}"/>
    {bodies}
  </worldbody>
</mujoco>
"""


def render_rgbd(
    xml: str, width: int, height: int, assets: dict[str, bytes] | None = None
) -> tuple[np.ndarray, np.ndarray, CameraModel, np.ndarray]:
    """``(rgb (H, W, 3) uint8, depth (H, W) m, camera, T_world_cv 4x4)`` of camera ``"eye"``.

    ``assets`` maps file names used in the XML (textures) to their bytes.
    """
    model = mujoco.MjModel.from_xml_string(xml, assets or {})
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = model.camera("eye")
    T_world_mj = np.eye(4)
    T_world_mj[:3, :3] = data.cam_xmat[cam.id].reshape(3, 3)
    T_world_mj[:3, 3] = data.cam_xpos[cam.id]
    camera = CameraModel.from_fovy(width, height, float(cam.fovy[0]))
    with mujoco.Renderer(model, height, width) as renderer:
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            renderer.scene.flags[flag] = False
        renderer.update_scene(data, camera="eye")
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        renderer.update_scene(data, camera="eye")
        depth = renderer.render().astype(float)
    return rgb, depth, camera, mj_to_cv(T_world_mj)
