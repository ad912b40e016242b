"""Checkerboard target of paper 000 §5: board model, texture, corner detection and PnP pose.

**Board frame** (OpenCV's calibration convention): the origin is inner corner 0, x runs along
a row of ``cols`` corners, y along a column of ``rows`` corners, z = x × y points *into* the
board (away from a camera that sees the printed face); the printed face is the plane z = 0.
Corner ``k = j * cols + i`` is at ``(i * square, j * square, 0)`` (:meth:`Checkerboard.
object_points`). The squares are ``(cols + 1) x (rows + 1)``; the one touching corner 0 on the
outside, ``x, y in [-square, 0]``, is black, so a 9x6 board is not 180°-symmetric and the
corner order is unambiguous. A white border of width ``border`` surrounds the squares.

**Texture** (:meth:`Checkerboard.texture_image`): an RGB image of the whole board seen from
the front, border included, with image columns along board +x and rows along board +y, so
texel ``(col, row)`` covers the board point ``x = (col + 0.5) / pps * square - square - border``
(same for y with ``row``), ``pps`` = pixels per square. The physical board is
:attr:`Checkerboard.size` = ``(cols + 1) square + 2 border`` by ``(rows + 1) square + 2 border``
metres, its centre is :attr:`Checkerboard.center` in the board frame. ``assets/checkerboard.png``
is the default board at :data:`TEXTURE_PIXELS_PER_SQUARE` (regenerate with
:func:`save_texture`).

**In MuJoCo** (the plane is tested in ``tests/test_checkerboard.py``): put the PNG on a
``plane`` geom of half-sizes ``size / 2`` through ``<texture type="2d" file=...>`` and
``<material texture=... texrepeat="1 1" texuniform="false"/>``; the printed face is the geom's
+z side, image row 0 lies at the geom's +y edge, and the board frame sits in the geom frame at
:meth:`Checkerboard.T_plane_board`: ``R = diag(1, -1, -1)``, origin ``(-W/2 + square + border,
H/2 - square - border, 0)``. A ``box`` geom of half-sizes ``(W/2, H/2, d)`` with the same
material shows the board the same way on its +z face (checked by hand, 0.01 mm): shift that
origin by ``d`` along geom z.

**Poses**: ``T_c_o`` is the board frame in the OpenCV camera frame (``vsenvs.camera``),
4x4, metres. :func:`keypoint_corners` (analytic) and :func:`detect_corners` (image) both give
the corner pixels in the order of :meth:`Checkerboard.object_points`; :func:`estimate_pose`
turns either into ``T_c_o``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from controllers.geometry import pose
from vsenvs.camera import CameraModel, transform_points
from vsenvs.profiling import part

__all__ = [
    "TEXTURE_PIXELS_PER_SQUARE",
    "Checkerboard",
    "detect_corners",
    "estimate_pose",
    "keypoint_corners",
    "save_texture",
]

TEXTURE_PIXELS_PER_SQUARE = 100
#: The search (whole image and region alike): OpenCV's histogram binarisation, then one global
#: threshold, each at 0-7 dilations, without the adaptive thresholds (six block sizes at every
#: dilation, for uneven light a rendered frame does not have) or the quick rejection
#: (``CALIB_CB_FAST_CHECK``: half the search time on a frame with the whole board, and it does
#: not reject a partial one). On 552 rendered 1280x1024 frames of random-action episodes it
#: finds the board in 436 of the 437 where the adaptive search did, and in one frame more (the
#: board touching the image border); a frame without the whole board, the costly one (every
#: threshold and dilation is tried), takes 0.25x the time.
_SEARCH_FLAGS = 0
#: The search region around the previous corners (:func:`_search_region`): growth of their
#: bounding box per side, as a fraction of its larger side (the board's motion over a frame),
#: and in corner spacings (the outer squares and the white around them). At the arm's action
#: bound (0.25 m/s, 0.5 rad/s per axis, 0.15 s frames) a corner moved at most 0.42 of that
#: side between two frames (383 pairs of random-action frames, 1280x1024, fovy 60 deg).
_REGION_GROWTH, _REGION_SQUARES = 0.45, 1.5
_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class Checkerboard:
    """A planar checkerboard with ``cols x rows`` inner corners.

    Args:
        cols: inner corners along board x (OpenCV's ``points_per_row``).
        rows: inner corners along board y.
        square: side of a square (m).
        border: width of the white margin around the squares (m), at least one square.
    """

    cols: int = 9
    rows: int = 6
    square: float = 0.025
    border: float = 0.025

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2:
            raise ValueError(f"need at least 2x2 inner corners, got {self.cols}x{self.rows}")
        if (self.cols + self.rows) % 2 == 0:
            raise ValueError(
                f"{self.cols}x{self.rows} corners make a 180°-symmetric board; "
                "cols + rows must be odd for an unambiguous corner order"
            )
        if not (np.isfinite(self.square) and self.square > 0):
            raise ValueError(f"square must be positive (m), got {self.square}")
        if not (np.isfinite(self.border) and self.border >= self.square):
            raise ValueError(f"border must be at least one square wide (m), got {self.border}")

    @property
    def size(self) -> tuple[float, float]:
        """Physical ``(width along x, height along y)`` of the board, border included (m)."""
        return (
            (self.cols + 1) * self.square + 2 * self.border,
            (self.rows + 1) * self.square + 2 * self.border,
        )

    @property
    def center(self) -> np.ndarray:
        """Centre of the board (and of its texture) in the board frame (m), on z = 0."""
        return np.array([(self.cols - 1) * self.square / 2, (self.rows - 1) * self.square / 2, 0.0])

    def object_points(self) -> np.ndarray:
        """Inner corners ``(cols * rows, 3)`` in the board frame (m), row by row along x."""
        return _corner_grid(self).copy()

    def T_plane_board(self) -> np.ndarray:
        """Pose (4x4, m) of the board frame in a MuJoCo ``plane`` geom textured with this board."""
        width, height = self.size
        offset = self.square + self.border
        return pose(
            np.diag([1.0, -1.0, -1.0]), np.array([-width / 2 + offset, height / 2 - offset, 0])
        )

    def texture_image(self, pixels_per_square: int = TEXTURE_PIXELS_PER_SQUARE) -> np.ndarray:
        """The board as an RGB uint8 image (rows along board y), mapped as in the module docstring.

        ``border / square * pixels_per_square`` must be a whole number of pixels.
        """
        if int(pixels_per_square) != pixels_per_square or pixels_per_square < 2:
            raise ValueError(f"pixels_per_square must be an integer >= 2, got {pixels_per_square}")
        border_px = self.border / self.square * pixels_per_square
        if abs(border_px - round(border_px)) > 1e-9:
            raise ValueError(f"the border is {border_px} px at this resolution, not whole pixels")
        cells = np.indices((self.rows + 1, self.cols + 1)).sum(axis=0) % 2
        squares = np.kron(cells, np.ones((pixels_per_square, pixels_per_square), dtype=int))
        gray = np.pad(255 * squares, int(round(border_px)), constant_values=255).astype(np.uint8)
        return np.repeat(gray[:, :, None], 3, axis=2)


@lru_cache(maxsize=8)
def _corner_grid(board: Checkerboard) -> np.ndarray:
    """:meth:`Checkerboard.object_points`, built once per board and read-only: the per-step
    keypoints and PnP share it."""
    i, j = np.meshgrid(np.arange(board.cols), np.arange(board.rows))
    grid = np.column_stack((i.ravel() * board.square, j.ravel() * board.square, np.zeros(i.size)))
    grid.flags.writeable = False
    return grid


def save_texture(
    path: str | Path,
    board: Checkerboard | None = None,
    pixels_per_square: int = TEXTURE_PIXELS_PER_SQUARE,
) -> None:
    """Write ``board.texture_image(pixels_per_square)`` as a PNG (the shipped asset's generator)."""
    board = Checkerboard() if board is None else board
    image = board.texture_image(pixels_per_square)
    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise ValueError(f"could not write a PNG to {path}")


@part("keypoints")
def keypoint_corners(
    T_c_o: np.ndarray,
    camera: CameraModel,
    board: Checkerboard,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
    rounded: bool = True,
) -> np.ndarray | None:
    """Analytic corner "detection": the corners projected from the true pose ``T_c_o``.

    Gaussian pixel noise of standard deviation ``noise_px`` (px, drawn from ``rng``) is added,
    then the pixels are rounded (unless ``rounded=False``) and clipped to the image, like an
    integer-pixel detector.
    Returns ``(N, 2)`` pixels in :meth:`Checkerboard.object_points` order, or None (not
    detected) when any true corner is behind the camera or outside the image.
    """
    if not (np.isfinite(noise_px) and noise_px >= 0):
        raise ValueError(f"noise_px must be finite and non-negative, got {noise_px}")
    if noise_px > 0 and rng is None:
        raise ValueError("noise_px > 0 needs an rng (np.random.Generator)")
    pixels, detected = projected_corners(T_c_o, camera, board)
    if not detected:
        return None
    if noise_px > 0 and rng is not None:  # (rng is not None: checked above)
        pixels = with_pixel_noise(pixels, noise_px, rng)
    return detector_pixels(pixels, camera, rounded)


def projected_corners(
    T_c_o: np.ndarray, camera: CameraModel, board: Checkerboard
) -> tuple[np.ndarray, np.ndarray]:
    """``(pixels, detected)``: the true corners projected from ``T_c_o`` ((N, 2) of a 4x4 pose;
    (B, N, 2) of (B, 4, 4)), and whether the board counts as detected (every corner in front
    of the camera and in the image; a bool, or (B,))."""
    grid = _corner_grid(board)
    if T_c_o.ndim > 2:
        grid = np.broadcast_to(grid, (*T_c_o.shape[:-2], *grid.shape))
    pixels, _, in_front = camera.project(transform_points(T_c_o, grid))
    return pixels, (in_front & camera.in_image(pixels)).all(axis=-1)


def with_pixel_noise(pixels: np.ndarray, noise_px: float, rng: np.random.Generator) -> np.ndarray:
    """``pixels`` plus Gaussian noise of ``noise_px`` px: one draw of ``rng`` per frame."""
    return pixels + rng.normal(0.0, noise_px, size=pixels.shape)


def detector_pixels(pixels: np.ndarray, camera: CameraModel, rounded: bool = True) -> np.ndarray:
    """What an integer-pixel detector reports of ``pixels`` (any leading axes): rounded
    (unless ``rounded=False``) and clipped to the image."""
    if rounded:
        pixels = np.rint(pixels)
    return pixels.clip(0, (camera.width - 1, camera.height - 1))


@part("detection")
def detect_corners(
    image: np.ndarray, board: Checkerboard, near: np.ndarray | None = None
) -> np.ndarray | None:
    """Inner corners of ``board`` found in an RGB ``(H, W, 3)`` or gray ``(H, W)`` uint8 image.

    ``cv2.findChessboardCorners`` (:data:`_SEARCH_FLAGS`) then ``cv2.cornerSubPix`` on the whole
    image; OpenCV's order is then matched to :meth:`Checkerboard.object_points` (printed face
    towards the camera, the black square outside corner 0). Returns ``(N, 2)`` float pixels or
    None when the board is not found.

    ``near``: the corners ``(N, 2)`` of the previous frame (a tracker's state), or None. The
    board is then first searched in the region around them (:func:`_search_region`), the
    corners found there offset back to the image; where it is not found there, the whole image
    is searched as without ``near`` (unless the region is the whole image). The refinement runs
    on the whole image either way, so the corners are those of the whole-image search to the
    refinement's 1e-3 px (``tests/test_checkerboard.py``, ``tests/test_pbvs_env.py``).
    """
    gray = _gray(image)
    region = None if near is None else _search_region(near, board, gray.shape)
    corners = None
    if region is not None:
        x0, y0, x1, y1 = region
        corners = _find_grid(gray[y0:y1, x0:x1], board)
        if corners is not None:
            corners += np.array([x0, y0], dtype=np.float32)
    if corners is None and region != (0, 0, gray.shape[1], gray.shape[0]):
        corners = _find_grid(gray, board)
    if corners is None:
        return None
    spacing = np.min(
        np.linalg.norm(np.diff(corners.reshape(board.rows, board.cols, 2), axis=1), axis=2)
    )
    half = int(np.clip(spacing / 3, 2, 11))
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
    corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), criteria)
    return _match_board_order(corners.reshape(board.rows, board.cols, 2).astype(float), gray, board)


