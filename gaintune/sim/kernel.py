"""The fused, compiled closed loop of the single-joint plant: one kernel per controller.

Batch-inner: threads take ranges of chunks of LANES samples (`sim.parallel`); within a chunk time
is the outer loop and each stage is a loop over the chunk's lanes that LLVM vectorises
(`sim.lanes`). Per control step: the measurement, the nominal model, the shared control
stage (`sim.control_stage`), the physics sub-steps, the divergence check.

Plant per physics step h_p (eq. (1) for one joint, eq. (27) friction):
    D q'' = T_L - G(q) - d1 - f_c1 sgn(q') - f_c2 q'
advanced by `sim.physics.link_step`: with the other torques held over the step (gravity
at the step's midpoint angle, d1 at its midpoint instant, the actuator's step average),
the motion is exact while the velocity keeps its sign, and a velocity that reaches zero
stops at that instant and sticks unless the other torques exceed the Coulomb level (then
it breaks away for the rest of the step). Against a continuous-time integration of the
same plant in the same closed loop (scipy's DOP853, `tests/test_discretisation.py`) the
angle differs by about 1e-7 rad RMS at 1 ms; semi-implicit Euler differed by 2e-4.
The actuator receives the command of `delay_steps` control periods before (0 before that).
A run that leaves the error or velocity bound fails at that step; its lanes are parked
at rest so that they stay finite, and its metrics are discarded.

Each sample may have a plant of its own (`sim.plant.PlantRows`: the inertia scale, the
friction, the payload's mass, the actuator's gain error, the delay): every lane reads its
link coefficients and Coulomb level from its rows of `JointBody.lanes` (`PLANT_LANES`) and
its gravity from its own pair of tables, and the control stage reads its drive from the
work block (`sim.control_stage.DRIVE_ROWS`). A run of one plant reads the same values
from every lane and computes what it computed when they were scalars, to the bit.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from gaintune.sim.actuators import actuator_step, drive_ripple
from gaintune.sim.compiling import bind, compile_kernel
from gaintune.sim.control_stage import (
    LANE,
    Drives,
    Signals,
    WorkRows,
    control_stages,
    sense_chunk,
)
from gaintune.sim.controllers._laws import jit_inline
from gaintune.sim.lanes import LANES, Layout
from gaintune.sim.metrics import Holds, Limits
from gaintune.sim.physics import (  # the plant's update, shared with the arm loop
    compiled_link_step,
    first_failure,
    parked,
    within_bounds,
)

compiled_actuator_step = jit_inline(actuator_step)
compiled_drive_ripple = jit_inline(drive_ripple)
compiled_within_bounds = jit_inline(within_bounds)
compiled_first_failure = jit_inline(first_failure)
compiled_parked = jit_inline(parked)
L = LANE.at

# Each lane's plant, a block of rows per chunk: `sim.physics.link_coefficients` of the link
# before and after the payload (eq. (1) with eq. (27)'s viscous term), the Coulomb level
# of eq. (27), the actuator's states at the start (eq. (26); not 0 for a running start),
# and where the lane's pair of gravity tables starts in `JointBody.gravity` (a whole
# number, held as a float like every row).
PLANT_LANES = Layout(
    "joint plant lanes", [("link_before", 5), ("link_after", 5), "coulomb", "x1", "x2", "table"]
)
P = PLANT_LANES.at
LINK_AFTER = P.link_after - P.link_before  # from a lane's link rows before to those after


class JointBody(NamedTuple):
    """The single joint's rigid bodies and friction, one per plant of the run, and the
    physics grid."""

    lanes: np.ndarray  # (n_chunks, PLANT_LANES.size * LANES): each lane's plant, every chunk
    gravity: np.ndarray  # (plants * 2 * table,) G_j over one period, before then after the
    # payload, plant by plant
    nominal_gravity: np.ndarray  # (table,) the controllers' G0
    gravity_start_rad: float
    gravity_step_rad: float
    external_nm: np.ndarray  # (N * substeps,) d1
    actuator: np.ndarray  # packed actuator coefficients of one physics step
    substeps: int
    payload_step: int
    error_limit_rad: float  # divergence bounds
    velocity_limit_rad_s: float


@jit_inline
def periodic_index(q: float, start: float, step: float, n: int, per_n: float) -> tuple[Any, float]:
    """Index (int32) and fraction of the linear interpolation at `q` in a table of one
    period of n entries sampled from `start` every `step`; `per_n` is 1.0 / n.

    The wrap is done in floating point: Python's integer `%` and numba's negative-index
    handling would keep the lane loop from vectorising, and a double converts to an
    int32 in one packed instruction (to an unsigned or 64-bit integer only lane by
    lane). A non-finite angle reads entry 0 instead of memory outside the table.
    """
    x = (q - start) / step
    i0 = np.floor(x)
    frac = x - i0
    # i0 * (1 / n) has the floor of i0 / n except where i0 is a multiple of n: there it
    # may be one lower, `wrapped` is then n and the select below makes it 0, the index
    # i0 / n gives. The same index without a division per lane (bit-identical results).
    wrapped = i0 - n * np.floor(i0 * per_n)
    wrapped = wrapped if (wrapped >= 0.0 and wrapped < n) else 0.0
    return np.int32(wrapped), frac


@jit_inline
def periodic_value(table: np.ndarray, base: Any, n: int, i: Any, frac: float) -> float:
    """table[base : base + n] interpolated at index i (in 0..n-1) and fraction `frac`.

    The entries are read at unsigned indices: numba's test for a negative index, on a
    sum it cannot bound, cost the loop of loads two more operations per entry."""
    following = i + np.int32(1)
    following = following if following < n else np.int32(0)
    below, above = np.uint64(base + i), np.uint64(base + following)
    return (1.0 - frac) * table[below] + frac * table[above]


@jit_inline
def interpolate_periodic(
    table: np.ndarray, base: np.uint64, n: int, start: float, step: float, q: float
) -> float:
    """Linear interpolation in table[base : base + n], one period sampled from `start`
    every `step` (`periodic_index`, `periodic_value`): the kernel's lookup of one angle."""
    i, frac = periodic_index(q, start, step, n, 1.0 / n)
    return periodic_value(table, np.int64(base), n, i, frac)


