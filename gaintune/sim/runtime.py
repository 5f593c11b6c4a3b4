"""What a program that simulates sets up once, where it starts (the command line, the
server's workers, Dask workers, the benchmarks); importing `sim` does neither.

- The kernel cache folder (`sim.cache.configure_kernel_cache`).
- One BLAS thread. The only BLAS work here is on matrices of a few rows (the actuator's
  exact discretisation, `scipy.linalg.expm`), which never gain from threads, while
  OpenBLAS's idle threads spin on the cores: with two processes simulating at once (two
  service workers, two Dask workers on a machine) each ran about 1.6-2.8x slower than
  alone, and with one BLAS thread each runs at its full speed (README, Speed). Results
  are the same to the bit either way (checked on the tuning runs' floats).
"""

from __future__ import annotations

import os
from pathlib import Path

from gaintune.sim.cache import configure_kernel_cache


def limit_blas_threads() -> None:
    """One thread in every BLAS of the process, those loaded later included.

    threadpoolctl limits only the libraries already loaded, and scipy loads its own
    OpenBLAS (another copy than numpy's) when `scipy.linalg` is first imported: limited
    before that, it kept two threads, and the actuator's `expm` took 8 ms of CPU a call
    instead of 0.1. The environment variable covers any BLAS loaded later still."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS, to be limited below)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")  # for the rest of the process


def configure_process(cache_root: Path | None = None) -> Path:
    """One BLAS thread and the kernel cache folder (returned)."""
    limit_blas_threads()
    return configure_kernel_cache(cache_root)
