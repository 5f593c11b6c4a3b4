"""The control stage that joint mode and arm mode share, compiled once per controller.

Per control step k and chunk c of LANES lanes: sense (the joint angle and velocity plus
the measurement noise), run the controller's step, account the torque (total variation,
time at the limit), fold the tracking error into the on-the-fly metrics (closing a hold
at its last step), record the lanes that were asked for, and pass the command through
the delay ring to the actuator. What follows, the physics, is the mode's own: the
compiled single-joint plant of `sim.kernel`, or pinocchio's multibody dynamics in
`sim.arm`. A measurement or command effect added here therefore acts in both modes.

Every array a chunk touches is a block of rows (`sim.lanes`); `LANE` names the rows of
the plant's own per-lane state.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from gaintune.sim.compiling import bind
from gaintune.sim.controllers import ControllerSpec
from gaintune.sim.controllers._base import Nominal, Sensed, cannot_warm, no_tick
from gaintune.sim.controllers._laws import jit_inline
from gaintune.sim.lanes import LANES, Layout
from gaintune.sim.metrics import (
    ACCUMULATORS,
    Holds,
    Limits,
    account_torque,
    close_hold,
    open_run,
    track,
)
from gaintune.sim.parallel import over_chunks

# The work block of a run, per chunk: the metric accumulators, then the plant's state per
# lane (joint angle and velocity, the angle the controller reads, the actuator's two
# states, the nominal model torque C0 q' + G0, the plant's gravity torque, the command,
# the command reaching the actuator, the control step at which the run failed or -1, the
# angle of the encoder behind a backlash), each lane's own inputs (`SAMPLE_ROWS`: the
# controllers' nominal inertia and friction feedforward, the actuator's gain error, the
# command delay in control periods, the angle, velocity and command the run starts with;
# a sample's own plant and start, set before the run by `sim.blocks.prepare_run`), then
# the delay ring
# (the longest delay + 1 rows: the commands not yet applied), then the figures of every
# hold (5 rows each, `sim.metrics.close_hold`).
LANE = Layout(
    "plant lanes",
    [
        *("q", "v", "y", "x1", "x2", "tau_model", "gravity", "tau", "applied", "fail", "play"),
        *("inertia0", "ff_coulomb", "ff_viscous", "gain", "delay"),
        *("start_q", "start_v", "start_command"),
    ],
    start=ACCUMULATORS.end,
)
# each lane's own inputs: their rows in `LANE`, and the `sim.blocks.SampleInputs` field
# of each
SAMPLE_ROWS = {
    "inertia0": "inertia0_kgm2",  # D0, the controllers' nominal inertia, mismatch applied
    "ff_coulomb": "ff_coulomb_nm",
    "ff_viscous": "ff_viscous_nm_s",
    "gain": "actuator_gain",
    "delay": "delay_steps",
    "start_q": "initial_rad",
    "start_v": "initial_velocity_rad_s",
    "start_command": "initial_command_nm",  # NaN: the controller starts at rest
}
L = LANE.at
RING_ROW = LANE.end


class Blocks(NamedTuple):
    """The blocks of one run; (n_chunks, rows * LANES) each unless noted.

    The compiled loops take them as separate arguments, in this order (the kernels were
    parallel loops once, and numba lost the writes made inside a `prange` through a
    tuple of arrays; `run_over_chunks` slices them one by one).
    """

    params: np.ndarray  # the controller's parameters (`spec.params`)
    state: np.ndarray  # the controller's state (`spec.state`)
    buffer: np.ndarray  # the controller's buffer rows (DOSMC's window)
    work: np.ndarray  # accumulators, `LANE`, delay ring, hold figures
    recorded: np.ndarray  # (2, R, N) float32: error and torque of recorded lanes
    record_row: np.ndarray  # (n_chunks, LANES) int64: row of the recording, -1 for none


class WorkRows(NamedTuple):
    """Where the rows of a run's work block that depend on the scenario start."""

    ring: int  # offset of the delay ring
    depth: int  # its rows: the longest delay_steps + 1
    holds: int  # offset of the hold figures
    lane_delays: bool  # the samples' delays differ: each lane reads the ring at its own


