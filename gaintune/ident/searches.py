"""How one output-error fit searches the unit box of its parameters (`ident.fit`):
least squares from a start, with a forward-difference Jacobian whose perturbed points
are one request of side-by-side candidates (`ident.side_by_side`), or CMA-ES (`cmaes`),
each generation one request, polished by least squares.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import least_squares

from gaintune.ident.side_by_side import Ask

Method = Literal["least_squares", "cmaes"]
CMAES: Method = "cmaes"  # the fit's own CMA-ES (`cmaes_from`), not the optimiser of that name
METHODS: tuple[Method, ...] = ("least_squares", CMAES)  # `identify --method`
# the finite-difference step, absolute in each parameter's unit box (at the top of the
# box it steps down): scipy's `diff_step` is relative to the value, and vanishes at 0,
# where a friction or a payload starts, leaving its Jacobian column zero
UNIT_STEP = 1e-4


Candidate = tuple[np.ndarray, int | None]  # a point of the unit box and a delay (None: the base's)


@dataclass(frozen=True)
class Search:
    """How `identify` searches: least squares from `starts` starts, or CMA-ES."""

    method: Method = "least_squares"
    starts: int = 3
    seed: int = 0
    cmaes_generations: int = 30
    progress: Callable[[str], None] | None = None


class Differenced:
    """The residual of candidates in the unit box and its forward-difference Jacobian,
    the residual at the last point kept for the Jacobian that least squares asks next.
    `ask` evaluates candidates (`ident.side_by_side`): a Jacobian's perturbed points are
    one request, simulated side by side."""

    def __init__(self, ask: Ask[Candidate, np.ndarray], delay: int | None):
        self.ask, self.delay = ask, delay
        self.last: tuple[np.ndarray, np.ndarray] | None = None

    def _known(self, u: np.ndarray) -> bool:
        return self.last is not None and np.array_equal(self.last[0], u)

    def residual(self, u: np.ndarray) -> np.ndarray:
        if not self._known(u):
            self.last = (u.copy(), self.ask([(u, self.delay)])[0])
        assert self.last is not None
        return self.last[1]

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        steps, moved = [], []
        for j in range(u.size):
            step = UNIT_STEP if u[j] + UNIT_STEP <= 1.0 else -UNIT_STEP
            point = u.copy()
            point[j] += step
            steps.append(step)
            moved.append((point, self.delay))
        known = self._known(u)
        results = self.ask(moved if known else [(u, self.delay), *moved])
        if not known:
            self.last, results = (u.copy(), results[0]), results[1:]
        assert self.last is not None
        at = self.last[1]
        return np.column_stack([(r - at) / step for r, step in zip(results, steps, strict=True)])


def cheapest(fits: Sequence[tuple[np.ndarray, float]]) -> int:
    """The index of the fit (u, cost) of least cost; a tie keeps the earlier search, as
    running the searches one after the other would."""
    return min(range(len(fits)), key=lambda i: fits[i][1])


def least_squares_from(
    ask: Ask[Candidate, np.ndarray], delay: int | None, u0: np.ndarray
) -> tuple[np.ndarray, float]:
    """(u, cost) of least squares from `u0`."""
    differenced = Differenced(ask, delay)
    fit = least_squares(
        differenced.residual,
        u0,
        jac=differenced.jacobian,
        bounds=(0.0, 1.0),
        x_scale="jac",
        xtol=1e-10,
        ftol=1e-12,
        max_nfev=200,
    )
    return fit.x, float(fit.cost)


def cmaes_from(
    ask: Ask[Candidate, np.ndarray], dims: int, delay: int | None, seed: int, generations: int
) -> tuple[np.ndarray, float]:
    """(u, cost) of CMA-ES, each generation one request, polished by least squares."""
    from cmaes import CMA

    optimizer = CMA(
        mean=np.full(dims, 0.5), sigma=0.3, bounds=np.tile([0.0, 1.0], (dims, 1)), seed=seed
    )
    best_u, best_cost = np.full(dims, 0.5), math.inf
    for _ in range(generations):
        population = [optimizer.ask() for _ in range(optimizer.population_size)]
        told = []
        for u, r in zip(population, ask([(u, delay) for u in population]), strict=True):
            cost = 0.5 * float(np.sum(r**2))
            told.append((u, cost))
            if cost < best_cost:
                best_u, best_cost = u, cost
        optimizer.tell(told)
    # polish where CMA-ES stopped
    return least_squares_from(ask, delay, best_u)
