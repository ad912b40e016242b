"""Coloured point markers seen by an RGB-D camera: the 3-D features ``s_i`` of paper 002 (Eq. (2)).

Each of the n feature points carries a marker of its own hue (:func:`marker_colors`), which
identifies it in the image, so no matching step is needed. :func:`detect_markers` segments each
marker by its hue distance (shading scales a colour but keeps its hue; grey, white and specular
highlights are rejected by a saturation floor), takes the centroid of its largest connected
blob, reads the depth there (:func:`vsenvs.camera.blob_depth`) and back-projects it by
002 Eq. (2) in the OpenCV camera frame. For spherical markers of radius r the front-surface
point is moved by r along the viewing ray to the sphere's centre; r = 0 is a flat marker.

For the scene builder: give marker k the MJCF ``rgba = (*marker_colors(n)[k], 1)`` and keep
other saturated colours out of the scene (grey, white and black are ignored).
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from vsenvs.camera import CameraModel, blob_depth

__all__ = ["detect_markers", "marker_colors"]


def marker_colors(n: int) -> np.ndarray:
    """``(n, 3)`` RGB colours in [0, 1], full saturation and value, hues ``360° k / n``."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n}")
    return np.array([colorsys.hsv_to_rgb(k / n, 1.0, 1.0) for k in range(int(n))])


def detect_markers(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    colors: np.ndarray,
    radius: float = 0.0,
    min_pixels: int = 12,
    min_saturation: float = 0.5,
    min_value: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """3-D points of the coloured markers in an RGB-D frame (002 Eq. (2)).

    Args:
        rgb: ``(H, W, 3)`` uint8 image of ``camera``.
        depth: ``(H, W)`` metric depth along the optical axis (m); NaN or <= 0 where invalid.
        camera: the intrinsics of both images (registered RGB-D).
        colors: ``(n, 3)`` RGB in [0, 1] of the markers, distinct saturated hues.
        radius: marker sphere radius (m); 0 for flat markers.
        min_pixels: a marker whose largest blob has fewer pixels is not visible.
        min_saturation, min_value: HSV floors (0..1) of a marker pixel.

    Returns ``(points_cv (n, 3) m, visible (n,) bool)``. Row k is NaN where marker k is not
    visible: fewer than ``min_pixels`` pixels of its hue (hidden or out of view), its blob cut
    by the image border, or no valid depth at its centroid. A partly occluded marker stays
    visible with its centroid biased towards the visible part.
    """
    rgb, depth = camera.check_rgbd(rgb, depth)
    hues = _marker_hues(colors)
    if not (np.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be finite and non-negative (m), got {radius}")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)
    coloured = (hsv[..., 1] >= 255 * min_saturation) & (hsv[..., 2] >= 255 * min_value)
    candidates = np.flatnonzero(coloured)
    hue = hsv[..., 0].ravel()[candidates] * (360.0 / 256.0)
    distance = np.abs((hue[:, None] - hues[None, :] + 180.0) % 360.0 - 180.0)
    nearest = np.argmin(distance, axis=1)
    close = distance[np.arange(len(candidates)), nearest] <= _hue_tolerance(hues)
    rows, cols = np.divmod(candidates[close], rgb.shape[1])
    marker = nearest[close]
    points = np.full((len(hues), 3), np.nan)
    for k in range(len(hues)):
        mine = marker == k
        if np.count_nonzero(mine) < min_pixels:  # then so is its largest blob
            continue
        blob, (u0, v0) = _largest_blob(rows[mine], cols[mine], rgb.shape[:2])
        if np.count_nonzero(blob) < min_pixels:
            continue
        window = (slice(v0, v0 + blob.shape[0]), slice(u0, u0 + blob.shape[1]))
        found = blob_depth(depth[window], blob)
        if found is not None:
            centroid, front = found
            centroid = centroid + (u0, v0)
            points[k] = camera.sphere_centres(centroid[None], [front], radius)[0]
    return points, ~np.isnan(points[:, 0])


#: Pixels around a marker's box in :func:`_largest_blob`: one keeps a blob off the box's edge
#: unless it is on the image's, and the depth window of ``blob_depth`` (at most 3 px around
#: the centroid) inside the box.
_BOX_MARGIN = 4


def _largest_blob(
    rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]
) -> tuple[np.ndarray, tuple[int, int]]:
    """The largest 8-connected blob of the pixels ``(rows, cols)`` of an image of ``shape``, as
    a mask over their bounding box grown by :data:`_BOX_MARGIN` (clipped to the image), and
    that box's corner ``(u0, v0)``. The blobs and their order are those of the whole image's
    (no pixel of the set is outside the box), in the time of the box's pixels."""
    v0, u0 = max(rows.min() - _BOX_MARGIN, 0), max(cols.min() - _BOX_MARGIN, 0)
    v1 = min(rows.max() + _BOX_MARGIN + 1, shape[0])
    u1 = min(cols.max() + _BOX_MARGIN + 1, shape[1])
    mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
    mask[rows - v0, cols - u0] = 1
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == largest, (int(u0), int(v0))


def _marker_hues(colors: np.ndarray) -> np.ndarray:
    """Hues (deg) of the marker colours, quantised exactly as the image's are."""
    colors = np.asarray(colors, dtype=float)
    if colors.ndim != 2 or colors.shape[1] != 3 or len(colors) == 0:
        raise ValueError(f"colors must have shape (n, 3), got {colors.shape}")
    if not np.all(np.isfinite(colors)) or colors.min() < 0 or colors.max() > 1:
        raise ValueError("colors must be RGB values in [0, 1]")
    swatch = np.rint(255 * colors).astype(np.uint8)[None]
    hsv = cv2.cvtColor(swatch, cv2.COLOR_RGB2HSV_FULL)[0].astype(float)
    if hsv[:, 1].min() < 128:
        raise ValueError("every marker colour must be saturated (HSV saturation >= 0.5)")
    return hsv[:, 0] * (360.0 / 256.0)


def _hue_tolerance(hues: np.ndarray) -> float:
    """Half-width (deg) of each marker's hue window: a quarter of the closest hue gap, <= 15°."""
    if len(hues) == 1:
        return 15.0
    gaps = np.abs((hues[:, None] - hues[None, :] + 180.0) % 360.0 - 180.0)
    closest = gaps[~np.eye(len(hues), dtype=bool)].min()
    if closest < 8.0:
        raise ValueError(f"marker hues must differ by at least 8 deg, closest pair {closest:.1f}")
    return min(15.0, closest / 4.0)
