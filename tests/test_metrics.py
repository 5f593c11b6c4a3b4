"""Step metrics against python-control's step_info and analytic second-order values."""

from __future__ import annotations

import control
import numpy as np
import pytest

from gaintune.sim.metrics import (
    MetricsOptions,
    edges_of_recording,
    metrics_of_recording,
    step_edge_metrics,
    tracking_metrics,
)

T = np.linspace(0.0, 20.0, 20001)


def oracle(system: control.TransferFunction) -> tuple[np.ndarray, dict[str, float]]:
    response = control.step_response(system, T)
    y = np.squeeze(response.outputs)
    info = control.step_info(y, T, yfinal=1.0, RiseTimeLimits=(0, 0.9), SettlingTimeThreshold=0.01)
    return y, info


@pytest.mark.parametrize(
    "system",
    [
        control.tf([1.0], [0.5, 1.0]),  # first order, tau = 0.5 s
        control.tf([4.0], [1.0, 0.8, 4.0]),  # zeta = 0.2
        control.tf([25.0], [1.0, 5.0, 25.0]),  # zeta = 0.5
        control.tf([9.0], [1.0, 4.2, 9.0]),  # zeta = 0.7
        control.tf([1.0, 4.0], [1.0, 3.0, 4.0]),  # a zero: large overshoot
    ],
)
def test_step_metrics_agree_with_python_control(system: control.TransferFunction) -> None:
    y, info = oracle(system)
    ours = step_edge_metrics(T, y[None, :], 0.0, 1.0)
    assert ours["rise_time_s"][0] == pytest.approx(info["RiseTime"], abs=1e-12)
    assert ours["overshoot_pct"][0] == pytest.approx(info["Overshoot"], rel=1e-9, abs=1e-9)
    assert ours["settling_time_s"][0] == pytest.approx(info["SettlingTime"], abs=1e-12)


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.5, 0.8])
def test_overshoot_matches_analytic_second_order(zeta: float) -> None:
    wn = 3.0
    y = np.squeeze(
        control.step_response(control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2]), T).outputs
    )
    expected = 100.0 * np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2))
    ours = step_edge_metrics(T, y, 0.0, 1.0)["overshoot_pct"][0]
    assert ours == pytest.approx(expected, rel=2e-4)


def test_downward_edge_and_offset_levels_are_normalised() -> None:
    """A step from 2 down to 1.5 behaves like a unit step: same rise and overshoot."""
    y_unit = np.squeeze(control.step_response(control.tf([4.0], [1.0, 1.6, 4.0]), T).outputs)
    unit = step_edge_metrics(T, y_unit, 0.0, 1.0)
    down = step_edge_metrics(T, 2.0 - 0.5 * y_unit, 2.0, 1.5)
    for key in unit:
        assert down[key][0] == pytest.approx(unit[key][0], rel=1e-9)


def test_response_that_never_rises_has_no_rise_or_settling_time() -> None:
    y = 0.5 * (1.0 - np.exp(-T))
    ours = step_edge_metrics(T, y, 0.0, 1.0)
    assert np.isnan(ours["rise_time_s"][0])
    assert np.isnan(ours["settling_time_s"][0])
    assert ours["overshoot_pct"][0] == 0.0


def test_steady_state_error_is_mean_abs_error_over_last_quarter() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    reference = np.ones_like(t)
    error = np.where(t < 3.0, 0.5, 0.01) * np.sign(np.sin(50 * t) + 1e-9)
    m = tracking_metrics(t, reference, error[None, :], [(0, t.size, 0.0, 1.0)])
    window = np.abs(error[-1000:])
    assert m["steady_state_error_deg"][0] == pytest.approx(np.degrees(window.mean()))
    assert m["max_steady_error_deg"][0] == pytest.approx(np.degrees(0.01))
    assert m["rms_error_deg"][0] == pytest.approx(np.degrees(np.sqrt(np.mean(error**2))))


def test_steady_window_can_start_at_a_given_time() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    error = np.where(t < 1.0, 1.0, 0.0)
    error[2500] = 0.2  # inside [1, 4) but outside the last quarter
    options = MetricsOptions(steady_after_s=1.0)
    m = tracking_metrics(t, np.zeros_like(t), error[None, :], [], options)
    assert m["max_steady_error_deg"][0] == pytest.approx(np.degrees(0.2))
    assert np.isnan(m["rise_time_s"][0])  # a reference without edges has no step metrics


def test_square_wave_metrics_average_over_edges() -> None:
    y_unit = np.squeeze(
        control.step_response(control.tf([4.0], [1.0, 1.6, 4.0]), T[:10001]).outputs
    )
    y = np.concatenate([y_unit, 1.0 - y_unit])
    t = np.arange(y.size) * 1e-3
    reference = np.concatenate([np.ones(10001), np.zeros(10001)])
    edges = [(0, 10001, 0.0, 1.0), (10001, 20002, 1.0, 0.0)]
    m = tracking_metrics(t, reference, (reference - y)[None, :], edges)
    single = step_edge_metrics(t[:10001], y_unit, 0.0, 1.0)
    assert m["rise_time_s"][0] == pytest.approx(single["rise_time_s"][0])
    assert m["overshoot_pct"][0] == pytest.approx(single["overshoot_pct"][0])


def test_recording_edges_are_found_in_the_data() -> None:
    t = np.arange(3000) * 1e-3
    reference = np.where(t < 1.0, 0.0, 1.0)
    y = np.where(t < 1.0, 0.0, 1.0 - np.exp(-(t - 1.0) / 0.1))
    assert edges_of_recording(reference, y) == [(1000, 3000, 0.0, 1.0)]
    m = metrics_of_recording(t, reference, y)
    assert m["rise_time_s"] == pytest.approx(0.1 * np.log(10.0), abs=2e-3)
    # A log starting on the edge: the edge is at sample 0, from the first response value.
    assert edges_of_recording(reference[1000:], y[1000:])[0][:3] == (0, 2000, 0.0)
    # A sine is not piecewise constant: no edges, no step metrics.
    sine = np.sin(2 * np.pi * t)
    assert edges_of_recording(sine, sine) == []
