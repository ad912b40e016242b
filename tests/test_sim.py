"""The MuJoCo facade: assets, composition, frame conversion against rendered images, pickling."""

import ast
import os
import pickle
import subprocess
import sys
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from controllers.geometry import inverse, pose, rot_xyz
from vsenvs import sim as S
from vsenvs.camera import transform_points


def _light(spec: mujoco.MjSpec) -> None:
    spec.worldbody.add_light(
        pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )


def _camera_scene(T_mount_cv: np.ndarray, markers: np.ndarray) -> S.Simulation:
    """A camera mounted at ``T_mount_cv`` on a world site, red spheres (r = 1 cm) at ``markers``."""
    spec = mujoco.MjSpec()
    _light(spec)
    spec.add_material(name="glow", rgba=[1, 0, 0, 1], emission=1.0)
    spec.worldbody.add_site(name="mount", pos=[0.1, -0.2, 0.3], quat=[0.9, 0.1, 0.3, -0.2])
    S.add_camera_body(spec, "mount", "eye", T_mount_cv, fovy_deg=50.0)
    for i, p in enumerate(markers):
        spec.worldbody.add_geom(
            name=f"marker{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.01, 0, 0],
            pos=list(p),
            material="glow",
        )
    return S.Simulation(spec)


def test_asset_path_finds_the_arm_models_and_rejects_unknown_names():
    assert S.asset_path("ur10e.xml").is_file()
    assert S.asset_path("iiwa7.xml").is_file()
    with pytest.raises(ValueError, match="no asset"):
        S.asset_path("nothing.xml")


def test_camera_body_is_mounted_at_the_requested_opencv_pose():
    T_mount_cv = pose(rot_xyz([0.3, -0.2, 0.5]), [0.02, 0.05, -0.03])
    sim = _camera_scene(T_mount_cv, np.zeros((0, 3)))
    expected = sim.site_pose("mount") @ T_mount_cv
    np.testing.assert_allclose(sim.camera_pose("eye"), expected, atol=1e-12)
    np.testing.assert_allclose(sim.site_pose("eye"), expected, atol=1e-12)
    # The MJCF camera looks along -z: its frame is the OpenCV one with y and z flipped.
    np.testing.assert_allclose(
        sim.camera_pose("eye", "mj")[:3, :3], expected[:3, :3] @ np.diag([1, -1, -1]), atol=1e-12
    )
    new = pose(rot_xyz([0.0, 0.1, 0.0]), [0.0, 0.0, 0.1])
    sim.set_body_offset("eye", sim.body_offset("eye") @ inverse(T_mount_cv) @ new)
    sim.forward()
    np.testing.assert_allclose(sim.camera_pose("eye"), sim.site_pose("mount") @ new, atol=1e-12)


@pytest.mark.parametrize("width, height", [(320, 240), (257, 193)])
def test_rendered_markers_land_at_their_projected_pixels(width, height):
    """The frame conversion and intrinsics agree with MuJoCo's renderer to within 1 px."""
    T_mount_cv = pose(rot_xyz([0.2, -0.3, 0.1]), [0.0, 0.0, 0.05])
    probe = _camera_scene(T_mount_cv, np.zeros((0, 3)))
    T_world_cv = probe.camera_pose("eye")
    camera = probe.camera_model("eye", width, height)
    # Markers 0.6 m in front of the camera, spread over the image (off-centre in u and v).
    offsets = np.array([[-0.15, -0.1, 0.6], [0.18, 0.08, 0.6], [0.0, 0.0, 0.6], [0.1, -0.12, 0.6]])
    for offset in offsets:
        world = transform_points(T_world_cv, offset)
        sim = _camera_scene(T_mount_cv, world)
        rgb = sim.render("eye", width, height)
        red = (rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)
        rows, cols = np.nonzero(red)
        assert len(rows) > 10
        pixel, depth, in_front = camera.project(offset)
        assert in_front[0]
        np.testing.assert_allclose([cols.mean(), rows.mean()], pixel[0], atol=1.0)
        depth_image = sim.render("eye", width, height, depth=True)
        centre = depth_image[int(round(pixel[0, 1])), int(round(pixel[0, 0]))]
        assert abs(centre - (depth[0] - 0.01)) < 2e-3  # the sphere's near surface
        sim.close()