@part("PnP")
def estimate_pose(
    pixels: np.ndarray | None,
    camera: CameraModel,
    board: Checkerboard,
    max_rms_px: float = 2.0,
) -> np.ndarray | None:
    """Board pose ``T_c_o`` (4x4, m) in the OpenCV camera frame from its corner pixels.

    ``cv2.solvePnPGeneric`` with ``SOLVEPNP_SQPNP`` (the global minimum of the squared
    object-space error), no lens distortion, in 0.4x the time of IPPE refined by
    ``solvePnPRefineLM`` (the estimator before it). On keypoints with the default 0.3 px noise
    it is 0.012 mm / 0.007 deg from the minimum of the reprojection error (median; p95 0.047
    mm / 0.016 deg, max 0.16 mm / 0.049 deg), which is itself 0.21 mm / 0.13 deg (median)
    from the true pose. Measured on 2000 random poses of the default board (0.4-0.7 m, XYZ
    angles uniform in +-0.4 rad, 1280x1024, fovy 45 deg), the minimum found by
    ``scipy.optimize.least_squares`` (Levenberg-Marquardt from the truth); the PBVS env's
    40 mm board at fovy 60 deg gives median 0.017 mm / 0.008 deg, p95 0.058 mm / 0.019 deg
    (see also ``tests/test_checkerboard.py``). Returns None when ``pixels`` is None,
    PnP fails (no solution, or corners without spread), the board lands behind the camera,
    or the reprojection RMS (per corner) exceeds ``max_rms_px`` (px).
    """
    if pixels is None:
        return None
    pixels = np.asarray(pixels, dtype=float)
    n = board.cols * board.rows
    if pixels.shape != (n, 2) or not np.isfinite(pixels).all():
        raise ValueError(f"pixels must be finite with shape ({n}, 2), got {pixels.shape}")
    try:
        count, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            _corner_grid(board), pixels, camera.K, None, flags=cv2.SOLVEPNP_SQPNP
        )
    except cv2.error:  # SQPnP asserts that the pixels are spread out
        return None
    if count == 0:
        return None
    T_c_o = pose(cv2.Rodrigues(rvecs[0])[0], tvecs[0].ravel())
    if not np.isfinite(T_c_o).all() or T_c_o[2, 3] <= 0:
        return None
    # OpenCV's error is the RMS per coordinate: sqrt(2) times the RMS per corner.
    return T_c_o if _SQRT2 * float(errors[0, 0]) <= max_rms_px else None


