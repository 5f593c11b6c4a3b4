"""The batched runner: batch equals unbatched, determinism, failures as data, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaintune.sim.controllers import GainError, get_controller
from gaintune.sim.robot import RobotError
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, ScenarioError, load_scenario, scenario_from_mapping
from tests.conftest import SCENARIOS


@pytest.mark.parametrize("name", ["pid", "dosmc"])
def test_batched_results_equal_unbatched_sample_by_sample(
    name: str, nominal_step: Scenario
) -> None:
    spec = get_controller(name)
    rng = np.random.default_rng(0)
    defaults = np.array([g.default for g in spec.gains])
    gains = np.tile(defaults, (5, 1))
    tuned = [j for j, g in enumerate(spec.gains) if g.tune]
    gains[:, tuned] *= rng.uniform(0.7, 1.3, (5, len(tuned)))
    batch = simulate(nominal_step, name, gains, record=True)
    for i in range(5):
        single = simulate(nominal_step, name, gains[i : i + 1], record=True)
        np.testing.assert_array_equal(single.error_rad[0], batch.error_rad[i])
        assert single.objective[0] == batch.objective[i]


def test_same_seed_same_result_and_other_seed_other_noise(nominal_step: Scenario) -> None:
    a = simulate(nominal_step, "ladrc", record=True)
    b = simulate(nominal_step, "ladrc", record=True)
    np.testing.assert_array_equal(a.error_rad, b.error_rad)
    other = nominal_step.replace(noise={"position_snr_db": 124, "velocity_snr_db": 74, "seed": 5})
    c = simulate(other, "ladrc", record=True)
    assert not np.array_equal(a.error_rad, c.error_rad)


def test_noise_level_follows_the_snr(nominal_step: Scenario) -> None:
    """SNR relative to the power of the reference (relative to home, as scenarios state it)."""
    from gaintune.sim.plant import joint_plant_of

    sc = nominal_step.replace(noise={"position_snr_db": 40.0, "velocity_snr_db": 20.0, "seed": 1})
    plant = joint_plant_of(sc).inputs
    home = sc.home[2]  # type: ignore[index]
    power = np.mean((plant.references[0].position - home) ** 2)
    assert power == pytest.approx(0.25)  # a square wave between -0.5 and +0.5 rad
    assert 10 * np.log10(power / np.mean(plant.noise_q**2)) == pytest.approx(40.0, abs=0.2)
    assert 10 * np.log10(power / np.mean(plant.noise_v**2)) == pytest.approx(20.0, abs=0.2)


def test_a_diverging_run_is_data_with_an_ordered_penalty(quiet_step: Scenario) -> None:
    # Unfiltered derivative gain beyond the sampled-data limit kd h / D > 2, no saturation.
    sc = quiet_step.replace(torque_limit_nm=1e6)
    result = simulate(
        sc, "pid", {"kd": [25.0, 1800.0, 3000.0, 10000.0], "derivative_filter_s": 0.0}
    )
    assert result.success[0]
    assert not result.success[1:].any()
    assert all("diverged" in m for m in result.message[1:])
    assert np.all(np.diff(result.fail_time_s[1:]) < 0)  # more gain, earlier failure
    assert np.all(np.diff(result.objective) > 0)  # earlier failures rank worse
    assert np.all(np.isfinite(result.objective))
    assert np.isnan(result.metrics["rise_time_s"][1])


def test_payload_and_disturbance_change_the_response() -> None:
    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml")
    calm = sc.replace(external_disturbance=None, payload=None)
    e_dist = simulate(sc, "pid").sample()["max_steady_error_deg"]
    e_calm = simulate(calm, "pid").sample()["max_steady_error_deg"]
    assert e_dist > 3 * e_calm


@pytest.mark.parametrize(
    ("gains", "message"),
    [
        ({"kp": 1e9}, r"pid.kp: 1e\+09 is outside its bounds"),
        ({"kp": float("nan")}, "pid.kp: gain must be a finite number"),
        ({"kq": 1.0}, "unknown gain"),
        (np.ones((2, 3)), r"shape \(B, 5\)"),
    ],
)
def test_bad_gains_are_refused_with_the_gain_named(
    gains: object, message: str, quiet_step: Scenario
) -> None:
    with pytest.raises(GainError, match=message):
        simulate(quiet_step, "pid", gains)  # type: ignore[arg-type]


def test_unknown_controller_lists_the_registered_ones(quiet_step: Scenario) -> None:
    with pytest.raises(ValueError, match="controllers: pid, smc, ladrc, dosmc"):
        simulate(quiet_step, "lqr")


def test_unknown_robot_is_refused() -> None:
    with pytest.raises(RobotError, match="valid robots"):
        simulate(Scenario(robot="r2d2", duration_s=0.1), "pid")


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"duration_s": -1.0}, "duration_s"),
        ({"duration_s": float("nan")}, "duration_s"),
        ({"reference": {"kind": "ramp"}}, "reference"),
        ({"reference": {"kind": "sine", "period_s": 0}}, "reference.period_s"),
        ({"friction": {"feedforward_fraction": 1.5}}, "friction.feedforward_fraction"),
        ({"noise": {"seed": -3}}, "noise.seed"),
        ({"actuator": "hydraulic"}, "actuator"),
        ({"duartion_s": 3.0}, "duartion_s"),
    ],
)
def test_invalid_scenarios_name_the_field(data: dict[str, object], field: str) -> None:
    with pytest.raises(ScenarioError, match=rf"scenario: {field}"):
        scenario_from_mapping(data)


def test_wrong_yaml_is_a_scenario_error(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "bad.yaml"
    path.write_text("reference: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(path)
    path.write_text("- just\n- a list\n")
    with pytest.raises(ScenarioError, match="expected a mapping"):
        load_scenario(path)


def test_stale_kernel_caches_are_pruned_and_the_used_ones_kept(tmp_path: Path) -> None:
    import os
    import time

    from gaintune.sim.cache import prune_stale_caches

    used, fresh, stale = (tmp_path / name for name in ("used", "fresh", "stale"))
    for folder in (used, fresh, stale):
        folder.mkdir()
        (folder / "kernel.nbi").write_text("index")
    month_ago = time.time() - 31 * 86400.0
    os.utime(stale, (month_ago, month_ago))
    os.utime(used, (month_ago, month_ago))
    os.utime(used)  # what decorating a kernel whose folder exists does (`sim.cache`)
    assert prune_stale_caches(tmp_path) == [stale]
    assert used.exists() and fresh.exists() and not stale.exists()
