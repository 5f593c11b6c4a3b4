"""Optuna engines (TPE, CMA-ES, GP, NSGA-II), batched with ask/tell.

One iteration asks `batch` trials, scores them in one batched simulation and tells
them. The study the sampler works on is in memory, so that a checkpoint (the pickled
sampler with its RNG state, and the finished trials) resumes exactly; with a `storage`
URL the finished trials are also copied to a database study that optuna-dashboard can
open. Optuna's heartbeat does not cover ask/tell: the service's lease does.
"""

from __future__ import annotations

import pickle
import threading
from collections.abc import Mapping
from typing import Any, ClassVar, Literal

import numpy as np
import optuna

from gaintune.tuner.optimizers._base import Optimizer, OptimizerError

optuna.logging.set_verbosity(optuna.logging.WARNING)

_LOCK = type(threading.Lock())


def dump_sampler(sampler: optuna.samplers.BaseSampler) -> bytes:
    """Pickle a sampler with its RNG state; its thread locks (NSGA-II has one) are remade."""
    fields = dict(vars(sampler))
    locks = [name for name, value in fields.items() if isinstance(value, _LOCK)]
    for name in locks:
        fields[name] = None
    return pickle.dumps((type(sampler), fields, locks))


def load_sampler(blob: bytes) -> optuna.samplers.BaseSampler:
    cls, fields, locks = pickle.loads(blob)
    sampler: optuna.samplers.BaseSampler = cls.__new__(cls)
    sampler.__dict__.update(fields)
    for name in locks:
        setattr(sampler, name, threading.Lock())
    return sampler


class OptunaOptimizer(Optimizer):
    """Base of the Optuna engines; subclasses choose the sampler."""

    OPTIONS: ClassVar[Mapping[str, Any]] = {"storage": None, "study_name": None}

    def __init__(
        self,
        names: list[str],
        batch: int,
        seed: int,
        options: Mapping[str, Any] | None = None,
        constrained: bool = False,
    ) -> None:
        super().__init__(names, batch, seed, options, constrained)
        self.sampler = self.make_sampler()
        self.study = self._new_study(self.sampler)
        self.pending: list[optuna.trial.Trial] = []
        self.mirror: optuna.Study | None = None
        if self.options["storage"]:
            self.mirror = self._mirror_study(str(self.options["storage"]))

    def make_sampler(self) -> optuna.samplers.BaseSampler:
        raise NotImplementedError

    @property
    def directions(self) -> list[Literal["minimize", "maximize"]]:
        return ["minimize"] * (3 if self.multi_objective else 1)

    def _new_study(self, sampler: optuna.samplers.BaseSampler) -> optuna.Study:
        return optuna.create_study(directions=self.directions, sampler=sampler)

    def _mirror_study(self, url: str) -> optuna.Study:
        name = self.options["study_name"] or f"gaintune-{self.name}-seed{self.seed}"
        try:
            return optuna.create_study(
                storage=url, study_name=str(name), directions=self.directions, load_if_exists=True
            )
        except Exception as e:
            raise OptimizerError(f"optimizer.options.storage: cannot open {url!r}: {e}") from e

    def ask(self) -> np.ndarray:
        distribution = optuna.distributions.FloatDistribution(0.0, 1.0)
        self.pending = [
            self.study.ask({n: distribution for n in self.names}) for _ in range(self.batch)
        ]
        return np.array([[t.params[n] for n in self.names] for t in self.pending])

    def tell(
        self,
        points: np.ndarray,
        objective: np.ndarray,
        components: np.ndarray,
        violation: np.ndarray | None = None,
    ) -> None:
        for i, trial in enumerate(self.pending):
            values = components[i].tolist() if self.multi_objective else float(objective[i])
            trial.set_user_attr("objective", float(objective[i]))
            if violation is not None and self.constrained:
                trial.set_user_attr("violation", float(violation[i]))
                if self.multi_objective:
                    # Optuna's own constraint record: NSGA-II then ranks by constrained
                    # domination (a feasible trial dominates every infeasible one,
                    # infeasible ones rank by total violation); the single-objective
                    # engines already get J ranked by it
                    trial.set_constraint("violation", float(violation[i]))
            self.study.tell(trial, values)
        self.pending = []
        self._sync_mirror()

    def _sync_mirror(self) -> None:
        if self.mirror is None:
            return
        done = len(self.mirror.get_trials(deepcopy=False))
        for trial in self.study.get_trials(deepcopy=False)[done:]:
            self.mirror.add_trial(trial)

    def state(self) -> dict[str, Any]:
        return {
            "sampler": dump_sampler(self.sampler),
            "trials": self.study.get_trials(deepcopy=True),
        }

    def restore(self, state: Mapping[str, Any]) -> None:
        self.sampler = load_sampler(state["sampler"])
        self.study = self._new_study(self.sampler)
        self.study.add_trials(state["trials"])
        self._sync_mirror()

    def pareto(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The front of the trials that satisfy every constraint."""
        if not self.multi_objective:
            return []
        return [
            (np.array([t.params[n] for n in self.names]), np.array(t.values))
            for t in self.study.best_trials
            if t.constraints.get("violation", 0.0) <= 0.0
        ]


class TPE(OptunaOptimizer):
    name = "tpe"
    OPTIONS: ClassVar[Mapping[str, Any]] = {
        **OptunaOptimizer.OPTIONS,
        "n_startup_trials": 10,
        "multivariate": True,
    }

    def make_sampler(self) -> optuna.samplers.BaseSampler:
        return optuna.samplers.TPESampler(
            seed=self.seed,
            n_startup_trials=int(self.options["n_startup_trials"]),
            multivariate=bool(self.options["multivariate"]),
            constant_liar=True,
        )


class CmaEs(OptunaOptimizer):
    name = "cmaes"
    OPTIONS: ClassVar[Mapping[str, Any]] = {**OptunaOptimizer.OPTIONS}

    def make_sampler(self) -> optuna.samplers.BaseSampler:
        # CMA-ES starts at the centre of the box with sigma 1/6 of its width (optuna's
        # defaults; x0 and sigma0 are deprecated since optuna 4.9).
        return optuna.samplers.CmaEsSampler(
            seed=self.seed,
            popsize=max(self.batch, 2),
        )


class GaussianProcess(OptunaOptimizer):
    name = "gp"
    OPTIONS: ClassVar[Mapping[str, Any]] = {**OptunaOptimizer.OPTIONS, "n_startup_trials": 10}

    def make_sampler(self) -> optuna.samplers.BaseSampler:
        try:
            import torch  # noqa: F401
        except ImportError:
            raise OptimizerError(
                "optimizer: gp needs PyTorch; install it with pip install 'gaintune[gp]'"
            ) from None
        return optuna.samplers.GPSampler(
            seed=self.seed, n_startup_trials=int(self.options["n_startup_trials"])
        )


class NsgaII(OptunaOptimizer):
    """Multi-objective over (rise time, overshoot, steady-state error): a Pareto front."""

    name = "nsga2"
    multi_objective = True
    OPTIONS: ClassVar[Mapping[str, Any]] = {
        **OptunaOptimizer.OPTIONS,
        "mutation_prob": None,
        "crossover_prob": 0.9,
    }

    def make_sampler(self) -> optuna.samplers.BaseSampler:
        return optuna.samplers.NSGAIISampler(
            seed=self.seed,
            population_size=max(self.batch, 2),
            mutation_prob=self.options["mutation_prob"],
            crossover_prob=float(self.options["crossover_prob"]),
        )
