"""Simulation core: plant, actuators, signals, controllers, metrics, objective, runner.

No I/O beyond reading scenario files, no tuning, no HTTP. Importing it installs the
content-keyed cache locator of the compiled kernels (`sim.cache`) and writes nothing;
the program's entry point may choose the cache folder (`sim.cache.configure_kernel_cache`).
"""

from gaintune.sim import numba_inline
from gaintune.sim.cache import install_locator

install_locator()
numba_inline.install()
