"""Tuning engine: search spaces, optimisers, checkpoints, best-gain YAML."""