def test_textured_panel_shows_the_image_unmirrored_on_its_minus_z_face(tmp_path):
    image = np.full((200, 300, 3), 255, np.uint8)
    image[:100, :150] = (255, 0, 0)
    image[:100, 150:] = (0, 255, 0)
    image[100:, :150] = (0, 0, 255)
    path = tmp_path / "quadrants.png"
    cv2.imwrite(str(path), image[:, :, ::-1])
    spec = mujoco.MjSpec()
    spec.worldbody.add_light(
        pos=[0, 0, -3], dir=[0, 0, 1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )
    S.add_textured_panel(spec, "panel", path, width=0.3, height=0.2)
    spec.worldbody.add_site(name="mount")
    S.add_camera_body(spec, "mount", "eye", pose(np.eye(3), [0.0, 0.0, -1.0]), 30.0)
    sim = S.Simulation(spec)
    T_world_panel = pose(rot_xyz([0.0, 0.0, 0.0]), [0.0, 0.0, 0.0])
    sim.set_mocap_pose("panel", T_world_panel)
    sim.forward()
    rgb = sim.render("eye", 320, 240)
    camera = sim.camera_model("eye", 320, 240)
    T_cv_world = inverse(sim.camera_pose("eye"))
    quadrants = {(-0.075, -0.05): (255, 0, 0), (0.075, -0.05): (0, 255, 0)}
    quadrants |= {(-0.075, 0.05): (0, 0, 255), (0.075, 0.05): (255, 255, 255)}
    for (x, y), colour in quadrants.items():
        pixel = camera.project(transform_points(T_cv_world, [x, y, 0.0]))[0][0]
        u, v = np.round(pixel).astype(int)
        np.testing.assert_allclose(rgb[v, u], colour, atol=40)
    with pytest.raises(ValueError, match="not a mocap"):
        sim.set_mocap_pose("eye", np.eye(4))


def test_simulation_pickles_renders_again_and_closes_twice():
    sim = _camera_scene(np.eye(4), np.array([[0.1, -0.2, 0.9]]))
    first = sim.render("eye", 64, 48)
    clone = pickle.loads(pickle.dumps(sim))
    np.testing.assert_array_equal(clone.render("eye", 64, 48), first)
    sim.close()
    sim.close()
    clone.close()
    with pytest.raises(ValueError, match="no camera named"):
        sim.render("nope", 64, 48)


def test_renderers_get_a_buffer_of_their_own_size_with_the_pixels_of_the_models():
    """A renderer's offscreen buffer is its image size (faster), whatever the model asks for,
    and the frame is the one a plain ``mujoco.Renderer`` makes in the model's buffer."""
    sim = _camera_scene(np.eye(4), np.array([[0.1, -0.2, 0.9], [0.15, -0.25, 0.8]]))
    sim.model.vis.global_.offwidth, sim.model.vis.global_.offheight = 400, 300
    sim.forward()
    small = sim.render("eye", 64, 48)
    large = sim.render("eye", 640, 480)  # beyond the model's 400x300 buffer
    assert (sim.model.vis.global_.offwidth, sim.model.vis.global_.offheight) == (400, 300)
    assert sim._renderers[(64, 48)]._mjr_context.offWidth == 64
    assert sim._renderers[(640, 480)]._mjr_context.offHeight == 480
    reference = mujoco.Renderer(sim.model, height=48, width=64)  # in the 400x300 buffer
    for flag in S._SENSOR_FLAGS_OFF:
        reference.scene.flags[flag] = False
    reference.update_scene(sim.data, camera="eye")
    np.testing.assert_array_equal(small, reference.render())
    assert large.shape == (480, 640, 3) and (large[..., 0] > 150).any()
    reference.close()
    sim.close()


FORKED_AFTER_RENDERING = """
import multiprocessing, mujoco
from vsenvs import sim as S

spec = mujoco.MjSpec()
spec.worldbody.add_camera(name="eye", pos=[0, 0, 1])
sim = S.Simulation(spec)
assert sim.render("eye", 32, 24).shape == (24, 32, 3)
assert multiprocessing.get_start_method(allow_none=True) is None  # rendering chose none


def child(queue):
    inherited = len(sim._renderers)
    sim.close()  # must not touch the parent's GL context
    try:
        sim.render("eye", 32, 24)
        queue.put((inherited, len(sim._renderers), "rendered"))
    except RuntimeError as error:
        queue.put((inherited, len(sim._renderers), str(error)))


fork = multiprocessing.get_context("fork")
queue = fork.Queue()
process = fork.Process(target=child, args=(queue,))
process.start()
print(queue.get(timeout=60))
process.join()
print(sim.render("eye", 32, 24).shape)  # the parent's renderer still works
"""


def test_a_child_forked_after_rendering_drops_inherited_renderers_and_refuses_to_render():
    """Rendering there blocked forever (Mesa's threads do not survive fork): now a clear error."""
    done = subprocess.run(
        [sys.executable, "-c", FORKED_AFTER_RENDERING], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    inherited, after_close, message = ast.literal_eval(done.stdout.splitlines()[0])
    assert (inherited, after_close) == (1, 0)
    assert "forked after its parent rendered" in message and "forkserver" in message
    assert done.stdout.splitlines()[1] == "(24, 32, 3)"


RENDER = """
import multiprocessing, gymnasium as gym, vsenvs

env = gym.make("vsenvs/CableRobot-v1", render_mode="rgb_array")
env.reset(seed=0)
assert env.render().ndim == 3
assert multiprocessing.get_start_method(allow_none=True) is None  # rendering chose none
env.close()
"""
# A script without a main guard: async workers that do not render start as usual (fork).
UNGUARDED = (
    RENDER
    + """
vec = gym.make_vec("vsenvs/CableRobot-v1", 2, vectorization_mode="async")
print(vec.reset(seed=0)[0].shape)
vec.close()
"""
)
# Workers that render after their parent did start from a forkserver, which (like spawn)
# imports the main module: the script renders only under its main guard.
GUARDED = "if __name__ == '__main__':\n" + "\n".join(f"    {line}" for line in RENDER.split("\n"))
GUARDED += """
    vec = gym.make_vec(
        "vsenvs/CableRobot-v1", 2, vectorization_mode="async",
        vector_kwargs={"context": "forkserver"}, render_mode="rgb_array",
    )
    vec.reset(seed=0)
    print([frame.ndim for frame in vec.call("render")])
    vec.close()
"""


@pytest.mark.parametrize(("script", "printed"), [(UNGUARDED, "(2, "), (GUARDED, "[3, 3]")])
def test_rendering_leaves_the_start_method_and_async_vector_envs_work_after_it(
    script, printed, tmp_path
):
    """A render once switched the process to forkserver: an unguarded script then re-ran itself
    in every worker and failed in its bootstrapping phase."""
    path = tmp_path / "user_script.py"
    path.write_text(script)
    root = str(Path(__file__).resolve().parent.parent)  # this checkout's vsenvs
    done = subprocess.run(
        [sys.executable, str(path)],
        capture_output=True,
        text=True,
        timeout=180,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith(printed)