start_chunk: Any = None  # bound per controller (`make_joint_kernel`)
control_chunk: Any = None
uses_model = True  # bound per controller: whether its law reads G0 (`ControllerSpec.uses_model`)


# Longer than 60 lines on purpose: the compiled loop nest (chunks, control steps, physics
# sub-steps, lanes) is one function so that numba sees every lane loop at once and LLVM
# vectorises each; its stages are already the inlined calls (`sense_chunk`,
# `control_chunk`, `sim.physics`), and what is left is the order they run in.
def _joint_kernel(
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
    body: JointBody,
    first_chunk: int,
) -> None:
    """The blocks (`sim.control_stage.Blocks`, in order) of a range of chunks, the plant's inputs,
    the joint's body; every chunk drives the one joint, whatever `first_chunk` is (it
    says which chunks' rows of `body.lanes` are the range's)."""
    h_p = h / body.substeps
    n_steps = signals.r.shape[1]
    # The gravity tables are read at each lane's own angle (a gather). Each lookup is two
    # loops: one that computes the lanes' int32 indices and fractions (vectorised: the
    # division, the floors and the conversions four lanes at a time), and one that only
    # loads and blends, whose only store is the result's row; inside the physics loop
    # LLVM could not tell the table apart from the rows the loop writes.
    gravity_table, nominal_table = body.gravity, body.nominal_gravity
    points = nominal_table.size
    per_point = 1.0 / points
    index, fraction = np.zeros(LANES, dtype=np.int32), np.zeros(LANES)
    tables = np.zeros(LANES, dtype=np.int32)  # where each lane's gravity tables start
    actuator, external, plants = body.actuator, body.external_nm, body.lanes
    start_rad, step_rad = body.gravity_start_rad, body.gravity_step_rad
    for c in range(params.shape[0]):
        g = first_chunk + c  # the chunk's rows of `plants`
        for b in range(LANES):
            tables[b] = np.int32(plants[g, P.table + b])
        start_chunk(params, state, buffer, work, signals, drives, rows, c, 0)
        for b in range(LANES):
            work[c, L.x1 + b], work[c, L.x2 + b] = plants[g, P.x1 + b], plants[g, P.x2 + b]
        for k in range(n_steps):
            sense_chunk(work, signals, drives, c, 0, k)
            # the controllers' nominal G0 at the measured angle, for a law that reads it
            # (`uses_model`, a constant of each controller's kernel: the others compile
            # without these two loops, whose store LLVM could not drop)
            if uses_model:
                for b in range(LANES):
                    index[b], fraction[b] = periodic_index(
                        work[c, L.y + b], start_rad, step_rad, points, per_point
                    )
                for b in range(LANES):
                    work[c, L.tau_model + b] = periodic_value(
                        nominal_table, 0, points, index[b], fraction[b]
                    )
            control_chunk(
                params,
                state,
                buffer,
                work,
                recorded,
                record_row,
                signals,
                holds,
                drives,
                limits,
                rows,
                h,
                c,
                0,
                k,
            )
            for sub in range(body.substeps):
                i = k * body.substeps + sub
                loaded = 1 if i >= body.payload_step else 0
                d_ext, link = external[i], P.link_before + loaded * LINK_AFTER
                table = loaded * points
                for b in range(LANES):  # G_j at the step's midpoint angle (second order)
                    midpoint = work[c, L.q + b] + 0.5 * h_p * work[c, L.v + b]
                    index[b], fraction[b] = periodic_index(
                        midpoint, start_rad, step_rad, points, per_point
                    )
                for b in range(LANES):
                    work[c, L.gravity + b] = periodic_value(
                        gravity_table, tables[b] + table, points, index[b], fraction[b]
                    )
                for b in range(LANES):
                    x1_before, x2_before = work[c, L.x1 + b], work[c, L.x2 + b]
                    command = work[c, L.applied + b]
                    torque, weighted, x1, x2 = compiled_actuator_step(  # eq. (26)
                        actuator, x1_before, x2_before, command
                    )
                    drive = compiled_drive_ripple(
                        actuator, command, (x1_before, x2_before), (x1, x2)
                    )
                    coefficients = (  # the lane's `link_coefficients`
                        plants[g, link + b],
                        plants[g, link + LANES + b],
                        plants[g, link + 2 * LANES + b],
                        plants[g, link + 3 * LANES + b],
                        plants[g, link + 4 * LANES + b],
                    )
                    q, v = compiled_link_step(  # eq. (27)
                        work[c, L.q + b],
                        work[c, L.v + b],
                        torque - work[c, L.gravity + b] - d_ext,
                        weighted - torque,
                        coefficients,
                        h_p,
                        plants[g, P.coulomb + b],
                        drive,
                    )
                    work[c, L.x1 + b], work[c, L.x2 + b] = x1, x2
                    work[c, L.v + b] = v
                    work[c, L.q + b] = q
            r = signals.r[0, k]
            for b in range(LANES):
                q, v = work[c, L.q + b], work[c, L.v + b]
                ok = compiled_within_bounds(
                    r - q, v, body.error_limit_rad, body.velocity_limit_rad_s
                )
                work[c, L.fail + b] = compiled_first_failure(work[c, L.fail + b], ok, float(k))
                work[c, L.q + b] = compiled_parked(ok, q, work[c, L.start_q + b])
                work[c, L.v + b] = compiled_parked(ok, v, 0.0)
                work[c, L.x1 + b] = compiled_parked(ok, work[c, L.x1 + b], 0.0)
                work[c, L.x2 + b] = compiled_parked(ok, work[c, L.x2 + b], 0.0)


def make_joint_kernel(spec: Any, cache: bool = True) -> Any:
    """Compile the single-joint closed loop around one controller (its own cache entry)."""
    start, control = control_stages(spec)
    kernel = bind(
        _joint_kernel,
        spec.name,
        start_chunk=start,
        control_chunk=control,
        uses_model=spec.uses_model,
    )
    return compile_kernel(kernel, f"{spec.name} joint", "joint", cache=cache)
