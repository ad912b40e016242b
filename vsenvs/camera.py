"""Pinhole camera model shared by every sensor: intrinsics, frames, projection (002 Eqs. (1)-(2)).

Conventions (used by all of ``vsenvs.sensors``):

* **OpenCV camera frame** ("cv"): x right, y down, z forward along the optical axis. Every
  perception function takes and returns points in this frame, in metres.
* **MuJoCo camera frame** ("mj"): x right, y up, the camera looks along -z. A frame's
  orientation converts by ``R_world_cv = R_world_mj @ MJ_TO_CV`` with
  ``MJ_TO_CV = diag(1, -1, -1)``; the origin is shared (:func:`mj_to_cv`).
* **Pixels** ``(u, v)``: u along image columns (right), v along rows (down); integer
  coordinates are pixel *centres*, so pixel ``(0, 0)`` covers ``[-0.5, 0.5)^2`` and the image
  covers ``[-0.5, W - 0.5) x [-0.5, H - 0.5)``. This is OpenCV's convention and matches the
  row/column indices of the arrays returned by ``mujoco.Renderer`` (already flipped top-down).
* **Depth** is metric, in metres, along the optical axis (the z of the point in the cv frame),
  not the distance along the ray. ``mujoco.Renderer`` with depth rendering enabled returns
  exactly this quantity, so no conversion of its output is needed (tested in
  ``tests/test_camera.py``).

MuJoCo's renderer places the principal point at the image centre, ``((W - 1)/2, (H - 1)/2)``
in this pixel convention (using ``W/2`` would bias every pixel by 0.5 px), with square pixels
and the vertical field of view ``fovy``: ``f = (H/2) / tan(fovy/2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from controllers import validate

__all__ = [
    "MJ_TO_CV",
    "CameraModel",
    "blob_depth",
    "intrinsics_error",
    "mj_to_cv",
    "transform_points",
]

MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
MJ_TO_CV.setflags(write=False)


def mj_to_cv(T_world_mj: np.ndarray) -> np.ndarray:
    """Pose of the OpenCV camera frame from the pose of the MuJoCo camera frame.

    ``T_world_mj`` is a 3x3 rotation or a 4x4 pose of the MuJoCo camera (e.g. built from
    ``data.cam_xmat`` and ``data.cam_xpos``); returns the same kind with
    ``R_world_cv = R_world_mj @ MJ_TO_CV`` and the same origin. The map is its own inverse, so
    it also converts an OpenCV camera pose back to MuJoCo's (to place an MJCF camera).
    """
    T = np.asarray(T_world_mj, dtype=float)
    if T.shape not in ((3, 3), (4, 4)) or not np.isfinite(T).all():
        raise ValueError(f"expected a finite 3x3 rotation or 4x4 pose, got shape {T.shape}")
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ MJ_TO_CV
    return out


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Points ``(N, 3)`` given in frame b expressed in frame a: ``R p + t`` with ``T_a_b``;
    with a batch axis, ``(B, N, 3)`` by ``(B, 4, 4)`` (the batched environments)."""
    T = np.asarray(T_a_b, dtype=float)
    if T.shape[-2:] != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"T_a_b must be a finite 4x4 transform, got shape {T.shape}")
    if T.ndim == 2:
        points = _finite(points_b, 3, "points_b")
    else:
        points = np.asarray(points_b, dtype=float)
        if points.shape[:-2] != T.shape[:-2] or points.shape[-1] != 3:
            raise ValueError(
                f"points_b must have shape {T.shape[:-2]} + (N, 3), got {points.shape}"
            )
    return points @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3]


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics ``K`` of a pinhole camera (002 Eq. (1)) and its image size.

    Args:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels (pixel-centre convention of the module docstring).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if int(self.width) != self.width or int(self.height) != self.height:
            raise ValueError(f"image size must be integer, got {self.width}x{self.height}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(values)) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be finite and positive, got {values}")

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float) -> CameraModel:
        """The camera MuJoCo renders for an MJCF camera with vertical field of view ``fovy_deg``.

        ``fx = fy = (H/2) / tan(fovy/2)``, ``cx = (W - 1)/2``, ``cy = (H - 1)/2``.
        """
        if not 0.0 < fovy_deg < 180.0:
            raise ValueError(f"fovy_deg must lie in (0, 180), got {fovy_deg}")
        f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2.0)
        return cls(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    def perceived(self, error: np.ndarray) -> CameraModel:
        """The model perception uses when its calibration is off by ``error``.

        ``error`` (4,): relative errors of ``(fx, fy, cx, cy)``, each scaled by ``1 + error_k``
        (:func:`intrinsics_error` validates it). The image size is the same.
        """
        e = intrinsics_error(error)
        fx, fy, cx, cy = np.array([self.fx, self.fy, self.cx, self.cy]) * (1.0 + e)
        return CameraModel(self.width, self.height, float(fx), float(fy), float(cx), float(cy))

    def seen_as(self, perceived: CameraModel) -> np.ndarray:
        """``M = K'^{-1} K`` (3, 3): a point ``p`` (cv frame) is back-projected as ``M p``.

        Projecting with this camera's ``K`` and back-projecting the pixel at the true depth
        with the ``perceived`` model's ``K'`` is linear in ``p``, so it also holds for points
        behind the camera; it is exactly the identity when both models are equal.
        """
        M = np.eye(3)
        M[0, 0], M[1, 1] = self.fx / perceived.fx, self.fy / perceived.fy
        M[0, 2], M[1, 2] = (
            (self.cx - perceived.cx) / perceived.fx,
            (self.cy - perceived.cy) / perceived.fy,
        )
        return M

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view (degrees) to give the MJCF camera: ``2 atan((H/2)/fy)``."""
        return float(np.degrees(2.0 * np.arctan(0.5 * self.height / self.fy)))

    @property
    def K(self) -> np.ndarray:
        """3x3 calibration matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (002 Eq. (1))."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_cv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pinhole projection of points ``(N, 3)`` (m) in the OpenCV camera frame.

        Returns ``(pixels (N, 2), depth (N,) m, in_front (N,) bool)``: ``u = fx x/z + cx``,
        ``v = fy y/z + cy``, ``depth = z``; ``in_front`` is ``z > 0``, and the pixels of points
        not in front are NaN. Whether a pixel lies on the image is :meth:`in_image`. A single
        point ``(3,)`` is taken as ``(1, 3)`` (likewise a single pixel in :meth:`back_project`);
        ``(B, N, 3)`` (a batch of point sets) gives ``(B, N, 2)``, ``(B, N)``, ``(B, N)``.
        """
        points = _finite(points_cv, 3, "points_cv", batched=True)
        z = points[..., 2]
        in_front = z > 0.0
        safe_z = np.where(in_front, z, np.nan)
        pixels = np.empty((*points.shape[:-1], 2))
        pixels[..., 0] = self.fx * points[..., 0] / safe_z + self.cx
        pixels[..., 1] = self.fy * points[..., 1] / safe_z + self.cy
        return pixels, z.copy(), in_front

    def back_project(self, pixels: np.ndarray, depth: ArrayLike) -> np.ndarray:
        """Points ``(N, 3)`` in the OpenCV camera frame, ``p = K^{-1} (u z, v z, z)`` (002 Eq. (2)).

        ``pixels`` is ``(N, 2)``; ``depth`` ``(N,)`` is metric depth along the optical axis (m).
        """
        pixels = _finite(pixels, 2, "pixels")
        depth = np.asarray(depth, dtype=float).reshape(-1)
        if depth.shape != (len(pixels),) or not np.all(np.isfinite(depth)):
            raise ValueError(f"depth must be finite with shape ({len(pixels)},), got {depth.shape}")
        x = (pixels[:, 0] - self.cx) / self.fx * depth
        y = (pixels[:, 1] - self.cy) / self.fy * depth
        return np.column_stack((x, y, depth))

    def sphere_centres(
        self, pixels: np.ndarray, front_depth: ArrayLike, radius: float
    ) -> np.ndarray:
        """Centres ``(N, 3)`` (m) of spheres of ``radius`` (m) seen at ``pixels`` ``(N, 2)``.

        ``front_depth`` ``(N,)`` is the depth (m) read at the projection of each centre: the ray
        through it meets the sphere first at range ``|c| - radius``, so the back-projected
        surface point (002 Eq. (2)) is moved by ``radius`` along the ray. ``radius = 0`` gives
        :meth:`back_project` (a flat marker).
        """
        if not (np.isfinite(radius) and radius >= 0):
            raise ValueError(f"radius must be finite and non-negative (m), got {radius}")
        surface = self.back_project(pixels, front_depth)
        return surface + radius * surface / np.linalg.norm(surface, axis=1, keepdims=True)

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """Mask ``(N,)``: the pixel falls on the image, ``-0.5 <= u < W - 0.5`` (same for v).

        NaN pixels (points behind the camera from :meth:`project`) are outside.
        """
        pixels = np.asarray(pixels, dtype=float)
        if pixels.ndim < 2 or pixels.shape[-1] != 2:
            raise ValueError(f"pixels must have shape (N, 2) or (B, N, 2), got {pixels.shape}")
        u, v = pixels[..., 0], pixels[..., 1]
        return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)

    def check_rgbd(self, rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Validate an RGB-D frame of this camera; returns ``(rgb uint8, depth float m)``.

        ``rgb`` must be ``(H, W, 3)`` uint8 and ``depth`` ``(H, W)`` metric depth along the
        optical axis; depth may hold NaN or non-positive values where no surface was seen.
        """
        rgb = np.asarray(rgb)
        depth = np.asarray(depth, dtype=float)
        shape = (self.height, self.width)
        if rgb.shape != (*shape, 3) or rgb.dtype != np.uint8:
            raise ValueError(
                f"rgb must be uint8 with shape {(*shape, 3)}, got {rgb.dtype} {rgb.shape}"
            )
        if depth.shape != shape:
            raise ValueError(f"depth must have shape {shape}, got {depth.shape}")
        return rgb, depth


#: ``intrinsics_error``: each relative error of ``(fx, fy, cx, cy)`` in (-0.5, 0.5).
INTRINSICS_ERROR = validate.Interval(-0.5, 0.5, low_open=True, high_open=True)


def intrinsics_error(value: float | np.ndarray) -> np.ndarray:
    """The ``intrinsics_error`` kwarg as (4,) relative errors of ``(fx, fy, cx, cy)``.

    A number applies to all four; each must lie in (-0.5, 0.5). A sequence or array is the
    four (a ragged one is a ValueError naming the kwarg, not numpy's).
    """
    if isinstance(value, list | tuple | np.ndarray):
        return INTRINSICS_ERROR.vector("intrinsics_error", value, (4,))
    e = INTRINSICS_ERROR.real("intrinsics_error", value)
    return np.full(4, e)


def blob_depth(depth: np.ndarray, blob: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Centroid ``(u, v)`` (px) of a blob mask ``(H, W)`` and the depth (m) read there, or None.

    The depth is the median of the blob's valid depths (finite, > 0) in a window around the
    centroid whose half-size is a quarter of the blob's equivalent radius, clipped to 1..3 px
    (small enough that a sphere's surface stays within a fraction of a millimetre of its depth
    at the centre). None when the blob is empty, touches the image border (it is cut by the
    border and its centroid would be biased), or has no valid depth there.
    """
    rows, cols = np.nonzero(blob)
    if rows.size == 0 or min(rows.min(), cols.min()) == 0:
        return None
    if rows.max() == blob.shape[0] - 1 or cols.max() == blob.shape[1] - 1:
        return None
    centroid = np.array([cols.mean(), rows.mean()])
    half = int(np.clip(round(np.sqrt(rows.size / np.pi) / 4), 1, 3))
    u, v = np.rint(centroid).astype(int)
    window = (slice(v - half, v + half + 1), slice(u - half, u + half + 1))
    values = depth[window][blob[window]]
    values = values[np.isfinite(values) & (values > 0)]
    return (centroid, float(np.median(values))) if values.size else None


def _finite(array: np.ndarray, columns: int, name: str, batched: bool = False) -> np.ndarray:
    """``array`` as a float ``(N, columns)`` array (a single row is accepted; ``batched``:
    also ``(B, N, columns)``), all finite."""
    out = np.asarray(array, dtype=float)
    if out.ndim == 1:
        out = out[None, :]
    if out.ndim not in ((2, 3) if batched else (2,)) or out.shape[-1] != columns:
        raise ValueError(f"{name} must have shape (N, {columns}), got {np.shape(array)}")
    if not np.isfinite(out).all():
        raise ValueError(f"{name} must be finite")
    return out