def _find_grid(gray: np.ndarray, board: Checkerboard) -> np.ndarray | None:
    """``cv2.findChessboardCorners`` of ``board`` in ``gray``: ``(N, 1, 2)`` float32 or None."""
    size = (board.cols, board.rows)
    found, corners = cv2.findChessboardCorners(gray, size, flags=_SEARCH_FLAGS)
    if not found or corners is None or len(corners) != board.cols * board.rows:
        return None
    return np.ascontiguousarray(corners.reshape(-1, 1, 2), dtype=np.float32)


def _search_region(
    near: np.ndarray, board: Checkerboard, shape: tuple[int, ...]
) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` (px, ``x1, y1`` exclusive) of the image ``shape`` around the corners
    ``near``: their bounding box grown on each side by :data:`_REGION_GROWTH` of its larger
    side (the board's motion over a frame) plus :data:`_REGION_SQUARES` of the longest corner
    spacing (the outer squares and the white around them), clipped to the image; None when
    nothing of it is in the image."""
    near = np.asarray(near, dtype=float)
    n = board.cols * board.rows
    if near.shape != (n, 2) or not np.all(np.isfinite(near)):
        raise ValueError(f"near must be finite corners of shape ({n}, 2), got {near.shape}")
    grid = near.reshape(board.rows, board.cols, 2)
    spacing = max(np.linalg.norm(np.diff(grid, axis=k), axis=2).max() for k in (0, 1))
    low, high = near.min(axis=0), near.max(axis=0)
    pad = _REGION_GROWTH * np.max(high - low) + _REGION_SQUARES * spacing
    x0, y0 = np.maximum(np.floor(low - pad), 0).astype(int)
    x1, y1 = np.minimum(np.ceil(high + pad) + 1, (shape[1], shape[0])).astype(int)
    return (int(x0), int(y0), int(x1), int(y1)) if x1 > x0 and y1 > y0 else None


def _gray(image: np.ndarray) -> np.ndarray:
    """A uint8 gray copy of an RGB ``(H, W, 3)`` or gray ``(H, W)`` uint8 image."""
    image = np.asarray(image)
    if image.dtype != np.uint8 or not (
        image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)
    ):
        raise ValueError(
            f"image must be uint8 (H, W) or (H, W, 3), got {image.dtype} {image.shape}"
        )
    return image.copy() if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _match_board_order(
    grid: np.ndarray, gray: np.ndarray, board: Checkerboard
) -> np.ndarray | None:
    """Reorder a ``(rows, cols, 2)`` corner grid to :meth:`Checkerboard.object_points` order.

    OpenCV may traverse the grid from any of its four corners. A right-handed board frame seen
    from its printed face keeps its orientation in the image (x → y turns clockwise on screen),
    which leaves two candidates 180° apart; the one whose inner squares sampled through the
    homography of the four outermost corners (exact for a plane seen by a pinhole camera) have
    the board's colours (black where ``a + b`` is even for the square ``a, b`` of the texture)
    wins. None if no candidate fits.
    """
    c, r = board.cols - 1, board.rows - 1
    extremes = np.array([[0, 0], [c, 0], [0, r], [c, r]], dtype=np.float32)
    a, b = np.meshgrid(np.arange(1, board.cols), np.arange(1, board.rows))
    centres = np.column_stack((a.ravel() - 0.5, b.ravel() - 0.5)).astype(np.float32)
    black = (a.ravel() + b.ravel()) % 2 == 0
    for candidate in (grid, grid[::-1, ::-1], grid[::-1, :], grid[:, ::-1]):
        pixels = candidate.reshape(-1, 2)
        x_axis, y_axis = pixels[1] - pixels[0], pixels[board.cols] - pixels[0]
        if x_axis[0] * y_axis[1] - x_axis[1] * y_axis[0] <= 0:
            continue
        corners = candidate[[0, 0, -1, -1], [0, -1, 0, -1]].astype(np.float32)
        H = cv2.getPerspectiveTransform(extremes, corners)
        samples = cv2.perspectiveTransform(centres[None], H)[0]
        cols = np.clip(np.rint(samples[:, 0]).astype(int), 0, gray.shape[1] - 1)
        rows = np.clip(np.rint(samples[:, 1]).astype(int), 0, gray.shape[0] - 1)
        values = gray[rows, cols].astype(float)
        if values[black].mean() < values[~black].mean():
            return pixels
    return None
