"""The blocks of one run (`sim.control_stage.Blocks`): built from the gains and a plant's inputs,
and read back per sample when the run is over. Joint mode and arm mode share them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from gaintune.sim.control_stage import (
    LANE,
    RING_ROW,
    SAMPLE_ROWS,
    Blocks,
    Drives,
    Signals,
    WorkRows,
)
from gaintune.sim.controllers import ControllerSpec
from gaintune.sim.lanes import LANES, LanePlan, lane_plan, mark_lanes_share
from gaintune.sim.metrics import (
    ACCUMULATORS,
    HOLD_FIGURES,
    Holds,
    Limits,
    MetricsOptions,
    hold_plan,
)
from gaintune.sim.plant import PlantInputs
from gaintune.sim.scenario import Scenario

Record = bool | Sequence[int]


@dataclass(frozen=True, kw_only=True)
class LaneRun:
    """What a closed loop leaves per moving joint (J) and sample (B)."""

    holds: np.ndarray  # (J, B, E, 5) figures of every hold
    sum_sq: np.ndarray  # (J, B) sum of e^2 over the run, rad^2
    variation_nm: np.ndarray  # (J, B) total variation of the torque
    saturated_steps: np.ndarray  # (J, B)
    fail_step: np.ndarray  # (B,) -1 where the run did not fail
    recorded: np.ndarray  # (R,) sample indices
    error_rad: np.ndarray | None  # (J, R, N) float32
    torque_nm: np.ndarray | None  # (J, R, N) float32


def recorded_samples(record: Record, batch: int) -> np.ndarray:
    if record is True:
        return np.arange(batch)
    if record is False:
        return np.zeros(0, dtype=np.int64)
    samples = np.asarray(record, dtype=np.int64).reshape(-1)
    if samples.size and (samples.min() < 0 or samples.max() >= batch):
        raise ValueError(f"record: sample indices must lie in 0..{batch - 1}")
    return samples


@dataclass(frozen=True, kw_only=True)
class SampleInputs:
    """Per moving joint (J) and sample (B), what the control stage reads of each lane's
    own (`sim.control_stage.SAMPLE_ROWS`): a sample's own plant's and start's. Each field
    is the `PlantInputs` field of the same name, per sample."""

    inertia0_kgm2: np.ndarray  # (J, B) the controllers' nominal D, mismatch applied
    ff_coulomb_nm: np.ndarray  # (J, B) the controllers' friction feedforward
    ff_viscous_nm_s: np.ndarray  # (J, B)
    actuator_gain: np.ndarray  # (J, B) scale on the delivered torque
    delay_steps: np.ndarray  # (J, B) int: control periods between command and actuator
    initial_rad: np.ndarray  # (J, B) the state a run starts in
    initial_velocity_rad_s: np.ndarray  # (J, B)
    initial_command_nm: np.ndarray  # (J, B) NaN: at rest


def uniform_inputs(inputs: PlantInputs, batch: int) -> SampleInputs:
    """Every sample with the scenario's own (or its own, where a field is (B, J))."""
    joints = len(inputs.joints)

    def spread(name: str) -> np.ndarray:
        value = np.asarray(getattr(inputs, name))
        if value.ndim == 2:  # (B, J): each sample its own (`sim.arm.ArmPlant.with_friction`)
            return np.ascontiguousarray(value.T)
        column = np.broadcast_to(value, (joints,))
        return np.repeat(column[:, None], batch, axis=1)

    return SampleInputs(**{f.name: spread(f.name) for f in fields(SampleInputs)})


def lane_blocks(
    spec: ControllerSpec,
    gains: np.ndarray,
    *,
    step_s: float,
    holds: Holds,
    samples: SampleInputs,
    recorded: np.ndarray,
) -> tuple[Blocks, LanePlan, WorkRows]:
    """The blocks of B samples x J joints, gains (B, J, n_gains); chunks are joint-major
    (all chunks of joint 0, then joint 1, ...), so a chunk's lanes share one joint. Each
    lane's own rows hold its sample's `samples`."""
    batch, joints = gains.shape[0], gains.shape[1]
    prepared = [spec.prepare(spec.columns(gains[:, j, :]), step_s) for j in range(joints)]
    group = None
    if spec.chunk_uniform is not None:
        group = np.stack([p[spec.chunk_uniform] for p in prepared], axis=1)
    plan = lane_plan(batch, group)
    chunks = plan.n_chunks * joints
    buffer = max(spec.buffer_rows(p) for p in prepared)
    record_row = np.full((joints, plan.n_chunks * LANES), -1, dtype=np.int64)
    for i, sample in enumerate(recorded):
        record_row[:, plan.first_lane[sample]] = np.arange(joints) * recorded.size + i
    n_steps = holds.of_step.shape[1]
    most_holds = holds.start.shape[1]
    delays = samples.delay_steps
    depth = int(delays.max()) + 1  # the ring holds the longest delay's commands
    lane_delays = bool(np.any(delays != depth - 1))
    rows = WorkRows(RING_ROW * LANES, depth, (RING_ROW + depth) * LANES, lane_delays)
    work_rows = RING_ROW + depth + most_holds * HOLD_FIGURES
    params = np.concatenate([spec.params.pack(p, plan) for p in prepared])
    if spec.lanes_share:
        mark_lanes_share(params, spec.params, spec.lanes_share)
    work = np.zeros((chunks, work_rows * LANES))
    lanes = work.reshape(joints, plan.n_chunks, work_rows, LANES)
    for row, name in SAMPLE_ROWS.items():  # each lane its sample's own
        values = np.asarray(getattr(samples, name), dtype=float)[:, plan.sample]
        lanes[:, :, LANE.rows[row], :] = values.reshape(joints, plan.n_chunks, LANES)
    blocks = Blocks(
        params=params,
        state=np.zeros((chunks, spec.state.size * LANES)),
        buffer=np.zeros((chunks, buffer * LANES)),
        work=work,
        recorded=np.zeros((2, joints * recorded.size, n_steps), dtype=np.float32),
        record_row=record_row.reshape(chunks, LANES),
    )
    return blocks, plan, rows


