"""Controller building blocks against independent forms, and closed-loop sanity."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from sim.controllers import CONTROLLERS, dosmc
from sim.controllers._laws import fhan, observer_coefficients, observer_gains
from sim.runner import simulate
from sim.scenario import Scenario
from tests.conftest import SCENARIOS


def fhan_branch_form(x1: float, x2: float, r: float, h: float) -> float:
    """Han (2009), the branch form of fhan."""
    d = r * h
    d0 = h * d
    y = x1 + h * x2
    a0 = np.sqrt(d * d + 8.0 * r * abs(y))
    a = x2 + (a0 - d) / 2.0 * np.sign(y) if abs(y) > d0 else x2 + y / h
    return -r * np.sign(a) if abs(a) > d else -r * a / d


def test_fhan_agrees_with_hans_branch_form() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5000):
        x1, x2 = rng.normal(0.0, [1.0, 5.0]) * 10.0 ** rng.uniform(-4, 1)
        r, h = 10.0 ** rng.uniform(0, 4), 10.0 ** rng.uniform(-4, -1)
        assert fhan(x1, x2, r, h) == pytest.approx(
            fhan_branch_form(x1, x2, r, h), rel=1e-7, abs=1e-9 * r
        )


@pytest.mark.parametrize("n_states", [3, 4])
def test_observer_discretisation_is_scipys_exact_zoh(n_states: int) -> None:
    wo, h = np.array([50.0, 266.7, 2500.0]), 1e-3
    packed = observer_coefficients(wo, n_states, h)
    beta = observer_gains(wo, n_states)
    n = n_states
    for i in range(wo.size):
        A = np.diag(np.ones(n - 1), 1)
        A[:, 0] = -beta[i]
        B = np.zeros((n, 2))
        B[1, 0] = 1.0
        B[:, 1] = beta[i]
        Ad, Bd, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, 2))), h, method="zoh")
        np.testing.assert_allclose(packed[i, : n * n].reshape(n, n), Ad, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(packed[i, n * n : n * n + n], Bd[:, 0], rtol=1e-7, atol=1e-13)
        np.testing.assert_allclose(packed[i, n * n + n :], Bd[:, 1], rtol=1e-7, atol=1e-12)


def test_observer_gains_are_binomial_in_the_bandwidth() -> None:
    np.testing.assert_allclose(
        observer_gains(np.array([200.0]), 4)[0], [800.0, 6 * 200.0**2, 4 * 200.0**3, 200.0**4]
    )
    np.testing.assert_allclose(observer_gains(np.array([800.0 / 3]), 3)[0][0], 800.0)


def test_dosmc_regularisation_stays_within_zero_and_one() -> None:
    rng = np.random.default_rng(3)
    h = 1e-3
    for _ in range(20):
        gains = {g.name: np.array([g.default]) for g in dosmc.GAINS}
        gains["sigma_z4"] = np.array([10.0 ** rng.uniform(-1, 4)])
        gains["rate_a"] = np.array([10.0 ** rng.uniform(-1, 3)])
        gains["window_s"] = np.array([10.0 ** rng.uniform(-3, -0.5)])
        params = dosmc.prepare(gains, h)[0]
        state = np.zeros(dosmc.state_size(params[None, :]))
        values = []
        for k in range(2000):
            state[dosmc.Z4] = rng.normal(0.0, 10.0 ** rng.uniform(-2, 4))
            values.append(dosmc.regularisation(params, state, k * h))
        values_arr = np.array(values)
        assert np.all(values_arr >= 0.0) and np.all(values_arr <= 1.0)
        assert values_arr[0] == 0.0  # no compensation before t_f, eq. (19)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_default_gains_track_the_nominal_step_stably(name: str, nominal_step: Scenario) -> None:
    result = simulate(nominal_step, name)
    m = result.sample()
    assert m["success"], result.message
    assert m["rise_time_s"] is not None and m["rise_time_s"] < 1.5
    assert m["overshoot_pct"] < 15.0
    assert m["steady_state_error_deg"] < 1.0
    assert m["max_steady_error_deg"] < 2.0


def test_gpio_compensation_beats_plain_smc_under_disturbance() -> None:
    """Same surface and reaching gains: adding the GPIO estimate must reduce the error."""
    from sim.scenario import load_scenario

    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml")
    smc = simulate(sc, "smc", {"c": 30.0, "xi": 1.0, "k": 30.0})
    observed = simulate(
        sc, "dosmc", {"c1": 30.0, "xi": 1.0, "k": 30.0, "td_r0": 1e5, "td_h0_s": 1e-3}
    )
    assert observed.sample()["max_steady_error_deg"] < 0.5 * smc.sample()["max_steady_error_deg"]


def test_ladrc_rejects_a_constant_load() -> None:
    base = Scenario(
        home=[0.0, -1.5708, 0.0, 0.0, 0.0, 0.0],
        duration_s=3.0,
        noise=None,
        reference={"kind": "step", "amplitude_rad": 0.2},
    )
    loaded = base.replace(
        external_disturbance={
            "sine_nm": 0.0,
            "triangle_nm": 0.0,
            "offset_nm": 8.0,
            "t0_s": 1.0,
            "t1_s": 1.0,
        }
    )
    m = simulate(loaded, "ladrc").sample()
    assert m["success"] and m["steady_state_error_deg"] < 0.01
