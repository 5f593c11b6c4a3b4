"""Scenario matrices (`vary:`), CVaR, and held-out validation scenarios in studies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaintune.tuner.matrix import MAX_MATRIX, Vary, combinations, cvar, matrix_size
from gaintune.tuner.study import StudyError, study_from_mapping

ROOT = Path(__file__).resolve().parents[2]
STUDIES = ROOT / "studies" / "examples"


def study(**fields: object):  # type: ignore[no-untyped-def]
    return study_from_mapping({"controllers": ["pid"], **fields}, "test", STUDIES)


def test_product_has_one_scenario_per_combination_last_field_fastest() -> None:
    s = study(
        scenarios=[
            {
                "name": "base",
                "duration_s": 1.0,
                "vary": {
                    "inertia_mismatch": [0.5, 2.0],
                    "control_delay_steps": [0, 1, 2],
                    "payload.mass_kg": [0.0, 3.0],
                },
            }
        ]
    )
    assert len(s.scenarios) == 2 * 3 * 2
    combos = [(sc.inertia_mismatch, sc.control_delay_steps, sc.payload) for sc in s.scenarios]
    assert combos[0] == (0.5, 0, None)
    assert combos[1][2] is not None and combos[1][2].mass_kg == 3.0
    assert combos[1][2].t_s == 2.0  # the payload's other fields keep their defaults
    assert [c[1] for c in combos[:6]] == [0, 0, 1, 1, 2, 2]
    assert (
        s.scenarios[3].name == "base[inertia_mismatch=0.5,control_delay_steps=1,payload.mass_kg=3]"
    )
    assert len({sc.name for sc in s.scenarios}) == 12
    assert all(sc.duration_s == 1.0 for sc in s.scenarios)
    assert [sc.name for sc in s.bases] == ["base"]  # margins are measured on the base


def test_sample_draws_are_reproducible_by_seed_and_differ_across_seeds() -> None:
    entry = {
        "name": "drawn",
        "vary": {
            "friction.coulomb_nm": {"low": 1.0, "high": 4.0},
            "noise.seed": [0, 1, 2, 3],
            "sample": 6,
        },
    }
    first = study(scenarios=[entry], seed=5)
    again = study(scenarios=[entry], seed=5)
    other = study(scenarios=[entry], seed=6)
    values = [(sc.friction.coulomb_nm, sc.noise.seed) for sc in first.scenarios]  # type: ignore[union-attr]
    assert len(values) == 6
    assert values == [(sc.friction.coulomb_nm, sc.noise.seed) for sc in again.scenarios]  # type: ignore[union-attr]
    assert values != [(sc.friction.coulomb_nm, sc.noise.seed) for sc in other.scenarios]  # type: ignore[union-attr]
    assert all(1.0 <= c <= 4.0 for c, _ in values)
    rng = np.random.default_rng([5, 0])  # the documented stream: (seed, entry position)
    assert values[0][0] == pytest.approx(rng.uniform(1.0, 4.0))


def test_matrix_errors_name_the_field_and_value() -> None:
    with pytest.raises(StudyError, match=r"vary \(inertia_mismatch=-1\).*inertia_mismatch"):
        study(scenarios=[{"name": "x", "vary": {"inertia_mismatch": [1.0, -1.0]}}])
    with pytest.raises(StudyError, match="a range needs sample"):
        study(scenarios=[{"name": "x", "vary": {"inertia_mismatch": {"low": 1, "high": 2}}}])
    with pytest.raises(StudyError, match="no_such_field"):
        study(scenarios=[{"name": "x", "vary": {"no_such_field": [1, 2]}}])


def test_validation_scenarios_are_kept_apart_and_names_stay_unique() -> None:
    s = study(
        scenarios=[{"name": "train", "duration_s": 1.0}],
        validation=[
            {"name": "held-out", "duration_s": 1.0, "vary": {"control_delay_steps": [1, 2]}}
        ],
    )
    assert [sc.name for sc in s.scenarios] == ["train"]
    assert [sc.name for sc in s.validation] == [
        "held-out[control_delay_steps=1]",
        "held-out[control_delay_steps=2]",
    ]
    spec = s.tune_spec("pid")
    assert spec.validation == s.validation and spec.scenarios == s.scenarios
    with pytest.raises(StudyError, match="unique"):
        study(scenarios=[{"name": "a"}], validation=[{"name": "a"}])


def test_cvar_is_the_mean_of_the_worst_fraction() -> None:
    values = np.array([[1.0, 5.0, 3.0, 2.0, 4.0], [0.0, 0.0, 0.0, 0.0, 10.0]])
    assert cvar(values, 0.4).tolist() == [4.5, 5.0]  # the worst 2 of 5
    assert cvar(values, 0.01).tolist() == [5.0, 10.0]  # at least one
    assert cvar(values, 1.0).tolist() == pytest.approx(values.mean(axis=1).tolist())


def test_a_matrix_size_is_a_python_int_that_does_not_wrap() -> None:
    """64 two-value fields: int64's product wraps to 0, and the old cap let it through."""
    fields = {f"noise.f{i}": [0.0, 1.0] for i in range(64)}
    assert matrix_size(fields) == 2**64
    assert matrix_size({**fields, "sample": 8}) == 8
    with pytest.raises(ValueError, match=str(2**64)):
        combinations(Vary.model_validate(fields), 0, 0)


def test_a_study_whose_entries_expand_past_the_limit_in_all_is_refused_before_building() -> None:
    vary = {
        "inertia_mismatch": [1.0 + i / 64 for i in range(64)],
        "control_delay_steps": list(range(64)),
    }
    entries = [{"name": f"m{i}", "duration_s": 0.01, "vary": vary} for i in range(2)]
    with pytest.raises(StudyError, match=f"8192 in all once expanded, above {MAX_MATRIX}"):
        study_from_mapping({"scenarios": entries}, "study", Path("."))
