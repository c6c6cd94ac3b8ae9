"""Shared fixtures: the book's arms, one small simulated dataset per test session, and a collection
running in another process."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):
    # pytest-xdist runs several workers at once (pyproject.toml: -n 2): each worker's torch (and the
    # notebook kernels it starts, which inherit this) takes its share of the cores, not all of them
    _threads = str(max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, _threads)


def pytest_collection_modifyitems(config, items):
    """The book's chapters first, in the book's order, and the HTML-book test last.

    The chapters are the suite's longest tests: started first, the short unit tests fill the gaps
    around them instead of a chapter finishing alone at the end. The HTML-book test waits for
    every chapter, and a worker that waits runs nothing else: placed among the unit tests it had
    waited minutes in a CI run (tests/test_notebooks.py says why the chapters'
    xdist groups do not order them)."""
    chapters = [i for i in items if getattr(i, "originalname", "") == "test_notebook_runs_and_its_claims_hold"]
    html = [i for i in items if getattr(i, "originalname", "") == "test_the_html_book_builds_from_the_ci_run"]
    first_last = {id(i) for i in chapters + html}
    items[:] = chapters + [i for i in items if id(i) not in first_last] + html


@pytest.fixture(scope="session")
def arm2():
    from ffksm_lite.robot.arms import load_robot

    return load_robot("arm2")


@pytest.fixture(scope="session")
def exact_masks():
    """``exact_masks(robot, angles_deg)``: the simulator's exact body masks (N, H, W) at those poses."""
    import numpy as np

    from ffksm_lite.robot.sim import SimBackend

    def masks(robot, angles_deg):
        with SimBackend(robot) as sim:
            out = []
            for q in angles_deg:
                sim.set_joints_deg(q)
                out.append(sim.capture().ground_truth.body_mask)
        return np.stack(out)

    return masks


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory, arm2):
    """60 arm2 samples, collected once; tests must not modify it."""
    from ffksm_lite.collection.collect import collect_in_sim
    from ffksm_lite.collection.config import CollectConfig

    out = tmp_path_factory.mktemp("data") / "arm2_small"
    return collect_in_sim(arm2, out, CollectConfig(n_samples=60, seed=3), progress=False)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def collection_in_another_process():
    """``start(out, n_samples, seed, records)``: a 2-worker arm2 collection into ``out`` in a new
    process (its own session), returned once both workers' logs hold ``records`` samples' worth."""

    def start(out, n_samples: int, seed: int, records: int, timeout_s: float = 90.0) -> subprocess.Popen:
        code = (
            "from ffksm_lite.collection.collect import CollectConfig, collect_in_sim\n"
            "from ffksm_lite.robot.arms import load_robot\n"
            "if __name__ == '__main__':\n"
            f"    collect_in_sim(load_robot('arm2'), {str(out)!r}, CollectConfig(n_samples={n_samples}, seed={seed}, workers=2), "
            "progress=False)\n"
        )
        proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
        logs = [out / "collection" / f"samples_w{w}.rec" for w in (0, 1)]
        deadline = time.time() + timeout_s
        while time.time() < deadline and not all(p.exists() and p.stat().st_size > records * 30000 for p in logs):
            time.sleep(0.05)
        return proc

    return start
