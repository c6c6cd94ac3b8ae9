"""Shared fixtures: the book's arms and one small simulated dataset per test session."""

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def arm2():
    from ffksm_lite.robots import load_robot

    return load_robot("arm2")


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory, arm2):
    """60 arm2 samples, collected once; tests must not modify it."""
    from ffksm_lite.collect import CollectConfig, collect_in_sim

    out = tmp_path_factory.mktemp("data") / "arm2_small"
    return collect_in_sim(arm2, out, CollectConfig(n_samples=60, seed=3), progress=False)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
