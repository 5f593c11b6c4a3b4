"""Searches side by side: the candidates that several searches ask for at one time,
simulated together in one batched call.

An identification runs many searches (least squares from each start at each delay, or
CMA-ES at each delay), each plain sequential code that asks for one residual, one
Jacobian's perturbed candidates or one generation at a time (scipy's `least_squares`
cannot be stepped from outside). Each search runs on a thread of its own, and its
`ask` blocks until a round serves it; a round starts when every search still running
is waiting, and evaluates all their candidates at once (`sim.runner.simulate_plants`:
one kernel call, each lane its own plant). Every candidate's result is the same
whichever others share its round (each sample of a batched simulation is its own run,
to the bit), so each search follows the path it follows alone, and the fits are those
of running the searches one after the other.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar, cast

C = TypeVar("C")  # a candidate
R = TypeVar("R")  # its result
T = TypeVar("T")  # what a search returns

Ask = Callable[[Sequence[C]], list[R]]


@dataclass
class _Request(Generic[C, R]):
    candidates: list[C]
    results: list[R] | None = None
    error: BaseException | None = None


@dataclass
class _Rounds(Generic[C, R]):
    """The requests of the searches still running, served a round at a time."""

    evaluate: Callable[[Sequence[C]], list[R]]
    running: int
    pending: list[_Request[C, R]] = field(default_factory=list)
    changed: threading.Condition = field(default_factory=threading.Condition)
    rounds: int = 0

    def ask(self, candidates: Sequence[C]) -> list[R]:
        """A search's candidates' results, once a round has evaluated them."""
        request: _Request[C, R] = _Request(list(candidates))
        with self.changed:
            self.pending.append(request)
            self.changed.notify_all()
            while request.results is None and request.error is None:
                self.changed.wait()
        if request.error is not None:
            raise request.error
        assert request.results is not None
        return request.results

    def finished(self) -> None:
        with self.changed:
            self.running -= 1
            self.changed.notify_all()

    def serve(self) -> None:
        """Rounds until every search has finished."""
        while True:
            with self.changed:
                while self.running > len(self.pending):
                    self.changed.wait()
                if not self.pending:
                    return
                batch, self.pending = self.pending, []
            self._round(batch)

    def _round(self, batch: list[_Request[C, R]]) -> None:
        self.rounds += 1
        flat = [candidate for request in batch for candidate in request.candidates]
        try:
            results = self.evaluate(flat)
        except BaseException as error:  # each search that asked raises it
            with self.changed:
                for request in batch:
                    request.error = error
                self.changed.notify_all()
            return
        with self.changed:
            start = 0
            for request in batch:
                stop = start + len(request.candidates)
                request.results = results[start:stop]
                start = stop
            self.changed.notify_all()


def side_by_side(
    searches: Sequence[Callable[[Ask[C, R]], T]], evaluate: Callable[[Sequence[C]], list[R]]
) -> tuple[list[T], int]:
    """Run every search (each given its `ask`) on a thread of its own, evaluating what
    they ask for a round at a time with `evaluate` (a list of candidates in, their
    results in order out). Returns the searches' results in order and the number of
    rounds; re-raises the first search's error."""
    rounds: _Rounds[C, R] = _Rounds(evaluate, len(searches))
    results: list[T | None] = [None] * len(searches)
    errors: list[BaseException | None] = [None] * len(searches)

    def run(i: int) -> None:
        try:
            results[i] = searches[i](rounds.ask)
        except BaseException as error:
            errors[i] = error
        finally:
            rounds.finished()

    threads = [
        threading.Thread(target=run, args=(i,), name=f"gaintune-search-{i}", daemon=True)
        for i in range(len(searches))
    ]
    for thread in threads:
        thread.start()
    rounds.serve()
    for thread in threads:
        thread.join()
    for error in errors:
        if error is not None:
            raise error
    return cast("list[T]", results), rounds.rounds