class Signals(NamedTuple):
    """Per moving joint (J) and control step (N): reference and measurement noise
    (`sim.plant.PlantInputs`)."""

    r: np.ndarray  # (J, N) rad
    rd: np.ndarray  # (J, N) rad/s
    rdd: np.ndarray  # (J, N) rad/s^2
    noise_q: np.ndarray  # (J, N) rad
    noise_v: np.ndarray  # (J, N) rad/s


class Drives(NamedTuple):
    """Per moving joint (J): its command limit and its encoder. Each field is the
    `PlantInputs` field of the same name (`sim.blocks.drives_of`); what may differ
    between the samples of a run (the controllers' nominal inertia and friction
    feedforward, actuator gain, delay, the start) is in each lane's rows of the work
    block (`SAMPLE_ROWS`)."""

    tau_max_nm: np.ndarray
    encoder_step_rad: np.ndarray  # rad per count; 0: exact
    backlash_rad: np.ndarray  # the gap between the joint and its encoder; 0: none


# Templates: `bind` compiles one copy per controller with `init`, `step` and `tick` bound
# as globals (not closures: numba keys a cached closure on its cell contents, which for
# a compiled function differ in every process, so a closure would compile at every start).
init: Any = None
warm: Any = None
step: Any = None
tick: Any = None
ticks = True  # whether `tick` may share anything (`no_tick` never does)
NOTHING_SHARED = (False,)  # what `no_tick` returns


def measured_position(q: Any, noise_rad: Any, encoder_step_rad: float) -> Any:
    """The joint angle the controller reads: the encoder's nearest whole count (q itself
    for an exact measurement) plus the measurement noise. Floats in the compiled loops,
    arrays in arm mode; the one place a measurement effect goes, for both modes and for
    the nominal model evaluated at the measured angle."""
    if encoder_step_rad > 0.0:
        return encoder_step_rad * np.floor(q / encoder_step_rad + 0.5) + noise_rad
    return q + noise_rad


compiled_measured_position = jit_inline(measured_position)


@jit_inline
def sense_chunk(work: np.ndarray, signals: Signals, drives: Drives, c: int, j: int, k: int) -> None:
    """Row `y` of chunk c at control step k: the angle each lane's controller reads
    (`measured_position`). Both modes call it before their nominal model and the control
    stage. Two copies of the loop, one per side of the encoder test, so that in each the
    test folds away and the loop vectorises (a division per lane for exact encoders
    cost DOSMC about 10 %).

    Behind a backlash of gap g the encoder is driven through the gap: it stays where it
    is until the joint has moved g/2 past it, then is pushed along (the play operator,
    row `play`: clip(play, q - g/2, q + g/2)), and the reading is the encoder's angle."""
    noise, encoder, gap = signals.noise_q[j, k], drives.encoder_step_rad[j], drives.backlash_rad[j]
    seen = L.q  # the row the encoder reads: the joint itself without a backlash
    if gap > 0.0:
        half = 0.5 * gap
        for b in range(LANES):
            q = work[c, L.q + b]
            work[c, L.play + b] = min(max(work[c, L.play + b], q - half), q + half)
        seen = L.play
    if encoder > 0.0:
        for b in range(LANES):
            work[c, L.y + b] = compiled_measured_position(work[c, seen + b], noise, encoder)
    else:
        for b in range(LANES):
            work[c, L.y + b] = compiled_measured_position(work[c, seen + b], noise, encoder)


def _start_chunk(
    params: np.ndarray,
    state: np.ndarray,
    buffer: np.ndarray,
    work: np.ndarray,
    signals: Signals,
    drives: Drives,
    rows: WorkRows,
    c: int,
    j: int,
) -> None:
    """Lanes at their initial states (rows `start_q`, `start_v`, `start_command`), the
    controller initialised, metrics opened.

    A lane starts at rest unless it starts running (a finite initial command): then the
    controller's `warm` sets its states to give that command at the first sample, and the
    delay ring holds it (the commands of the periods before the log). The actuator's
    states are the mode's physics' own (the joint kernel sets each lane's)."""
    encoder, noise_q, noise_v = drives.encoder_step_rad[j], signals.noise_q, signals.noise_v
    r, rd, rdd = signals.r[j, 0], signals.rd[j, 0], signals.rdd[j, 0]
    tau_max = drives.tau_max_nm[j]
    for b in range(LANES):
        q0, v0 = work[c, L.start_q + b], work[c, L.start_v + b]
        y0 = compiled_measured_position(q0, noise_q[j, 0], encoder)
        work[c, L.q + b] = q0
        work[c, L.v + b] = v0
        work[c, L.fail + b] = -1.0
        work[c, L.play + b] = q0  # a backlash's encoder starts centred in its gap
        init(params, state, buffer, c, b, y0)
        command = work[c, L.start_command + b]
        if not np.isnan(command):
            # no model torque: a controller that needs C0 q' + G0 to start running has
            # no `warm`
            ff_coulomb, ff_viscous = work[c, L.ff_coulomb + b], work[c, L.ff_viscous + b]
            nominal = Nominal(work[c, L.inertia0 + b], 0.0, ff_coulomb, ff_viscous, tau_max)
            sensed = Sensed(y0, v0 + noise_v[j, 0], r, rd, rdd)
            warm(params, state, buffer, c, b, sensed, nominal, command)
            for slot in range(rows.depth):
                work[c, rows.ring + slot * LANES + b] = command
        open_run(work, c, b)