def per_sample(block: np.ndarray, plan: LanePlan, joints: int) -> np.ndarray:
    """(J, B, rows) from a joint-major block (J * n_chunks, rows * LANES)."""
    lanes = block.reshape(joints, plan.n_chunks, -1, LANES).transpose(0, 1, 3, 2)
    return lanes.reshape(joints, plan.n_chunks * LANES, -1)[:, plan.first_lane]


def lane_run(
    blocks: Blocks,
    plan: LanePlan,
    rows: WorkRows,
    *,
    joints: int,
    fail_step: np.ndarray | None,
    recorded: np.ndarray,
) -> LaneRun:
    """Read the per-sample results out of the blocks of a finished run; without
    `fail_step`, the failures the compiled loop wrote (joint mode)."""
    work = per_sample(blocks.work, plan, joints)
    figures = work[:, :, rows.holds // LANES :]
    if fail_step is None:
        fail_step = work[0, :, LANE.rows["fail"]].astype(np.int64)
    n_steps = blocks.recorded.shape[2]
    shape = (joints, recorded.size, n_steps)
    error = blocks.recorded[0].reshape(shape) if recorded.size else None
    torque = blocks.recorded[1].reshape(shape) if recorded.size else None
    acc = ACCUMULATORS.rows
    return LaneRun(
        holds=figures.reshape(joints, figures.shape[1], -1, HOLD_FIGURES),
        sum_sq=work[:, :, acc["sum_sq"]],
        variation_nm=work[:, :, acc["variation"]],
        saturated_steps=work[:, :, acc["saturated"]],
        fail_step=fail_step,
        recorded=recorded,
        error_rad=error,
        torque_nm=torque,
    )


def signals_of(inputs: PlantInputs) -> Signals:
    return Signals(
        r=np.stack([r.position for r in inputs.references]),
        rd=np.stack([r.velocity for r in inputs.references]),
        rdd=np.stack([r.acceleration for r in inputs.references]),
        noise_q=inputs.noise_q,
        noise_v=inputs.noise_v,
    )


def drives_of(inputs: PlantInputs) -> Drives:
    """Each `Drives` field from the `PlantInputs` field of its name, per joint (a
    scenario-wide scalar is repeated for every joint)."""
    joints = len(inputs.joints)
    return Drives(
        *(
            np.broadcast_to(np.asarray(getattr(inputs, name), dtype=float), (joints,)).copy()
            for name in Drives._fields
        )
    )


def metric_setup(scenario: Scenario, inputs: PlantInputs) -> tuple[Holds, Limits]:
    options = metrics_options(scenario)
    holds = hold_plan(inputs.time_s, [r.edges for r in inputs.references], options)
    low, high = options.rise_limits
    return holds, Limits(low, high, options.settling_band)


def metrics_options(scenario: Scenario) -> MetricsOptions:
    cfg = scenario.metrics
    return MetricsOptions(
        cfg.rise_limits, cfg.settling_band, cfg.steady_fraction, cfg.steady_after_s
    )


@dataclass(frozen=True, kw_only=True)
class RunSetup:
    """A run ready for its compiled loop: the blocks, how lanes map to samples, and the
    read-only inputs the control stage takes (`inputs()`, in the stage's order)."""

    blocks: Blocks
    plan: LanePlan
    rows: WorkRows
    signals: Signals
    holds: Holds
    drives: Drives
    limits: Limits

    def inputs(self, step_s: float) -> tuple[Signals, Holds, Drives, Limits, WorkRows, float]:
        return self.signals, self.holds, self.drives, self.limits, self.rows, step_s


def prepare_run(
    spec: ControllerSpec,
    gains: np.ndarray,
    scenario: Scenario,
    inputs: PlantInputs,
    recorded: np.ndarray,
    *,
    samples: SampleInputs | None = None,
) -> RunSetup:
    """Blocks and inputs of B samples x J joints (gains (B, J, n_gains)), either mode;
    each sample with its own `samples` (default: the scenario's)."""
    holds, limits = metric_setup(scenario, inputs)
    blocks, plan, rows = lane_blocks(
        spec,
        gains,
        step_s=inputs.step_s,
        holds=holds,
        samples=uniform_inputs(inputs, gains.shape[0]) if samples is None else samples,
        recorded=recorded,
    )
    return RunSetup(
        blocks=blocks,
        plan=plan,
        rows=rows,
        signals=signals_of(inputs),
        holds=holds,
        drives=drives_of(inputs),
        limits=limits,
    )
