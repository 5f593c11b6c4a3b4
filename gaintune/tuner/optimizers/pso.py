"""Particle swarm optimisation with pyswarms' backend, the paper's method.

Driven one iteration at a time (evaluate, personal and global bests, velocity and
position update) so that each iteration can be checkpointed, cancelled and resumed.
pyswarms draws from numpy's global RNG; it is reseeded from (seed, iteration) before
every draw, which makes a resumed run bit-identical to an uninterrupted one.
Star and Ring topologies only: pyswarms' Random and Pyramid fail under numpy 2.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from importlib.resources import files
from typing import Any, ClassVar

import numpy as np

from gaintune.tuner.optimizers._base import Optimizer, OptimizerError, iteration_seed

# pyswarms reads its logging configuration from the file LOG_CFG names, at its import
os.environ.setdefault("LOG_CFG", str(files("gaintune.tuner.optimizers") / "pyswarms_logging.yaml"))

from pyswarms.backend.generators import create_swarm
from pyswarms.backend.handlers import BoundaryHandler, VelocityHandler
from pyswarms.backend.operators import compute_pbest
from pyswarms.backend.topology import Ring, Star

SWARM_FIELDS = (
    "position",
    "velocity",
    "pbest_pos",
    "pbest_cost",
    "best_pos",
    "best_cost",
    "current_cost",
)


class ParticleSwarm(Optimizer):
    name = "pso"
    OPTIONS: ClassVar[Mapping[str, Any]] = {
        "c1": 0.5,
        "c2": 0.3,
        "w": 0.9,
        "topology": "star",
        "k": 3,
        "p": 2,
        "velocity_clamp": 0.5,
        "boundary": "reflective",
    }

    def __init__(
        self,
        names: list[str],
        batch: int,
        seed: int,
        options: Mapping[str, Any] | None = None,
        constrained: bool = False,
    ) -> None:
        super().__init__(names, batch, seed, options, constrained)
        o = self.options
        if o["topology"] not in ("star", "ring"):
            raise OptimizerError(
                f"optimizer.options.topology: {o['topology']!r}; "
                "pyswarms' star and ring work (random and pyramid fail "
                "under numpy 2)"
            )
        for key in ("c1", "c2", "w", "velocity_clamp"):
            if not isinstance(o[key], int | float) or not np.isfinite(o[key]) or o[key] < 0:
                raise OptimizerError(f"optimizer.options.{key}: must be a number >= 0")
        if o["topology"] == "ring" and not 1 <= int(o["k"]) < batch:
            raise OptimizerError(f"optimizer.options.k: ring neighbours must be in 1..{batch - 1}")
        self.topology = Star() if o["topology"] == "star" else Ring(static=False)
        self.bounds = (np.zeros(self.dims), np.ones(self.dims))
        clamp = float(o["velocity_clamp"])
        self.clamp = (-clamp, clamp) if clamp > 0 else None
        self.boundary = BoundaryHandler(strategy=str(o["boundary"]))
        self.velocity_handler = VelocityHandler(strategy="unmodified")
        self.iteration = 0
        np.random.seed(iteration_seed(seed, 0))
        self.swarm = create_swarm(
            batch,
            self.dims,
            options={"c1": o["c1"], "c2": o["c2"], "w": o["w"]},
            bounds=self.bounds,
            clamp=self.clamp,
        )
        self.swarm.pbest_cost = np.full(batch, np.inf)
        self.swarm.best_cost = np.inf

    def ask(self) -> np.ndarray:
        return np.array(self.swarm.position, dtype=float, copy=True)

    def tell(
        self,
        points: np.ndarray,
        objective: np.ndarray,
        components: np.ndarray,
        violation: np.ndarray | None = None,
    ) -> None:
        swarm = self.swarm
        swarm.current_cost = np.asarray(objective, dtype=float)
        swarm.pbest_pos, swarm.pbest_cost = compute_pbest(swarm)
        if isinstance(self.topology, Ring):
            swarm.best_pos, swarm.best_cost = self.topology.compute_gbest(
                swarm, p=int(self.options["p"]), k=int(self.options["k"])
            )
        else:
            swarm.best_pos, swarm.best_cost = self.topology.compute_gbest(swarm)
        np.random.seed(iteration_seed(self.seed, self.iteration + 1))
        swarm.velocity = self.topology.compute_velocity(
            swarm, self.clamp, self.velocity_handler, self.bounds
        )
        swarm.position = self.topology.compute_position(swarm, self.bounds, self.boundary)
        self.iteration += 1

    def state(self) -> dict[str, Any]:
        fields = {f: np.array(getattr(self.swarm, f), copy=True) for f in SWARM_FIELDS}
        return {"iteration": self.iteration, "swarm": fields}

    def restore(self, state: Mapping[str, Any]) -> None:
        self.iteration = int(state["iteration"])
        for f, value in state["swarm"].items():
            setattr(self.swarm, f, np.array(value, copy=True))
