"""Masked memory moves in each joint kernel's machine code (issue 28, item 2).

    python -m benchmarks.masked_moves [--json] [--cpu native|znver3] [--controllers pid]

A lane loop that loads or stores under a per-lane condition compiles to masked moves:
AVX2's `vmaskmovpd` (slow on the Zen 3 the issue measured: 4 % of DOSMC's instructions,
10 % of its loop's time) or, on AVX-512, moves under a k register. Each kernel is
compiled in a child process with an empty kernel cache, for this machine or, with
`--cpu znver3`, for a Zen 3 (AVX2 and FMA, no AVX-512: numba's `NUMBA_CPU_NAME` and
`NUMBA_CPU_FEATURES`), so that an AVX-512 machine shows the AVX2 code too. The count is
of instructions in the kernel's assembly (`inspect_asm`), split by their address:
through an index register (a vectorised lane loop over a chunk's rows) or at a fixed
offset (an unrolled loop: `metrics.close_hold`'s over a chunk's first lanes, which runs
once per hold, not per step).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("dosmc", "pid", "ladrc", "smc", "ros2_pid")
# LLVM's names of a Zen 3's features less AVX-512 (numba reads the host's otherwise)
ZEN3_FEATURES = ",".join(
    [
        *(f"+{f}" for f in ("64bit", "adx", "aes", "avx", "avx2", "bmi", "bmi2", "clflushopt")),
        *(f"+{f}" for f in ("clwb", "cmov", "cx16", "cx8", "f16c", "fma", "fsgsbase", "fxsr")),
        *(f"+{f}" for f in ("lzcnt", "mmx", "movbe", "pclmul", "popcnt", "prfchw", "rdrnd")),
        *(f"+{f}" for f in ("rdseed", "sahf", "sha", "sse", "sse2", "sse3", "sse4.1")),
        *(f"+{f}" for f in ("sse4.2", "sse4a", "ssse3", "vaes", "vpclmulqdq", "xsave")),
        *(f"+{f}" for f in ("xsavec", "xsaveopt", "xsaves")),
        *(f"-avx512{f}" for f in ("f", "vl", "bw", "dq", "cd", "vbmi", "ifma", "vnni")),
        *(f"-avx512{f}" for f in ("bf16", "bitalg", "vpopcntdq", "vbmi2", "vp2intersect")),
    ]
)
AVX2_MASKED = re.compile(r"^\s*vmaskmovp[sd]\s")
# an AVX-512 move with a memory operand under a k mask, e.g. vmovupd %zmm1, 8(%rax) {%k1}
K_MASKED = re.compile(r"^\s*vmov\w*\s.*\(.*\{%k[1-7]\}")
INDEXED = re.compile(r"\(%\w+,%\w+")


def count(assembly: str) -> dict[str, int]:
    """Masked moves in an assembly listing: all, those through an index register, and the
    number of instructions."""
    lines = [line for line in assembly.splitlines() if line.startswith("\t")]
    lines = [line for line in lines if not line.strip().startswith(".")]  # directives
    masked = [line for line in lines if AVX2_MASKED.match(line) or K_MASKED.match(line)]
    return {
        "masked_moves": len(masked),
        "indexed": sum(1 for line in masked if INDEXED.search(line)),
        "instructions": len(lines),
    }


def child(name: str) -> dict[str, Any]:
    """In the child: compile the controller's joint kernel (`gaintune warmup`'s build, in
    the empty cache folder the parent gives) and count its masked moves."""
    from gaintune.sim.controllers import get_controller
    from gaintune.sim.runner import kernel_for
    from gaintune.sim.warmup import build

    build(name, "joint")
    kernel = kernel_for(get_controller(name))
    return {"controller": name, **count("\n".join(kernel.inspect_asm().values()))}


def measure(name: str, cpu: str) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if cpu != "native":
        env.update(NUMBA_CPU_NAME=cpu, NUMBA_CPU_FEATURES=ZEN3_FEATURES)
    with tempfile.TemporaryDirectory(prefix="gaintune-masked-") as cache:
        env["GAINTUNE_CACHE_DIR"] = cache
        out = subprocess.run(
            [sys.executable, "-m", "benchmarks.masked_moves", "--child", name],
            cwd=ROOT,
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
    return {"cpu": cpu, **json.loads(out.stdout.strip().splitlines()[-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--cpu", default="znver3", choices=("native", "znver3"))
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child)))
        return
    rows = [measure(name, args.cpu) for name in args.controllers]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"masked memory moves per joint kernel, compiled for {args.cpu}")
    print(f"{'controller':>10} {'masked':>7} {'indexed':>8} {'instructions':>13}")
    for row in rows:
        print(
            f"{row['controller']:>10} {row['masked_moves']:>7} {row['indexed']:>8}"
            f" {row['instructions']:>13}"
        )


if __name__ == "__main__":
    main()
