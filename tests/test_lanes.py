"""The batch-inner core: block layouts, lane plans, metrics computed in the loop, recording."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaintune.sim.arm import arm_plant_of
from gaintune.sim.blocks import metrics_options
from gaintune.sim.cache import configure_kernel_cache, source_hash
from gaintune.sim.controllers import CONTROLLERS, get_controller
from gaintune.sim.lanes import LANES, Layout, lane_plan, mark_lanes_share
from gaintune.sim.metrics import tracking_metrics
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario, load_scenario
from tests.conftest import ROOT, SCENARIOS, VERTICAL_HOME


def test_a_layout_packs_named_columns_into_rows_and_reads_them_back() -> None:
    layout = Layout("example", ["a", ("block", 3), "b"])
    assert layout.size == 5 and layout.at.a == 0 and layout.at.block == LANES
    assert layout.at.b == 4 * LANES
    plan = lane_plan(20)  # two chunks, the second padded
    rng = np.random.default_rng(0)
    columns = {"a": rng.normal(size=20), "block": rng.normal(size=(20, 3)), "b": np.arange(20.0)}
    packed = layout.pack(columns, plan)
    assert packed.shape == (2, 5 * LANES)
    assert packed[1, layout.at.b + 3] == 19.0  # sample 19 is lane 3 of chunk 1
    for key, values in columns.items():
        np.testing.assert_array_equal(layout.unpack(packed, key, plan), values)
    with pytest.raises(ValueError, match=r"missing \['b'\], unexpected \['c'\]"):
        layout.pack({"a": columns["a"], "block": columns["block"], "c": columns["b"]}, plan)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_prepare_fills_exactly_the_declared_parameter_rows(name: str) -> None:
    """The compiled step reads rows by the names `prepare` writes: none missing or extra,
    each of its declared width."""
    spec = get_controller(name)
    columns = spec.prepare(spec.columns(spec.gain_matrix(None)), 1e-3)
    assert set(columns) == set(spec.params.names)
    for key, width in spec.params.widths.items():
        assert np.asarray(columns[key]).reshape(1, -1).shape == (1, width), key


def test_lane_plans_pad_to_whole_chunks_and_never_mix_groups() -> None:
    group = np.array([1.0, 2.0, 1.0, 2.0, 2.0] * 7)  # 35 samples, two groups
    plan = lane_plan(group.size, group)
    assert plan.sample.size % LANES == 0
    for chunk in plan.sample.reshape(-1, LANES):
        assert np.unique(group[chunk]).size == 1
    np.testing.assert_array_equal(plan.sample[plan.first_lane], np.arange(group.size))


def test_dosmc_windows_of_other_lengths_in_one_batch_run_as_they_do_alone() -> None:
    """The window slot is per chunk, so samples are chunked by window length."""
    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml").replace(duration_s=1.5)
    gains = {"window_s": np.array([0.05, 0.02, 0.05, 0.1]), "c1": np.array([20.0, 40, 60, 80])}
    batch = simulate(sc, "dosmc", gains, record=True)
    for i in range(4):
        alone = simulate(sc, "dosmc", {k: v[i : i + 1] for k, v in gains.items()}, record=True)
        np.testing.assert_array_equal(alone.error_rad[0], batch.error_rad[i])
        assert alone.objective[0] == batch.objective[i]


def test_dosmc_lanes_that_share_no_rate_compute_gamma_per_lane_to_the_same_bits() -> None:
    """Alone (padding lanes repeat the sample) a chunk shares gamma and zeta1 of eq.
    (17)-(19) across its lanes; with another rate a beside it, each lane computes them."""
    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml").replace(duration_s=1.5)
    gains = {"rate_a": np.array([100.0, 5.0, 40.0]), "bound_sigma3": np.array([0.0, 2.0, 5.0])}
    batch = simulate(sc, "dosmc", gains, record=True)
    for i in range(3):
        alone = simulate(sc, "dosmc", {k: v[i : i + 1] for k, v in gains.items()}, record=True)
        np.testing.assert_array_equal(alone.error_rad[0], batch.error_rad[i])
        assert alone.sample() == batch.sample(i)


def test_samples_beyond_one_chunk_are_independent_of_their_neighbours() -> None:
    sc = load_scenario(SCENARIOS / "paper_nominal_square.yaml").replace(duration_s=2.0)
    rng = np.random.default_rng(1)
    gains = {"kp": rng.uniform(100, 3000, 37), "kd": rng.uniform(5, 100, 37)}
    batch = simulate(sc, "pid", gains)
    for i in (0, 15, 16, 36):
        alone = simulate(sc, "pid", {k: v[i : i + 1] for k, v in gains.items()})
        assert alone.sample() == batch.sample(i)


@pytest.mark.parametrize(
    ("scenario", "controller"),
    [
        ("paper_nominal_square.yaml", "pid"),
        ("paper_nominal_square.yaml", "dosmc"),
        ("paper_nominal_sine.yaml", "ladrc"),
        ("paper_disturbance_step.yaml", "smc"),
    ],
)
def test_metrics_computed_in_the_loop_equal_those_of_the_recorded_response(
    scenario: str, controller: str
) -> None:
    """The oracle: `tracking_metrics` (itself checked against python-control) of the
    recorded error gives the same figures to the bit."""
    sc = load_scenario(SCENARIOS / scenario).replace(duration_s=3.0)
    spec = get_controller(controller)
    gains = np.repeat(spec.gain_matrix(None), 3, axis=0)
    gains[:, 0] *= [0.5, 1.0, 2.0]
    result = simulate(sc, controller, gains, record=True)
    assert result.error_rad is not None
    offline = tracking_metrics(
        result.time_s,
        result.reference_rad,
        result.error_rad,
        joint_plant_of(sc).reference.edges,
        metrics_options(sc),
    )
    for key, values in offline.items():
        np.testing.assert_array_equal(result.metrics[key], values, err_msg=key)


def test_arm_mode_metrics_equal_those_of_each_joints_recording() -> None:
    sc = Scenario(
        mode="arm",
        home=VERTICAL_HOME,
        duration_s=0.6,
        joints=["shoulder_lift_joint", "elbow_joint"],
        reference={"kind": "square", "amplitude_rad": 0.2, "period_s": 0.4},
    )
    result = simulate(sc, "pid", {"kp": [300.0, 900.0], "kd": [20.0, 40.0]}, record=True)
    assert result.joints is not None
    inputs = arm_plant_of(sc).inputs
    for j, name in enumerate(inputs.joints):
        joint = result.joints[name]
        assert joint.error_rad is not None
        offline = tracking_metrics(
            joint.time_s,
            joint.reference_rad,
            joint.error_rad,
            inputs.references[j].edges,
            metrics_options(sc),
        )
        for key, values in offline.items():
            np.testing.assert_array_equal(joint.metrics[key], values, err_msg=f"{name} {key}")


def test_recording_is_only_what_was_asked_for_and_changes_no_metric() -> None:
    sc = load_scenario(SCENARIOS / "paper_disturbance_step.yaml").replace(duration_s=1.0)
    gains = {"c": np.array([10.0, 30.0, 90.0])}
    plain = simulate(sc, "smc", gains)
    assert plain.error_rad is None and plain.torque_nm is None
    every = simulate(sc, "smc", gains, record=True)
    some = simulate(sc, "smc", gains, record=[2])
    assert some.error_rad is not None and some.torque_nm is not None and every.error_rad is not None
    assert some.error_rad.shape == (1, sc.n_steps)
    np.testing.assert_array_equal(some.error_rad[some.row(2)], every.error_rad[2])
    with pytest.raises(ValueError, match="sample 0 was not recorded"):
        some.row(0)
    for key in plain.metrics:
        np.testing.assert_array_equal(plain.metrics[key], some.metrics[key])


def test_a_failed_run_records_nothing_after_it_failed(quiet_step: Scenario) -> None:
    # unfiltered derivative gain beyond the sampled-data limit kd h / D > 2, no saturation
    sc = quiet_step.replace(torque_limit_nm=1e6)
    result = simulate(sc, "pid", {"kd": 3000.0, "derivative_filter_s": 0.0}, record=True)
    assert not result.success[0]
    fail_step = round(result.fail_time_s[0] / sc.step_s)
    assert result.error_rad is not None and result.torque_nm is not None
    assert np.all(np.isfinite(result.error_rad[0, : fail_step + 1]))
    assert np.all(np.isnan(result.error_rad[0, fail_step + 1 :]))
    assert np.all(np.isnan(result.torque_nm[0, fail_step + 1 :]))


def test_importing_the_simulator_writes_nothing(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    code = "import gaintune.sim.runner, gaintune.tuner.tuning, gaintune.api.main; print('imported')"
    env = {**os.environ, "GAINTUNE_CACHE_DIR": str(cache)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert out.stdout.strip() == "imported", out.stderr
    assert not cache.exists()


def test_the_program_chooses_the_kernel_cache_root(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import gaintune.sim.cache

    monkeypatch.setattr(gaintune.sim.cache, "_chosen", [])  # the rest of the session keeps its own
    assert configure_kernel_cache(tmp_path) == tmp_path
    assert gaintune.sim.cache.kernel_cache_root() == tmp_path
    assert len(source_hash()) == 16


def test_lanes_share_marks_the_chunks_whose_lanes_agree_on_the_named_rows() -> None:
    layout = Layout("example", ["a", "b", "lanes_share"])
    plan = lane_plan(40)  # three chunks, the last padded with its last sample
    a, b = np.ones(40), np.arange(40.0)
    a[20], b[:16], b[32:] = 2.0, 7.0, 5.0  # chunk 0 agrees on both, chunk 1 on neither
    a[33] = np.nan  # chunk 2 agrees on b only: NaN agrees with nothing
    block = layout.pack({"a": a, "b": b, "lanes_share": np.zeros(40)}, plan)
    mark_lanes_share(block, layout, ["a"])
    np.testing.assert_array_equal(layout.unpack(block, "lanes_share", plan)[::16], [1, 0, 0])
    mark_lanes_share(block, layout, ["a", "b"])
    np.testing.assert_array_equal(layout.unpack(block, "lanes_share", plan)[::16], [1, 0, 0])
    mark_lanes_share(block, layout, ["b"])
    np.testing.assert_array_equal(layout.unpack(block, "lanes_share", plan)[::16], [1, 0, 1])
