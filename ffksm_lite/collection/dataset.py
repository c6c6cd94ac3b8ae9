"""The dataset format: one folder per dataset, a manifest, checksummed files.

A finished dataset folder holds::

    manifest.json      what it is (format, robot, camera, image size, collection config, seed,
                       splits, segmentation method and thresholds, package version) and the
                       SHA-256 of every other file; written last, atomically
    robot.urdf         the exact robot description the data came from (its mesh files copied into
                       meshes/ and referenced there, so that the folder is self-contained)
    arrays.npz         angles_deg (N, 4) reached, angles_cmd_deg (N, 4) commanded,
                       rgb (N, H, W, 3) uint8, split (N,) 0/1/2 = train/val/test,
                       command_index (N,), collisions_cmd_deg (M, 4) dropped commands,
                       and in simulation gt_body, gt_ee (N, H, W) bool, ee_position_world_m (N, 3)
    segmentation.npz   background (H, W, 3), body (N, H, W) bool, ee (N, H, W) bool

While a collection runs the folder holds ``collection/`` (an append-only record log, see
:mod:`ffksm_lite.collection.records`) and no manifest, so nothing half-made can load: :func:`load_dataset`
refuses a folder without a manifest, a manifest that lacks an entry or a checksum, a file whose
checksum does not match, arrays with wrong shapes, split codes other than 0/1/2, or angles outside
the robot's limits (plus the capture tolerance), with one error naming the file.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import io
import logging
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ffksm_lite import __version__
from ffksm_lite.collection.records import CorruptFileError
from ffksm_lite.collection.segment import SegmentConfig, segment_frames
from ffksm_lite.files import atomic_write_bytes, atomic_write_json, atomic_write_text, read_json, sha256_file
from ffksm_lite.robot.camera import PinholeCamera
from ffksm_lite.robot.urdf import RobotModel, parse_urdf, portable_urdf
from ffksm_lite.runlock import folder_is_held

__all__ = [
    "FORMAT",
    "SPLITS",
    "Dataset",
    "DatasetNotFinishedError",
    "load_dataset",
    "write_dataset",
    "write_segmentation",
    "resplit_dataset",
    "read_manifest",
    "outside_limits",
    "finish_dataset",
    "assign_splits",
    "robot_manifest",
]

log = logging.getLogger(__name__)

FORMAT = "ffksm-dataset/1"
PENDING = "manifest.pending.json"  # a manifest written before the file it describes (see _replace_file)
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
        robot = parse_urdf(text, source=str(self.path / "robot.urdf"), ee_link=r["ee_link"], base_dir=self.path)
        return dataclasses.replace(robot, description=r.get("description"))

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
    } | ({"description": robot.description} if robot.description is not None else {})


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


def write_dataset(
    path: str | Path, manifest: dict, robot: RobotModel, arrays: dict[str, np.ndarray], segmentation: SegmentConfig | None = None
) -> Path:
    """Write a finished dataset folder: robot.urdf (and its meshes), arrays.npz and, with
    ``segmentation``, segmentation.npz first; manifest.json last, so that a folder with a manifest
    is always complete. Everything is checked before anything is written."""
    path = Path(path)
    _check_arrays(arrays, path / "arrays.npz")
    man = dict(manifest)
    man.update(
        format=FORMAT,
        package_version=__version__,
        created_utc=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        robot=robot_manifest(robot),
        image={"height": int(arrays["rgb"].shape[1]), "width": int(arrays["rgb"].shape[2])},
        n_samples=int(len(arrays["angles_deg"])),
        splits={k: int((arrays["split"] == v).sum()) for k, v in SPLITS.items()} | {"seed": manifest.get("splits_seed")},
        ground_truth="gt_body" in arrays,
        segmentation=None,
    )
    _check_angle_range(arrays["angles_deg"], man, path / "arrays.npz")
    seg = segment_frames(arrays["rgb"], segmentation) if segmentation is not None else None
    path.mkdir(parents=True, exist_ok=True)
    urdf_text, mesh_files = portable_urdf(robot, path)
    atomic_write_text(path / "robot.urdf", urdf_text)
    if robot.expanded_urdf is not None:  # the xacro output the description started from, for the record
        atomic_write_text(path / "robot_expanded.urdf", robot.expanded_urdf)
        mesh_files = [*mesh_files, "robot_expanded.urdf"]
    atomic_write_bytes(path / "arrays.npz", _npz_bytes(arrays))
    man["files"] = {"robot.urdf": sha256_file(path / "robot.urdf"), "arrays.npz": sha256_file(path / "arrays.npz")} | {
        f: sha256_file(path / f) for f in mesh_files
    }
    if seg is not None:
        atomic_write_bytes(path / "segmentation.npz", _segmentation_bytes(*seg))
        man["files"]["segmentation.npz"] = sha256_file(path / "segmentation.npz")
        man["segmentation"] = segmentation.to_dict()
    atomic_write_json(path / "manifest.json", man)
    return path


def finish_dataset(
    path: str | Path, manifest: dict, robot: RobotModel, arrays: dict[str, np.ndarray], segmentation: SegmentConfig
) -> Dataset:
    """The one way a dataset is finished: segment its frames with the paper's rule
    (:mod:`ffksm_lite.collection.segment`), write everything with the manifest last, and load it back
    (checking everything)."""
    write_dataset(path, manifest, robot, arrays, segmentation)
    return load_dataset(path)


def _replace_file(path: Path, man: dict, name: str, data: bytes) -> None:
    """Replace the dataset file ``name`` by ``data`` and publish ``man`` (which lists its new
    checksum) so that an interruption at any point leaves a consistent dataset: the new manifest is
    written aside first (``manifest.pending.json``), then the file, then the manifest is renamed
    into place; :func:`read_manifest` completes or drops a pending manifest it finds."""
    man["files"][name] = hashlib.sha256(data).hexdigest()
    atomic_write_json(path / PENDING, man)
    atomic_write_bytes(path / name, data)
    os.replace(path / PENDING, path / "manifest.json")


def _recover_pending(path: Path) -> None:
    """Finish (or drop) an interrupted :func:`_replace_file`: the pending manifest wins if every
    file it lists already holds its checksum, else the file was not replaced and it is dropped."""
    pending = path / PENDING
    if not pending.exists() or folder_is_held(path):  # a live writer is in the middle of it
        return
    try:
        man = read_json(pending)
        done = all((path / f).is_file() and sha256_file(path / f) == sha for f, sha in man["files"].items())
    except (ValueError, KeyError, TypeError, AttributeError):
        done = False
    if done:
        os.replace(pending, path / "manifest.json")
        log.warning("%s: finished an interrupted update of the dataset (its new manifest was pending)", path)
    else:
        pending.unlink()
        log.warning("%s: dropped an interrupted update of the dataset; the dataset is as it was before it", path)


def resplit_dataset(path: str | Path, test_fraction: float, val_fraction: float) -> Dataset:
    """Assign a finished dataset's samples to train / val / test anew (same seed, other fractions).

    The samples do not change, their split does: a training run on the dataset then counts as
    made on other data (its checksum changes). Call it holding the folder's lock (``collect`` does).
    """
    path = Path(path)
    man = read_manifest(path)
    a = _load_npz(path / "arrays.npz", man["files"]["arrays.npz"], True)
    a["split"] = assign_splits(len(a["angles_deg"]), test_fraction, val_fraction, man["splits"].get("seed"))
    man["splits"] = {k: int((a["split"] == v).sum()) for k, v in SPLITS.items()} | {"seed": man["splits"].get("seed")}
    man["collection"]["config"] |= {"test_fraction": test_fraction, "val_fraction": val_fraction}
    _replace_file(path, man, "arrays.npz", _npz_bytes(a))
    return load_dataset(path)


def write_segmentation(path: str | Path, background: np.ndarray, body: np.ndarray, ee: np.ndarray, config: dict) -> None:
    """Add (or replace) the segmentation of a finished dataset, and its manifest entry, consistently."""
    path = Path(path)
    man = read_manifest(path)
    n, H, W = man["n_samples"], man["image"]["height"], man["image"]["width"]
    if body.shape != (n, H, W) or ee.shape != (n, H, W) or background.shape != (H, W, 3):
        raise ValueError(f"segmentation shapes {body.shape}, {ee.shape}, {background.shape} do not fit {n} frames of {H}x{W}")
    man["segmentation"] = config
    _replace_file(path, man, "segmentation.npz", _segmentation_bytes(background, body, ee))


def _segmentation_bytes(background: np.ndarray, body: np.ndarray, ee: np.ndarray) -> bytes:
    return _npz_bytes({"background": background.astype(np.float32), "body": body, "ee": ee})


def read_manifest(path: Path) -> dict:
    _recover_pending(path)
    mpath = path / "manifest.json"
    if not path.exists():
        raise DatasetNotFinishedError(f"{path}: no such dataset folder")
    if not mpath.exists():
        hint = (
            " (a collection is in progress or was interrupted: run collect again to resume)"
            if (path / "collection").exists()
            else ""
        )
        raise DatasetNotFinishedError(f"{mpath}: missing, so {path} holds no finished dataset{hint}")
    try:
        man = read_json(mpath)
    except ValueError as exc:
        raise CorruptFileError(mpath, str(exc)) from exc
    if not isinstance(man, dict) or man.get("format") != FORMAT:
        raise CorruptFileError(
            mpath, f"not an {FORMAT} manifest (format={man.get('format') if isinstance(man, dict) else None!r})"
        )
    _check_manifest(man, mpath)
    return man


_MANIFEST_KEYS = {
    "robot": ("name", "ee_link", "joint_names", "limits_deg", "J_world", "yaw_axis_world", "pitch_axis_world"),
    "camera": ("width", "height", "fx", "fy", "cx", "cy", "T_world_cam"),
    "image": ("height", "width"),
    "files": ("robot.urdf", "arrays.npz"),
    "splits": (),
    "collection": ("config",),
    "n_samples": None,
}


def _check_manifest(man: dict, mpath: Path) -> None:
    """Every entry the book reads is there and of the right kind; else one error naming it."""
    for key, inner in _MANIFEST_KEYS.items():
        if key not in man:
            raise CorruptFileError(mpath, f"lacks the entry {key!r}")
        if inner is None:
            continue
        if not isinstance(man[key], dict):
            raise CorruptFileError(mpath, f"entry {key!r} is a {type(man[key]).__name__}, expected an object")
        missing = [k for k in inner if k not in man[key]]
        if missing:
            what = "checksum of" if key == "files" else "entry"
            raise CorruptFileError(mpath, f"lacks the {what} {', '.join(f'{key}.{k}' for k in missing)}")
    if not isinstance(man["n_samples"], int) or man["n_samples"] < 1:
        raise CorruptFileError(mpath, f"n_samples is {man['n_samples']!r}, expected a positive integer")
    cam, img = man["camera"], man["image"]
    if (cam["height"], cam["width"]) != (img["height"], img["width"]):
        raise CorruptFileError(
            mpath, f"the camera is {cam['width']}x{cam['height']} but the images are {img['width']}x{img['height']}"
        )
    if man.get("segmentation") is not None and "segmentation.npz" not in man["files"]:
        raise CorruptFileError(mpath, "lacks the checksum of files.segmentation.npz (the dataset is segmented)")
    limits = np.asarray(man["robot"]["limits_deg"], dtype=float)
    if limits.shape != (4, 2) or not np.all(limits[:, 0] < limits[:, 1]):
        raise CorruptFileError(mpath, f"robot.limits_deg is {man['robot']['limits_deg']!r}, expected 4 [lower, upper] pairs")


def _angle_margin_deg(man: dict) -> float:
    """How far outside its limits a recorded angle may lie: the capture tolerance of the collection
    (a reading is within it of its command, and commands lie within the limits); 1 degree for a
    dataset that records none (ingested video, whose stills are readings, not commands)."""
    tol = (man.get("collection") or {}).get("config", {}).get("tol_deg")
    return float(tol) if isinstance(tol, (int, float)) else 1.0


def outside_limits(angles_deg: np.ndarray, limits_deg: np.ndarray, margin_deg: float) -> np.ndarray:
    """Which poses (N,) of ``angles_deg`` (N, 4) have a joint outside its limits (4, 2) widened by
    ``margin_deg``: what a dataset refuses (and what a collection drops when it captures)."""
    a, limits = np.atleast_2d(np.asarray(angles_deg, dtype=float)), np.asarray(limits_deg, dtype=float)
    margin = margin_deg + 1e-6
    return ((a < limits[:, 0] - margin) | (a > limits[:, 1] + margin)).any(axis=1)


def _check_angle_range(angles_deg: np.ndarray, man: dict, where: Path) -> None:
    limits = np.asarray(man["robot"]["limits_deg"], dtype=float)
    margin = _angle_margin_deg(man)
    bad = np.flatnonzero(outside_limits(angles_deg, limits, margin))
    if len(bad):
        k = bad[0]
        raise CorruptFileError(
            where,
            f"{len(bad)} samples hold angles outside the robot's limits plus {margin:.2g} deg "
            f"(sample {k}: {np.round(angles_deg[k], 2).tolist()} deg, limits {limits.tolist()})",
        )


def _load_npz(path: Path, expected_sha: str, verify: bool) -> dict[str, np.ndarray]:
    if not path.exists():
        raise CorruptFileError(path, "listed in the manifest but missing")
    if verify and sha256_file(path) != expected_sha:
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
    bad_split = sorted(set(np.unique(a["split"]).tolist()) - set(SPLITS.values()))
    if bad_split:
        raise CorruptFileError(where, f"split holds codes {bad_split}; only 0 (train), 1 (val) and 2 (test) exist")
    H, W = rgb.shape[1:3]
    for k in ("gt_body", "gt_ee"):
        if k in a and a[k].shape != (n, H, W):
            raise CorruptFileError(where, f"{k} has shape {a[k].shape}, expected ({n}, {H}, {W})")


def load_dataset(path: str | Path, verify: bool = True) -> Dataset:
    """Load a finished dataset folder, checking manifest, checksums and shapes.

    Raises :class:`DatasetNotFinishedError` for a folder without a manifest and
    :class:`~ffksm_lite.collection.records.CorruptFileError` (naming the file) for anything damaged.
    """
    path = Path(path)
    man = read_manifest(path)
    files = man["files"]
    for name in sorted(set(files) - {"arrays.npz", "segmentation.npz"}):  # robot.urdf and its meshes
        f = path / name
        if not f.is_file():
            raise CorruptFileError(f, "listed in the manifest but missing (a dataset folder must be copied whole)")
        if verify and sha256_file(f) != files[name]:
            raise CorruptFileError(f, "its checksum does not match the manifest (the file is damaged or was changed)")
    a = _load_npz(path / "arrays.npz", files["arrays.npz"], verify)
    _check_arrays(a, path / "arrays.npz")
    if len(a["angles_deg"]) != man["n_samples"]:
        raise CorruptFileError(path / "arrays.npz", f"holds {len(a['angles_deg'])} samples, the manifest says {man['n_samples']}")
    if a["rgb"].shape[1:3] != (man["image"]["height"], man["image"]["width"]):
        raise CorruptFileError(
            path / "arrays.npz",
            f"images are {a['rgb'].shape[2]}x{a['rgb'].shape[1]}, the manifest says "
            f"{man['image']['width']}x{man['image']['height']}",
        )
    _check_angle_range(a["angles_deg"], man, path / "arrays.npz")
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
        s = _load_npz(path / "segmentation.npz", files["segmentation.npz"], verify)
        n, (H, W) = len(ds), ds.image_shape
        if s.get("body", np.empty(0)).shape != (n, H, W) or s.get("ee", np.empty(0)).shape != (n, H, W):
            raise CorruptFileError(path / "segmentation.npz", f"masks do not have shape ({n}, {H}, {W})")
        ds.background, ds.body_mask, ds.ee_mask = s["background"], s["body"], s["ee"]
    return ds