class StepScalars(NamedTuple):
    """What every lane of a chunk reads at one control step of its joint."""

    k: int
    t: float
    h: float
    r: float  # reference position, velocity, acceleration
    rd: float
    rdd: float
    noise_v: float
    tau_max: float
    before: float  # the hold's level before its edge, and the edge's size
    span: float
    stepping: bool  # in a hold with an edge: the step metrics run
    windowed: bool  # in the hold's steady window


def _control_lanes(
    params: np.ndarray,
    state: np.ndarray,
    buffer: np.ndarray,
    work: np.ndarray,
    c: int,
    u: StepScalars,
    limits: Limits,
    shared: Any,
    shared_by_lanes: bool,
) -> None:
    for b in range(LANES):
        q = work[c, L.q + b]
        sensed = Sensed(work[c, L.y + b], work[c, L.v + b] + u.noise_v, u.r, u.rd, u.rdd)
        model = work[c, L.tau_model + b]
        ff_coulomb, ff_viscous = work[c, L.ff_coulomb + b], work[c, L.ff_viscous + b]
        inertia0 = work[c, L.inertia0 + b]
        nominal = Nominal(inertia0, model, ff_coulomb, ff_viscous, u.tau_max)
        tau = step(params, state, buffer, c, b, shared, shared_by_lanes, u.t, u.h, sensed, nominal)
        work[c, L.tau + b] = tau
        account_torque(work, c, b, u.k, tau, u.tau_max)
        error = float(np.float32(u.r - q))  # the error as a recording stores it
        x = (u.r - error - u.before) / u.span
        track(work, c, b, u.k, error, x, u.stepping, u.windowed, limits)


def _control_chunk(
    params: np.ndarray,
    state: np.ndarray,
    buffer: np.ndarray,
    work: np.ndarray,
    recorded: np.ndarray,
    record_row: np.ndarray,
    signals: Signals,
    holds: Holds,
    drives: Drives,
    limits: Limits,
    rows: WorkRows,
    h: float,
    c: int,
    j: int,
    k: int,
) -> None:
    """Control step k of chunk c, whose lanes all drive moving joint j.

    The blocks come one by one and the read-only inputs as groups of arrays (as
    `Blocks` says; numba also rejects a tuple of such tuples as a parameter)."""
    hold = holds.of_step[j, k]
    before = holds.before[j, hold] if hold >= 0 else 0.0
    u = StepScalars(
        k,
        k * h,
        h,
        signals.r[j, k],
        signals.rd[j, k],
        signals.rdd[j, k],
        signals.noise_v[j, k],
        drives.tau_max_nm[j],
        before,
        holds.after[j, hold] - before if hold >= 0 else 1.0,
        holds.with_steps[j] > 0 and hold >= 0,
        holds.windowed[j, k] > 0,
    )
    if ticks:  # bound per controller; False (folded away) where `tick` shares nothing
        shared = tick(params, c, k, u.t)  # first item: whether the lanes may share the rest
        # two copies of the lane loop, each with a constant flag, rather than one loop
        # branching on it: LLVM then drops the path a copy does not take instead of
        # computing both and selecting
        if shared[0]:
            _control_lanes(params, state, buffer, work, c, u, limits, shared, True)
        else:
            _control_lanes(params, state, buffer, work, c, u, limits, shared, False)
    else:  # one copy: the controllers without a tick never share (half the compiling)
        _control_lanes(params, state, buffer, work, c, u, limits, NOTHING_SHARED, False)
    # The hold's closing and the recording run over 0 lanes when they have nothing to do,
    # rather than under an `if`: an array this inlined stage takes (`holds`, `recorded`)
    # whose last use lay inside a branch was released on both sides of it, a pattern
    # numba's reference-count pruning cannot pair with its acquisition, and those 24
    # atomic increments and decrements a step (function calls that drain the store
    # buffer) took more time than the whole PID step (measured with perf).
    close_hold(work, rows.holds, c, j, hold, holds, LANES if holds.closing[j, k] > 0 else 0)
    for b in range(LANES if recorded.shape[1] > 0 else 0):
        row = record_row[c, b]
        if row >= 0:
            recorded[0, row, k] = np.float32(u.r - work[c, L.q + b])
            recorded[1, row, k] = np.float32(work[c, L.tau + b])
    delay_ring(work, rows, c, k)


