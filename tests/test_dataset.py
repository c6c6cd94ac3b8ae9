"""The dataset format: round trip, resume after interruption, refusal of damaged files."""

import json
import shutil
import time

import numpy as np
import pytest

from ffksm_lite.collection.collect import collect_in_sim
from ffksm_lite.collection.config import CollectConfig, CollectionMismatchError
from ffksm_lite.collection.dataset import DatasetNotFinishedError, load_dataset
from ffksm_lite.collection.records import CorruptFileError
from ffksm_lite.files import atomic_write_bytes
from ffksm_lite.runlock import file_is_held

CFG = CollectConfig(n_samples=30, seed=7)


class Interrupt(Exception):
    pass


def _interrupted(robot, out, after):
    """Collect until ``after`` samples are in, then raise as a crash would."""
    from ffksm_lite.collection.collect import collect
    from ffksm_lite.robot.sim import SimBackend

    def stop(n):
        if n >= after:
            raise Interrupt

    with SimBackend(robot) as sim, pytest.raises(Interrupt):
        collect(sim, robot, out, CFG, sim.camera.to_dict(), sim.scene.to_dict(), progress=False, on_sample=stop)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from ffksm_lite.robot.arms import load_robot

    return collect_in_sim(load_robot("arm2"), tmp_path_factory.mktemp("ref") / "ds", CFG, progress=False)


def _same(a, b):
    """Same commands, splits and (up to the 0.5 degree capture tolerance) the same frames.

    A resumed run starts moving from another configuration than the uninterrupted one did, so
    physics reaches each command by a slightly different path: readings differ by at most the
    capture tolerance on either side, and the silhouettes by a few edge pixels.
    """
    from ffksm_lite.collection.segment import mask_iou

    np.testing.assert_array_equal(a.angles_cmd_deg, b.angles_cmd_deg)
    np.testing.assert_array_equal(a.split, b.split)
    assert np.abs(a.angles_deg - b.angles_deg).max() <= 1.0
    assert mask_iou(a.gt_body, b.gt_body).min() > 0.85


def test_round_trip_and_manifest(reference):
    ds = load_dataset(reference.path)
    _same(ds, reference)
    m = ds.manifest
    assert m["format"] == "ffksm-dataset/1" and m["n_samples"] == 30
    assert m["robot"]["name"] == "arm2" and len(m["robot"]["urdf_sha256"]) == 64
    assert m["camera"]["width"] == 100 and m["camera"]["fov_deg"] == 42
    assert m["collection"]["config"]["seed"] == 7 and m["package_version"]
    assert m["segmentation"]["body_threshold"] == 0.15 and m["segmentation"]["ee_threshold"] == 0.4
    assert set(m["files"]) == {"robot.urdf", "arrays.npz", "segmentation.npz"}
    assert m["splits"]["test"] == 5 and m["splits"]["val"] == 5 and m["splits"]["train"] == 20
    assert ds.rgb.shape == (30, 100, 100, 3) and ds.rgb.dtype == np.uint8
    assert ds.body_mask.shape == (30, 100, 100) and ds.body_mask.dtype == bool
    assert not (reference.path / "collection").exists()
    cam = ds.camera
    np.testing.assert_allclose(cam.position_world, [1.0, 0.0, 0.1])


def test_collecting_again_returns_the_finished_dataset(reference, arm2):
    again = collect_in_sim(arm2, reference.path, CFG, progress=False)
    assert again.manifest["created_utc"] == reference.manifest["created_utc"]
    with pytest.raises(CollectionMismatchError):
        collect_in_sim(arm2, reference.path, CollectConfig(n_samples=31, seed=7), progress=False)


def test_an_interrupted_collection_resumes_to_the_same_dataset(tmp_path, arm2, reference):
    out = tmp_path / "ds"
    _interrupted(arm2, out, after=12)
    with pytest.raises(DatasetNotFinishedError, match="in progress or was interrupted"):
        load_dataset(out)
    _same(collect_in_sim(arm2, out, CFG, progress=False), reference)


def test_a_partial_last_record_is_dropped_and_recollected(tmp_path, arm2, reference):
    out = tmp_path / "ds"
    _interrupted(arm2, out, after=10)
    rec = out / "collection" / "samples.rec"
    data = rec.read_bytes()
    rec.write_bytes(data[:-1234])  # the sample in flight, cut mid-write
    _same(collect_in_sim(arm2, out, CFG, progress=False), reference)


