"""Each checkpoint shipped in data/checkpoints scores what its metrics.json says, on poses it never saw.

A fresh test set (its own babbling seed, different from the training and recorded test sets) is
collected in the simulator; the model's mean per-pixel MSE there must lie within four standard
errors of the recorded mean (the recorded per-image SD over the fresh set's size), and beat the
all-black image. The end-effector model's median error on fresh poses must stay within the
recorded 90th percentile.
"""

import json

import numpy as np
import pytest

from ffksm_lite.collect import CollectConfig, collect_in_sim
from ffksm_lite.evaluate import end_effector_errors_mm
from ffksm_lite.robots import load_robot
from ffksm_lite.shipped import RECIPES, load_shipped, shipped_dir
from ffksm_lite.train import evaluate_mse

# one whole babbling block: a block is a uniform sample of the action space, but it is visited in
# snake order, so its first 40 poses cover only part of the space (their MSE was 25% below the mean)
FRESH_POSES = 100
FRESH_SEED = 11


@pytest.fixture(scope="module")
def fresh_sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("fresh")
    robots = sorted({r.robot for r in RECIPES.values()})
    return {r: collect_in_sim(load_robot(r), root / r, CollectConfig(n_samples=FRESH_POSES, seed=FRESH_SEED, workers=1), progress=False)
            for r in robots}


@pytest.mark.parametrize("name", list(RECIPES))
def test_shipped_checkpoint_is_there_with_its_config_and_command(name):
    folder = shipped_dir() / name
    assert (folder / "model.pt").stat().st_size < 400_000, "a shipped checkpoint is a few hundred KB"
    config = json.loads((folder / "config.json").read_text())
    assert config["command"] == f"python -m ffksm_lite ship {name}"
    assert config["recipe"] == RECIPES[name].to_dict()


@pytest.mark.parametrize("name", list(RECIPES))
def test_shipped_checkpoint_scores_its_recorded_mse_on_fresh_poses(name, fresh_sets):
    r = RECIPES[name]
    sm, recorded = load_shipped(name)
    ds = fresh_sets[r.robot]
    masks = ds.body_mask if r.target == "body" else ds.ee_mask
    mse = evaluate_mse(sm, ds.angles_deg, masks)
    black = (masks.astype(np.float32) ** 2).mean(axis=(1, 2))
    rec = recorded["mse"]["OM"]
    se = rec["sd"] / np.sqrt(len(mse))
    assert abs(mse.mean() - rec["mean"]) < 4 * se, f"{name}: fresh MSE {mse.mean():.5f}, recorded {rec['mean']:.5f} +- {se:.5f} (SE)"
    assert mse.mean() < black.mean()


def test_shipped_end_effector_model_finds_the_end_effector(fresh_sets):
    sm, recorded = load_shipped("arm2_ee")
    ds = fresh_sets["arm2"]
    err = end_effector_errors_mm(sm, ds, np.arange(20), recorded["occupancy_threshold"]["chosen"])
    assert np.median(err) <= recorded["ee_error_mm"]["p90"], f"median {np.median(err):.1f} mm on fresh poses"
