"""The dataset format: one folder per dataset, a manifest, checksummed files.

A finished dataset folder holds::

    manifest.json      what it is (format, robot, camera, image size, collection config, seed,
                       splits, segmentation method and thresholds, package version) and the
                       SHA-256 of every other file; written last, atomically
    robot.urdf         the exact robot description the data came from
    arrays.npz         angles_deg (N, 4) reached, angles_cmd_deg (N, 4) commanded,
                       rgb (N, H, W, 3) uint8, split (N,) 0/1/2 = train/val/test,
                       command_index (N,), collisions_cmd_deg (M, 4) dropped commands,
                       and in simulation gt_body, gt_ee (N, H, W) bool, ee_position_world_m (N, 3)
    segmentation.npz   background (H, W, 3), body (N, H, W) bool, ee (N, H, W) bool

While a collection runs the folder holds ``collection/`` (an append-only record log, see
:mod:`ffksm_lite.records`) and no manifest, so nothing half-made can load: :func:`load_dataset`
refuses a folder without a manifest, a file whose checksum does not match, or arrays with wrong
shapes, with an error naming the file.
"""

from __future__ import annotations

import datetime as _dt
import io
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .camera import PinholeCamera
from .io import atomic_write_bytes, atomic_write_json, atomic_write_text, read_json, sha256_file
from .records import CorruptFileError
from .urdf import RobotModel, parse_urdf

__all__ = [
    "FORMAT",
    "SPLITS",
    "Dataset",
    "DatasetNotFinishedError",
    "load_dataset",
    "write_dataset",
    "write_segmentation",
    "assign_splits",
    "robot_manifest",
]

log = logging.getLogger(__name__)

FORMAT = "ffksm-dataset/1"
SPLITS = {"train": 0, "val": 1, "test": 2}


class DatasetNotFinishedError(FileNotFoundError):
    """The folder holds no finished dataset (no manifest yet: a collection may be in progress)."""


@dataclass
class Dataset:
    """A loaded dataset; arrays are in memory, images uint8, masks bool, angles in degrees."""

    path: Path
    manifest: dict
    angles_deg: np.ndarray
    angles_cmd_deg: np.ndarray
    rgb: np.ndarray
    split: np.ndarray
    command_index: np.ndarray
    collisions_cmd_deg: np.ndarray
    gt_body: np.ndarray | None = None
    gt_ee: np.ndarray | None = None
    ee_position_world_m: np.ndarray | None = None
    background: np.ndarray | None = None
    body_mask: np.ndarray | None = None
    ee_mask: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.angles_deg)

    @property
    def camera(self) -> PinholeCamera:
        return PinholeCamera.from_dict(self.manifest["camera"])

    @property
    def robot(self) -> RobotModel:
        r = self.manifest["robot"]
        text = (self.path / "robot.urdf").read_text(encoding="utf-8")
        return parse_urdf(text, source=str(self.path / "robot.urdf"), ee_link=r["ee_link"])

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.rgb.shape[1], self.rgb.shape[2]

    def ee_projection_gap_px(self, min_pixels: int = 5) -> np.ndarray:
        """Per frame with a visible end effector, the distance (pixels) from the projected FK
        end-effector position to the nearest pixel of its exact mask: a check that the recorded
        angles and the images agree (0 when the projection lands on the mask)."""
        if self.gt_ee is None or self.ee_position_world_m is None:
            raise ValueError(f"{self.path}: no ground truth in this dataset")
        u, v, _ = self.camera.project(self.ee_position_world_m)
        gaps = []
        for k in np.flatnonzero(self.gt_ee.sum(axis=(1, 2)) >= min_pixels):
            r, c = np.nonzero(self.gt_ee[k])
            gaps.append(np.hypot(r - v[k], c - u[k]).min())
        return np.array(gaps)

    def indices(self, split: str) -> np.ndarray:
        """Sample indices of 'train', 'val' or 'test'."""
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; use one of {list(SPLITS)}")
        return np.flatnonzero(self.split == SPLITS[split])


