"""Margins of a gain set against the discrete loop's own: python-control's margins of a
PD on a pure inertia with the simulator's discretisation and command delay.

The simulator's loop per control period h (semi-implicit Euler, the command applied d
periods late): v+ = v + h u(k - d) / J, q+ = q + h v+, u = -(kp q + kd v), so
L(z) = z^-d (kp h^2 z + kd h (z - 1)) / (J (z - 1)^2).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from gaintune.sim.plant import joint_plant_of
from gaintune.sim.scenario import Scenario, scenario_from_mapping
from gaintune.tuner.robustness import (
    Ranges,
    geometric_grid,
    scenario_robustness,
    sweep_margin,
)
from gaintune.tuner.survival import Survival

# survival reduced to stability: diverged, or still ringing by more than 5 deg at the end
STABILITY = Survival(
    saturation_factor=1e9, variation_factor=1e9, max_steady_error_deg=5.0, steady_error_factor=0
)
WIDE = Ranges(max_extra_delay_steps=40, gain_factor_max=64.0)


def pure_inertia(delay_steps: int) -> Scenario:
    return scenario_from_mapping(
        {
            "name": "pd-on-inertia",
            "joint": "shoulder_pan_joint",
            "actuator": "ideal",
            "friction": {"coulomb_nm": 0.0, "viscous_nm_s": 0.0, "feedforward_fraction": 0.0},
            "noise": None,
            "torque_limit_nm": 1e6,
            "reference": {"kind": "step", "amplitude_rad": 0.1, "start_s": 0.05},
            "duration_s": 2.0,
            "control_delay_steps": delay_steps,
        }
    )


def discrete_loop(
    kp: float, kd: float, inertia: float, h: float, delay: int
) -> ct.TransferFunction:
    """The loop broken at the command: the PD on the measured angle and velocity (the
    project's PID reads the velocity channel, here exact) around the pure inertia
    1/(D s^2) under a held command, which python-control samples exactly (ZOH), and the
    command delay."""
    pd_on_inertia = ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0 / inertia]], [[kp, kd]], 0.0)
    sampled = ct.tf(ct.sample_system(pd_on_inertia, h, method="zoh"))
    return sampled * ct.tf([1], [1] + [0] * delay, dt=h)


def closed_loop_stable(loop: ct.TransferFunction) -> bool:
    return bool(np.all(np.abs(ct.feedback(loop, 1).poles()) < 1.0))


@pytest.mark.parametrize(("kp", "kd"), [(3e4, 600.0), (5e3, 200.0), (2e4, 1500.0)])
def test_margins_match_the_discrete_loop(kp: float, kd: float) -> None:
    sc = pure_inertia(delay_steps=1)
    inertia = float(joint_plant_of(sc).inertia_kgm2[0])
    h = sc.step_s
    loop = discrete_loop(kp, kd, inertia, h, 1)
    gain_margin, phase_margin_deg, _, crossover_rad_s = ct.margin(loop)
    delay_margin_steps = math.floor(math.radians(phase_margin_deg) / crossover_rad_s / h)
    # the margin's delay as an integer count of periods is exactly what the poles say
    assert closed_loop_stable(loop * ct.tf([1], [1] + [0] * delay_margin_steps, dt=h))
    assert not closed_loop_stable(loop * ct.tf([1], [1] + [0] * (delay_margin_steps + 1), dt=h))

    gains = {"kp": kp, "kd": kd, "ki": 0.1, "i_clamp_nm": 0.0, "derivative_filter_s": 0.0}
    stability = scenario_robustness(sc, "pid", gains, survival=STABILITY, ranges=WIDE)
    assert stability.delay_margin_steps == delay_margin_steps
    assert stability.gain_margin_high is not None
    # within one bisection step (2^(1/32), 2.2 %) of the crossing, on either side: that
    # close to it, the run is too short to tell a slow growth from a slow decay
    assert gain_margin / 1.025 <= stability.gain_margin_high.value <= gain_margin * 1.025

    practical = scenario_robustness(sc, "pid", gains)  # the README's "still works"
    assert practical.delay_margin_steps is not None
    assert practical.gain_margin_high is not None
    assert practical.delay_margin_steps <= stability.delay_margin_steps
    assert practical.gain_margin_high.value <= stability.gain_margin_high.value


def test_a_loop_that_fails_nominally_has_no_margins() -> None:
    sc = pure_inertia(delay_steps=3)
    gains = {"kp": 1e5, "kd": 3000.0, "ki": 0.1, "i_clamp_nm": 0.0, "derivative_filter_s": 0.0}
    report = scenario_robustness(sc, "pid", gains)
    assert report.nominal["success"] is False
    assert report.delay_margin_steps is None and report.gain_margin_high is None
    assert report.to_dict()["delay_margin"]["steps"] is None


def test_sensitivity_scales_each_tuned_gain_and_skips_out_of_bounds() -> None:
    sc = pure_inertia(delay_steps=0)
    gains = {"kp": 3e4, "kd": 600.0, "ki": 0.15, "i_clamp_nm": 30.0, "derivative_filter_s": 0.0}
    report = scenario_robustness(sc, "pid", gains, tuned=["kp", "ki"])
    assert set(report.sensitivity) == {"kp", "ki"}
    assert set(report.sensitivity["kp"]) == {"x0.5", "x0.8", "x1.25", "x2"}
    assert report.sensitivity["ki"]["x0.5"] is None  # 0.075 is below ki's bound of 0.1
    kp_half = report.sensitivity["kp"]["x0.5"]
    assert kp_half is not None and kp_half["objective"] != report.nominal["objective"]


def test_sweep_margin_walks_then_bisects() -> None:
    calls: list[float] = []

    def survives(x: float) -> bool:
        calls.append(x)
        return x < 3.0

    margin = sweep_margin(survives, 1.0, geometric_grid(1.0, 16.0, True), refine=6)
    assert not margin.at_limit
    assert 3.0 / 2 ** (1 / 4 / 2**6) <= margin.value < 3.0
    assert calls[:7] == pytest.approx([2 ** (i / 4) for i in range(1, 8)])
    always = sweep_margin(lambda x: True, 1.0, [2.0, 4.0])
    assert always.at_limit and always.value == 4.0
