"""The roofline benchmark's reference loop does the kernel's arithmetic: on the same inputs
its metrics are the kernel's to the bit (`benchmarks/kernel_roofline.py`)."""

from __future__ import annotations

import pytest

from benchmarks import kernel_roofline


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pid", "dosmc"])
def test_reference_loop_gives_the_kernels_metrics_to_the_bit(controller: str) -> None:
    inputs = kernel_roofline.Inputs(controller, 32, 2.5)  # two holds of the square wave
    kernel_roofline.check_shared(inputs)
    work = inputs.project()
    out_run, out_holds = kernel_roofline.run_reference(inputs)
    agreement = kernel_roofline.agreement(inputs, work, out_run, out_holds)
    assert all(row["identical"] for row in agreement.values()), agreement
