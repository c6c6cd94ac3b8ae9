"""`hardware`: the CPU's identity read from /proc/cpuinfo's text, and the matrix-product probe."""

import pytest
import torch

from ffksm_lite.book.hardware import TRAIN_STEP_GEMM, cpu_identity, describe_speed, gemm_gflops, speed_probe

ZEN = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 1
model name\t: AMD EPYC
stepping\t: 2
cpu MHz\t\t: 1996.249
flags\t\t: fpu sse sse2 avx fma avx2 bmi2

processor\t: 1
vendor_id\t: GenuineIntel
cpu family\t: 6
model\t\t: 143
model name\t: another core's block, never read
"""

ARM = """processor\t: 0
BogoMIPS\t: 243.75
Features\t: fp asimd evtstrm sve
CPU implementer\t: 0x41
"""


def test_the_first_processors_block_is_read_with_its_numbers_and_units():
    assert cpu_identity(ZEN) == {
        "name": "AMD EPYC",
        "vendor": "AuthenticAMD",
        "family": 23,
        "model": 1,
        "stepping": 2,
        "mhz": 1996,
        "units": ["avx2", "fma"],
    }


def test_what_a_cpuinfo_lacks_is_none_and_arm_features_are_units():
    arm = cpu_identity(ARM)
    assert arm["units"] == ["asimd", "sve"] and arm["family"] is None and arm["mhz"] is None and arm["name"] is None
    assert cpu_identity("") == {k: ([] if k == "units" else None) for k in cpu_identity(ZEN)}


def test_the_probe_measures_and_gives_back_the_thread_count():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)  # neither the suite's one thread nor the probe's counts
        gflops = gemm_gflops(1, shape=(512, 64, 64), min_seconds=0.01)
        assert gflops > 0 and torch.get_num_threads() == 3
        probe = speed_probe(threads=2, min_seconds=0.01)
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)
    with pytest.raises(ValueError, match="at least 1"):
        gemm_gflops(0)
    assert set(probe["gemm_gflops_by_threads"]) == {"1", "2"}
    without_clock = {k: v for k, v in cpu_identity().items() if k != "mhz"}  # the clock changes between reads
    assert {k: v for k, v in probe["cpu"].items() if k != "mhz"} == without_clock


def test_the_probed_product_is_the_training_steps_largest():
    from ffksm_lite.selfmodel.model import ModelConfig
    from ffksm_lite.selfmodel.train_config import TrainConfig

    t, m = TrainConfig(), ModelConfig()
    assert TRAIN_STEP_GEMM == (t.images_per_batch * t.rays_per_image * t.samples_per_ray, m.coord_width, m.coord_width)


def test_a_reader_gets_one_line_and_an_old_record_none():
    speed = {"cpu": cpu_identity(ZEN), "gemm_gflops_by_threads": {"2": 51.34, "1": 28.6}}
    assert describe_speed(speed) == (
        "family 23 model 1, 2.0 GHz, avx2 fma; the step's matrix product 28.6 GFLOP/s on 1 thread, 51.3 on 2"
    )
    assert describe_speed(None) == "" and describe_speed({"gemm_gflops_by_threads": {"1": 3.0}}) == (
        "the step's matrix product 3.0 GFLOP/s on 1 thread"
    )


def test_bfloat16_rates_are_read_beside_the_float32_ones():
    gflops = gemm_gflops(1, shape=(512, 64, 64), min_seconds=0.01, dtype="bfloat16")
    assert gflops > 0
    with pytest.raises(ValueError, match="float32 or bfloat16"):
        gemm_gflops(1, dtype="float16")
    speed = {
        "cpu": cpu_identity(ZEN),
        "gemm_gflops_by_threads": {"1": 89.9, "2": 176.4},
        "gemm_bf16_gflops_by_threads": {"1": 420.0, "2": 814.8},
    }
    assert describe_speed(speed).endswith(
        "the step's matrix product 89.9 GFLOP/s on 1 thread, 176.4 on 2 (bfloat16: 420.0 GFLOP/s on 1 thread, 814.8 on 2)"
    )


def test_the_probe_measures_bfloat16_exactly_where_auto_trains_in_it():
    from ffksm_lite.selfmodel.precision import use_bf16

    probe = speed_probe(threads=1, min_seconds=0.01)
    assert ("gemm_bf16_gflops_by_threads" in probe) == use_bf16("auto", "cpu")
