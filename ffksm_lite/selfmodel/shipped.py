"""The trained self-models shipped in ``data/checkpoints/``: how each is made, and loading them.

Each shipped model is a :class:`Recipe`: which arm, which dataset (collected by the simulator
from a seed), which training configuration, which shipped model it starts from, and which fresh
test set scores it. ``python -m ffksm_lite ship arm2_body`` runs the recipe end to end with the
package's own ``collect``/``train``/``evaluate`` code and writes

    data/checkpoints/<name>/model.pt      weights + model config + geometry (no optimiser state)
    data/checkpoints/<name>/config.json   the recipe, the training config, the datasets' hashes, the command
    data/checkpoints/<name>/metrics.json  its scores, the training time and restarts, and the provenance of both

The headline test set of every recipe is collected off the babbling grid (uniform random joint
angles, the feedback rule, colliding commands dropped), so it shares no pose with the training
data; its distance to the training poses is recorded and a set with any pose within 0.5 degree
is refused. Scores are given against the segmented masks (what the model learns from) and the
simulator's exact masks. The paper's own protocol, the test split of the training run, is scored
too (``mse_paper_split``). ``ship NAME --rescore`` repeats only the scoring of a shipped model,
keeping what its training recorded. Making and scoring them is :mod:`ffksm_lite.selfmodel.ship`'s;
this module holds the recipes, the files' formats and loading.

Later chapters open them with :func:`load_shipped`, so a reader can start at any chapter without
training; ``tests/test_shipped.py`` re-scores each on an off-grid test set generated afresh.

Explained in chapter 5 (``notebooks/05_morphology_and_evaluation``).
"""

from __future__ import annotations

import io
import logging
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ffksm_lite.files import atomic_write_bytes, read_json
from ffksm_lite.paths import shipped_dir
from ffksm_lite.selfmodel.checkpoint import read_checkpoint, self_model_from_state
from ffksm_lite.selfmodel.train_config import TrainConfig
from ffksm_lite.stats import Summary

