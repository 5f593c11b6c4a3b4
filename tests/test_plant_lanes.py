"""Per-sample plants: one call of the joint kernel simulates B samples, each with its own
gains and its own plant (inertia scale, friction and its feedforward, payload, actuator
gain, delay, the state it starts in, the controllers' inertia mismatch). The oracle is
the single-plant path: every sample's results equal, to the bit, those of simulating
its own scenario alone."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from benchmarks.kernel_roofline import distinct_gains
from gaintune.sim.errors import InputError
from gaintune.sim.parallel import kernel_threads, set_kernel_threads
from gaintune.sim.runner import SimResult, simulate, simulate_plants
from gaintune.sim.scenario import Friction, Payload, Scenario, scenario_from_mapping

BASE = scenario_from_mapping(
    {
        "name": "plants",
        "duration_s": 1.2,
        "reference": {"kind": "step", "amplitude_rad": 0.1, "start_s": 0.05},
        "external_disturbance": {"sine_nm": 2.0, "t0_s": 0.4, "t1_s": 0.4},
        "noise": {"position_snr_db": 100, "velocity_snr_db": 70, "seed": 3},
        # low enough that some plants' runs diverge (their lanes are parked)
        "metrics": {"divergence_velocity_rad_s": 1.2},
    }
)


@pytest.fixture
def two_threads() -> Iterator[None]:
    """Chunks over two threads: the second range's chunks read their own plants' rows."""
    before = kernel_threads()
    set_kernel_threads(2)
    yield
    set_kernel_threads(before)


def plants(base: Scenario, count: int, seed: int) -> list[Scenario]:
    """`count` plants of distinct inertia scale, friction, payload (none on every third),
    actuator gain, the controllers' inertia mismatch and delay (0 to 4 periods, one of
    12)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        mass, coulomb, viscous, fraction, scale, gain, mismatch = (
            float(x)
            for x in rng.uniform([0.1, 0.5, 1.0, 0.0, 0.6, 0.7, 0.5], [3, 4, 12, 1, 1.8, 1.3, 2])
        )
        payload = None if i % 3 == 0 else Payload(mass_kg=mass, t_s=0.6)
        friction = Friction(coulomb_nm=coulomb, viscous_nm_s=viscous, feedforward_fraction=fraction)
        update = {
            "inertia_scale": scale,
            "friction": friction,
            "payload": payload,
            "actuator_gain": gain,
            "inertia_mismatch": mismatch,
            "control_delay_steps": 12 if i == 5 else i % 5,
        }
        out.append(base.model_copy(update=update))
    return out


def assert_sample_equals(batch: SimResult, i: int, alone: SimResult) -> None:
    """Sample i of `batch` is `alone`'s only sample, to the bit."""
    assert batch.error_rad is not None and alone.error_rad is not None
    assert batch.torque_nm is not None and alone.torque_nm is not None
    np.testing.assert_array_equal(batch.error_rad[i], alone.error_rad[0])
    np.testing.assert_array_equal(batch.torque_nm[i], alone.torque_nm[0])
    assert set(batch.metrics) == set(alone.metrics)
    for key, values in alone.metrics.items():
        np.testing.assert_array_equal(batch.metrics[key][i], values[0], err_msg=key)
    assert batch.objective[i] == alone.objective[0]
    assert batch.success[i] == alone.success[0]
    assert batch.fail_time_s[i] == alone.fail_time_s[0]


@pytest.mark.parametrize(("name", "diverging"), [("pid", 5), ("dosmc", 23), ("ladrc", 0)])
def test_distinct_plants_in_one_call_equal_each_plant_alone(
    name: str, diverging: int, two_threads: None
) -> None:
    """40 samples (three chunks over two threads), each its own gains and plant; some
    diverge (their lanes are parked at rest beside the others)."""
    scenarios = plants(BASE, 40, seed=7)
    gains = distinct_gains(name, 40, seed=1)
    batch = simulate_plants(scenarios, name, gains, record=True)
    assert np.count_nonzero(~batch.success) == diverging
    for i, sc in enumerate(scenarios):
        assert_sample_equals(batch, i, simulate(sc, name, gains[i : i + 1], record=True))


@pytest.mark.parametrize("name", ["pid", "ladrc", "ros2_pid"])
def test_distinct_starts_running_or_at_rest_in_one_call(name: str) -> None:
    """Each sample its own start (angle, velocity, and a command: the controller warmed
    to give it; every fourth at rest): the actuator starts delivering the command times
    its plant's gain, and each lane's delay ring holds it for its own delay."""
    rng = np.random.default_rng(2)
    scenarios = []
    for i, sc in enumerate(plants(BASE, 24, seed=2)):
        angle, velocity, command = (
            float(x) for x in rng.uniform([-0.05, -0.3, -9], [0.05, 0.3, 9])
        )
        start = {"angle_rad": angle, "velocity_rad_s": velocity, "command_nm": command}
        scenarios.append(sc.replace(initial_state=None if i % 4 == 0 else start))
    gains = distinct_gains(name, 24, seed=1)
    batch = simulate_plants(scenarios, name, gains, record=True)
    for i, sc in enumerate(scenarios):
        assert_sample_equals(batch, i, simulate(sc, name, gains[i : i + 1], record=True))


def test_samples_name_their_plants_and_share_one_gain_set() -> None:
    """plant[i] picks sample i's scenario; one gain set is every sample's."""
    scenarios = plants(BASE, 3, seed=4)
    choice = [2, 0, 2, 1]
    batch = simulate_plants(scenarios, "smc", {"k": 40.0}, plant=choice, record=True)
    for i, p in enumerate(choice):
        assert_sample_equals(batch, i, simulate(scenarios[p], "smc", {"k": 40.0}, record=True))


def test_one_plant_for_every_sample_is_the_scenario_s_own_run() -> None:
    sc = plants(BASE, 2, seed=5)[1]
    gains = distinct_gains("ros2_pid", 5, seed=1)
    alone = simulate(sc, "ros2_pid", gains, record=True)
    batch = simulate_plants([sc], "ros2_pid", gains, plant=[0] * 5, record=True)
    np.testing.assert_array_equal(batch.error_rad, alone.error_rad)
    np.testing.assert_array_equal(batch.torque_nm, alone.torque_nm)
    np.testing.assert_array_equal(batch.objective, alone.objective)


def test_scenarios_that_differ_beyond_their_plants_are_refused() -> None:
    other_reference = BASE.replace(reference={"kind": "step", "amplitude_rad": 0.2})
    with pytest.raises(InputError, match="scenario 1 differs from the first in reference"):
        simulate_plants([BASE, other_reference], "pid")
    early, late = (
        BASE.model_copy(update={"payload": Payload(mass_kg=1.0, t_s=t)}) for t in (0.2, 0.6)
    )
    with pytest.raises(InputError, match="payload.t_s"):
        simulate_plants([early, late], "pid")
    for wrong in ([0, 1], [], [[0]]):
        with pytest.raises(InputError, match="plant: a scenario index"):
            simulate_plants([BASE], "pid", plant=wrong)