@jit_inline
def delay_ring(work: np.ndarray, rows: WorkRows, c: int, k: int) -> None:
    """The command delay of chunk c at control step k: tau(k) goes into the ring,
    tau(k - delay) comes out (0 before, or the running start's command), and the
    actuator delivers it times the lane's gain error.

    The ring holds the commands of the last `rows.depth` steps, tau(k) in slot k mod
    depth. Where every sample has the longest delay (one plant for the whole run: the
    common case) the slot that comes out is the same for all lanes and the loop reads a
    row; where the samples' delays differ, each lane reads slot (k - delay) mod depth of
    its own (a gather, in a loop of its own so that the shared case keeps its plain
    loads). Without a delay anywhere (depth 1) the slot read is the one just written, and
    the ring is skipped. A slot's rows, chosen per step, are read and written at unsigned
    offsets: numba's test for a negative index, on an offset it cannot bound, kept these
    loops scalar."""
    depth = rows.depth
    if depth == 1:
        for b in range(LANES):
            work[c, L.applied + b] = work[c, L.tau + b] * work[c, L.gain + b]
        return
    slot_in = np.uint64(rows.ring + (k % depth) * LANES)
    if rows.lane_delays:
        now = np.int32(k % depth)
        for b in range(LANES):
            work[c, slot_in + np.uint64(b)] = work[c, L.tau + b]
        for b in range(LANES):
            back = now - np.int32(work[c, L.delay + b])
            back = back + np.int32(depth) if back < 0 else back
            work[c, L.applied + b] = work[c, rows.ring + back * LANES + b] * work[c, L.gain + b]
    else:
        slot_out = np.uint64(rows.ring + ((k + 1) % depth) * LANES)
        for b in range(LANES):
            work[c, slot_in + np.uint64(b)] = work[c, L.tau + b]
            work[c, L.applied + b] = work[c, slot_out + np.uint64(b)] * work[c, L.gain + b]


def control_stages(spec: ControllerSpec) -> tuple[Any, Any]:
    """(start_chunk, control_chunk) of one controller, compiled inline into its callers."""
    warm = spec.warm if spec.warm is not None else cannot_warm
    bound = {"init": spec.init, "warm": warm, "step": spec.step, "tick": spec.tick}
    lanes = jit_inline(bind(_control_lanes, spec.name, **bound))
    ticks = spec.tick is not no_tick
    return (
        jit_inline(bind(_start_chunk, spec.name, **bound)),
        jit_inline(bind(_control_chunk, spec.name, _control_lanes=lanes, ticks=ticks, **bound)),
    )


def chunk_slice(blocks: Blocks, first: int, stop: int) -> Blocks:
    """The blocks of chunks [first, stop): views of their rows. The recording is shared,
    each lane writes its own row of it."""
    b = blocks
    return Blocks(
        params=b.params[first:stop],
        state=b.state[first:stop],
        buffer=b.buffer[first:stop],
        work=b.work[first:stop],
        recorded=b.recorded,
        record_row=b.record_row[first:stop],
    )


def run_over_chunks(kernel: Any, blocks: Blocks, *inputs: Any) -> None:
    """kernel(*blocks of a range of chunks, *inputs, first chunk of the range), the
    ranges spread over `sim.parallel.kernel_threads()` threads."""

    def run(first: int, stop: int) -> None:
        kernel(*chunk_slice(blocks, first, stop), *inputs, first)

    over_chunks(run, blocks.params.shape[0])
