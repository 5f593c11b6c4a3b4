"""Controller building blocks against independent forms, and closed-loop sanity."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from gaintune.sim.controllers import CONTROLLERS, dosmc
from gaintune.sim.controllers._laws import (
    fhan,
    observer_coefficients,
    observer_correct,
    observer_gains,
    observer_predict,
)
from gaintune.sim.lanes import LANES, lane_plan
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario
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


def unpack_observer(packed: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return packed[: n * n].reshape(n, n), packed[n * n : n * n + n], packed[n * n + n :]


@pytest.mark.parametrize("n_states", [3, 4])
def test_observer_model_is_scipys_exact_zoh_of_the_integrator_chain(n_states: int) -> None:
    n, h = n_states, 1e-3
    A = np.diag(np.ones(n - 1), 1)  # z1' = z2, z2' = z3 + u, z3' = z4 ...
    B = np.zeros((n, 1))
    B[1, 0] = 1.0
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, 1))), h, method="zoh")
    for packed in observer_coefficients(np.array([50.0, 266.7, 2500.0]), n, h):
        phi, gamma, _ = unpack_observer(packed, n)
        np.testing.assert_allclose(phi, Ad, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(gamma, Bd[:, 0], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n_states", [3, 4])
def test_observer_error_poles_are_the_image_of_the_continuous_design(n_states: int) -> None:
    """Phi (I - L C) has the characteristic polynomial (z - exp(-wo h))^n."""
    n, h = n_states, 1e-3
    wo = np.array([50.0, 200.0, 800.0 / 3.0, 2500.0])
    for w, packed in zip(wo, observer_coefficients(wo, n, h), strict=True):
        phi, _, gain = unpack_observer(packed, n)
        error_dynamics = phi @ (np.eye(n) - np.outer(gain, np.eye(n)[0]))
        expected = np.poly(np.full(n, np.exp(-w * h)))
        np.testing.assert_allclose(np.poly(error_dynamics), expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize(("n_states", "ramp"), [(3, 0.0), (4, 40.0)])
def test_observer_is_exact_on_its_own_model(n_states: int, ramp: float) -> None:
    """A double integrator with a held input and a disturbance f0 + f1 t (constant for the
    ESO, a ramp for the GPIO): after the transient the corrected estimate is the true
    position, velocity and disturbance. A continuous observer discretised with the
    measurement held over the step fails this: its z3 is biased by the velocity."""
    n, h, wo = n_states, 1e-3, 200.0
    packed = observer_coefficients(np.array([wo]), n, h)[0]
    z = np.zeros(n)
    rng = np.random.default_rng(3)
    q, v, f0 = 0.3, -0.5, 2.0
    for k in range(600):
        t = k * h
        estimate = _observer_step(z, packed, n, q, None)
        f_now = f0 + ramp * t
        if k > 400:  # the transient of poles at exp(-wo h) has died out
            np.testing.assert_allclose(estimate[:3], [q, v, f_now], rtol=0, atol=1e-6)
        u = rng.normal(0.0, 5.0)
        # exact step of q'' = u + f0 + f1 t over [t, t + h] with u held
        a0 = u + f_now
        q += h * v + h * h / 2 * a0 + ramp * h**3 / 6
        v += h * a0 + ramp * h * h / 2
        _observer_step(z, packed, n, None, u)


def _observer_step(
    z: np.ndarray, packed: np.ndarray, n: int, y: float | None, u: float | None
) -> np.ndarray:
    """Plain numpy reference of observer_correct (y given) or observer_predict (u given)."""
    phi, gamma, gain = unpack_observer(packed, n)
    if y is not None:
        z += gain * (y - z[0])
    if u is not None:
        z[:] = phi @ z + gamma * u
    return z.copy()


def test_compiled_observer_updates_match_the_matrix_form() -> None:
    packed = observer_coefficients(np.array([200.0]), 4, 1e-3)[0]
    # lane 0 of one chunk: the coefficients and the states are rows of LANES values
    params = np.zeros((1, packed.size, LANES))
    params[0, :, 0] = packed
    params = params.reshape(1, -1)
    state = np.zeros((1, 4 * LANES))
    rng = np.random.default_rng(5)
    z_reference = np.zeros(4)
    for _ in range(50):
        y, u = rng.normal(), rng.normal(0.0, 10.0)
        observer_correct(state, 0, params, 0, 4, y, 0, 0)
        observer_predict(state, 0, params, 0, 4, u, 0, 0)
        _observer_step(z_reference, packed, 4, y, u)
        z_compiled = state[0, ::LANES]
        np.testing.assert_allclose(z_compiled, z_reference, rtol=1e-12, atol=1e-9)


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
        columns = dosmc.prepare(gains, h)
        plan = lane_plan(1)
        params = dosmc.PARAMS.pack(columns, plan)
        state = np.zeros((1, dosmc.STATE.size * LANES))
        window = np.zeros((1, dosmc.buffer_rows(columns) * LANES))
        values = []
        for k in range(2000):
            state[0, dosmc.S.z4] = rng.normal(0.0, 10.0 ** rng.uniform(-2, 4))
            _, slot, gamma, _ = dosmc.tick(params, 0, k, k * h)
            for shared_by_lanes in (True, False):  # gamma once per chunk, or per lane
                f = dosmc.regularisation(
                    params, state, window, 0, 0, slot, gamma, shared_by_lanes, k * h
                )
                values.append(f)
        values_arr = np.array(values)
        assert np.all(values_arr >= 0.0) and np.all(values_arr <= 1.0)
        assert values_arr[0] == values_arr[1] == 0.0  # no compensation before t_f, eq. (19)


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
    from gaintune.sim.scenario import load_scenario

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


def test_dosmc_tracks_a_sine_on_an_exact_model_whatever_its_feedback_gains() -> None:
    """No disturbance, exact D0 and G0: the GPIO's z3 stays at zero, so the feedforward of
    the TD alone tracks and the error is the TD's one-step lag A w h for low and high
    gains alike (a biased observer made it 1.3 deg at c1 = k = 10)."""
    amplitude, period, h = 0.5, 4.0, 1e-3
    sc = Scenario(
        home=[0.0, -1.5708, 0.0, 0.0, 0.0, 0.0],
        duration_s=8.0,
        actuator="ideal",
        noise=None,
        friction={"coulomb_nm": 0.0, "viscous_nm_s": 0.0},
        reference={"kind": "sine", "amplitude_rad": amplitude, "period_s": period},
        metrics={"steady_after_s": 2.0},
    )
    gains = {"c1": [10.0, 100.0], "k": [10.0, 100.0], "xi": 0.001, "td_r0": 1000.0}
    max_error_deg = simulate(sc, "dosmc", gains).metrics["max_steady_error_deg"]
    one_step_lag_deg = np.degrees(amplitude * 2.0 * np.pi / period * h)
    assert np.all(max_error_deg < 1.1 * one_step_lag_deg), max_error_deg


def test_default_gains_keep_the_papers_ordering_on_the_disturbance_step() -> None:
    """Fig. 9's ordering with moderate gains: the observers beat PID and plain SMC, the
    GPIO (which also estimates the disturbance's rate) beats the ESO."""
    from gaintune.sim.scenario import load_scenario

    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml")
    error_deg = {
        name: simulate(sc, name).sample()["max_steady_error_deg"]
        for name in ("dosmc", "ladrc", "smc", "pid")
    }
    assert error_deg["dosmc"] < error_deg["ladrc"] < error_deg["smc"] < error_deg["pid"], error_deg
