"""Each checkpoint shipped in data/checkpoints scores what its metrics.json says, on poses it never saw.

A fresh test set is collected off the babbling grid (uniform random joint angles, its own seed);
none of its poses may lie within 0.5 degree of a pose the model trained on (the shipped
``train_poses.npz``). The model's mean per-pixel MSE there against the exact masks must lie
within four standard errors of the recorded mean (the standard error of a difference of two means,
from the recorded per-image SD and both sets' sizes), and beat the all-black image. The end-effector model's median error on fresh
poses, read at its end-effector threshold, must lie within four standard errors of a median above the recorded median (the recorded
SD). Every shipped metrics.json carries its provenance.
"""

import json

import numpy as np
import pytest

from ffksm_lite.collection.collect import collect_in_sim
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.paths import repository_root, shipped_dir
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.evaluate import end_effector_errors_mm, evaluate_mse, training_overlap
from ffksm_lite.selfmodel.shipped import RECIPES, Recipe, load_shipped, load_train_poses

FRESH_POSES = 60
FRESH_SEED = 11


@pytest.fixture(scope="module")
def fresh_sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("fresh")
    robots = sorted({r.robot for r in RECIPES.values()})
    cfg = CollectConfig(n_samples=FRESH_POSES, seed=FRESH_SEED, workers=1, schedule="offgrid")
    return {r: collect_in_sim(load_robot(r), root / r, cfg, progress=False) for r in robots}


@pytest.mark.parametrize("name", list(RECIPES))
def test_shipped_checkpoint_is_there_with_its_config_command_and_provenance(name):
    folder = shipped_dir() / name
    assert (folder / "model.pt").stat().st_size < 400_000, "a shipped checkpoint is a few hundred KB"
    config = json.loads((folder / "config.json").read_text())
    assert config["command"] == f"python -m ffksm_lite ship {name}"
    assert Recipe(**config["recipe"]) == RECIPES[name], "the shipped model is its recipe at the recipe's own seed"
    m = json.loads((folder / "metrics.json").read_text())
    scored = m["scored"]
    assert scored["code"]["commit"] and scored["versions"]["torch"] and scored["machine"]["cpu"]
    assert "restarts" in m["trained"], "the restarts of the training run are recorded (None where unknown)"
    if RECIPES[name].init_from:
        assert m["trained"]["init_from"]["shipped"] == RECIPES[name].init_from  # a shipped checkpoint, not a runs/ path
    assert m["test_set"]["schedule"] == "offgrid" and m["test_set"]["overlap"]["within_tol"] == 0


@pytest.mark.parametrize("name", list(RECIPES))
def test_shipped_checkpoint_scores_its_recorded_mse_on_fresh_off_grid_poses(name, fresh_sets):
    r = RECIPES[name]
    sm, recorded = load_shipped(name)
    ds = fresh_sets[r.robot]
    poses = load_train_poses(name)
    overlap = training_overlap(np.concatenate([poses["train_deg"], poses["val_deg"]]), ds.angles_deg)
    assert overlap["within_tol"] == 0, overlap
    exact = ds.gt_body if r.target == "body" else ds.gt_ee
    mse = evaluate_mse(sm, ds.angles_deg, exact)
    black = (exact.astype(np.float32) ** 2).mean(axis=(1, 2))
    rec = recorded["mse"]["exact"]["OM"]
    se = rec["sd"] * np.sqrt(1 / len(mse) + 1 / rec["n"])  # of the difference between the two means
    assert abs(mse.mean() - rec["mean"]) < 4 * se, (
        f"{name}: fresh MSE {mse.mean():.5f}, recorded {rec['mean']:.5f} +- {se:.5f} (SE)"
    )
    assert mse.mean() < black.mean()


