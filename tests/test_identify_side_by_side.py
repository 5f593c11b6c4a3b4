"""Searches side by side (`ident.side_by_side`): each search gets exactly the answers it
would get alone, the rounds gather every running search's request, and an error in a
search or in the evaluation reaches the caller."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pytest

from gaintune.ident.side_by_side import Ask, side_by_side


def walker(seed: int, steps: int) -> Callable[[Ask[float, float]], list[float]]:
    """A search whose next request depends on the answers so far (as a fit's does):
    `steps` requests of 1 to 3 candidates."""

    def search(ask: Ask[float, float]) -> list[float]:
        rng = np.random.default_rng(seed)
        x, seen = float(seed), []
        for _ in range(steps):
            answers = ask([x + float(d) for d in rng.uniform(-1, 1, int(rng.integers(1, 4)))])
            seen += answers
            x = min(answers)
        return seen

    return search


def square(candidates: Sequence[float]) -> list[float]:
    return [(c - 0.3) ** 2 for c in candidates]


def test_each_search_gets_what_it_gets_alone_in_rounds_of_all_that_are_running() -> None:
    steps = [5, 1, 9, 3, 9, 0]
    searches = [walker(seed, n) for seed, n in enumerate(steps)]
    alone = [search(square) for search in searches]
    batches: list[int] = []

    def evaluate(candidates: Sequence[float]) -> list[float]:
        batches.append(len(candidates))
        return square(candidates)

    results, rounds = side_by_side(searches, evaluate)
    assert results == alone
    assert rounds == len(batches) == max(steps)  # every running search in each round
    assert sum(batches) == sum(len(seen) for seen in alone)


def test_an_error_in_a_search_or_in_the_evaluation_is_raised() -> None:
    def failing(ask: Ask[float, float]) -> list[float]:
        ask([1.0])
        raise ValueError("search failed")

    with pytest.raises(ValueError, match="search failed"):
        side_by_side([walker(0, 4), failing, walker(1, 2)], square)

    def refusing(candidates: Sequence[float]) -> list[float]:
        if len(candidates) > 2:
            raise RuntimeError("too many")
        return square(candidates)

    with pytest.raises(RuntimeError, match="too many"):
        side_by_side([walker(seed, 3) for seed in range(3)], refusing)
