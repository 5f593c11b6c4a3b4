"""Simulation core: plant, actuators, signals, controllers, metrics, objective, runner.

No I/O beyond reading scenario files, no tuning, no HTTP.
"""