def robot_manifest(robot: RobotModel) -> dict:
    return {
        "name": robot.name,
        "source": robot.source,
        "urdf_sha256": robot.urdf_sha256,
        "ee_link": robot.ee_link,
        "joint_names": list(robot.joint_names),
        "limits_deg": robot.limits_deg.tolist(),
        "J_world": robot.J_world.tolist(),
        "yaw_axis_world": robot.yaw_axis_world.tolist(),
        "pitch_axis_world": robot.pitch_axis_world.tolist(),
    }


def assign_splits(n: int, test_fraction: float, val_fraction: float, seed: int) -> np.ndarray:
    """Random split codes (n,): ``test_fraction`` of all to test, then ``val_fraction`` of the rest to val."""
    if not (0 <= test_fraction < 1 and 0 <= val_fraction < 1):
        raise ValueError("split fractions must be in [0, 1)")
    perm = np.random.default_rng(seed).permutation(n)
    n_test = int(round(n * test_fraction))
    n_val = int(round((n - n_test) * val_fraction))
    split = np.zeros(n, dtype=np.uint8)
    split[perm[:n_test]] = SPLITS["test"]
    split[perm[n_test : n_test + n_val]] = SPLITS["val"]
    return split


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz (readable by ``np.load``) deflated at level 1: frames are mostly flat background,
    so this is nearly as small as numpy's default level and several times faster to write."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, arr in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def write_dataset(path: str | Path, manifest: dict, robot: RobotModel, arrays: dict[str, np.ndarray]) -> Path:
    """Write a finished dataset folder: robot.urdf and arrays.npz first, manifest.json last."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    _check_arrays(arrays, path / "arrays.npz")
    atomic_write_text(path / "robot.urdf", robot.urdf_text)
    atomic_write_bytes(path / "arrays.npz", _npz_bytes(arrays))
    man = dict(manifest)
    man.update(
        format=FORMAT,
        package_version=__version__,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        robot=robot_manifest(robot),
        image={"height": int(arrays["rgb"].shape[1]), "width": int(arrays["rgb"].shape[2])},
        n_samples=int(len(arrays["angles_deg"])),
        splits={k: int((arrays["split"] == v).sum()) for k, v in SPLITS.items()} | {"seed": manifest.get("splits_seed")},
        ground_truth="gt_body" in arrays,
        files={"robot.urdf": sha256_file(path / "robot.urdf"), "arrays.npz": sha256_file(path / "arrays.npz")},
        segmentation=None,
    )
    atomic_write_json(path / "manifest.json", man)
    return path


def write_segmentation(path: str | Path, background: np.ndarray, body: np.ndarray, ee: np.ndarray, config: dict) -> None:
    """Add (or replace) the segmentation of a finished dataset, then update its manifest."""
    path = Path(path)
    man = _read_manifest(path)
    n, H, W = man["n_samples"], man["image"]["height"], man["image"]["width"]
    if body.shape != (n, H, W) or ee.shape != (n, H, W) or background.shape != (H, W, 3):
        raise ValueError(f"segmentation shapes {body.shape}, {ee.shape}, {background.shape} do not fit {n} frames of {H}x{W}")
    atomic_write_bytes(
        path / "segmentation.npz", _npz_bytes({"background": background.astype(np.float32), "body": body, "ee": ee})
    )
    man["files"]["segmentation.npz"] = sha256_file(path / "segmentation.npz")
    man["segmentation"] = config
    atomic_write_json(path / "manifest.json", man)


def _read_manifest(path: Path) -> dict:
    mpath = path / "manifest.json"
    if not path.exists():
        raise DatasetNotFinishedError(f"{path}: no such dataset folder")
    if not mpath.exists():
        hint = " (a collection is in progress or was interrupted: run collect again to resume)" if (path / "collection").exists() else ""
        raise DatasetNotFinishedError(f"{mpath}: missing, so {path} holds no finished dataset{hint}")
    try:
        man = read_json(mpath)
    except ValueError as exc:
        raise CorruptFileError(mpath, str(exc)) from exc
    if not isinstance(man, dict) or man.get("format") != FORMAT:
        raise CorruptFileError(mpath, f"not an {FORMAT} manifest (format={man.get('format') if isinstance(man, dict) else None!r})")
    return man


def _load_npz(path: Path, expected_sha: str | None, verify: bool) -> dict[str, np.ndarray]:
    if not path.exists():
        raise CorruptFileError(path, "listed in the manifest but missing")
    if verify and expected_sha is not None and sha256_file(path) != expected_sha:
        raise CorruptFileError(path, "checksum does not match the manifest (the file is damaged or was changed)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise CorruptFileError(path, f"cannot be read as .npz ({exc})") from exc


def _check_arrays(a: dict[str, np.ndarray], where: Path) -> None:
    required = ("angles_deg", "angles_cmd_deg", "rgb", "split", "command_index", "collisions_cmd_deg")
    missing = [k for k in required if k not in a]
    if missing:
        raise CorruptFileError(where, f"lacks arrays {missing}")
    n = len(a["angles_deg"])
    rgb = a["rgb"]
    if rgb.ndim != 4 or rgb.shape[0] != n or rgb.shape[3] != 3 or rgb.dtype != np.uint8:
        raise CorruptFileError(where, f"rgb has shape {rgb.shape} {rgb.dtype}, expected ({n}, H, W, 3) uint8")
    for k in ("angles_deg", "angles_cmd_deg"):
        if a[k].shape != (n, 4):
            raise CorruptFileError(where, f"{k} has shape {a[k].shape}, expected ({n}, 4)")
        if not np.isfinite(a[k]).all():
            raise CorruptFileError(where, f"{k} holds non-finite angles")
    if a["split"].shape != (n,) or a["command_index"].shape != (n,):
        raise CorruptFileError(where, "split/command_index do not have one entry per sample")
    H, W = rgb.shape[1:3]
    for k in ("gt_body", "gt_ee"):
        if k in a and a[k].shape != (n, H, W):
            raise CorruptFileError(where, f"{k} has shape {a[k].shape}, expected ({n}, {H}, {W})")


def load_dataset(path: str | Path, verify: bool = True) -> Dataset:
    """Load a finished dataset folder, checking manifest, checksums and shapes.

    Raises :class:`DatasetNotFinishedError` for a folder without a manifest and
    :class:`~ffksm_lite.records.CorruptFileError` (naming the file) for anything damaged.
    """
    path = Path(path)
    man = _read_manifest(path)
    files = man.get("files", {})
    urdf = path / "robot.urdf"
    if not urdf.exists() or (verify and sha256_file(urdf) != files.get("robot.urdf")):
        raise CorruptFileError(urdf, "missing or its checksum does not match the manifest")
    a = _load_npz(path / "arrays.npz", files.get("arrays.npz"), verify)
    _check_arrays(a, path / "arrays.npz")
    if len(a["angles_deg"]) != man.get("n_samples"):
        raise CorruptFileError(path / "arrays.npz", f"holds {len(a['angles_deg'])} samples, the manifest says {man.get('n_samples')}")
    ds = Dataset(
        path=path,
        manifest=man,
        angles_deg=a["angles_deg"],
        angles_cmd_deg=a["angles_cmd_deg"],
        rgb=a["rgb"],
        split=a["split"],
        command_index=a["command_index"],
        collisions_cmd_deg=a["collisions_cmd_deg"],
        gt_body=a.get("gt_body"),
        gt_ee=a.get("gt_ee"),
        ee_position_world_m=a.get("ee_position_world_m"),
    )
    if man.get("segmentation") is not None:
        s = _load_npz(path / "segmentation.npz", files.get("segmentation.npz"), verify)
        n, (H, W) = len(ds), ds.image_shape
        if s.get("body", np.empty(0)).shape != (n, H, W) or s.get("ee", np.empty(0)).shape != (n, H, W):
            raise CorruptFileError(path / "segmentation.npz", f"masks do not have shape ({n}, {H}, {W})")
        ds.background, ds.body_mask, ds.ee_mask = s["background"], s["body"], s["ee"]
    return ds