__all__ = [
    "ShippedMetrics",
    "Scores",
    "Recipe",
    "RECIPES",
    "recipe",
    "load_shipped",
    "write_train_poses",
    "load_train_poses",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Recipe:
    name: str
    robot: str
    target: str  # "body" or "ee"
    train_samples: int  # babbling samples of the training dataset (train + val + test splits)
    train_seed: int
    steps: int
    test_samples: int  # size of the fresh test set (collected with its own seed)
    test_seed: int
    init_from: str | None = None  # another shipped checkpoint (by name) this one fine-tunes
    test_schedule: str = "offgrid"  # the fresh test set's commands: off the babbling grid
    eval_every: int = 2000
    poses_3d: int = 50  # poses of the fresh test set scored in 3D (voxel IoU, Chamfer)
    ee_poses: int = 200  # poses scored for end-effector error (end-effector models)
    init_seed: int = 0  # the training's seed (initialisation, batches, jitter); the shipped model is 0
    ee_position_weight: float = 0.0  # TrainConfig's: the end effector's position supervised beside its masks
    # an end-effector model's read is chosen on poses off the babbling grid, collected with this seed
    # (on-grid validation poses repeat training poses, which a position-supervised model has learned)
    ee_val_seed: int = 9
    ee_val_samples: int = 200

    def to_dict(self) -> dict:
        return asdict(self)

    def train_config(self) -> TrainConfig:
        return TrainConfig(
            steps=self.steps,
            target=self.target,
            eval_every=self.eval_every,
            seed=self.init_seed,
            ee_position_weight=self.ee_position_weight,
        )

    def with_seed(self, seed: int) -> Recipe:
        """The same recipe trained from another seed (the spread of a recipe over seeds)."""
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed {seed!r}: a training seed is a whole number >= 0")
        return replace(self, init_seed=seed)

    @property
    def command(self) -> str:
        return f"python -m ffksm_lite ship {self.name}"


RECIPES = {
    r.name: r
    for r in (
        # the paper's protocol: 12,000 samples (8,000 train), a fresh set of 2,000 test poses
        Recipe("arm2_body", "arm2", "body", 12000, 0, 20000, 2000, 7),
        # its end effector's position supervised beside its masks (ffksm_lite.selfmodel.ee_position):
        # adopted on validation poses off the babbling grid (benchmarks/ee_position_supervision.py)
        Recipe("arm2_ee", "arm2", "ee", 12000, 0, 4000, 500, 7, init_from="arm2_body", eval_every=1000, ee_position_weight=1e-3),
        # the same recipe as arm2_body, steps included: "no per-robot tuning". Its 20,000 steps were
        # chosen (up from 12,000) on the off-grid set of seed 7, so it is scored on seed 8, which no
        # choice has seen
        Recipe("arm1_body", "arm1", "body", 12000, 0, 20000, 500, 8),
    )
}


# --- the metrics.json of a shipped checkpoint, read into fields ----------------------------------
@dataclass(frozen=True)
class Scores:
    """The per-pixel MSE of the model (OM) and of the baselines on one test set, against one truth."""

    OM: Summary
    NN: Summary
    RS: Summary
    black: Summary
    OM_iou: Summary
    OM_over_NN: float
    exact: Scores | None = None  # the same against the simulator's exact masks


@dataclass(frozen=True)
class Overlap:
    """How far the test poses lie from the training poses (largest joint difference, degrees)."""

    n_test: int
    within_tol: int
    min_deg: float
    median_deg: float


@dataclass(frozen=True)
class Body3D:
    """The 3D body against the true one on test poses: voxel IoU and Chamfer distance, read by the
    threshold or (``ray_read``: its ray fraction and pixel threshold) along each ray."""

    threshold: float
    voxel_iou: Summary
    chamfer_median_mm: float
    ray_read: dict | None = None


@dataclass(frozen=True)
class ShippedMetrics:
    """A shipped checkpoint's ``metrics.json`` as fields (what the results table reads), checked on
    reading: a missing entry is one error naming the file and the entry."""

    name: str
    recipe: Recipe
    mse: Scores
    mse_paper_split: Scores | None
    overlap: Overlap
    body_3d: Body3D
    body_3d_ray: Body3D | None  # read along each ray (None before the scoring chose that read)
    ee_error_mm: Summary | None  # against forward kinematics, mm (end-effector models)
    train_minutes: float
    size_bytes: int
    n_parameters: int
    occupancy_threshold: float
    scored: dict | None  # provenance of the scoring (code, machine, date); None before the book re-scored it

    @classmethod
    def from_dict(cls, m: dict, source: str = "metrics.json") -> ShippedMetrics:
        def need(d: dict, *path: str, at: tuple[str, ...] = ()):
            for i, k in enumerate(path):
                if not isinstance(d, dict) or k not in d:
                    raise ValueError(f"{source}: lacks the entry {'.'.join(at + path[: i + 1])}")
                d = d[k]
            return d

        def stat(d: dict, key: str, at: tuple[str, ...]) -> Summary:
            s = need(d, key, at=at)
            need(s, "mean", at=(*at, key))
            return Summary.from_dict(s, f"{source}: {'.'.join((*at, key))}")

        def scores(d: dict, at: tuple[str, ...], with_exact: bool = True) -> Scores:
            exact = scores(d["exact"], (*at, "exact"), False) if with_exact and "exact" in d else None
            stats = (stat(d, k, at) for k in ("OM", "NN", "RS", "black", "OM_iou"))
            return Scores(*stats, need(d, "OM_over_NN", at=at), exact)

        ov = need(m, "test_set", "overlap")
        ee = m.get("ee_error_mm")

        def body_3d(key: str) -> Body3D:
            d = need(m, key)
            return Body3D(
                need(d, "threshold", at=(key,)),
                stat(d, "voxel_iou", (key,)),
                need(d, "chamfer_mm", "median", at=(key,)),
                d.get("ray_read"),
            )

        return cls(
            name=need(m, "recipe", "name"),
            recipe=Recipe(**need(m, "recipe")),
            mse=scores(need(m, "mse"), ("mse",)),
            mse_paper_split=scores(m["mse_paper_split"], ("mse_paper_split",)) if "mse_paper_split" in m else None,
            overlap=Overlap(
                *(need(ov, k, at=("test_set", "overlap")) for k in ("n_test", "within_tol", "min_deg", "median_deg"))
            ),
            body_3d=body_3d("3d"),
            body_3d_ray=body_3d("3d_ray") if "3d_ray" in m else None,
            ee_error_mm=Summary.from_dict(ee, f"{source}: ee_error_mm") if ee else None,
            train_minutes=need(m, "train_minutes"),
            size_bytes=need(m, "size_bytes"),
            n_parameters=need(m, "n_parameters"),
            occupancy_threshold=need(m, "occupancy_threshold", "chosen"),
            scored=m.get("scored"),
        )

    @classmethod
    def read(cls, path: str | Path) -> ShippedMetrics:
        return cls.from_dict(read_json(path), str(path))


def write_train_poses(folder: Path, ds) -> Path:
    """Write the joint angles of the poses a model trained on (``train_deg``) and validated on
    (``val_deg``), so that any test set can be checked for overlap with them without the dataset."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        train_deg=ds.angles_deg[ds.indices("train")].astype(np.float32),
        val_deg=ds.angles_deg[ds.indices("val")].astype(np.float32),
    )
    return atomic_write_bytes(Path(folder) / "train_poses.npz", buf.getvalue())


def load_train_poses(name: str, root: str | Path | None = None) -> dict[str, np.ndarray]:
    """The training and validation poses (degrees) of the shipped ``name``: ``{"train_deg", "val_deg"}``."""
    path = (Path(root) if root else shipped_dir()) / name / "train_poses.npz"
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: the shipped {name} has no record of its training poses; "
            f"`python -m ffksm_lite ship {name} --rescore` writes it"
        )
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k].astype(np.float64) for k in ("train_deg", "val_deg")}


def load_shipped(name: str, root: str | Path | None = None, device: str = "cpu"):
    """A shipped self-model and its metrics: ``(SelfModel, metrics dict)``."""
    folder = Path(root) if root else shipped_dir()
    path = folder / name / "model.pt"
    if not path.exists():
        known = ", ".join(RECIPES)
        raise FileNotFoundError(
            f"{path}: no shipped checkpoint {name!r} (known: {known}); make it with `python -m ffksm_lite ship {name}`"
        )
    state = read_checkpoint(path, device, required=("model", "model_config", "geometry", "renderer"))
    return self_model_from_state(state, path, device), read_json(folder / name / "metrics.json")


def recipe(name: str) -> Recipe:
    """The recipe of the shipped model ``name``; ValueError naming the known ones otherwise."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; choose one of {', '.join(RECIPES)}")
    return RECIPES[name]
