"""Red-ball RGB-D detector (paper 001 §5) on rendered MuJoCo frames."""

import cv2
import numpy as np
import pytest
from render_scene import render_rgbd, scene_xml

from controllers.geometry import inverse
from vsenvs.camera import CameraModel, transform_points
from vsenvs.sensors import ball
from vsenvs.sensors.ball import detect_ball, red_excess

RADIUS = 0.02


def render_ball(centre_world) -> tuple[np.ndarray, np.ndarray, CameraModel, np.ndarray]:
    """A 640x480 RGB-D frame of a red ball over a grey floor beside a white box.

    Returns ``(rgb, depth, camera, true centre in the OpenCV camera frame)``.
    """
    x, y, z = centre_world
    bodies = f"""
    <geom type="plane" size="3 3 0.1" rgba="0.6 0.6 0.6 1"/>
    <geom type="box" size="0.05 0.05 0.05" pos="0.15 0.8 0.05" rgba="1 1 1 1"/>
    <geom type="sphere" size="{RADIUS}" pos="{x} {y} {z}" rgba="1 0 0 1"/>"""
    xml = scene_xml(bodies, "0 -0.2 0.5", "1 0 0 0 0.45 1", 45.0)
    rgb, depth, camera, T_world_cv = render_rgbd(xml, 640, 480)
    truth = transform_points(inverse(T_world_cv), np.array([centre_world], dtype=float))[0]
    return rgb, depth, camera, truth


@pytest.mark.parametrize(
    "centre",
    [(0.0, 0.3, 0.3), (0.1, 0.6, 0.25), (-0.3, 1.2, 0.1), (0.4, 1.0, 0.3), (0.0, 1.3, 0.02)],
)
def test_ball_found_within_5_mm(centre):
    # Depths 0.54-1.56 m; measured errors 0.3-1.0 mm.
    rgb, depth, camera, truth = render_ball(centre)
    found = detect_ball(rgb, depth, camera, RADIUS)
    assert found is not None
    assert np.linalg.norm(found - truth) < 0.005


@pytest.mark.parametrize("centre", [(3.0, 0.5, 0.3), (0.0, -1.0, 0.3), (0.37, 0.45, 0.3)])
def test_ball_out_of_view_is_not_found(centre):
    # Far to the side, behind the camera, and cut by the image's right edge.
    rgb, depth, camera, _ = render_ball(centre)
    assert detect_ball(rgb, depth, camera, RADIUS) is None


def test_red_excess_rejects_white_and_grey():
    pixels = np.array([[[255, 255, 255], [128, 128, 128], [200, 20, 30], [0, 0, 255]]], np.uint8)
    np.testing.assert_allclose(red_excess(pixels), [[0.0, 0.0, 175.0, 0.0]])


@pytest.mark.parametrize(
    "bad",
    [
        lambda rgb, depth, cam: detect_ball(rgb[:-1], depth, cam, RADIUS),
        lambda rgb, depth, cam: detect_ball(rgb.astype(float), depth, cam, RADIUS),
        lambda rgb, depth, cam: detect_ball(rgb, depth[:, :-1], cam, RADIUS),
        lambda rgb, depth, cam: detect_ball(rgb, depth, cam, 0.0),
        lambda rgb, depth, cam: detect_ball(rgb, depth, cam, RADIUS, sigmas_px=(4.0, 2.0)),
    ],
)
def test_bad_input_raises(bad):
    camera = CameraModel.from_fovy(64, 48, 45.0)
    with pytest.raises(ValueError):
        bad(np.zeros((48, 64, 3), np.uint8), np.ones((48, 64)), camera)


def test_the_dog_peak_is_the_whole_image_one():
    """The DoG runs only around pixels of a strong red excess: its peak is that of the DoG of
    the whole image, or both are below ``min_response`` (the detector returns None), on
    frames of red discs and dimmer red blotches at random places, on and near the border,
    on a faintly red floor, and on frames without anything red enough."""
    rng = np.random.default_rng(0)
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    found = 0
    for trial in range(40):
        excess = (3.0 * (v > 240) * rng.random((480, 640))).astype(np.float32)  # a warm floor
        for _ in range(rng.integers(0, 4)):
            r, x, y = rng.integers(2, 25), rng.integers(-10, 650), rng.integers(-10, 490)
            level = rng.choice([20.0, 60.0, 200.0])  # a dim blotch, a shaded or a lit ball
            excess[(u - x) ** 2 + (v - y) ** 2 <= r * r] = level
        for sigmas, min_response in (((2.0, 16.0), 30.0), ((1.5, 9.0), 10.0), ((2.0, 16.0), 0.0)):
            dog = cv2.GaussianBlur(excess, (0, 0), sigmas[0]) - cv2.GaussianBlur(
                excess, (0, 0), sigmas[1]
            )
            peak = np.unravel_index(np.argmax(dog), dog.shape)
            expected = None if dog[peak] < min_response else tuple(map(int, peak))
            assert ball._dog_peak(excess, *sigmas, min_response) == expected, trial
            found += expected is not None and min_response > 0
    assert 20 <= found <= 70
