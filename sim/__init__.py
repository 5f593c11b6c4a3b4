"""Simulation core: plant, actuators, signals, controllers, metrics, objective, runner.

No I/O beyond reading scenario files, no tuning, no HTTP, and nothing runs at import:
where compiled kernels are cached is chosen by the program's entry point
(`sim.cache.configure_kernel_cache`).
"""
