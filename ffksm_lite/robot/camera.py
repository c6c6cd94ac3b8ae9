"""The pinhole camera: intrinsics, extrinsics, projection and pixel rays.

Conventions:

* Camera frame is OpenCV's: x right, y down, z forward (along the optical axis).
* ``T_world_cam`` (4, 4) maps camera-frame points to the world.
* Pixel coordinates (u, v) = (column, row) with the *centre* of pixel (c, r) at (c, r):
  ``u = fx * x / z + cx``, ``v = fy * y / z + cy``.

pybullet's TinyRenderer (the only renderer in headless DIRECT mode) does not sample pixel
centres: measured here, it decides pixel (c, r) at the point that an ideal centred camera calls
(c + 0.5, r - 0.5). A camera made by :func:`look_at` with ``sampling="tiny_renderer"`` bakes that
offset into (cx, cy) so that rays cast through pixel (c, r) pass where the renderer looked; the
test ``tests/test_camera.py`` checks it by rendering. A real camera uses ``sampling="centre"``.
Notebook ``01_data_collection`` shows the camera; ``03_self_model`` casts its rays.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ffksm_lite.robot.transforms import apply_T, invert_T

__all__ = ["PinholeCamera", "look_at", "TINY_RENDERER_OFFSET_PX"]

# (du, dv) from pixel centres to where TinyRenderer samples, in pixels (measured, see module doc).
TINY_RENDERER_OFFSET_PX = (0.5, -0.5)


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera; all lengths in metres, angles in degrees.

    ``fov_deg`` is the vertical field of view (as pybullet defines it).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_world_cam: np.ndarray = field(repr=False)
    near_m: float = 0.05
    far_m: float = 3.0
    fov_deg: float = 42.0

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        T = np.asarray(self.T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise ValueError("T_world_cam must be a rigid (4, 4) transform")
        object.__setattr__(self, "T_world_cam", T)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position_world(self) -> np.ndarray:
        return self.T_world_cam[:3, 3].copy()

    def project(self, X_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points (N, 3) to pixel coordinates u (N,), v (N,) and depth z (N,) in metres."""
        X_cam = apply_T(invert_T(self.T_world_cam), np.asarray(X_world, dtype=float).reshape(-1, 3))
        z = X_cam[:, 2]
        return self.fx * X_cam[:, 0] / z + self.cx, self.fy * X_cam[:, 1] / z + self.cy, z

    def pixel_rays(self, rows=None, cols=None) -> tuple[np.ndarray, np.ndarray]:
        """Rays through pixels: origins (N, 3) and unit directions (N, 3) in the world frame.

        With no arguments, all pixels in row-major order (N = height * width). ``rows`` and
        ``cols`` are integer arrays of the same shape selecting pixels.
        """
        if rows is None and cols is None:
            rows, cols = np.meshgrid(np.arange(self.height), np.arange(self.width), indexing="ij")
        rows = np.asarray(rows, dtype=float).reshape(-1)
        cols = np.asarray(cols, dtype=float).reshape(-1)
        d_cam = np.stack([(cols - self.cx) / self.fx, (rows - self.cy) / self.fy, np.ones_like(cols)], axis=1)
        d_world = d_cam @ self.T_world_cam[:3, :3].T
        d_world /= np.linalg.norm(d_world, axis=1, keepdims=True)
        return np.broadcast_to(self.position_world, d_world.shape).copy(), d_world

    def pybullet_view_matrix(self) -> list[float]:
        """pybullet's 16-float view matrix (column-major OpenGL world->eye)."""
        T_cam_gl = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL eye: x right, y up, looking along -z
        view = invert_T(self.T_world_cam @ T_cam_gl)
        return view.T.reshape(-1).tolist()

    def pybullet_projection_matrix(self) -> list[float]:
        """pybullet's 16-float projection matrix for this camera's fov and aspect."""
        n, f = self.near_m, self.far_m
        t = np.tan(np.radians(self.fov_deg) / 2)
        aspect = self.width / self.height
        P = np.array(
            [
                [1 / (aspect * t), 0, 0, 0],
                [0, 1 / t, 0, 0],
                [0, 0, (f + n) / (n - f), 2 * f * n / (n - f)],
                [0, 0, -1, 0],
            ]
        )
        return P.T.reshape(-1).tolist()

    def to_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "T_world_cam": self.T_world_cam.tolist(),
            "near_m": self.near_m,
            "far_m": self.far_m,
            "fov_deg": self.fov_deg,
            "convention": "OpenCV camera frame (x right, y down, z forward); pixel (c, r) centre at (c, r)",
        }

    @classmethod
    def from_dict(cls, d: dict) -> PinholeCamera:
        keys = ("width", "height", "fx", "fy", "cx", "cy", "T_world_cam", "near_m", "far_m", "fov_deg")
        missing = [k for k in keys if k not in d]
        if missing:
            raise ValueError(f"camera description lacks {missing}")
        return cls(**{k: (np.asarray(d[k]) if k == "T_world_cam" else d[k]) for k in keys})


def look_at(
    eye_world,
    target_world,
    up_world=(0.0, 0.0, 1.0),
    fov_deg: float = 42.0,
    width: int = 100,
    height: int = 100,
    near_m: float = 0.05,
    far_m: float = 3.0,
    sampling: str = "tiny_renderer",
) -> PinholeCamera:
    """A camera at ``eye_world`` aimed at ``target_world``, with square pixels.

    ``sampling``: 'tiny_renderer' (pybullet's renders; see the module docstring) or 'centre'.
    """
    if sampling not in ("tiny_renderer", "centre"):
        raise ValueError(f"sampling must be 'tiny_renderer' or 'centre', got {sampling!r}")
    eye, target = np.asarray(eye_world, float), np.asarray(target_world, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up_world, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("up vector is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    fy = (height / 2) / np.tan(np.radians(fov_deg) / 2)
    du, dv = TINY_RENDERER_OFFSET_PX if sampling == "tiny_renderer" else (0.0, 0.0)
    cx, cy = width / 2 - 0.5 + du, height / 2 - 0.5 + dv
    return PinholeCamera(width, height, fy, fy, cx, cy, T, near_m, far_m, fov_deg)
