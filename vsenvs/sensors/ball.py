"""Red-ball RGB-D detector of paper 001 §5: difference of Gaussians on the red channel, depth there.

The ball is found in the RGB image as the strongest local maximum of a difference-of-Gaussians
(DoG) filter applied to the red excess ``R - (G + B) / 2`` (the red channel with white and grey
rejected). Its image centre is refined to the centroid of the ball's silhouette around that
maximum (the DoG maximum of a shaded or large disc sits off-centre; a disc's centroid is the
projection of the sphere's centre to a small fraction of a pixel). The depth is read there
(median of the valid silhouette depths in a small window), back-projected by 002 Eq. (2), and
the ball radius is added along the viewing ray, because the sensor sees the ball's front
surface: the ray through the centre's projection meets the sphere at range ``|c| - radius``.
Everything is in the OpenCV camera frame of ``vsenvs.camera``; the caller maps it to
the world with the sensor's extrinsics.
"""

from __future__ import annotations

import cv2
import numpy as np

from vsenvs.camera import CameraModel, blob_depth

__all__ = ["detect_ball", "red_excess"]


def red_excess(rgb: np.ndarray) -> np.ndarray:
    """``max(R - (G + B) / 2, 0)`` per pixel (float, 0..255): high on red, 0 on white and grey."""
    channels = np.asarray(rgb, dtype=np.float32)
    excess = channels[..., 0] - 0.5 * (channels[..., 1] + channels[..., 2])
    return np.maximum(excess, 0.0)


def detect_ball(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    radius: float,
    sigmas_px: tuple[float, float] = (2.0, 16.0),
    min_response: float = 30.0,
    min_excess: float = 2.0,
) -> np.ndarray | None:
    """Centre ``(3,)`` (m, OpenCV camera frame) of a red ball of ``radius`` (m), or None.

    Args:
        rgb: ``(H, W, 3)`` uint8 image of ``camera``.
        depth: ``(H, W)`` metric depth along the optical axis (m); NaN or <= 0 where invalid.
        camera: the intrinsics of both images (registered RGB-D).
        radius: ball radius (m).
        sigmas_px: the DoG's inner and outer Gaussian standard deviations (px).
        min_response: DoG peak below which no ball is reported (red-excess units, 0..255).
        min_excess: red excess above which a pixel may belong to the ball (0..255).

    The ball's silhouette is the connected region around the DoG peak of pixels with some red
    excess whose depth is within 1.5 radii of the depth at the peak (colour alone would lose
    the shaded side of the ball and bias the centroid). Returns None when the DoG peak is below
    ``min_response`` or has no red excess or valid depth, or the silhouette touches the image
    border (the ball is partly out of view and its centroid would be biased).
    """
    rgb, depth = camera.check_rgbd(rgb, depth)
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive (m), got {radius}")
    inner, outer = sigmas_px
    if not 0 < inner < outer:
        raise ValueError(f"sigmas_px must satisfy 0 < inner < outer, got {sigmas_px}")
    excess = red_excess(rgb)
    peak = _dog_peak(excess, inner, outer, min_response)
    if peak is None:
        return None
    v, u = peak
    peak_depth = depth[v, u]
    if not (np.isfinite(peak_depth) and peak_depth > 0):
        return None
    near = np.abs(np.nan_to_num(depth, nan=np.inf) - peak_depth) <= 1.5 * radius
    mask = ((excess > min_excess) & near).astype(np.uint8)
    if not mask[v, u]:
        return None
    _, labels = cv2.connectedComponents(mask, connectivity=8)
    found = blob_depth(depth, labels == labels[v, u])
    if found is None:
        return None
    centre, front = found
    return camera.sphere_centres(centre[None], [front], radius)[0]


def _dog_peak(
    excess: np.ndarray, inner: float, outer: float, min_response: float
) -> tuple[int, int] | None:
    """``(v, u)`` of the DoG maximum of ``excess`` (the first in raster order), or None when it
    is below ``min_response``: the whole image's, computed only where it can reach that.

    The DoG is at most the inner blur (the outer one is >= 0 on an excess >= 0), a weighted
    mean of the excess within the inner kernel's radius; so it reaches ``min_response`` only
    within that radius of a pixel of excess ``>= min_response`` (0.99 of it, for the float
    sums). The blurs run on that box grown by the outer kernel's radius (clipped to the
    image), which gives the box the values of blurring the whole image; the box is the ball's
    and its shading's, a few percent of a frame.
    """
    strong_rows, strong_cols = np.nonzero(excess >= 0.99 * min_response)
    if strong_rows.size == 0:
        return None
    height, width = excess.shape
    r_in, r_out = _gaussian_radius(inner), _gaussian_radius(outer)
    low = np.array([strong_rows.min(), strong_cols.min()]) - r_in
    high = np.array([strong_rows.max(), strong_cols.max()]) + r_in + 1
    box_low, box_high = np.maximum(low, 0), np.minimum(high, (height, width))
    crop_low = np.maximum(box_low - r_out, 0)
    crop_high = np.minimum(box_high + r_out, (height, width))
    crop = excess[crop_low[0] : crop_high[0], crop_low[1] : crop_high[1]]
    dog = cv2.GaussianBlur(crop, (2 * r_in + 1,) * 2, inner) - cv2.GaussianBlur(
        crop, (2 * r_out + 1,) * 2, outer
    )
    (r0, c0), (r1, c1) = box_low - crop_low, box_high - crop_low
    dog = dog[r0:r1, c0:c1]
    v, u = np.unravel_index(np.argmax(dog), dog.shape)
    if dog[v, u] < min_response:
        return None
    return int(v + box_low[0]), int(u + box_low[1])


def _gaussian_radius(sigma: float) -> int:
    """Radius (px) of the kernel ``cv2.GaussianBlur`` picks for ``sigma`` on a float image."""
    return (int(round(8 * sigma + 1)) | 1) // 2
