"""Checkerboard: board geometry, texture, analytic and image corners, PnP pose (paper 000 §5)."""

from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest
from render_scene import render_rgbd, scene_xml

from controllers.geometry import inverse, log_so3, pose, rot_xyz
from vsenvs.camera import CameraModel
from vsenvs.sensors.checkerboard import (
    TEXTURE_PIXELS_PER_SQUARE,
    Checkerboard,
    _match_board_order,
    detect_corners,
    estimate_pose,
    keypoint_corners,
)

BOARD = Checkerboard()
CAMERA = CameraModel.from_fovy(1280, 1024, 45.0)
PNG = Path(__file__).resolve().parents[1] / "assets" / "checkerboard.png"


def board_pose(distance: float, angles) -> np.ndarray:
    """T_c_o: the board centre on the optical axis at ``distance`` (m), rotated by XYZ angles."""
    R = rot_xyz(np.asarray(angles, dtype=float))
    return pose(R, np.array([0.0, 0.0, distance]) - R @ BOARD.center)


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error mm, rotation error deg)."""
    dt = 1000 * np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])
    dr = np.degrees(np.linalg.norm(log_so3(T_est[:3, :3].T @ T_true[:3, :3])))
    return dt, dr


def warped_image(T_c_o: np.ndarray, pps: int = 50) -> np.ndarray:
    """A synthetic camera frame: the texture warped by the board's true homography."""
    texture = BOARD.texture_image(pps)
    s, offset = BOARD.square, BOARD.square + BOARD.border
    texel_to_board = np.array(
        [[s / pps, 0, s / pps / 2 - offset], [0, s / pps, s / pps / 2 - offset]]
    )
    texel_to_board = np.vstack((texel_to_board, [0, 0, 1]))
    board_to_image = CAMERA.K @ T_c_o[:3, [0, 1, 3]]
    H = board_to_image @ texel_to_board
    size = (CAMERA.width, CAMERA.height)
    return cv2.warpPerspective(texture, H, size, flags=cv2.INTER_LINEAR, borderValue=(90, 90, 90))


ANGLES = [(0.2, -0.15, 0.1), (-0.3, 0.1, 1.9), (0.1, 0.35, np.pi), (0.25, 0.2, -2.5)]


def test_board_geometry():
    points = BOARD.object_points()
    assert points.shape == (54, 3)
    np.testing.assert_allclose(points[1], [0.025, 0, 0])
    np.testing.assert_allclose(points[9], [0, 0.025, 0])
    np.testing.assert_allclose(points[-1], [0.2, 0.125, 0])
    assert BOARD.size == pytest.approx((0.30, 0.225))
    np.testing.assert_allclose(BOARD.center, points.mean(axis=0))