def test_shipped_end_effector_model_finds_the_end_effector(fresh_sets):
    sm, recorded = load_shipped("arm2_ee")
    ds = fresh_sets["arm2"]
    err = end_effector_errors_mm(sm, ds, np.arange(len(ds)), shipped_ee_threshold(recorded))
    rec = recorded["ee_error_mm"]
    bound = rec["median"] + 4 * 1.2533 * rec["sd"] / np.sqrt(len(err))  # the standard error of a median, normal errors
    assert np.median(err) <= bound, (
        f"median {np.median(err):.1f} mm on {len(err)} fresh poses, recorded {rec['median']:.1f} (bound {bound:.1f})"
    )


def test_shipped_metrics_read_into_fields_and_a_missing_entry_is_named(tmp_path):
    import json

    from ffksm_lite.paths import shipped_dir
    from ffksm_lite.selfmodel.shipped import ShippedMetrics

    m = ShippedMetrics.read(shipped_dir() / "arm2_body" / "metrics.json")
    assert m.recipe.name == "arm2_body" and m.mse.exact is not None and 0 < m.mse.exact.OM.mean < m.mse.exact.NN.mean
    assert m.overlap.within_tol == 0 and m.body_3d.voxel_iou.n > 0
    raw = json.loads((shipped_dir() / "arm2_body" / "metrics.json").read_text())
    del raw["mse"]["exact"]["NN"]
    with pytest.raises(ValueError, match=r"metrics\.json: lacks the entry mse\.exact\.NN"):
        ShippedMetrics.from_dict(raw, "metrics.json")


def test_a_recipe_of_another_seed_is_refused_over_the_shipped_model_and_keeps_its_seed():
    from ffksm_lite.selfmodel.ship import ship

    with pytest.raises(ValueError, match="not the shipped arm2_body's seed"):
        ship("arm2_body", seed=1)
    r = RECIPES["arm2_body"].with_seed(2)
    assert r.train_config().seed == 2 and r.init_seed == 2 and RECIPES["arm2_body"].init_seed == 0
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="training seed"):
            RECIPES["arm2_body"].with_seed(bad)


def test_the_seed_spread_compares_only_seeds_of_one_recipe_on_one_test_set():
    import importlib.util
    import sys

    path = repository_root() / "benchmarks" / "seed_spread.py"
    sys.path.insert(0, str(path.parent))
    try:
        spec = importlib.util.spec_from_file_location("seed_spread", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(path.parent))

    def metrics(seed, om, test="a"):
        scores = {"OM": {"mean": om}, "NN": {"mean": 0.01}}
        return {
            "recipe": {**RECIPES["arm2_body"].to_dict(), "init_seed": seed},
            "test_set": {"sha256": test},
            "mse": {**scores, "exact": scores},
            "3d": {"voxel_iou": {"mean": 0.7 + seed / 100}},
        }

    s = mod.spread({"s0": metrics(0, 0.002), "s1": metrics(1, 0.003)})
    assert s["seeds"] == [0, 1]
    assert s["summary"]["om_mse_exact"]["mean"] == pytest.approx(0.0025)
    assert s["summary"]["om_mse_exact"]["worst"] == 0.003 and s["summary"]["voxel_iou"]["worst"] == pytest.approx(0.7)
    assert s["summary"]["om_over_nn_exact"]["sd"] == pytest.approx(0.0707, abs=1e-3)
    with pytest.raises(ValueError, match="another test set"):
        mod.spread({"s0": metrics(0, 0.002), "s1": metrics(1, 0.003, test="b")})
    with pytest.raises(ValueError, match="own training seed"):
        mod.spread({"s0": metrics(0, 0.002), "s1": metrics(0, 0.003)})
    with pytest.raises(ValueError, match="at least two"):
        mod.spread({"s0": metrics(0, 0.002)})
    other = metrics(1, 0.003)
    other["recipe"]["steps"] = 100
    with pytest.raises(ValueError, match="another recipe"):
        mod.spread({"s0": metrics(0, 0.002), "s1": other})
