"""Camera model: intrinsics from fovy, frames, projection round trips, and MuJoCo's renderer."""

import numpy as np
import pytest
from render_scene import render_rgbd, scene_xml

from controllers.geometry import inverse, pose, rot_xyz
from vsenvs.camera import MJ_TO_CV, CameraModel, blob_depth, mj_to_cv, transform_points


def test_from_fovy_intrinsics():
    camera = CameraModel.from_fovy(640, 480, 60.0)
    f = 240.0 / np.tan(np.radians(30.0))
    np.testing.assert_allclose(camera.K, [[f, 0, 319.5], [0, f, 239.5], [0, 0, 1]])
    assert camera.fovy_deg == pytest.approx(60.0)


def test_project_back_project_round_trip():
    rng = np.random.default_rng(0)
    camera = CameraModel(1280, 1024, 1100.0, 1090.0, 641.2, 509.7)
    points = rng.uniform([-0.3, -0.3, 0.2], [0.3, 0.3, 2.0], size=(50, 3))
    pixels, depth, in_front = camera.project(points)
    assert in_front.all()
    np.testing.assert_allclose(depth, points[:, 2])
    np.testing.assert_allclose(camera.back_project(pixels, depth), points, atol=1e-12)
    homogeneous = (camera.K @ points.T).T
    np.testing.assert_allclose(pixels, homogeneous[:, :2] / homogeneous[:, 2:], atol=1e-9)