def test_damage_inside_the_record_log_is_cut_off_and_the_collection_resumes(tmp_path, arm2, reference, caplog):
    """A damaged record with more after it: scan refuses it, a resumed collection keeps every
    record before it, saves the cut-off bytes, babbles the rest again and finishes (no loop)."""
    out = tmp_path / "ds"
    _interrupted(arm2, out, after=10)
    rec = out / "collection" / "samples.rec"
    good = rec.read_bytes()
    from ffksm_lite.collection.records import (
        COLLISION_PAYLOAD_BYTES,
        KIND_COLLISION,
        KIND_SAMPLE,
        RECORD_HEADER_BYTES,
        RecordLayout,
        scan,
    )

    layout = RecordLayout(100, 100, True)
    records, _, _ = scan(rec, layout)
    k = next(i for i, r in enumerate(records) if r.kind == KIND_SAMPLE and i >= 4)
    sizes = {KIND_SAMPLE: layout.sample_payload_bytes, KIND_COLLISION: COLLISION_PAYLOAD_BYTES}
    offset = sum(RECORD_HEADER_BYTES + sizes[r.kind] for r in records[:k])
    for flip, message in (
        (RECORD_HEADER_BYTES + 5000, f"checksum mismatch in record {k}"),
        (6, f"bad record header at byte {offset}"),
    ):
        data = bytearray(good)
        data[offset + flip] ^= 0x10 if flip == 6 else 0xFF  # a pixel of record k / its length field, records after it
        rec.write_bytes(bytes(data))
        with pytest.raises(CorruptFileError, match=rf"samples\.rec: {message}"):
            scan(rec, layout)
    kept, good_bytes, tail = scan(rec, layout, stop_at_damage=True)
    assert tail == "damaged" and len(kept) == k and good_bytes == offset
    with caplog.at_level("WARNING"):
        ds = collect_in_sim(arm2, out, CFG, progress=False)
    assert f"record {k} at byte {offset} is damaged; the log is cut there" in caplog.text
    _same(ds, reference)
    saved = out / "damaged_records" / f"samples.rec.damaged-at-{offset}"
    assert saved.read_bytes() == bytes(data[offset:])


def test_resuming_with_another_configuration_is_refused(tmp_path, arm2):
    out = tmp_path / "ds"
    _interrupted(arm2, out, after=5)
    with pytest.raises(CollectionMismatchError, match="unfinished collection"):
        collect_in_sim(arm2, out, CollectConfig(n_samples=30, seed=8), progress=False)


@pytest.mark.parametrize("damage", ["flip", "truncate", "delete"])
def test_a_damaged_arrays_file_is_refused_naming_it(tmp_path, reference, damage):
    ds_dir = tmp_path / "ds"
    shutil.copytree(reference.path, ds_dir)
    arrays = ds_dir / "arrays.npz"
    data = bytearray(arrays.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0x01
        arrays.write_bytes(bytes(data))
    elif damage == "truncate":
        arrays.write_bytes(bytes(data[: len(data) // 3]))
    else:
        arrays.unlink()
    with pytest.raises(CorruptFileError, match=r"arrays\.npz"):
        load_dataset(ds_dir)


def test_a_truncated_npz_is_refused_even_without_checksums(tmp_path, reference):
    ds_dir = tmp_path / "ds"
    shutil.copytree(reference.path, ds_dir)
    seg = ds_dir / "segmentation.npz"
    seg.write_bytes(seg.read_bytes()[:500])
    with pytest.raises(CorruptFileError, match=r"segmentation\.npz"):
        load_dataset(ds_dir, verify=False)


def test_a_manifest_that_is_not_json_is_refused(tmp_path, reference):
    ds_dir = tmp_path / "ds"
    shutil.copytree(reference.path, ds_dir)
    (ds_dir / "manifest.json").write_text('{"format": "ffksm-dataset/1", ')
    with pytest.raises(CorruptFileError, match=r"manifest\.json: .*not valid JSON"):
        load_dataset(ds_dir)
    (ds_dir / "manifest.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(CorruptFileError, match="not an ffksm-dataset/1 manifest"):
        load_dataset(ds_dir)


def test_an_empty_folder_is_no_dataset(tmp_path):
    with pytest.raises(DatasetNotFinishedError, match="manifest.json: missing"):
        (tmp_path / "x").mkdir() or load_dataset(tmp_path / "x")


def test_atomic_write_leaves_the_old_file_when_interrupted(tmp_path):
    target = tmp_path / "f.bin"
    atomic_write_bytes(target, b"old")

    class Boom(Exception):
        pass

    from ffksm_lite.files import atomic_write_with

    def write(f):
        f.write(b"half")
        raise Boom

    with pytest.raises(Boom):
        atomic_write_with(target, write)
    assert target.read_bytes() == b"old"
    assert list(tmp_path.iterdir()) == [target]


def test_parallel_workers_are_deterministic(tmp_path, arm2):
    cfg = CollectConfig(n_samples=40, seed=2, workers=2)
    a = collect_in_sim(arm2, tmp_path / "a", cfg, progress=False)
    b = collect_in_sim(arm2, tmp_path / "b", cfg, progress=False)
    np.testing.assert_array_equal(a.angles_cmd_deg, b.angles_cmd_deg)
    np.testing.assert_allclose(a.angles_deg, b.angles_deg, atol=1e-9)
    assert len(a) == 40 and np.all(np.diff(a.command_index) > 0)
    blocks = set(a.command_index // cfg.block_size)
    assert blocks == {0, 1}  # worker 0 took block 0, worker 1 block 1


def test_a_killed_parallel_collection_resumes(tmp_path, arm2, collection_in_another_process):
    """Kill the whole process group mid-collection (a crash), then resume to the same commands."""
    import os
    import signal

    cfg = CollectConfig(n_samples=300, seed=4, workers=2)
    reference = collect_in_sim(arm2, tmp_path / "ref", cfg, progress=False)
    out = tmp_path / "crashed"
    proc = collection_in_another_process(out, 300, 4, records=20, timeout_s=60)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # the workers die a moment after their parent (SIGKILL is delivered, then each process is torn
    # down): until then their record logs are rightly refused as held by a live process (seen under
    # load in CI), so the test waits for the locks to go, as a user re-running after a crash would
    deadline = time.monotonic() + 30
    while any(file_is_held(p) for p in (out / "collection").glob("*.rec")) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not (out / "manifest.json").exists(), "the collection finished before it could be interrupted"
    _same(collect_in_sim(arm2, out, cfg, progress=False), reference)
