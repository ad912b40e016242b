"""Coloured RGB-D markers (paper 002 Eq. (2)) on rendered MuJoCo frames."""

import colorsys

import cv2
import numpy as np
import pytest
from render_scene import render_rgbd, scene_xml

from controllers.geometry import inverse
from vsenvs.camera import CameraModel, blob_depth, transform_points
from vsenvs.sensors import markers
from vsenvs.sensors.markers import detect_markers, marker_colors

RADIUS = 0.006
EYE = np.array([0.05, -0.2, 0.62])
# Six non-coplanar points on an object below the camera, 0.4-0.6 m deep in its frame.
POINTS = np.array(
    [
        [-0.06, 0.02, 0.26],
        [0.07, -0.03, 0.22],
        [0.03, 0.09, 0.18],
        [-0.08, -0.07, 0.14],
        [0.10, 0.06, 0.10],
        [-0.02, -0.01, 0.07],
    ]
)
COLORS = marker_colors(len(POINTS))


def render_markers(points, occluder=None):
    """RGB-D frame of the markers (optionally a grey box at ``occluder``), and the truth."""
    geoms = "".join(
        f'<geom type="sphere" size="{RADIUS}" pos="{p[0]} {p[1]} {p[2]}" '
        f'rgba="{c[0]} {c[1]} {c[2]} 1"/>'
        for p, c in zip(points, COLORS, strict=True)
    )
    if occluder is not None:
        x, y, z = occluder
        geoms += f'<geom type="box" size="0.012 0.012 0.012" pos="{x} {y} {z}" rgba=".4 .4 .4 1"/>'
    bodies = f'<geom type="plane" size="2 2 0.1" rgba="0.7 0.7 0.7 1"/>{geoms}'
    xml = scene_xml(bodies, " ".join(map(str, EYE)), "1 0 0 0 1 0.4", 42.6)
    rgb, depth, camera, T_world_cv = render_rgbd(xml, 640, 480)
    return rgb, depth, camera, transform_points(inverse(T_world_cv), points)


def test_marker_colors_have_distinct_saturated_hues():
    colors = marker_colors(6)
    hsv = np.array([colorsys.rgb_to_hsv(*c) for c in colors])
    np.testing.assert_allclose(hsv[:, 0], np.arange(6) / 6, atol=1e-12)
    np.testing.assert_allclose(hsv[:, 1:], 1.0)
    with pytest.raises(ValueError):
        marker_colors(0)


def test_markers_found_within_2_mm():
    rgb, depth, camera, truth = render_markers(POINTS)
    assert truth[:, 2].min() < 0.45 and truth[:, 2].max() > 0.55
    points, visible = detect_markers(rgb, depth, camera, COLORS, radius=RADIUS)
    assert visible.all()
    # Measured 0.1-0.3 mm.
    assert np.linalg.norm(points - truth, axis=1).max() < 0.002
    # Flat-marker reading (radius 0): the front surface, one radius short along each ray.
    flat, _ = detect_markers(rgb, depth, camera, COLORS)
    np.testing.assert_allclose(np.linalg.norm(flat - truth, axis=1), RADIUS, atol=0.002)
    assert np.all(np.linalg.norm(flat, axis=1) < np.linalg.norm(points, axis=1))


def test_hidden_and_out_of_view_markers_are_flagged():
    moved = POINTS.copy()
    moved[4] = [1.5, 0.0, 0.1]  # far outside the field of view
    occluder = EYE + 0.6 * (POINTS[2] - EYE)  # on the ray from the camera to marker 2
    rgb, depth, camera, truth = render_markers(moved, occluder)
    points, visible = detect_markers(rgb, depth, camera, COLORS, radius=RADIUS)
    assert visible.tolist() == [True, True, False, True, False, True]
    assert np.isnan(points[~visible]).all()
    assert np.linalg.norm(points[visible] - truth[visible], axis=1).max() < 0.002


@pytest.mark.parametrize(
    "kwargs",
    [
        {"colors": np.ones((3, 2))},
        {"colors": [[0.5, 0.5, 0.5], [1.0, 0.0, 0.0]]},  # grey is not a marker colour
        {"colors": [[1.0, 0.0, 0.0], [1.0, 0.02, 0.0]]},  # hues too close to tell apart
        {"colors": [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]},
        {"colors": COLORS, "radius": -0.01},
    ],
)
def test_bad_input_raises(kwargs):
    camera = CameraModel.from_fovy(64, 48, 45.0)
    with pytest.raises(ValueError):
        detect_markers(np.zeros((48, 64, 3), np.uint8), np.ones((48, 64)), camera, **kwargs)


def _whole_image_markers(rgb, depth, camera, colors, radius, min_pixels=12):
    """The reference: each marker's blobs labelled over the whole image (002 Eq. (2) after)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)
    hues = markers._marker_hues(colors)
    hue = hsv[..., 0] * (360.0 / 256.0)
    coloured = (hsv[..., 1] >= 127.5) & (hsv[..., 2] >= 25.5)
    distance = np.abs((hue[..., None] - hues + 180.0) % 360.0 - 180.0)
    nearest = np.argmin(distance, axis=2)
    close = coloured & (np.min(distance, axis=2) <= markers._hue_tolerance(hues))
    points = np.full((len(hues), 3), np.nan)
    for k in range(len(hues)):
        count, labels, stats, _ = cv2.connectedComponentsWithStats(
            (close & (nearest == k)).astype(np.uint8), connectivity=8
        )
        if count < 2 or stats[1:, cv2.CC_STAT_AREA].max() < min_pixels:
            continue
        found = blob_depth(depth, labels == 1 + np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if found is not None:
            points[k] = camera.sphere_centres(found[0][None], [found[1]], radius)[0]
    return points


def test_each_marker_is_labelled_in_its_box_as_in_the_whole_image():
    """Labelling each marker's pixels in their bounding box (grown by 4 px) gives the points
    of labelling the whole image: on discs at random places, touching the image border or
    0-5 px from it, some beside a smaller or a larger second disc of their colour."""
    camera = CameraModel.from_fovy(640, 480, 45.0)
    rng = np.random.default_rng(0)
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    edges = 0
    for _ in range(30):
        rgb = np.full((480, 640, 3), 128, np.uint8)
        for color in COLORS:
            r = int(rng.integers(2, 12))
            x, y = rng.integers(0, 640), rng.integers(0, 480)
            if rng.random() < 0.4:  # on or near an edge
                x = int(rng.choice([r + rng.integers(-1, 6), 639 - r - rng.integers(-1, 6)]))
            tint = tuple(int(c) for c in np.rint(255 * color * rng.uniform(0.6, 1.0)))
            cv2.circle(rgb, (int(x), int(y)), r, tint, -1)
            if rng.random() < 0.5:  # a second disc of the same colour
                x2, y2 = rng.integers(0, 640), rng.integers(0, 480)
                cv2.circle(rgb, (int(x2), int(y2)), int(rng.integers(2, 12)), tint, -1)
            edges += min(x, 639 - x) <= r + 5
        depth = 0.4 + 1e-4 * u + 2e-4 * v
        depth[rng.random(depth.shape) < 0.05] = np.nan
        points, visible = detect_markers(rgb, depth, camera, COLORS, radius=RADIUS)
        reference = _whole_image_markers(rgb, depth, camera, COLORS, RADIUS)
        np.testing.assert_array_equal(visible, ~np.isnan(reference[:, 0]))
        np.testing.assert_allclose(points, reference, rtol=0, atol=1e-12)
    assert edges >= 30