def test_points_behind_camera_and_image_bounds():
    camera = CameraModel.from_fovy(640, 480, 45.0)
    pixels, _, in_front = camera.project([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert in_front.tolist() == [False, False, True]
    assert np.isnan(pixels[:2]).all()
    assert camera.in_image(pixels).tolist() == [False, False, True]
    edges = np.array([[-0.5, 0.0], [-0.51, 0.0], [639.49, 479.49], [639.5, 0.0], [0.0, 479.5]])
    assert camera.in_image(edges).tolist() == [True, False, True, False, False]


def test_mj_to_cv_frames():
    R_world_mj = rot_xyz(np.array([0.3, -0.2, 1.1]))
    T_world_mj = pose(R_world_mj, np.array([0.1, 0.2, 0.3]))
    T_world_cv = mj_to_cv(T_world_mj)
    np.testing.assert_allclose(T_world_cv[:3, :3], R_world_mj @ np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_allclose(T_world_cv[:3, 3], T_world_mj[:3, 3])
    np.testing.assert_allclose(mj_to_cv(T_world_cv), T_world_mj)
    np.testing.assert_allclose(mj_to_cv(R_world_mj), T_world_cv[:3, :3])
    # MuJoCo looks along its -z: a point there has positive OpenCV depth; MuJoCo's +y is up.
    ahead_up = transform_points(T_world_mj, np.array([[0.0, 0.1, -1.0]]))
    p_cv = transform_points(inverse(T_world_cv), ahead_up)[0]
    np.testing.assert_allclose(p_cv, [0.0, -0.1, 1.0], atol=1e-12)
    assert not MJ_TO_CV.flags.writeable


def test_sphere_centres_from_front_depth():
    camera = CameraModel.from_fovy(640, 480, 50.0)
    centres = np.array([[0.1, -0.05, 0.6], [-0.2, 0.1, 1.2]])
    radius = 0.02
    pixels, _, _ = camera.project(centres)
    # The ray through each centre's pixel meets the sphere first at range |c| - radius.
    rays = centres / np.linalg.norm(centres, axis=1, keepdims=True)
    front = (np.linalg.norm(centres, axis=1) - radius) * rays[:, 2]
    np.testing.assert_allclose(camera.sphere_centres(pixels, front, radius), centres, atol=1e-12)
    flat = camera.sphere_centres(pixels, front, 0.0)
    np.testing.assert_allclose(flat, camera.back_project(pixels, front))


def test_blob_depth_reads_the_centroid_window():
    rows, cols = np.mgrid[0:48, 0:64]
    blob = (cols - 30.25) ** 2 + (rows - 20.0) ** 2 <= 36
    depth = 0.5 + 0.001 * (cols - 30)  # a tilted surface: depth at the centroid is 0.5
    depth[~blob] = 3.0
    depth[20, 29] = np.nan  # invalid samples are skipped
    centroid, value = blob_depth(depth, blob)
    np.testing.assert_allclose(centroid, [30.25, 20.0], atol=0.05)
    assert value == pytest.approx(0.5)
    assert blob_depth(depth, np.zeros_like(blob)) is None
    assert blob_depth(np.full((48, 64), np.nan), blob) is None
    cut = (cols - 2) ** 2 + (rows - 20) ** 2 <= 36  # cut by the left border
    assert blob_depth(depth, cut) is None


@pytest.mark.parametrize(
    "bad",
    [
        lambda c: c.project(np.zeros((4, 2))),
        lambda c: c.project([[0.0, np.nan, 1.0]]),
        lambda c: c.back_project(np.zeros((3, 2)), np.ones(2)),
        lambda c: c.back_project(np.zeros((1, 2)), [np.inf]),
        lambda c: c.in_image(np.zeros(3)),
        lambda c: c.check_rgbd(np.zeros((480, 640, 3)), np.zeros((480, 640))),
        lambda c: c.check_rgbd(np.zeros((480, 640, 3), np.uint8), np.zeros((640, 480))),
        lambda c: mj_to_cv(np.eye(2)),
        lambda c: c.sphere_centres(np.zeros((1, 2)), [1.0], -0.01),
        lambda c: transform_points(np.eye(3), np.zeros((1, 3))),
        lambda c: CameraModel.from_fovy(640, 480, 180.0),
        lambda c: CameraModel(640, 480, -1.0, 1.0, 0.0, 0.0),
        lambda c: CameraModel(640.5, 480, 1.0, 1.0, 0.0, 0.0),
    ],
)
def test_bad_input_raises(bad):
    with pytest.raises(ValueError):
        bad(CameraModel.from_fovy(640, 480, 45.0))


def test_rendered_depth_is_metric_along_the_optical_axis():
    # Camera 0.8 m above a large plane, looking straight down: every pixel, including the
    # corners (where the ray is ~30 % longer), must read 0.8 m if depth is along the axis.
    xml = scene_xml('<geom type="plane" size="5 5 0.1"/>', "0 0 0.8", "1 0 0 0 1 0", 60.0)
    _, depth, _, _ = render_rgbd(xml, 160, 120)
    np.testing.assert_allclose(depth, 0.8, atol=2e-4)


def test_rendered_marker_lands_at_projected_pixel():
    # A tilted camera and a small marker off the optical axis: its silhouette's centroid is the
    # projection of its centre (measured 0.04 px; 0.25 px catches a cx = W/2 bias of 0.5 px),
    # and the depth there is the front surface's z.
    centre_world = np.array([0.08, 0.55, 0.05])
    radius = 0.01
    marker = f'<geom type="sphere" size="{radius}" pos="{" ".join(map(str, centre_world))}"/>'
    xml = scene_xml(marker, "0 0 0.3", "1 0 0 0 0.5 1", 55.0)
    rgb, depth, camera, T_world_cv = render_rgbd(xml, 640, 480)
    centre_cv = transform_points(inverse(T_world_cv), centre_world[None])[0]
    pixel, _, in_front = camera.project(centre_cv)
    assert in_front[0] and camera.in_image(pixel)[0]
    rows, cols = np.nonzero(depth < 5.0)
    assert len(rows) > 100
    centroid = np.array([cols.mean(), rows.mean()])
    assert np.linalg.norm(centroid - pixel[0]) < 0.25
    u, v = np.rint(pixel[0]).astype(int)
    ray = camera.back_project(np.array([[u, v]], float), [1.0])[0]
    # Front intersection of the ray s*ray with the sphere: |s*ray - c|^2 = r^2.
    b, c = ray @ centre_cv, centre_cv @ centre_cv - radius**2
    s = (b - np.sqrt(b * b - (ray @ ray) * c)) / (ray @ ray)
    assert depth[v, u] == pytest.approx(s, abs=5e-4)
    assert rgb[v, u].max() > 50
