"""The optimiser interface: ask for a batch of unit-box points, tell their scores.

Every engine can hand its whole state to a checkpoint (`state()`) and continue from it
(`restore()`), so that a resumed run continues exactly as an uninterrupted one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from gaintune.sim.errors import InputError


class OptimizerError(InputError):
    """An unknown optimiser, or an option it does not take; the message names it."""


def iteration_seed(seed: int, iteration: int) -> int:
    """A 32-bit seed derived from (job seed, iteration), for engines with a global RNG.

    Iteration 0 is the initial swarm; the update after iteration i uses i + 1.
    """
    return int(np.random.SeedSequence([seed, iteration]).generate_state(1)[0])


class Optimizer(ABC):
    """Minimises over [0, 1]^dims in batches of `batch` points."""

    name: str = ""
    multi_objective: bool = False
    #: option name -> default; anything else is refused with its name
    OPTIONS: ClassVar[Mapping[str, Any]] = {}

    def __init__(
        self,
        names: list[str],
        batch: int,
        seed: int,
        options: Mapping[str, Any] | None = None,
        constrained: bool = False,
    ) -> None:
        """`constrained`: the run has hard constraints; `tell` then gets each point's
        violation, and its objective is already ranked (`tuner.constraints.ranked`)."""
        if batch < 1:
            raise OptimizerError(f"{self.name}: particles must be at least 1")
        unknown = sorted(set(options or {}) - set(self.OPTIONS))
        if unknown:
            raise OptimizerError(
                f"optimizer.options: {self.name} has no option(s) {', '.join(unknown)}; "
                f"options: {', '.join(self.OPTIONS) or 'none'}"
            )
        self.names = list(names)
        self.dims = len(names)
        self.batch = batch
        self.seed = seed
        self.options = {**self.OPTIONS, **(options or {})}
        self.constrained = constrained

    @abstractmethod
    def ask(self) -> np.ndarray:
        """The next batch of points, (batch, dims) in [0, 1]."""

    @abstractmethod
    def tell(
        self,
        points: np.ndarray,
        objective: np.ndarray,
        components: np.ndarray,
        violation: np.ndarray | None = None,
    ) -> None:
        """Scores of the points just asked: scalar J (batch,) ranked by the constraints,
        (t_r, M_p, e_ss) (batch, 3), and the constraints' violation (batch,), 0 where
        they all hold. Single-objective engines need only the ranked J."""

    @abstractmethod
    def state(self) -> dict[str, Any]:
        """Everything needed to continue exactly from here (picklable)."""

    @abstractmethod
    def restore(self, state: Mapping[str, Any]) -> None:
        """Continue from a `state()`."""

    def pareto(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(unit point, (t_r, M_p, e_ss)) of the Pareto front; empty for one objective."""
        return []
