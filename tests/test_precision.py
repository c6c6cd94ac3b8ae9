"""`precision`: which CPUs the "auto" policy trains in bfloat16, read from /proc/cpuinfo's flags."""

import pytest

from ffksm_lite.selfmodel.precision import cpu_has_native_bf16, use_bf16


def cpuinfo(flags: str) -> str:
    return f"processor\t: 0\nvendor_id\t: AuthenticAMD\nflags\t\t: {flags}\n\nprocessor\t: 1\nflags\t\t: amx_bf16\n"


@pytest.mark.parametrize(
    ("flags", "native"),
    [
        ("fpu sse2 avx2 fma", False),  # Zen 1 to 3: bfloat16 has no product instructions
        ("avx2 fma avx512f avx512_bf16", True),  # Zen 4 and 5, Cooper Lake
        ("avx2 avx512f amx_bf16 amx_tile", True),  # Sapphire Rapids and later
        ("avx512f avx512_bf16x", False),  # a flag is matched whole, not as a prefix
    ],
)
def test_native_bfloat16_is_amx_or_avx512_bf16_in_the_first_flags_line(flags, native):
    assert cpu_has_native_bf16(cpuinfo(flags)) is native


def test_no_flags_line_is_no_native_bfloat16():
    assert cpu_has_native_bf16("") is False and cpu_has_native_bf16("Features\t: fp asimd sve\n") is False


def test_the_policies_resolve_as_documented():
    assert use_bf16("off", "cpu") is False and use_bf16("on", "cpu") is True
    assert use_bf16("auto", "cpu") is cpu_has_native_bf16()
    assert use_bf16("on", "cuda") is False  # a GPU runs float32 under every policy
    with pytest.raises(ValueError, match="bf16 must be one of auto, on, off"):
        use_bf16("fast", "cpu")
