"""Optimiser registry: engines are looked up by name and imported lazily."""

from __future__ import annotations

import importlib

from gaintune.sim.errors import not_registered
from gaintune.tuner.optimizers._base import Optimizer, OptimizerError, iteration_seed

_REGISTRY: dict[str, tuple[str, str]] = {
    "pso": ("gaintune.tuner.optimizers.pso", "ParticleSwarm"),
    "tpe": ("gaintune.tuner.optimizers.optuna_engines", "TPE"),
    "cmaes": ("gaintune.tuner.optimizers.optuna_engines", "CmaEs"),
    "gp": ("gaintune.tuner.optimizers.optuna_engines", "GaussianProcess"),
    "nsga2": ("gaintune.tuner.optimizers.optuna_engines", "NsgaII"),
}
OPTIMIZERS = tuple(_REGISTRY)
# what a study, a job or a run that names no optimiser uses
DEFAULT_OPTIMIZER = "pso"


def get_optimizer(name: str) -> type[Optimizer]:
    """The optimiser class registered under `name`."""
    if name not in _REGISTRY:
        message = not_registered(name, OPTIMIZERS, kind="optimizers")
        raise OptimizerError(f"optimizer: {message}")
    module, attribute = _REGISTRY[name]
    engine: type[Optimizer] = getattr(importlib.import_module(module), attribute)
    return engine


__all__ = [
    "DEFAULT_OPTIMIZER",
    "OPTIMIZERS",
    "Optimizer",
    "OptimizerError",
    "get_optimizer",
    "iteration_seed",
]