def test_texture_layout_and_shipped_png():
    pps = 10
    image = BOARD.texture_image(pps)
    assert image.shape == (90, 120, 3)  # (7 + 2) x (10 + 2) squares of 10 px

    def texel(x, y):  # the texel covering board point (x, y), as the module docstring maps it
        col = int((x + BOARD.square + BOARD.border) / BOARD.square * pps)
        row = int((y + BOARD.square + BOARD.border) / BOARD.square * pps)
        return image[row, col, 0]

    s = BOARD.square
    assert texel(-s / 2, -s / 2) == 0  # the black square outside corner 0
    assert texel(s / 2, -s / 2) == 255
    assert texel(s / 2, s / 2) == 0
    assert texel(-s - BOARD.border / 2, 0.0) == 255  # border
    assert texel(9.5 * s, 6.5 * s) == 255  # the opposite outer square is white: no symmetry
    shipped = cv2.cvtColor(cv2.imread(str(PNG)), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(shipped, BOARD.texture_image(TEXTURE_PIXELS_PER_SQUARE))


def test_pnp_on_exact_projections():
    for angles in ANGLES:
        T = board_pose(0.5, angles)
        pixels = CAMERA.project(BOARD.object_points() @ T[:3, :3].T + T[:3, 3])[0]
        dt, dr = pose_error(estimate_pose(pixels, CAMERA, BOARD), T)
        assert dt < 1e-6 and dr < 1e-6


def test_keypoints_pnp_rounded_and_noisy():
    # 200 random poses at 0.5 m (angles up to 0.4 rad per axis), 1280x1024, fovy 45 deg:
    # rounding only: median 0.12 mm / 0.08 deg, 95 % 0.36 mm / 0.17 deg, max 0.60 mm / 0.24 deg;
    # rounding + 0.3 px: median 0.18 mm / 0.11 deg, 95 % 0.57 mm / 0.25 deg, max 1.2 mm / 0.40 deg.
    rng = np.random.default_rng(1)
    rounded, noisy = [], []
    for _ in range(40):
        T = board_pose(0.5, rng.uniform(-0.4, 0.4, 3))
        pixels = keypoint_corners(T, CAMERA, BOARD)
        rounded.append(pose_error(estimate_pose(pixels, CAMERA, BOARD), T))
        pixels = keypoint_corners(T, CAMERA, BOARD, noise_px=0.3, rng=rng)
        noisy.append(pose_error(estimate_pose(pixels, CAMERA, BOARD), T))
    rounded, noisy = np.array(rounded), np.array(noisy)
    assert np.all(np.median(rounded, axis=0) < [0.2, 0.12])
    assert np.all(rounded.max(axis=0) < [1.0, 0.3])
    assert np.all(np.median(noisy, axis=0) < [0.3, 0.2])
    assert np.all(noisy.max(axis=0) < [2.0, 0.6])


def test_keypoints_need_rng_for_noise_and_are_integer_pixels():
    T = board_pose(0.5, (0.1, 0.2, 0.3))
    pixels = keypoint_corners(T, CAMERA, BOARD, noise_px=0.3, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(pixels, np.rint(pixels))
    same = keypoint_corners(T, CAMERA, BOARD, noise_px=0.3, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(pixels, same)
    with pytest.raises(ValueError):
        keypoint_corners(T, CAMERA, BOARD, noise_px=0.3)
    with pytest.raises(ValueError):
        keypoint_corners(T, CAMERA, BOARD, noise_px=-1.0, rng=np.random.default_rng(0))


def test_out_of_view_is_not_detected():
    partly_out = board_pose(0.5, (0.0, 0.0, 0.0))
    partly_out[0, 3] += 0.25  # the far corners leave the image on the right
    behind = board_pose(-0.5, (0.0, 0.0, 0.0))
    assert keypoint_corners(partly_out, CAMERA, BOARD) is None
    assert keypoint_corners(behind, CAMERA, BOARD) is None
    assert estimate_pose(None, CAMERA, BOARD) is None
    assert detect_corners(warped_image(partly_out), BOARD) is None


def test_failed_pnp_is_not_detected():
    """Corners that fit no board pose (scrambled order, all on one pixel) give None, the
    "not detected" of the environments, rather than a wrong pose."""
    pixels = keypoint_corners(board_pose(0.5, (0.1, 0.2, 0.3)), CAMERA, BOARD)
    assert estimate_pose(pixels, CAMERA, BOARD) is not None
    scrambled = pixels[np.random.default_rng(0).permutation(len(pixels))]
    assert estimate_pose(scrambled, CAMERA, BOARD) is None
    assert estimate_pose(np.full_like(pixels, 300.0), CAMERA, BOARD) is None


@pytest.mark.parametrize("angles", ANGLES)
def test_detection_on_warped_texture_recovers_pose(angles):
    T = board_pose(0.5, angles)
    image = warped_image(T)
    for frame in (image, cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)):
        pixels = detect_corners(frame, BOARD)
        assert pixels is not None
        # Each detected corner is the analytic one (the order matches object_points).
        analytic = CAMERA.project(BOARD.object_points() @ T[:3, :3].T + T[:3, 3])[0]
        assert np.abs(pixels - analytic).max() < 0.5
        dt, dr = pose_error(estimate_pose(pixels, CAMERA, BOARD), T)
        assert dt < 1.0 and dr < 0.1


def test_any_opencv_traversal_is_reordered_to_object_points():
    # OpenCV 5 already returns this order for a 9x6 board; older releases may start from the
    # opposite corner. Every traversal of the grid must map back to object_points order.
    T = board_pose(0.5, ANGLES[1])
    gray = cv2.cvtColor(warped_image(T), cv2.COLOR_RGB2GRAY)
    analytic = CAMERA.project(BOARD.object_points() @ T[:3, :3].T + T[:3, 3])[0]
    grid = analytic.reshape(BOARD.rows, BOARD.cols, 2)
    for traversal in (grid, grid[::-1, ::-1], grid[::-1, :], grid[:, ::-1]):
        np.testing.assert_array_equal(_match_board_order(traversal, gray, BOARD), analytic)


def test_blank_image_is_not_detected():
    assert detect_corners(np.full((1024, 1280, 3), 200, np.uint8), BOARD) is None
    assert detect_corners(np.zeros((480, 640), np.uint8), BOARD) is None


def test_rendered_plane_matches_documented_placement():
    # The docstring's recipe: a plane geom of half-sizes size/2 carrying the PNG; the board
    # frame is at T_plane_board in the geom frame.
    width, height = BOARD.size
    T_world_plane = pose(rot_xyz(np.array([0.2, -0.1, 2.2])), np.array([0.02, 0.03, 0.0]))
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, T_world_plane[:3, :3].ravel())
    bodies = (
        f'<geom type="plane" size="{width / 2} {height / 2} 0.01" material="board" '
        f'pos="{" ".join(map(str, T_world_plane[:3, 3]))}" quat="{" ".join(map(str, quat))}"/>'
    )
    xml = scene_xml(bodies, "0.0 -0.05 0.45", "1 0 0 0 1 0.1", 50.0).replace(
        "<worldbody>",
        '<asset><texture name="board" type="2d" file="checkerboard.png"/>'
        '<material name="board" texture="board" texrepeat="1 1" texuniform="false"/></asset>'
        "<worldbody>",
    )
    rgb, _, camera, T_world_cv = render_rgbd(xml, 800, 640, {"checkerboard.png": PNG.read_bytes()})
    T_true = inverse(T_world_cv) @ T_world_plane @ BOARD.T_plane_board()
    T_est = estimate_pose(detect_corners(rgb, BOARD), camera, BOARD)
    dt, dr = pose_error(T_est, T_true)
    assert dt < 1.0 and dr < 0.1


def test_sqpnp_matches_the_reprojection_error_minimum():
    """SQPnP (object-space error) against IPPE refined by Levenberg-Marquardt (the minimum of
    the reprojection error, the estimator before it): 100 noisy poses, 1280x1024."""
    rng = np.random.default_rng(3)
    gaps, ours, reference = [], [], []
    for _ in range(100):
        T = board_pose(rng.uniform(0.4, 0.7), rng.uniform(-0.4, 0.4, 3))
        pixels = keypoint_corners(T, CAMERA, BOARD, noise_px=0.3, rng=rng)
        _, rvec, tvec = cv2.solvePnP(
            BOARD.object_points(), pixels, CAMERA.K, None, flags=cv2.SOLVEPNP_IPPE
        )
        rvec, tvec = cv2.solvePnPRefineLM(BOARD.object_points(), pixels, CAMERA.K, None, rvec, tvec)
        T_lm = pose(cv2.Rodrigues(rvec)[0], tvec.ravel())
        T_est = estimate_pose(pixels, CAMERA, BOARD)
        gaps.append(pose_error(T_est, T_lm))
        ours.append(pose_error(T_est, T))
        reference.append(pose_error(T_lm, T))
    # At most 0.08 mm / 0.023 deg apart (median 0.01 mm); each is 0.2 mm from the truth.
    assert np.all(np.max(gaps, axis=0) < [0.15, 0.05])
    np.testing.assert_allclose(np.median(ours, axis=0), np.median(reference, axis=0), rtol=0.05)


def test_the_rms_bound_is_per_corner():
    T = board_pose(0.5, (0.1, 0.2, 0.3))
    pixels = keypoint_corners(T, CAMERA, BOARD, noise_px=1.0, rng=np.random.default_rng(0))
    T_est = estimate_pose(pixels, CAMERA, BOARD)
    reprojected = CAMERA.project(BOARD.object_points() @ T_est[:3, :3].T + T_est[:3, 3])[0]
    rms = np.sqrt(np.mean(np.sum((reprojected - pixels) ** 2, axis=1)))
    assert 1.0 < rms < 2.0
    assert estimate_pose(pixels, CAMERA, BOARD, max_rms_px=rms * 1.001) is not None
    assert estimate_pose(pixels, CAMERA, BOARD, max_rms_px=rms * 0.999) is None


def _searched_shapes(monkeypatch) -> list:
    """Record the shape of every image ``findChessboardCorners`` searches."""
    shapes = []
    find = cv2.findChessboardCorners

    def recording(image, *args, **kwargs):
        shapes.append(image.shape)
        return find(image, *args, **kwargs)

    monkeypatch.setattr(cv2, "findChessboardCorners", recording)
    return shapes


def test_search_near_the_last_corners_then_the_whole_image(monkeypatch):
    """With the previous frame's corners the board is searched in the region around them
    only, and the corners are those of the whole-image search; a board that jumped out of
    that region, or a wrong hint, falls back to the whole image."""
    T = board_pose(0.7, ANGLES[0])
    image = warped_image(T)
    alone = detect_corners(image, BOARD)
    moved = T.copy()
    moved[0, 3] += 0.02  # one frame later: 2 cm along x (about 30 px)
    near = detect_corners(warped_image(moved), BOARD)
    shapes = _searched_shapes(monkeypatch)
    tracked = detect_corners(image, BOARD, near=near)
    np.testing.assert_allclose(tracked, alone, atol=2e-3)
    assert len(shapes) == 1 and shapes[0][0] * shapes[0][1] < 0.6 * CAMERA.width * CAMERA.height
    jumped = T.copy()
    jumped[:2, 3] += [0.16, 0.12]  # far beyond the region: the board's corners leave it
    far = keypoint_corners(jumped, CAMERA, BOARD)
    shapes.clear()
    np.testing.assert_allclose(detect_corners(image, BOARD, near=far), alone, atol=2e-3)
    assert len(shapes) == 2 and shapes[1] == (CAMERA.height, CAMERA.width)
    shapes.clear()
    assert detect_corners(np.full_like(image, 200), BOARD, near=near) is None
    assert len(shapes) == 2
    for outside in ([5000.0, 0.0], [-5000.0, -5000.0], [0.0, 1500.0]):  # no region: whole image
        np.testing.assert_allclose(detect_corners(image, BOARD, near=near + outside), alone)
    with pytest.raises(ValueError, match="near"):
        detect_corners(image, BOARD, near=near[:-1])
    with pytest.raises(ValueError, match="near"):
        detect_corners(image, BOARD, near=np.full_like(near, np.nan))


@pytest.mark.parametrize(
    "bad",
    [
        lambda: Checkerboard(8, 6),
        lambda: Checkerboard(border=0.01),
        lambda: Checkerboard(square=-0.025),
        lambda: BOARD.texture_image(3.5),
        lambda: Checkerboard(border=0.03).texture_image(7),
        lambda: estimate_pose(np.zeros((53, 2)), CAMERA, BOARD),
        lambda: estimate_pose(np.full((54, 2), np.nan), CAMERA, BOARD),
        lambda: detect_corners(np.zeros((480, 640, 3)), BOARD),
        lambda: detect_corners(np.zeros((480, 640, 4), np.uint8), BOARD),
    ],
)
def test_bad_input_raises(bad):
    with pytest.raises(ValueError):
        bad()


def test_object_points_are_a_private_copy():
    """The cached corner grid the hot paths share cannot be changed through object_points."""
    points = BOARD.object_points()
    points[:] = 7.0
    assert BOARD.object_points()[1, 0] == BOARD.square and BOARD.object_points()[0, 0] == 0.0
