"""./dev exports glibc's allocator settings that benchmarks/allocator.py measured, keeping a caller's own."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess

from ffksm_lite.paths import repository_root
from ffksm_lite.provenance import machine_info

SHOW = "import json, os; print(json.dumps({k: os.environ.get(k) for k in ('MALLOC_MMAP_THRESHOLD_', 'MALLOC_TRIM_THRESHOLD_', 'MALLOC_TOP_PAD_')}))"


def _benchmark_env() -> dict:
    path = repository_root() / "benchmarks" / "allocator.py"
    spec = importlib.util.spec_from_file_location("allocator_benchmark", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.ALLOCATOR_ENV


def _dev_env(extra: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run(
        [str(repository_root() / "dev"), "run", "python", "-c", SHOW],
        env={**env, **extra},
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_dev_exports_the_benchmarked_allocator_settings():
    assert _dev_env({}) == _benchmark_env()


def test_a_callers_own_setting_is_kept():
    got = _dev_env({"MALLOC_TOP_PAD_": "65536"})
    assert got["MALLOC_TOP_PAD_"] == "65536"
    assert got["MALLOC_MMAP_THRESHOLD_"] == _benchmark_env()["MALLOC_MMAP_THRESHOLD_"]


def test_machine_info_records_the_allocator_settings(monkeypatch):
    monkeypatch.setenv("MALLOC_TOP_PAD_", "123")
    assert machine_info()["allocator"]["MALLOC_TOP_PAD_"] == "123"
