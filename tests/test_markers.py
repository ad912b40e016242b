"""Coloured RGB-D markers (paper 002 Eq. (2)) on rendered MuJoCo frames."""

import colorsys

import numpy as np
import pytest
from render_scene import render_rgbd, scene_xml

from controllers.geometry import inverse
from vsenvs.camera import CameraModel, transform_points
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
