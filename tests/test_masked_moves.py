"""No masked memory in the kernels' lane loops (issue 28, item 2), in AVX2 code.

`benchmarks.masked_moves` compiles a joint kernel for a Zen 3 (AVX2, the issue's
machine) whatever this machine is, and counts `vmaskmovpd` in its assembly. The lane
loops' loads and stores are indexed by the lane; the only masked moves left are at fixed
offsets: `metrics.close_hold`'s unrolled loop over a chunk's first lanes, once per hold.
"""

from __future__ import annotations

import pytest

from benchmarks.masked_moves import count, measure

LISTING = """\
\t.p2align\t4, 0x90
.LBB0_12:
\tvmaskmovpd\t(%r8,%rcx,8), %ymm1, %ymm3
\tvmaskmovpd\t%ymm3, %ymm1, 128(%r8,%rcx,8)
\tvmaskmovpd\t%ymm8, %ymm5, 1536(%r9)
\tvmovupd\t%zmm0, 64(%rax,%rdx,8) {%k1}
\tvmovupd\t%zmm0, 64(%rax,%rdx,8)
\tvaddpd\t%ymm1, %ymm2, %ymm3
"""


def test_the_count_tells_masked_moves_by_their_address() -> None:
    assert count(LISTING) == {"masked_moves": 4, "indexed": 3, "instructions": 6}


@pytest.mark.slow  # compiles two kernels from an empty cache: about 25 s
@pytest.mark.parametrize("controller", ["pid", "dosmc"])
def test_the_lane_loops_compile_without_masked_moves_for_avx2(controller: str) -> None:
    """At d53ba33 these counts were 33 (PID) and 50 (DOSMC), 17 and 34 of them indexed:
    `track`'s and `account_torque`'s conditional stores, ros2_pid's clamp."""
    counted = measure(controller, "znver3")
    assert counted["instructions"] > 1000  # a kernel was compiled and read
    assert counted["indexed"] == 0
