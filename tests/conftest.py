"""Test ordering for the parallel run (`make test` runs pytest with 2 xdist workers), and the CPU
instruction set the pinned hashes need."""

import os

# test_runtime pins the bytes that main wrote on an AVX2 machine. torch's CPU kernels (ATen, MKL,
# oneDNN) round differently with AVX-512, so on an AVX-512 machine the same seeds gave other
# features and weights. The caps must be set before torch is imported; they are upper bounds, so
# a machine without AVX2 runs as it would.
for _variable, _isa in (("ATEN_CPU_CAPABILITY", "avx2"), ("MKL_ENABLE_INSTRUCTIONS", "AVX2"),
                        ("ONEDNN_MAX_CPU_ISA", "AVX2")):
    os.environ.setdefault(_variable, _isa)

import pytest  # noqa: E402


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Start the tests marked ``slow`` first: the smoke pipeline alone takes most of the suite's time,
    so a worker that begins with it finishes while the other runs everything else."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
