"""Cameras for a real rig: one small interface, several sources, and the per-rig frame transform.

Every camera speaks the :class:`Camera` protocol, beside the robot's
:class:`~ffksm_lite.robot.backend.RobotBackend`: ``connect()``, ``read() -> rgb`` ((H, W, 3) uint8,
already transformed), ``disconnect()``, and a context manager; ``read`` raises :class:`CameraError`
(saying which camera and what happened) when no frame comes after ``retries`` more tries. Sources: :class:`OpenCVCamera` (a device index or path, or a video file,
through OpenCV), :class:`ImageFolderCamera` (a folder of images, in name order) and
:class:`EmulatorCamera` (the emulated rig's pybullet view, with sensor noise and a fault option).
:class:`FrameTransform` is the rig's crop, rotation and resize, stored with a dataset so that
frames of the same rig always come out the same size.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Camera",
    "CameraBase",
    "CameraError",
    "FrameTransform",
    "OpenCVCamera",
    "ImageFolderCamera",
    "EmulatorCamera",
    "open_camera",
]


class CameraError(RuntimeError):
    """A camera gave no usable frame."""


@dataclass(frozen=True)
class FrameTransform:
    """Crop (x, y, width, height in pixels of the raw frame), then rotate (multiples of 90 deg,
    counter-clockwise), then resize to (width, height)."""

    crop: tuple[int, int, int, int] | None = None
    rotate_deg: int = 0
    size: tuple[int, int] | None = None

    def __post_init__(self):
        if self.rotate_deg % 90:
            raise ValueError(f"rotate_deg must be a multiple of 90, got {self.rotate_deg}")
        if self.crop is not None and (len(self.crop) != 4 or min(self.crop[2:]) <= 0 or min(self.crop[:2]) < 0):
            raise ValueError(f"crop must be (x, y, width, height) with positive size, got {self.crop}")
        if self.size is not None and (len(self.size) != 2 or min(self.size) <= 0):
            raise ValueError(f"size must be (width, height), positive, got {self.size}")

    def apply(self, rgb: np.ndarray) -> np.ndarray:
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"a frame must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
        if self.crop is not None:
            x, y, w, h = self.crop
            if x + w > img.shape[1] or y + h > img.shape[0]:
                raise ValueError(f"crop {self.crop} does not fit a {img.shape[1]}x{img.shape[0]} frame")
            img = img[y : y + h, x : x + w]
        if self.rotate_deg:
            img = np.rot90(img, self.rotate_deg // 90)
        if self.size is not None and (img.shape[1], img.shape[0]) != tuple(self.size):
            from PIL import Image

            img = np.asarray(Image.fromarray(np.ascontiguousarray(img)).resize(tuple(self.size), Image.BILINEAR))
        return np.ascontiguousarray(img)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FrameTransform:
        return cls(
            tuple(d["crop"]) if d.get("crop") else None, int(d.get("rotate_deg", 0)), tuple(d["size"]) if d.get("size") else None
        )


@runtime_checkable
class Camera(Protocol):
    """What the rig needs of a camera, beside :class:`~ffksm_lite.robot.backend.RobotBackend`: connect,
    read one RGB frame (H, W, 3) uint8 after the rig's :class:`FrameTransform`, disconnect; a
    context manager that connects and disconnects. ``read`` raises :class:`CameraError` (naming the
    camera) when no frame comes after its retries."""

    def connect(self) -> Camera: ...

    def read(self) -> np.ndarray: ...

    def disconnect(self) -> None: ...

    def __enter__(self) -> Camera: ...

    def __exit__(self, *exc) -> None: ...


class CameraBase:
    """connect / disconnect that do nothing and the context manager, for cameras that need no more."""

    def connect(self):
        return self

    def disconnect(self) -> None:
        pass

    def __enter__(self):
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.disconnect()


class OpenCVCamera(CameraBase):
    """A camera device (index or path) or a video file, read with OpenCV; frames converted to RGB."""

    def __init__(self, source: int | str, transform: FrameTransform | None = None, retries: int = 2):
        try:
            import cv2
        except ImportError as exc:
            raise CameraError("OpenCV is needed for camera devices and video files (pip install opencv-python-headless)") from exc
        self._cv2, self.source, self.retries = cv2, source, retries
        self.transform = transform or FrameTransform()
        self._cap = cv2.VideoCapture(source)
        if not self._cap.isOpened():
            raise CameraError(f"camera {source!r}: cannot open it")
        self.frames_read = 0

    def read(self) -> np.ndarray:
        for _ in range(self.retries + 1):
            ok, bgr = self._cap.read()
            if ok and bgr is not None:
                self.frames_read += 1
                return self.transform.apply(self._cv2.cvtColor(bgr, self._cv2.COLOR_BGR2RGB))
        raise CameraError(
            f"camera {self.source!r}: no frame after {self.retries + 1} tries ({self.frames_read} frames read before)"
        )

    def connect(self) -> OpenCVCamera:
        if not self._cap.isOpened() and not self._cap.open(self.source):
            raise CameraError(f"camera {self.source!r}: cannot open it")
        return self

    def disconnect(self) -> None:
        self._cap.release()


class ImageFolderCamera(CameraBase):
    """The images of a folder (png, jpg), one per read, in name order."""

    def __init__(self, folder: str | Path, transform: FrameTransform | None = None):
        self.folder = Path(folder)
        self.paths = (
            sorted(p for p in self.folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
            if self.folder.is_dir()
            else []
        )
        if not self.paths:
            raise CameraError(f"{self.folder}: no .png or .jpg images there")
        self.transform = transform or FrameTransform()
        self._next = 0

    def read(self) -> np.ndarray:
        from PIL import Image, UnidentifiedImageError

        if self._next >= len(self.paths):
            raise CameraError(f"{self.folder}: no more images after {len(self.paths)}")
        path = self.paths[self._next]
        self._next += 1
        try:
            rgb = np.asarray(Image.open(path).convert("RGB"))
        except (OSError, UnidentifiedImageError) as exc:
            raise CameraError(f"{path}: not a readable image ({exc})") from exc
        return self.transform.apply(rgb)


class EmulatorCamera(CameraBase):
    """The emulated rig's camera: renders the emulator's arm (``backend.bus.port.emulator``) in its room.

    Sensor noise (Gaussian, SD in grey levels), the room's brightness drift and the no-frame fault
    probability come from the emulator's configuration (the ``noise``, ``lighting`` and ``nofr``
    options of its URL) unless given here.
    """

    def __init__(
        self,
        backend,
        noise_sd: float | None = None,
        fail: float | None = None,
        retries: int = 2,
        seed: int = 0,
        transform: FrameTransform | None = None,
    ):
        self.backend, self.noise_sd, self.fail, self.retries = backend, noise_sd, fail, retries
        self.transform = transform or FrameTransform()
        self._rng = np.random.default_rng(seed)

    def emulator(self):
        emulator = getattr(getattr(self.backend.bus, "port", None), "emulator", None)
        if emulator is None:
            raise CameraError(f"{self.backend.port_name}: EmulatorCamera needs a connected emulated:// port")
        return emulator

    def read(self) -> np.ndarray:
        emulator = self.emulator()
        cfg = emulator.config
        noise_sd = cfg.noise if self.noise_sd is None else self.noise_sd
        fail = cfg.nofr if self.fail is None else self.fail
        for _ in range(self.retries + 1):
            if self._rng.random() >= fail:
                emulator.advance()
                rgb = emulator.sim.render()[0].astype(np.float32) * emulator.brightness()
                rgb += self._rng.normal(0.0, noise_sd, rgb.shape)
                return self.transform.apply(np.clip(np.round(rgb), 0, 255).astype(np.uint8))
        raise CameraError(f"emulated camera: no frame after {self.retries + 1} tries")


def open_camera(spec: str, transform: FrameTransform | None = None):
    """``"0"`` (a device index), a device path, a video file, or a folder of images."""
    if spec.isdigit():
        return OpenCVCamera(int(spec), transform)
    p = Path(spec)
    if p.is_dir():
        return ImageFolderCamera(p, transform)
    if not p.exists():
        raise CameraError(f"{spec}: no such camera device, video file or image folder")
    return OpenCVCamera(str(p), transform)
